//! wgpu GEMM and convolution throughput (divan) for a 512³ product and the
//! convolution GEMM shapes of the map-predictor UNet (`resnet_unet_block`,
//! w = 1, 64 × 64 input; the same list as `benches/gemm.rs`). `gemm` times
//! one `ops::matmul` of M × K by K × N; `conv_b8` times
//! `ops::conv2d_forward` at batch 8 (im2col + batched GEMM). The device is
//! synchronised inside every iteration. The counter is FLOPs (2·M·N·K, times
//! 8 for the batch), so divan's `Gitem/s` reads as GFLOP/s.
//!
//! Run: `cargo bench -p l2m-nn --bench gpu_gemm`. Without an adapter it says
//! why and measures nothing. On lavapipe (software Vulkan) expect
//! single-digit GFLOP/s: it is a correctness device, not a speed one.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

#[path = "common/shapes.rs"]
mod shapes;

use std::sync::LazyLock;

use divan::Bencher;
use divan::counter::ItemsCount;
use l2m_nn::gpu::ops::{self, Conv2dOpts, Transpose};
use l2m_nn::gpu::{GpuContext, GpuTensor};
use shapes::Case;

static CTX: LazyLock<Result<GpuContext, String>> =
    LazyLock::new(|| GpuContext::new().map_err(|e| e.to_string()));

fn main() {
    match &*CTX {
        Ok(ctx) => {
            let info = ctx.adapter_info();
            println!(
                "adapter: {} ({:?}, {:?}, driver {} {})",
                info.name, info.backend, info.device_type, info.driver, info.driver_info
            );
            divan::main();
        }
        Err(e) => println!("gpu_gemm: no GPU adapter ({e}); nothing to measure"),
    }
}

fn cases() -> Vec<Case> {
    shapes::cases(&[1.0])
}

fn filled(ctx: &GpuContext, shape: &[usize]) -> GpuTensor {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|i| ((i * 7) % 11) as f32 * 0.1 - 0.5).collect();
    ctx.upload(&v, shape).unwrap()
}

fn matmul(bencher: Bencher, (m, n, k): (usize, usize, usize)) {
    let Ok(ctx) = &*CTX else { return };
    let a = filled(ctx, &[m, k]);
    let b = filled(ctx, &[k, n]);
    bencher
        .counter(ItemsCount::new(2 * m * n * k))
        .bench_local(|| {
            ops::matmul(ctx, &a, Transpose::No, &b, Transpose::No).unwrap();
            ctx.synchronize().unwrap();
        });
}

/// One `ops::matmul` of the layer's GEMM.
#[divan::bench(args = cases())]
fn gemm(bencher: Bencher, c: &Case) {
    matmul(bencher, c.gemm());
}

/// `ops::conv2d_forward` of the layer at batch 8.
#[divan::bench(args = cases())]
fn conv_b8(bencher: Bencher, c: &Case) {
    let Ok(ctx) = &*CTX else { return };
    let batch = 8;
    let (ci, co) = c.scaled();
    let (k, s, p) = c.kernel;
    let x = filled(ctx, &[batch, ci, c.hw, c.hw]);
    let w = filled(ctx, &[co, ci, k, k]);
    let (m, n, kk) = c.gemm();
    bencher
        .counter(ItemsCount::new(2 * m * n * kk * batch))
        .bench_local(|| {
            ops::conv2d_forward(ctx, &x, &w, None, Conv2dOpts::new(s, p)).unwrap();
            ctx.synchronize().unwrap();
        });
}

/// A 512³ product.
#[divan::bench]
fn gemm_512(bencher: Bencher) {
    matmul(bencher, (512, 512, 512));
}
