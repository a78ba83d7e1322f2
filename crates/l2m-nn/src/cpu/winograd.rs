//! Winograd F(2×2, 3×3) convolution for 3×3 stride-1 kernels (Lavin & Gray,
//! "Fast Algorithms for Convolutional Neural Networks", 2016).
//!
//! The output is cut into 2×2 tiles, each computed from a 4×4 input tile:
//! `Y = Aᵀ [(G g Gᵀ) ⊙ (Bᵀ d B)] A`. The sum over input channels of the
//! element-wise products is, for each of the 16 transform positions `e`, one
//! GEMM `M[e] (Co × T) = U[e] (Co × Ci) · V[e] (Ci × T)` over the T tiles of
//! a block (samples, or tile rows of one sample; [`GROUP_TILES`]): 16·Co·Ci
//! multiply-adds per tile of 4 outputs, against 36·Co·Ci for the direct sum
//! (2.25x fewer).
//!
//! The weight gradient is the exact adjoint of the same computation:
//! `dM = A dY Aᵀ` per tile, `dU[e] = Σ_t dM[e] · V[e]ᵀ` (16 GEMMs of depth T),
//! and `dg = Gᵀ dU G`. The input gradient needs no code here: the backend
//! computes it as the forward convolution of dy with the flipped, transposed
//! kernel, which takes this path too.
//!
//! The transforms use only ±1 and ±0.5, so the result differs from the direct
//! sum by a few float32 roundings of the intermediate sums (tests compare it
//! with im2col within 1e-5 relative to the output scale).

use faer::{MatMut, MatRef};

use super::gemm::gemm_views;

/// Tiles per GEMM block: samples are grouped until their tiles reach this
/// count, so small late layers still give GEMMs of useful width, and larger
/// samples are cut into blocks of tile rows of about this many tiles, so
/// that the transformed tiles of a block stay in cache between the
/// transform and the products (256 measured best of 128, 256 and 1024 in the
/// `conv_layers` bench).
const GROUP_TILES: usize = 256;

/// Geometry of a 3×3 stride-1 convolution on one sample.
#[derive(Clone, Copy, Debug)]
pub(super) struct Winograd {
    pub ci: usize,
    pub co: usize,
    pub h: usize,
    pub w: usize,
    pub p: usize,
}

/// `G g` for one column of 3 values.
#[inline(always)]
fn gmul(g: [f32; 3]) -> [f32; 4] {
    [
        g[0],
        0.5 * (g[0] + g[1] + g[2]),
        0.5 * (g[0] - g[1] + g[2]),
        g[2],
    ]
}

/// `Gᵀ u` for one column of 4 values (the adjoint of [`gmul`]).
#[inline(always)]
fn gt(u: [f32; 4]) -> [f32; 3] {
    [
        u[0] + 0.5 * (u[1] + u[2]),
        0.5 * (u[1] - u[2]),
        0.5 * (u[1] + u[2]) + u[3],
    ]
}

impl Winograd {
    /// Output height.
    pub fn ho(&self) -> usize {
        self.h + 2 * self.p - 2
    }
    /// Output width.
    pub fn wo(&self) -> usize {
        self.w + 2 * self.p - 2
    }
    fn th(&self) -> usize {
        self.ho().div_ceil(2)
    }
    fn tw(&self) -> usize {
        self.wo().div_ceil(2)
    }
    /// Padded plane (rows, columns) covering every input tile.
    fn plane_dims(&self) -> (usize, usize) {
        (2 * self.th() + 2, 2 * self.tw() + 2)
    }
    /// Scratch lengths (V, M, work space) for the blocks of `count` samples.
    fn scratch_lens(&self, count: usize) -> (usize, usize, usize) {
        let t = self.max_block_tiles(count);
        (16 * self.ci * t, 16 * self.co * t, self.work_len())
    }

