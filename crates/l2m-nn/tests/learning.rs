//! A real learning test: a small map-predictor UNet (fixed seeds) learns a
//! synthetic segmentation task, on the CPU backend and on the wgpu backend.
//!
//! Task: S×S images, 3 channels of uniform noise in [0, 0.5); a few random
//! squares of class 1 add +0.5 to channel 0 and of class 2 add +0.5 to
//! channel 1 (squares may overlap, the later one wins); everything else is
//! class 0. The class is therefore not readable from a single channel value
//! alone (noise overlaps), but it is from the local neighbourhood.
//!
//! Each run states its accuracy threshold and checks, on the held-out batch,
//! that the majority-class rate (what a model that ignores its input can at
//! best reach) and the untrained model's accuracy both stay at least 10
//! points below it, so the threshold can only be met by learning.
//! - [`FULL`]: 32×32, w = 0.125, batch 4: ≥ 95 % eval-mode pixel accuracy on
//!   a fresh batch within 150 Adam steps (the majority class is about 75 %).
//!   CPU by default; on the GPU opt-in (about 100 s on lavapipe).
//! - [`CI`]: 16×16, w = 0.0625, batch 2: ≥ 90 % within 60 steps, on both
//!   backends by default (sized for lavapipe).

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::sync::Arc;

use l2m_nn::backend::{Backend, CeOptions};
use l2m_nn::cpu::CpuBackend;
use l2m_nn::model::{Architecture, Model, ModelConfig};
use l2m_nn::optim::{Adam, AdamConfig};
use l2m_nn::rng::SplitMix64;
use l2m_nn::{Labels, Tensor};

/// One learning run: task size, model width, optimisation budget, target.
struct Setup {
    /// Image side S.
    size: usize,
    /// Squares per image.
    squares: usize,
    /// Square sides are drawn from `min_side .. min_side + side_range`.
    min_side: usize,
    side_range: usize,
    /// Model width factor.
    width: f64,
    /// Training batch size.
    batch: usize,
    /// Held-out batch size.
    test_batch: usize,
    /// Adam learning rate.
    lr: f32,
    /// At most this many steps.
    max_steps: usize,
    /// Evaluate every this many steps.
    eval_every: usize,
    /// Required eval-mode pixel accuracy on the held-out batch.
    threshold: f64,
}

/// The original run (32×32).
const FULL: Setup = Setup {
    size: 32,
    squares: 4,
    min_side: 5,
    side_range: 8,
    width: 0.125,
    batch: 4,
    test_batch: 8,
    lr: 2e-3,
    max_steps: 150,
    eval_every: 25,
    threshold: 0.95,
};

/// The CI-sized run (16×16), cheap enough for lavapipe.
const CI: Setup = Setup {
    size: 16,
    squares: 4,
    min_side: 4,
    side_range: 5,
    width: 0.0625,
    batch: 2,
    test_batch: 8,
    lr: 4e-3,
    max_steps: 60,
    eval_every: 10,
    threshold: 0.90,
};

fn batch(s: &Setup, rng: &mut SplitMix64, b: usize) -> (Tensor, Labels) {
    let n = s.size;
    let mut x = vec![0.0f32; b * 3 * n * n];
    let mut y = vec![0i64; b * n * n];
    for v in &mut x {
        *v = 0.5 * rng.uniform() as f32;
    }
    for i in 0..b {
        for _ in 0..s.squares {
            let cls = 1 + rng.below(2) as usize;
            let side = s.min_side + rng.below(s.side_range as u64) as usize;
            let (r0, c0) = (
                rng.below((n - side) as u64) as usize,
                rng.below((n - side) as u64) as usize,
            );
            for r in r0..r0 + side {
                for c in c0..c0 + side {
                    y[(i * n + r) * n + c] = cls as i64;
                }
            }
        }
        for r in 0..n {
            for c in 0..n {
                let cls = y[(i * n + r) * n + c] as usize;
                if cls > 0 {
                    x[((i * 3 + cls - 1) * n + r) * n + c] += 0.5;
                }
            }
        }
    }
    (
        Tensor::new(&[b, 3, n, n], x).unwrap(),
        Labels::new(&[b, n, n], y).unwrap(),
    )
}

