//! Every wgpu kernel against a naive f64 CPU reference written here, on seeded random
//! data, across edge shapes (size 1, smaller than a tile, not a multiple of the tile
//! or workgroup size, k larger than m and n, batch > 1, H = 1, max-pool ties).
//!
//! Tolerances: |gpu − ref| ≤ atol + rtol·|ref| per element, stated at each call. f32
//! kernels against f64 references agree to about 1e-6 relative; the bounds are 1e-5
//! relative plus an absolute term scaled by the reduction length where sums cancel.
//!
//! Without a GPU adapter these tests print why and `SKIPPED: no GPU adapter`, and
//! FAIL when `L2M_REQUIRE_GPU_ADAPTER=1` (CI sets it; lavapipe provides the adapter).

mod common;
use common::{Rng, ctx};

use l2m_nn::gpu::ops::{
    self, Conv2dOpts, CrossEntropyOpts, MaxPool2dOpts, RunningStats, Transpose,
};
use l2m_nn::gpu::{DType, GpuContext, GpuTensor};

#[track_caller]
fn assert_close(what: &str, got: &[f32], want: &[f64], rtol: f64, atol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let mut worst = (0usize, 0.0f64);
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let g = f64::from(g);
        let ratio = if g.is_nan() || w.is_nan() {
            if g.is_nan() && w.is_nan() {
                0.0
            } else {
                f64::INFINITY
            }
        } else {
            let err = (g - w).abs();
            let tol = atol + rtol * w.abs();
            if tol > 0.0 {
                err / tol
            } else if err > 0.0 {
                f64::INFINITY
            } else {
                0.0
            }
        };
        if ratio > worst.1 {
            worst = (i, ratio);
        }
    }
    let (i, ratio) = worst;
    assert!(
        ratio <= 1.0,
        "{what}: element {i} is {} but the reference is {} (error/tolerance = {ratio:.3}, rtol {rtol}, atol {atol})",
        got[i],
        want[i]
    );
}

fn up(c: &GpuContext, data: &[f32], shape: &[usize]) -> GpuTensor {
    c.upload(data, shape).expect("upload")
}

fn down(c: &GpuContext, t: &GpuTensor) -> Vec<f32> {
    c.download(t).expect("download")
}

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| f64::from(x)).collect()
}

// ---------------------------------------------------------------- GEMM

fn gemm_ref(a: &[f32], ta: bool, b: &[f32], tb: bool, m: usize, n: usize, k: usize) -> Vec<f64> {
    let mut c = vec![0.0; m * n];
    for i in 0..m {
        for j in 0..n {
            let mut s = 0.0;
            for p in 0..k {
                let av = if ta { a[p * m + i] } else { a[i * k + p] };
                let bv = if tb { b[j * k + p] } else { b[p * n + j] };
                s += f64::from(av) * f64::from(bv);
            }
            c[i * n + j] = s;
        }
    }
    c
}

fn check_gemm(c: &GpuContext, rng: &mut Rng, m: usize, n: usize, k: usize, ta: bool, tb: bool) {
    let a = rng.normals(m * k);
    let b = rng.normals(k * n);
    let ash = if ta { [k, m] } else { [m, k] };
    let bsh = if tb { [n, k] } else { [k, n] };
    let t = |x: bool| if x { Transpose::Yes } else { Transpose::No };
    let out = ops::matmul(c, &up(c, &a, &ash), t(ta), &up(c, &b, &bsh), t(tb)).expect("matmul");
    assert_eq!(out.shape, vec![m, n]);
    let want = gemm_ref(&a, ta, &b, tb, m, n, k);
    // Sums of k products of N(0,1) values: absolute error grows like sqrt(k) eps.
    let atol = 1e-5 * (k as f64).sqrt().max(1.0);
    assert_close(
        &format!("gemm {m}x{n}x{k} ta={ta} tb={tb}"),
        &down(c, &out),
        &want,
        1e-5,
        atol,
    );
}

#[test]
fn gemm_sizes_around_tile_boundaries() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(1);
    for &(m, n, k) in &[
        (1, 1, 1),
        (1, 17, 5),
        (15, 16, 17),
        (16, 16, 16),
        (17, 15, 16),
        (63, 65, 64),
        (64, 64, 64),
        (65, 1, 3),
        (127, 128, 129),
        (129, 127, 128),
    ] {
        check_gemm(c, &mut rng, m, n, k, false, false);
    }
}

#[test]
fn gemm_k_larger_than_m_and_n() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(2);
    check_gemm(c, &mut rng, 3, 5, 1000, false, false);
    check_gemm(c, &mut rng, 17, 2, 333, true, false);
}

#[test]
fn gemm_transposes() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(3);
    for &(ta, tb) in &[(true, false), (false, true), (true, true)] {
        for &(m, n, k) in &[(1, 1, 1), (15, 17, 16), (70, 33, 129)] {
            check_gemm(c, &mut rng, m, n, k, ta, tb);
        }
    }
}

