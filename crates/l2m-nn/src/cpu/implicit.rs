//! Implicit-GEMM convolution for stride 1: instead of materialising the
//! im2col matrix (k² copies of the input), the input is zero-padded once to
//! [Ci, (H+2p)·(W+2p)] and, for each kernel tap (ky, kx), the GEMM reads the
//! padded planes shifted by ky·Wp + kx as a strided [Ci, Ho·Wp] matrix. The
//! output is computed on the padded width Wp (the last k − 1 columns of each
//! row are discarded), so k² GEMMs with K = Ci accumulate into it. The
//! input gradient and the weight gradient use the same shifted views.

use faer::{MatMut, MatRef};

use super::gemm::gemm_views;

/// Geometry of a stride-1 convolution on one sample.
#[derive(Clone, Copy, Debug)]
pub(super) struct Implicit {
    pub ci: usize,
    pub co: usize,
    pub h: usize,
    pub w: usize,
    pub k: usize,
    pub p: usize,
}

impl Implicit {
    pub fn hp(&self) -> usize {
        self.h + 2 * self.p
    }
    pub fn wp(&self) -> usize {
        self.w + 2 * self.p
    }
    pub fn ho(&self) -> usize {
        self.hp() + 1 - self.k
    }
    pub fn wo(&self) -> usize {
        self.wp() + 1 - self.k
    }
    /// Channel stride of the padded input.
    fn cs(&self) -> usize {
        self.hp() * self.wp()
    }
    /// Length of the padded input buffer (a tail of k − 1 keeps every shifted view in bounds).
    pub fn padded_len(&self) -> usize {
        self.ci * self.cs() + self.k - 1
    }
    /// Length of an output on the padded width: [Co, Ho·Wp].
    pub fn wide_len(&self) -> usize {
        self.co * self.ho() * self.wp()
    }
    fn n_wide(&self) -> usize {
        self.ho() * self.wp()
    }

    /// Zero-pads one sample [Ci, H, W] into `xp` (length [`Self::padded_len`]).
    pub fn pad(&self, x: &[f32], xp: &mut [f32]) {
        let (wp, cs, p, w) = (self.wp(), self.cs(), self.p, self.w);
        // Only the border and the tail are zeroed; the interior is overwritten.
        for c in 0..self.ci {
            let plane = &mut xp[c * cs..(c + 1) * cs];
            plane[..p * wp].fill(0.0);
            plane[(p + self.h) * wp..].fill(0.0);
            for y in 0..self.h {
                let row = &mut plane[(y + p) * wp..(y + p + 1) * wp];
                row[..p].fill(0.0);
                row[p + w..].fill(0.0);
                row[p..p + w].copy_from_slice(&x[(c * self.h + y) * w..(c * self.h + y + 1) * w]);
            }
        }
        xp[self.ci * cs..].fill(0.0);
    }

    /// Weights [Co, Ci, k, k] regrouped per tap: [k·k][Co][Ci].
    pub fn tap_weights(&self, w: &[f32]) -> Vec<f32> {
        let (co, ci, kk) = (self.co, self.ci, self.k * self.k);
        let mut t = vec![0.0f32; kk * co * ci];
        for o in 0..co {
            for c in 0..ci {
                for tap in 0..kk {
                    t[(tap * co + o) * ci + c] = w[(o * ci + c) * kk + tap];
                }
            }
        }
        t
    }

    /// Scatters per-tap weight gradients [k·k][Co][Ci] back to [Co, Ci, k, k].
    pub fn untap(&self, t: &[f32]) -> Vec<f32> {
        let (co, ci, kk) = (self.co, self.ci, self.k * self.k);
        let mut w = vec![0.0f32; kk * co * ci];
        for o in 0..co {
            for c in 0..ci {
                for tap in 0..kk {
                    w[(o * ci + c) * kk + tap] = t[(tap * co + o) * ci + c];
                }
            }
        }
        w
    }

