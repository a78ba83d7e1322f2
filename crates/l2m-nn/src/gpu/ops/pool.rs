//! Max pooling and bilinear x2 upsampling (align_corners=True).

use super::super::shaders::{MAXPOOL_BWD, MAXPOOL_FWD, UPSAMPLE_BWD, UPSAMPLE_FWD};
use super::super::{DType, GpuContext, GpuError, GpuTensor};
use super::{WG, expect_dtype, nchw, shape_err, w};

/// Square max-pool window; the default is the ResNet stem's 3 x 3, stride 2,
/// padding 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MaxPool2dOpts {
    /// Window size.
    pub kernel: usize,
    /// Stride (at least 1).
    pub stride: usize,
    /// Padding with -inf on each side (at most kernel / 2, as PyTorch requires).
    pub padding: usize,
}

impl Default for MaxPool2dOpts {
    fn default() -> Self {
        MaxPool2dOpts {
            kernel: 3,
            stride: 2,
            padding: 1,
        }
    }
}

/// Max-pool forward result.
#[derive(Clone, Debug)]
pub struct MaxPoolOut {
    /// The pooled values `[N, C, OH, OW]`.
    pub y: GpuTensor,
    /// Arg-max per output as the flat index `iy * W + ix` in its input plane (u32),
    /// the first maximum in row-major window order, as PyTorch.
    pub indices: GpuTensor,
}

fn pool_out(
    op: &'static str,
    h: usize,
    wd: usize,
    o: MaxPool2dOpts,
) -> Result<(usize, usize), GpuError> {
    if o.kernel == 0 || o.stride == 0 || 2 * o.padding > o.kernel {
        return Err(shape_err(
            op,
            format!(
                "invalid window: kernel {}, stride {}, padding {} (need kernel, stride >= 1 and padding <= kernel / 2)",
                o.kernel, o.stride, o.padding
            ),
        ));
    }
    if h + 2 * o.padding < o.kernel || wd + 2 * o.padding < o.kernel {
        return Err(shape_err(
            op,
            format!(
                "input {h} x {wd} is smaller than the window {} with padding {}",
                o.kernel, o.padding
            ),
        ));
    }
    Ok((
        (h + 2 * o.padding - o.kernel) / o.stride + 1,
        (wd + 2 * o.padding - o.kernel) / o.stride + 1,
    ))
}

/// Max pooling forward with -inf padding; outputs
/// `floor((H + 2p - k) / s) + 1` per axis.
pub fn max_pool2d_forward(
    ctx: &GpuContext,
    x: &GpuTensor,
    opts: MaxPool2dOpts,
) -> Result<MaxPoolOut, GpuError> {
    const OP: &str = "max_pool2d_forward";
    let [n, c, h, wd] = nchw(OP, "x", x)?;
    let (oh, ow) = pool_out(OP, h, wd, opts)?;
    let y = ctx.zeros(&[n, c, oh, ow], DType::F32)?;
    let indices = ctx.zeros(&[n, c, oh, ow], DType::U32)?;
    let total = n * c * oh * ow;
    if total > 0 {
        let mut batch = ctx.batch();
        batch.dispatch(
            &MAXPOOL_FWD,
            "main",
            &[],
            &[
                w(n * c),
                w(h),
                w(wd),
                w(oh),
                w(ow),
                w(opts.kernel),
                w(opts.stride),
                w(opts.padding),
            ],
            &[&x.buffer, &y.buffer, &indices.buffer],
            ctx.groups_1d(total, WG),
        )?;
        batch.submit();
    }
    Ok(MaxPoolOut { y, indices })
}