#[test]
fn gemm_batched_and_broadcast() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(4);
    let (bt, m, n, k) = (3, 17, 20, 9);
    let a = rng.normals(bt * m * k);
    let b = rng.normals(k * n);
    let out = ops::matmul(
        c,
        &up(c, &a, &[bt, m, k]),
        Transpose::No,
        &up(c, &b, &[k, n]),
        Transpose::No,
    )
    .expect("batched matmul");
    assert_eq!(out.shape, vec![bt, m, n]);
    let got = down(c, &out);
    for z in 0..bt {
        let want = gemm_ref(&a[z * m * k..(z + 1) * m * k], false, &b, false, m, n, k);
        assert_close(
            &format!("batch {z}"),
            &got[z * m * n..(z + 1) * m * n],
            &want,
            1e-5,
            1e-5,
        );
    }
    let err = ops::matmul(
        c,
        &up(c, &a, &[bt, m, k]),
        Transpose::No,
        &up(c, &b, &[n, k]),
        Transpose::No,
    )
    .unwrap_err();
    assert!(err.to_string().contains("inner dimensions"), "{err}");
}

// ---------------------------------------------------------------- conv2d

struct ConvCase {
    n: usize,
    c: usize,
    h: usize,
    w: usize,
    oc: usize,
    kh: usize,
    kw: usize,
    s: [usize; 2],
    p: [usize; 2],
    bias: bool,
}

fn out_hw(cs: &ConvCase) -> (usize, usize) {
    (
        (cs.h + 2 * cs.p[0] - cs.kh) / cs.s[0] + 1,
        (cs.w + 2 * cs.p[1] - cs.kw) / cs.s[1] + 1,
    )
}

/// For each (output, input) pair the weight index linking them: direct loops.
fn conv_each(cs: &ConvCase, mut f: impl FnMut(usize, usize, usize)) {
    let (oh, ow) = out_hw(cs);
    for n in 0..cs.n {
        for o in 0..cs.oc {
            for oy in 0..oh {
                for ox in 0..ow {
                    let yi = ((n * cs.oc + o) * oh + oy) * ow + ox;
                    for ci in 0..cs.c {
                        for ky in 0..cs.kh {
                            for kx in 0..cs.kw {
                                let iy = (oy * cs.s[0] + ky) as isize - cs.p[0] as isize;
                                let ix = (ox * cs.s[1] + kx) as isize - cs.p[1] as isize;
                                if iy < 0 || ix < 0 || iy >= cs.h as isize || ix >= cs.w as isize {
                                    continue;
                                }
                                let xi =
                                    ((n * cs.c + ci) * cs.h + iy as usize) * cs.w + ix as usize;
                                let wi = ((o * cs.c + ci) * cs.kh + ky) * cs.kw + kx;
                                f(yi, xi, wi);
                            }
                        }
                    }
                }
            }
        }
    }
}

fn check_conv(c: &GpuContext, rng: &mut Rng, cs: ConvCase) {
    let (oh, ow) = out_hw(&cs);
    let x = rng.normals(cs.n * cs.c * cs.h * cs.w);
    let wt = rng.normals(cs.oc * cs.c * cs.kh * cs.kw);
    let b = rng.normals(cs.oc);
    let dy = rng.normals(cs.n * cs.oc * oh * ow);
    let mut y = vec![0.0f64; dy.len()];
    let mut dx = vec![0.0f64; x.len()];
    let mut dw = vec![0.0f64; wt.len()];
    conv_each(&cs, |yi, xi, wi| {
        y[yi] += f64::from(wt[wi]) * f64::from(x[xi]);
        dx[xi] += f64::from(wt[wi]) * f64::from(dy[yi]);
        dw[wi] += f64::from(x[xi]) * f64::from(dy[yi]);
    });
    let mut db = vec![0.0f64; cs.oc];
    for (i, v) in y.iter_mut().enumerate() {
        let o = (i / (oh * ow)) % cs.oc;
        if cs.bias {
            *v += f64::from(b[o]);
        }
        db[o] += f64::from(dy[i]);
    }
    let opts = Conv2dOpts {
        stride: cs.s,
        padding: cs.p,
    };
    let tx = up(c, &x, &[cs.n, cs.c, cs.h, cs.w]);
    let tw = up(c, &wt, &[cs.oc, cs.c, cs.kh, cs.kw]);
    let tb = up(c, &b, &[cs.oc]);
    let tdy = up(c, &dy, &[cs.n, cs.oc, oh, ow]);
    let name = format!(
        "conv n{} c{} {}x{} oc{} k{}x{} s{:?} p{:?} bias={}",
        cs.n, cs.c, cs.h, cs.w, cs.oc, cs.kh, cs.kw, cs.s, cs.p, cs.bias
    );
    let ty = ops::conv2d_forward(c, &tx, &tw, cs.bias.then_some(&tb), opts).expect("conv fwd");
    assert_eq!(ty.shape, vec![cs.n, cs.oc, oh, ow], "{name}");
    let kred = (cs.c * cs.kh * cs.kw) as f64;
    assert_close(
        &format!("{name}: y"),
        &down(c, &ty),
        &y,
        1e-5,
        1e-5 * kred.sqrt(),
    );
    let g = ops::conv2d_backward(c, &tx, &tw, &tdy, cs.bias, opts).expect("conv bwd");
    assert_close(
        &format!("{name}: dx"),
        &down(c, &g.dx),
        &dx,
        1e-5,
        1e-5 * (cs.oc as f64 * 9.0).sqrt(),
    );
    let wred = (cs.n * oh * ow) as f64;
    assert_close(
        &format!("{name}: dw"),
        &down(c, &g.dw),
        &dw,
        1e-5,
        1e-5 * wred.sqrt(),
    );
    match g.db {
        Some(t) => assert_close(
            &format!("{name}: db"),
            &down(c, &t),
            &db,
            1e-5,
            1e-5 * wred.sqrt(),
        ),
        None => assert!(!cs.bias, "{name}: bias gradient missing"),
    }
}

