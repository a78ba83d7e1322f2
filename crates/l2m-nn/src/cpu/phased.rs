//! Stride-2 convolutions as stride-1 ones over the input's 2 × 2 phases
//! (space-to-depth).
//!
//! With the zero-padded input xp (H + 2p rows, rounded up to even) split
//! into its four phases xq[c·4 + 2a + b][i, j] = xp[c][2i + a, 2j + b], a
//! stride-2 convolution with a k × k kernel is the stride-1, unpadded
//! convolution of xq (4·Ci channels of ⌈(H + 2p)/2⌉ rows) with the
//! ⌈k/2⌉ × ⌈k/2⌉ kernel wq[o][c·4 + 2a + b][qy, qx] = w[o][c][2qy + a, 2qx + b]
//! (zero where 2qy + a or 2qx + b reaches k):
//!
//! y[o, oy, ox] = Σ_c Σ_ky Σ_kx w[o, c, ky, kx] · xp[c, 2oy + ky, 2ox + kx]
//!             = Σ_(c,a,b) Σ_qy Σ_qx wq[o, (c,a,b), qy, qx] · xq[(c,a,b), oy + qy, ox + qx].
//!
//! The stride-1 form runs on the implicit-GEMM path (k² shifted GEMMs, no
//! im2col matrix): the 7 × 7 stride-2 stem of the small map predictor's
//! semantic stage (30 → 8 channels) spent 119 of 417 ms of a training step
//! in im2col, its k = 8 rank GEMMs and col2im (`profile_ops`,
//! docs/benchmarks.md). The zero taps cost (2⌈k/2⌉)² / k² of the work
//! (1.31 for k = 7), which is why only k ≥ 5 takes this path. Gradients map
//! back through the same index maps: dx is dxq read at the phases, dw is
//! dwq read at the real taps.

use super::ConvGeom;
use crate::tensor::Tensor;

/// The phase split of one stride-2 convolution geometry.
#[derive(Clone, Copy, Debug)]
pub(super) struct Phased {
    /// The stride-2 convolution.
    g: ConvGeom,
    /// Phase planes: ⌈(H + 2p)/2⌉ × ⌈(W + 2p)/2⌉.
    pub hq: usize,
    pub wq: usize,
    /// Phase kernel size ⌈k/2⌉.
    pub kq: usize,
}

impl Phased {
    /// The split of the stride-2 convolution `g`, or `None` when the
    /// stride-1 form would give another output size (an even kernel with an
    /// odd padded size).
    pub fn new(g: &ConvGeom) -> Option<Self> {
        let (hq, wq, kq) = (
            (g.h + 2 * g.p).div_ceil(2),
            (g.w + 2 * g.p).div_ceil(2),
            g.k.div_ceil(2),
        );
        let fits = (hq + 1).checked_sub(kq) == Some(g.ho) && (wq + 1).checked_sub(kq) == Some(g.wo);
        fits.then_some(Self { g: *g, hq, wq, kq })
    }

    /// The geometry of the stride-1, unpadded form.
    pub fn stride1(&self) -> ConvGeom {
        ConvGeom {
            ci: 4 * self.g.ci,
            h: self.hq,
            w: self.wq,
            k: self.kq,
            s: 1,
            p: 0,
            ..self.g
        }
    }

