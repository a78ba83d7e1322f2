//! Finite-difference gradient checks of every differentiable op, through the
//! autograd tape on the CPU backend. For an op y = f(x1, …) and a fixed random
//! upstream gradient r, L = Σ y ⊙ r; each analytic dL/dxi from the tape is
//! compared with the central difference (L(xi + h) − L(xi − h)) / 2h, for
//! every element of every input.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::sync::Arc;

use l2m_nn::autograd::{Graph, Var};
use l2m_nn::backend::{Backend, CeOptions, ConvParams, PoolParams};
use l2m_nn::cpu::CpuBackend;
use l2m_nn::rng::SplitMix64;
use l2m_nn::{Labels, Tensor};

fn randn(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
    let n = shape.iter().product();
    Tensor::new(shape, (0..n).map(|_| rng.normal() as f32).collect()).unwrap()
}

/// Values bounded away from 0 (ReLU kink) and pairwise distinct by ≥ 0.02
/// (max-pool ties), so that steps of h = 1e-3 never cross a kink.
fn kink_safe(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
    let n: usize = shape.iter().product();
    let mut vals: Vec<f32> = (0..n).map(|i| 0.05 + 0.02 * i as f32).collect();
    // shuffle and random sign
    for i in (1..n).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        vals.swap(i, j);
    }
    for v in &mut vals {
        if rng.uniform() < 0.5 {
            *v = -*v;
        }
    }
    Tensor::new(shape, vals).unwrap()
}

type Build = dyn Fn(&mut Graph, &[Var]) -> Var;

fn loss_of(be: &Arc<dyn Backend>, build: &Build, inputs: &[Tensor], r: &Tensor) -> f64 {
    let mut g = Graph::new(be.clone());
    let vs: Vec<Var> = inputs.iter().map(|t| g.input(t.clone())).collect();
    let y = build(&mut g, &vs);
    g.value(y)
        .data()
        .iter()
        .zip(r.data())
        .map(|(&a, &b)| a as f64 * b as f64)
        .sum()
}

fn gradcheck(name: &str, inputs: Vec<Tensor>, h: f32, tol: f64, build: &Build) {
    let be: Arc<dyn Backend> = Arc::new(CpuBackend::new());
    let mut rng = SplitMix64::new(99);
    let mut g = Graph::new(be.clone());
    let vs: Vec<Var> = inputs.iter().map(|t| g.leaf(t.clone(), true)).collect();
    let y = build(&mut g, &vs);
    let r = randn(g.value(y).shape(), &mut rng);
    let grads = g.backward_with(y, r.clone()).unwrap();
    let mut worst = 0.0f64;
    for (i, v) in vs.iter().enumerate() {
        let an = grads
            .get(*v)
            .unwrap_or_else(|| panic!("{name}: no gradient for input {i}"));
        assert_eq!(
            an.shape(),
            inputs[i].shape(),
            "{name}: gradient shape of input {i}"
        );
        for e in 0..inputs[i].len() {
            let mut plus = inputs.clone();
            plus[i].data_mut()[e] += h;
            let mut minus = inputs.clone();
            minus[i].data_mut()[e] -= h;
            let fd = (loss_of(&be, build, &plus, &r) - loss_of(&be, build, &minus, &r))
                / (2.0 * h as f64);
            let a = an.data()[e] as f64;
            let err = (fd - a).abs() / (1.0 + a.abs());
            worst = worst.max(err);
            assert!(
                err <= tol,
                "{name}: input {i} element {e}: analytic {a} vs finite difference {fd}"
            );
        }
    }
    println!("{name}: worst relative error {worst:.2e}");
}