#[test]
fn conv2d_forward_and_gradients_on_edge_shapes() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(10);
    let cases = [
        // 1 x 1, stride 1: the no-im2col path.
        ConvCase {
            n: 2,
            c: 3,
            h: 5,
            w: 7,
            oc: 4,
            kh: 1,
            kw: 1,
            s: [1, 1],
            p: [0, 0],
            bias: true,
        },
        // ResNet downsample 1 x 1 stride 2.
        ConvCase {
            n: 2,
            c: 4,
            h: 7,
            w: 8,
            oc: 6,
            kh: 1,
            kw: 1,
            s: [2, 2],
            p: [0, 0],
            bias: false,
        },
        // Single pixel, single channel.
        ConvCase {
            n: 1,
            c: 1,
            h: 1,
            w: 1,
            oc: 1,
            kh: 3,
            kw: 3,
            s: [1, 1],
            p: [1, 1],
            bias: true,
        },
        // 3 x 3 with padding, batch 3, output channels past one GEMM tile.
        ConvCase {
            n: 3,
            c: 5,
            h: 9,
            w: 6,
            oc: 70,
            kh: 3,
            kw: 3,
            s: [1, 1],
            p: [1, 1],
            bias: true,
        },
        // Stride 2 with padding on odd sizes.
        ConvCase {
            n: 2,
            c: 3,
            h: 9,
            w: 8,
            oc: 5,
            kh: 3,
            kw: 3,
            s: [2, 2],
            p: [1, 1],
            bias: false,
        },
        // ResNet stem 7 x 7 / 2 / 3.
        ConvCase {
            n: 2,
            c: 3,
            h: 16,
            w: 14,
            oc: 4,
            kh: 7,
            kw: 7,
            s: [2, 2],
            p: [3, 3],
            bias: true,
        },
        // Rectangular kernel, unequal strides and paddings.
        ConvCase {
            n: 2,
            c: 2,
            h: 7,
            w: 9,
            oc: 3,
            kh: 2,
            kw: 3,
            s: [1, 2],
            p: [0, 1],
            bias: true,
        },
        // Many input channels: K = 17 * 9 = 153 crosses GEMM K tiles, 129 output pixels.
        ConvCase {
            n: 1,
            c: 17,
            h: 3,
            w: 43,
            oc: 2,
            kh: 3,
            kw: 3,
            s: [1, 1],
            p: [1, 1],
            bias: false,
        },
    ];
    for cs in cases {
        check_conv(c, &mut rng, cs);
    }
}

/// Batches split into several im2col chunks (one image, then two images per chunk
/// with an uneven last chunk) give the same results: the chunk offsets and the
/// weight-gradient accumulation across chunks are exercised.
#[test]
fn conv2d_in_im2col_chunks() {
    if ctx().is_none() {
        return;
    }
    let mut rng = Rng(11);
    // One image of the 3 x 3 case below has 5*9 rows x 9*6 pixels x 4 bytes of columns.
    let per_image = (5 * 9 * 9 * 6 * 4) as u64;
    for budget in [1, 2 * per_image] {
        let opts = l2m_nn::gpu::GpuOptions {
            im2col_budget_bytes: budget,
            ..Default::default()
        };
        let c = GpuContext::with_options(&opts).expect("context");
        assert_eq!(c.im2col_budget_bytes(), budget);
        check_conv(
            &c,
            &mut rng,
            ConvCase {
                n: 3,
                c: 5,
                h: 9,
                w: 6,
                oc: 7,
                kh: 3,
                kw: 3,
                s: [1, 1],
                p: [1, 1],
                bias: true,
            },
        );
        check_conv(
            &c,
            &mut rng,
            ConvCase {
                n: 5,
                c: 2,
                h: 6,
                w: 7,
                oc: 3,
                kh: 3,
                kw: 3,
                s: [2, 2],
                p: [1, 1],
                bias: false,
            },
        );
    }
}