    fn shifted<'a>(&self, xp: &'a [f32], tap: usize) -> MatRef<'a, f32> {
        let off = (tap / self.k) * self.wp() + tap % self.k;
        MatRef::from_row_major_slice_with_stride(&xp[off..], self.ci, self.n_wide(), self.cs())
    }

    fn tap_mat<'a>(&self, wt: &'a [f32], tap: usize) -> MatRef<'a, f32> {
        let sz = self.co * self.ci;
        MatRef::from_row_major_slice(&wt[tap * sz..(tap + 1) * sz], self.co, self.ci)
    }

    /// Forward on the padded width: `yw` [Co, Ho·Wp] = Σ_tap W_tap · shift_tap(xp).
    pub fn forward(&self, wt: &[f32], xp: &[f32], yw: &mut [f32]) {
        let n = self.n_wide();
        for tap in 0..self.k * self.k {
            let dst = MatMut::from_row_major_slice_mut(&mut yw[..self.co * n], self.co, n);
            gemm_views(dst, self.tap_mat(wt, tap), self.shifted(xp, tap), tap > 0);
        }
    }

    /// Copies an output [Co, Ho, Wo] into the padded-width layout with zero
    /// extra columns (for the backward passes).
    pub fn widen(&self, dy: &[f32], dyw: &mut [f32]) {
        let (ho, wo, wp) = (self.ho(), self.wo(), self.wp());
        for o in 0..self.co {
            for y in 0..ho {
                let row = &mut dyw[(o * ho + y) * wp..(o * ho + y + 1) * wp];
                row[..wo].copy_from_slice(&dy[(o * ho + y) * wo..(o * ho + y + 1) * wo]);
                row[wo..].fill(0.0);
            }
        }
    }

    /// Crops a padded-width output [Co, Ho·Wp] into [Co, Ho, Wo].
    pub fn narrow(&self, yw: &[f32], y: &mut [f32]) {
        let (ho, wo, wp) = (self.ho(), self.wo(), self.wp());
        for o in 0..self.co {
            for r in 0..ho {
                y[(o * ho + r) * wo..(o * ho + r + 1) * wo]
                    .copy_from_slice(&yw[(o * ho + r) * wp..(o * ho + r) * wp + wo]);
            }
        }
    }

    /// Weight gradient: dwt_tap [Co, Ci] += dyw [Co, Ho·Wp] · shift_tap(xp)ᵀ.
    pub fn weight_grad(&self, dyw: &[f32], xp: &[f32], dwt: &mut [f32]) {
        let n = self.n_wide();
        let sz = self.co * self.ci;
        let lhs = MatRef::from_row_major_slice(&dyw[..self.co * n], self.co, n);
        for tap in 0..self.k * self.k {
            let dst = MatMut::from_row_major_slice_mut(
                &mut dwt[tap * sz..(tap + 1) * sz],
                self.co,
                self.ci,
            );
            gemm_views(dst, lhs, self.shifted(xp, tap).transpose(), true);
        }
    }

    /// Input gradient on the padded input: shift_tap(dxp) += W_tapᵀ · dyw.
    pub fn input_grad(&self, wt: &[f32], dyw: &[f32], dxp: &mut [f32]) {
        let n = self.n_wide();
        let rhs = MatRef::from_row_major_slice(&dyw[..self.co * n], self.co, n);
        dxp.fill(0.0);
        for tap in 0..self.k * self.k {
            let off = (tap / self.k) * self.wp() + tap % self.k;
            // Row-major [Ci, n] with row stride cs, built as the transpose of a
            // column-major view: faer 0.24.4's `from_row_major_slice_with_stride_mut`
            // swaps the strides (it builds row stride 1, column stride `row_stride`).
            let dst = MatMut::from_column_major_slice_with_stride_mut(
                &mut dxp[off..],
                n,
                self.ci,
                self.cs(),
            )
            .transpose_mut();
            gemm_views(dst, self.tap_mat(wt, tap).transpose(), rhs, true);
        }
    }

    /// Adds the interior of a padded input gradient into dx [Ci, H, W].
    pub fn unpad_add(&self, dxp: &[f32], dx: &mut [f32]) {
        let (wp, cs) = (self.wp(), self.cs());
        for c in 0..self.ci {
            for y in 0..self.h {
                let src = c * cs + (y + self.p) * wp + self.p;
                for (d, s) in dx[(c * self.h + y) * self.w..(c * self.h + y + 1) * self.w]
                    .iter_mut()
                    .zip(&dxp[src..src + self.w])
                {
                    *d += *s;
                }
            }
        }
    }
}