    /// Weights [Co, Ci, 3, 3] transformed to U = G g Gᵀ, laid out [16][Co][Ci].
    pub fn weights(&self, w: &[f32]) -> Vec<f32> {
        let (co, ci) = (self.co, self.ci);
        let mut u = vec![0.0f32; 16 * co * ci];
        for o in 0..co {
            for c in 0..ci {
                let g = &w[(o * ci + c) * 9..(o * ci + c + 1) * 9];
                // Columns first: t = G g (4 × 3), then rows: U = t Gᵀ (4 × 4).
                let cols: [[f32; 4]; 3] = std::array::from_fn(|j| gmul([g[j], g[3 + j], g[6 + j]]));
                for i in 0..4 {
                    let row = gmul([cols[0][i], cols[1][i], cols[2][i]]);
                    for (e, v) in row.iter().enumerate() {
                        u[((i * 4 + e) * co + o) * ci + c] = *v;
                    }
                }
            }
        }
        u
    }

    /// The weight gradient [Co, Ci, 3, 3] from dU [16][Co][Ci]: dg = Gᵀ dU G.
    pub fn weight_grad_out(&self, du: &[f32]) -> Vec<f32> {
        let (co, ci) = (self.co, self.ci);
        let mut dw = vec![0.0f32; co * ci * 9];
        for o in 0..co {
            for c in 0..ci {
                let at_e = |i: usize, e: usize| du[((i * 4 + e) * co + o) * ci + c];
                // Rows: r_i = Gᵀ dU[i, :] (4 × 3), then columns: dg[:, l] = Gᵀ r[:, l].
                let rows: [[f32; 3]; 4] =
                    std::array::from_fn(|i| gt([at_e(i, 0), at_e(i, 1), at_e(i, 2), at_e(i, 3)]));
                let d = &mut dw[(o * ci + c) * 9..(o * ci + c + 1) * 9];
                for l in 0..3 {
                    let col = gt([rows[0][l], rows[1][l], rows[2][l], rows[3][l]]);
                    for k in 0..3 {
                        d[k * 3 + l] = col[k];
                    }
                }
            }
        }
        dw
    }

    /// V = Bᵀ d B for the tiles of block `b` of `x` ([samples, Ci, H, W]),
    /// laid out [16][Ci][b.tiles()]. Per row of tiles: the vertical transform
    /// over whole padded rows, then the horizontal one over column pairs, both
    /// as straight loops the compiler vectorises.
    fn input_transform(&self, x: &[f32], b: Block, v: &mut [f32], work: &mut [f32]) {
        let (h, w, p, ci) = (self.h, self.w, self.p, self.ci);
        let tw = self.tw();
        let pw = self.plane_dims().1;
        let (rows_b, t_all) = (b.ti1 - b.ti0, b.tiles(tw));
        let es = ci * t_all;
        // The padded rows 2·ti0 .. 2·ti1 + 2 that the block's tiles read.
        let prow = 2 * rows_b + 2;
        let (plane, rows) = work.split_at_mut(prow * pw);
        plane.fill(0.0);
        for s in 0..b.n {
            for c in 0..ci {
                let src = &x[((b.s0 + s) * ci + c) * h * w..((b.s0 + s) * ci + c + 1) * h * w];
                // Rows inside the input; borders and rows outside stay zero
                // from the fill above (every sample and channel writes the
                // same cells).
                for r in 0..prow {
                    let y = (2 * b.ti0 + r).wrapping_sub(p);
                    if y < h {
                        plane[r * pw + p..r * pw + p + w].copy_from_slice(&src[y * w..(y + 1) * w]);
                    }
                }
                let base = c * t_all + s * rows_b * tw;
                for ti in 0..rows_b {
                    let r = &plane[2 * ti * pw..(2 * ti + 4) * pw];
                    let (r0, r1, r2, r3) =
                        (&r[..pw], &r[pw..2 * pw], &r[2 * pw..3 * pw], &r[3 * pw..]);
                    let (q0, rest) = rows.split_at_mut(pw);
                    let (q1, rest) = rest.split_at_mut(pw);
                    let (q2, q3) = rest.split_at_mut(pw);
                    for x in 0..pw {
                        q0[x] = r0[x] - r2[x];
                        q1[x] = r1[x] + r2[x];
                        q2[x] = r2[x] - r1[x];
                        q3[x] = r1[x] - r3[x];
                    }
                    let t0 = base + ti * tw;
                    for (i, q) in [&*q0, &*q1, &*q2, &*q3].into_iter().enumerate() {
                        let (pairs, _) = q[..pw].as_chunks::<2>();
                        let (lo, hi) = (&pairs[..tw], &pairs[1..=tw]);
                        let e0 = i * 4 * es + t0;
                        horizontal_bt(lo, hi, &mut v[e0..], es, tw);
                    }
                }
            }
        }
    }

