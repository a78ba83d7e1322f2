//! Training-step throughput of the hierarchical map predictor on the CPU
//! backend: 64 × 64 crops, batch 8, at w = 1 and w = 0.25 (forward in train
//! mode, loss, backward, Adam step). Prints samples/s and the process's peak
//! resident memory (VmHWM).
//!
//! Run: `cargo bench -p l2m-nn --bench train_step` (optional args: widths, e.g. `-- 0.25`).

use std::sync::Arc;
use std::time::Instant;

use l2m_nn::backend::{Backend, CeOptions};
use l2m_nn::cpu::CpuBackend;
use l2m_nn::model::{Architecture, Model, ModelConfig};
use l2m_nn::optim::{Adam, AdamConfig};
use l2m_nn::rng::SplitMix64;
use l2m_nn::{Labels, Tensor};

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).map(|l| {
                l.split_whitespace()
                    .nth(1)
                    .unwrap_or("0")
                    .parse::<f64>()
                    .unwrap_or(0.0)
            })
        })
        .unwrap_or(0.0)
        / 1024.0
}

fn main() {
    let widths: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let widths = if widths.is_empty() {
        vec![0.25, 1.0]
    } else {
        widths
    };
    let (b, s) = (8, 64);
    let mut rng = SplitMix64::new(3);
    let occ = Tensor::new(
        &[b, 3, s, s],
        (0..b * 3 * s * s).map(|_| rng.uniform() as f32).collect(),
    )
    .unwrap();
    let segm = Tensor::new(
        &[b, 27, s, s],
        (0..b * 27 * s * s).map(|_| rng.uniform() as f32).collect(),
    )
    .unwrap();
    let y_occ = Labels::new(
        &[b, s, s],
        (0..b * s * s).map(|_| rng.below(3) as i64).collect(),
    )
    .unwrap();
    let y_sem = Labels::new(
        &[b, s, s],
        (0..b * s * s).map(|_| rng.below(27) as i64).collect(),
    )
    .unwrap();
    for (w, sample_parallel) in widths.iter().flat_map(|&w| [(w, true), (w, false)]) {
        let be: Arc<dyn Backend> =
            Arc::new(CpuBackend::new().with_sample_parallel(sample_parallel));
        let cfg = ModelConfig {
            arch: Architecture::Hierarchical {
                n_occ: 3,
                n_sem: 27,
            },
            width: w,
        };
        let mut model = Model::new(cfg, 1, be).unwrap();
        let mut opt = Adam::new(AdamConfig::default());
        let inputs = [occ.clone(), segm.clone()];
        let targets = [y_occ.clone(), y_sem.clone()];
        let step = |model: &mut Model, opt: &mut Adam| {
            model
                .train_step(&inputs, &targets, &CeOptions::default(), opt)
                .unwrap()
        };
        step(&mut model, &mut opt); // warm-up (scratch allocation)
        let steps = if w >= 0.5 { 3 } else { 10 };
        let t0 = Instant::now();
        for _ in 0..steps {
            step(&mut model, &mut opt);
        }
        let dt = t0.elapsed().as_secs_f64() / steps as f64;
        println!(
            "hierarchical w={w} ({}): {:.1} ms/step, {:.2} samples/s (batch {b}, {s}x{s}), peak RSS {:.0} MiB",
            if sample_parallel {
                "default: small convs split the batch"
            } else {
                "threaded GEMMs only"
            },
            dt * 1e3,
            b as f64 / dt,
            peak_rss_mib()
        );
    }
}
