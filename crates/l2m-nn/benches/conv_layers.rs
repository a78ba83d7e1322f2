//! Forward and backward time of the large convolutions of the map-predictor
//! UNet (w = 1, 64 × 64 input, batch 8) under each CPU lowering and
//! threading mode, as GFLOP/s of wall time and per CPU-second (FLOPs = 2·Co·Ho·Wo·Ci·k² per sample for the
//! forward, twice that for the backward with dx; for Winograd these are
//! effective figures, the direct sum's FLOPs over Winograd's time). The minimum over
//! repetitions is reported, so a shared machine biases it less.
//!
//! Run: `cargo bench -p l2m-nn --bench conv_layers -- [repetitions] [--width w]`
//! (`--width` scales the channel counts as the models' width factor does).
//! `--members` instead times the wide layers of the small preset's members
//! (w = 1/8, batch 20, 27 segmentation channels) and the convolutions their
//! input gradients run as (dy with the flipped, transposed kernel), where
//! `Auto` chooses between implicit GEMM and im2col by channel counts.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::time::Instant;

use l2m_nn::Tensor;
use l2m_nn::backend::{Backend, ConvParams};
use l2m_nn::cpu::{ConvAlgo, CpuBackend};
use l2m_nn::rng::SplitMix64;

/// Process CPU time (user + system) in seconds, from `/proc/self/stat`
/// (clock ticks of 10 ms; callers measure over many repetitions).
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = s.rsplit_once(')').map_or("", |r| r.1);
    let f: Vec<f64> = rest
        .split_whitespace()
        .skip(11)
        .take(2)
        .filter_map(|v| v.parse().ok())
        .collect();
    f.iter().sum::<f64>() / 100.0
}

/// (minimum wall time of one call, CPU time per call) over at least `reps`
/// calls and 0.5 s.
fn min_time(reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    f();
    let (c0, t0) = (cpu_seconds(), Instant::now());
    let (mut best, mut n) = (f64::INFINITY, 0);
    while n < reps || t0.elapsed().as_secs_f64() < 0.5 {
        let t = Instant::now();
        f();
        best = best.min(t.elapsed().as_secs_f64());
        n += 1;
    }
    (best, (cpu_seconds() - c0) / n as f64)
}

fn randn(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
    let n = shape.iter().product();
    Tensor::new(shape, (0..n).map(|_| rng.normal() as f32).collect()).unwrap()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let reps: usize = args
        .iter()
        .enumerate()
        .filter(|(i, _)| *i == 0 || args[i - 1] != "--width")
        .find_map(|(_, a)| a.parse().ok())
        .unwrap_or(5);
    // `--width w` scales every channel count as the models do: max(1, round(c·w)).
    let width: f64 = args
        .iter()
        .position(|a| a == "--width")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(1.0);
    let members = args.iter().any(|a| a == "--members");
    let scale = |c: usize| {
        if members {
            c
        } else {
            ((c as f64 * width).round() as usize).max(1)
        }
    };
    let batch = if members { 20 } else { 8 };
    // (name, c_in, c_out, k, stride, pad, input H = W)
    let shapes: &[(&str, usize, usize, usize, usize, usize, usize)] = if members {
        &[
            ("unet2 stem (7x7 s2)", 30, 8, 7, 2, 3, 64),
            ("stem dx (its phases)", 8, 120, 4, 1, 3, 32),
            ("unet2 orig_size0", 30, 8, 3, 1, 1, 64),
            ("orig_size0 dx", 8, 30, 3, 1, 1, 64),
            ("orig_size2", 24, 8, 3, 1, 1, 64),
            ("orig_size2 dx", 8, 24, 3, 1, 1, 64),
            ("orig_size1", 8, 8, 3, 1, 1, 64),
            ("conv_up0", 40, 16, 3, 1, 1, 32),
            ("conv_up0 dx", 16, 40, 3, 1, 1, 32),
            ("unet1 stem dx", 8, 12, 4, 1, 3, 32),
        ]
    } else {
        &[
            ("conv_original_size1", 64, 64, 3, 1, 1, 64),
            ("conv_original_size2", 192, 64, 3, 1, 1, 64),
            ("conv_up0", 320, 128, 3, 1, 1, 32),
            ("conv_up1", 320, 256, 3, 1, 1, 16),
            ("conv_up2", 384, 256, 3, 1, 1, 8),
            ("layer1 block conv", 64, 64, 3, 1, 1, 16),
            ("layer3 block conv", 256, 256, 3, 1, 1, 4),
        ]
    };
    let configs: [(&str, CpuBackend); 5] = [
        ("auto", CpuBackend::new()),
        ("winograd", CpuBackend::with_conv_algo(ConvAlgo::Winograd)),
        ("im2col", CpuBackend::with_conv_algo(ConvAlgo::Im2col)),
        ("implicit", CpuBackend::with_conv_algo(ConvAlgo::Implicit)),
        (
            "auto/threaded-gemm",
            CpuBackend::new().with_sample_parallel(false),
        ),
    ];
    println!(
        "threads: {}, batch {batch}, min of {reps}, {}",
        rayon::current_num_threads(),
        if members {
            "the small members' layers".to_string()
        } else {
            format!("width {width}")
        }
    );
    println!(
        "{:<22} {:<20} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "layer", "config", "fwd ms", "GF/s", "GF/cpu-s", "bwd ms", "GF/s", "GF/cpu-s"
    );
    let mut rng = SplitMix64::new(7);
    for &(name, ci, co, k, s, p, hw) in shapes {
        let (ci, co) = (scale(ci), scale(co));
        let x = randn(&[batch, ci, hw, hw], &mut rng);
        let w = randn(&[co, ci, k, k], &mut rng);
        let cp = ConvParams {
            stride: s,
            padding: p,
        };
        let ho = cp.out_len(hw, k).unwrap();
        let dy = randn(&[batch, co, ho, ho], &mut rng);
        let flops = 2.0 * (batch * co * ho * ho * ci * k * k) as f64;
        for (cname, be) in &configs {
            let (tf, cf) = min_time(reps, || {
                be.conv2d(&x, &w, None, cp).unwrap();
            });
            let (tb, cb) = min_time(reps, || {
                be.conv2d_backward(&x, &w, &dy, cp, false, true).unwrap();
            });
            println!(
                "{name:<22} {cname:<20} {:>8.2} {:>8.1} {:>8.1} {:>8.2} {:>8.1} {:>8.1}",
                tf * 1e3,
                flops / tf / 1e9,
                flops / cf / 1e9,
                tb * 1e3,
                2.0 * flops / tb / 1e9,
                2.0 * flops / cb / 1e9
            );
        }
    }
}