    /// dM = A dY Aᵀ for the tiles of block `b` of `dy` ([samples, Co, Ho, Wo]),
    /// laid out [16][Co][b.tiles()]; rows and columns past Ho, Wo are zero.
    fn grad_transform(&self, dy: &[f32], b: Block, m: &mut [f32], work: &mut [f32]) {
        let (ho, wo, co) = (self.ho(), self.wo(), self.co);
        let tw = self.tw();
        let (rows_b, t_all) = (b.ti1 - b.ti0, b.tiles(tw));
        let es = co * t_all;
        let n2 = 2 * tw;
        let (y0, rest) = work.split_at_mut(n2);
        let (y1, rest) = rest.split_at_mut(n2);
        let (q1, rest) = rest.split_at_mut(n2);
        let (q2, rest) = rest.split_at_mut(n2);
        let q3 = &mut rest[..n2];
        y0.fill(0.0);
        y1.fill(0.0);
        for s in 0..b.n {
            for o in 0..co {
                let so = (b.s0 + s) * co + o;
                let src = &dy[so * ho * wo..(so + 1) * ho * wo];
                let base = o * t_all + s * rows_b * tw;
                for ti in 0..rows_b {
                    let r = 2 * (b.ti0 + ti);
                    y0[..wo].copy_from_slice(&src[r * wo..(r + 1) * wo]);
                    if r + 1 < ho {
                        y1[..wo].copy_from_slice(&src[(r + 1) * wo..(r + 2) * wo]);
                    } else {
                        y1.fill(0.0);
                    }
                    for x in 0..n2 {
                        q1[x] = y0[x] + y1[x];
                        q2[x] = y0[x] - y1[x];
                        q3[x] = -y1[x];
                    }
                    let t0 = base + ti * tw;
                    for (i, q) in [&*y0, &*q1, &*q2, &*q3].into_iter().enumerate() {
                        let (pairs, _) = q.as_chunks::<2>();
                        let e0 = i * 4 * es + t0;
                        horizontal_a(&pairs[..tw], &mut m[e0..], es, tw);
                    }
                }
            }
        }
    }

    /// Y = Aᵀ M A for the tiles of block `b` into `out` ([samples, Co, Ho, Wo]).
    fn output_transform(&self, m: &[f32], b: Block, out: &mut [f32], work: &mut [f32]) {
        let (ho, wo, co) = (self.ho(), self.wo(), self.co);
        let tw = self.tw();
        let (rows_b, t_all) = (b.ti1 - b.ti0, b.tiles(tw));
        let es = co * t_all;
        let n2 = 2 * tw;
        let (z, rest) = work.split_at_mut(4 * n2);
        let (top, rest) = rest.split_at_mut(n2);
        let bottom = &mut rest[..n2];
        for s in 0..b.n {
            for o in 0..co {
                let so = (b.s0 + s) * co + o;
                let dst = &mut out[so * ho * wo..(so + 1) * ho * wo];
                let base = o * t_all + s * rows_b * tw;
                for ti in 0..rows_b {
                    let t0 = base + ti * tw;
                    // Horizontal: row i of every tile into z[i] (2 columns a tile).
                    for (i, zi) in z.chunks_exact_mut(n2).enumerate() {
                        let (pairs, _) = zi.as_chunks_mut::<2>();
                        let e0 = i * 4 * es + t0;
                        horizontal_at(&m[e0..], es, &mut pairs[..tw], tw);
                    }
                    let (z0, z1, z2, z3) =
                        (&z[..n2], &z[n2..2 * n2], &z[2 * n2..3 * n2], &z[3 * n2..]);
                    for x in 0..n2 {
                        top[x] = z0[x] + z1[x] + z2[x];
                        bottom[x] = z1[x] - z2[x] - z3[x];
                    }
                    let y = 2 * (b.ti0 + ti);
                    dst[y * wo..(y + 1) * wo].copy_from_slice(&top[..wo]);
                    if y + 1 < ho {
                        dst[(y + 1) * wo..(y + 2) * wo].copy_from_slice(&bottom[..wo]);
                    }
                }
            }
        }
    }