#[test]
fn conv2d_rejects_bad_shapes() {
    let Some(c) = ctx() else { return };
    let x = c.zeros(&[1, 3, 4, 4], DType::F32).unwrap();
    let w = c.zeros(&[2, 4, 3, 3], DType::F32).unwrap();
    let err = ops::conv2d_forward(c, &x, &w, None, Conv2dOpts::new(1, 1)).unwrap_err();
    assert!(err.to_string().contains("input channels"), "{err}");
    let w = c.zeros(&[2, 3, 7, 7], DType::F32).unwrap();
    let err = ops::conv2d_forward(c, &x, &w, None, Conv2dOpts::new(1, 1)).unwrap_err();
    assert!(err.to_string().contains("does not fit"), "{err}");
}

// ---------------------------------------------------------------- batch norm

#[test]
fn batch_norm_train_eval_and_backward() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(20);
    for &(n, ch, h, w) in &[(3, 5, 6, 7), (1, 3, 2, 2), (2, 1, 1, 1), (4, 2, 17, 19)] {
        let len = n * ch * h * w;
        let hw = h * w;
        let cnt = (n * hw) as f64;
        let x: Vec<f32> = rng.normals(len).iter().map(|v| v * 2.0 + 0.5).collect();
        let dy = rng.normals(len);
        let gamma: Vec<f32> = (0..ch).map(|_| 0.5 + rng.uniform() as f32).collect();
        let beta = rng.normals(ch);
        let rm0 = rng.normals(ch);
        let rv0: Vec<f32> = (0..ch).map(|_| 0.5 + rng.uniform() as f32).collect();
        let (eps, mom) = (1e-5f64, 0.1f64);
        let at = |i: usize| (i / hw) % ch;
        let mut mean = vec![0.0; ch];
        for (i, &v) in x.iter().enumerate() {
            mean[at(i)] += f64::from(v) / cnt;
        }
        let mut var = vec![0.0; ch];
        for (i, &v) in x.iter().enumerate() {
            var[at(i)] += (f64::from(v) - mean[at(i)]).powi(2) / cnt;
        }
        let inv: Vec<f64> = var.iter().map(|v| 1.0 / (v + eps).sqrt()).collect();
        let xhat: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, &v)| (f64::from(v) - mean[at(i)]) * inv[at(i)])
            .collect();
        let y: Vec<f64> = (0..len)
            .map(|i| f64::from(gamma[at(i)]) * xhat[i] + f64::from(beta[at(i)]))
            .collect();
        let mut dg = vec![0.0; ch];
        let mut dbt = vec![0.0; ch];
        for i in 0..len {
            dg[at(i)] += f64::from(dy[i]) * xhat[i];
            dbt[at(i)] += f64::from(dy[i]);
        }
        let dx: Vec<f64> = (0..len)
            .map(|i| {
                let k = at(i);
                f64::from(gamma[k])
                    * inv[k]
                    * (f64::from(dy[i]) - dbt[k] / cnt - xhat[i] * dg[k] / cnt)
            })
            .collect();
        let rm: Vec<f64> = (0..ch)
            .map(|k| (1.0 - mom) * f64::from(rm0[k]) + mom * mean[k])
            .collect();
        let rv: Vec<f64> = (0..ch)
            .map(|k| (1.0 - mom) * f64::from(rv0[k]) + mom * var[k] * cnt / (cnt - 1.0))
            .collect();
        let yeval: Vec<f64> = (0..len)
            .map(|i| {
                let k = at(i);
                f64::from(gamma[k]) * (f64::from(x[i]) - f64::from(rm0[k]))
                    / (f64::from(rv0[k]) + eps).sqrt()
                    + f64::from(beta[k])
            })
            .collect();

        let name = format!("bn {n}x{ch}x{h}x{w}");
        let shape = [n, ch, h, w];
        let (tx, tdy) = (up(c, &x, &shape), up(c, &dy, &shape));
        let (tg, tb) = (up(c, &gamma, &[ch]), up(c, &beta, &[ch]));
        let (trm, trv) = (up(c, &rm0, &[ch]), up(c, &rv0, &[ch]));
        let ye = ops::batch_norm_eval_forward(c, &tx, &tg, &tb, &trm, &trv, eps as f32).unwrap();
        assert_close(
            &format!("{name}: eval y"),
            &down(c, &ye),
            &yeval,
            1e-5,
            1e-5,
        );
        let running = RunningStats {
            mean: &trm,
            var: &trv,
            momentum: mom as f32,
        };
        let (ty, stats) =
            ops::batch_norm_train_forward(c, &tx, &tg, &tb, Some(running), eps as f32).unwrap();
        assert_close(&format!("{name}: y"), &down(c, &ty), &y, 1e-5, 1e-5);
        assert_close(
            &format!("{name}: mean"),
            &down(c, &stats.mean),
            &mean,
            1e-5,
            1e-6,
        );
        assert_close(
            &format!("{name}: var"),
            &down(c, &stats.var),
            &var,
            1e-5,
            1e-6,
        );
        assert_close(
            &format!("{name}: running_mean"),
            &down(c, &trm),
            &rm,
            1e-5,
            1e-6,
        );
        assert_close(
            &format!("{name}: running_var"),
            &down(c, &trv),
            &rv,
            1e-5,
            1e-6,
        );
        let g = ops::batch_norm_backward(c, &tx, &tdy, &tg, &stats, eps as f32).unwrap();
        let red = cnt.sqrt();
        assert_close(
            &format!("{name}: dgamma"),
            &down(c, &g.dgamma),
            &dg,
            1e-5,
            1e-6 * red,
        );
        assert_close(
            &format!("{name}: dbeta"),
            &down(c, &g.dbeta),
            &dbt,
            1e-5,
            1e-6 * red,
        );
        assert_close(&format!("{name}: dx"), &down(c, &g.dx), &dx, 1e-4, 1e-5);
    }
    // One value per channel: the unbiased variance is undefined, as in PyTorch.
    let x = c.zeros(&[1, 2, 1, 1], DType::F32).unwrap();
    let g = c.zeros(&[2], DType::F32).unwrap();
    let err = ops::batch_norm_train_forward(c, &x, &g, &g, None, 1e-5).unwrap_err();
    assert!(err.to_string().contains("more than 1 value"), "{err}");
}

