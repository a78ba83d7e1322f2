//! Device-resident tensors of the wgpu backend: what a training step moves
//! between host and device, counted by the context, and the step's result
//! against the CPU reference.
//!
//! A training step of the hierarchical map predictor and of the segmenter
//! must upload only its batch (inputs and targets) and read back only the
//! loss (4 bytes); the first step also uploads the parameters and the
//! optimiser's zero moments once. The host-resident mode
//! ([`GpuBackend::host_resident`], the backend before residency) moves every
//! op's operands and results instead.
//!
//! Without an adapter the tests print `SKIPPED: no GPU adapter` and pass,
//! and FAIL when `L2M_REQUIRE_GPU_ADAPTER=1`.

#![allow(clippy::unwrap_used, non_snake_case)] // test code may unwrap; B, S as in the formulas

mod common;
use common::adapter;

use std::sync::Arc;

use l2m_nn::backend::{Backend, CeOptions};
use l2m_nn::gpu::Transfers;
use l2m_nn::gpu_backend::GpuBackend;
use l2m_nn::model::{Architecture, Model, ModelConfig};
use l2m_nn::optim::{Adam, AdamConfig};
use l2m_nn::rng::SplitMix64;
use l2m_nn::{Labels, Tensor, backend_for};

/// The batch of the transfer test (any size gives the same counts).
const SMALL: (usize, usize) = (2, 32);
/// The batch of the loss-curve test: 4 crops of 64², so that the deepest
/// batch norms (2 × 2 there) see 16 values a channel. With 2 crops of 32²
/// they see 2, where x̂ = (x − μ)/σ amplifies rounding and the CPU's and the
/// GPU's gradients part by tens of percent after a few layers.
const CURVE: (usize, usize) = (4, 64);

fn hierarchical() -> ModelConfig {
    ModelConfig {
        arch: Architecture::Hierarchical {
            n_occ: 3,
            n_sem: 27,
            segm_channels: 1,
        },
        width: 0.125,
    }
}

fn segmenter() -> ModelConfig {
    ModelConfig {
        arch: Architecture::ResnetUnet { n_in: 3, n_out: 27 },
        width: 0.125,
    }
}

/// A seeded batch for `cfg`: inputs and one target per output.
fn batch(cfg: &ModelConfig, (b, s): (usize, usize), seed: u64) -> (Vec<Tensor>, Vec<Labels>) {
    let (B, S) = (b, s);
    let mut rng = SplitMix64::new(seed);
    let mut t = |c: usize| {
        let v = (0..B * c * S * S).map(|_| rng.normal() as f32).collect();
        Tensor::new(&[B, c, S, S], v).unwrap()
    };
    let inputs = match cfg.arch {
        Architecture::Hierarchical { .. } => vec![t(3), t(27)],
        _ => vec![t(3)],
    };
    let mut rng = SplitMix64::new(seed ^ 0x5eed);
    let mut y = |c: usize| {
        let v = (0..B * S * S)
            .map(|_| (rng.next_u64() % c as u64) as i64)
            .collect();
        Labels::new(&[B, S, S], v).unwrap()
    };
    let targets = match cfg.arch {
        Architecture::Hierarchical { .. } => vec![y(3), y(27)],
        _ => vec![y(27)],
    };
    (inputs, targets)
}

fn batch_bytes(inputs: &[Tensor], targets: &[Labels]) -> u64 {
    // f32 inputs; targets go up as i32.
    let i: usize = inputs.iter().map(Tensor::len).sum();
    let t: usize = targets.iter().map(|l| l.data().len()).sum();
    4 * (i + t) as u64
}

