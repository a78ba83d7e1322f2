//! Rendering throughput on generated houses (divan).
//!
//! Run with `cargo bench -p l2m-world --bench render`. For each resolution
//! (256 x 256 and 128 x 128, 90 degrees HFOV, RGB + depth + semantics) and
//! thread count (0: all cores, 1) it renders frames from 180 poses spread
//! over the navigable floor of three generated houses, one frame per
//! iteration; divan prints the time per frame and the frames per second
//! (`item/s`). `render` times world-v1 houses, `render_v2` world-v2 houses
//! (materials, per-room ambient and a directional light) in the same run.

use std::cell::Cell;
use std::f32::consts::PI;
use std::sync::LazyLock;

use divan::Bencher;
use divan::counter::ItemsCount;
use l2m_core::{CameraIntrinsics, Pose2, Rng};
use l2m_world::Scene;
use l2m_world::agent::{AgentConfig, CollisionWorld};
use l2m_world::house::v2::generate_house_v2;
use l2m_world::house::{HouseConfig, generate_house};
use l2m_world::render::{RenderOptions, Renderer};

/// Up to `n` poses where the agent fits, drawn uniformly over the rooms.
fn poses(scene: &l2m_world::Scene, n: usize, seed: u64) -> Vec<Pose2> {
    let world = CollisionWorld::new(scene, &AgentConfig::default());
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    let mut tries = 0;
    while out.len() < n && tries < 100 * n {
        tries += 1;
        let Some(room) = rng.choose(&scene.rooms) else {
            break;
        };
        let x = rng.range_f32(room.min[0], room.max[0]);
        let y = rng.range_f32(room.min[1], room.max[1]);
        if world.fits(glam::Vec2::new(x, y)) {
            out.push(Pose2::new(x, y, rng.range_f32(-PI, PI)));
        }
    }
    out
}

/// The three houses and 60 poses in each.
static HOUSES: LazyLock<Vec<(Scene, Vec<Pose2>)>> = LazyLock::new(|| {
    (0..3u64)
        .map(|s| {
            let h = generate_house(&format!("bench_{s}"), 1000 + s, &HouseConfig::default());
            let ps = poses(&h, 60, 7 + s);
            (h, ps)
        })
        .collect()
});

/// Three world-v2 houses and 60 poses in each.
static HOUSES_V2: LazyLock<Vec<(Scene, Vec<Pose2>)>> = LazyLock::new(|| {
    (0..3u64)
        .map(|s| {
            let h = generate_house_v2(&format!("bench_v2_{s}"), 1000 + s, &HouseConfig::default());
            let ps = poses(&h, 60, 7 + s);
            (h, ps)
        })
        .collect()
});

fn main() {
    for (h, ps) in HOUSES.iter().chain(HOUSES_V2.iter()) {
        println!(
            "house {}: {} rooms, {} solids, {} poses",
            h.name,
            h.rooms.len(),
            h.solids.len(),
            ps.len()
        );
    }
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("available threads: {all} (threads = 0 uses them all)");
    divan::main();
}

/// One RGB + depth + semantic frame per iteration, cycling over the poses of
/// the three world-v1 houses.
#[divan::bench(consts = [256, 128], args = [0, 1])]
fn render<const SIZE: usize>(bencher: Bencher, threads: usize) {
    frames_of(bencher, &HOUSES, SIZE, threads);
}

/// The same over the three world-v2 houses (lighting and materials).
#[divan::bench(consts = [256, 128], args = [0, 1])]
fn render_v2<const SIZE: usize>(bencher: Bencher, threads: usize) {
    frames_of(bencher, &HOUSES_V2, SIZE, threads);
}

fn frames_of(bencher: Bencher, houses: &[(Scene, Vec<Pose2>)], size: usize, threads: usize) {
    let camera = CameraIntrinsics::default().with_size(size, size);
    let opts = RenderOptions {
        threads,
        ..RenderOptions::default()
    };
    let renderers: Vec<(Renderer, &[Pose2])> = houses
        .iter()
        .map(|(h, ps)| (Renderer::new(h), ps.as_slice()))
        .collect();
    let frames: Vec<(usize, Pose2)> = renderers
        .iter()
        .enumerate()
        .flat_map(|(i, (_, ps))| ps.iter().map(move |p| (i, *p)))
        .collect();
    let next = Cell::new(0usize);
    bencher.counter(ItemsCount::new(1usize)).bench_local(|| {
        let k = next.get();
        next.set((k + 1) % frames.len());
        let (i, p) = frames[k];
        renderers[i].0.render(&p, &camera, &opts)
    });
}
