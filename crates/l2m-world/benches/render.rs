//! Rendering throughput on generated houses.
//!
//! Run with `cargo bench -p l2m-world --bench render`. For each resolution
//! (256 x 256 and 128 x 128, 90 degrees HFOV, RGB + depth + semantics) it
//! renders frames from poses spread over the navigable floor of three
//! generated houses, first on all cores and then on one thread, and prints
//! frames per second. Plain
//! `std::time::Instant` timing, no statistics crate.

use std::f32::consts::PI;
use std::time::Instant;

use l2m_core::{CameraIntrinsics, Pose2, Rng};
use l2m_world::agent::{AgentConfig, CollisionWorld};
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

fn main() {
    let frames_per_house = 60;
    let houses: Vec<_> = (0..3u64)
        .map(|s| generate_house(&format!("bench_{s}"), 1000 + s, &HouseConfig::default()))
        .collect();
    for h in &houses {
        println!(
            "house {}: {} rooms, {} solids",
            h.name,
            h.rooms.len(),
            h.solids.len()
        );
    }
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("available threads: {all}");
    for (size, threads) in [(256usize, 0usize), (128, 0), (256, 1), (128, 1)] {
        let camera = CameraIntrinsics::default().with_size(size, size);
        let opts = RenderOptions {
            threads,
            ..RenderOptions::default()
        };
        let mut frames = 0usize;
        let mut secs = 0.0f64;
        for (i, h) in houses.iter().enumerate() {
            let r = Renderer::new(h);
            let ps = poses(h, frames_per_house, 7 + i as u64);
            // Warm-up frame.
            if let Some(p) = ps.first() {
                std::hint::black_box(r.render(p, &camera, &opts));
            }
            let t = Instant::now();
            for p in &ps {
                std::hint::black_box(r.render(p, &camera, &opts));
            }
            secs += t.elapsed().as_secs_f64();
            frames += ps.len();
        }
        let used = if threads == 0 { all } else { threads };
        println!(
            "render {size}x{size} (rgb + depth + semantic), {used} thread(s): {frames} frames in {secs:.3} s = {:.1} frames/s",
            frames as f64 / secs.max(1e-9)
        );
    }
}