    /// The blocks of `count` samples: whole samples grouped up to
    /// [`GROUP_TILES`] tiles, or one sample's tile rows in pieces of about
    /// that many tiles when a sample alone has more.
    fn blocks(&self, count: usize) -> Vec<Block> {
        let (th, tw) = (self.th(), self.tw());
        let per = th * tw;
        let mut v = Vec::new();
        if per >= GROUP_TILES {
            let rows = (GROUP_TILES / tw).max(1);
            for s in 0..count {
                for ti0 in (0..th).step_by(rows) {
                    v.push(Block {
                        s0: s,
                        n: 1,
                        ti0,
                        ti1: (ti0 + rows).min(th),
                    });
                }
            }
        } else {
            let g = GROUP_TILES.div_ceil(per.max(1)).max(1);
            for s0 in (0..count).step_by(g) {
                v.push(Block {
                    s0,
                    n: g.min(count - s0),
                    ti0: 0,
                    ti1: th,
                });
            }
        }
        v
    }

    /// Work space of the transforms (f32 elements).
    fn work_len(&self) -> usize {
        let (ph, pw) = self.plane_dims();
        (ph * pw + 4 * pw).max(6 * 2 * self.tw())
    }

    /// The most tiles of any block (sizes the V and M buffers).
    fn max_block_tiles(&self, count: usize) -> usize {
        let tw = self.tw();
        self.blocks(count)
            .iter()
            .map(|b| b.tiles(tw))
            .max()
            .unwrap_or(0)
    }

    /// The 16 products `dst[e] (= or +=) lhs[e] · rhs[e]` of one block.
    fn products(
        dst: &mut [f32],
        lhs: &[f32],
        rhs: &[f32],
        (m, n, k): (usize, usize, usize),
        rhs_t: bool,
        accumulate: bool,
    ) {
        for e in 0..16 {
            let l = MatRef::from_row_major_slice(&lhs[e * m * k..(e + 1) * m * k], m, k);
            let r = if rhs_t {
                MatRef::from_row_major_slice(&rhs[e * k * n..(e + 1) * k * n], n, k).transpose()
            } else {
                MatRef::from_row_major_slice(&rhs[e * k * n..(e + 1) * k * n], k, n)
            };
            let d = MatMut::from_row_major_slice_mut(&mut dst[e * m * n..(e + 1) * m * n], m, n);
            gemm_views(d, l, r, accumulate);
        }
    }

    /// Runs `f(block, V, M, work)` over the blocks of `count` samples, with
    /// the scratch buffers grown once and cut to each block's size.
    fn for_blocks(
        &self,
        count: usize,
        bufs: (&mut Vec<f32>, &mut Vec<f32>, &mut Vec<f32>),
        mut f: impl FnMut(Block, &mut [f32], &mut [f32], &mut [f32]),
    ) {
        let (vb, mb, wb) = bufs;
        let (lv, lm, lw) = self.scratch_lens(count);
        grow(vb, lv);
        grow(mb, lm);
        grow(wb, lw);
        let tw = self.tw();
        for b in self.blocks(count) {
            let t = b.tiles(tw);
            f(
                b,
                &mut vb[..16 * self.ci * t],
                &mut mb[..16 * self.co * t],
                &mut wb[..lw],
            );
        }
    }

    /// Forward of `count` samples: `out` [count, Co, Ho, Wo] from `x`
    /// [count, Ci, H, W] and the transformed weights `u` ([`Self::weights`]).
    pub fn forward(
        &self,
        u: &[f32],
        x: &[f32],
        count: usize,
        out: &mut [f32],
        bufs: (&mut Vec<f32>, &mut Vec<f32>, &mut Vec<f32>),
    ) {
        let tw = self.tw();
        self.for_blocks(count, bufs, |b, v, m, work| {
            self.input_transform(x, b, v, work);
            Self::products(m, u, v, (self.co, b.tiles(tw), self.ci), false, false);
            self.output_transform(m, b, out, work);
        });
    }

