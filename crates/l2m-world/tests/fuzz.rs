//! Fuzzing the scene and episode readers (issue 23): mutants of committed
//! files (`l2m_core::fuzz`); an accepted scene is also rendered and gets its
//! collision world, and every accepted episode is turned into a task, so
//! what the readers let through must not panic downstream either.
//! `L2M_FUZZ_SECONDS` sets the budget per target (default 3 s).

#![allow(clippy::unwrap_used)]

use std::path::Path;

use l2m_core::{CameraIntrinsics, Pose2, fuzz};
use l2m_world::scene::hand_built;
use l2m_world::sets::{Split, World, generate_world_scene};
use l2m_world::{AgentConfig, CollisionWorld, EpisodeSet, RenderOptions, Renderer, Scene};

fn datasets() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../datasets"))
}

#[test]
fn fuzz_scene_reader() {
    let seeds: Vec<Vec<u8>> = [
        hand_built::box_room(),
        hand_built::l_corridor(),
        generate_world_scene(World::V2, Split::Val, 3),
    ]
    .iter()
    .map(|s| s.to_json_string().into_bytes())
    .collect();
    let cam = CameraIntrinsics::default().with_size(8, 8);
    let opts = RenderOptions {
        threads: 1,
        ..RenderOptions::default()
    };
    let r = fuzz::run("scene-json", &seeds, true, 100, |b| {
        let Ok(text) = std::str::from_utf8(b) else {
            return false;
        };
        let Ok(s) = Scene::from_json_str(text, "fuzz.json") else {
            return false;
        };
        let renderer = Renderer::new(&s);
        let (lo, hi) = s.bounds();
        let c = (lo + hi) / 2.0;
        renderer.render(&Pose2::new(c.x, c.y, 0.3), &cam, &opts);
        let world = CollisionWorld::new(&s, &AgentConfig::default());
        world.fits(c);
        true
    });
    eprintln!("scene-json: {r:?}");
    assert!(r.accepted >= seeds.len() as u64);
}

#[test]
fn fuzz_scene_file_reader() {
    // Gzip-compressed scene files, read through `Scene::load`.
    let seed = std::fs::read(datasets().join("scenes/val/val_000.json.gz")).unwrap();
    let dir = std::env::temp_dir().join(format!("l2m-fuzz-scene-gz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("s.json.gz");
    let r = fuzz::run("scene-gz", &[seed], false, 50, |b| {
        std::fs::write(&p, b).unwrap();
        Scene::load(&p).is_ok()
    });
    eprintln!("scene-gz: {r:?}");
    assert!(r.accepted >= 1);
}

#[test]
fn fuzz_episode_reader() {
    let mut set = EpisodeSet::load(datasets().join("episodes/val.json.gz")).unwrap();
    set.episodes.truncate(3);
    let keys: std::collections::BTreeSet<String> =
        set.episodes.iter().map(|e| e.goals_key()).collect();
    set.goals_by_category.retain(|k, _| keys.contains(k));
    for g in set.goals_by_category.values_mut() {
        for o in g.iter_mut() {
            o.view_points.truncate(3);
        }
    }
    let seed = set.to_json_string().into_bytes();
    let r = fuzz::run("episodes-json", &[seed], true, 100, |b| {
        let Ok(text) = std::str::from_utf8(b) else {
            return false;
        };
        let Ok(s) = EpisodeSet::from_json_str(text, "fuzz.json") else {
            return false;
        };
        for e in &s.episodes {
            let _ = s.task(e);
        }
        true
    });
    eprintln!("episodes-json: {r:?}");
    assert!(r.accepted >= 1);
}
