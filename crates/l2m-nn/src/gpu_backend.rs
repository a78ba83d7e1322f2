//! [`GpuBackend`]: the [`Backend`] trait on the wgpu kernels of [`crate::gpu`].
//!
//! The trait exchanges host [`Tensor`]s, so each op uploads its operands,
//! runs the WGSL kernels and downloads the result. That makes the GPU a
//! drop-in for the autograd tape, the models and the conformance runner
//! (correctness on any adapter, lavapipe included), but every op pays two
//! transfers: it is not the fast path a device-resident tensor type would be.
//! Eval-mode batch-norm backward has no GPU kernel and runs on the CPU
//! reference (nothing in training needs it).

use crate::backend::{
    AdamStep, Backend, BnBatchStats, CeOptions, ConvGrads, ConvParams, Device, PoolParams,
};
use crate::cpu::CpuBackend;
use crate::error::{NnError, Result};
use crate::gpu::ops::{self, AdamConfig, Conv2dOpts, CrossEntropyOpts, MaxPool2dOpts};
use crate::gpu::{GpuContext, GpuError, GpuTensor};
use crate::tensor::{Labels, Tensor};

/// The wgpu backend behind the [`Backend`] trait.
#[derive(Debug)]
pub struct GpuBackend {
    ctx: GpuContext,
    cpu: CpuBackend,
}

fn gerr(e: GpuError) -> NnError {
    NnError::Device(e.to_string())
}

impl GpuBackend {
    /// Opens the default adapter; fails with [`NnError::Device`] when none exists.
    pub fn new() -> Result<Self> {
        Ok(Self {
            ctx: GpuContext::new().map_err(gerr)?,
            cpu: CpuBackend::new(),
        })
    }
    /// The wgpu context.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }
    fn up(&self, t: &Tensor) -> Result<GpuTensor> {
        self.ctx.upload(t.data(), t.shape()).map_err(gerr)
    }
    fn down(&self, t: &GpuTensor) -> Result<Tensor> {
        Tensor::new(t.shape(), self.ctx.download(t).map_err(gerr)?)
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
    fn ce(
        &self,
        logits: &Tensor,
        target: &Labels,
        opts: &CeOptions,
    ) -> Result<(GpuTensor, GpuTensor, Option<GpuTensor>)> {
        let z = self.up(logits)?;
        let t = self
            .ctx
            .upload_targets(target.data(), target.shape())
            .map_err(gerr)?;
        let w = match &opts.class_weights {
            Some(w) => Some(self.ctx.upload(w, &[w.len()]).map_err(gerr)?),
            None => None,
        };
        Ok((z, t, w))
    }
}

impl Backend for GpuBackend {
    fn device(&self) -> Device {
        Device::Gpu
    }

    fn conv2d(&self, x: &Tensor, w: &Tensor, b: Option<&Tensor>, p: ConvParams) -> Result<Tensor> {
        let (gx, gw) = (self.up(x)?, self.up(w)?);
        let gb = b.map(|b| self.up(b)).transpose()?;
        let y = ops::conv2d_forward(&self.ctx, &gx, &gw, gb.as_ref(), Self::conv_opts(p))
            .map_err(gerr)?;
        self.down(&y)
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
        let (gx, gw, gdy) = (self.up(x)?, self.up(w)?, self.up(dy)?);
        let r = ops::conv2d_backward(&self.ctx, &gx, &gw, &gdy, has_bias, Self::conv_opts(p))
            .map_err(gerr)?;
        Ok(ConvGrads {
            dx: if need_dx {
                Some(self.down(&r.dx)?)
            } else {
                None
            },
            dw: self.down(&r.dw)?,
            db: r.db.map(|d| self.down(&d)).transpose()?,
        })
    }

    fn batch_norm_train(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        eps: f32,
    ) -> Result<(Tensor, BnBatchStats)> {
        let (gx, gg, gb) = (self.up(x)?, self.up(gamma)?, self.up(beta)?);
        let (y, st) =
            ops::batch_norm_train_forward(&self.ctx, &gx, &gg, &gb, None, eps).map_err(gerr)?;
        let mean = self.ctx.download(&st.mean).map_err(gerr)?;
        let var = self.ctx.download(&st.var).map_err(gerr)?;
        let invstd = var
            .iter()
            .map(|&v| (1.0 / (v as f64 + eps as f64).sqrt()) as f32)
            .collect();
        let [n, _, h, w] = x.dims4("batch_norm input")?;
        Ok((
            self.down(&y)?,
            BnBatchStats {
                mean,
                var,
                invstd,
                count: n * h * w,
            },
        ))
    }

