//! Finite-difference checks of every wgpu backward kernel against its own forward
//! kernel: for L = Σ forward(x) ⊙ dy (or the loss itself for cross-entropy), the
//! central difference (L(x + h eᵢ) − L(x − h eᵢ)) / 2h at sampled elements i must
//! match the analytic gradient within `atol + rtol·|grad|`. Inputs of the kinked
//! ops (ReLU, max pool) keep every value at least 2h from a kink, so the
//! differences are exact up to f32 rounding of L (≈ 1e-6 relative, divided by 2h).
//! Tolerances are about 2x the worst error seen on lavapipe (1e-4 to 5e-4 relative).
//!
//! Without a GPU adapter the tests print why and `SKIPPED: no GPU adapter`, and FAIL
//! when `L2M_REQUIRE_GPU_ADAPTER=1`.

mod common;
use common::{Rng, ctx};

use l2m_nn::gpu::ops::{self, Conv2dOpts, CrossEntropyOpts, MaxPool2dOpts};
use l2m_nn::gpu::{GpuContext, GpuTensor};

const H: f32 = 1e-2;

/// Compares the analytic gradient with central differences at `picks` sampled
/// elements (always including the first and the last).
#[track_caller]
fn check(
    what: &str,
    x: &[f32],
    grad: &[f32],
    rng: &mut Rng,
    picks: usize,
    rtol: f64,
    atol: f64,
    loss: impl Fn(&[f32]) -> f64,
) {
    assert_eq!(x.len(), grad.len(), "{what}: gradient length");
    let mut idx = vec![0, x.len() - 1];
    idx.extend((0..picks).map(|_| rng.below(x.len())));
    let mut worst = 0.0f64;
    for i in idx {
        let mut xp = x.to_vec();
        xp[i] = x[i] + H;
        let lp = loss(&xp);
        xp[i] = x[i] - H;
        let lm = loss(&xp);
        let fd = (lp - lm) / (2.0 * f64::from(H));
        let an = f64::from(grad[i]);
        worst = worst.max((fd - an).abs() / (atol + rtol * an.abs()));
        assert!(
            (fd - an).abs() <= atol + rtol * an.abs(),
            "{what}: element {i}: analytic {an} vs finite difference {fd}"
        );
    }
    eprintln!("{what}: worst error/tolerance {worst:.3}");
}

fn up(c: &GpuContext, v: &[f32], shape: &[usize]) -> GpuTensor {
    c.upload(v, shape).expect("upload")
}

fn dot(c: &GpuContext, t: &GpuTensor, dy: &[f32]) -> f64 {
    let y = c.download(t).expect("download");
    y.iter()
        .zip(dy)
        .map(|(&a, &b)| f64::from(a) * f64::from(b))
        .sum()
}

#[test]
fn gradcheck_conv2d_input_weight_bias() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(100);
    for (shape, wshape, opts) in [
        ([2, 3, 7, 6], [4, 3, 3, 3], Conv2dOpts::new(2, 1)),
        ([1, 2, 5, 5], [3, 2, 1, 1], Conv2dOpts::new(1, 0)),
        ([1, 2, 9, 8], [2, 2, 7, 7], Conv2dOpts::new(2, 3)),
    ] {
        let x = rng.normals(shape.iter().product());
        let w = rng.normals(wshape.iter().product());
        let b = rng.normals(wshape[0]);
        let (tx, tw, tb) = (
            up(c, &x, &shape),
            up(c, &w, &wshape),
            up(c, &b, &[wshape[0]]),
        );
        let y = ops::conv2d_forward(c, &tx, &tw, Some(&tb), opts).unwrap();
        let dy = rng.normals(y.len());
        let tdy = up(c, &dy, &y.shape);
        let g = ops::conv2d_backward(c, &tx, &tw, &tdy, true, opts).unwrap();
        let name = format!(
            "conv {shape:?} w {wshape:?} s {:?} p {:?}",
            opts.stride, opts.padding
        );
        let f = |x: &[f32], w: &[f32], b: &[f32]| {
            let y = ops::conv2d_forward(
                c,
                &up(c, x, &shape),
                &up(c, w, &wshape),
                Some(&up(c, b, &[wshape[0]])),
                opts,
            )
            .unwrap();
            dot(c, &y, &dy)
        };
        let gx = c.download(&g.dx).unwrap();
        check(
            &format!("{name}: dx"),
            &x,
            &gx,
            &mut rng,
            6,
            2e-4,
            2e-4,
            |v| f(v, &w, &b),
        );
        let gw = c.download(&g.dw).unwrap();
        check(
            &format!("{name}: dw"),
            &w,
            &gw,
            &mut rng,
            6,
            2e-4,
            2e-4,
            |v| f(&x, v, &b),
        );
        let gb = c.download(g.db.as_ref().unwrap()).unwrap();
        check(
            &format!("{name}: db"),
            &b,
            &gb,
            &mut rng,
            2,
            2e-4,
            2e-4,
            |v| f(&x, &w, v),
        );
    }
}

