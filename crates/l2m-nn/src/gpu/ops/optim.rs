//! The Adam optimiser step.

use super::super::context::Batch;
use super::super::shaders::ADAM;
use super::super::{DType, GpuContext, GpuError, GpuTensor};
use super::{WG, expect_dtype, fw, same_shape, shape_err, w};
use crate::gpu::DeviceBuffer;

/// Adam hyper-parameters (`torch.optim.Adam`, no amsgrad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamConfig {
    /// Learning rate (apply any decay schedule before the step).
    pub lr: f32,
    /// First-moment decay β1.
    pub beta1: f32,
    /// Second-moment decay β2.
    pub beta2: f32,
    /// ε, added outside the square root.
    pub eps: f32,
    /// L2 weight decay added to the gradient (`g + weight_decay · p`); 0 for none.
    pub weight_decay: f32,
}

impl Default for AdamConfig {
    /// The L2M reference settings: lr 2e-4, betas (0.5, 0.999), eps 1e-8.
    fn default() -> Self {
        AdamConfig {
            lr: 2e-4,
            beta1: 0.5,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        }
    }
}

/// One Adam step in place, `step` counting from 1, with `g ← g + wd·p` first
/// when `cfg.weight_decay` is not 0:
/// `m ← β1 m + (1 − β1) g`, `v ← β2 v + (1 − β2) g²`,
/// `p ← p − lr/(1 − β1^t) · m / (sqrt(v)/sqrt(1 − β2^t) + ε)`.
/// `m` and `v` start as zeros of the parameter's shape. The bias corrections are
/// computed in f64 on the host.
pub fn adam_step(
    ctx: &GpuContext,
    param: &GpuTensor,
    grad: &GpuTensor,
    m: &GpuTensor,
    v: &GpuTensor,
    step: u32,
    cfg: AdamConfig,
) -> Result<(), GpuError> {
    const OP: &str = "adam_step";
    for (name, t) in [("param", param), ("grad", grad), ("m", m), ("v", v)] {
        expect_dtype(OP, name, t, DType::F32)?;
    }
    same_shape(OP, ("param", param), ("grad", grad))?;
    same_shape(OP, ("param", param), ("m", m))?;
    same_shape(OP, ("param", param), ("v", v))?;
    if step == 0 {
        return Err(shape_err(OP, "`step` counts from 1, got 0"));
    }
    let len = param.len();
    if len == 0 {
        return Ok(());
    }
    let mut batch = ctx.batch();
    record_adam(
        ctx,
        &mut batch,
        [&grad.buffer, &param.buffer, &m.buffer, &v.buffer],
        len,
        step,
        cfg,
    )?;
    batch.submit();
    Ok(())
}

/// Records one Adam dispatch over `len` elements of the buffers
/// `[grad, param, m, v]`.
fn record_adam(
    ctx: &GpuContext,
    batch: &mut Batch<'_>,
    bufs: [&DeviceBuffer; 4],
    len: usize,
    step: u32,
    cfg: AdamConfig,
) -> Result<(), GpuError> {
    let t = f64::from(step);
    let bc1 = 1.0 - f64::from(cfg.beta1).powf(t);
    let bc2 = 1.0 - f64::from(cfg.beta2).powf(t);
    let step_size = (f64::from(cfg.lr) / bc1) as f32;
    let bc2_sqrt = bc2.sqrt() as f32;
    batch.dispatch(
        &ADAM,
        "main",
        &[],
        &[
            w(len),
            fw(step_size),
            fw(cfg.beta1),
            fw(cfg.beta2),
            fw(cfg.eps),
            fw(bc2_sqrt),
            fw(cfg.weight_decay),
            0,
        ],
        &bufs,
        ctx.groups_1d(len, WG),
    )
}

/// One parameter of [`adam_step_all`]: the tensors and the parameter's step number.
#[derive(Clone, Copy, Debug)]
pub struct AdamTensors<'a> {
    /// The parameter, updated in place.
    pub param: &'a GpuTensor,
    /// Its gradient.
    pub grad: &'a GpuTensor,
    /// First moment, updated in place.
    pub m: &'a GpuTensor,
    /// Second moment, updated in place.
    pub v: &'a GpuTensor,
    /// Step number from 1 (bias correction).
    pub step: u32,
}

/// [`adam_step`] for many parameters in one dispatch per step number (one
/// in all for a model whose parameters all train together): the
/// parameters, gradients and moments are gathered into four flat buffers
/// on the device, updated by one kernel, and scattered back, all in one
/// command buffer. Element-wise, so the result equals one [`adam_step`]
/// per parameter bit for bit.
pub fn adam_step_all(
    ctx: &GpuContext,
    items: &[AdamTensors<'_>],
    cfg: AdamConfig,
) -> Result<(), GpuError> {
    const OP: &str = "adam_step_all";
    for it in items {
        for (name, t) in [
            ("param", it.param),
            ("grad", it.grad),
            ("m", it.m),
            ("v", it.v),
        ] {
            expect_dtype(OP, name, t, DType::F32)?;
        }
        same_shape(OP, ("param", it.param), ("grad", it.grad))?;
        same_shape(OP, ("param", it.param), ("m", it.m))?;
        same_shape(OP, ("param", it.param), ("v", it.v))?;
        if it.step == 0 {
            return Err(shape_err(OP, "`step` counts from 1, got 0"));
        }
    }
    let mut steps: Vec<u32> = items.iter().map(|i| i.step).collect();
    steps.sort_unstable();
    steps.dedup();
    let mut batch = ctx.batch();
    // The flat buffers live until the submit below.
    let mut keep = Vec::new();
    for step in steps {
        let group: Vec<&AdamTensors<'_>> = items.iter().filter(|i| i.step == step).collect();
        let len: usize = group.iter().map(|i| i.param.len()).sum();
        if len == 0 {
            continue;
        }
        let flat: Vec<GpuTensor> = (0..4)
            .map(|_| ctx.zeros(&[len], DType::F32))
            .collect::<Result<_, _>>()?;
        fn parts<'a>(i: &AdamTensors<'a>) -> [&'a GpuTensor; 4] {
            [i.grad, i.param, i.m, i.v]
        }
        let mut off = 0u64;
        for i in &group {
            let bytes = i.param.byte_len();
            for (src, dst) in parts(i).iter().zip(&flat) {
                batch.copy_at(&src.buffer, 0, &dst.buffer, off, bytes);
            }
            off += bytes;
        }
        record_adam(
            ctx,
            &mut batch,
            [
                &flat[0].buffer,
                &flat[1].buffer,
                &flat[2].buffer,
                &flat[3].buffer,
            ],
            len,
            step,
            cfg,
        )?;
        let mut off = 0u64;
        for i in &group {
            let bytes = i.param.byte_len();
            // param, m, v back (not the gradient).
            for (dst, src) in parts(i).iter().zip(&flat).skip(1) {
                batch.copy_at(&src.buffer, off, &dst.buffer, 0, bytes);
            }
            off += bytes;
        }
        keep.push(flat);
    }
    batch.submit();
    drop(keep);
    Ok(())
}
