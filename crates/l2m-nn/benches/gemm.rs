//! GEMM throughput (divan): our convolution path through
//! `CpuBackend::conv2d` (the automatic lowering, then im2col and implicit
//! GEMM forced) against faer's own `matmul` on the same M × N × K product,
//! for the convolution shapes of the map-predictor UNet
//! (`resnet_unet_block`, widths 1 and 0.25, 64 × 64 input, batch 8), and a
//! 512³ product.
//!
//! Run: `cargo bench -p l2m-nn --bench gemm`. The counter is FLOPs
//! (2·M·N·K per sample), so divan's `Gitem/s` reads as GFLOP/s.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

#[path = "common/shapes.rs"]
mod shapes;

use divan::Bencher;
use divan::counter::ItemsCount;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use l2m_nn::Tensor;
use l2m_nn::backend::{Backend, ConvParams};
use l2m_nn::cpu::gemm::{Op, Out};
use l2m_nn::cpu::{ConvAlgo, CpuBackend};
use shapes::Case;

const BATCH: usize = 8;

fn main() {
    println!(
        "threads: {}",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    divan::main();
}

fn cases() -> Vec<Case> {
    shapes::cases(&[1.0, 0.25])
}

fn flops(c: &Case) -> usize {
    let (m, n, k) = c.gemm();
    2 * m * n * k * BATCH
}

fn conv(bencher: Bencher, c: &Case, be: &CpuBackend) {
    let (ci, co) = c.scaled();
    let (k, stride, padding) = c.kernel;
    let x = Tensor::full(&[BATCH, ci, c.hw, c.hw], 0.5);
    let w = Tensor::full(&[co, ci, k, k], 0.01);
    let cp = ConvParams { stride, padding };
    bencher
        .counter(ItemsCount::new(flops(c)))
        .bench_local(|| be.conv2d(&x, &w, None, cp).unwrap());
}

/// `CpuBackend::conv2d` with its automatic choice of lowering.
#[divan::bench(args = cases())]
fn conv_auto(bencher: Bencher, c: &Case) {
    conv(bencher, c, &CpuBackend::new());
}

/// `CpuBackend::conv2d` through im2col + GEMM.
#[divan::bench(args = cases())]
fn conv_im2col(bencher: Bencher, c: &Case) {
    conv(bencher, c, &CpuBackend::with_conv_algo(ConvAlgo::Im2col));
}

/// `CpuBackend::conv2d` through implicit GEMM.
#[divan::bench(args = cases())]
fn conv_implicit(bencher: Bencher, c: &Case) {
    conv(bencher, c, &CpuBackend::with_conv_algo(ConvAlgo::Implicit));
}

fn faer_batch(bencher: Bencher, (m, n, k): (usize, usize, usize), reps: usize) {
    let a = Mat::<f32>::from_fn(m, k, |i, j| ((i * 7 + j * 3) % 11) as f32 * 0.1);
    let b = Mat::<f32>::from_fn(k, n, |i, j| ((i * 5 + j) % 13) as f32 * 0.1);
    let mut c = Mat::<f32>::zeros(m, n);
    bencher
        .counter(ItemsCount::new(2 * m * n * k * reps))
        .bench_local(|| {
            for _ in 0..reps {
                matmul(
                    c.as_mut(),
                    Accum::Replace,
                    a.as_ref(),
                    b.as_ref(),
                    1.0,
                    Par::rayon(0),
                );
            }
        });
}

/// faer's `matmul` on the same GEMM, once per sample of the batch.
#[divan::bench(args = cases())]
fn faer_matmul(bencher: Bencher, c: &Case) {
    faer_batch(bencher, c.gemm(), BATCH);
}

/// A 512³ product through our GEMM.
#[divan::bench]
fn gemm_512(bencher: Bencher) {
    let sq = 512;
    let a: Vec<f32> = (0..sq * sq).map(|i| (i % 7) as f32).collect();
    let mut c = vec![0.0f32; sq * sq];
    bencher
        .counter(ItemsCount::new(2 * sq * sq * sq))
        .bench_local(|| {
            l2m_nn::cpu::gemm::gemm([sq, sq, sq], (&a, Op::N), (&a, Op::N), &mut c, Out::Set)
        });
}

/// The same 512³ product through faer's `matmul`.
#[divan::bench]
fn faer_512(bencher: Bencher) {
    faer_batch(bencher, (512, 512, 512), 1);
}
