//! Training-step throughput of the hierarchical map predictor on the CPU
//! backend: 64 × 64 crops, batch 8, at w = 0.25 and w = 1 (forward in train
//! mode, loss, backward, Adam step). Prints ms/step, samples/s, CPU time
//! per step (all threads) and the process's peak resident memory (VmHWM).
//!
//! With `--torch`, each repetition also runs the PyTorch reference
//! (`benches/torch/train_step.py`, same model, data sizes and optimiser) right
//! after ours, in a child process with the same niceness and thread count,
//! so both sides see the same machine load; the summary gives the median of
//! each side over the repetitions and the ratio torch / ours (> 1: we are
//! faster). The interpreter is `$L2M_TORCH_PYTHON` or `/usr/bin/python3`.
//!
//! Run: `cargo bench -p l2m-nn --bench train_step -- [widths…] [--reps N] [--torch] [--threaded-gemm] [--no-winograd] [--gpu]`
//! (`--threaded-gemm` adds a run with batch splitting off; `--no-winograd`
//! adds a run with the GEMM lowerings only, `ConvAlgo::GemmOnly`; `--gpu` adds the
//! same step on the wgpu backend, 2 steps per repetition, naming the adapter,
//! or says that no adapter exists: once with device-resident tensors and once
//! host-resident (every op uploads its operands and reads its results back,
//! as the backend did at `1bbf0b3`, on this commit's kernels), each with its
//! transfers per step (`benches/gpu_vs_1bbf0b3.sh` runs 1bbf0b3's own binary
//! beside this one);
//! with `--torch` too, PyTorch runs the step on CUDA when it has a CUDA
//! device, or says that it has none).

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

#[path = "common/args.rs"]
mod args;

use std::sync::Arc;
use std::time::Instant;

use l2m_nn::backend::{Backend, CeOptions};
use l2m_nn::cpu::{ConvAlgo, CpuBackend};
use l2m_nn::gpu_backend::GpuBackend;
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

/// Process CPU time (user + system) in seconds, from `/proc/self/stat`
/// (10 ms clock ticks).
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

/// Runs the PyTorch side for width `w` on `device` (`cpu` or `cuda`);
/// returns (ms/step, peak RSS MiB).
fn torch_step_ms(w: f64, threads: usize, device: &str) -> Option<(f64, f64)> {
    let py = std::env::var("L2M_TORCH_PYTHON").unwrap_or_else(|_| "/usr/bin/python3".into());
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/torch/train_step.py");
    let out = std::process::Command::new(py)
        .args([
            script,
            "--threads",
            &threads.to_string(),
            "--widths",
            &w.to_string(),
            "--device",
            device,
        ])
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    if let Some(l) = text.lines().find(|l| l.starts_with("no cuda")) {
        println!("  (PyTorch: {l})");
    }
    let line = text.lines().find(|l| l.contains("ms/step"))?;
    println!("  {line}");
    let num_before = |tag: &str| -> Option<f64> {
        let i = line.find(tag)?;
        line[..i].split_whitespace().last()?.parse().ok()
    };
    Some((num_before(" ms/step")?, num_before(" MiB").unwrap_or(0.0)))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else if v.len() % 2 == 1 {
        v[v.len() / 2]
    } else {
        0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2])
    }
}

/// The wgpu backend for `--gpu`, naming the adapter (or saying there is none).
fn open_gpu(args: &[String]) -> Option<Arc<GpuBackend>> {
    if args.iter().any(|a| a == "--gpu") {
        match l2m_nn::gpu_backend::GpuBackend::new() {
            Ok(g) => {
                let info = g.context().adapter_info();
                println!(
                    "wgpu adapter: {} ({:?}, {:?}, driver {} {})",
                    info.name, info.device_type, info.backend, info.driver, info.driver_info
                );
                Some(Arc::new(g))
            }
            Err(e) => {
                println!("--gpu: no wgpu adapter ({e}); the GPU rows are not measured");
                None
            }
        }
    } else {
        None
    }
}

