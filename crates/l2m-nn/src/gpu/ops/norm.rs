//! Batch normalisation over N, H, W per channel (PyTorch `BatchNorm2d` semantics).

use super::super::shaders::{BN_APPLY, BN_BWD_DX, BN_BWD_REDUCE, BN_STATS, RUNNING_UPDATE};
use super::super::{DType, GpuContext, GpuError, GpuTensor};
use super::{WG, expect_dtype, fw, same_shape, shape_err, vector, w};

/// The batch statistics saved by the train-mode forward for the backward pass.
#[derive(Clone, Debug)]
pub struct BatchNormStats {
    /// Per-channel batch mean `[C]`.
    pub mean: GpuTensor,
    /// Per-channel **biased** batch variance `[C]` (divided by N·H·W).
    pub var: GpuTensor,
}

/// Running statistics to update in place during a train-mode forward:
/// `mean <- (1 - momentum) mean + momentum μ`,
/// `var <- (1 - momentum) var + momentum σ²·count/(count - 1)` (unbiased variance).
#[derive(Clone, Copy, Debug)]
pub struct RunningStats<'a> {
    /// `running_mean` `[C]`, updated in place.
    pub mean: &'a GpuTensor,
    /// `running_var` `[C]`, updated in place.
    pub var: &'a GpuTensor,
    /// The momentum (PyTorch's default is 0.1).
    pub momentum: f32,
}

/// Gradients of a train-mode batch norm.
#[derive(Clone, Debug)]
pub struct BatchNormGrads {
    /// dL/dx, shaped like x.
    pub dx: GpuTensor,
    /// dL/dgamma (the BN weight) `[C]`.
    pub dgamma: GpuTensor,
    /// dL/dbeta (the BN bias) `[C]`.
    pub dbeta: GpuTensor,
}

/// `(n, c, inner)` of an `[N, C, ...]` f32 tensor.
fn dims(op: &'static str, x: &GpuTensor) -> Result<(usize, usize, usize), GpuError> {
    expect_dtype(op, "x", x, DType::F32)?;
    if x.shape.len() < 2 {
        return Err(shape_err(
            op,
            format!("`x` must be [N, C, ...] (rank >= 2), got {:?}", x.shape),
        ));
    }
    Ok((x.shape[0], x.shape[1], x.shape[2..].iter().product()))
}

/// `y = gamma (x − mean)/√(var + eps) + beta` (then ReLU when `relu`), with
/// `[mean, var, gamma, beta]`.
fn apply(
    ctx: &GpuContext,
    x: &GpuTensor,
    [mean, var, gamma, beta]: [&GpuTensor; 4],
    eps: f32,
    relu: bool,
    batch: &mut super::super::context::Batch<'_>,
) -> Result<GpuTensor, GpuError> {
    let (_, c, hw) = dims("batch_norm", x)?;
    let y = ctx.zeros(&x.shape, DType::F32)?;
    let len = x.len();
    if len > 0 {
        batch.dispatch(
            &BN_APPLY,
            "main",
            if relu { &[("RELU", 1.0)] } else { &[] },
            &[w(len), w(c), w(hw), fw(eps)],
            &[
                &x.buffer,
                &mean.buffer,
                &var.buffer,
                &gamma.buffer,
                &beta.buffer,
                &y.buffer,
            ],
            ctx.groups_1d(len, WG),
        )?;
    }
    Ok(y)
}

/// Train-mode batch norm: normalises with the batch mean and biased variance over
/// N·H·W per channel, `y = gamma (x - μ)/sqrt(σ² + eps) + beta`, updates `running`
/// when given, and returns the saved statistics.
///
/// `x` is `[N, C, ...]`; `gamma`, `beta` (and the running tensors) are `[C]`. Fails
/// when a channel has fewer than 2 values (the unbiased variance is undefined), as
/// PyTorch does.
pub fn batch_norm_train_forward(
    ctx: &GpuContext,
    x: &GpuTensor,
    gamma: &GpuTensor,
    beta: &GpuTensor,
    running: Option<RunningStats<'_>>,
    eps: f32,
) -> Result<(GpuTensor, BatchNormStats), GpuError> {
    batch_norm_train_forward_act(ctx, x, gamma, beta, running, eps, false)
}