// ---------------------------------------------------------------- elementwise

#[test]
fn relu_add_and_accumulate() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(30);
    for &len in &[1usize, 255, 256, 257, 1000] {
        let mut x = rng.normals(len);
        for v in x.iter_mut().step_by(7) {
            *v = 0.0;
        }
        let dy = rng.normals(len);
        let b = rng.normals(len);
        let (tx, tdy, tb) = (up(c, &x, &[len]), up(c, &dy, &[len]), up(c, &b, &[len]));
        let y: Vec<f64> = x.iter().map(|&v| f64::from(v.max(0.0))).collect();
        let dx: Vec<f64> = x
            .iter()
            .zip(&dy)
            .map(|(&v, &g)| if v > 0.0 { f64::from(g) } else { 0.0 })
            .collect();
        let ty = ops::relu_forward(c, &tx).unwrap();
        assert_close("relu y", &down(c, &ty), &y, 0.0, 0.0);
        assert_close(
            "relu dx",
            &down(c, &ops::relu_backward(c, &tx, &tdy).unwrap()),
            &dx,
            0.0,
            0.0,
        );
        // Passing the output instead of the input gives the same gradient.
        assert_close(
            "relu dx from y",
            &down(c, &ops::relu_backward(c, &ty, &tdy).unwrap()),
            &dx,
            0.0,
            0.0,
        );
        let s: Vec<f64> = x.iter().zip(&b).map(|(&p, &q)| f64::from(p + q)).collect();
        assert_close(
            "add",
            &down(c, &ops::add(c, &tx, &tb).unwrap()),
            &s,
            0.0,
            0.0,
        );
        ops::add_assign(c, &tb, &tx).unwrap();
        assert_close("add_assign", &down(c, &tb), &s, 0.0, 0.0);
    }
}

#[test]
fn concat_and_split_channels() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(31);
    let (n, hw) = (2, 3 * 5);
    let parts: Vec<Vec<f32>> = [3usize, 1, 2]
        .iter()
        .map(|&ch| rng.normals(n * ch * hw))
        .collect();
    let chans = [3usize, 1, 2];
    let ts: Vec<GpuTensor> = parts
        .iter()
        .zip(&chans)
        .map(|(p, &ch)| up(c, p, &[n, ch, 3, 5]))
        .collect();
    let refs: Vec<&GpuTensor> = ts.iter().collect();
    let cat = ops::concat_channels(c, &refs).unwrap();
    assert_eq!(cat.shape, vec![n, 6, 3, 5]);
    let mut want = Vec::new();
    for i in 0..n {
        for (p, &ch) in parts.iter().zip(&chans) {
            want.extend(
                p[i * ch * hw..(i + 1) * ch * hw]
                    .iter()
                    .map(|&v| f64::from(v)),
            );
        }
    }
    assert_close("concat", &down(c, &cat), &want, 0.0, 0.0);
    let back = ops::split_channels(c, &cat, &chans).unwrap();
    for (k, (t, p)) in back.iter().zip(&parts).enumerate() {
        assert_eq!(t.shape, vec![n, chans[k], 3, 5]);
        assert_close(&format!("split part {k}"), &down(c, t), &f64s(p), 0.0, 0.0);
    }
    let err = ops::split_channels(c, &cat, &[3, 2]).unwrap_err();
    assert!(err.to_string().contains("add up to 5"), "{err}");
}

// ---------------------------------------------------------------- pooling, upsampling

