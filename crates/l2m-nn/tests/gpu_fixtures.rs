//! The wgpu kernels against the PyTorch fixtures `datasets/fixtures/op_*.safetensors`
//! (float64 references stored as float32), with the tolerance rule of the fixture
//! README §6: per element `|cand − ref| ≤ atol + rtol·|ref|`,
//! `atol = max(abs_floor, scale_rel·S, global_rel·G)`. Every expected key of each
//! file (`out.*`, `out_eval.*`, `grad.*`, `buffer_after.*`, `adam<s>.*`) must be
//! produced and checked, so a fixture cannot pass by skipping keys. The composite
//! fixtures (`conv_bn_relu`, `basic_block`) chain the kernels forward and backward.
//!
//! Without a GPU adapter the tests print why and `SKIPPED: no GPU adapter`, and FAIL
//! when `L2M_REQUIRE_GPU_ADAPTER=1`. A missing fixture folder fails the test.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;
use common::{ctx, fixtures_dir};
use std::collections::{BTreeMap, BTreeSet, HashMap};

use l2m_nn::gpu::ops::{
    self, AdamConfig, Conv2dOpts, CrossEntropyOpts, MaxPool2dOpts, RunningStats,
};
use l2m_nn::gpu::{DType, GpuContext, GpuTensor};
use safetensors::SafeTensors;

struct Fixture {
    name: String,
    bytes: Vec<u8>,
    meta: HashMap<String, String>,
    checked: BTreeSet<String>,
    worst: (String, f64),
}

impl Fixture {
    fn load(name: &str) -> Fixture {
        let path = fixtures_dir().join(format!("{name}.safetensors"));
        let bytes =
            std::fs::read(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
        let (_, md) = SafeTensors::read_metadata(&bytes)
            .unwrap_or_else(|e| panic!("{name}: bad header: {e}"));
        let meta = md.metadata().clone().unwrap_or_default();
        Fixture {
            name: name.to_string(),
            bytes,
            meta,
            checked: BTreeSet::new(),
            worst: (String::new(), 0.0),
        }
    }

    fn st(&self) -> SafeTensors<'_> {
        SafeTensors::deserialize(&self.bytes).expect("safetensors")
    }

    fn keys(&self) -> Vec<String> {
        let mut k: Vec<String> = self.st().names().into_iter().cloned().collect();
        k.sort();
        k
    }

    fn meta(&self, key: &str) -> &str {
        self.meta
            .get(key)
            .unwrap_or_else(|| panic!("{}: metadata `{key}` missing", self.name))
    }

    fn meta_f32(&self, key: &str) -> f32 {
        self.meta(key)
            .parse()
            .unwrap_or_else(|e| panic!("{}: metadata `{key}`: {e}", self.name))
    }

    fn has(&self, key: &str) -> bool {
        self.st().tensor(key).is_ok()
    }

    fn f32(&self, key: &str) -> (Vec<f32>, Vec<usize>) {
        let st = self.st();
        let v = st
            .tensor(key)
            .unwrap_or_else(|e| panic!("{}: tensor `{key}`: {e}", self.name));
        assert_eq!(
            v.dtype(),
            safetensors::Dtype::F32,
            "{}: `{key}` dtype",
            self.name
        );
        let data = v
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        (data, v.shape().to_vec())
    }

