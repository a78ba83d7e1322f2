//! The Adam optimiser step.

use super::super::shaders::ADAM;
use super::super::{DType, GpuContext, GpuError, GpuTensor};
use super::{WG, expect_dtype, fw, same_shape, shape_err, w};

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
    let t = f64::from(step);
    let bc1 = 1.0 - f64::from(cfg.beta1).powf(t);
    let bc2 = 1.0 - f64::from(cfg.beta2).powf(t);
    let step_size = (f64::from(cfg.lr) / bc1) as f32;
    let bc2_sqrt = bc2.sqrt() as f32;
    let mut batch = ctx.batch();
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
        &[&grad.buffer, &param.buffer, &m.buffer, &v.buffer],
        ctx.groups_1d(len, WG),
    )?;
    batch.submit();
    Ok(())
}