fn maxpool_ref(
    x: &[f32],
    planes: usize,
    h: usize,
    w: usize,
    o: MaxPool2dOpts,
) -> (Vec<f64>, Vec<u32>, usize, usize) {
    let oh = (h + 2 * o.padding - o.kernel) / o.stride + 1;
    let ow = (w + 2 * o.padding - o.kernel) / o.stride + 1;
    let mut y = Vec::new();
    let mut idx = Vec::new();
    for p in 0..planes {
        for oy in 0..oh {
            for ox in 0..ow {
                let mut best = f32::NEG_INFINITY;
                let mut bi = u32::MAX;
                for ky in 0..o.kernel {
                    for kx in 0..o.kernel {
                        let iy = (oy * o.stride + ky) as isize - o.padding as isize;
                        let ix = (ox * o.stride + kx) as isize - o.padding as isize;
                        if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                            continue;
                        }
                        let v = x[p * h * w + iy as usize * w + ix as usize];
                        if bi == u32::MAX || v > best {
                            best = v;
                            bi = (iy as usize * w + ix as usize) as u32;
                        }
                    }
                }
                y.push(f64::from(best));
                idx.push(bi);
            }
        }
    }
    (y, idx, oh, ow)
}

#[test]
fn max_pool_forward_backward_with_ties() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(40);
    let o = MaxPool2dOpts::default();
    for &(n, ch, h, w, ties) in &[
        (2, 3, 9, 10, false),
        (1, 2, 8, 8, false),
        (1, 2, 7, 6, true),
        (1, 1, 1, 1, false),
        (2, 2, 2, 3, true),
        (1, 1, 33, 17, true),
    ] {
        let x: Vec<f32> = if ties {
            (0..n * ch * h * w)
                .map(|_| rng.below(5) as f32 - 2.0)
                .collect()
        } else {
            rng.normals(n * ch * h * w)
        };
        let (y, idx, oh, ow) = maxpool_ref(&x, n * ch, h, w, o);
        let dy = rng.normals(y.len());
        // Scatter-form reference for the gradient (the kernel gathers).
        let mut dx = vec![0.0f64; x.len()];
        for (k, (&i, &g)) in idx.iter().zip(&dy).enumerate() {
            let plane = k / (oh * ow);
            dx[plane * h * w + i as usize] += f64::from(g);
        }
        let name = format!("maxpool {n}x{ch}x{h}x{w} ties={ties}");
        let tx = up(c, &x, &[n, ch, h, w]);
        let out = ops::max_pool2d_forward(c, &tx, o).unwrap();
        assert_eq!(out.y.shape, vec![n, ch, oh, ow], "{name}");
        assert_close(&format!("{name}: y"), &down(c, &out.y), &y, 0.0, 0.0);
        assert_eq!(
            c.download_u32(&out.indices).unwrap(),
            idx,
            "{name}: arg-max indices"
        );
        let tdy = up(c, &dy, &[n, ch, oh, ow]);
        let g = ops::max_pool2d_backward(c, &tdy, &out.indices, &tx.shape, o).unwrap();
        assert_close(&format!("{name}: dx"), &down(c, &g), &dx, 1e-6, 1e-6);
    }
}

/// Source taps of align_corners=True x2 interpolation along one axis, in f64.
fn taps(n: usize) -> Vec<(usize, usize, f64)> {
    (0..2 * n)
        .map(|o| {
            let u = if n == 1 {
                0.0
            } else {
                o as f64 * (n - 1) as f64 / (2 * n - 1) as f64
            };
            let i0 = (u.floor() as usize).min(n - 1);
            (i0, (i0 + 1).min(n - 1), u - i0 as f64)
        })
        .collect()
}

#[test]
fn upsample_bilinear2x_forward_backward() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(50);
    for &(n, ch, h, w) in &[
        (2, 3, 4, 5),
        (1, 2, 1, 3),
        (1, 1, 1, 1),
        (1, 2, 3, 1),
        (2, 1, 17, 9),
    ] {
        let x = rng.normals(n * ch * h * w);
        let (ty_, tx_) = (taps(h), taps(w));
        let (oh, ow) = (2 * h, 2 * w);
        let dy = rng.normals(n * ch * oh * ow);
        let mut y = vec![0.0f64; dy.len()];
        let mut dx = vec![0.0f64; x.len()];
        for p in 0..n * ch {
            for (oy, &(y0, y1, wy)) in ty_.iter().enumerate() {
                for (ox, &(x0, x1, wx)) in tx_.iter().enumerate() {
                    let o = p * oh * ow + oy * ow + ox;
                    for &(iy, fy) in &[(y0, 1.0 - wy), (y1, wy)] {
                        for &(ix, fx) in &[(x0, 1.0 - wx), (x1, wx)] {
                            let i = p * h * w + iy * w + ix;
                            y[o] += fy * fx * f64::from(x[i]);
                            dx[i] += fy * fx * f64::from(dy[o]);
                        }
                    }
                }
            }
        }
        let name = format!("upsample {n}x{ch}x{h}x{w}");
        let t = ops::upsample_bilinear2x_forward(c, &up(c, &x, &[n, ch, h, w])).unwrap();
        assert_eq!(t.shape, vec![n, ch, oh, ow]);
        assert_close(&format!("{name}: y"), &down(c, &t), &y, 1e-5, 1e-6);
        let g = ops::upsample_bilinear2x_backward(c, &up(c, &dy, &[n, ch, oh, ow])).unwrap();
        assert_close(&format!("{name}: dx"), &down(c, &g), &dx, 1e-5, 1e-5);
    }
}