    fn i64(&self, key: &str) -> (Vec<i64>, Vec<usize>) {
        let st = self.st();
        let v = st
            .tensor(key)
            .unwrap_or_else(|e| panic!("{}: tensor `{key}`: {e}", self.name));
        assert_eq!(
            v.dtype(),
            safetensors::Dtype::I64,
            "{}: `{key}` dtype",
            self.name
        );
        let data = v
            .data()
            .chunks_exact(8)
            .map(|b| i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
            .collect();
        (data, v.shape().to_vec())
    }

    fn up(&self, c: &GpuContext, key: &str) -> GpuTensor {
        let (d, s) = self.f32(key);
        c.upload(&d, &s).expect("upload")
    }

    /// G: the largest |ref| over the `grad.<param>` keys (not `grad.input.*`).
    fn global_grad_max(&self) -> f64 {
        self.keys()
            .iter()
            .filter(|k| k.starts_with("grad.") && !k.starts_with("grad.input."))
            .flat_map(|k| self.f32(k).0)
            .fold(0.0f64, |m, v| m.max(f64::from(v).abs()))
    }

    /// Checks `cand` against key `key` with the README §6 rule.
    fn check(&mut self, key: &str, cand: &[f32]) {
        let (want, _) = self.f32(key);
        assert_eq!(cand.len(), want.len(), "{}: `{key}` length", self.name);
        let class = self.meta("tolerance_class").to_string();
        assert_eq!(
            class, "op",
            "{}: these tests use the op tolerance row",
            self.name
        );
        let (rtol, scale_rel, global_rel, abs_floor) = if key.starts_with("adam") {
            (1e-6, 0.0, 0.0, 1e-6)
        } else if key.starts_with("grad.") && !key.starts_with("grad.input.") {
            (1e-4, 1e-6, 1e-6, 1e-5)
        } else {
            (1e-4, 1e-6, 0.0, 1e-5)
        };
        let s = want.iter().fold(0.0f64, |m, &v| m.max(f64::from(v).abs()));
        let g = if global_rel > 0.0 {
            self.global_grad_max()
        } else {
            0.0
        };
        let atol = f64::max(abs_floor, f64::max(scale_rel * s, global_rel * g));
        let mut worst = (0usize, 0.0f64);
        for (i, (&c, &r)) in cand.iter().zip(&want).enumerate() {
            let (c, r) = (f64::from(c), f64::from(r));
            let ratio = if c.is_finite() {
                (c - r).abs() / (atol + rtol * r.abs())
            } else {
                f64::INFINITY
            };
            if ratio > worst.1 || ratio.is_nan() {
                worst = (i, if ratio.is_nan() { f64::INFINITY } else { ratio });
            }
        }
        let (i, ratio) = worst;
        assert!(
            ratio <= 1.0,
            "{}: `{key}` element {i} is {} but the fixture holds {} (error/tolerance {ratio:.3}, atol {atol:e}, rtol {rtol:e})",
            self.name,
            cand[i],
            want[i]
        );
        if ratio >= self.worst.1 {
            self.worst = (key.to_string(), ratio);
        }
        self.checked.insert(key.to_string());
    }

    fn check_t(&mut self, c: &GpuContext, key: &str, t: &GpuTensor) {
        let (_, shape) = self.f32(key);
        assert_eq!(t.shape, shape, "{}: `{key}` shape", self.name);
        let v = c.download(t).expect("download");
        self.check(key, &v);
    }

    /// `adam1.<p>` for every parameter: one Adam step from `param.<p>` fed the
    /// fixture's `grad.<p>` (README §7.2).
    fn check_adam1(&mut self, c: &GpuContext) {
        let cfg = self.adam_cfg();
        for key in self.keys() {
            let Some(p) = key.strip_prefix("adam1.") else {
                continue;
            };
            let param = self.up(c, &format!("param.{p}"));
            let grad = self.up(c, &format!("grad.{p}"));
            let m = c.zeros(&param.shape, DType::F32).unwrap();
            let v = c.zeros(&param.shape, DType::F32).unwrap();
            ops::adam_step(c, &param, &grad, &m, &v, 1, cfg).unwrap();
            self.check_t(c, &key, &param);
        }
    }

    fn adam_cfg(&self) -> AdamConfig {
        let get = |k: &str, d: f32| {
            self.meta
                .get(k)
                .map_or(d, |v| v.parse().expect("adam metadata"))
        };
        AdamConfig {
            lr: get("adam_lr", 2e-4),
            beta1: get("adam_beta1", 0.5),
            beta2: get("adam_beta2", 0.999),
            eps: get("adam_eps", 1e-8),
            weight_decay: 0.0,
        }
    }

    /// Every expected key was produced and checked.
    fn finish(self) {
        let expected: BTreeSet<String> = self
            .keys()
            .into_iter()
            .filter(|k| {
                k.starts_with("out.")
                    || k.starts_with("out_eval.")
                    || k.starts_with("grad.")
                    || k.starts_with("buffer_after.")
                    || k.strip_prefix("adam")
                        .is_some_and(|r| r.starts_with(|ch: char| ch.is_ascii_digit()))
            })
            .collect();
        let missing: Vec<&String> = expected.difference(&self.checked).collect();
        assert!(
            missing.is_empty(),
            "{}: expected keys not checked: {missing:?}",
            self.name
        );
        eprintln!(
            "{}: {} keys pass, worst error/tolerance {:.3} at `{}`",
            self.name,
            self.checked.len(),
            self.worst.1,
            self.worst.0
        );
    }
}

fn conv_opts(fx: &Fixture) -> Conv2dOpts {
    let s: usize = fx.meta("stride").parse().unwrap();
    let p: usize = fx.meta("padding").parse().unwrap();
    Conv2dOpts::new(s, p)
}

#[test]
fn fixture_conv2d() {
    let Some(c) = ctx() else { return };
    let mut names: Vec<String> = std::fs::read_dir(fixtures_dir())
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("op_conv2d_") && n.ends_with(".safetensors"))
        .map(|n| n.trim_end_matches(".safetensors").to_string())
        .collect();
    names.sort();
    assert!(
        names.len() >= 8,
        "expected the 8 conv2d fixtures, found {names:?}"
    );
    for name in names {
        let mut fx = Fixture::load(&name);
        assert_eq!(fx.meta("kind"), "conv2d");
        let opts = conv_opts(&fx);
        let bias = fx.meta("bias") == "true";
        let x = fx.up(c, "input.x");
        let w = fx.up(c, "param.weight");
        let b = bias.then(|| fx.up(c, "param.bias"));
        let dy = fx.up(c, "input.dy");
        let y = ops::conv2d_forward(c, &x, &w, b.as_ref(), opts).unwrap();
        fx.check_t(c, "out.y", &y);
        let g = ops::conv2d_backward(c, &x, &w, &dy, bias, opts).unwrap();
        fx.check_t(c, "grad.input.x", &g.dx);
        fx.check_t(c, "grad.weight", &g.dw);
        if let Some(db) = &g.db {
            fx.check_t(c, "grad.bias", db);
        }
        fx.check_adam1(c);
        fx.finish();
    }
}

