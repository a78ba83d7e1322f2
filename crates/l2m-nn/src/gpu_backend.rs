//! [`GpuBackend`]: the [`Backend`] trait on the wgpu kernels of [`crate::gpu`],
//! with tensors that live on the device.
//!
//! Every op takes its operands' device buffers as they are (a host operand
//! is uploaded, once per use) and returns device tensors, so parameters,
//! activations, gradients, batch statistics, pooling indices and the
//! optimiser's moments stay on the device across ops and training steps;
//! the host sees values only when it reads them ([`Tensor::data`]: the
//! loss, metrics, a checkpoint, a prediction it uses). [`GpuBackend::transfers`]
//! counts the traffic.
//!
//! [`GpuBackend::host_resident`] keeps the behaviour this backend had
//! before (`1bbf0b3`): every op uploads its operands and reads its results
//! back, so a step pays two transfers an op. It exists to measure the
//! difference in one run (`benches/train_step.rs --gpu`).
//!
//! Eval-mode batch-norm backward has no GPU kernel and runs on the CPU
//! reference (nothing in training needs it).

use std::sync::Arc;

use crate::backend::{
    AdamItem, AdamStep, Backend, BnBatchStats, CeOptions, ConvGrads, ConvParams, Device,
    PoolIndices, PoolParams,
};
use crate::cpu::CpuBackend;
use crate::error::{NnError, Result};
use crate::gpu::ops::{self, AdamConfig, Conv2dOpts, CrossEntropyOpts, MaxPool2dOpts};
use crate::gpu::{GpuContext, GpuError, GpuTensor, Transfers};
use crate::tensor::{Labels, Tensor};

/// The wgpu backend behind the [`Backend`] trait.
#[derive(Debug)]
pub struct GpuBackend {
    ctx: Arc<GpuContext>,
    cpu: CpuBackend,
    resident: bool,
}

fn gerr(e: GpuError) -> NnError {
    NnError::Device(e.to_string())
}

/// For test harnesses, the one rule of every GPU test when no adapter
/// could be opened (`error`): under `L2M_REQUIRE_GPU_ADAPTER=1` (CI, where
/// lavapipe provides one) that is a failure, so this panics; otherwise it
/// prints `SKIPPED: no GPU adapter` and the caller skips the test.
pub fn skip_without_adapter(error: &dyn std::fmt::Display) {
    if std::env::var("L2M_REQUIRE_GPU_ADAPTER").as_deref() == Ok("1") {
        panic!("L2M_REQUIRE_GPU_ADAPTER=1 but no GPU adapter: {error}");
    }
    eprintln!("no GPU adapter ({error})\nSKIPPED: no GPU adapter");
}

