//! 2-D convolution (cross-correlation, zero padding, dilation 1, groups 1) as
//! im2col + tiled GEMM, with its input, weight and bias gradients.
//!
//! The column buffer holds a chunk of images at a time (within
//! [`crate::gpu::GpuOptions::im2col_budget_bytes`], 256 MiB by default, and the binding
//! limit); 1 x 1 convolutions with stride 1 and no padding skip im2col and
//! multiply the input directly.

use super::super::context::Batch;
use super::super::shaders::{CHANNEL_SUM, COL2IM, IM2COL};
use super::super::{DType, GpuContext, GpuError, GpuTensor};
use super::gemm::{GemmArgs, Transpose, record_gemm};
use super::{WG, expect_dtype, nchw, shape_err, vector, w};
use crate::gpu::DeviceBuffer;

/// Stride and zero padding of a convolution, `[along H, along W]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Conv2dOpts {
    /// Stride `[sh, sw]`, each at least 1.
    pub stride: [usize; 2],
    /// Zero padding on each side `[ph, pw]`.
    pub padding: [usize; 2],
}

impl Conv2dOpts {
    /// The same stride and padding along both axes.
    pub fn new(stride: usize, padding: usize) -> Self {
        Conv2dOpts {
            stride: [stride, stride],
            padding: [padding, padding],
        }
    }
}

impl Default for Conv2dOpts {
    fn default() -> Self {
        Conv2dOpts::new(1, 0)
    }
}

/// Gradients of a convolution.
#[derive(Clone, Debug)]
pub struct Conv2dGrads {
    /// dL/dx, shaped like x.
    pub dx: GpuTensor,
    /// dL/dweight, `[out, in, kh, kw]`.
    pub dw: GpuTensor,
    /// dL/dbias `[out]`, when the convolution has a bias.
    pub db: Option<GpuTensor>,
}

#[derive(Clone, Copy, Debug)]
struct Geom {
    n: usize,
    c: usize,
    h: usize,
    w: usize,
    oc: usize,
    kh: usize,
    kw: usize,
    oh: usize,
    ow: usize,
    sh: usize,
    sw: usize,
    ph: usize,
    pw: usize,
}

impl Geom {
    fn ckk(&self) -> usize {
        self.c * self.kh * self.kw
    }
    fn ohw(&self) -> usize {
        self.oh * self.ow
    }
    fn hw(&self) -> usize {
        self.h * self.w
    }
    fn pointwise(&self) -> bool {
        self.kh == 1 && self.kw == 1 && self.sh == 1 && self.sw == 1 && self.ph == 0 && self.pw == 0
    }
    fn out_shape(&self) -> Vec<usize> {
        vec![self.n, self.oc, self.oh, self.ow]
    }
}

fn geom(op: &'static str, x: [usize; 4], wt: [usize; 4], o: Conv2dOpts) -> Result<Geom, GpuError> {
    let [n, c, h, wd] = x;
    let [oc, ic, kh, kw] = wt;
    if ic != c {
        return Err(shape_err(
            op,
            format!("weight {wt:?} expects {ic} input channels but x {x:?} has {c}"),
        ));
    }
    if o.stride[0] == 0 || o.stride[1] == 0 {
        return Err(shape_err(
            op,
            format!("stride {:?} must be at least 1", o.stride),
        ));
    }
    if kh == 0 || kw == 0 || h + 2 * o.padding[0] < kh || wd + 2 * o.padding[1] < kw {
        return Err(shape_err(
            op,
            format!(
                "kernel {kh} x {kw} does not fit input {h} x {wd} with padding {:?}",
                o.padding
            ),
        ));
    }
    Ok(Geom {
        n,
        c,
        h,
        w: wd,
        oc,
        kh,
        kw,
        oh: (h + 2 * o.padding[0] - kh) / o.stride[0] + 1,
        ow: (wd + 2 * o.padding[1] - kw) / o.stride[1] + 1,
        sh: o.stride[0],
        sw: o.stride[1],
        ph: o.padding[0],
        pw: o.padding[1],
    })
}