// ---------------------------------------------------------------- cross-entropy

fn ce_ref(
    z: &[f32],
    t: &[i32],
    n: usize,
    ch: usize,
    s: usize,
    weight: Option<&[f32]>,
    ignore: Option<i32>,
) -> (f64, Vec<f64>) {
    let mut lsum = 0.0;
    let mut wsum = 0.0;
    let mut probs = vec![0.0; z.len()];
    for i in 0..n {
        for j in 0..s {
            let at = |k: usize| f64::from(z[(i * ch + k) * s + j]);
            let mx = (0..ch).map(at).fold(f64::NEG_INFINITY, f64::max);
            let se: f64 = (0..ch).map(|k| (at(k) - mx).exp()).sum();
            let tt = t[i * s + j];
            if Some(tt) == ignore {
                continue;
            }
            let wt = weight.map_or(1.0, |w| f64::from(w[tt as usize]));
            lsum += wt * (mx + se.ln() - at(tt as usize));
            wsum += wt;
            for k in 0..ch {
                probs[(i * ch + k) * s + j] =
                    wt * ((at(k) - mx).exp() / se - if k as i32 == tt { 1.0 } else { 0.0 });
            }
        }
    }
    (lsum / wsum, probs.iter().map(|p| p / wsum).collect())
}

#[test]
fn cross_entropy_layouts_weights_ignore_and_large_logits() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(60);
    for &(n, ch, h, w, scale, weighted, ignore) in &[
        (2, 5, 4, 6, 1.0f32, false, None),
        (7, 6, 1, 1, 1.0, false, None),
        (2, 4, 3, 5, 60.0, false, None),
        (1, 1, 1, 1, 1.0, false, None),
        (3, 27, 17, 9, 3.0, true, Some(2)),
        (5, 3, 1, 1, 1.0, true, None),
    ] {
        let s = h * w;
        let z: Vec<f32> = rng.normals(n * ch * s).iter().map(|v| v * scale).collect();
        let t: Vec<i32> = (0..n * s).map(|_| rng.below(ch) as i32).collect();
        let wts: Vec<f32> = (0..ch).map(|_| 0.25 + rng.uniform() as f32).collect();
        let weight = weighted.then_some(&wts[..]);
        let (loss, grad) = ce_ref(&z, &t, n, ch, s, weight, ignore);
        let zshape: Vec<usize> = if h * w == 1 && w == 1 && h == 1 && n != 1 {
            vec![n, ch]
        } else {
            vec![n, ch, h, w]
        };
        let tshape: Vec<usize> = if zshape.len() == 2 {
            vec![n]
        } else {
            vec![n, h, w]
        };
        let tz = up(c, &z, &zshape);
        let tt = c.upload_i32(&t, &tshape).unwrap();
        let tw = up(c, &wts, &[ch]);
        let opts = CrossEntropyOpts {
            weight: weighted.then_some(&tw),
            ignore_index: ignore,
        };
        let name = format!("ce {zshape:?} scale {scale} weighted={weighted} ignore={ignore:?}");
        let out = ops::cross_entropy_forward(c, &tz, &tt, opts).unwrap();
        assert_close(
            &format!("{name}: loss"),
            &down(c, &out.loss),
            &[loss],
            1e-5,
            1e-6,
        );
        let dl = ops::cross_entropy_backward(c, &tz, &tt, opts, &out.total_weight, None).unwrap();
        assert_close(
            &format!("{name}: dlogits"),
            &down(c, &dl),
            &grad,
            1e-4,
            1e-7,
        );
        // An upstream gradient scales the result.
        let two = up(c, &[2.0], &[1]);
        let dl2 =
            ops::cross_entropy_backward(c, &tz, &tt, opts, &out.total_weight, Some(&two)).unwrap();
        let grad2: Vec<f64> = grad.iter().map(|g| 2.0 * g).collect();
        assert_close(
            &format!("{name}: 2 dlogits"),
            &down(c, &dl2),
            &grad2,
            1e-4,
            2e-7,
        );
    }
    // A target out of range is not silently accepted: the loss is NaN.
    let tz = up(c, &[0.0, 1.0], &[1, 2]);
    let tt = c.upload_i32(&[5], &[1]).unwrap();
    let out = ops::cross_entropy_forward(c, &tz, &tt, CrossEntropyOpts::default()).unwrap();
    assert!(down(c, &out.loss)[0].is_nan());
}