#[test]
fn fixture_batchnorm2d() {
    let Some(c) = ctx() else { return };
    for name in ["op_batchnorm2d", "op_batchnorm2d_n4"] {
        let mut fx = Fixture::load(name);
        let eps = fx.meta_f32("bn_eps");
        let mom = fx.meta_f32("bn_momentum");
        let x = fx.up(c, "input.x");
        let dy = fx.up(c, "input.dy");
        let (g, b) = (fx.up(c, "param.weight"), fx.up(c, "param.bias"));
        let (rm, rv) = (
            fx.up(c, "param.running_mean"),
            fx.up(c, "param.running_var"),
        );
        let ye = ops::batch_norm_eval_forward(c, &x, &g, &b, &rm, &rv, eps).unwrap();
        fx.check_t(c, "out_eval.y", &ye);
        let run = RunningStats {
            mean: &rm,
            var: &rv,
            momentum: mom,
        };
        let (y, stats) = ops::batch_norm_train_forward(c, &x, &g, &b, Some(run), eps).unwrap();
        fx.check_t(c, "out.y", &y);
        fx.check_t(c, "buffer_after.running_mean", &rm);
        fx.check_t(c, "buffer_after.running_var", &rv);
        let gr = ops::batch_norm_backward(c, &x, &dy, &g, &stats, eps).unwrap();
        fx.check_t(c, "grad.input.x", &gr.dx);
        fx.check_t(c, "grad.weight", &gr.dgamma);
        fx.check_t(c, "grad.bias", &gr.dbeta);
        fx.check_adam1(c);
        fx.finish();
    }
}