fn weight_dims(
    op: &'static str,
    arg: &'static str,
    shape: &[usize],
) -> Result<[usize; 4], GpuError> {
    match shape[..] {
        [a, b, c, d] => Ok([a, b, c, d]),
        _ => Err(shape_err(
            op,
            format!("`{arg}` must be 4-D [out, in, kh, kw], got {shape:?}"),
        )),
    }
}

/// Images per im2col chunk.
fn chunk(ctx: &GpuContext, op: &'static str, g: &Geom) -> Result<usize, GpuError> {
    if g.pointwise() {
        return Ok(g.n.max(1));
    }
    let per_image = 4 * (g.ckk() * g.ohw()) as u64;
    let limit = ctx.max_binding_bytes();
    if per_image > limit {
        return Err(GpuError::TooLarge {
            op,
            bytes: per_image,
            limit,
        });
    }
    let cap = limit.min(ctx.im2col_budget_bytes());
    Ok(((cap / per_image.max(1)) as usize).clamp(1, g.n.max(1)))
}

fn col_params(g: &Geom, n0: usize, total: usize) -> [u32; 16] {
    [
        w(g.c),
        w(g.h),
        w(g.w),
        w(g.oh),
        w(g.ow),
        w(g.kh),
        w(g.kw),
        w(g.sh),
        w(g.sw),
        w(g.ph),
        w(g.pw),
        w(n0),
        w(total),
        0,
        0,
        0,
    ]
}

fn record_im2col(
    ctx: &GpuContext,
    batch: &mut Batch<'_>,
    g: &Geom,
    x: &DeviceBuffer,
    col: &DeviceBuffer,
    n0: usize,
    nb: usize,
) -> Result<(), GpuError> {
    let total = nb * g.ckk() * g.ohw();
    batch.dispatch(
        &IM2COL,
        "main",
        &[],
        &col_params(g, n0, total),
        &[x, col],
        ctx.groups_1d(total, WG),
    )
}

/// The images per chunk ([`chunk`]) and the chunk's column buffer
/// (`nb x CKK x OHW`), none for pointwise convolutions, which use the
/// images themselves.
fn chunk_columns(
    ctx: &GpuContext,
    op: &'static str,
    g: &Geom,
) -> Result<(usize, Option<GpuTensor>), GpuError> {
    let nb = chunk(ctx, op, g)?;
    let col = if g.pointwise() {
        None
    } else {
        Some(ctx.zeros(&[nb * g.ckk() * g.ohw()], DType::F32)?)
    };
    Ok((nb, col))
}

/// Runs `gemm` over the images of `x` in chunks of the size [`chunk`]
/// allows, in order, with the chunk's im2col columns (or, for pointwise
/// convolutions, `x` itself) as the GEMM's `b` operand: `gemm(batch, n0,
/// images, b, b_offset)`. Both the forward pass and the weight gradient
/// walk the batch this way; the whole walk is one submitted batch.
fn for_each_chunk<'a>(
    ctx: &'a GpuContext,
    op: &'static str,
    g: &Geom,
    x: &'a GpuTensor,
    mut gemm: impl FnMut(&mut Batch<'a>, usize, usize, &DeviceBuffer, usize) -> Result<(), GpuError>,
) -> Result<(), GpuError> {
    let (nb, col) = chunk_columns(ctx, op, g)?;
    let mut batch = ctx.batch();
    let mut n0 = 0;
    while n0 < g.n {
        let nbc = nb.min(g.n - n0);
        let (bbuf, b_off) = match &col {
            Some(col) => {
                record_im2col(ctx, &mut batch, g, &x.buffer, &col.buffer, n0, nbc)?;
                (&col.buffer, 0)
            }
            None => (&x.buffer, n0 * g.c * g.hw()),
        };
        gemm(&mut batch, n0, nbc, bbuf, b_off)?;
        n0 += nbc;
    }
    batch.submit();
    Ok(())
}

