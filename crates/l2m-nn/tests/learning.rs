//! A real learning test: a small map-predictor UNet (w = 0.125, fixed seed)
//! learns a synthetic segmentation task, on the CPU backend and on the wgpu
//! backend.
//!
//! Task: 32×32 images, 3 channels of uniform noise in [0, 0.5); a few random
//! squares of class 1 add +0.5 to channel 0 and of class 2 add +0.5 to
//! channel 1 (squares may overlap, the later one wins); everything else is
//! class 0. The class is therefore not readable from a single channel value
//! alone (noise overlaps), but it is from the local neighbourhood. The untrained
//! model (and the majority class) gets about 75 %; we require ≥ 95 %
//! eval-mode pixel accuracy on a fresh batch after at most 150 Adam steps.

use std::sync::Arc;

use l2m_nn::backend::{Backend, CeOptions};
use l2m_nn::cpu::CpuBackend;
use l2m_nn::model::{Architecture, Model, ModelConfig};
use l2m_nn::optim::{Adam, AdamConfig};
use l2m_nn::rng::SplitMix64;
use l2m_nn::{Labels, Tensor};

const S: usize = 32;

fn batch(rng: &mut SplitMix64, b: usize) -> (Tensor, Labels) {
    let mut x = vec![0.0f32; b * 3 * S * S];
    let mut y = vec![0i64; b * S * S];
    for v in &mut x {
        *v = 0.5 * rng.uniform() as f32;
    }
    for i in 0..b {
        for _ in 0..4 {
            let cls = 1 + rng.below(2) as usize;
            let side = 5 + rng.below(8) as usize;
            let (r0, c0) = (
                rng.below((S - side) as u64) as usize,
                rng.below((S - side) as u64) as usize,
            );
            for r in r0..r0 + side {
                for c in c0..c0 + side {
                    y[(i * S + r) * S + c] = cls as i64;
                }
            }
        }
        for r in 0..S {
            for c in 0..S {
                let cls = y[(i * S + r) * S + c] as usize;
                if cls > 0 {
                    x[((i * 3 + cls - 1) * S + r) * S + c] += 0.5;
                }
            }
        }
    }
    (
        Tensor::new(&[b, 3, S, S], x).unwrap(),
        Labels::new(&[b, S, S], y).unwrap(),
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

fn learns(be: Arc<dyn Backend>) {
    let cfg = ModelConfig {
        arch: Architecture::ResnetUnetBlock { n_in: 3, n_out: 3 },
        width: 0.125,
    };
    let mut model = Model::new(cfg, 2024, be).unwrap();
    let mut opt = Adam::new(AdamConfig {
        lr: 2e-3,
        ..AdamConfig::default()
    });
    let mut data = SplitMix64::new(1);
    let (xt, yt) = batch(&mut SplitMix64::new(777), 8);
    let before = accuracy(&model.predict(std::slice::from_ref(&xt)).unwrap()[0], &yt);
    let mut first_loss = None;
    let mut reached = None;
    for step in 1..=150 {
        let (x, y) = batch(&mut data, 4);
        let loss = model
            .train_step(&[x], &[y], &CeOptions::default(), &mut opt)
            .unwrap();
        first_loss.get_or_insert(loss);
        if step % 25 == 0 {
            let acc = accuracy(&model.predict(std::slice::from_ref(&xt)).unwrap()[0], &yt);
            println!("step {step}: train loss {loss:.4}, eval accuracy {acc:.4}");
            if acc >= 0.95 {
                reached = Some((step, acc));
                break;
            }
        }
    }
    let (step, acc) = reached.unwrap_or_else(|| {
        panic!("did not reach 95 % eval accuracy in 150 steps (started at {before:.3})")
    });
    println!(
        "reached {acc:.4} at step {step} (initial accuracy {before:.4}, first loss {:.4})",
        first_loss.unwrap()
    );
}

#[test]
fn small_unet_learns_synthetic_segmentation() {
    learns(Arc::new(CpuBackend::new()));
}

/// The same run on the wgpu backend (lavapipe where there is no GPU): it
/// reached 98 % at step 50 like the CPU run, in about 100 s on lavapipe, so
/// it is opt-in: `cargo test -p l2m-nn --test learning -- --ignored`.
/// Skipped without an adapter unless `L2M_REQUIRE_GPU_ADAPTER=1`.
#[test]
#[ignore = "about 100 s on lavapipe; run with --ignored"]
fn small_unet_learns_synthetic_segmentation_on_gpu() {
    match l2m_nn::gpu_backend::GpuBackend::new() {
        Ok(g) => learns(Arc::new(g)),
        Err(e) => {
            if std::env::var("L2M_REQUIRE_GPU_ADAPTER").as_deref() == Ok("1") {
                panic!("L2M_REQUIRE_GPU_ADAPTER=1 but no GPU adapter: {e}");
            }
            eprintln!("no GPU adapter ({e})\nSKIPPED: no GPU adapter");
        }
    }
}