#[test]
fn gradcheck_batch_norm() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(101);
    let shape = [3, 2, 3, 4];
    let ch = shape[1];
    let x: Vec<f32> = rng
        .normals(shape.iter().product())
        .iter()
        .map(|v| v * 1.5 + 0.3)
        .collect();
    let g: Vec<f32> = (0..ch).map(|_| 0.5 + rng.uniform() as f32).collect();
    let b = rng.normals(ch);
    let dy = rng.normals(x.len());
    let eps = 1e-5;
    let fwd = |x: &[f32], g: &[f32], b: &[f32]| {
        let (y, _) = ops::batch_norm_train_forward(
            c,
            &up(c, x, &shape),
            &up(c, g, &[ch]),
            &up(c, b, &[ch]),
            None,
            eps,
        )
        .unwrap();
        dot(c, &y, &dy)
    };
    let tx = up(c, &x, &shape);
    let tg = up(c, &g, &[ch]);
    let (_, stats) =
        ops::batch_norm_train_forward(c, &tx, &tg, &up(c, &b, &[ch]), None, eps).unwrap();
    let gr = ops::batch_norm_backward(c, &tx, &up(c, &dy, &shape), &tg, &stats, eps).unwrap();
    let gx = c.download(&gr.dx).unwrap();
    check("bn: dx", &x, &gx, &mut rng, 8, 5e-4, 2e-4, |v| {
        fwd(v, &g, &b)
    });
    let gg = c.download(&gr.dgamma).unwrap();
    check("bn: dgamma", &g, &gg, &mut rng, 1, 2e-4, 2e-4, |v| {
        fwd(&x, v, &b)
    });
    let gb = c.download(&gr.dbeta).unwrap();
    check("bn: dbeta", &b, &gb, &mut rng, 1, 2e-4, 2e-4, |v| {
        fwd(&x, &g, v)
    });
}

#[test]
fn gradcheck_relu_maxpool_upsample() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(102);
    // ReLU: values at least 0.05 (> 2h) away from the kink.
    let shape = [2, 2, 3, 3];
    let x: Vec<f32> = rng
        .normals(36)
        .iter()
        .map(|v| {
            if v.abs() < 0.05 {
                0.05f32.copysign(*v) + v
            } else {
                *v
            }
        })
        .collect();
    let dy = rng.normals(36);
    let gx = c
        .download(&ops::relu_backward(c, &up(c, &x, &shape), &up(c, &dy, &shape)).unwrap())
        .unwrap();
    check("relu: dx", &x, &gx, &mut rng, 8, 1e-4, 1e-4, |v| {
        dot(c, &ops::relu_forward(c, &up(c, v, &shape)).unwrap(), &dy)
    });

    // Max pool: a shuffled ramp with steps of 0.1 (> 2h), so no arg-max can flip.
    let shape = [1, 2, 7, 8];
    let n: usize = shape.iter().product();
    let mut x: Vec<f32> = (0..n).map(|i| i as f32 * 0.1 - 5.0).collect();
    for i in (1..n).rev() {
        x.swap(i, rng.below(i + 1));
    }
    let o = MaxPool2dOpts::default();
    let out = ops::max_pool2d_forward(c, &up(c, &x, &shape), o).unwrap();
    let dy = rng.normals(out.y.len());
    let gx =
        ops::max_pool2d_backward(c, &up(c, &dy, &out.y.shape), &out.indices, &shape, o).unwrap();
    let gx = c.download(&gx).unwrap();
    check("maxpool: dx", &x, &gx, &mut rng, 20, 1e-4, 1e-4, |v| {
        dot(
            c,
            &ops::max_pool2d_forward(c, &up(c, v, &shape), o).unwrap().y,
            &dy,
        )
    });

    for shape in [[1, 2, 3, 5], [1, 1, 1, 4]] {
        let x = rng.normals(shape.iter().product());
        let y = ops::upsample_bilinear2x_forward(c, &up(c, &x, &shape)).unwrap();
        let dy = rng.normals(y.len());
        let gx = c
            .download(&ops::upsample_bilinear2x_backward(c, &up(c, &dy, &y.shape)).unwrap())
            .unwrap();
        check(
            &format!("upsample {shape:?}: dx"),
            &x,
            &gx,
            &mut rng,
            8,
            1e-4,
            1e-4,
            |v| {
                dot(
                    c,
                    &ops::upsample_bilinear2x_forward(c, &up(c, v, &shape)).unwrap(),
                    &dy,
                )
            },
        );
    }
}

#[test]
fn gradcheck_cross_entropy() {
    let Some(c) = ctx() else { return };
    let mut rng = Rng(103);
    let shape = [2, 4, 2, 3];
    let z: Vec<f32> = rng.normals(48).iter().map(|v| v * 2.0).collect();
    let t: Vec<i32> = (0..12).map(|_| rng.below(4) as i32).collect();
    let tt = c.upload_i32(&t, &[2, 2, 3]).unwrap();
    let wts = up(c, &[0.5, 1.0, 2.0, 1.5], &[4]);
    for (label, opts) in [
        ("plain", CrossEntropyOpts::default()),
        (
            "weighted, ignore",
            CrossEntropyOpts {
                weight: Some(&wts),
                ignore_index: Some(t[0]),
            },
        ),
    ] {
        let loss = |v: &[f32]| {
            let out = ops::cross_entropy_forward(c, &up(c, v, &shape), &tt, opts).unwrap();
            f64::from(c.download(&out.loss).unwrap()[0])
        };
        let tz = up(c, &z, &shape);
        let out = ops::cross_entropy_forward(c, &tz, &tt, opts).unwrap();
        let g = c
            .download(
                &ops::cross_entropy_backward(c, &tz, &tt, opts, &out.total_weight, None).unwrap(),
            )
            .unwrap();
        check(
            &format!("ce {label}: dlogits"),
            &z,
            &g,
            &mut rng,
            12,
            1e-3,
            2e-5,
            loss,
        );
    }
}
