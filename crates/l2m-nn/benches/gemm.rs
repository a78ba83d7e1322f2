//! GEMM throughput: our convolution path (im2col + faer GEMM through
//! `CpuBackend::conv2d`) against faer's own `matmul` on the same
//! M × N × K product, for the convolution shapes of the map-predictor UNet
//! (`resnet_unet_block`, w = 1, 64 × 64 input, batch 8), and a 512³ product.
//!
//! Run: `cargo bench -p l2m-nn --bench gemm` (prints GFLOP/s; FLOPs = 2·M·N·K).

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::time::Instant;

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use l2m_nn::Tensor;
use l2m_nn::backend::{Backend, ConvParams};
use l2m_nn::cpu::gemm::{Op, Out};
use l2m_nn::cpu::{ConvAlgo, CpuBackend};

fn time<F: FnMut()>(mut f: F) -> f64 {
    f();
    let t0 = Instant::now();
    let mut n = 0;
    while t0.elapsed().as_secs_f64() < 0.4 || n < 2 {
        f();
        n += 1;
    }
    t0.elapsed().as_secs_f64() / n as f64
}

fn faer_gflops(m: usize, n: usize, k: usize, reps: usize) -> f64 {
    let a = Mat::<f32>::from_fn(m, k, |i, j| ((i * 7 + j * 3) % 11) as f32 * 0.1);
    let b = Mat::<f32>::from_fn(k, n, |i, j| ((i * 5 + j) % 13) as f32 * 0.1);
    let mut c = Mat::<f32>::zeros(m, n);
    let t = time(|| {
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
    2.0 * (m * n * k * reps) as f64 / t / 1e9
}

fn main() {
    let be = CpuBackend::new();
    let batch = 8;
    let widths: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let widths = if widths.is_empty() {
        vec![1.0, 0.25]
    } else {
        widths
    };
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
    println!("threads: {}", rayon_threads());
    let (bi, bm) = (
        CpuBackend::with_conv_algo(ConvAlgo::Im2col),
        CpuBackend::with_conv_algo(ConvAlgo::Implicit),
    );
    for wf in widths {
        // n_in = 3 is not scaled; hidden widths are.
        let sc = |c: usize| {
            if c <= 4 {
                c
            } else {
                ((c as f64 * wf).round() as usize).max(1)
            }
        };
        println!("width {wf}: ours = CpuBackend::conv2d (Auto), then the two forced lowerings");
        println!(
            "{:<22} {:>5} {:>6} {:>6} | {:>9} {:>9} {:>5} | {:>7} {:>8}",
            "layer (batch 8)",
            "M",
            "N",
            "K",
            "ours GF/s",
            "faer GF/s",
            "ratio",
            "im2col",
            "implicit"
        );
        for (name, ci, co, k, s, p, hw) in shapes {
            let (ci, co) = (sc(ci), sc(co));
            let x = Tensor::full(&[batch, ci, hw, hw], 0.5);
            let w = Tensor::full(&[co, ci, k, k], 0.01);
            let cp = ConvParams {
                stride: s,
                padding: p,
            };
            let ho = (hw + 2 * p - k) / s + 1;
            let (m, n, kk) = (co, ho * ho, ci * k * k);
            let flops = 2.0 * (m * n * kk * batch) as f64;
            let gf = |be: &CpuBackend| {
                flops
                    / time(|| {
                        be.conv2d(&x, &w, None, cp).unwrap();
                    })
                    / 1e9
            };
            let ours = gf(&be);
            let faer = faer_gflops(m, n, kk, batch);
            let (gi, gm) = (gf(&bi), gf(&bm));
            println!(
                "{name:<22} {m:>5} {n:>6} {kk:>6} | {ours:>9.1} {faer:>9.1} {:>5.2} | {gi:>7.1} {gm:>8.1}",
                ours / faer
            );
        }
    }
    let sq = 512;
    let a: Vec<f32> = (0..sq * sq).map(|i| (i % 7) as f32).collect();
    let mut c = vec![0.0f32; sq * sq];
    let t =
        time(|| l2m_nn::cpu::gemm::gemm([sq, sq, sq], (&a, Op::N), (&a, Op::N), &mut c, Out::Set));
    let ours = 2.0 * (sq * sq * sq) as f64 / t / 1e9;
    let faer = faer_gflops(sq, sq, sq, 1);
    println!(
        "{:<22} {sq:>5} {sq:>6} {sq:>6} | {ours:>10.1} {faer:>10.1} {:>6.2}",
        "512^3 (gemm)",
        ours / faer
    );
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
