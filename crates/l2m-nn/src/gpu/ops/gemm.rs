//! Tiled matrix multiplication.

use super::super::context::Batch;
use super::super::shaders::GEMM;
use super::super::{DType, GpuContext, GpuError, GpuTensor};
use super::{expect_dtype, fw, shape_err, w};
use crate::gpu::DeviceBuffer;

/// Whether a GEMM operand is read as stored or transposed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Transpose {
    /// Use the matrix as stored.
    #[default]
    No,
    /// Use its transpose.
    Yes,
}

/// Raw arguments of one GEMM dispatch (element offsets and strides into the buffers):
/// `C[z] = alpha * sum_{r < reduce} op(A[z, r]) op(B[z, r]) + beta * C[z]`, plus
/// `bias[bias_off + row]` on every row when `bias` is set.
pub(crate) struct GemmArgs<'a> {
    pub a: &'a DeviceBuffer,
    pub b: &'a DeviceBuffer,
    pub c: &'a DeviceBuffer,
    pub bias: Option<&'a DeviceBuffer>,
    pub trans_a: Transpose,
    pub trans_b: Transpose,
    pub m: usize,
    pub n: usize,
    pub k: usize,
    pub batch: usize,
    pub reduce: usize,
    pub a_off: usize,
    pub lda: usize,
    pub a_zs: usize,
    pub a_rs: usize,
    pub b_off: usize,
    pub ldb: usize,
    pub b_zs: usize,
    pub b_rs: usize,
    pub c_off: usize,
    pub ldc: usize,
    pub c_zs: usize,
    pub alpha: f32,
    pub beta: f32,
}

impl<'a> GemmArgs<'a> {
    /// Dense `C = op(A) op(B)` with natural leading dimensions, batch 1, reduce 1.
    pub(crate) fn dense(
        a: &'a DeviceBuffer,
        trans_a: Transpose,
        b: &'a DeviceBuffer,
        trans_b: Transpose,
        c: &'a DeviceBuffer,
        m: usize,
        n: usize,
        k: usize,
    ) -> Self {
        GemmArgs {
            a,
            b,
            c,
            bias: None,
            trans_a,
            trans_b,
            m,
            n,
            k,
            batch: 1,
            reduce: 1,
            a_off: 0,
            lda: if trans_a == Transpose::Yes { m } else { k },
            a_zs: 0,
            a_rs: 0,
            b_off: 0,
            ldb: if trans_b == Transpose::Yes { k } else { n },
            b_zs: 0,
            b_rs: 0,
            c_off: 0,
            ldc: n,
            c_zs: 0,
            alpha: 1.0,
            beta: 0.0,
        }
    }
}

pub(crate) const TILE: usize = 64;

/// Records one GEMM dispatch.
pub(crate) fn record_gemm(
    ctx: &GpuContext,
    batch: &mut Batch<'_>,
    g: &GemmArgs<'_>,
) -> Result<(), GpuError> {
    if g.m == 0 || g.n == 0 || g.batch == 0 {
        return Ok(());
    }
    // Row blocks of 16 per tile: as few as cover M (up to the full 64).
    let rows = g.m.div_ceil(16).clamp(1, 4);
    let rows = if rows == 3 { 4 } else { rows };
    let gx = g.n.div_ceil(TILE);
    let gy = g.m.div_ceil(16 * rows);
    let max = ctx.limits().max_compute_workgroups_per_dimension as usize;
    if gx > max || gy > max || g.batch > max {
        return Err(shape_err(
            "gemm",
            format!(
                "{} x {} x batch {} needs {gx} x {gy} x {} workgroups, over the limit {max}",
                g.m, g.n, g.batch, g.batch
            ),
        ));
    }
    let params = [
        w(g.m),
        w(g.n),
        w(g.k),
        w(g.reduce),
        w(g.a_off),
        w(g.lda),
        w(g.a_zs),
        w(g.a_rs),
        w(g.b_off),
        w(g.ldb),
        w(g.b_zs),
        w(g.b_rs),
        w(g.c_off),
        w(g.ldc),
        w(g.c_zs),
        u32::from(g.bias.is_some()),
        fw(g.alpha),
        fw(g.beta),
        0,
        0,
    ];
    let constants = [
        ("TRANS_A", f64::from(u8::from(g.trans_a == Transpose::Yes))),
        ("TRANS_B", f64::from(u8::from(g.trans_b == Transpose::Yes))),
        ("ROWS", rows as f64),
    ];
    let bias = g.bias.unwrap_or(&ctx.dummy);
    batch.dispatch(
        &GEMM,
        "main",
        &constants,
        &params,
        &[g.a, g.b, bias, g.c],
        [w(gx), w(gy), w(g.batch)],
    )
}