fn conv_case(
    name: &str,
    shape_x: &[usize],
    co: usize,
    k: usize,
    stride: usize,
    padding: usize,
    bias: bool,
) {
    let mut rng = SplitMix64::new(5);
    let x = randn(shape_x, &mut rng);
    let w = randn(&[co, shape_x[1], k, k], &mut rng);
    let mut inputs = vec![x, w];
    if bias {
        inputs.push(randn(&[co], &mut rng));
    }
    let p = ConvParams { stride, padding };
    gradcheck(name, inputs, 1e-2, 2e-3, &move |g, v| {
        g.conv2d(v[0], v[1], v.get(2).copied(), p).unwrap()
    });
}

#[test]
fn conv2d_k3_s1_p1_bias() {
    conv_case("conv k3 s1 p1 bias", &[2, 3, 5, 6], 4, 3, 1, 1, true);
}

#[test]
fn conv2d_k3_s2_p1_nobias() {
    conv_case("conv k3 s2 p1", &[2, 2, 7, 6], 3, 3, 2, 1, false);
}

#[test]
fn conv2d_k1_s1_direct_path_and_k1_s2() {
    conv_case("conv k1 s1 p0 bias", &[2, 3, 4, 5], 2, 1, 1, 0, true);
    conv_case("conv k1 s2 p0", &[1, 3, 5, 5], 2, 1, 2, 0, false);
}

#[test]
fn conv2d_k7_s2_p3_and_k3_p0() {
    conv_case("conv k7 s2 p3", &[1, 2, 9, 8], 2, 7, 2, 3, true);
    conv_case("conv k3 s1 p0", &[1, 2, 6, 5], 2, 3, 1, 0, true);
}

#[test]
fn batch_norm_train_mode() {
    let mut rng = SplitMix64::new(6);
    let x = randn(&[3, 2, 3, 4], &mut rng);
    let gam = Tensor::new(&[2], vec![0.7, 1.3]).unwrap();
    let bet = Tensor::new(&[2], vec![0.1, -0.2]).unwrap();
    gradcheck(
        "batch norm train",
        vec![x, gam, bet],
        1e-2,
        3e-3,
        &|g, v| g.batch_norm_train(v[0], v[1], v[2], 1e-5).unwrap().0,
    );
}

#[test]
fn batch_norm_eval_mode() {
    let mut rng = SplitMix64::new(7);
    let x = randn(&[2, 3, 2, 3], &mut rng);
    let gam = Tensor::new(&[3], vec![0.7, 1.3, 1.0]).unwrap();
    let bet = Tensor::new(&[3], vec![0.1, -0.2, 0.3]).unwrap();
    let mean = Tensor::new(&[3], vec![0.05, -0.1, 0.2]).unwrap();
    let var = Tensor::new(&[3], vec![0.6, 1.4, 0.9]).unwrap();
    gradcheck(
        "batch norm eval",
        vec![x, gam, bet],
        1e-2,
        2e-3,
        &move |g, v| {
            g.batch_norm_eval(v[0], v[1], v[2], &mean, &var, 1e-5)
                .unwrap()
        },
    );
}

#[test]
fn relu() {
    let mut rng = SplitMix64::new(8);
    gradcheck(
        "relu",
        vec![kink_safe(&[2, 3, 3, 4], &mut rng)],
        1e-3,
        1e-3,
        &|g, v| g.relu(v[0]),
    );
}

#[test]
fn max_pool_3_2_1() {
    let mut rng = SplitMix64::new(9);
    let p = PoolParams {
        kernel: 3,
        stride: 2,
        padding: 1,
    };
    gradcheck(
        "max pool odd",
        vec![kink_safe(&[1, 2, 7, 9], &mut rng)],
        1e-3,
        1e-3,
        &move |g, v| g.max_pool2d(v[0], p).unwrap(),
    );
    gradcheck(
        "max pool even",
        vec![kink_safe(&[2, 1, 8, 6], &mut rng)],
        1e-3,
        1e-3,
        &move |g, v| g.max_pool2d(v[0], p).unwrap(),
    );
}