    /// Accumulates dU [16][Co][Ci] of `count` samples (`x` [count, Ci, H, W],
    /// `dy` [count, Co, Ho, Wo]) into `du`.
    pub fn weight_grad(
        &self,
        x: &[f32],
        dy: &[f32],
        count: usize,
        du: &mut [f32],
        bufs: (&mut Vec<f32>, &mut Vec<f32>, &mut Vec<f32>),
    ) {
        let tw = self.tw();
        self.for_blocks(count, bufs, |b, v, m, work| {
            self.input_transform(x, b, v, work);
            self.grad_transform(dy, b, m, work);
            Self::products(du, m, v, (self.co, self.ci, b.tiles(tw)), true, true);
        });
    }
}

/// A piece of the work: samples `s0 .. s0 + n`, tile rows `ti0 .. ti1`.
#[derive(Clone, Copy, Debug)]
struct Block {
    s0: usize,
    n: usize,
    ti0: usize,
    ti1: usize,
}

impl Block {
    fn tiles(&self, tw: usize) -> usize {
        self.n * (self.ti1 - self.ti0) * tw
    }
}

/// The horizontal Bᵀ over one row of tiles: tile `t` has columns
/// `lo[t] ++ hi[t]` = (d0, d1, d2, d3); writes (d0 − d2, d1 + d2, d2 − d1,
/// d1 − d3) to `v[j·es + t]` for j = 0..4.
fn horizontal_bt(lo: &[[f32; 2]], hi: &[[f32; 2]], v: &mut [f32], es: usize, tw: usize) {
    let (o0, rest) = v.split_at_mut(es);
    let (o1, rest) = rest.split_at_mut(es);
    let (o2, o3) = rest.split_at_mut(es);
    let (o0, o1, o2, o3) = (&mut o0[..tw], &mut o1[..tw], &mut o2[..tw], &mut o3[..tw]);
    for t in 0..tw {
        let (d0, d1, d2, d3) = (lo[t][0], lo[t][1], hi[t][0], hi[t][1]);
        o0[t] = d0 - d2;
        o1[t] = d1 + d2;
        o2[t] = d2 - d1;
        o3[t] = d1 - d3;
    }
}

/// The horizontal A over one row of tiles: tile `t` has the two columns
/// `y[t]`; writes (y0, y0 + y1, y0 − y1, −y1) to `m[j·es + t]`.
fn horizontal_a(y: &[[f32; 2]], m: &mut [f32], es: usize, tw: usize) {
    let (o0, rest) = m.split_at_mut(es);
    let (o1, rest) = rest.split_at_mut(es);
    let (o2, o3) = rest.split_at_mut(es);
    let (o0, o1, o2, o3) = (&mut o0[..tw], &mut o1[..tw], &mut o2[..tw], &mut o3[..tw]);
    for t in 0..tw {
        let [a0, a1] = y[t];
        o0[t] = a0;
        o1[t] = a0 + a1;
        o2[t] = a0 - a1;
        o3[t] = -a1;
    }
}

/// The horizontal Aᵀ over one row of tiles: reads m0..m3 at `m[j·es + t]`
/// and writes (m0 + m1 + m2, m1 − m2 − m3) to `z[t]`.
fn horizontal_at(m: &[f32], es: usize, z: &mut [[f32; 2]], tw: usize) {
    let (m0, m1, m2, m3) = (
        &m[..tw],
        &m[es..es + tw],
        &m[2 * es..2 * es + tw],
        &m[3 * es..3 * es + tw],
    );
    let z = &mut z[..tw];
    for t in 0..tw {
        z[t] = [m0[t] + m1[t] + m2[t], m1[t] - m2[t] - m3[t]];
    }
}