/// Matrix product `op(a) · op(b)`.
///
/// `a` and `b` are f32 matrices `[rows, cols]` or batches `[B, rows, cols]`; with
/// [`Transpose::Yes`] the operand is read transposed. `op(a)` must be `M x K` and
/// `op(b)` `K x N`. The result is `[M, N]`, or `[B, M, N]` when either side is
/// batched (a 2-D side is broadcast over the batch; two batched sides need the same
/// B). Accumulation is in f32 with a fixed order (deterministic).
pub fn matmul(
    ctx: &GpuContext,
    a: &GpuTensor,
    trans_a: Transpose,
    b: &GpuTensor,
    trans_b: Transpose,
) -> Result<GpuTensor, GpuError> {
    const OP: &str = "matmul";
    expect_dtype(OP, "a", a, DType::F32)?;
    expect_dtype(OP, "b", b, DType::F32)?;
    let split = |name: &str, t: &GpuTensor| -> Result<(Option<usize>, usize, usize), GpuError> {
        match t.shape[..] {
            [r, c] => Ok((None, r, c)),
            [bt, r, c] => Ok((Some(bt), r, c)),
            _ => Err(shape_err(
                OP,
                format!("`{name}` must be 2-D or 3-D, got shape {:?}", t.shape),
            )),
        }
    };
    let (ba, ar, ac) = split("a", a)?;
    let (bb, br, bc) = split("b", b)?;
    let (m, k) = if trans_a == Transpose::Yes {
        (ac, ar)
    } else {
        (ar, ac)
    };
    let (kb, n) = if trans_b == Transpose::Yes {
        (bc, br)
    } else {
        (br, bc)
    };
    if k != kb {
        return Err(shape_err(
            OP,
            format!(
                "inner dimensions differ: op(a) is {m} x {k} (a {:?}, {trans_a:?}), op(b) is {kb} x {n} (b {:?}, {trans_b:?})",
                a.shape, b.shape
            ),
        ));
    }
    let nbatch = match (ba, bb) {
        (Some(x), Some(y)) if x != y => {
            return Err(shape_err(
                OP,
                format!("batch sizes differ: a {:?}, b {:?}", a.shape, b.shape),
            ));
        }
        (Some(x), _) | (None, Some(x)) => Some(x),
        (None, None) => None,
    };
    let out_shape = match nbatch {
        Some(bt) => vec![bt, m, n],
        None => vec![m, n],
    };
    let c = ctx.zeros(&out_shape, DType::F32)?;
    let mut args = GemmArgs::dense(&a.buffer, trans_a, &b.buffer, trans_b, &c.buffer, m, n, k);
    args.lda = ac;
    args.ldb = bc;
    args.batch = nbatch.unwrap_or(1);
    args.a_zs = if ba.is_some() { ar * ac } else { 0 };
    args.b_zs = if bb.is_some() { br * bc } else { 0 };
    args.c_zs = m * n;
    let mut batch = ctx.batch();
    record_gemm(ctx, &mut batch, &args)?;
    batch.submit();
    Ok(c)
}