// ---------------------------------------------------------------- Adam

#[test]
fn adam_three_steps_match_reference() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(70);
    let cfg = ops::AdamConfig::default();
    for &len in &[1usize, 300] {
        let p0 = rng.normals(len);
        let (tp, tm, tv) = (
            up(c, &p0, &[len]),
            c.zeros(&[len], DType::F32).unwrap(),
            c.zeros(&[len], DType::F32).unwrap(),
        );
        let (mut p, mut m, mut v) = (f64s(&p0), vec![0.0; len], vec![0.0; len]);
        let (b1, b2, lr, eps) = (
            f64::from(cfg.beta1),
            f64::from(cfg.beta2),
            f64::from(cfg.lr),
            f64::from(cfg.eps),
        );
        for step in 1..=3u32 {
            let mut g: Vec<f32> = rng
                .normals(len)
                .iter()
                .map(|x| x * 10f32.powi(-(step as i32) * 2))
                .collect();
            g[0] = if step == 2 { 0.0 } else { g[0] };
            let tg = up(c, &g, &[len]);
            ops::adam_step(c, &tp, &tg, &tm, &tv, step, cfg).unwrap();
            let t = f64::from(step);
            for i in 0..len {
                let gi = f64::from(g[i]);
                m[i] = b1 * m[i] + (1.0 - b1) * gi;
                v[i] = b2 * v[i] + (1.0 - b2) * gi * gi;
                let mh = m[i] / (1.0 - b1.powf(t));
                let vh = v[i] / (1.0 - b2.powf(t));
                p[i] -= lr * mh / (vh.sqrt() + eps);
            }
            assert_close(
                &format!("adam len {len} step {step}: param"),
                &down(c, &tp),
                &p,
                1e-6,
                1e-6,
            );
            assert_close(
                &format!("adam len {len} step {step}: m"),
                &down(c, &tm),
                &m,
                1e-5,
                1e-12,
            );
        }
    }
    let err = ops::adam_step(
        c,
        &up(c, &[1.0], &[1]),
        &up(c, &[1.0], &[1]),
        &up(c, &[0.0], &[1]),
        &up(c, &[0.0], &[1]),
        0,
        cfg,
    )
    .unwrap_err();
    assert!(err.to_string().contains("from 1"), "{err}");
}

// ---------------------------------------------------------------- context

#[test]
fn pipelines_are_cached_and_results_deterministic() {
    if ctx().is_none() {
        return;
    }
    // A context of its own: other tests compile pipelines in the shared one meanwhile.
    let own = GpuContext::new().expect("a second context on the same adapter");
    let c = &own;
    assert_eq!(c.cached_pipeline_count(), 0);
    let mut rng = Rng(80);
    let x = rng.normals(2 * 3 * 9 * 11);
    let w = rng.normals(4 * 3 * 3 * 3);
    let tx = up(c, &x, &[2, 3, 9, 11]);
    let tw = up(c, &w, &[4, 3, 3, 3]);
    let a = down(
        c,
        &ops::conv2d_forward(c, &tx, &tw, None, Conv2dOpts::new(2, 1)).unwrap(),
    );
    let before = c.cached_pipeline_count();
    let b = down(
        c,
        &ops::conv2d_forward(c, &tx, &tw, None, Conv2dOpts::new(2, 1)).unwrap(),
    );
    assert_eq!(
        c.cached_pipeline_count(),
        before,
        "a repeated op must not compile new pipelines"
    );
    assert_eq!(a, b, "repeated runs must be bit-identical");
    let dy = rng.normals(2 * 4 * 5 * 6);
    let tdy = up(c, &dy, &[2, 4, 5, 6]);
    let g1 = down(
        c,
        &ops::conv2d_backward_weight(c, &tx, &tdy, &tw.shape, Conv2dOpts::new(2, 1)).unwrap(),
    );
    let g2 = down(
        c,
        &ops::conv2d_backward_weight(c, &tx, &tdy, &tw.shape, Conv2dOpts::new(2, 1)).unwrap(),
    );
    assert_eq!(g1, g2, "weight-gradient reduction must be deterministic");
    let flat = tx.reshape(&[tx.len()]).unwrap();
    assert_eq!(down(c, &flat), x, "reshape shares the data");
    let err = tx.reshape(&[5]).unwrap_err();
    assert!(err.to_string().contains("cannot view"), "{err}");
    let dbg = format!("{tx:?}");
    assert!(
        dbg.contains("[2, 3, 9, 11]") && dbg.contains("F32"),
        "{dbg}"
    );
    let err = c.upload(&[1.0, 2.0], &[3]).unwrap_err();
    assert!(err.to_string().contains("needs 3"), "{err}");
    let err = c.download_u32(&tx).unwrap_err();
    assert!(err.to_string().contains("must be u32"), "{err}");
}