/// Losses of `steps` training steps and the traffic of the last one.
fn train(
    backend: Arc<dyn Backend>,
    gpu: Option<&GpuBackend>,
    cfg: ModelConfig,
    size: (usize, usize),
    steps: usize,
) -> (Vec<f64>, Transfers, Model, Adam) {
    let mut model = Model::new(cfg, 7, backend).unwrap();
    let mut opt = Adam::new(AdamConfig::default());
    let mut losses = Vec::new();
    let mut last = Transfers::default();
    for s in 0..steps {
        let (x, y) = batch(&cfg, size, 100 + s as u64);
        let before = gpu.map(GpuBackend::transfers).unwrap_or_default();
        let loss = model
            .train_step(&x, &y, &CeOptions::default(), &mut opt)
            .unwrap();
        last = gpu.map(GpuBackend::transfers).unwrap_or_default() - before;
        losses.push(loss);
    }
    (losses, last, model, opt)
}

fn check_step_traffic(cfg: ModelConfig, what: &str) {
    let gpu = Arc::new(GpuBackend::new().unwrap());
    let (_, _, mut model, mut opt) = train(gpu.clone(), Some(&gpu), cfg, SMALL, 2);
    let (x, y) = batch(&cfg, SMALL, 102);
    let (t0, p0) = (gpu.transfers(), gpu.context().pool_stats());
    model
        .train_step(&x, &y, &CeOptions::default(), &mut opt)
        .unwrap();
    let (t, p) = (gpu.transfers() - t0, gpu.context().pool_stats());
    println!("{what}: pool {p0:?} -> {p:?}");
    assert_eq!(
        p.created, p0.created,
        "{what}: a step after the first takes every buffer from the pool"
    );
    assert!(p.reused > p0.reused + 100, "{what}: buffers reused");
    let want = batch_bytes(&x, &y);
    println!("{what}: one step moves {t:?}; the batch is {want} bytes");
    assert_eq!(
        t.upload_bytes, want,
        "{what}: a step uploads its batch only"
    );
    assert_eq!(t.uploads as usize, x.len() + y.len(), "{what}: uploads");
    assert_eq!(
        (t.downloads, t.download_bytes),
        (1, 4),
        "{what}: a step reads back the loss only"
    );
    assert!(t.dispatches > 50, "{what}: the step ran on the device");
    for (name, p, _) in model.params().iter() {
        assert!(p.is_on_device(), "{what}: `{name}` left the device");
    }
}

#[test]
fn a_training_step_moves_the_batch_in_and_the_loss_out() {
    if !adapter() {
        return;
    }
    check_step_traffic(hierarchical(), "hierarchical");
    check_step_traffic(segmenter(), "segmenter");
}

#[test]
fn resident_training_matches_the_cpu_and_the_host_resident_backend() {
    if !adapter() {
        return;
    }
    for cfg in [hierarchical(), segmenter()] {
        let (cpu, _, _, _) = train(
            backend_for(l2m_nn::Device::Cpu).unwrap(),
            None,
            cfg,
            CURVE,
            3,
        );
        let gpu = Arc::new(GpuBackend::new().unwrap());
        let (dev, _, _, _) = train(gpu.clone(), Some(&gpu), cfg, CURVE, 3);
        let host = Arc::new(GpuBackend::host_resident().unwrap());
        let (hr, t_host, _, _) = train(host.clone(), Some(&host), cfg, CURVE, 3);
        println!(
            "{:?}: cpu {cpu:?}\n  resident {dev:?}\n  host-resident {hr:?}",
            cfg.arch
        );
        // The same kernels either way: the same bits.
        assert_eq!(dev, hr, "resident and host-resident losses");
        for (a, b) in cpu.iter().zip(&dev) {
            assert!(
                (a - b).abs() <= 1e-4 * a.abs().max(1.0),
                "loss {b} on the GPU vs {a} on the CPU"
            );
        }
        // The host-resident backend moves every op's tensors.
        assert!(t_host.downloads > 20 && t_host.uploads > 20, "{t_host:?}");
    }
}