    fn batch_norm_train_backward(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        stats: &BnBatchStats,
        dy: &Tensor,
    ) -> Result<(Tensor, Tensor, Tensor)> {
        let (gx, gg, gdy) = (self.up(x)?, self.up(gamma)?, self.up(dy)?);
        let c = stats.mean.len();
        // Recover ε from invstd = 1/√(var + ε) (exact up to rounding).
        let eps = stats
            .invstd
            .first()
            .zip(stats.var.first())
            .map_or(1e-5, |(&is, &v)| {
                ((1.0 / (is as f64 * is as f64)) - v as f64).max(0.0) as f32
            });
        let st = ops::BatchNormStats {
            mean: self.ctx.upload(&stats.mean, &[c]).map_err(gerr)?,
            var: self.ctx.upload(&stats.var, &[c]).map_err(gerr)?,
        };
        let g = ops::batch_norm_backward(&self.ctx, &gx, &gdy, &gg, &st, eps).map_err(gerr)?;
        Ok((
            self.down(&g.dx)?,
            self.down(&g.dgamma)?,
            self.down(&g.dbeta)?,
        ))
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
        let (gx, gg, gb, gm, gv) = (
            self.up(x)?,
            self.up(gamma)?,
            self.up(beta)?,
            self.up(mean)?,
            self.up(var)?,
        );
        let y =
            ops::batch_norm_eval_forward(&self.ctx, &gx, &gg, &gb, &gm, &gv, eps).map_err(gerr)?;
        self.down(&y)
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

    fn relu(&self, x: &Tensor) -> Tensor {
        let run = || -> Result<Tensor> {
            let y = ops::relu_forward(&self.ctx, &self.up(x)?).map_err(gerr)?;
            self.down(&y)
        };
        // The trait's relu is infallible; a device failure falls back to the CPU.
        run().unwrap_or_else(|_| self.cpu.relu(x))
    }

    fn relu_backward(&self, x: &Tensor, dy: &Tensor) -> Result<Tensor> {
        let g = ops::relu_backward(&self.ctx, &self.up(x)?, &self.up(dy)?).map_err(gerr)?;
        self.down(&g)
    }

    fn max_pool2d(&self, x: &Tensor, p: PoolParams) -> Result<(Tensor, Vec<u32>)> {
        let r =
            ops::max_pool2d_forward(&self.ctx, &self.up(x)?, Self::pool_opts(p)).map_err(gerr)?;
        Ok((
            self.down(&r.y)?,
            self.ctx.download_u32(&r.indices).map_err(gerr)?,
        ))
    }

    fn max_pool2d_backward(
        &self,
        x_shape: &[usize],
        argmax: &[u32],
        dy: &Tensor,
        p: PoolParams,
    ) -> Result<Tensor> {
        // The arg-max convention (flat index within the input plane) is shared with the CPU backend.
        let idx = self.ctx.upload_u32(argmax, dy.shape()).map_err(gerr)?;
        let g =
            ops::max_pool2d_backward(&self.ctx, &self.up(dy)?, &idx, x_shape, Self::pool_opts(p))
                .map_err(gerr)?;
        self.down(&g)
    }

    fn upsample_bilinear2x(&self, x: &Tensor) -> Result<Tensor> {
        let y = ops::upsample_bilinear2x_forward(&self.ctx, &self.up(x)?).map_err(gerr)?;
        self.down(&y)
    }

    fn upsample_bilinear2x_backward(&self, x_shape: &[usize], dy: &Tensor) -> Result<Tensor> {
        let g = ops::upsample_bilinear2x_backward(&self.ctx, &self.up(dy)?).map_err(gerr)?;
        let t = self.down(&g)?;
        crate::tensor::check_same(x_shape, t.shape(), "upsample backward dx")?;
        Ok(t)
    }

    fn add(&self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        let y = ops::add(&self.ctx, &self.up(a)?, &self.up(b)?).map_err(gerr)?;
        self.down(&y)
    }

    fn concat_channels(&self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        let (ga, gb) = (self.up(a)?, self.up(b)?);
        let y = ops::concat_channels(&self.ctx, &[&ga, &gb]).map_err(gerr)?;
        self.down(&y)
    }

    fn split_channels(&self, x: &Tensor, ca: usize) -> Result<(Tensor, Tensor)> {
        let [_, c, _, _] = x.dims4("split input")?;
        if ca > c {
            return Err(NnError::Invalid(format!(
                "split_channels: {ca} > {c} channels"
            )));
        }
        let parts = ops::split_channels(&self.ctx, &self.up(x)?, &[ca, c - ca]).map_err(gerr)?;
        match &parts[..] {
            [a, b] => Ok((self.down(a)?, self.down(b)?)),
            _ => Err(NnError::Device(format!(
                "split_channels returned {} parts, expected 2",
                parts.len()
            ))),
        }
    }

    fn cross_entropy(
        &self,
        logits: &Tensor,
        target: &Labels,
        opts: &CeOptions,
    ) -> Result<(f64, Tensor)> {
        let (z, t, w) = self.ce(logits, target, opts)?;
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
        let loss = self.ctx.download(&f.loss).map_err(gerr)?;
        Ok((loss.first().copied().unwrap_or(0.0) as f64, self.down(&g)?))
    }

    fn adam_update(
        &self,
        p: &mut Tensor,
        g: &Tensor,
        m: &mut Tensor,
        v: &mut Tensor,
        h: AdamStep,
    ) -> Result<()> {
        let (gp, gg, gm, gv) = (self.up(p)?, self.up(g)?, self.up(m)?, self.up(v)?);
        let t = u32::try_from(h.t)
            .map_err(|_| NnError::Invalid(format!("adam step {} does not fit u32", h.t)))?;
        let cfg = AdamConfig {
            lr: h.lr,
            beta1: h.beta1,
            beta2: h.beta2,
            eps: h.eps,
        };
        ops::adam_step(&self.ctx, &gp, &gg, &gm, &gv, t, cfg).map_err(gerr)?;
        *p = self.down(&gp)?;
        *m = self.down(&gm)?;
        *v = self.down(&gv)?;
        Ok(())
    }
}
