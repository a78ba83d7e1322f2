//! Softmax cross-entropy, mean over positions (optionally class-weighted, with an
//! ignore index), as `torch.nn.functional.cross_entropy`.

use super::super::shaders::{CE_BWD, CE_FWD, CE_REDUCE};
use super::super::{DType, GpuContext, GpuError, GpuTensor};
use super::{WG, expect_dtype, shape_err, vector, w};

/// Options of the cross-entropy.
#[derive(Clone, Copy, Debug, Default)]
pub struct CrossEntropyOpts<'a> {
    /// Per-class weights `[C]`; the mean is then `Σ w[t_i] l_i / Σ w[t_i]`.
    pub weight: Option<&'a GpuTensor>,
    /// Targets equal to this index contribute nothing (PyTorch's default is -100).
    pub ignore_index: Option<i32>,
}

/// The cross-entropy forward result.
#[derive(Clone, Debug)]
pub struct CrossEntropyOut {
    /// The mean loss, shape `[1]`.
    pub loss: GpuTensor,
    /// The sum of the weights of the counted positions `[1]` (the number of
    /// non-ignored positions without class weights), needed by the backward pass.
    pub total_weight: GpuTensor,
}

/// `(n, c, s)` with s the product of the trailing dims, checking the targets.
fn check(
    op: &'static str,
    logits: &GpuTensor,
    targets: &GpuTensor,
    opts: &CrossEntropyOpts<'_>,
) -> Result<(usize, usize, usize), GpuError> {
    expect_dtype(op, "logits", logits, DType::F32)?;
    expect_dtype(op, "targets", targets, DType::I32)?;
    if logits.shape.len() < 2 {
        return Err(shape_err(
            op,
            format!(
                "`logits` must be [N, C] or [N, C, ...], got {:?}",
                logits.shape
            ),
        ));
    }
    let (n, c) = (logits.shape[0], logits.shape[1]);
    let mut tshape = vec![n];
    tshape.extend_from_slice(&logits.shape[2..]);
    if targets.shape != tshape {
        return Err(shape_err(
            op,
            format!(
                "`targets` must have shape {tshape:?} for logits {:?}, got {:?}",
                logits.shape, targets.shape
            ),
        ));
    }
    if c == 0 {
        return Err(shape_err(op, "`logits` has no classes (C = 0)"));
    }
    if let Some(wt) = opts.weight {
        vector(op, "weight", wt, c)?;
    }
    Ok((n, c, logits.shape[2..].iter().product()))
}

fn params(n: usize, c: usize, s: usize, opts: &CrossEntropyOpts<'_>) -> [u32; 8] {
    [
        w(n),
        w(c),
        w(s),
        u32::from(opts.weight.is_some()),
        u32::from(opts.ignore_index.is_some()),
        opts.ignore_index.unwrap_or(0) as u32,
        0,
        0,
    ]
}

/// Mean softmax cross-entropy of `logits` `[N, C]` or `[N, C, H, W]` (any trailing
/// dims) against i32 class `targets` `[N]` / `[N, H, W]`, with a max-shifted
/// log-sum-exp. Deterministic fixed-order reduction. A target outside `[0, C)` that
/// is not the ignore index makes the loss NaN; when every position is ignored the
/// loss is NaN (0/0), as in PyTorch.
pub fn cross_entropy_forward(
    ctx: &GpuContext,
    logits: &GpuTensor,
    targets: &GpuTensor,
    opts: CrossEntropyOpts<'_>,
) -> Result<CrossEntropyOut, GpuError> {
    const OP: &str = "cross_entropy_forward";
    let (n, c, s) = check(OP, logits, targets, &opts)?;
    let count = n * s;
    let part = ctx.zeros(&[2 * count.max(1)], DType::F32)?;
    let loss = ctx.zeros(&[1], DType::F32)?;
    let total_weight = ctx.zeros(&[1], DType::F32)?;
    let weight = opts.weight.map(|t| &t.buffer).unwrap_or(&ctx.dummy);
    let mut batch = ctx.batch();
    if count > 0 {
        batch.dispatch(
            &CE_FWD,
            "main",
            &[],
            &params(n, c, s, &opts),
            &[&logits.buffer, &targets.buffer, weight, &part.buffer],
            ctx.groups_1d(count, WG),
        )?;
    }
    batch.dispatch(
        &CE_REDUCE,
        "main",
        &[],
        &[w(count), 0, 0, 0],
        &[&part.buffer, &loss.buffer, &total_weight.buffer],
        [1, 1, 1],
    )?;
    batch.submit();
    Ok(CrossEntropyOut { loss, total_weight })
}

/// Gradient of the mean cross-entropy with respect to the logits:
/// `dloss · w_t (softmax(z) − onehot(t)) / total_weight`, zero at ignored positions.
/// `total_weight` comes from [`cross_entropy_forward`]; `dloss` is the upstream
/// gradient `[1]` (1 when `None`).
pub fn cross_entropy_backward(
    ctx: &GpuContext,
    logits: &GpuTensor,
    targets: &GpuTensor,
    opts: CrossEntropyOpts<'_>,
    total_weight: &GpuTensor,
    dloss: Option<&GpuTensor>,
) -> Result<GpuTensor, GpuError> {
    const OP: &str = "cross_entropy_backward";
    let (n, c, s) = check(OP, logits, targets, &opts)?;
    vector(OP, "total_weight", total_weight, 1)?;
    let one;
    let dloss = match dloss {
        Some(d) => {
            vector(OP, "dloss", d, 1)?;
            d
        }
        None => {
            // The context's constant 1.0 (made once, not uploaded per call).
            one = GpuTensor {
                buffer: ctx.one.clone(),
                shape: vec![1],
                dtype: DType::F32,
            };
            &one
        }
    };
    let dlogits = ctx.zeros(&logits.shape, DType::F32)?;
    let count = n * s;
    if count > 0 {
        let weight = opts.weight.map(|t| &t.buffer).unwrap_or(&ctx.dummy);
        let mut batch = ctx.batch();
        batch.dispatch(
            &CE_BWD,
            "main",
            &[],
            &params(n, c, s, &opts),
            &[
                &logits.buffer,
                &targets.buffer,
                weight,
                &total_weight.buffer,
                &dloss.buffer,
                &dlogits.buffer,
            ],
            ctx.groups_1d(count, WG),
        )?;
        batch.submit();
    }
    Ok(dlogits)
}