    /// The four phases of the zero-padded input: [N, 4·Ci, Hq, Wq].
    pub fn input(&self, x: &Tensor) -> Tensor {
        let (h, w, p, hq, wq) = (self.g.h, self.g.w, self.g.p, self.hq, self.wq);
        let plane = 4 * hq * wq;
        let xd = x.data();
        let mut out = vec![0.0f32; self.g.n * self.g.ci * plane];
        let par = super::par_worth(out.len());
        super::for_planes(&mut out, plane, par, |pl, d| {
            let src = &xd[pl * h * w..(pl + 1) * h * w];
            for (ph, dq) in d.chunks_mut(hq * wq).enumerate() {
                let (a, b) = (ph / 2, ph % 2);
                // Phase column j is input column 2j + b − p: valid for j in
                // [j0, j1) (the rest stays zero padding).
                let j0 = p.saturating_sub(b).div_ceil(2);
                let j1 = (w + p).saturating_sub(b).div_ceil(2).min(wq);
                for i in 0..hq {
                    // Padded row 2i + a is input row 2i + a − p.
                    let Some(y) = (2 * i + a).checked_sub(p).filter(|&y| y < h) else {
                        continue;
                    };
                    let row = &src[y * w..(y + 1) * w];
                    let drow = &mut dq[i * wq..(i + 1) * wq];
                    for (j, v) in drow.iter_mut().enumerate().take(j1).skip(j0) {
                        *v = row[2 * j + b - p];
                    }
                }
            }
        });
        Tensor::new(&[self.g.n, 4 * self.g.ci, hq, wq], out).expect("phase element count")
    }

    /// The gradient of the input from that of its phases: every input
    /// element is exactly one phase element (padding elements are dropped).
    pub fn input_grad(&self, dq: &Tensor) -> Tensor {
        let (h, w, p, hq, wq) = (self.g.h, self.g.w, self.g.p, self.hq, self.wq);
        let plane = 4 * hq * wq;
        let dd = dq.data();
        let mut dx = vec![0.0f32; self.g.n * self.g.ci * h * w];
        let par = super::par_worth(dx.len());
        super::for_planes(&mut dx, h * w, par, |pl, d| {
            let src = &dd[pl * plane..(pl + 1) * plane];
            for y in 0..h {
                let (i, a) = ((y + p) / 2, (y + p) % 2);
                let drow = &mut d[y * w..(y + 1) * w];
                // Input column x sits in phase b = (x + p) % 2 at column (x + p) / 2.
                for (x, v) in drow.iter_mut().enumerate() {
                    let (j, b) = ((x + p) / 2, (x + p) % 2);
                    *v = src[(2 * a + b) * hq * wq + i * wq + j];
                }
            }
        });
        Tensor::new(&[self.g.n, self.g.ci, h, w], dx).expect("input element count")
    }

    /// The phase kernel [Co, 4·Ci, kq, kq] (zero at the taps past k).
    pub fn weight(&self, w: &Tensor) -> Tensor {
        let (k, kq) = (self.g.k, self.kq);
        let wd = w.data();
        let mut out = vec![0.0f32; self.g.co * 4 * self.g.ci * kq * kq];
        for o in 0..self.g.co {
            for c in 0..self.g.ci {
                for ky in 0..k {
                    for kx in 0..k {
                        let q = (o * 4 * self.g.ci + c * 4 + 2 * (ky % 2) + kx % 2) * kq * kq;
                        out[q + (ky / 2) * kq + kx / 2] =
                            wd[((o * self.g.ci + c) * k + ky) * k + kx];
                    }
                }
            }
        }
        Tensor::new(&[self.g.co, 4 * self.g.ci, kq, kq], out).expect("phase kernel element count")
    }

    /// The kernel gradient [Co, Ci, k, k] from that of the phase kernel (its
    /// zero taps are not parameters and are dropped).
    pub fn weight_grad(&self, dwq: &Tensor) -> Tensor {
        let (k, kq) = (self.g.k, self.kq);
        let dd = dwq.data();
        let mut dw = vec![0.0f32; self.g.co * self.g.ci * k * k];
        for o in 0..self.g.co {
            for c in 0..self.g.ci {
                for ky in 0..k {
                    for kx in 0..k {
                        let q = (o * 4 * self.g.ci + c * 4 + 2 * (ky % 2) + kx % 2) * kq * kq;
                        dw[((o * self.g.ci + c) * k + ky) * k + kx] =
                            dd[q + (ky / 2) * kq + kx / 2];
                    }
                }
            }
        }
        Tensor::new(&[self.g.co, self.g.ci, k, k], dw).expect("kernel element count")
    }
}