#[test]
fn fixture_relu_maxpool_upsample_concat() {
    let Some(c) = ctx() else { return };
    let mut fx = Fixture::load("op_relu");
    let (x, dy) = (fx.up(c, "input.x"), fx.up(c, "input.dy"));
    fx.check_t(c, "out.y", &ops::relu_forward(c, &x).unwrap());
    fx.check_t(c, "grad.input.x", &ops::relu_backward(c, &x, &dy).unwrap());
    fx.finish();

    for name in [
        "op_maxpool2d_k3_s2_p1",
        "op_maxpool2d_k3_s2_p1_even",
        "op_maxpool2d_k3_s2_p1_ties",
    ] {
        let mut fx = Fixture::load(name);
        let o = MaxPool2dOpts {
            kernel: fx.meta("kernel").parse().unwrap(),
            stride: fx.meta("stride").parse().unwrap(),
            padding: fx.meta("padding").parse().unwrap(),
        };
        let (x, dy) = (fx.up(c, "input.x"), fx.up(c, "input.dy"));
        let out = ops::max_pool2d_forward(c, &x, o).unwrap();
        fx.check_t(c, "out.y", &out.y);
        let dx = ops::max_pool2d_backward(c, &dy, &out.indices, &x.shape, o).unwrap();
        fx.check_t(c, "grad.input.x", &dx);
        fx.finish();
    }

    for name in ["op_upsample_bilinear2x", "op_upsample_bilinear2x_h1"] {
        let mut fx = Fixture::load(name);
        let (x, dy) = (fx.up(c, "input.x"), fx.up(c, "input.dy"));
        fx.check_t(
            c,
            "out.y",
            &ops::upsample_bilinear2x_forward(c, &x).unwrap(),
        );
        fx.check_t(
            c,
            "grad.input.x",
            &ops::upsample_bilinear2x_backward(c, &dy).unwrap(),
        );
        fx.finish();
    }

    let mut fx = Fixture::load("op_concat");
    let (a, b, dy) = (
        fx.up(c, "input.a"),
        fx.up(c, "input.b"),
        fx.up(c, "input.dy"),
    );
    fx.check_t(c, "out.y", &ops::concat_channels(c, &[&a, &b]).unwrap());
    let parts = ops::split_channels(c, &dy, &[a.shape[1], b.shape[1]]).unwrap();
    fx.check_t(c, "grad.input.a", &parts[0]);
    fx.check_t(c, "grad.input.b", &parts[1]);
    fx.finish();
}

#[test]
fn fixture_cross_entropy() {
    let Some(c) = ctx() else { return };
    for name in [
        "op_cross_entropy",
        "op_cross_entropy_large_logits",
        "op_cross_entropy_nc",
    ] {
        let mut fx = Fixture::load(name);
        let z = fx.up(c, "input.logits");
        let (t, ts) = fx.i64("target.y");
        let t = c.upload_targets(&t, &ts).unwrap();
        let opts = CrossEntropyOpts::default();
        let out = ops::cross_entropy_forward(c, &z, &t, opts).unwrap();
        fx.check_t(c, "out.loss", &out.loss);
        let dz = ops::cross_entropy_backward(c, &z, &t, opts, &out.total_weight, None).unwrap();
        fx.check_t(c, "grad.input.logits", &dz);
        fx.finish();
    }
}

#[test]
fn fixture_adam_three_steps() {
    let Some(c) = ctx() else { return };
    let mut fx = Fixture::load("op_adam");
    let cfg = fx.adam_cfg();
    for p in ["a", "b", "c"] {
        let param = fx.up(c, &format!("param.{p}"));
        let m = c.zeros(&param.shape, DType::F32).unwrap();
        let v = c.zeros(&param.shape, DType::F32).unwrap();
        for s in 1..=3u32 {
            let g = fx.up(c, &format!("input.grad{s}.{p}"));
            ops::adam_step(c, &param, &g, &m, &v, s, cfg).unwrap();
            fx.check_t(c, &format!("adam{s}.{p}"), &param);
        }
    }
    fx.finish();
}

/// Forward state of one conv → BN → (ReLU) unit, for the backward pass.
struct Unit {
    x: GpuTensor,
    pre_bn: GpuTensor,
    stats: ops::BatchNormStats,
    out: GpuTensor,
}