#[test]
fn clones_of_a_device_tensor_do_not_see_in_place_writes() {
    if !adapter() {
        return;
    }
    let gpu = GpuBackend::new().unwrap();
    let a = gpu.adopt(Tensor::new(&[4], vec![1.0, 2.0, 3.0, 4.0]).unwrap());
    assert!(a.is_on_device());
    let mut b = a.clone();
    gpu.accumulate(&mut b, &Tensor::full(&[4], 10.0)).unwrap();
    assert_eq!(a.data(), &[1.0, 2.0, 3.0, 4.0]);
    assert_eq!(b.data(), &[11.0, 12.0, 13.0, 14.0]);
    // A read is cached until the next write.
    let before = gpu.transfers();
    assert_eq!(b.data()[0], 11.0);
    assert_eq!((gpu.transfers() - before).downloads, 0);
    gpu.accumulate(&mut b, &a).unwrap();
    assert_eq!(b.data(), &[12.0, 14.0, 16.0, 18.0]);
    // data_mut moves the tensor to the host.
    let mut c = b.clone();
    c.data_mut()[0] = 0.0;
    assert!(!c.is_on_device() && b.is_on_device());
    assert_eq!(b.data()[0], 12.0);
}

#[test]
fn adam_over_all_parameters_is_one_dispatch_and_equals_one_update_each() {
    if !adapter() {
        return;
    }
    use l2m_nn::backend::{AdamItem, AdamStep};
    let gpu = GpuBackend::new().unwrap();
    let mut rng = SplitMix64::new(11);
    let mut rand = |n: usize| {
        let v = (0..n).map(|_| rng.normal() as f32).collect();
        gpu.adopt(Tensor::new(&[n], v).unwrap())
    };
    let sizes = [5usize, 300, 1, 4097];
    let steps = [3u64, 3, 3, 7];
    let g: Vec<Tensor> = sizes.iter().map(|&n| rand(n)).collect();
    let p0: Vec<Tensor> = sizes.iter().map(|&n| rand(n)).collect();
    let m0: Vec<Tensor> = sizes.iter().map(|&n| rand(n)).collect();
    let v0: Vec<Tensor> = sizes
        .iter()
        .map(|&n| gpu.scale(&rand(n), 0.0).unwrap())
        .collect();
    let h = AdamStep {
        lr: 1e-2,
        beta1: 0.5,
        beta2: 0.999,
        eps: 1e-8,
        t: 1,
        weight_decay: 1e-3,
    };
    let (mut p1, mut m1, mut v1) = (p0.clone(), m0.clone(), v0.clone());
    let before = gpu.transfers();
    let items: Vec<AdamItem<'_>> = p1
        .iter_mut()
        .zip(m1.iter_mut())
        .zip(v1.iter_mut())
        .zip(&g)
        .zip(steps)
        .map(|((((p, m), v), g), t)| AdamItem { p, g, m, v, t })
        .collect();
    gpu.adam_update_all(items, h).unwrap();
    let moved = gpu.transfers() - before;
    // One dispatch per distinct step number (3 and 7), nothing moved.
    assert_eq!(
        (moved.dispatches, moved.uploads, moved.downloads),
        (2, 0, 0)
    );
    let (mut p2, mut m2, mut v2) = (p0.clone(), m0.clone(), v0.clone());
    for i in 0..sizes.len() {
        gpu.adam_update(
            &mut p2[i],
            &g[i],
            &mut m2[i],
            &mut v2[i],
            AdamStep { t: steps[i], ..h },
        )
        .unwrap();
    }
    for i in 0..sizes.len() {
        assert_eq!(p1[i].data(), p2[i].data(), "param {i}");
        assert_eq!(m1[i].data(), m2[i].data(), "m {i}");
        assert_eq!(v1[i].data(), v2[i].data(), "v {i}");
        // The originals were not written through (copy on write).
        assert_ne!(p1[i].data(), p0[i].data(), "param {i} moved");
    }
}
