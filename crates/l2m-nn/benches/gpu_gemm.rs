//! wgpu GEMM and convolution throughput (GFLOP/s, FLOPs = 2·M·N·K) for a 512³
//! product and the convolution GEMM shapes of the map-predictor UNet
//! (`resnet_unet_block`, w = 1, 64 × 64 input; the same list as `benches/gemm.rs`).
//! "gemm" times one `ops::matmul` of M × K by K × N; "conv b8" times
//! `ops::conv2d_forward` at batch 8 (im2col + batched GEMM) and counts 8·2·M·N·K.
//! The device is synchronised before the clock is read.
//!
//! Run: `cargo bench -p l2m-nn --bench gpu_gemm`. Without an adapter it prints
//! why and exits. On lavapipe (software Vulkan) expect single-digit GFLOP/s: it is a
//! correctness device, not a speed one.

use std::time::Instant;

use l2m_nn::gpu::ops::{self, Conv2dOpts, Transpose};
use l2m_nn::gpu::{GpuContext, GpuTensor};

/// Seconds per call: one warm-up (compiles pipelines), then at least 2 calls and
/// 0.3 s.
fn time(ctx: &GpuContext, mut f: impl FnMut()) -> f64 {
    f();
    ctx.synchronize().expect("sync");
    let t0 = Instant::now();
    let mut n = 0;
    while n < 2 || t0.elapsed().as_secs_f64() < 0.3 {
        f();
        ctx.synchronize().expect("sync");
        n += 1;
    }
    t0.elapsed().as_secs_f64() / n as f64
}

fn filled(ctx: &GpuContext, shape: &[usize]) -> GpuTensor {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|i| ((i * 7) % 11) as f32 * 0.1 - 0.5).collect();
    ctx.upload(&v, shape).expect("upload")
}

fn gemm_gflops(ctx: &GpuContext, m: usize, n: usize, k: usize) -> f64 {
    let a = filled(ctx, &[m, k]);
    let b = filled(ctx, &[k, n]);
    let t = time(ctx, || {
        ops::matmul(ctx, &a, Transpose::No, &b, Transpose::No).expect("matmul");
    });
    2.0 * (m * n * k) as f64 / t / 1e9
}

fn main() {
    let ctx = match GpuContext::new() {
        Ok(c) => c,
        Err(e) => {
            println!("gpu_gemm: no GPU adapter ({e}); nothing to measure");
            return;
        }
    };
    let info = ctx.adapter_info();
    println!(
        "adapter: {} ({:?}, {:?}, driver {} {})",
        info.name, info.backend, info.device_type, info.driver, info.driver_info
    );
    let batch = 8;
    // (name, c_in, c_out, k, stride, pad, input H = W)
    let shapes = [
        ("conv_original_size0", 3, 64, 3, 1, 1, 64),
        ("conv_original_size1", 64, 64, 3, 1, 1, 64),
        ("layer0 (7x7/2)", 3, 64, 7, 2, 3, 64),
        ("layer1 block conv", 64, 64, 3, 1, 1, 16),
        ("layer2 block conv", 128, 128, 3, 1, 1, 8),
        ("layer3 block conv", 256, 256, 3, 1, 1, 4),
        ("conv_up2", 384, 256, 3, 1, 1, 8),
        ("conv_up1", 320, 256, 3, 1, 1, 16),
        ("conv_up0", 320, 128, 3, 1, 1, 32),
        ("conv_original_size2", 192, 64, 3, 1, 1, 64),
        ("layer3_1x1", 256, 256, 1, 1, 0, 4),
    ];
    println!(
        "{:<22} {:>5} {:>6} {:>6} | {:>10} {:>12}",
        "layer", "M", "N", "K", "gemm GF/s", "conv b8 GF/s"
    );
    for (name, ci, co, k, s, p, hw) in shapes {
        let ho = (hw + 2 * p - k) / s + 1;
        let (m, n, kk) = (co, ho * ho, ci * k * k);
        let g = gemm_gflops(&ctx, m, n, kk);
        let x = filled(&ctx, &[batch, ci, hw, hw]);
        let w = filled(&ctx, &[co, ci, k, k]);
        let t = time(&ctx, || {
            ops::conv2d_forward(&ctx, &x, &w, None, Conv2dOpts::new(s, p)).expect("conv");
        });
        let conv = 2.0 * (m * n * kk * batch) as f64 / t / 1e9;
        println!("{name:<22} {m:>5} {n:>6} {kk:>6} | {g:>10.2} {conv:>12.2}");
    }
    let g = gemm_gflops(&ctx, 512, 512, 512);
    println!(
        "{:<22} {:>5} {:>6} {:>6} | {g:>10.2} {:>12}",
        "512^3", 512, 512, 512, "-"
    );
}