impl GpuBackend {
    /// Opens the default adapter; fails with [`NnError::Device`] when none exists.
    pub fn new() -> Result<Self> {
        Ok(Self::with_context(
            Arc::new(GpuContext::new().map_err(gerr)?),
            true,
        ))
    }
    /// The backend as it was before tensors lived on the device: every op
    /// uploads its operands and reads its results back (host tensors in and
    /// out). Same kernels, same results; for measuring what residency saves.
    pub fn host_resident() -> Result<Self> {
        Ok(Self::with_context(
            Arc::new(GpuContext::new().map_err(gerr)?),
            false,
        ))
    }
    /// A backend on an existing context; `resident` chooses device-resident
    /// tensors (the default) or the host-resident behaviour.
    pub fn with_context(ctx: Arc<GpuContext>, resident: bool) -> Self {
        Self {
            ctx,
            cpu: CpuBackend::new(),
            resident,
        }
    }
    /// The wgpu context.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }
    /// The shared wgpu context (for another backend on the same device).
    pub fn context_arc(&self) -> &Arc<GpuContext> {
        &self.ctx
    }
    /// True when results stay on the device ([`GpuBackend::new`]).
    pub fn is_resident(&self) -> bool {
        self.resident
    }
    /// Host↔device traffic of this backend's context so far.
    pub fn transfers(&self) -> Transfers {
        self.ctx.transfers()
    }
    /// The device buffer of `t`: its own when it lives in this context,
    /// else an upload.
    fn g(&self, t: &Tensor) -> Result<GpuTensor> {
        if let Some(v) = t.device_view(&self.ctx) {
            return Ok(v);
        }
        self.ctx.upload(t.try_data()?, t.shape()).map_err(gerr)
    }
    /// A kernel's result as a tensor: on the device, or read back when host-resident.
    fn out(&self, t: GpuTensor) -> Result<Tensor> {
        if self.resident {
            let shape = t.shape.clone();
            Ok(Tensor::from_device(&shape, t, self.ctx.clone()))
        } else {
            Tensor::new(t.shape(), self.ctx.download(&t).map_err(gerr)?)
        }
    }
    /// The buffer an in-place kernel writes into `t`: `t` moves to this
    /// device (or, host-resident, a temporary upload that [`Self::written`]
    /// reads back).
    fn for_write(&self, t: &mut Tensor) -> Result<GpuTensor> {
        if !self.resident {
            return self.g(t);
        }
        if t.device_view(&self.ctx).is_none() {
            let buf = self.ctx.upload(t.try_data()?, t.shape()).map_err(gerr)?;
            *t = Tensor::from_device(t.shape(), buf, self.ctx.clone());
        }
        t.device_for_write(&self.ctx)?
            .ok_or_else(|| NnError::Device("in-place op: tensor is not on this device".into()))
    }
    /// Completes an in-place write started by [`Self::for_write`].
    fn written(&self, t: &mut Tensor, buf: &GpuTensor) -> Result<()> {
        if !self.resident {
            *t = Tensor::new(t.shape(), self.ctx.download(buf).map_err(gerr)?)?;
        }
        Ok(())
    }
    fn bn_train(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        eps: f32,
        relu: bool,
    ) -> Result<(Tensor, BnBatchStats)> {
        let (gx, gg, gb) = (self.g(x)?, self.g(gamma)?, self.g(beta)?);
        let (y, st) = ops::batch_norm_train_forward_act(&self.ctx, &gx, &gg, &gb, None, eps, relu)
            .map_err(gerr)?;
        let [n, _, h, w] = x.dims4("batch_norm input")?;
        Ok((
            self.out(y)?,
            BnBatchStats {
                mean: self.out(st.mean)?,
                var: self.out(st.var)?,
                invstd: None,
                eps,
                count: n * h * w,
            },
        ))
    }
    /// Eval-mode batch norm with `[gamma, beta, running mean, running var]`.
    fn bn_eval(&self, x: &Tensor, p: [&Tensor; 4], eps: f32, relu: bool) -> Result<Tensor> {
        let gx = self.g(x)?;
        let [gg, gb, gm, gv] = [self.g(p[0])?, self.g(p[1])?, self.g(p[2])?, self.g(p[3])?];
        let y = ops::batch_norm_eval_forward_act(&self.ctx, &gx, &gg, &gb, &gm, &gv, eps, relu)
            .map_err(gerr)?;
        self.out(y)
    }
    fn conv_opts(p: ConvParams) -> Conv2dOpts {
        Conv2dOpts {
            stride: [p.stride, p.stride],
            padding: [p.padding, p.padding],
        }
    }
    fn pool_opts(p: PoolParams) -> MaxPool2dOpts {
        MaxPool2dOpts {
            kernel: p.kernel,
            stride: p.stride,
            padding: p.padding,
        }
    }
}

impl Backend for GpuBackend {
    fn device(&self) -> Device {
        Device::Gpu
    }

    fn adopt(&self, t: Tensor) -> Tensor {
        if !self.resident || t.device_view(&self.ctx).is_some() {
            return t;
        }
        let up = t
            .try_data()
            .ok()
            .and_then(|d| self.ctx.upload(d, t.shape()).ok());
        match up {
            Some(buf) => Tensor::from_device(t.shape(), buf, self.ctx.clone()),
            None => t,
        }
    }