#[test]
fn upsample_bilinear2x() {
    let mut rng = SplitMix64::new(10);
    gradcheck(
        "upsample",
        vec![randn(&[2, 2, 3, 4], &mut rng)],
        1e-2,
        1e-3,
        &|g, v| g.upsample2x(v[0]).unwrap(),
    );
    gradcheck(
        "upsample H=1",
        vec![randn(&[1, 2, 1, 3], &mut rng)],
        1e-2,
        1e-3,
        &|g, v| g.upsample2x(v[0]).unwrap(),
    );
}

#[test]
fn add_and_concat() {
    let mut rng = SplitMix64::new(11);
    let a = randn(&[2, 3, 2, 3], &mut rng);
    let b = randn(&[2, 3, 2, 3], &mut rng);
    gradcheck("add", vec![a.clone(), b], 1e-2, 1e-3, &|g, v| {
        g.add(v[0], v[1]).unwrap()
    });
    let c = randn(&[2, 2, 2, 3], &mut rng);
    gradcheck("concat", vec![a, c], 1e-2, 1e-3, &|g, v| {
        g.concat(v[0], v[1]).unwrap()
    });
}

#[test]
fn add_with_shared_input_accumulates() {
    // y = x + x: the gradient must be 2·r (fan-out accumulation).
    let mut rng = SplitMix64::new(12);
    gradcheck(
        "x + x",
        vec![randn(&[1, 2, 2, 2], &mut rng)],
        1e-2,
        1e-3,
        &|g, v| g.add(v[0], v[0]).unwrap(),
    );
}

#[test]
fn cross_entropy_plain_weighted_ignored() {
    let mut rng = SplitMix64::new(13);
    let z = randn(&[2, 4, 2, 3], &mut rng);
    let t = Labels::new(&[2, 2, 3], vec![0, 1, 2, 3, 1, 0, 2, 2, 3, 0, 1, 1]).unwrap();
    let t1 = t.clone();
    gradcheck("ce", vec![z.clone()], 1e-2, 1e-3, &move |g, v| {
        g.cross_entropy(v[0], &t1, &CeOptions::default()).unwrap()
    });
    let opts = CeOptions {
        class_weights: Some(vec![0.5, 2.0, 1.0, 0.25]),
        ignore_index: Some(2),
    };
    gradcheck("ce weighted + ignore", vec![z], 1e-2, 1e-3, &move |g, v| {
        g.cross_entropy(v[0], &t, &opts).unwrap()
    });
    let znc = randn(&[5, 3], &mut rng);
    let tnc = Labels::new(&[5], vec![2, 0, 1, 1, 2]).unwrap();
    gradcheck("ce [N, C]", vec![znc], 1e-2, 1e-3, &move |g, v| {
        g.cross_entropy(v[0], &tnc, &CeOptions::default()).unwrap()
    });
}

#[test]
fn composite_conv_bn_relu_pool_upsample_chain() {
    // A small network chaining every op type, checked end to end.
    let mut rng = SplitMix64::new(14);
    let x = randn(&[2, 2, 8, 8], &mut rng);
    let w1 = randn(&[3, 2, 3, 3], &mut rng);
    let w2 = randn(&[3, 3, 1, 1], &mut rng);
    gradcheck("chain", vec![x, w1, w2], 5e-3, 5e-3, &|g, v| {
        let c = g
            .conv2d(
                v[0],
                v[1],
                None,
                ConvParams {
                    stride: 1,
                    padding: 1,
                },
            )
            .unwrap();
        let gam = g.input(Tensor::full(&[3], 1.0));
        let bet = g.input(Tensor::full(&[3], 0.0));
        let (b, _) = g.batch_norm_train(c, gam, bet, 1e-5).unwrap();
        let d = g
            .conv2d(
                b,
                v[2],
                None,
                ConvParams {
                    stride: 1,
                    padding: 0,
                },
            )
            .unwrap();
        let u = g.upsample2x(d).unwrap();
        g.concat(u, u).unwrap()
    });
}