struct Chain<'a> {
    c: &'a GpuContext,
    fx: &'a Fixture,
    eps: f32,
    mom: f32,
    /// Running statistics, updated by the train forward, keyed by BN prefix.
    running: BTreeMap<String, (GpuTensor, GpuTensor)>,
}

impl Chain<'_> {
    fn param_input(&self) -> GpuTensor {
        self.fx.up(self.c, "input.x")
    }

    fn param(&self, key: &str) -> GpuTensor {
        self.fx.up(self.c, &format!("param.{key}"))
    }

    /// conv (prefix `conv`) → BN (prefix `bn`), train or eval mode, optional ReLU.
    fn unit(
        &mut self,
        x: &GpuTensor,
        conv: &str,
        bn: &str,
        opts: Conv2dOpts,
        relu: bool,
        train: bool,
    ) -> Unit {
        let c = self.c;
        let w = self.param(&format!("{conv}.weight"));
        let bias_key = format!("param.{conv}.bias");
        let b = self.fx.has(&bias_key).then(|| self.fx.up(c, &bias_key));
        let pre_bn = ops::conv2d_forward(c, x, &w, b.as_ref(), opts).unwrap();
        let (g, beta) = (
            self.param(&format!("{bn}.weight")),
            self.param(&format!("{bn}.bias")),
        );
        let (bn_out, stats) = if train {
            let (rm, rv) = self
                .running
                .entry(bn.to_string())
                .or_insert_with(|| {
                    (
                        self.fx.up(c, &format!("param.{bn}.running_mean")),
                        self.fx.up(c, &format!("param.{bn}.running_var")),
                    )
                })
                .clone();
            let run = RunningStats {
                mean: &rm,
                var: &rv,
                momentum: self.mom,
            };
            ops::batch_norm_train_forward(c, &pre_bn, &g, &beta, Some(run), self.eps).unwrap()
        } else {
            let (rm, rv) = (
                self.param(&format!("{bn}.running_mean")),
                self.param(&format!("{bn}.running_var")),
            );
            let y =
                ops::batch_norm_eval_forward(c, &pre_bn, &g, &beta, &rm, &rv, self.eps).unwrap();
            let z = c.zeros(&[g.len()], DType::F32).unwrap();
            (
                y,
                ops::BatchNormStats {
                    mean: z.clone(),
                    var: z,
                },
            )
        };
        let out = if relu {
            ops::relu_forward(c, &bn_out).unwrap()
        } else {
            bn_out
        };
        Unit {
            x: x.clone(),
            pre_bn,
            stats,
            out,
        }
    }

    /// Backward through a unit given dL/d(unit output before any ReLU); returns dL/dx
    /// and records the parameter gradients under `grads`.
    fn unit_back(
        &self,
        u: &Unit,
        dbn_out: &GpuTensor,
        conv: &str,
        bn: &str,
        opts: Conv2dOpts,
        grads: &mut BTreeMap<String, GpuTensor>,
    ) -> GpuTensor {
        let c = self.c;
        let g = self.param(&format!("{bn}.weight"));
        let gb = ops::batch_norm_backward(c, &u.pre_bn, dbn_out, &g, &u.stats, self.eps).unwrap();
        grads.insert(format!("grad.{bn}.weight"), gb.dgamma);
        grads.insert(format!("grad.{bn}.bias"), gb.dbeta);
        let w = self.param(&format!("{conv}.weight"));
        let has_bias = self.fx.has(&format!("param.{conv}.bias"));
        let gc = ops::conv2d_backward(c, &u.x, &w, &gb.dx, has_bias, opts).unwrap();
        grads.insert(format!("grad.{conv}.weight"), gc.dw);
        if let Some(db) = gc.db {
            grads.insert(format!("grad.{conv}.bias"), db);
        }
        gc.dx
    }
}

