//! ObjectNav episodes: generation constraints on the default validation set,
//! determinism, file round trips, bad input and the frame conversion.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use glam::{Vec2, Vec3};
use l2m_core::geometry::habitat;
use l2m_core::{GoalCategory, Oracle};
use l2m_world::Scene;
use l2m_world::agent::{AgentConfig, CollisionWorld, Footprint};
use l2m_world::episodes::{
    Difficulty, EpisodeConfig, EpisodeError, EpisodeSet, generate_episodes, goals_key,
};
use l2m_world::nav::{NAV_CELL, NavGrid, SceneOracle};
use l2m_world::sets::{Split, default_set};

const SEED: u64 = 2022;

fn val_scenes() -> &'static [Scene] {
    static SCENES: OnceLock<Vec<Scene>> = OnceLock::new();
    SCENES.get_or_init(|| default_set(Split::Val))
}

fn val_set() -> &'static EpisodeSet {
    static SET: OnceLock<EpisodeSet> = OnceLock::new();
    SET.get_or_init(|| {
        generate_episodes(val_scenes(), Split::Val, &EpisodeConfig::default(), SEED)
            .expect("default validation episodes")
    })
}

#[test]
fn default_set_is_balanced_with_both_difficulties() {
    let set = val_set();
    assert_eq!(set.episodes.len(), 220);
    assert_eq!(set.difficulty_counts(), (154, 66));
    let mut per: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for e in &set.episodes {
        let c = per.entry(e.object_category.clone()).or_default();
        match e.info.difficulty {
            Difficulty::Easy => c.0 += 1,
            Difficulty::Hard => c.1 += 1,
        }
        assert!(e.goals.is_empty(), "habitat keeps goals at top level");
        assert!(!set.goals_of(e).is_empty(), "{} has goals", e.episode_id);
    }
    assert_eq!(per.len(), 11, "{per:?}");
    for cat in GoalCategory::ALL {
        assert_eq!(per[cat.name()], (14, 6), "{}", cat.name());
    }
    // Unique ids.
    let mut ids: Vec<_> = set.episodes.iter().map(|e| &e.episode_id).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 220);
    // Dataset-level maps.
    assert_eq!(set.category_to_task_category_id["chair"], 0);
    assert_eq!(set.category_to_mp3d_category_id["tv_monitor"], 22);
}

#[test]
fn difficulty_windows_ratios_and_means() {
    let set = val_set();
    let cfg = EpisodeConfig::default();
    let mut sums = [(0usize, 0f32); 2];
    for e in &set.episodes {
        let (g, d) = (e.info.geodesic_distance, e.info.euclidean_distance);
        let ratio = g / d;
        match e.info.difficulty {
            Difficulty::Easy => {
                assert!(ratio <= 1.05 + 1e-3, "{}: ratio {ratio}", e.episode_id);
                assert!(
                    (2.5 - 1e-3..=6.5 + 1e-3).contains(&g),
                    "{}: {g}",
                    e.episode_id
                );
            }
            Difficulty::Hard => {
                assert!(ratio >= 1.1 - 1e-3, "{}: ratio {ratio}", e.episode_id);
                assert!(
                    (4.0 - 1e-3..=9.0 + 1e-3).contains(&g),
                    "{}: {g}",
                    e.episode_id
                );
            }
        }
        assert!(g >= cfg.min_geodesic);
        let s = &mut sums[e.info.difficulty as usize];
        s.0 += 1;
        s.1 += g;
    }
    let easy = sums[0].1 / sums[0].0 as f32;
    let hard = sums[1].1 / sums[1].0 as f32;
    assert!((easy - 4.5).abs() < 0.3, "easy mean {easy}");
    assert!((hard - 6.5).abs() < 0.3, "hard mean {hard}");
}