    fn conv2d(&self, x: &Tensor, w: &Tensor, b: Option<&Tensor>, p: ConvParams) -> Result<Tensor> {
        let (gx, gw) = (self.g(x)?, self.g(w)?);
        let gb = b.map(|b| self.g(b)).transpose()?;
        let y = ops::conv2d_forward(&self.ctx, &gx, &gw, gb.as_ref(), Self::conv_opts(p))
            .map_err(gerr)?;
        self.out(y)
    }

    fn conv2d_backward(
        &self,
        x: &Tensor,
        w: &Tensor,
        dy: &Tensor,
        p: ConvParams,
        has_bias: bool,
        need_dx: bool,
    ) -> Result<ConvGrads> {
        let (gx, gw, gdy) = (self.g(x)?, self.g(w)?, self.g(dy)?);
        let o = Self::conv_opts(p);
        let dx = if need_dx {
            let d = ops::conv2d_backward_input(&self.ctx, &gdy, &gw, &gx.shape, o).map_err(gerr)?;
            Some(self.out(d)?)
        } else {
            None
        };
        let dw = ops::conv2d_backward_weight(&self.ctx, &gx, &gdy, &gw.shape, o).map_err(gerr)?;
        let db = if has_bias {
            Some(self.out(ops::conv2d_backward_bias(&self.ctx, &gdy).map_err(gerr)?)?)
        } else {
            None
        };
        Ok(ConvGrads {
            dx,
            dw: self.out(dw)?,
            db,
        })
    }

    fn batch_norm_train(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        eps: f32,
    ) -> Result<(Tensor, BnBatchStats)> {
        self.bn_train(x, gamma, beta, eps, false)
    }

    fn batch_norm_relu_train(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        eps: f32,
    ) -> Result<(Tensor, BnBatchStats)> {
        self.bn_train(x, gamma, beta, eps, true)
    }

    fn batch_norm_relu_eval(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        mean: &Tensor,
        var: &Tensor,
        eps: f32,
    ) -> Result<Tensor> {
        self.bn_eval(x, [gamma, beta, mean, var], eps, true)
    }

    fn add_relu(&self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        let y = ops::add_relu(&self.ctx, &self.g(a)?, &self.g(b)?).map_err(gerr)?;
        self.out(y)
    }

    fn batch_norm_train_backward(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        stats: &BnBatchStats,
        dy: &Tensor,
    ) -> Result<(Tensor, Tensor, Tensor)> {
        let (gx, gg, gdy) = (self.g(x)?, self.g(gamma)?, self.g(dy)?);
        let st = ops::BatchNormStats {
            mean: self.g(&stats.mean)?,
            var: self.g(&stats.var)?,
        };
        let g =
            ops::batch_norm_backward(&self.ctx, &gx, &gdy, &gg, &st, stats.eps).map_err(gerr)?;
        Ok((self.out(g.dx)?, self.out(g.dgamma)?, self.out(g.dbeta)?))
    }

    fn batch_norm_eval(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        mean: &Tensor,
        var: &Tensor,
        eps: f32,
    ) -> Result<Tensor> {
        self.bn_eval(x, [gamma, beta, mean, var], eps, false)
    }

    fn batch_norm_eval_backward(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        mean: &Tensor,
        var: &Tensor,
        eps: f32,
        dy: &Tensor,
    ) -> Result<(Tensor, Tensor, Tensor)> {
        self.cpu
            .batch_norm_eval_backward(x, gamma, mean, var, eps, dy)
    }

    fn bn_running_update(
        &self,
        running: &mut Tensor,
        batch: &Tensor,
        momentum: f32,
        unbias: Option<f64>,
    ) -> Result<()> {
        crate::tensor::check_same(
            running.shape(),
            batch.shape(),
            "batch norm running statistic",
        )?;
        let b = self.g(batch)?;
        let r = self.for_write(running)?;
        let factor = unbias.unwrap_or(1.0) as f32;
        ops::running_update(&self.ctx, &r, &b, momentum, factor).map_err(gerr)?;
        self.written(running, &r)
    }

