//! The backend interface: one trait composed of the op families the models
//! need, a [`Device`] choice, and the hyper-parameter structs of the ops.
//!
//! Backends exchange [`Tensor`]s, whose values live in the store of the
//! backend that made them: host memory for the CPU backend
//! ([`crate::cpu::CpuBackend`], the reference every other backend is
//! compared against), device buffers for the wgpu backend
//! ([`crate::gpu_backend::GpuBackend`]), which keeps them there across ops
//! and steps. Any backend accepts any tensor (a host tensor is uploaded, a
//! device tensor read back), so results of every backend are readable on
//! the CPU; [`Backend::adopt`] moves a tensor into a backend's store once,
//! for values used many times (parameters, a batch). The autograd
//! [`crate::autograd::Graph`] and the modules only ever talk to `dyn Backend`.

use std::sync::Arc;

use crate::cpu::CpuBackend;
use crate::error::{NnError, Result};
use crate::gpu_backend::GpuBackend;
use crate::tensor::{Labels, Tensor};

/// Which compute device to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    /// The faer-based CPU backend (the reference).
    Cpu,
    /// The wgpu backend.
    Gpu,
    /// The GPU when an adapter exists, else the CPU (with a message on stderr).
    Auto,
}

impl std::str::FromStr for Device {
    type Err = NnError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(Device::Cpu),
            "gpu" => Ok(Device::Gpu),
            "auto" => Ok(Device::Auto),
            other => Err(NnError::Invalid(format!(
                "device `{other}`: expected one of cpu, gpu, auto"
            ))),
        }
    }
}

/// Creates the backend for `device`.
///
/// `Device::Gpu` opens the default wgpu adapter ([`crate::gpu_backend::GpuBackend`])
/// and fails with [`NnError::Device`] when there is none; `Device::Auto` then
/// falls back to the CPU with a message on stderr.
pub fn backend_for(device: Device) -> Result<Arc<dyn Backend>> {
    match device {
        Device::Cpu => Ok(Arc::new(CpuBackend::new())),
        Device::Gpu => Ok(Arc::new(GpuBackend::new()?)),
        Device::Auto => match GpuBackend::new() {
            Ok(g) => Ok(Arc::new(g)),
            Err(e) => {
                eprintln!("l2m-nn: no GPU adapter ({e}); falling back to the CPU backend");
                Ok(Arc::new(CpuBackend::new()))
            }
        },
    }
}

/// Convolution hyper-parameters (square kernel, equal stride/padding on both axes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvParams {
    /// Stride.
    pub stride: usize,
    /// Zero padding on every side.
    pub padding: usize,
}

impl ConvParams {
    /// Output length for input length `l` and kernel `k`: ⌊(l + 2p − k)/s⌋ + 1.
    pub fn out_len(&self, l: usize, k: usize) -> Result<usize> {
        if self.stride == 0 {
            return Err(NnError::Invalid("conv stride must be >= 1".into()));
        }
        let padded = l + 2 * self.padding;
        if padded < k {
            return Err(NnError::Invalid(format!(
                "conv: kernel {k} larger than padded input {padded}"
            )));
        }
        Ok((padded - k) / self.stride + 1)
    }
}

/// Max-pool hyper-parameters (padding is −∞).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PoolParams {
    /// Window size.
    pub kernel: usize,
    /// Stride.
    pub stride: usize,
    /// Padding on every side.
    pub padding: usize,
}

/// Gradients of a convolution.
#[derive(Clone, Debug)]
pub struct ConvGrads {
    /// dL/dx (when requested).
    pub dx: Option<Tensor>,
    /// dL/dweight.
    pub dw: Tensor,
    /// dL/dbias (when the conv has a bias).
    pub db: Option<Tensor>,
}

/// Per-channel batch statistics of a train-mode batch norm, in the store
/// of the backend that computed them.
#[derive(Clone, Debug)]
pub struct BnBatchStats {
    /// Batch mean per channel, `[C]`.
    pub mean: Tensor,
    /// Biased batch variance per channel, `[C]`.
    pub var: Tensor,
    /// 1/√(var + eps) per channel, when the backend keeps it (the CPU
    /// backend does, from the f64 variance); otherwise recomputed from `var`.
    pub invstd: Option<Tensor>,
    /// The ε of the forward pass.
    pub eps: f32,
    /// Number of values per channel (B·H·W).
    pub count: usize,
}