/// [`batch_norm_train_forward`], followed by a ReLU in the same kernel when
/// `relu` (`y = max(bn(x), 0)`; the statistics are the batch norm's).
pub fn batch_norm_train_forward_act(
    ctx: &GpuContext,
    x: &GpuTensor,
    gamma: &GpuTensor,
    beta: &GpuTensor,
    running: Option<RunningStats<'_>>,
    eps: f32,
    relu: bool,
) -> Result<(GpuTensor, BatchNormStats), GpuError> {
    const OP: &str = "batch_norm_train_forward";
    let (n, c, hw) = dims(OP, x)?;
    vector(OP, "gamma", gamma, c)?;
    vector(OP, "beta", beta, c)?;
    if let Some(r) = &running {
        vector(OP, "running.mean", r.mean, c)?;
        vector(OP, "running.var", r.var, c)?;
    }
    if n * hw < 2 {
        return Err(shape_err(
            OP,
            format!(
                "expected more than 1 value per channel in training, got x {:?}",
                x.shape
            ),
        ));
    }
    let mean = ctx.zeros(&[c], DType::F32)?;
    let var = ctx.zeros(&[c], DType::F32)?;
    let mut batch = ctx.batch();
    if c > 0 {
        // Without running statistics the kernel still binds two vectors, which it
        // never writes (update_running = 0).
        let scratch = match running {
            Some(_) => None,
            None => Some((ctx.zeros(&[c], DType::F32)?, ctx.zeros(&[c], DType::F32)?)),
        };
        let (rm, rv, upd, mom) = match (&running, &scratch) {
            (Some(r), _) => (&r.mean.buffer, &r.var.buffer, 1, r.momentum),
            (None, Some((a, b))) => (&a.buffer, &b.buffer, 0, 0.0),
            (None, None) => unreachable!("scratch exists when running is None"),
        };
        batch.dispatch(
            &BN_STATS,
            "main",
            &[],
            &[w(n), w(c), w(hw), upd, fw(mom), 0, 0, 0],
            &[&x.buffer, &mean.buffer, &var.buffer, rm, rv],
            ctx.groups_1d(c * WG as usize, WG),
        )?;
    }
    let y = apply(ctx, x, [&mean, &var, gamma, beta], eps, relu, &mut batch)?;
    batch.submit();
    Ok((y, BatchNormStats { mean, var }))
}

/// Eval-mode batch norm: `y = gamma (x - running_mean)/sqrt(running_var + eps) + beta`.
pub fn batch_norm_eval_forward(
    ctx: &GpuContext,
    x: &GpuTensor,
    gamma: &GpuTensor,
    beta: &GpuTensor,
    running_mean: &GpuTensor,
    running_var: &GpuTensor,
    eps: f32,
) -> Result<GpuTensor, GpuError> {
    batch_norm_eval_forward_act(ctx, x, gamma, beta, running_mean, running_var, eps, false)
}

/// [`batch_norm_eval_forward`], followed by a ReLU in the same kernel when `relu`.
#[allow(clippy::too_many_arguments)] // the batch norm's five tensors, ε and the activation
pub fn batch_norm_eval_forward_act(
    ctx: &GpuContext,
    x: &GpuTensor,
    gamma: &GpuTensor,
    beta: &GpuTensor,
    running_mean: &GpuTensor,
    running_var: &GpuTensor,
    eps: f32,
    relu: bool,
) -> Result<GpuTensor, GpuError> {
    const OP: &str = "batch_norm_eval_forward";
    let (_, c, _) = dims(OP, x)?;
    vector(OP, "gamma", gamma, c)?;
    vector(OP, "beta", beta, c)?;
    vector(OP, "running_mean", running_mean, c)?;
    vector(OP, "running_var", running_var, c)?;
    let mut batch = ctx.batch();
    let y = apply(
        ctx,
        x,
        [running_mean, running_var, gamma, beta],
        eps,
        relu,
        &mut batch,
    )?;
    batch.submit();
    Ok(y)
}