    fn relu(&self, x: &Tensor) -> Tensor {
        let run = || -> Result<Tensor> {
            let y = ops::relu_forward(&self.ctx, &self.g(x)?).map_err(gerr)?;
            self.out(y)
        };
        // The trait's relu is infallible; a device failure falls back to the CPU.
        run().unwrap_or_else(|_| self.cpu.relu(x))
    }

    fn relu_backward(&self, x: &Tensor, dy: &Tensor) -> Result<Tensor> {
        let g = ops::relu_backward(&self.ctx, &self.g(x)?, &self.g(dy)?).map_err(gerr)?;
        self.out(g)
    }

    fn max_pool2d(&self, x: &Tensor, p: PoolParams) -> Result<(Tensor, PoolIndices)> {
        let r =
            ops::max_pool2d_forward(&self.ctx, &self.g(x)?, Self::pool_opts(p)).map_err(gerr)?;
        let idx = if self.resident {
            PoolIndices::Device(r.indices, self.ctx.clone())
        } else {
            PoolIndices::Host(self.ctx.download_u32(&r.indices).map_err(gerr)?)
        };
        Ok((self.out(r.y)?, idx))
    }

    fn max_pool2d_backward(
        &self,
        x_shape: &[usize],
        argmax: &PoolIndices,
        dy: &Tensor,
        p: PoolParams,
    ) -> Result<Tensor> {
        // The arg-max convention (flat index within the input plane) is shared with the CPU backend.
        let idx = match argmax {
            PoolIndices::Device(t, c) if Arc::ptr_eq(c, &self.ctx) => t.clone(),
            other => self
                .ctx
                .upload_u32(&other.to_host()?, dy.shape())
                .map_err(gerr)?,
        };
        let g =
            ops::max_pool2d_backward(&self.ctx, &self.g(dy)?, &idx, x_shape, Self::pool_opts(p))
                .map_err(gerr)?;
        self.out(g)
    }

    fn upsample_bilinear2x(&self, x: &Tensor) -> Result<Tensor> {
        let y = ops::upsample_bilinear2x_forward(&self.ctx, &self.g(x)?).map_err(gerr)?;
        self.out(y)
    }

    fn upsample_bilinear2x_backward(&self, x_shape: &[usize], dy: &Tensor) -> Result<Tensor> {
        let g = ops::upsample_bilinear2x_backward(&self.ctx, &self.g(dy)?).map_err(gerr)?;
        crate::tensor::check_same(x_shape, g.shape(), "upsample backward dx")?;
        self.out(g)
    }

    fn add(&self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        let y = ops::add(&self.ctx, &self.g(a)?, &self.g(b)?).map_err(gerr)?;
        self.out(y)
    }

    fn accumulate(&self, acc: &mut Tensor, g: &Tensor) -> Result<()> {
        crate::tensor::check_same(acc.shape(), g.shape(), "gradient accumulation")?;
        let src = self.g(g)?;
        let dst = self.for_write(acc)?;
        ops::add_assign(&self.ctx, &dst, &src).map_err(gerr)?;
        self.written(acc, &dst)
    }

    fn scale(&self, x: &Tensor, s: f32) -> Result<Tensor> {
        let y = ops::scale(&self.ctx, &self.g(x)?, s).map_err(gerr)?;
        self.out(y)
    }

    fn concat_channels(&self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        let (ga, gb) = (self.g(a)?, self.g(b)?);
        let y = ops::concat_channels(&self.ctx, &[&ga, &gb]).map_err(gerr)?;
        self.out(y)
    }