/// Arg-max positions of a max pool (per output element, the flat index
/// within its N·C input plane), in the store of the backend that made them.
#[derive(Clone, Debug)]
pub enum PoolIndices {
    /// In host memory.
    Host(Vec<u32>),
    /// In a device buffer of this context.
    Device(crate::gpu::GpuTensor, Arc<crate::gpu::GpuContext>),
}

impl PoolIndices {
    /// The indices in host memory (read back from a device).
    pub fn to_host(&self) -> Result<std::borrow::Cow<'_, [u32]>> {
        match self {
            PoolIndices::Host(v) => Ok(std::borrow::Cow::Borrowed(v)),
            PoolIndices::Device(t, ctx) => ctx
                .download_u32(t)
                .map(std::borrow::Cow::Owned)
                .map_err(|e| NnError::Device(e.to_string())),
        }
    }
}

/// Options of the softmax cross-entropy.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CeOptions {
    /// Per-class weights (length C); the mean divides by the summed weights
    /// of the counted targets, as PyTorch does.
    pub class_weights: Option<Vec<f32>>,
    /// Targets equal to this are skipped.
    pub ignore_index: Option<i64>,
}

/// Adam hyper-parameters for one update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamStep {
    /// Learning rate.
    pub lr: f32,
    /// β1.
    pub beta1: f32,
    /// β2.
    pub beta2: f32,
    /// ε (added outside the square root).
    pub eps: f32,
    /// Step number t ≥ 1 (for bias correction).
    pub t: u64,
    /// L2 weight decay added to the gradient (`g + weight_decay · p`, as
    /// `torch.optim.Adam`'s `weight_decay`); 0 for none.
    pub weight_decay: f32,
}

/// One parameter of [`Backend::adam_update_all`].
#[derive(Debug)]
pub struct AdamItem<'a> {
    /// The parameter, updated in place.
    pub p: &'a mut Tensor,
    /// Its gradient.
    pub g: &'a Tensor,
    /// First moment, updated in place.
    pub m: &'a mut Tensor,
    /// Second moment, updated in place.
    pub v: &'a mut Tensor,
    /// This parameter's step number t ≥ 1 (overrides `AdamStep::t`).
    pub t: u64,
}

