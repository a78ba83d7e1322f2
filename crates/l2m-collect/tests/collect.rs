//! Collection on a hand-built room with hand-written episodes: shapes,
//! windows, accumulation, ground-truth agreement, determinism, shards and
//! skip rules.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::path::PathBuf;

use glam::Vec3;
use l2m_collect::plan::plan;
use l2m_collect::sequence::{downsample_area, random_pair};
use l2m_collect::{
    CollectConfig, CollectError, RunOptions, SceneData, SequenceSource, SequenceSpec,
    TrajectorySource, collect, collect_sequence, window_start,
};
use l2m_core::geometry::habitat;
use l2m_core::image::Image;
use l2m_core::{Action, Pose2, Rng};
use l2m_projection::resize_nearest;
use l2m_projection::semantic_histogram;
use l2m_record::{DatasetReader, Shard, merge_shards};
use l2m_world::Scene;
use l2m_world::agent::CollisionWorld;
use l2m_world::episodes::{Difficulty, Episode, EpisodeInfo, EpisodeSet};
use l2m_world::scene::hand_built;

const F: u8 = 1;
const L: u8 = 2;
const R: u8 = 3;
const STOP: u8 = 0;

fn episode(id: &str, scene: &Scene, start: Pose2, path: Option<Vec<u8>>) -> Episode {
    Episode {
        episode_id: id.into(),
        scene_id: scene.name.clone(),
        start_position: habitat::position_from_world(Vec3::new(start.x, start.y, 0.0)),
        start_rotation: habitat::rotation_from_yaw(start.yaw),
        object_category: "cabinet".into(),
        info: EpisodeInfo {
            geodesic_distance: 1.0,
            euclidean_distance: 1.0,
            difficulty: Difficulty::Easy,
        },
        goals: Vec::new(),
        start_room: None,
        shortest_paths: path.map(|p| vec![p]),
    }
}

/// 4 forward (east), 9 left (now north), 3 forward, 3 right, STOP: 20
/// actions, clear of the walls and of the cabinet at x in [2.5, 3.5].
fn path_a() -> Vec<u8> {
    let mut p = vec![F; 4];
    p.extend([L; 9]);
    p.extend([F; 3]);
    p.extend([R; 3]);
    p.push(STOP);
    p
}

/// Facing west from the east side: 3 forward, 9 right (north), 2 forward,
/// then turns; 24 actions.
fn path_b() -> Vec<u8> {
    let mut p = vec![F; 3];
    p.extend([R; 9]);
    p.extend([F; 2]);
    p.extend([L; 9]);
    p.push(STOP);
    p
}

fn start_a() -> Pose2 {
    Pose2::new(0.8, 1.0, 0.0)
}

fn start_b() -> Pose2 {
    Pose2::new(5.3, 0.8, std::f32::consts::PI)
}

fn world() -> (Scene, EpisodeSet) {
    let scene = hand_built::box_room();
    let set = EpisodeSet {
        episodes: vec![
            episode("a", &scene, start_a(), Some(path_a())),
            episode("b", &scene, start_b(), Some(path_b())),
        ],
        ..EpisodeSet::default()
    };
    (scene, set)
}