// Our runs: CPU with batch splitting, CPU with threaded GEMMs only, wgpu.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Mode {
    Split,
    Threaded,
    GemmOnly,
    Gpu,
    GpuHost,
}
impl Mode {
    fn label(self) -> &'static str {
        match self {
            Mode::Split => "default: batch split across threads",
            Mode::Threaded => "threaded GEMMs only",
            Mode::GemmOnly => "batch split, no Winograd",
            Mode::Gpu => "wgpu backend, device-resident",
            Mode::GpuHost => "wgpu backend, host-resident as at 1bbf0b3",
        }
    }
}

/// The summary line of each width's two wgpu runs (and PyTorch on CUDA).
fn gpu_summary(
    widths: &[f64],
    ours: &mut [((f64, Mode), Vec<f64>)],
    torch_gpu: &mut [(f64, Vec<f64>)],
) {
    for (wi, &w) in widths.iter().enumerate() {
        let mut med = |mode: Mode| {
            ours.iter_mut()
                .find(|(k, _)| *k == (w, mode))
                .map(|(_, v)| median(v))
        };
        if let (Some(r), Some(h)) = (med(Mode::Gpu), med(Mode::GpuHost)) {
            let t = median(&mut torch_gpu[wi].1);
            println!(
                "  w={w} wgpu: device-resident {r:.1} ms/step, host-resident {h:.1} ms/step, host/resident {:.2}{}",
                h / r,
                if t.is_finite() {
                    format!("; PyTorch CUDA {t:.1} ms/step, ours/torch {:.2}", r / t)
                } else {
                    String::new()
                }
            );
        }
    }
}

