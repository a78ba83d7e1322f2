//! Colour alone must not give the class (WORLD.md, issue 21): a lookup table
//! from 4-bit-per-channel colour to the most frequent class, fitted on half
//! of a set of validation frames, labels the other half. Object-class mIoU
//! is the mean IoU over the classes that are objects (not void, floor or
//! wall) present in the held-out half.

#![allow(clippy::unwrap_used)] // test code may unwrap

use std::f32::consts::PI;

use l2m_core::{CameraIntrinsics, Pose2, Rng, SemanticClass};
use l2m_world::sets::{Split, World, generate_world_scene};
use l2m_world::{AgentConfig, CollisionWorld, RenderOptions, Renderer};

/// `(rgb, labels)` of `n` frames at random free poses, 128 x 128, spread
/// over the first `houses` houses of the world's validation set.
fn frames(world: World, houses: usize, n: usize) -> Vec<(Vec<u8>, Vec<u8>)> {
    let cam = CameraIntrinsics::default().with_size(128, 128);
    let opts = RenderOptions {
        threads: 1,
        ..RenderOptions::default()
    };
    let mut rng = Rng::new(0x4C55_5400);
    let mut out = Vec::new();
    for h in 0..houses {
        let scene = generate_world_scene(world, Split::Val, h);
        let r = Renderer::new(&scene);
        let cw = CollisionWorld::new(&scene, &AgentConfig::default());
        let per = n.div_ceil(houses);
        let mut k = 0;
        let mut tries = 0;
        while k < per && tries < 100 * per {
            tries += 1;
            let Some(room) = rng.choose(&scene.rooms) else {
                break;
            };
            let p = glam::Vec2::new(
                rng.range_f32(room.min[0], room.max[0]),
                rng.range_f32(room.min[1], room.max[1]),
            );
            if !cw.fits(p) {
                continue;
            }
            let o = r.render(&Pose2::new(p.x, p.y, rng.range_f32(-PI, PI)), &cam, &opts);
            out.push((o.rgb.data, o.semantic.unwrap().data));
            k += 1;
        }
    }
    out.truncate(n);
    out
}

fn object_class(c: u8) -> bool {
    ![
        SemanticClass::Void,
        SemanticClass::FreeSpace,
        SemanticClass::Structure,
    ]
    .iter()
    .any(|x| x.index() == c as usize)
}

/// (pixel accuracy, object-class mIoU) of the lookup table fitted on the
/// even frames, on the odd frames.
fn lut_scores(frames: &[(Vec<u8>, Vec<u8>)]) -> (f64, f64) {
    let key = |rgb: &[u8], i: usize| {
        ((rgb[3 * i] as usize >> 4) << 8)
            | ((rgb[3 * i + 1] as usize >> 4) << 4)
            | (rgb[3 * i + 2] as usize >> 4)
    };
    let mut counts = vec![[0u32; 27]; 4096];
    for (rgb, lab) in frames.iter().step_by(2) {
        for (i, &l) in lab.iter().enumerate() {
            counts[key(rgb, i)][l as usize] += 1;
        }
    }
    let lut: Vec<u8> = counts
        .iter()
        .map(|c| {
            (0..27)
                .max_by_key(|&k| (c[k], std::cmp::Reverse(k)))
                .unwrap_or(0) as u8
        })
        .collect();
    let mut inter = [0u64; 27];
    let mut union = [0u64; 27];
    let mut present = [false; 27];
    let (mut right, mut total) = (0u64, 0u64);
    for (rgb, lab) in frames.iter().skip(1).step_by(2) {
        for (i, &l) in lab.iter().enumerate() {
            let p = lut[key(rgb, i)];
            total += 1;
            present[l as usize] = true;
            if p == l {
                right += 1;
                inter[l as usize] += 1;
                union[l as usize] += 1;
            } else {
                union[l as usize] += 1;
                union[p as usize] += 1;
            }
        }
    }
    let ious: Vec<f64> = (0..27u8)
        .filter(|&c| present[c as usize] && object_class(c))
        .map(|c| inter[c as usize] as f64 / union[c as usize].max(1) as f64)
        .collect();
    (
        right as f64 / total.max(1) as f64,
        ious.iter().sum::<f64>() / ious.len().max(1) as f64,
    )
}

#[test]
fn colour_alone_fails_on_world_v2_and_worked_on_v1() {
    let v2 = lut_scores(&frames(World::V2, 40, 240));
    let v1 = lut_scores(&frames(World::V1, 11, 240));
    eprintln!(
        "colour LUT (4 bits per channel, 120 frames fitted, 120 scored): world v1 accuracy {:.1} %, object-class mIoU {:.1} %; world v2 accuracy {:.1} %, object-class mIoU {:.1} %",
        100.0 * v1.0,
        100.0 * v1.1,
        100.0 * v2.0,
        100.0 * v2.1
    );
    // The check can fail: on world v1 colour gives the class.
    assert!(v1.1 > 0.5, "world v1 mIoU {:.3}", v1.1);
    assert!(
        v2.1 <= 0.25,
        "world v2 object-class mIoU {:.3} > 0.25",
        v2.1
    );
}