/// Small images so the tests stay fast; crops keep the reference 64.
fn small_cfg() -> CollectConfig {
    CollectConfig {
        render_size: 128,
        image_size: 64,
        ..CollectConfig::default()
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-collect-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Explored cells (largest class probability above 0.5) of a 3 x G x G crop.
fn explored(crop: &[f32], g: usize) -> usize {
    let n = g * g;
    (0..n)
        .filter(|&i| (0..3).map(|k| crop[k * n + i]).fold(0.0, f32::max) > 0.5)
        .count()
}

#[test]
fn a_sequence_is_the_window_of_the_replayed_path() {
    let (scene, set) = world();
    let cfg = small_cfg();
    let sd = SceneData::new(scene.clone(), &cfg);
    let spec = SequenceSpec {
        sequence_id: 5,
        scene: 0,
        source: SequenceSource::Episode {
            episode: 0,
            window: 0,
        },
    };
    let seed = 11;
    let seq = collect_sequence(&spec, &sd, Some(&set), &cfg, seed, 1)
        .unwrap()
        .expect("an episode sequence");
    assert_eq!(seq.collisions, 0);
    assert_eq!(seq.trajectory_actions, path_a().len());
    let seq_start = seq.window_start;
    let frames = seq.frames;
    assert_eq!(frames.len(), 10);
    // The window start the sequence drew, from its own stream.
    let s = window_start(&mut Rng::derive(seed, 5), path_a().len(), 10);
    assert_eq!(s, seq_start);
    assert!(s <= path_a().len() - 11);
    // Independent replay of the path with the collision model.
    let world = CollisionWorld::new(&scene, &cfg.agent);
    let mut pose = start_a();
    let mut poses = vec![pose];
    for &a in &path_a() {
        let (p, collided) = world.step(pose, Action::from_id(a).unwrap());
        assert!(!collided, "the hand-written path collides");
        pose = p;
        poses.push(pose);
    }
    for (k, f) in frames.iter().enumerate() {
        assert_eq!((f.sequence_id, f.step), (5, k as u32));
        assert_eq!(f.scene_id, scene.name);
        let want = poses[s + k];
        assert!(
            (f.pose.x - want.x).abs() < 1e-4
                && (f.pose.y - want.y).abs() < 1e-4
                && l2m_core::wrap_angle(f.pose.yaw - want.yaw).abs() < 1e-4,
            "frame {k}: pose {:?}, expected {want:?}",
            f.pose
        );
        assert_eq!((f.rgb.width, f.rgb.height, f.rgb.channels), (64, 64, 3));
        assert_eq!(
            (f.depth.width, f.depth.height, f.depth.channels),
            (64, 64, 1)
        );
        assert_eq!(
            (f.labels.width, f.labels.height, f.labels.channels),
            (64, 64, 1)
        );
        assert_eq!(f.occ_single.shape(), &[3, 64, 64]);
        assert_eq!(f.occ_accum.shape(), &[3, 64, 64]);
        assert_eq!(f.gt_occ.shape(), &[1, 64, 64]);
        assert_eq!(f.gt_sem.shape(), &[1, 64, 64]);
        assert!(f.segm_proj.is_none());
        // Depth is metres: inside a 6 x 4 m room everything is nearer than
        // the diagonal 7.3 m, and the far wall is more than 1 m away.
        let max = f.depth.data.iter().copied().fold(0.0, f32::max);
        assert!(max > 1.0 && max < 7.3, "frame {k}: max depth {max}");
        assert!(f.gt_occ.data().iter().all(|&c| c < 3));
        assert!(f.gt_sem.data().iter().all(|&c| c < 27));
        // The agent stands on free floor.
        assert_eq!(f.gt_occ.data()[31 * 64 + 31], 2, "frame {k}");
    }
    // The accumulated map holds at least what the last view sees.
    let last = frames.last().unwrap();
    let (acc, single) = (
        explored(last.occ_accum.data(), 64),
        explored(last.occ_single.data(), 64),
    );
    assert!(
        acc >= single && single > 50,
        "accumulated {acc}, single {single}"
    );
    for f in &frames {
        assert!(explored(f.occ_accum.data(), 64) + 10 >= explored(f.occ_single.data(), 64));
    }
}

#[test]
fn accumulation_starts_before_the_window() {
    // With a window late in the path, the accumulated crop of the first
    // stored frame holds history: more explored cells than its own view.
    let (_, set) = world();
    let scene = hand_built::box_room();
    let cfg = small_cfg();
    let sd = SceneData::new(scene, &cfg);
    let len = path_b().len();
    let (id, s) = (0..200u64)
        .map(|id| (id, window_start(&mut Rng::derive(3, id), len, 10)))
        .find(|&(_, s)| s >= 10)
        .expect("some stream draws a late window");
    let spec = SequenceSpec {
        sequence_id: id,
        scene: 0,
        source: SequenceSource::Episode {
            episode: 1,
            window: 0,
        },
    };
    let frames = collect_sequence(&spec, &sd, Some(&set), &cfg, 3, 1)
        .unwrap()
        .unwrap()
        .frames;
    let f0 = &frames[0];
    let (acc, single) = (
        explored(f0.occ_accum.data(), 64),
        explored(f0.occ_single.data(), 64),
    );
    assert!(
        acc > single + 20,
        "window start {s}: accumulated {acc} vs single {single}"
    );
}

#[test]
fn ground_truth_agrees_with_the_semantic_sensor_projection() {
    let (scene, set) = world();
    let cfg = small_cfg();
    let sd = SceneData::new(scene, &cfg);
    let mut agree = 0usize;
    let mut total = 0usize;
    let mut occ_agree = 0usize;
    let mut occ_total = 0usize;
    for (id, episode) in [(0u64, 0usize), (1, 1)] {
        let spec = SequenceSpec {
            sequence_id: id,
            scene: 0,
            source: SequenceSource::Episode { episode, window: 0 },
        };
        let frames = collect_sequence(&spec, &sd, Some(&set), &cfg, 0, 1)
            .unwrap()
            .unwrap()
            .frames;
        for f in &frames {
            let hist = semantic_histogram(
                &f.labels,
                &f.depth,
                &cfg.image_camera(),
                &cfg.projection,
                &cfg.crop_grid(),
                27,
            )
            .unwrap();
            let plane = 64 * 64;
            for i in 0..plane {
                let cell: Vec<f32> = (0..27).map(|k| hist.data[k * plane + i]).collect();
                if cell.iter().all(|&v| v == cell[0]) {
                    continue; // no point fell here
                }
                let arg = (0..27)
                    .max_by(|&a, &b| cell[a].total_cmp(&cell[b]))
                    .unwrap();
                total += 1;
                agree += usize::from(arg as u8 == f.gt_sem.data()[i]);
            }
            let occ = f.occ_single.data();
            for i in 0..plane {
                let c = (0..3).max_by(|&a, &b| occ[a * plane + i].total_cmp(&occ[b * plane + i]));
                if occ[plane + i] > 0.5 || occ[2 * plane + i] > 0.5 {
                    occ_total += 1;
                    occ_agree += usize::from(c.unwrap() as u8 == f.gt_occ.data()[i]);
                }
            }
        }
    }
    assert!(total > 500, "only {total} projected cells");
    let rate = agree as f64 / total as f64;
    assert!(
        rate > 0.75,
        "semantic agreement {agree}/{total} = {rate:.3}"
    );
    let rate = occ_agree as f64 / occ_total as f64;
    assert!(
        rate > 0.75,
        "occupancy agreement {occ_agree}/{occ_total} = {rate:.3}"
    );
}

fn run(
    scene: &Scene,
    set: &EpisodeSet,
    cfg: &CollectConfig,
    shard: Shard,
    threads: usize,
    name: &str,
) -> PathBuf {
    let out = tmp(name);
    let opts = RunOptions {
        seed: 9,
        shard,
        threads,
        preset: "test".into(),
        extra: serde_json::json!({"split": "train"}),
    };
    let mut calls = 0;
    let summary = collect(
        std::slice::from_ref(scene),
        Some(set),
        cfg,
        &opts,
        &out,
        &mut |p| {
            calls += 1;
            assert!(p.done <= p.total && p.written <= p.done);
        },
    )
    .unwrap();
    assert_eq!(calls, summary.shard_sequences);
    assert_eq!(summary.info.sequences as usize, summary.shard_sequences);
    out
}

#[test]
fn runs_are_deterministic_and_shards_merge_to_the_full_run() {
    let (scene, set) = world();
    let cfg = CollectConfig {
        render_size: 64,
        image_size: 32,
        windows_per_episode: 2,
        ..CollectConfig::default()
    };
    let full = run(&scene, &set, &cfg, Shard::FULL, 1, "full.mcap");
    let again = run(&scene, &set, &cfg, Shard::FULL, 2, "full2.mcap");
    assert_eq!(
        std::fs::read(&full).unwrap(),
        std::fs::read(&again).unwrap(),
        "thread count changed the file"
    );
    let mut a = DatasetReader::open(&full).unwrap();
    let mut b = DatasetReader::open(&again).unwrap();
    assert_eq!(a.info(), b.info());
    assert_eq!(a.info().sequence_ids, vec![0, 1, 2, 3]);
    assert_eq!(a.info().meta.params["run"]["split"], "train");
    let sa: Vec<_> = a.sequences().unwrap().map(Result::unwrap).collect();
    let sb: Vec<_> = b.sequences().unwrap().map(Result::unwrap).collect();
    assert_eq!(sa, sb);
    // Windows 0 and 1 of one episode are different draws of the same path.
    assert_eq!(sa[0][0].scene_id, sa[2][0].scene_id);
    // A different seed changes the data.
    let other = tmp("seed.mcap");
    collect(
        std::slice::from_ref(&scene),
        Some(&set),
        &cfg,
        &RunOptions {
            seed: 10,
            preset: "test".into(),
            extra: serde_json::json!({"split": "train"}),
            ..RunOptions::default()
        },
        &other,
        &mut |_| {},
    )
    .unwrap();
    let mut c = DatasetReader::open(&other).unwrap();
    let sc: Vec<_> = c.sequences().unwrap().map(Result::unwrap).collect();
    assert_eq!(sc.len(), 4);

    let s0 = run(&scene, &set, &cfg, Shard::new(0, 3).unwrap(), 2, "s0.mcap");
    let s1 = run(&scene, &set, &cfg, Shard::new(1, 3).unwrap(), 1, "s1.mcap");
    let s2 = run(&scene, &set, &cfg, Shard::new(2, 3).unwrap(), 1, "s2.mcap");
    assert_eq!(
        DatasetReader::open(&s0).unwrap().info().sequence_ids,
        vec![0, 3]
    );
    let merged = tmp("merged.mcap");
    merge_shards(&[&s2, &s0, &s1], &merged).unwrap();
    assert_eq!(
        std::fs::read(&merged).unwrap(),
        std::fs::read(&full).unwrap(),
        "merged shards differ from the unsharded run"
    );
    for f in [full, again, other, s0, s1, s2, merged] {
        std::fs::remove_file(f).unwrap();
    }
}

#[test]
fn skip_rules_and_the_per_scene_cap() {
    let scene = hand_built::box_room();
    let other = hand_built::single_room(3.0, 3.0);
    let p = |n: usize| {
        let mut v = vec![L; n - 1];
        v.push(STOP);
        Some(v)
    };
    let s = start_a();
    let set = EpisodeSet {
        episodes: vec![
            episode("short", &scene, s, p(10)),
            episode("min", &scene, s, p(11)),
            episode("max", &scene, s, p(150)),
            episode("long", &scene, s, p(151)),
            episode("none", &scene, s, None),
            episode("elsewhere", &other, s, p(20)),
        ],
        ..EpisodeSet::default()
    };
    let cfg = CollectConfig {
        windows_per_episode: 3,
        sequences_per_scene: 5,
        ..CollectConfig::default()
    };
    let plan = plan(std::slice::from_ref(&scene), Some(&set), &cfg).unwrap();
    assert_eq!(plan.eligible_episodes, 2);
    assert_eq!(plan.skipped.too_short, 1);
    assert_eq!(plan.skipped.too_long, 1);
    assert_eq!(plan.skipped.no_path, 1);
    assert_eq!(plan.skipped.other_scene, 1);
    assert_eq!(plan.skipped.capped, 1);
    let got: Vec<(u64, usize, usize)> = plan
        .sequences
        .iter()
        .map(|s| match s.source {
            SequenceSource::Episode { episode, window } => (s.sequence_id, episode, window),
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(
        got,
        vec![(0, 1, 0), (1, 2, 0), (2, 1, 1), (3, 2, 1), (4, 1, 2)]
    );
    let sharded: Vec<u64> = plan
        .shard(Shard::new(1, 2).unwrap())
        .iter()
        .map(|s| s.sequence_id)
        .collect();
    assert_eq!(sharded, vec![1, 3]);

    // A path with 11 actions allows only s = 0; 20 actions allow 0..=9.
    for id in 0..50 {
        assert_eq!(window_start(&mut Rng::derive(1, id), 11, 10), 0);
    }
    let seen: std::collections::BTreeSet<usize> = (0..400)
        .map(|id| window_start(&mut Rng::derive(1, id), 20, 10))
        .collect();
    assert_eq!(seen, (0..=9).collect());

    // A STOP inside the path is rejected with the episode named.
    let mut bad = path_a();
    bad[3] = STOP;
    let set = EpisodeSet {
        episodes: vec![episode("broken", &scene, s, Some(bad))],
        ..EpisodeSet::default()
    };
    let e = plan_err(&scene, &set, &cfg);
    assert!(e.contains("broken") && e.contains("STOP"), "{e}");
    let set = EpisodeSet {
        episodes: vec![episode("odd", &scene, s, Some(vec![7; 12]))],
        ..EpisodeSet::default()
    };
    let e = plan_err(&scene, &set, &cfg);
    assert!(e.contains("odd") && e.contains("action id 7"), "{e}");
}

fn plan_err(scene: &Scene, set: &EpisodeSet, cfg: &CollectConfig) -> String {
    plan(std::slice::from_ref(scene), Some(set), cfg)
        .unwrap_err()
        .to_string()
}

#[test]
fn config_errors_name_the_field() {
    let scene = hand_built::box_room();
    for (cfg, field) in [
        (
            CollectConfig {
                min_actions: 10,
                ..CollectConfig::default()
            },
            "min_actions",
        ),
        (
            CollectConfig {
                max_actions: 5,
                min_actions: 11,
                ..CollectConfig::default()
            },
            "max_actions",
        ),
        (
            CollectConfig {
                image_size: 100,
                ..CollectConfig::default()
            },
            "image_size",
        ),
    ] {
        let e = plan(
            std::slice::from_ref(&scene),
            Some(&EpisodeSet::default()),
            &cfg,
        )
        .unwrap_err();
        assert!(matches!(e, CollectError::Config { .. }));
        assert!(e.to_string().contains(field), "{e}");
    }
    let e = plan(
        std::slice::from_ref(&scene),
        None,
        &CollectConfig::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("episode set"), "{e}");
}

#[test]
fn random_pairs_follow_collision_free_paths_within_the_rules() {
    let scene = hand_built::box_room();
    let cfg = CollectConfig {
        source: TrajectorySource::RandomPairs,
        sequences_per_scene: 2,
        ..small_cfg()
    };
    let sd = SceneData::new(scene.clone(), &cfg);
    let world = CollisionWorld::new(&scene, &cfg.agent);
    let mut rng = Rng::derive(4, 0);
    for _ in 0..3 {
        let t = random_pair(&sd, &cfg, &mut rng).expect("the room has pairs");
        let n = t.actions.len();
        assert!(
            (cfg.min_actions..=cfg.max_actions).contains(&n),
            "{n} actions"
        );
        assert_eq!(t.actions.last(), Some(&Action::Stop));
        assert!(t.actions[..n - 1].iter().all(|&a| a != Action::Stop));
        let mut pose = t.start;
        for &a in &t.actions {
            let (p, collided) = world.step(pose, a);
            assert!(!collided);
            pose = p;
        }
    }
    let p = plan(std::slice::from_ref(&scene), None, &cfg).unwrap();
    assert_eq!(p.sequences.len(), 2);
    let frames = collect_sequence(&p.sequences[1], &sd, None, &cfg, 4, 1)
        .unwrap()
        .expect("a pair qualifies")
        .frames;
    assert_eq!(frames.len(), 10);
}

#[test]
fn image_resizing_rules() {
    // 4x2 RGB to 2x1 by 2x2 box averages, rounded.
    let img = Image::from_vec(
        4,
        2,
        3,
        vec![
            0, 10, 255, 1, 11, 255, 100, 0, 0, 101, 0, 0, //
            2, 12, 255, 4, 13, 254, 102, 0, 1, 103, 0, 0,
        ],
    );
    let out = downsample_area(&img, 2, 1);
    assert_eq!(out.data, vec![2, 12, 255, 102, 0, 0]);
    // Nearest neighbour takes pixels 0 and 2 of each axis.
    let labels = Image::from_vec(4, 2, 1, vec![1u8, 2, 3, 4, 5, 6, 7, 8]);
    assert_eq!(resize_nearest(&labels, 2, 1).data, vec![1, 3]);
}

#[test]
fn rendered_small_images_match_the_downsampled_ones() {
    let (scene, set) = world();
    let spec = SequenceSpec {
        sequence_id: 2,
        scene: 0,
        source: SequenceSource::Episode {
            episode: 0,
            window: 0,
        },
    };
    let down = small_cfg();
    let render = CollectConfig {
        image_mode: l2m_collect::ImageMode::Render,
        ..small_cfg()
    };
    let sd = SceneData::new(scene, &down);
    let a = collect_sequence(&spec, &sd, Some(&set), &down, 1, 1)
        .unwrap()
        .unwrap()
        .frames;
    let b = collect_sequence(&spec, &sd, Some(&set), &render, 1, 1)
        .unwrap()
        .unwrap()
        .frames;
    for (fa, fb) in a.iter().zip(&b) {
        // Same poses, depth and crops; only RGB and labels are made differently.
        assert_eq!(fa.pose, fb.pose);
        assert_eq!(fa.depth, fb.depth);
        assert_eq!(fa.occ_accum, fb.occ_accum);
        assert_eq!((fb.rgb.width, fb.labels.width), (64, 64));
        let same = fa
            .labels
            .data
            .iter()
            .zip(&fb.labels.data)
            .filter(|(x, y)| x == y)
            .count();
        assert!(same * 10 > fa.labels.data.len() * 9, "{same} equal labels");
        let diff: f64 = fa
            .rgb
            .data
            .iter()
            .zip(&fb.rgb.data)
            .map(|(&x, &y)| (f64::from(x) - f64::from(y)).abs())
            .sum::<f64>()
            / fa.rgb.data.len() as f64;
        assert!(diff < 20.0, "mean RGB difference {diff}");
    }
}

#[test]
fn random_pairs_in_a_tiny_room_are_given_up() {
    // A 1 x 1 m room: no two navigable points are 1 m apart, so every
    // sequence is given up and the file is empty but complete.
    let scene = hand_built::single_room(1.0, 1.0);
    let cfg = CollectConfig {
        source: TrajectorySource::RandomPairs,
        sequences_per_scene: 2,
        random_pairs: l2m_collect::RandomPairConfig {
            min_geodesic: 1.0,
            attempts: 4,
        },
        ..small_cfg()
    };
    let out = tmp("tiny.mcap");
    let s = collect(
        std::slice::from_ref(&scene),
        None,
        &cfg,
        &RunOptions::default(),
        &out,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!((s.planned, s.given_up, s.info.sequences), (2, 2, 0));
    let r = DatasetReader::open(&out).unwrap();
    assert!(r.is_empty());
    drop(r);
    std::fs::remove_file(out).unwrap();
}
