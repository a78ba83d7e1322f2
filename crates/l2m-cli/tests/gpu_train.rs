//! `train-segmenter`, `train` and `finetune` with `--device gpu` (the wgpu
//! backend, tensors on the device) on a tiny dataset from `l2m collect`:
//! each run's loss per epoch (its summary line) must match the same
//! command's `--device cpu` run within 1e-3 relative, the model fixtures'
//! tolerance, and the weights it writes must load.
//!
//! The runs use `--lr 1e-4`. Adam scales each parameter's step to about
//! `lr` whatever its gradient's size, so a gradient component that is
//! nearly zero (rounding noise, which differs between the devices) still
//! moves its weight by ±lr with the noise's sign: the two curves part in
//! proportion to the learning rate (measured on this data: 1.7e-3 after 6
//! steps at the small preset's 1e-3, 4e-5 at 2e-5), not because either
//! device computes a step wrongly (the first step's losses agree to 1e-6).
//!
//! Without an adapter the test prints `SKIPPED: no GPU adapter` and
//! passes, and FAILS when `L2M_REQUIRE_GPU_ADAPTER=1`.

#![allow(clippy::unwrap_used)] // test code may unwrap

use std::path::{Path, PathBuf};
use std::process::Command;

fn adapter() -> bool {
    match l2m_nn::gpu_backend::GpuBackend::new() {
        Ok(_) => true,
        Err(e) => {
            l2m_nn::gpu_backend::skip_without_adapter(&e);
            false
        }
    }
}

fn l2m(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_l2m"))
        .args(args)
        .output()
        .expect("run l2m");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        out.status.success(),
        "l2m {} failed:\n{stderr}",
        args.join(" ")
    );
    stderr
}

/// The losses of the summary line `… train loss per epoch [a, b, …]`.
fn curve(stderr: &str, prefix: &str) -> Vec<f64> {
    let line = stderr
        .lines()
        .find(|l| l.starts_with(prefix) && l.contains("train loss per epoch ["))
        .unwrap_or_else(|| panic!("no `{prefix}` summary line in:\n{stderr}"));
    let inside = line
        .split_once("train loss per epoch [")
        .and_then(|(_, r)| r.split_once(']'))
        .unwrap()
        .0;
    inside
        .split(", ")
        .map(|v| v.parse().unwrap_or_else(|_| panic!("loss `{v}` in {line}")))
        .collect()
}

fn same_curve(what: &str, cpu: &[f64], gpu: &[f64], epochs: usize) {
    println!("{what}: cpu {cpu:?}\n{what}: gpu {gpu:?}");
    assert_eq!(cpu.len(), epochs, "{what}: epochs on the CPU");
    assert_eq!(gpu.len(), epochs, "{what}: epochs on the GPU");
    for (e, (a, b)) in cpu.iter().zip(gpu).enumerate() {
        let rel = (a - b).abs() / a.abs().max(1e-9);
        assert!(
            rel <= 1e-3,
            "{what}: epoch {} loss {b} on the GPU vs {a} on the CPU ({rel:.2e} apart)",
            e + 1
        );
    }
}

fn p(d: &Path) -> &str {
    d.to_str().unwrap()
}

#[test]
fn gpu_training_follows_the_cpu_loss_curve() {
    if !adapter() {
        return;
    }
    let dir: PathBuf =
        std::env::temp_dir().join(format!("l2m-cli-gpu-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let data = dir.join("train.mcap");
    l2m(&[
        "collect",
        "--split",
        "train",
        "--max-scenes",
        "1",
        "--sequences-per-scene",
        "2",
        "--steps",
        "2",
        "--out",
        p(&data),
    ]);
    let lr = ["--lr", "1e-4"];
    let run = |cmd: &str, out: &Path, device: &str, extra: &[&str]| {
        let mut a = vec![cmd, "--data", p(&data), "--out", p(out), "--device", device];
        a.extend_from_slice(&lr);
        a.extend_from_slice(extra);
        l2m(&a)
    };
    // The segmenter: 2 epochs of one step (2 sequences, every 5th frame).
    let (seg_cpu, seg_gpu) = (dir.join("seg_cpu"), dir.join("seg_gpu"));
    let c = curve(
        &run("train-segmenter", &seg_cpu, "cpu", &["--epochs", "2"]),
        "segmenter",
    );
    let g = curve(
        &run("train-segmenter", &seg_gpu, "gpu", &["--epochs", "2"]),
        "segmenter",
    );
    same_curve("segmenter", &c, &g, 2);
    // One small-preset member: 3 epochs of one step, the inputs projected
    // with the CPU's segmenter (on each run's device).
    let member = [
        "--segmenter",
        p(&seg_cpu),
        "--members",
        "1",
        "--epochs",
        "3",
        "--batch-sequences",
        "2",
    ];
    let (m_cpu, m_gpu) = (dir.join("m_cpu"), dir.join("m_gpu"));
    let c = curve(&run("train", &m_cpu, "cpu", &member), "member 0");
    let g = curve(&run("train", &m_gpu, "gpu", &member), "member 0");
    same_curve("member", &c, &g, 3);
    // Fine-tuning the CPU's member: 2 epochs.
    let ft = [
        "--from",
        p(&m_cpu),
        "--segmenter",
        p(&seg_cpu),
        "--epochs",
        "2",
        "--batch-sequences",
        "2",
    ];
    let (f_cpu, f_gpu) = (dir.join("f_cpu"), dir.join("f_gpu"));
    let c = curve(&run("finetune", &f_cpu, "cpu", &ft), "member 0");
    let g = curve(&run("finetune", &f_gpu, "gpu", &ft), "member 0");
    same_curve("finetune", &c, &g, 2);
    // What the GPU runs wrote loads as an ensemble on the CPU.
    let cpu = l2m_nn::backend_for(l2m_nn::Device::Cpu).unwrap();
    for d in [&m_gpu, &f_gpu] {
        l2m_ensemble::Ensemble::load(d, cpu.clone())
            .unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    }
    l2m_ensemble::ImageSegmenter::load(&seg_gpu, cpu).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