/// Re-derives every episode's distances with an independent nav grid and
/// oracle, and checks view points against the scene geometry.
#[test]
fn starts_reachable_not_at_goal_and_view_points_valid() {
    let set = val_set();
    let cfg = AgentConfig::default();
    for scene in val_scenes() {
        let episodes: Vec<_> = set.episodes_for_scene(&scene.name).collect();
        if episodes.is_empty() {
            continue;
        }
        let nav = NavGrid::build(scene, &cfg, NAV_CELL);
        let world = CollisionWorld::new(scene, &cfg);
        let mut oracles: BTreeMap<String, SceneOracle> = BTreeMap::new();
        for e in episodes {
            let task = set.task(e).unwrap();
            assert_eq!(task.scene_id, scene.name);
            let start = task.start.position();
            assert!(
                world.fits(start),
                "{}: start {start} does not fit",
                e.episode_id
            );
            // Not within the success distance of any view point (straight
            // line; a view point may be close behind a wall).
            let nearest = task
                .view_points
                .iter()
                .map(|v| v.distance(start))
                .fold(f32::INFINITY, f32::min);
            assert!(
                nearest > 0.1,
                "{}: {nearest} m from a view point",
                e.episode_id
            );
            // Geodesic equals the oracle's distance to the nearest view point.
            let oracle = oracles
                .entry(e.object_category.clone())
                .or_insert_with(|| SceneOracle::new(nav.clone(), task.view_points.clone(), &cfg));
            assert_eq!(oracle.goals(), task.view_points.as_slice());
            let d = oracle.distance_to_goal(start).expect("reachable start");
            assert!(d >= 1.0, "{}: geodesic {d} m", e.episode_id);
            assert!(
                (d - e.info.geodesic_distance).abs() < 0.01 + 0.01 * d,
                "{}: oracle {d} vs stored {}",
                e.episode_id,
                e.info.geodesic_distance
            );
            assert!(e.info.euclidean_distance >= nearest - 1e-3);
        }
        // View points: navigable and within 1.0 m of an instance of the class.
        for e in set.episodes_for_scene(&scene.name) {
            let class = e.category().unwrap().semantic();
            let fps: Vec<Footprint> = scene
                .solids
                .iter()
                .filter(|s| s.class == class)
                .map(Footprint::of_solid)
                .collect();
            for g in set.goals_of(e) {
                assert_eq!(g.object_category, e.object_category);
                assert_eq!(scene.instance(g.object_id).unwrap().class, class);
                for v in &g.view_points {
                    let p = habitat::position_to_world(v.agent_state.position);
                    assert_eq!(p.z, 0.0);
                    let p = p.truncate();
                    assert!(world.fits(p), "view point {p} does not fit");
                    let d = fps
                        .iter()
                        .map(|f| f.distance(p))
                        .fold(f32::INFINITY, f32::min);
                    assert!(d <= 1.0 + 1e-3, "view point {p} is {d} m away");
                    assert!(v.iou > 0.0 && v.iou <= 1.0);
                }
            }
        }
    }
}

fn small_cfg() -> EpisodeConfig {
    EpisodeConfig {
        categories: vec![GoalCategory::Chair, GoalCategory::Bed, GoalCategory::Toilet],
        easy_total: 6,
        hard_total: 3,
        ..EpisodeConfig::default()
    }
}

#[test]
fn same_seed_same_episodes() {
    let scenes = &val_scenes()[..4];
    let a = generate_episodes(scenes, Split::Val, &small_cfg(), 5).unwrap();
    let b = generate_episodes(scenes, Split::Val, &small_cfg(), 5).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.episodes.len(), 9);
    let c = generate_episodes(scenes, Split::Val, &small_cfg(), 6).unwrap();
    assert_ne!(a.episodes, c.episodes);
}