/// Convolution forward: `y[n, o] = sum_{c, ky, kx} w[o, c, ky, kx] x[n, c, oy s + ky - p,
/// ox s + kx - p] (+ bias[o])`.
///
/// `x` is `[N, C, H, W]`, `weight` `[O, C, KH, KW]`, `bias` `[O]`; the output is
/// `[N, O, (H + 2 ph - KH) / sh + 1, (W + 2 pw - KW) / sw + 1]`.
pub fn conv2d_forward(
    ctx: &GpuContext,
    x: &GpuTensor,
    weight: &GpuTensor,
    bias: Option<&GpuTensor>,
    opts: Conv2dOpts,
) -> Result<GpuTensor, GpuError> {
    const OP: &str = "conv2d_forward";
    let xs = nchw(OP, "x", x)?;
    expect_dtype(OP, "weight", weight, DType::F32)?;
    let g = geom(OP, xs, weight_dims(OP, "weight", &weight.shape)?, opts)?;
    if let Some(b) = bias {
        vector(OP, "bias", b, g.oc)?;
    }
    let y = ctx.zeros(&g.out_shape(), DType::F32)?;
    for_each_chunk(ctx, OP, &g, x, |batch, n0, nbc, bbuf, b_off| {
        let mut a = GemmArgs::dense(
            &weight.buffer,
            Transpose::No,
            bbuf,
            Transpose::No,
            &y.buffer,
            g.oc,
            g.ohw(),
            g.ckk(),
        );
        a.bias = bias.map(|b| &b.buffer);
        a.batch = nbc;
        a.b_off = b_off;
        a.b_zs = g.ckk() * g.ohw();
        a.c_off = n0 * g.oc * g.ohw();
        a.c_zs = g.oc * g.ohw();
        record_gemm(ctx, batch, &a)
    })?;
    Ok(y)
}

/// Convolution input gradient: `dx = conv_transpose(dy, weight)`, as the GEMM
/// `weight^T · dy` per image followed by a gather-form col2im (deterministic).
///
/// `x_shape` is the forward input's shape `[N, C, H, W]` (needed because the output
/// size rounds down).
pub fn conv2d_backward_input(
    ctx: &GpuContext,
    dy: &GpuTensor,
    weight: &GpuTensor,
    x_shape: &[usize],
    opts: Conv2dOpts,
) -> Result<GpuTensor, GpuError> {
    const OP: &str = "conv2d_backward_input";
    expect_dtype(OP, "weight", weight, DType::F32)?;
    let xs = weight_dims(OP, "x_shape", x_shape)?;
    let g = geom(OP, xs, weight_dims(OP, "weight", &weight.shape)?, opts)?;
    check_dy(OP, dy, &g)?;
    let dx = ctx.zeros(x_shape, DType::F32)?;
    let (nb, dcol) = chunk_columns(ctx, OP, &g)?;
    let mut batch = ctx.batch();
    let mut n0 = 0;
    while n0 < g.n {
        let nbc = nb.min(g.n - n0);
        let (cbuf, c_off, ldc, c_zs) = match &dcol {
            Some(d) => (&d.buffer, 0, g.ohw(), g.ckk() * g.ohw()),
            None => (&dx.buffer, n0 * g.c * g.hw(), g.hw(), g.c * g.hw()),
        };
        let mut a = GemmArgs::dense(
            &weight.buffer,
            Transpose::Yes,
            &dy.buffer,
            Transpose::No,
            cbuf,
            g.ckk(),
            g.ohw(),
            g.oc,
        );
        a.lda = g.ckk();
        a.batch = nbc;
        a.b_off = n0 * g.oc * g.ohw();
        a.b_zs = g.oc * g.ohw();
        a.c_off = c_off;
        a.ldc = ldc;
        a.c_zs = c_zs;
        record_gemm(ctx, &mut batch, &a)?;
        if let Some(d) = &dcol {
            let total = nbc * g.c * g.hw();
            batch.dispatch(
                &COL2IM,
                "main",
                &[],
                &col_params(&g, n0, total),
                &[&d.buffer, &dx.buffer],
                ctx.groups_1d(total, WG),
            )?;
        }
        n0 += nbc;
    }
    batch.submit();
    Ok(dx)
}