fn main() {
    // Before rayon's pool starts, so its workers share glibc's one arena.
    l2m_nn::cpu::alloc::retain_freed_memory();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let with_torch = args.iter().any(|a| a == "--torch");
    let threaded_too = args.iter().any(|a| a == "--threaded-gemm");
    let gemm_only_too = args.iter().any(|a| a == "--no-winograd");
    let gpu = open_gpu(&args);
    let (reps, widths) = args::reps_and_numbers(&args, 1);
    let widths = if widths.is_empty() {
        vec![0.25, 1.0]
    } else {
        widths
    };
    let threads = rayon::current_num_threads();
    println!("threads: {threads}, repetitions: {reps}");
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
    let mut modes = vec![Mode::Split];
    if threaded_too {
        modes.push(Mode::Threaded);
    }
    if gemm_only_too {
        modes.push(Mode::GemmOnly);
    }
    // The host-resident backend shares the resident one's context (and
    // its compiled pipelines).
    let gpu_host: Option<Arc<GpuBackend>> = gpu
        .as_ref()
        .map(|g| Arc::new(GpuBackend::with_context(g.context_arc().clone(), false)));
    if gpu.is_some() {
        modes.push(Mode::Gpu);
        modes.push(Mode::GpuHost);
    }
    let mut torch_gpu: Vec<(f64, Vec<f64>)> = widths.iter().map(|&w| (w, Vec::new())).collect();
    // (width, mode) -> our ms/step per repetition; width -> torch ms/step.
    let mut ours: Vec<((f64, Mode), Vec<f64>)> = Vec::new();
    let mut torch: Vec<(f64, Vec<f64>)> = widths.iter().map(|&w| (w, Vec::new())).collect();
    // Per width: torch/ours of each repetition's adjacent pair (less
    // sensitive to a machine whose speed drifts than the ratio of medians).
    let mut pair_ratios: Vec<Vec<f64>> = widths.iter().map(|_| Vec::new()).collect();
    for rep in 0..reps {
        for (wi, &w) in widths.iter().enumerate() {
            for &mode in &modes {
                let counted = match mode {
                    Mode::Gpu => gpu.clone(),
                    Mode::GpuHost => gpu_host.clone(),
                    _ => None,
                };
                let be: Arc<dyn Backend> = match (mode, &counted) {
                    (Mode::Gpu | Mode::GpuHost, Some(g)) => g.clone(),
                    (Mode::GemmOnly, _) => Arc::new(CpuBackend::with_conv_algo(ConvAlgo::GemmOnly)),
                    _ => Arc::new(CpuBackend::new().with_sample_parallel(mode != Mode::Threaded)),
                };
                let cfg = ModelConfig {
                    arch: Architecture::Hierarchical {
                        n_occ: 3,
                        n_sem: 27,
                        segm_channels: 1,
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
                let steps = match mode {
                    Mode::Gpu | Mode::GpuHost => 2,
                    _ if w >= 0.5 => 3,
                    _ => 10,
                };
                let moved0 = counted.as_ref().map(|g| g.transfers());
                let (t0, c0) = (Instant::now(), cpu_seconds());
                for _ in 0..steps {
                    step(&mut model, &mut opt);
                }
                if let Some(g) = &counted {
                    // The last step's optimiser update is queued after its loss was read.
                    g.context().synchronize().unwrap();
                }
                let dt = t0.elapsed().as_secs_f64() / steps as f64;
                if let (Some(g), Some(m0)) = (&counted, moved0) {
                    let d = g.transfers() - m0;
                    let n = steps as u64;
                    println!(
                        "rep {rep}: w={w} ({}): per step {} uploads ({:.2} MiB), {} downloads ({:.2} MiB), {} dispatches ({} KiB of kernel parameters)",
                        mode.label(),
                        d.uploads / n,
                        d.upload_bytes as f64 / n as f64 / (1 << 20) as f64,
                        d.downloads / n,
                        d.download_bytes as f64 / n as f64 / (1 << 20) as f64,
                        d.dispatches / n,
                        d.param_bytes / n / 1024
                    );
                }
                let cpu = (cpu_seconds() - c0) / steps as f64;
                println!(
                    "rep {rep}: hierarchical w={w} ({}): {:.1} ms/step, {:.2} samples/s (batch {b}, {s}x{s}), CPU {:.0} ms/step, peak RSS {:.0} MiB",
                    mode.label(),
                    dt * 1e3,
                    b as f64 / dt,
                    cpu * 1e3,
                    peak_rss_mib()
                );
                match ours.iter_mut().find(|(k, _)| *k == (w, mode)) {
                    Some((_, v)) => v.push(dt * 1e3),
                    None => ours.push(((w, mode), vec![dt * 1e3])),
                }
            }
            if with_torch && gpu.is_some() {
                match torch_step_ms(w, threads, "cuda") {
                    Some((ms, _)) => {
                        println!("rep {rep}: w={w}: PyTorch on CUDA {ms:.1} ms/step");
                        torch_gpu[wi].1.push(ms);
                    }
                    None => println!("  (PyTorch on CUDA did not run)"),
                }
            }
            if with_torch {
                match torch_step_ms(w, threads, "cpu") {
                    Some((ms, _)) => {
                        torch[wi].1.push(ms);
                        // This repetition's pair: our split run just before.
                        let last = ours
                            .iter()
                            .find(|(k, _)| *k == (w, Mode::Split))
                            .and_then(|(_, v)| v.last().copied());
                        if let Some(o) = last {
                            pair_ratios[wi].push(ms / o);
                        }
                    }
                    None => println!("  (PyTorch reference did not run)"),
                }
            }
        }
    }
    println!("summary (median over {reps} repetitions):");
    gpu_summary(&widths, &mut ours, &mut torch_gpu);
    for ((w, mode), v) in &mut ours {
        let m = median(v);
        let t = torch
            .iter_mut()
            .find(|(tw, _)| tw == w)
            .map(|(_, tv)| median(tv))
            .filter(|t| t.is_finite());
        match t.filter(|_| *mode == Mode::Split) {
            Some(t) => {
                let wi = widths.iter().position(|x| x == w).unwrap_or(0);
                let pr = &mut pair_ratios[wi];
                let faster = pr.iter().filter(|&&r| r >= 1.0).count();
                let n = pr.len();
                println!(
                    "  w={w}: ours {m:.1} ms/step ({:.2} samples/s), torch {t:.1} ms/step ({:.2} samples/s), torch/ours {:.2}; per repetition: median {:.2}, ours faster in {faster} of {n}",
                    b as f64 * 1e3 / m,
                    b as f64 * 1e3 / t,
                    t / m,
                    median(pr),
                )
            }
            None => println!(
                "  w={w}{}: ours {m:.1} ms/step ({:.2} samples/s)",
                if *mode == Mode::Split {
                    String::new()
                } else {
                    format!(" ({})", mode.label())
                },
                b as f64 * 1e3 / m
            ),
        }
    }
}