#[test]
fn json_round_trip_gzip_and_plain() {
    let set = val_set().for_scene(&val_scenes()[3].name);
    assert!(!set.episodes.is_empty());
    let dir = std::env::temp_dir().join(format!("l2m-episodes-{}", std::process::id()));
    for name in ["eps.json.gz", "eps.json"] {
        let path = dir.join(name);
        set.save(&path).unwrap();
        let back = EpisodeSet::load(&path).unwrap();
        assert_eq!(back, set, "{name}");
    }
    let gz = std::fs::read(dir.join("eps.json.gz")).unwrap();
    assert_eq!(&gz[..2], &[0x1f, 0x8b], "gzip magic");
    // No temporary file is left behind.
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 2, "{left:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A minimal one-episode file in habitat's layout.
fn tiny_json() -> serde_json::Value {
    serde_json::json!({
        "episodes": [{
            "episode_id": "0",
            "scene_id": "val_000",
            "start_position": [-2.0, 0.0, -1.0],
            "start_rotation": [0.0, std::f32::consts::FRAC_1_SQRT_2, 0.0, std::f32::consts::FRAC_1_SQRT_2],
            "object_category": "chair",
            "info": {"geodesic_distance": 3.0, "euclidean_distance": 2.9, "difficulty": "easy"},
            "goals": [],
            "start_room": null
        }],
        "goals_by_category": {
            "val_000_chair": [{
                "position": [-3.0, 0.45, -4.0],
                "radius": 0.3,
                "object_id": 12,
                "object_name": "chair_12",
                "object_category": "chair",
                "room_id": "1",
                "room_name": "dining_room",
                "view_points": [
                    {"agent_state": {"position": [-3.0, 0.0, -3.5], "rotation": [0.0, 0.0, 0.0, 1.0]}, "iou": 1.0}
                ]
            }]
        },
        "category_to_task_category_id": {"chair": 0},
        "category_to_mp3d_category_id": {"chair": 3}
    })
}

#[test]
fn habitat_axes_map_to_our_frame() {
    let set = EpisodeSet::from_json_str(&tiny_json().to_string(), "tiny.json").unwrap();
    let e = &set.episodes[0];
    // habitat (hx, hy, hz) = (-2, 0, -1) is world (x, y) = (-hz, -hx) = (1, 2).
    let pose = e.start_pose();
    assert!((pose.x - 1.0).abs() < 1e-6 && (pose.y - 2.0).abs() < 1e-6);
    // A quarter turn about habitat +Y is world yaw pi/2 (facing north).
    assert!((pose.yaw - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
    assert_eq!(set.view_points(e), vec![Vec2::new(3.5, 3.0)]);
    assert_eq!(e.goals_key(), goals_key("val_000", "chair"));
    let task = set.task(e).unwrap();
    assert_eq!(task.category, GoalCategory::Chair);
    assert_eq!(task.difficulty, Difficulty::Easy);
    // Generated positions are the same conversion of world points.
    assert_eq!(
        habitat::position_from_world(Vec3::new(1.0, 2.0, 0.0)),
        [-2.0, 0.0, -1.0]
    );
}

fn parse_err(v: serde_json::Value) -> String {
    match EpisodeSet::from_json_str(&v.to_string(), "bad.json") {
        Ok(_) => panic!("bad input accepted"),
        Err(e) => {
            println!("{e}");
            e.to_string()
        }
    }
}

#[test]
fn bad_input_names_the_field() {
    let mut v = tiny_json();
    v["episodes"][0]["info"]
        .as_object_mut()
        .unwrap()
        .remove("difficulty");
    let msg = parse_err(v);
    assert!(
        msg.contains("bad.json") && msg.contains("episodes[0].info"),
        "{msg}"
    );
    assert!(msg.contains("difficulty"), "{msg}");

    let mut v = tiny_json();
    v["episodes"][0]["start_position"] = serde_json::json!("here");
    let msg = parse_err(v);
    assert!(msg.contains("episodes[0].start_position"), "{msg}");

    let mut v = tiny_json();
    v["episodes"][0]["info"]["difficulty"] = serde_json::json!("medium");
    let msg = parse_err(v);
    assert!(msg.contains("episodes[0].info.difficulty"), "{msg}");

    let mut v = tiny_json();
    v["episodes"][0]["object_category"] = serde_json::json!("unicorn");
    let msg = parse_err(v);
    assert!(
        msg.contains("episodes[0].object_category") && msg.contains("unicorn"),
        "{msg}"
    );

    let mut v = tiny_json();
    v["episodes"][0]["start_rotation"] = serde_json::json!([0.0, 0.0, 0.0, 2.0]);
    let msg = parse_err(v);
    assert!(msg.contains("episodes[0].start_rotation"), "{msg}");

    let mut v = tiny_json();
    v["goals_by_category"]["val_000_chair"][0]["view_points"][0]["agent_state"]
        .as_object_mut()
        .unwrap()
        .remove("position");
    let msg = parse_err(v);
    assert!(msg.contains("view_points[0].agent_state"), "{msg}");

    // Missing file: the error names it.
    let err = EpisodeSet::load("/nonexistent/eps.json.gz").unwrap_err();
    assert!(matches!(err, EpisodeError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/eps.json.gz"));
}

#[test]
fn paper_config_sizes() {
    let cfg = EpisodeConfig::paper();
    let easy: usize = (0..11).map(|i| cfg.quota(i, Difficulty::Easy)).sum();
    let hard: usize = (0..11).map(|i| cfg.quota(i, Difficulty::Hard)).sum();
    assert_eq!((easy, hard), (1685, 795));
    let cfg = EpisodeConfig::default();
    assert!((0..11).all(|i| cfg.quota(i, Difficulty::Easy) == 14));
    assert!((0..11).all(|i| cfg.quota(i, Difficulty::Hard) == 6));
    // Classification thresholds.
    assert_eq!(cfg.classify(4.0, 3.9), Some(Difficulty::Easy));
    assert_eq!(cfg.classify(4.0, 3.7), None);
    assert_eq!(cfg.classify(5.0, 4.0), Some(Difficulty::Hard));
    assert_eq!(cfg.classify(3.0, 2.0), None);
    assert_eq!(cfg.classify(0.9, 0.9), None);
}

/// The oracle's shortest-path actions, executed with the real agent motion,
/// reach a goal view point of generated episodes without collisions.
#[test]
fn oracle_follower_completes_episodes() {
    let set = val_set();
    let cfg = AgentConfig::default();
    let scene = &val_scenes()[6];
    let nav = NavGrid::build(scene, &cfg, NAV_CELL);
    let world = CollisionWorld::new(scene, &cfg);
    let mut checked = 0;
    for e in set.episodes_for_scene(&scene.name).take(4) {
        let task = set.task(e).unwrap();
        let oracle = task.oracle(nav.clone(), &cfg);
        let path = oracle
            .goal_field()
            .shortest_path_from(&nav, task.start.position())
            .unwrap();
        let goal = *path.last().unwrap();
        let mut pose = task.start;
        let mut walked = 0.0;
        let mut stopped = false;
        for _ in 0..499 {
            let a = oracle.shortest_path_action(&pose, goal).unwrap();
            if a == l2m_core::Action::Stop {
                stopped = true;
                break;
            }
            let (next, collided) = world.step(pose, a);
            assert!(!collided, "{}: collision at {pose:?}", e.episode_id);
            walked += next.position().distance(pose.position());
            pose = next;
        }
        assert!(stopped, "{}: never stopped", e.episode_id);
        let d = oracle.distance_to_goal(pose.position()).unwrap();
        assert!(
            d <= oracle.success_distance(),
            "{}: ended {d} m away",
            e.episode_id
        );
        // The walk is not much longer than the stored geodesic.
        assert!(
            walked < 1.25 * e.info.geodesic_distance + 0.5,
            "{}: walked {walked}",
            e.episode_id
        );
        checked += 1;
    }
    assert!(checked > 0);
}

/// `shortest_paths[0]` replays, with the agent's motion, from the stored
/// start to within the success distance of a view point, ending with STOP.
#[test]
fn stored_shortest_paths_replay_to_success() {
    let set = val_set();
    let cfg = AgentConfig::default();
    let mut replayed = 0;
    for scene in &val_scenes()[..3] {
        let nav = NavGrid::build(scene, &cfg, NAV_CELL);
        let world = CollisionWorld::new(scene, &cfg);
        for e in set.episodes_for_scene(&scene.name).take(5) {
            let actions = &e.shortest_paths.as_ref().expect("generated with paths")[0];
            assert_eq!(actions.last(), Some(&0), "{}: ends with STOP", e.episode_id);
            let task = set.task(e).unwrap();
            let mut pose = task.start;
            for &id in &actions[..actions.len() - 1] {
                let a = l2m_core::Action::from_id(id).unwrap();
                assert_ne!(a, l2m_core::Action::Stop);
                let (next, collided) = world.step(pose, a);
                assert!(!collided, "{}: collision", e.episode_id);
                pose = next;
            }
            let oracle = SceneOracle::new(nav.clone(), task.view_points.clone(), &cfg);
            let d = oracle.distance_to_goal(pose.position()).unwrap();
            assert!(d <= 0.1, "{}: replay ends {d} m away", e.episode_id);
            replayed += 1;
        }
    }
    assert!(replayed >= 5);
}

#[test]
fn goals_use_habitat_lab_keys_and_old_keys_still_load() {
    // habitat-lab's ObjectNavDatasetV1: basename(scene_id) + "_" + category.
    assert_eq!(goals_key("val_006", "chair"), "val_006_chair");
    assert_eq!(
        goals_key("mp3d/2azQ1b91cZZ/2azQ1b91cZZ.glb", "chair"),
        "2azQ1b91cZZ.glb_chair"
    );
    // A file with the keys written before (`<scene_id>.glb_<category>`).
    let mut v = tiny_json();
    let g = v["goals_by_category"]
        .as_object_mut()
        .unwrap()
        .remove("val_000_chair")
        .unwrap();
    v["goals_by_category"]["val_000.glb_chair"] = g;
    let set = EpisodeSet::from_json_str(&v.to_string(), "legacy.json").unwrap();
    assert!(set.goals_by_category.contains_key("val_000_chair"));
    assert!(!set.goals_by_category.contains_key("val_000.glb_chair"));
}

#[test]
fn duplicate_episode_ids_are_refused() {
    let mut v = tiny_json();
    let e = v["episodes"][0].clone();
    v["episodes"].as_array_mut().unwrap().push(e);
    let msg = parse_err(v);
    assert!(
        msg.contains("episodes[1].episode_id") && msg.contains("duplicate"),
        "{msg}"
    );
}

#[test]
fn an_episode_without_view_points_is_refused_naming_the_file() {
    let mut v = tiny_json();
    v["goals_by_category"]["val_000_chair"][0]["view_points"] = serde_json::json!([]);
    let msg = parse_err(v);
    assert!(
        msg.contains("bad.json") && msg.contains("no goal view point"),
        "{msg}"
    );
}
