//! ReLU, addition, channel concat and split.

use super::super::shaders::{ADD, ADD_ASSIGN, CHANNEL_COPY, RELU_BWD, RELU_FWD, SCALE};
use super::super::{DType, GpuContext, GpuError, GpuTensor};
use super::{WG, expect_dtype, fw, same_shape, shape_err, w};
use crate::gpu::DeviceBuffer;

fn unary(
    ctx: &GpuContext,
    shader: &super::super::shaders::Shader,
    inputs: &[&GpuTensor],
    shape: &[usize],
) -> Result<GpuTensor, GpuError> {
    elementwise(ctx, shader, &[], inputs, shape)
}

fn elementwise(
    ctx: &GpuContext,
    shader: &super::super::shaders::Shader,
    constants: &[(&'static str, f64)],
    inputs: &[&GpuTensor],
    shape: &[usize],
) -> Result<GpuTensor, GpuError> {
    let out = ctx.zeros(shape, DType::F32)?;
    let len: usize = shape.iter().product();
    if len == 0 {
        return Ok(out);
    }
    let mut bufs: Vec<&DeviceBuffer> = inputs.iter().map(|t| &t.buffer).collect();
    bufs.push(&out.buffer);
    let mut batch = ctx.batch();
    batch.dispatch(
        shader,
        "main",
        constants,
        &[w(len), 0, 0, 0],
        &bufs,
        ctx.groups_1d(len, WG),
    )?;
    batch.submit();
    Ok(out)
}

/// ReLU forward: `y = max(x, 0)`.
pub fn relu_forward(ctx: &GpuContext, x: &GpuTensor) -> Result<GpuTensor, GpuError> {
    expect_dtype("relu_forward", "x", x, DType::F32)?;
    unary(ctx, &RELU_FWD, &[x], &x.shape)
}

/// ReLU backward: `dx = dy` where `x > 0`, else 0 (derivative 0 at `x = 0`, as
/// PyTorch). The ReLU output may be passed as `x`: it is positive exactly where the
/// input is.
pub fn relu_backward(
    ctx: &GpuContext,
    x: &GpuTensor,
    dy: &GpuTensor,
) -> Result<GpuTensor, GpuError> {
    const OP: &str = "relu_backward";
    expect_dtype(OP, "x", x, DType::F32)?;
    expect_dtype(OP, "dy", dy, DType::F32)?;
    same_shape(OP, ("x", x), ("dy", dy))?;
    unary(ctx, &RELU_BWD, &[x, dy], &x.shape)
}

/// Elementwise sum of two tensors of the same shape (the residual add; its backward
/// passes `dy` to both inputs unchanged).
pub fn add(ctx: &GpuContext, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor, GpuError> {
    const OP: &str = "add";
    expect_dtype(OP, "a", a, DType::F32)?;
    expect_dtype(OP, "b", b, DType::F32)?;
    same_shape(OP, ("a", a), ("b", b))?;
    unary(ctx, &ADD, &[a, b], &a.shape)
}

/// `y = s · x`.
pub fn scale(ctx: &GpuContext, x: &GpuTensor, s: f32) -> Result<GpuTensor, GpuError> {
    expect_dtype("scale", "x", x, DType::F32)?;
    let y = ctx.zeros(&x.shape, DType::F32)?;
    let len = x.len();
    if len > 0 {
        let mut batch = ctx.batch();
        batch.dispatch(
            &SCALE,
            "main",
            &[],
            &[w(len), fw(s), 0, 0],
            &[&x.buffer, &y.buffer],
            ctx.groups_1d(len, WG),
        )?;
        batch.submit();
    }
    Ok(y)
}

/// `max(a + b, 0)` in one kernel (a residual block's add and ReLU).
pub fn add_relu(ctx: &GpuContext, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor, GpuError> {
    const OP: &str = "add_relu";
    expect_dtype(OP, "a", a, DType::F32)?;
    expect_dtype(OP, "b", b, DType::F32)?;
    same_shape(OP, ("a", a), ("b", b))?;
    elementwise(ctx, &ADD, &[("RELU", 1.0)], &[a, b], &a.shape)
}

/// In place `dst += src` (gradient accumulation).
pub fn add_assign(ctx: &GpuContext, dst: &GpuTensor, src: &GpuTensor) -> Result<(), GpuError> {
    const OP: &str = "add_assign";
    expect_dtype(OP, "dst", dst, DType::F32)?;
    expect_dtype(OP, "src", src, DType::F32)?;
    same_shape(OP, ("dst", dst), ("src", src))?;
    let len = dst.len();
    if len == 0 {
        return Ok(());
    }
    let mut batch = ctx.batch();
    batch.dispatch(
        &ADD_ASSIGN,
        "main",
        &[],
        &[w(len), 0, 0, 0],
        &[&src.buffer, &dst.buffer],
        ctx.groups_1d(len, WG),
    )?;
    batch.submit();
    Ok(())
}

/// `(n, c, inner)` of an `[N, C, ...]` f32 tensor.
fn ncs(
    op: &'static str,
    arg: &'static str,
    t: &GpuTensor,
) -> Result<(usize, usize, usize), GpuError> {
    expect_dtype(op, arg, t, DType::F32)?;
    if t.shape.len() < 2 {
        return Err(shape_err(
            op,
            format!("`{arg}` must be [N, C, ...] (rank >= 2), got {:?}", t.shape),
        ));
    }
    Ok((t.shape[0], t.shape[1], t.shape[2..].iter().product()))
}

/// Concatenation along channels (dim 1), in the order given. Every part must have
/// the same N and trailing dimensions.
pub fn concat_channels(ctx: &GpuContext, parts: &[&GpuTensor]) -> Result<GpuTensor, GpuError> {
    const OP: &str = "concat_channels";
    let first = parts
        .first()
        .ok_or_else(|| shape_err(OP, "needs at least one tensor"))?;
    let (n, _, hw) = ncs(OP, "parts[0]", first)?;
    let mut total_c = 0;
    for (i, p) in parts.iter().enumerate() {
        let (pn, pc, _) = ncs(OP, "parts[i]", p)?;
        if pn != n || p.shape[2..] != first.shape[2..] {
            return Err(shape_err(
                OP,
                format!(
                    "parts[{i}] {:?} must match parts[0] {:?} except in dim 1",
                    p.shape, first.shape
                ),
            ));
        }
        total_c += pc;
    }
    let mut shape = first.shape.clone();
    shape[1] = total_c;
    let out = ctx.zeros(&shape, DType::F32)?;
    let mut batch = ctx.batch();
    let mut c0 = 0;
    for p in parts {
        let pc = p.shape[1];
        let total = n * pc * hw;
        if total > 0 {
            batch.dispatch(
                &CHANNEL_COPY,
                "main",
                &[],
                &[w(n), w(hw), w(pc), w(total_c), 0, w(c0), w(pc), w(total)],
                &[&p.buffer, &out.buffer],
                ctx.groups_1d(total, WG),
            )?;
        }
        c0 += pc;
    }
    batch.submit();
    Ok(out)
}

/// Splits along channels into parts of `sizes[i]` channels (the backward of
/// [`concat_channels`]); the sizes must add up to the channel count.
pub fn split_channels(
    ctx: &GpuContext,
    t: &GpuTensor,
    sizes: &[usize],
) -> Result<Vec<GpuTensor>, GpuError> {
    const OP: &str = "split_channels";
    let (n, c, hw) = ncs(OP, "t", t)?;
    let sum: usize = sizes.iter().sum();
    if sum != c {
        return Err(shape_err(
            OP,
            format!(
                "sizes {sizes:?} add up to {sum}, but `t` {:?} has {c} channels",
                t.shape
            ),
        ));
    }
    let mut outs = Vec::with_capacity(sizes.len());
    let mut batch = ctx.batch();
    let mut c0 = 0;
    for &pc in sizes {
        let mut shape = t.shape.clone();
        shape[1] = pc;
        let out = ctx.zeros(&shape, DType::F32)?;
        let total = n * pc * hw;
        if total > 0 {
            batch.dispatch(
                &CHANNEL_COPY,
                "main",
                &[],
                &[w(n), w(hw), w(c), w(pc), w(c0), 0, w(pc), w(total)],
                &[&t.buffer, &out.buffer],
                ctx.groups_1d(total, WG),
            )?;
        }
        outs.push(out);
        c0 += pc;
    }
    batch.submit();
    Ok(outs)
}