fn grow(v: &mut Vec<f32>, n: usize) {
    if v.len() < n {
        v.resize(n, 0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Direct correlation with zero padding, in f64.
    fn direct(wg: &Winograd, w: &[f32], x: &[f32], n: usize) -> Vec<f64> {
        let (ci, co, h, wd, p) = (wg.ci, wg.co, wg.h, wg.w, wg.p as isize);
        let (ho, wo) = (wg.ho(), wg.wo());
        let mut y = vec![0.0f64; n * co * ho * wo];
        for s in 0..n {
            for o in 0..co {
                for oy in 0..ho {
                    for ox in 0..wo {
                        let mut acc = 0.0f64;
                        for c in 0..ci {
                            for ky in 0..3 {
                                for kx in 0..3 {
                                    let iy = oy as isize + ky as isize - p;
                                    let ix = ox as isize + kx as isize - p;
                                    if iy < 0 || ix < 0 || iy >= h as isize || ix >= wd as isize {
                                        continue;
                                    }
                                    acc += w[((o * ci + c) * 3 + ky) * 3 + kx] as f64
                                        * x[((s * ci + c) * h + iy as usize) * wd + ix as usize]
                                            as f64;
                                }
                            }
                        }
                        y[((s * co + o) * ho + oy) * wo + ox] = acc;
                    }
                }
            }
        }
        y
    }

    fn values(n: usize, seed: usize) -> Vec<f32> {
        (0..n)
            .map(|i| (((i * 7919 + seed * 104_729) % 2003) as f32) / 1001.5 - 1.0)
            .collect()
    }

    fn bufs() -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        (Vec::new(), Vec::new(), Vec::new())
    }

    #[test]
    fn forward_matches_direct_sum_on_odd_and_even_shapes() {
        // (ci, co, h, w, p, samples): odd outputs, padding 0/1/2, a 1-pixel
        // output, and sample groups that span several GEMM groups.
        for &(ci, co, h, w, p, n) in &[
            (3, 5, 7, 6, 1, 2),
            (4, 2, 5, 9, 0, 3),
            (2, 3, 3, 3, 0, 1),
            (6, 4, 4, 5, 2, 2),
            (8, 8, 64, 64, 1, 2),
            // 35 x 33 tiles: a sample is cut into blocks of tile rows.
            (2, 3, 70, 66, 1, 2),
        ] {
            let wg = Winograd { ci, co, h, w, p };
            let wt = values(co * ci * 9, 1);
            let x = values(n * ci * h * w, 2);
            let mut out = vec![f32::NAN; n * co * wg.ho() * wg.wo()];
            let (mut a, mut b, mut c) = bufs();
            wg.forward(&wg.weights(&wt), &x, n, &mut out, (&mut a, &mut b, &mut c));
            let want = direct(&wg, &wt, &x, n);
            let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (i, (g, r)) in out.iter().zip(&want).enumerate() {
                assert!(
                    (*g as f64 - r).abs() <= 1e-5 * scale.max(1.0),
                    "ci{ci} co{co} {h}x{w} p{p}: element {i}: {g} against {r}"
                );
            }
        }
    }

    #[test]
    fn weight_gradient_matches_direct_sum() {
        // dL/dw[o,c,ky,kx] = Σ dy[o,y,x] · x[c, y+ky−p, x+kx−p].
        for &(ci, co, h, w, p, n) in &[
            (3, 2, 7, 6, 1, 2),
            (2, 3, 5, 5, 0, 3),
            (4, 4, 4, 3, 2, 1),
            (2, 2, 70, 66, 1, 2),
        ] {
            let wg = Winograd { ci, co, h, w, p };
            let (ho, wo) = (wg.ho(), wg.wo());
            let x = values(n * ci * h * w, 3);
            let dy = values(n * co * ho * wo, 4);
            let mut du = vec![0.0f32; 16 * co * ci];
            let (mut a, mut b, mut c) = bufs();
            wg.weight_grad(&x, &dy, n, &mut du, (&mut a, &mut b, &mut c));
            let dw = wg.weight_grad_out(&du);
            let pi = p as isize;
            for o in 0..co {
                for c in 0..ci {
                    for ky in 0..3 {
                        for kx in 0..3 {
                            let mut acc = 0.0f64;
                            for s in 0..n {
                                for y in 0..ho {
                                    for xx in 0..wo {
                                        let iy = y as isize + ky as isize - pi;
                                        let ix = xx as isize + kx as isize - pi;
                                        if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize
                                        {
                                            continue;
                                        }
                                        acc += dy[((s * co + o) * ho + y) * wo + xx] as f64
                                            * x[((s * ci + c) * h + iy as usize) * w + ix as usize]
                                                as f64;
                                    }
                                }
                            }
                            let got = dw[((o * ci + c) * 3 + ky) * 3 + kx] as f64;
                            assert!(
                                (got - acc).abs() <= 1e-4 * acc.abs().max(1.0),
                                "ci{ci} co{co} {h}x{w} p{p}: dw[{o},{c},{ky},{kx}] {got} against {acc}"
                            );
                        }
                    }
                }
            }
        }
    }
}