#[test]
fn fixture_conv_bn_relu() {
    let Some(c) = ctx() else { return };
    let mut fx = Fixture::load("op_conv_bn_relu");
    let opts = Conv2dOpts::new(1, fx.meta("padding").parse().unwrap());
    let mut ch = Chain {
        c,
        fx: &fx,
        eps: fx.meta_f32("bn_eps"),
        mom: fx.meta_f32("bn_momentum"),
        running: BTreeMap::new(),
    };
    let x = ch.param_input();
    let ev = ch.unit(&x, "0", "1", opts, true, false);
    let u = ch.unit(&x, "0", "1", opts, true, true);
    let dy = fx.up(c, "input.dy");
    let dpre = ops::relu_backward(c, &u.out, &dy).unwrap();
    let mut grads = BTreeMap::new();
    let dx = ch.unit_back(&u, &dpre, "0", "1", opts, &mut grads);
    let running = std::mem::take(&mut ch.running);
    drop(ch);
    fx.check_t(c, "out_eval.y", &ev.out);
    fx.check_t(c, "out.y", &u.out);
    fx.check_t(c, "grad.input.x", &dx);
    for (k, t) in &grads {
        fx.check_t(c, k, t);
    }
    let (rm, rv) = &running["1"];
    fx.check_t(c, "buffer_after.1.running_mean", rm);
    fx.check_t(c, "buffer_after.1.running_var", rv);
    fx.check_adam1(c);
    fx.finish();
}

#[test]
fn fixture_basic_blocks() {
    let Some(c) = ctx() else { return };
    for name in ["op_basic_block_s1", "op_basic_block_s2"] {
        let mut fx = Fixture::load(name);
        let stride: usize = fx.meta("stride").parse().unwrap();
        let o1 = Conv2dOpts::new(stride, 1);
        let o2 = Conv2dOpts::new(1, 1);
        let od = Conv2dOpts::new(stride, 0);
        let has_down = fx.has("param.downsample.0.weight");
        let mut ch = Chain {
            c,
            fx: &fx,
            eps: fx.meta_f32("bn_eps"),
            mom: fx.meta_f32("bn_momentum"),
            running: BTreeMap::new(),
        };
        let x = ch.param_input();
        let dy = fx.up(c, "input.dy");
        let block = |ch: &mut Chain<'_>, train: bool| {
            let u1 = ch.unit(&x, "conv1", "bn1", o1, true, train);
            let u2 = ch.unit(&u1.out, "conv2", "bn2", o2, false, train);
            let ud =
                has_down.then(|| ch.unit(&x, "downsample.0", "downsample.1", od, false, train));
            let identity = ud.as_ref().map_or(&x, |u| &u.out);
            let sum = ops::add(c, &u2.out, identity).unwrap();
            let out = ops::relu_forward(c, &sum).unwrap();
            (u1, u2, ud, out)
        };
        let (_, _, _, eval_out) = block(&mut ch, false);
        let (u1, u2, ud, out) = block(&mut ch, true);
        // Backward: relu, then the add sends dsum to both branches.
        let dsum = ops::relu_backward(c, &out, &dy).unwrap();
        let mut grads = BTreeMap::new();
        let dmid = ch.unit_back(&u2, &dsum, "conv2", "bn2", o2, &mut grads);
        let dmid_pre = ops::relu_backward(c, &u1.out, &dmid).unwrap();
        let dx = ch.unit_back(&u1, &dmid_pre, "conv1", "bn1", o1, &mut grads);
        match &ud {
            Some(ud) => {
                let dxd = ch.unit_back(ud, &dsum, "downsample.0", "downsample.1", od, &mut grads);
                ops::add_assign(c, &dx, &dxd).unwrap();
            }
            None => ops::add_assign(c, &dx, &dsum).unwrap(),
        }
        let running = std::mem::take(&mut ch.running);
        drop(ch);
        fx.check_t(c, "out_eval.y", &eval_out);
        fx.check_t(c, "out.y", &out);
        fx.check_t(c, "grad.input.x", &dx);
        for (k, t) in &grads {
            fx.check_t(c, k, t);
        }
        for (bn, (rm, rv)) in &running {
            fx.check_t(c, &format!("buffer_after.{bn}.running_mean"), rm);
            fx.check_t(c, &format!("buffer_after.{bn}.running_var"), rv);
        }
        fx.check_adam1(c);
        fx.finish();
    }
}