fn check_dy(op: &'static str, dy: &GpuTensor, g: &Geom) -> Result<(), GpuError> {
    expect_dtype(op, "dy", dy, DType::F32)?;
    if dy.shape != g.out_shape() {
        return Err(shape_err(
            op,
            format!(
                "`dy` must have the output shape {:?}, got {:?}",
                g.out_shape(),
                dy.shape
            ),
        ));
    }
    Ok(())
}

/// Convolution weight gradient: `dw[o, (c, ky, kx)] = sum_n dy_n · col_n^T`, one GEMM
/// that reduces over the images of each chunk in order, accumulating across chunks
/// (deterministic). `weight_shape` is `[O, C, KH, KW]`.
pub fn conv2d_backward_weight(
    ctx: &GpuContext,
    x: &GpuTensor,
    dy: &GpuTensor,
    weight_shape: &[usize],
    opts: Conv2dOpts,
) -> Result<GpuTensor, GpuError> {
    const OP: &str = "conv2d_backward_weight";
    let xs = nchw(OP, "x", x)?;
    let g = geom(OP, xs, weight_dims(OP, "weight_shape", weight_shape)?, opts)?;
    check_dy(OP, dy, &g)?;
    let dw = ctx.zeros(weight_shape, DType::F32)?;
    for_each_chunk(ctx, OP, &g, x, |batch, n0, nbc, bbuf, b_off| {
        let mut a = GemmArgs::dense(
            &dy.buffer,
            Transpose::No,
            bbuf,
            Transpose::Yes,
            &dw.buffer,
            g.oc,
            g.ckk(),
            g.ohw(),
        );
        a.reduce = nbc;
        a.a_off = n0 * g.oc * g.ohw();
        a.a_rs = g.oc * g.ohw();
        a.b_off = b_off;
        a.ldb = g.ohw();
        a.b_rs = g.ckk() * g.ohw();
        a.beta = if n0 == 0 { 0.0 } else { 1.0 };
        record_gemm(ctx, batch, &a)
    })?;
    Ok(dw)
}

/// Sum over N, H and W per channel: the bias gradient of a convolution from its `dy`
/// `[N, O, OH, OW]`, returned as `[O]`. One workgroup per channel, fixed-order tree.
pub fn conv2d_backward_bias(ctx: &GpuContext, dy: &GpuTensor) -> Result<GpuTensor, GpuError> {
    const OP: &str = "conv2d_backward_bias";
    let [n, c, h, wd] = nchw(OP, "dy", dy)?;
    let out = ctx.zeros(&[c], DType::F32)?;
    if c == 0 {
        return Ok(out);
    }
    let mut batch = ctx.batch();
    batch.dispatch(
        &CHANNEL_SUM,
        "main",
        &[],
        &[w(n), w(c), w(h * wd), 0],
        &[&dy.buffer, &out.buffer],
        ctx.groups_1d(c * WG as usize, WG),
    )?;
    batch.submit();
    Ok(out)
}

/// All gradients of a convolution: input, weight and (when `with_bias`) bias.
pub fn conv2d_backward(
    ctx: &GpuContext,
    x: &GpuTensor,
    weight: &GpuTensor,
    dy: &GpuTensor,
    with_bias: bool,
    opts: Conv2dOpts,
) -> Result<Conv2dGrads, GpuError> {
    let dx = conv2d_backward_input(ctx, dy, weight, &x.shape, opts)?;
    let dw = conv2d_backward_weight(ctx, x, dy, &weight.shape, opts)?;
    let db = if with_bias {
        Some(conv2d_backward_bias(ctx, dy)?)
    } else {
        None
    };
    Ok(Conv2dGrads { dx, dw, db })
}