    fn split_channels(&self, x: &Tensor, ca: usize) -> Result<(Tensor, Tensor)> {
        let [_, c, _, _] = x.dims4("split input")?;
        if ca > c {
            return Err(NnError::Invalid(format!(
                "split_channels: {ca} > {c} channels"
            )));
        }
        let parts = ops::split_channels(&self.ctx, &self.g(x)?, &[ca, c - ca]).map_err(gerr)?;
        let mut it = parts.into_iter();
        match (it.next(), it.next(), it.next()) {
            (Some(a), Some(b), None) => Ok((self.out(a)?, self.out(b)?)),
            _ => Err(NnError::Device(
                "split_channels returned other than 2 parts".into(),
            )),
        }
    }

    fn cross_entropy(
        &self,
        logits: &Tensor,
        target: &Labels,
        opts: &CeOptions,
    ) -> Result<(Tensor, Tensor)> {
        let z = self.g(logits)?;
        let t = self
            .ctx
            .upload_targets(target.data(), target.shape())
            .map_err(gerr)?;
        let w = match &opts.class_weights {
            Some(w) => Some(self.ctx.upload(w, &[w.len()]).map_err(gerr)?),
            None => None,
        };
        let ignore_index = opts
            .ignore_index
            .map(|i| {
                i32::try_from(i)
                    .map_err(|_| NnError::Invalid(format!("ignore_index {i} does not fit i32")))
            })
            .transpose()?;
        let o = || CrossEntropyOpts {
            weight: w.as_ref(),
            ignore_index,
        };
        let f = ops::cross_entropy_forward(&self.ctx, &z, &t, o()).map_err(gerr)?;
        let g = ops::cross_entropy_backward(&self.ctx, &z, &t, o(), &f.total_weight, None)
            .map_err(gerr)?;
        Ok((self.out(f.loss)?, self.out(g)?))
    }

    fn adam_update(
        &self,
        p: &mut Tensor,
        g: &Tensor,
        m: &mut Tensor,
        v: &mut Tensor,
        h: AdamStep,
    ) -> Result<()> {
        let t = u32::try_from(h.t)
            .map_err(|_| NnError::Invalid(format!("adam step {} does not fit u32", h.t)))?;
        let cfg = AdamConfig {
            lr: h.lr,
            beta1: h.beta1,
            beta2: h.beta2,
            eps: h.eps,
            weight_decay: h.weight_decay,
        };
        let gg = self.g(g)?;
        let (gp, gm, gv) = (self.for_write(p)?, self.for_write(m)?, self.for_write(v)?);
        ops::adam_step(&self.ctx, &gp, &gg, &gm, &gv, t, cfg).map_err(gerr)?;
        self.written(p, &gp)?;
        self.written(m, &gm)?;
        self.written(v, &gv)
    }

    fn adam_update_all(&self, items: Vec<AdamItem<'_>>, h: AdamStep) -> Result<()> {
        if !self.resident {
            // As before residency: one update (and its transfers) per parameter.
            for it in items {
                self.adam_update(it.p, it.g, it.m, it.v, AdamStep { t: it.t, ..h })?;
            }
            return Ok(());
        }
        let mut bufs = Vec::with_capacity(items.len());
        for it in items {
            let t = u32::try_from(it.t)
                .map_err(|_| NnError::Invalid(format!("adam step {} does not fit u32", it.t)))?;
            let g = self.g(it.g)?;
            bufs.push((
                self.for_write(it.p)?,
                g,
                self.for_write(it.m)?,
                self.for_write(it.v)?,
                t,
            ));
        }
        let all: Vec<ops::AdamTensors<'_>> = bufs
            .iter()
            .map(|(param, grad, m, v, step)| ops::AdamTensors {
                param,
                grad,
                m,
                v,
                step: *step,
            })
            .collect();
        let cfg = AdamConfig {
            lr: h.lr,
            beta1: h.beta1,
            beta2: h.beta2,
            eps: h.eps,
            weight_decay: h.weight_decay,
        };
        ops::adam_step_all(&self.ctx, &all, cfg).map_err(gerr)
    }
}
