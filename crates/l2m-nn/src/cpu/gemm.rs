//! Row-major f32 GEMM on faer, sequential for small products and on the
//! rayon pool for large ones.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Products with at least this many multiply-adds run on the rayon pool.
pub const PAR_THRESHOLD: usize = 1 << 17;

thread_local! {
    static SEQUENTIAL: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` with every GEMM on this thread forced sequential (used when the
/// caller already parallelises over samples), and with every other op of
/// the CPU backend on this thread too ([`crate::sequential`]).
pub fn sequential<R>(f: impl FnOnce() -> R) -> R {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            SEQUENTIAL.with(|s| s.set(self.0));
        }
    }
    let _restore = Restore(SEQUENTIAL.with(|s| s.replace(true)));
    f()
}

/// Whether this thread is inside [`sequential`].
pub fn is_sequential() -> bool {
    SEQUENTIAL.with(|s| s.get())
}

fn choose_par(macs: usize) -> Par {
    if macs >= PAR_THRESHOLD && !is_sequential() {
        Par::rayon(0)
    } else {
        Par::Seq
    }
}

/// How an operand of [`gemm`] is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// As it enters the product (`a` is m×k, `b` is k×n).
    N,
    /// Transposed (`a` stored k×m, `b` stored n×k).
    T,
}

impl Op {
    /// `T` if `transposed`.
    pub fn transposed_if(transposed: bool) -> Self {
        if transposed { Self::T } else { Self::N }
    }
}

/// Whether [`gemm`] overwrites its output or adds to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Out {
    /// `c = op(a) · op(b)`.
    Set,
    /// `c += op(a) · op(b)`.
    Add,
}

/// `c (m×n) = [c +] op(a) · op(b)`, all row-major, with `m, n, k` in
/// `mnk`; `a` and `b` come with their [`Op`].
pub fn gemm(
    mnk: [usize; 3],
    (a, op_a): (&[f32], Op),
    (b, op_b): (&[f32], Op),
    c: &mut [f32],
    out: Out,
) {
    let [m, n, k] = mnk;
    let (trans_a, trans_b, accumulate) = (op_a == Op::T, op_b == Op::T, out == Out::Add);
    assert_eq!(a.len(), m * k, "gemm: lhs length");
    assert_eq!(b.len(), k * n, "gemm: rhs length");
    assert_eq!(c.len(), m * n, "gemm: dst length");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c.fill(0.0);
        }
        return;
    }
    let lhs = if trans_a {
        MatRef::from_row_major_slice(a, k, m).transpose()
    } else {
        MatRef::from_row_major_slice(a, m, k)
    };
    let rhs = if trans_b {
        MatRef::from_row_major_slice(b, n, k).transpose()
    } else {
        MatRef::from_row_major_slice(b, k, n)
    };
    let dst = MatMut::from_row_major_slice_mut(c, m, n);
    let par = choose_par(m * n * k);
    let acc = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    matmul(dst, acc, lhs, rhs, 1.0f32, par);
}

/// `dst = [dst +] lhs · rhs` on faer views (any strides), with the same
/// sequential/parallel rule as [`gemm`].
pub fn gemm_views(
    dst: MatMut<'_, f32>,
    lhs: MatRef<'_, f32>,
    rhs: MatRef<'_, f32>,
    accumulate: bool,
) {
    let (m, n, k) = (dst.nrows(), dst.ncols(), lhs.ncols());
    let par = choose_par(m * n * k);
    let acc = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    matmul(dst, acc, lhs, rhs, 1.0f32, par);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(m: usize, n: usize, k: usize, a: &[f32], ta: bool, b: &[f32], tb: bool) -> Vec<f32> {
        let mut c = vec![0.0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                let mut s = 0.0f64;
                for l in 0..k {
                    let av = if ta { a[l * m + i] } else { a[i * k + l] };
                    let bv = if tb { b[j * k + l] } else { b[l * n + j] };
                    s += av as f64 * bv as f64;
                }
                c[i * n + j] = s as f32;
            }
        }
        c
    }

    #[test]
    fn gemm_matches_naive_all_transposes() {
        let (m, n, k) = (7, 5, 9);
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 37 % 11) as f32) - 5.0).collect();
        let b: Vec<f32> = (0..k * n)
            .map(|i| ((i * 13 % 7) as f32) * 0.5 - 1.0)
            .collect();
        for ta in [false, true] {
            for tb in [false, true] {
                let mut c = vec![1.0f32; m * n];
                let (oa, ob) = (Op::transposed_if(ta), Op::transposed_if(tb));
                gemm([m, n, k], (&a, oa), (&b, ob), &mut c, Out::Set);
                assert_eq!(c, naive(m, n, k, &a, ta, &b, tb), "ta={ta} tb={tb}");
                gemm([m, n, k], (&a, oa), (&b, ob), &mut c, Out::Add);
                let twice: Vec<f32> = naive(m, n, k, &a, ta, &b, tb)
                    .iter()
                    .map(|v| 2.0 * v)
                    .collect();
                assert_eq!(c, twice);
            }
        }
    }

    #[test]
    fn gemm_parallel_path_matches() {
        let (m, n, k) = (64, 80, 48);
        let a: Vec<f32> = (0..m * k).map(|i| ((i % 17) as f32) - 8.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i % 5) as f32) - 2.0).collect();
        assert!(m * n * k >= PAR_THRESHOLD);
        let mut c = vec![0.0f32; m * n];
        gemm([m, n, k], (&a, Op::N), (&b, Op::N), &mut c, Out::Set);
        assert_eq!(c, naive(m, n, k, &a, false, &b, false));
    }
}