fn accuracy(logits: &Tensor, y: &Labels) -> f64 {
    let [b, c, h, w] = logits.dims4("logits").unwrap();
    let mut ok = 0usize;
    for i in 0..b {
        for p in 0..h * w {
            let best = (0..c)
                .max_by(|&a, &d| {
                    logits.data()[(i * c + a) * h * w + p]
                        .total_cmp(&logits.data()[(i * c + d) * h * w + p])
                })
                .unwrap();
            ok += (best as i64 == y.data()[i * h * w + p]) as usize;
        }
    }
    ok as f64 / (b * h * w) as f64
}

/// The share of the most frequent class: the best accuracy of any model that
/// predicts one class everywhere.
fn majority_rate(y: &Labels) -> f64 {
    let mut counts = [0usize; 3];
    for &c in y.data() {
        counts[c as usize] += 1;
    }
    *counts.iter().max().unwrap() as f64 / y.data().len() as f64
}

fn learns(s: &Setup, be: Arc<dyn Backend>) {
    let cfg = ModelConfig {
        arch: Architecture::ResnetUnetBlock { n_in: 3, n_out: 3 },
        width: s.width,
    };
    let mut model = Model::new(cfg, 2024, be).unwrap();
    let mut opt = Adam::new(AdamConfig {
        lr: s.lr,
        ..AdamConfig::default()
    });
    let mut data = SplitMix64::new(1);
    let (xt, yt) = batch(s, &mut SplitMix64::new(777), s.test_batch);
    let majority = majority_rate(&yt);
    let before = accuracy(&model.predict(std::slice::from_ref(&xt)).unwrap()[0], &yt);
    println!(
        "{0}x{0}, w = {1}: majority class {majority:.4}, untrained accuracy {before:.4}, target {2:.2}",
        s.size, s.width, s.threshold
    );
    assert!(
        majority <= s.threshold - 0.1 && before <= s.threshold - 0.1,
        "the threshold {} is too easy: the majority class gets {majority:.3} and the untrained model {before:.3}",
        s.threshold
    );
    let mut first_loss = None;
    let mut reached = None;
    let t0 = std::time::Instant::now();
    for step in 1..=s.max_steps {
        let (x, y) = batch(s, &mut data, s.batch);
        let loss = model
            .train_step(&[x], &[y], &CeOptions::default(), &mut opt)
            .unwrap();
        first_loss.get_or_insert(loss);
        if step % s.eval_every == 0 {
            let acc = accuracy(&model.predict(std::slice::from_ref(&xt)).unwrap()[0], &yt);
            println!(
                "step {step}: train loss {loss:.4}, eval accuracy {acc:.4} [{:.1}s]",
                t0.elapsed().as_secs_f64()
            );
            if acc >= s.threshold {
                reached = Some((step, acc));
                break;
            }
        }
    }
    let (step, acc) = reached.unwrap_or_else(|| {
        panic!(
            "did not reach {:.0} % eval accuracy in {} steps (started at {before:.3})",
            100.0 * s.threshold,
            s.max_steps
        )
    });
    println!(
        "reached {acc:.4} at step {step} (initial accuracy {before:.4}, first loss {:.4})",
        first_loss.unwrap()
    );
}

/// The GPU backend, or `None` (printing `SKIPPED`) without an adapter; panics
/// without one when `L2M_REQUIRE_GPU_ADAPTER=1`.
fn gpu() -> Option<Arc<dyn Backend>> {
    match l2m_nn::gpu_backend::GpuBackend::new() {
        Ok(g) => Some(Arc::new(g)),
        Err(e) => {
            l2m_nn::gpu_backend::skip_without_adapter(&e);
            None
        }
    }
}

#[test]
fn small_unet_learns_synthetic_segmentation() {
    learns(&FULL, Arc::new(CpuBackend::new()));
}

#[test]
fn tiny_unet_learns_synthetic_segmentation() {
    learns(&CI, Arc::new(CpuBackend::new()));
}

/// The CI-sized run on the wgpu backend (lavapipe where there is no GPU).
#[test]
fn tiny_unet_learns_synthetic_segmentation_on_gpu() {
    if let Some(g) = gpu() {
        learns(&CI, g);
    }
}

/// The 32×32 run on the wgpu backend: it reached 98 % at step 50 like the
/// CPU run, in about 100 s on lavapipe, so it is opt-in:
/// `cargo test -p l2m-nn --test learning -- --ignored`.
#[test]
#[ignore = "about 100 s on lavapipe; run with --ignored"]
fn small_unet_learns_synthetic_segmentation_on_gpu() {
    if let Some(g) = gpu() {
        learns(&FULL, g);
    }
}