/// The op families a backend provides. All tensors are NCHW.
pub trait Backend: Send + Sync + std::fmt::Debug {
    /// Which device this is.
    fn device(&self) -> Device;
    /// `t` in this backend's store, for a value used by many ops (a
    /// parameter, a batch): a device backend uploads a host tensor once
    /// here rather than at every op. The CPU backend returns `t` as it is
    /// (a device tensor is read back when an op first reads it). When the
    /// move fails, `t` is returned unchanged and the op that uses it
    /// reports the error.
    fn adopt(&self, t: Tensor) -> Tensor {
        t
    }
    /// Cross-correlation of `x` [N,Ci,H,W] with `w` [Co,Ci,k,k], optional bias [Co].
    fn conv2d(&self, x: &Tensor, w: &Tensor, b: Option<&Tensor>, p: ConvParams) -> Result<Tensor>;
    /// Gradients of [`Backend::conv2d`] given dL/dy.
    fn conv2d_backward(
        &self,
        x: &Tensor,
        w: &Tensor,
        dy: &Tensor,
        p: ConvParams,
        has_bias: bool,
        need_dx: bool,
    ) -> Result<ConvGrads>;
    /// Train-mode batch norm with batch statistics.
    fn batch_norm_train(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        eps: f32,
    ) -> Result<(Tensor, BnBatchStats)>;
    /// [`Backend::batch_norm_train`] followed by a ReLU: `max(bn(x), 0)` and
    /// the batch norm's statistics. The default runs the two ops; the wgpu
    /// backend runs one kernel.
    fn batch_norm_relu_train(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        eps: f32,
    ) -> Result<(Tensor, BnBatchStats)> {
        let (y, st) = self.batch_norm_train(x, gamma, beta, eps)?;
        Ok((self.relu(&y), st))
    }
    /// Backward of train-mode batch norm: (dx, dgamma, dbeta).
    fn batch_norm_train_backward(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        stats: &BnBatchStats,
        dy: &Tensor,
    ) -> Result<(Tensor, Tensor, Tensor)>;
    /// Eval-mode batch norm with given running statistics.
    fn batch_norm_eval(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        mean: &Tensor,
        var: &Tensor,
        eps: f32,
    ) -> Result<Tensor>;
    /// [`Backend::batch_norm_eval`] followed by a ReLU (one kernel on the
    /// wgpu backend).
    fn batch_norm_relu_eval(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        mean: &Tensor,
        var: &Tensor,
        eps: f32,
    ) -> Result<Tensor> {
        Ok(self.relu(&self.batch_norm_eval(x, gamma, beta, mean, var, eps)?))
    }
    /// Backward of eval-mode batch norm: (dx, dgamma, dbeta).
    fn batch_norm_eval_backward(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        mean: &Tensor,
        var: &Tensor,
        eps: f32,
        dy: &Tensor,
    ) -> Result<(Tensor, Tensor, Tensor)>;
    /// max(x, 0).
    fn relu(&self, x: &Tensor) -> Tensor;
    /// dy where x > 0, else 0 (0 at x = 0).
    fn relu_backward(&self, x: &Tensor, dy: &Tensor) -> Result<Tensor>;
    /// Updates a batch norm's running statistic in place from the batch's:
    /// `r ← (1 − momentum)·r + momentum·b` for the mean (`unbias` `None`),
    /// `r ← (1 − momentum)·r + momentum·b·unbias` for the variance (with
    /// `unbias` = count/(count − 1), the unbiased variance).
    fn bn_running_update(
        &self,
        running: &mut Tensor,
        batch: &Tensor,
        momentum: f32,
        unbias: Option<f64>,
    ) -> Result<()>;
    /// Max pool; returns the output and, per output element, the flat index
    /// (within its N·C plane) of the first maximum in row-major window order.
    fn max_pool2d(&self, x: &Tensor, p: PoolParams) -> Result<(Tensor, PoolIndices)>;
    /// Scatters dy to the arg-max positions (gradients add up); `p` is the
    /// forward's window.
    fn max_pool2d_backward(
        &self,
        x_shape: &[usize],
        argmax: &PoolIndices,
        dy: &Tensor,
        p: PoolParams,
    ) -> Result<Tensor>;
    /// Bilinear ×2 upsampling with align_corners = true.
    fn upsample_bilinear2x(&self, x: &Tensor) -> Result<Tensor>;
    /// Transpose of [`Backend::upsample_bilinear2x`].
    fn upsample_bilinear2x_backward(&self, x_shape: &[usize], dy: &Tensor) -> Result<Tensor>;
    /// a + b (same shapes).
    fn add(&self, a: &Tensor, b: &Tensor) -> Result<Tensor>;
    /// `max(a + b, 0)`: a residual block's add and ReLU (one kernel on the
    /// wgpu backend).
    fn add_relu(&self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        Ok(self.relu(&self.add(a, b)?))
    }
    /// `acc += g` in place (same shapes): gradient accumulation.
    fn accumulate(&self, acc: &mut Tensor, g: &Tensor) -> Result<()>;
    /// s · x.
    fn scale(&self, x: &Tensor, s: f32) -> Result<Tensor>;
    /// Concatenation along channels, `a` first.
    fn concat_channels(&self, a: &Tensor, b: &Tensor) -> Result<Tensor>;
    /// Splits along channels into the first `ca` channels and the rest.
    fn split_channels(&self, x: &Tensor, ca: usize) -> Result<(Tensor, Tensor)>;
    /// Mean softmax cross-entropy of logits [B,C,...] (or [N,C]) against
    /// targets [B,...]; returns the loss (shape [1], in this backend's
    /// store: reading it is the step's one read-back) and dL/dlogits.
    fn cross_entropy(
        &self,
        logits: &Tensor,
        target: &Labels,
        opts: &CeOptions,
    ) -> Result<(Tensor, Tensor)>;
    /// One in-place Adam update of `p` with gradient `g` (plus
    /// `h.weight_decay · p`) and moments `m`, `v`.
    fn adam_update(
        &self,
        p: &mut Tensor,
        g: &Tensor,
        m: &mut Tensor,
        v: &mut Tensor,
        h: AdamStep,
    ) -> Result<()>;
    /// [`Backend::adam_update`] of every item, each with its own step
    /// number and `h`'s other settings: what an optimiser step does. The
    /// default updates them one by one; the CPU backend spreads them over
    /// its threads and the wgpu backend updates all in one dispatch. The
    /// update is element-wise, so every way gives the same result.
    fn adam_update_all(&self, items: Vec<AdamItem<'_>>, h: AdamStep) -> Result<()> {
        for it in items {
            self.adam_update(it.p, it.g, it.m, it.v, AdamStep { t: it.t, ..h })?;
        }
        Ok(())
    }
}