/// Max pooling backward: each input element receives the sum of `dy` over the windows
/// whose arg-max it is (a gather, deterministic). `x_shape` is the forward input's.
pub fn max_pool2d_backward(
    ctx: &GpuContext,
    dy: &GpuTensor,
    indices: &GpuTensor,
    x_shape: &[usize],
    opts: MaxPool2dOpts,
) -> Result<GpuTensor, GpuError> {
    const OP: &str = "max_pool2d_backward";
    expect_dtype(OP, "dy", dy, DType::F32)?;
    expect_dtype(OP, "indices", indices, DType::U32)?;
    let [n, c, h, wd] = match x_shape[..] {
        [a, b, cc, d] => [a, b, cc, d],
        _ => {
            return Err(shape_err(
                OP,
                format!("`x_shape` must be 4-D, got {x_shape:?}"),
            ));
        }
    };
    let (oh, ow) = pool_out(OP, h, wd, opts)?;
    let expect = [n, c, oh, ow];
    if dy.shape != expect || indices.shape != expect {
        return Err(shape_err(
            OP,
            format!(
                "`dy` {:?} and `indices` {:?} must both be {expect:?} for x {x_shape:?}",
                dy.shape, indices.shape
            ),
        ));
    }
    let dx = ctx.zeros(x_shape, DType::F32)?;
    let total = n * c * h * wd;
    if total > 0 {
        let mut batch = ctx.batch();
        batch.dispatch(
            &MAXPOOL_BWD,
            "main",
            &[],
            &[
                w(n * c),
                w(h),
                w(wd),
                w(oh),
                w(ow),
                w(opts.kernel),
                w(opts.stride),
                w(opts.padding),
            ],
            &[&dy.buffer, &indices.buffer, &dx.buffer],
            ctx.groups_1d(total, WG),
        )?;
        batch.submit();
    }
    Ok(dx)
}

/// Largest H or W the upsampling kernels accept: they split the source coordinate
/// `o (n - 1) / (2n - 1)` exactly in u32 arithmetic, and `2n (n - 1)` must fit.
pub(crate) const MAX_UPSAMPLE_SIDE: usize = 40_000;

fn check_side(op: &'static str, h: usize, wd: usize) -> Result<(), GpuError> {
    if h > MAX_UPSAMPLE_SIDE || wd > MAX_UPSAMPLE_SIDE {
        return Err(shape_err(
            op,
            format!("input {h} x {wd} exceeds the supported side {MAX_UPSAMPLE_SIDE}"),
        ));
    }
    Ok(())
}

/// Bilinear x2 upsampling with align_corners=True: `[N, C, H, W]` to
/// `[N, C, 2H, 2W]`; output index i reads source coordinate `i (n - 1)/(2n - 1)`
/// (0 when n = 1).
pub fn upsample_bilinear2x_forward(ctx: &GpuContext, x: &GpuTensor) -> Result<GpuTensor, GpuError> {
    const OP: &str = "upsample_bilinear2x_forward";
    let [n, c, h, wd] = nchw(OP, "x", x)?;
    check_side(OP, h, wd)?;
    let y = ctx.zeros(&[n, c, 2 * h, 2 * wd], DType::F32)?;
    let total = y.len();
    if total > 0 {
        let mut batch = ctx.batch();
        batch.dispatch(
            &UPSAMPLE_FWD,
            "main",
            &[],
            &[w(n * c), w(h), w(wd), 0],
            &[&x.buffer, &y.buffer],
            ctx.groups_1d(total, WG),
        )?;
        batch.submit();
    }
    Ok(y)
}

/// Backward of [`upsample_bilinear2x_forward`]: `dy` `[N, C, 2H, 2W]` to
/// `[N, C, H, W]`, the transpose of the interpolation written as a gather (no float
/// atomics, deterministic).
pub fn upsample_bilinear2x_backward(
    ctx: &GpuContext,
    dy: &GpuTensor,
) -> Result<GpuTensor, GpuError> {
    const OP: &str = "upsample_bilinear2x_backward";
    let [n, c, oh, ow] = nchw(OP, "dy", dy)?;
    if oh % 2 != 0 || ow % 2 != 0 {
        return Err(shape_err(
            OP,
            format!(
                "`dy` {:?} must have even H and W (it is the gradient of a x2 output)",
                dy.shape
            ),
        ));
    }
    let (h, wd) = (oh / 2, ow / 2);
    check_side(OP, h, wd)?;
    let dx = ctx.zeros(&[n, c, h, wd], DType::F32)?;
    let total = dx.len();
    if total > 0 {
        let mut batch = ctx.batch();
        batch.dispatch(
            &UPSAMPLE_BWD,
            "main",
            &[],
            &[w(n * c), w(h), w(wd), 0],
            &[&dy.buffer, &dx.buffer],
            ctx.groups_1d(total, WG),
        )?;
        batch.submit();
    }
    Ok(dx)
}