/// Backward of the train-mode batch norm through the batch statistics:
/// `dbeta = Σ dy`, `dgamma = Σ dy·x̂`,
/// `dx = gamma/sqrt(σ² + eps) · (dy − dbeta/count − x̂·dgamma/count)`.
pub fn batch_norm_backward(
    ctx: &GpuContext,
    x: &GpuTensor,
    dy: &GpuTensor,
    gamma: &GpuTensor,
    stats: &BatchNormStats,
    eps: f32,
) -> Result<BatchNormGrads, GpuError> {
    const OP: &str = "batch_norm_backward";
    let (n, c, hw) = dims(OP, x)?;
    expect_dtype(OP, "dy", dy, DType::F32)?;
    same_shape(OP, ("x", x), ("dy", dy))?;
    vector(OP, "gamma", gamma, c)?;
    vector(OP, "stats.mean", &stats.mean, c)?;
    vector(OP, "stats.var", &stats.var, c)?;
    let dgamma = ctx.zeros(&[c], DType::F32)?;
    let dbeta = ctx.zeros(&[c], DType::F32)?;
    let dx = ctx.zeros(&x.shape, DType::F32)?;
    if c == 0 || x.is_empty() {
        return Ok(BatchNormGrads { dx, dgamma, dbeta });
    }
    let mut batch = ctx.batch();
    batch.dispatch(
        &BN_BWD_REDUCE,
        "main",
        &[],
        &[w(n), w(c), w(hw), fw(eps)],
        &[
            &x.buffer,
            &dy.buffer,
            &stats.mean.buffer,
            &stats.var.buffer,
            &dgamma.buffer,
            &dbeta.buffer,
        ],
        ctx.groups_1d(c * WG as usize, WG),
    )?;
    let len = x.len();
    batch.dispatch(
        &BN_BWD_DX,
        "main",
        &[],
        &[w(len), w(c), w(hw), fw(eps), fw((n * hw) as f32), 0, 0, 0],
        &[
            &x.buffer,
            &dy.buffer,
            &stats.mean.buffer,
            &stats.var.buffer,
            &gamma.buffer,
            &dgamma.buffer,
            &dbeta.buffer,
            &dx.buffer,
        ],
        ctx.groups_1d(len, WG),
    )?;
    batch.submit();
    Ok(BatchNormGrads { dx, dgamma, dbeta })
}

/// One running statistic in place from the batch's:
/// `running ← (1 − momentum)·running + momentum·factor·batch` (`factor` 1 for
/// the mean, count/(count − 1) for the unbiased variance).
pub fn running_update(
    ctx: &GpuContext,
    running: &GpuTensor,
    batch: &GpuTensor,
    momentum: f32,
    factor: f32,
) -> Result<(), GpuError> {
    const OP: &str = "running_update";
    expect_dtype(OP, "running", running, DType::F32)?;
    expect_dtype(OP, "batch", batch, DType::F32)?;
    same_shape(OP, ("running", running), ("batch", batch))?;
    let len = running.len();
    if len == 0 {
        return Ok(());
    }
    let mut b = ctx.batch();
    b.dispatch(
        &RUNNING_UPDATE,
        "main",
        &[],
        &[w(len), fw(momentum), fw(factor), 0],
        &[&batch.buffer, &running.buffer],
        ctx.groups_1d(len, WG),
    )?;
    b.submit();
    Ok(())
}
