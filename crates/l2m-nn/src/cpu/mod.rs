//! The CPU backend: the reference implementation of every op. Matrix products
//! go through faer ([`gemm::gemm`]); convolutions are lowered to GEMMs by
//! im2col, implicit GEMM (shifted views of the padded input) or, on wide
//! 3×3 stride-1 layers, Winograd F(2×2, 3×3) ([`ConvAlgo`] says which), with
//! a direct path for 1×1 stride-1 convolutions; the lowering buffers are
//! scratch memory kept in the backend and reused across calls and steps.

pub mod alloc;
pub mod gemm;
mod implicit;
mod phased;
mod winograd;

use std::sync::Mutex;

use rayon::prelude::*;

use crate::backend::{
    AdamItem, AdamStep, Backend, BnBatchStats, CeOptions, ConvGrads, ConvParams, Device,
    PoolIndices, PoolParams,
};
use crate::error::{NnError, Result};
use crate::math::exp_nonpositive;
use crate::tensor::{Labels, Tensor, check_same};
use gemm::{Op, Out, gemm};
use implicit::Implicit;
use phased::Phased;
use winograd::Winograd;

/// Convolutions with fewer multiply-adds per sample than this always split
/// the batch across threads (small GEMMs parallelise poorly); larger ones
/// split it when every worker gets an equal share of samples (no
/// synchronisation inside the GEMMs, and the lowering copies run in
/// parallel too), and otherwise run one sample at a time with
/// multi-threaded GEMMs.
pub const SAMPLE_PARALLEL_MAX_MACS: usize = 1 << 25;

/// How the CPU backend lowers a convolution to GEMM.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ConvAlgo {
    /// Winograd F(2×2, 3×3) for 3×3 stride-1 convolutions with at least 128
    /// input and output channels and at least 16 × 16 outputs, or at least 64
    /// channels and 64 × 64 outputs; implicit GEMM for the other stride-1
    /// convolutions with k > 1, at least 8 input channels and outputs at
    /// least 8 wide, unless they have at most 16 input channels and at least
    /// twice as many outputs; stride-2 convolutions with k ≥ 5 as stride-1
    /// implicit GEMM over the input's 2 × 2 phases (`phased`) when that form
    /// qualifies for implicit GEMM; im2col otherwise.
    #[default]
    Auto,
    /// Always im2col (+ a direct GEMM for 1×1 stride-1).
    Im2col,
    /// Implicit GEMM for every stride-1 convolution with k > 1 (im2col otherwise).
    Implicit,
    /// Winograd F(2×2, 3×3) for every 3×3 stride-1 convolution with padding
    /// at most 2; the `Auto` rules otherwise.
    Winograd,
    /// The `Auto` rules without Winograd (implicit GEMM, the phase split of
    /// stride-2 convolutions, or im2col), kept to compare against.
    GemmOnly,
}

/// The CPU backend. Holds reusable scratch buffers for im2col.
#[derive(Debug)]
pub struct CpuBackend {
    /// One scratch set per concurrently running sample range.
    scratch: Mutex<Vec<Scratch>>,
    algo: ConvAlgo,
    /// Whether small convolutions of a batch run one sample range per rayon
    /// worker (with sequential GEMMs).
    sample_parallel: bool,
}

#[derive(Debug, Default)]
struct Scratch {
    col: Vec<f32>,
    dcol: Vec<f32>,
    wide: Vec<f32>,
}

impl Default for CpuBackend {
    fn default() -> Self {
        Self::new()
    }
}

impl CpuBackend {
    fn conv_run<'a>(&self, g: ConvGeom, x: &'a Tensor, w: &'a Tensor) -> ConvRun<'a> {
        let wino = self.winograd(&g);
        let im = if wino.is_some() {
            None
        } else {
            self.implicit(&g)
        };
        let wt = match (&wino, &im) {
            (Some(wg), _) => wg.weights(w.data()),
            (None, Some(im)) => im.tap_weights(w.data()),
            (None, None) => Vec::new(),
        };
        ConvRun {
            g,
            im,
            wino,
            wt,
            x: x.data(),
            w: w.data(),
        }
    }
    /// A backend with empty scratch buffers (they grow on first use).
    /// The first call also keeps freed memory in the process
    /// ([`alloc::retain_freed_memory`]), so repeated training steps reuse
    /// their buffers instead of page-faulting them in again.
    pub fn new() -> Self {
        alloc::retain_freed_memory();
        Self {
            scratch: Mutex::new(Vec::new()),
            algo: ConvAlgo::Auto,
            sample_parallel: true,
        }
    }
    /// A backend that lowers convolutions with `algo`.
    pub fn with_conv_algo(algo: ConvAlgo) -> Self {
        Self {
            algo,
            ..Self::new()
        }
    }
    /// Chooses how batched convolutions use the threads: `true` (default)
    /// splits the batch across rayon workers with sequential GEMMs (see
    /// [`SAMPLE_PARALLEL_MAX_MACS`] for when); `false` always runs one
    /// sample at a time with multi-threaded GEMMs.
    pub fn with_sample_parallel(mut self, on: bool) -> Self {
        self.sample_parallel = on;
        self
    }
    /// Current scratch capacity in f32 elements (for tests and diagnostics).
    pub fn scratch_len(&self) -> usize {
        let s = self.scratch.lock().unwrap_or_else(|e| e.into_inner());
        s.iter()
            .map(|s| s.col.len() + s.dcol.len() + s.wide.len())
            .sum()
    }
    fn take_scratch(&self) -> Scratch {
        self.scratch
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .pop()
            .unwrap_or_default()
    }
    fn put_scratch(&self, s: Scratch) {
        self.scratch
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(s);
    }
    /// Splits `n` samples into contiguous ranges, one per worker thread.
    fn sample_chunks(&self, g: &ConvGeom) -> usize {
        let n = g.n.max(1);
        let t = crate::pool_threads().max(1);
        let macs = g.co * g.ho * g.wo * g.kk();
        // Large convolutions split the batch only when every worker gets the
        // same number of samples (or many), else they run threaded GEMMs.
        let balanced = n.is_multiple_of(t) || n >= 4 * t;
        if !self.sample_parallel || t == 1 || (macs >= SAMPLE_PARALLEL_MAX_MACS && !balanced) {
            return n;
        }
        n.div_ceil(t.min(n))
    }
    fn winograd(&self, g: &ConvGeom) -> Option<Winograd> {
        let fits = g.s == 1 && g.k == 3 && g.p <= 2;
        // The transforms cost per channel and tile, the products per channel
        // pair: Winograd pays with many channels on both sides and enough
        // tiles for wide GEMMs (`conv_layers` bench, docs/benchmarks.md).
        let (cmin, hw) = (g.ci.min(g.co), g.ho * g.wo);
        // 128 channels from 16 × 16 outputs up, 64 from 64 × 64 (the w = 1
        // layers where it measured faster; none of the w = 0.25 models' layers).
        let pays = (cmin >= 128 && hw >= 256) || (cmin >= 64 && hw >= 4096);
        let take = match self.algo {
            ConvAlgo::Auto => fits && pays,
            ConvAlgo::Winograd => fits,
            ConvAlgo::Im2col | ConvAlgo::Implicit | ConvAlgo::GemmOnly => false,
        };
        take.then_some(Winograd {
            ci: g.ci,
            co: g.co,
            h: g.h,
            w: g.w,
            p: g.p,
        })
    }
    /// The phase split of a stride-2 convolution with k ≥ 5 (`phased`), when
    /// its stride-1 form runs on implicit GEMM.
    fn phased(&self, g: &ConvGeom) -> Option<Phased> {
        let on = matches!(
            self.algo,
            ConvAlgo::Auto | ConvAlgo::Winograd | ConvAlgo::GemmOnly
        );
        if !on || g.s != 2 || g.k < 5 {
            return None;
        }
        let ph = Phased::new(g)?;
        self.implicit(&ph.stride1()).map(|_| ph)
    }
    fn implicit(&self, g: &ConvGeom) -> Option<Implicit> {
        let fits = g.s == 1 && g.k > 1;
        // Implicit GEMM runs k² products of depth Ci, each reading and
        // writing the whole output; im2col one product of depth Ci·k² after
        // copying the input k² times. With few input channels and at least
        // twice as many outputs, the output traffic costs more than the
        // copies: the input gradients of the small members' wide layers
        // (Ci 8 -> Co 24, 30 and 120, as convolutions) take 6.6, 8.3 and
        // 16.8 ms on implicit GEMM against 4.7, 5.7 and 10.0 ms on im2col,
        // while Ci 8 -> Co 12 is faster on implicit GEMM (`conv_layers --
        // --members`, `docs/benchmarks.md`). The w = 1 stem's phase form
        // (Ci 12 -> Co 64) is one of these, so that stem stays on im2col at
        // stride 2.
        let pays = g.ci >= 8 && g.wo >= 8 && !(g.ci <= 16 && g.co >= 2 * g.ci);
        let take = match self.algo {
            ConvAlgo::Auto | ConvAlgo::Winograd | ConvAlgo::GemmOnly => fits && pays,
            ConvAlgo::Im2col => false,
            ConvAlgo::Implicit => fits,
        };
        take.then_some(Implicit {
            ci: g.ci,
            co: g.co,
            h: g.h,
            w: g.w,
            k: g.k,
            p: g.p,
        })
    }
}

/// Geometry of one convolution call.
#[derive(Clone, Copy, Debug)]
struct ConvGeom {
    n: usize,
    ci: usize,
    h: usize,
    w: usize,
    co: usize,
    k: usize,
    ho: usize,
    wo: usize,
    s: usize,
    p: usize,
}

impl ConvGeom {
    fn new(x: &Tensor, w: &Tensor, p: ConvParams) -> Result<Self> {
        let [n, ci, h, wd] = x.dims4("conv2d input")?;
        let [co, ci2, kh, kw] = w.dims4("conv2d weight")?;
        if ci2 != ci || kh != kw {
            return Err(NnError::Shape {
                what: "conv2d weight [out, in, k, k] against input channels".into(),
                expected: vec![co, ci, kh, kh],
                got: w.shape().to_vec(),
            });
        }
        let ho = p.out_len(h, kh)?;
        let wo = p.out_len(wd, kw)?;
        Ok(Self {
            n,
            ci,
            h,
            w: wd,
            co,
            k: kh,
            ho,
            wo,
            s: p.stride,
            p: p.padding,
        })
    }
    fn direct(&self) -> bool {
        self.k == 1 && self.s == 1 && self.p == 0
    }
    fn kk(&self) -> usize {
        self.ci * self.k * self.k
    }
    /// Valid output range [lo, hi) along one axis for kernel offset `kof`.
    fn range(&self, kof: usize, len_in: usize, len_out: usize) -> (usize, usize) {
        // input index = o*s + kof - p must lie in [0, len_in)
        let lo = if self.p > kof {
            (self.p - kof).div_ceil(self.s)
        } else {
            0
        };
        let hi = if len_in + self.p > kof {
            ((len_in - 1 + self.p - kof) / self.s + 1).min(len_out)
        } else {
            0
        };
        (lo.min(hi), hi)
    }
}

fn im2col(g: &ConvGeom, x: &[f32], col: &mut [f32]) {
    let hw = g.ho * g.wo;
    let (k, s, p) = (g.k, g.s, g.p);
    for c in 0..g.ci {
        let plane = &x[c * g.h * g.w..(c + 1) * g.h * g.w];
        for ky in 0..k {
            let (ylo, yhi) = g.range(ky, g.h, g.ho);
            for kx in 0..k {
                let (xlo, xhi) = g.range(kx, g.w, g.wo);
                let row = (c * k + ky) * k + kx;
                let dst = &mut col[row * hw..(row + 1) * hw];
                for oy in 0..g.ho {
                    let d = &mut dst[oy * g.wo..(oy + 1) * g.wo];
                    if oy < ylo || oy >= yhi {
                        d.fill(0.0);
                        continue;
                    }
                    let iy = oy * s + ky - p;
                    let src = &plane[iy * g.w..(iy + 1) * g.w];
                    d[..xlo].fill(0.0);
                    d[xhi..].fill(0.0);
                    if s == 1 {
                        let ix0 = xlo + kx - p;
                        d[xlo..xhi].copy_from_slice(&src[ix0..ix0 + (xhi - xlo)]);
                    } else {
                        for ox in xlo..xhi {
                            d[ox] = src[ox * s + kx - p];
                        }
                    }
                }
            }
        }
    }
}

/// The kernel of the input gradient of a stride-1 convolution:
/// wf[ci, co, ky, kx] = w[co, ci, k−1−ky, k−1−kx].
fn flip_transpose(w: &Tensor, g: &ConvGeom) -> Tensor {
    let (co, ci, k) = (g.co, g.ci, g.k);
    let kk = k * k;
    let wd = w.data();
    let mut f = vec![0.0f32; wd.len()];
    for c in 0..ci {
        for o in 0..co {
            let dst = &mut f[(c * co + o) * kk..(c * co + o + 1) * kk];
            let src = &wd[(o * ci + c) * kk..(o * ci + c + 1) * kk];
            for (t, d) in dst.iter_mut().enumerate() {
                *d = src[kk - 1 - t];
            }
        }
    }
    Tensor::new(&[ci, co, k, k], f).expect("same element count")
}

fn col2im_add(g: &ConvGeom, col: &[f32], dx: &mut [f32]) {
    let hw = g.ho * g.wo;
    let (k, s, p) = (g.k, g.s, g.p);
    for c in 0..g.ci {
        let plane = &mut dx[c * g.h * g.w..(c + 1) * g.h * g.w];
        for ky in 0..k {
            let (ylo, yhi) = g.range(ky, g.h, g.ho);
            for kx in 0..k {
                let (xlo, xhi) = g.range(kx, g.w, g.wo);
                let row = (c * k + ky) * k + kx;
                let src = &col[row * hw..(row + 1) * hw];
                for oy in ylo..yhi {
                    let iy = oy * s + ky - p;
                    let d = &mut plane[iy * g.w..(iy + 1) * g.w];
                    let srow = &src[oy * g.wo..(oy + 1) * g.wo];
                    for ox in xlo..xhi {
                        d[ox * s + kx - p] += srow[ox];
                    }
                }
            }
        }
    }
}

/// The stride-1 form of a phase-split convolution (`phased`).
const STRIDE1_UNPADDED: ConvParams = ConvParams {
    stride: 1,
    padding: 0,
};

/// Element counts below which element-wise ops stay on the calling thread
/// (and the smallest piece a parallel op hands to one rayon task).
pub const PAR_MIN_LEN: usize = 1 << 14;

/// Whether an op over `len` elements is worth splitting across the pool.
fn par_worth(len: usize) -> bool {
    len >= 2 * PAR_MIN_LEN && crate::pool_threads() > 1
}

/// Runs `f(i, plane_i)` for each `plane`-long piece of `out`, in parallel when
/// `par`. Each piece is written by one task only, so results do not depend on
/// the split.
fn for_planes(out: &mut [f32], plane: usize, par: bool, f: impl Fn(usize, &mut [f32]) + Sync) {
    if plane == 0 {
        return;
    }
    if par {
        let min = (PAR_MIN_LEN / plane).max(1);
        out.par_chunks_mut(plane)
            .with_min_len(min)
            .enumerate()
            .for_each(|(i, d)| f(i, d));
    } else {
        out.chunks_mut(plane).enumerate().for_each(|(i, d)| f(i, d));
    }
}

/// `(0..n).map(f)`, on the pool when `par` (order preserved).
fn map_indices<T: Send>(n: usize, par: bool, f: impl Fn(usize) -> T + Sync + Send) -> Vec<T> {
    if par {
        (0..n).into_par_iter().map(f).collect()
    } else {
        (0..n).map(f).collect()
    }
}

/// Independent partial sums of the f64 reductions below, combined in a
/// fixed order: one running sum made every add wait for the previous one
/// (about 6 % of a small-preset training step in batch norm and bias
/// gradients); eight of them pipeline and vectorise. The result does not
/// depend on threads or timing.
const SUM_LANES: usize = 8;

/// Σ over the terms `f(a, b)` of the paired elements of `x` and `y` (equal
/// lengths) in f64, in [`SUM_LANES`] interleaved partial sums.
#[inline(always)]
fn lane_sum2(x: &[f32], y: &[f32], f: impl Fn(f32, f32) -> f64) -> f64 {
    let mut acc = [0.0f64; SUM_LANES];
    let (xc, yc) = (x.chunks_exact(SUM_LANES), y.chunks_exact(SUM_LANES));
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (xs, ys) in xc.zip(yc) {
        for l in 0..SUM_LANES {
            acc[l] += f(xs[l], ys[l]);
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (&a, &b) in xr.iter().zip(yr) {
        s += f(a, b);
    }
    s
}

/// Σ v in f64.
fn sum_f64(p: &[f32]) -> f64 {
    lane_sum2(p, p, |v, _| v as f64)
}

/// Σ (v − m)² in f64.
fn sum_sq_dev(p: &[f32], m: f64) -> f64 {
    lane_sum2(p, p, |v, _| {
        let d = v as f64 - m;
        d * d
    })
}

/// (Σ dy, Σ dy·(x − m)) in f64.
fn dy_sums(x: &[f32], dy: &[f32], m: f64) -> (f64, f64) {
    let dy = &dy[..x.len()];
    (
        sum_f64(dy),
        lane_sum2(x, dy, |xv, d| d as f64 * (xv as f64 - m)),
    )
}

/// y = x·scale[ch] + shift[ch] over the `hw`-long planes of an NCHW tensor with `c` channels.
fn affine_planes(
    x: &[f32],
    hw: usize,
    c: usize,
    scale: &[f32],
    shift: &[f32],
    par: bool,
    relu: bool,
) -> Vec<f32> {
    let mut y = vec![0.0f32; x.len()];
    for_planes(&mut y, hw, par, |pl, o| {
        let (sc, sh) = (scale[pl % c], shift[pl % c]);
        let src = &x[pl * hw..(pl + 1) * hw];
        if relu {
            // `relu` of the affine value, as the separate op computes it.
            for (o, &xv) in o.iter_mut().zip(src) {
                let v = xv * sc + sh;
                *o = if v > 0.0 { v } else { 0.0 };
            }
        } else {
            for (o, &xv) in o.iter_mut().zip(src) {
                *o = xv * sc + sh;
            }
        }
    });
    y
}

/// Train-mode batch norm (batch statistics), followed by ReLU in the same
/// pass when `relu`.
fn bn_train(
    x: &Tensor,
    gamma: &Tensor,
    beta: &Tensor,
    eps: f32,
    relu: bool,
) -> Result<(Tensor, BnBatchStats)> {
    let (n, c, hw) = per_channel(x, "batch_norm input")?;
    check_vec(gamma, c, "batch_norm weight")?;
    check_vec(beta, c, "batch_norm bias")?;
    let count = n * hw;
    if count == 0 {
        return Err(NnError::Invalid("batch_norm: empty batch".into()));
    }
    let xd = x.data();
    let par = par_worth(x.len());
    // Per channel: mean and biased variance in f64 (two passes), one task per channel.
    let mv = map_indices(c, par, |ch| {
        let planes = || (0..n).map(|b| &xd[(b * c + ch) * hw..(b * c + ch + 1) * hw]);
        let s: f64 = planes().map(sum_f64).sum();
        let m = s / count as f64;
        let ss: f64 = planes().map(|p| sum_sq_dev(p, m)).sum();
        (m, ss / count as f64)
    });
    let mut mean = Vec::with_capacity(c);
    let mut var = Vec::with_capacity(c);
    let mut invstd = Vec::with_capacity(c);
    let mut scale = Vec::with_capacity(c);
    let mut shift = Vec::with_capacity(c);
    for (ch, &(m, v)) in mv.iter().enumerate() {
        let is = 1.0 / (v + eps as f64).sqrt();
        let (ga, be) = (gamma.data()[ch] as f64, beta.data()[ch] as f64);
        scale.push((ga * is) as f32);
        shift.push((be - m * ga * is) as f32);
        mean.push(m as f32);
        var.push(v as f32);
        invstd.push(is as f32);
    }
    let y = affine_planes(xd, hw, c, &scale, &shift, par, relu);
    Ok((
        Tensor::new(x.shape(), y)?,
        BnBatchStats {
            mean: Tensor::new(&[c], mean)?,
            var: Tensor::new(&[c], var)?,
            invstd: Some(Tensor::new(&[c], invstd)?),
            eps,
            count,
        },
    ))
}

/// Eval-mode batch norm (running statistics), followed by ReLU in the same
/// pass when `relu`.
fn bn_eval(
    x: &Tensor,
    gamma: &Tensor,
    beta: &Tensor,
    mean: &Tensor,
    var: &Tensor,
    eps: f32,
    relu: bool,
) -> Result<Tensor> {
    let (_, c, hw) = per_channel(x, "batch_norm input")?;
    for (t, what) in [
        (gamma, "weight"),
        (beta, "bias"),
        (mean, "running_mean"),
        (var, "running_var"),
    ] {
        check_vec(t, c, &format!("batch_norm {what}"))?;
    }
    let (mut scale, mut shift) = (Vec::with_capacity(c), Vec::with_capacity(c));
    for ch in 0..c {
        let is = 1.0 / (var.data()[ch] as f64 + eps as f64).sqrt();
        let ga = gamma.data()[ch] as f64;
        scale.push((ga * is) as f32);
        shift.push((beta.data()[ch] as f64 - mean.data()[ch] as f64 * ga * is) as f32);
    }
    let y = affine_planes(x.data(), hw, c, &scale, &shift, par_worth(x.len()), relu);
    Tensor::new(x.shape(), y)
}

fn grow(v: &mut Vec<f32>, n: usize) {
    if v.len() < n {
        v.resize(n, 0.0);
    }
}

fn per_channel(x: &Tensor, what: &str) -> Result<(usize, usize, usize)> {
    let [n, c, h, w] = x.dims4(what)?;
    Ok((n, c, h * w))
}

fn check_vec(t: &Tensor, c: usize, what: &str) -> Result<()> {
    check_same(&[c], t.shape(), what)
}

/// Source index pairs and weights of align_corners bilinear ×2 along one axis.
fn upsample_taps(n: usize) -> Vec<(usize, usize, f32)> {
    let m = 2 * n;
    (0..m)
        .map(|i| {
            let u = if n == 1 {
                0.0
            } else {
                i as f64 * (n - 1) as f64 / (m - 1) as f64
            };
            let i0 = (u.floor() as usize).min(n - 1);
            let i1 = (i0 + 1).min(n - 1);
            (i0, i1, (u - i0 as f64) as f32)
        })
        .collect()
}

/// The horizontal pass of the bilinear upsampling,
/// `o[j] = (1 − wx_j)·src[x0_j] + wx_j·src[x1_j]`, grouped by source pair:
/// the output columns of one `(x0, x1)` are consecutive (x0 never
/// decreases), so each pair is read once and its columns written in a
/// run, with the weights and their complements made once per column. The
/// same products and sum per column as the per-column formula.
struct UpsampleRuns {
    /// `(x0, x1, first column, end column)` per source pair.
    runs: Vec<(usize, usize, usize, usize)>,
    /// `1 − wx` per output column.
    a: Vec<f32>,
    /// `wx` per output column.
    b: Vec<f32>,
}

impl UpsampleRuns {
    fn new(taps: &[(usize, usize, f32)]) -> Self {
        let mut runs: Vec<(usize, usize, usize, usize)> = Vec::new();
        for (j, &(x0, x1, _)) in taps.iter().enumerate() {
            match runs.last_mut() {
                Some(r) if r.0 == x0 && r.1 == x1 => r.3 = j + 1,
                _ => runs.push((x0, x1, j, j + 1)),
            }
        }
        Self {
            runs,
            a: taps.iter().map(|t| 1.0 - t.2).collect(),
            b: taps.iter().map(|t| t.2).collect(),
        }
    }

    fn apply(&self, src: &[f32], out: &mut [f32]) {
        for &(x0, x1, j0, j1) in &self.runs {
            let (p, q) = (src[x0], src[x1]);
            for ((o, &a), &b) in out[j0..j1]
                .iter_mut()
                .zip(&self.a[j0..j1])
                .zip(&self.b[j0..j1])
            {
                *o = a * p + b * q;
            }
        }
    }
}

/// For each input column x of an upsampling backward, the output columns
/// that add to it with their weights, in the order the per-pixel scatter
/// (`d[x0] += (1 − wx)·t; d[x1] += wx·t` for ox = 0, 1, …) adds them.
struct GatherPlan {
    /// Offsets into `list`, one more than columns.
    starts: Vec<usize>,
    /// (ox, weight) per column, in addition order.
    list: Vec<(usize, f32)>,
    /// Columns `lo..hi` each take exactly ox = 2x − 1, 2x, 2x + 1, 2x + 2 in
    /// that order (the interior of a 2x align-corners upsampling), with these
    /// weights (index x − lo): a fixed-shape loop the compiler vectorises.
    interior: (usize, usize),
    weights4: Vec<[f32; 4]>,
}

impl GatherPlan {
    fn new(tx: &[(usize, usize, f32)], w: usize) -> Self {
        let mut per: Vec<Vec<(usize, f32)>> = vec![Vec::new(); w];
        for (ox, &(x0, x1, wx)) in tx.iter().enumerate() {
            per[x0].push((ox, 1.0 - wx));
            per[x1].push((ox, wx));
        }
        let regular = |x: usize| {
            x >= 1
                && per[x].len() == 4
                && per[x]
                    .iter()
                    .enumerate()
                    .all(|(k, &(ox, _))| ox == 2 * x - 1 + k)
        };
        let lo = (0..w).find(|&x| regular(x)).unwrap_or(w);
        let hi = (lo..w).find(|&x| !regular(x)).unwrap_or(w);
        let weights4 = (lo..hi)
            .map(|x| [per[x][0].1, per[x][1].1, per[x][2].1, per[x][3].1])
            .collect();
        let mut starts = Vec::with_capacity(w + 1);
        let mut list = Vec::with_capacity(2 * tx.len());
        for p in per {
            starts.push(list.len());
            list.extend(p);
        }
        starts.push(list.len());
        Self {
            starts,
            list,
            interior: (lo, hi),
            weights4,
        }
    }

    /// `d[x] += Σ weight · t[ox]` for every column, in the scatter's order.
    fn apply(&self, t: &[f32], d: &mut [f32]) {
        let (lo, hi) = self.interior;
        let generic = |x: usize, acc: &mut f32| {
            let mut a = *acc;
            for &(ox, cf) in &self.list[self.starts[x]..self.starts[x + 1]] {
                a += cf * t[ox];
            }
            *acc = a;
        };
        let (head, rest) = d.split_at_mut(lo);
        let (mid, tail) = rest.split_at_mut(hi - lo);
        head.iter_mut().enumerate().for_each(|(x, a)| generic(x, a));
        if hi > lo {
            // Pairs (t[2x − 1], t[2x]) for x = lo..=hi: column x reads pair
            // x − lo and the next one.
            let (pairs, _) = t[2 * lo - 1..2 * hi + 1].as_chunks::<2>();
            for (((acc, cw), p), q) in mid
                .iter_mut()
                .zip(&self.weights4)
                .zip(pairs)
                .zip(&pairs[1..])
            {
                let mut a = *acc;
                a += cw[0] * p[0];
                a += cw[1] * p[1];
                a += cw[2] * q[0];
                a += cw[3] * q[1];
                *acc = a;
            }
        }
        tail.iter_mut()
            .enumerate()
            .for_each(|(i, a)| generic(hi + i, a));
    }
}

/// Per-sample convolution kernels, run on a contiguous range of samples
/// with one scratch set (sequentially, or one range per rayon worker).
struct ConvRun<'a> {
    g: ConvGeom,
    im: Option<Implicit>,
    wino: Option<Winograd>,
    /// Tap-major weights for the implicit path, transformed ones for Winograd.
    wt: Vec<f32>,
    x: &'a [f32],
    w: &'a [f32],
}

impl ConvRun<'_> {
    fn forward(&self, first: usize, out: &mut [f32], bias: Option<&[f32]>, sc: &mut Scratch) {
        let g = &self.g;
        let (kk, hw, xplane) = (g.kk(), g.ho * g.wo, g.ci * g.h * g.w);
        if let Some(wg) = &self.wino {
            let count = out.len() / (g.co * hw).max(1);
            let x = &self.x[first * xplane..(first + count) * xplane];
            let bufs = (&mut sc.col, &mut sc.wide, &mut sc.dcol);
            wg.forward(&self.wt, x, count, out, bufs);
            if let Some(b) = bias {
                for ob in out.chunks_mut(g.co * hw) {
                    for (c, &bv) in b.iter().enumerate() {
                        ob[c * hw..(c + 1) * hw].iter_mut().for_each(|v| *v += bv);
                    }
                }
            }
            return;
        }
        for (i, ob) in out.chunks_mut(g.co * hw).enumerate() {
            let bi = first + i;
            let xb = &self.x[bi * xplane..(bi + 1) * xplane];
            if let Some(im) = &self.im {
                grow(&mut sc.col, im.padded_len());
                grow(&mut sc.wide, im.wide_len());
                let xp = &mut sc.col[..im.padded_len()];
                im.pad(xb, xp);
                let yw = &mut sc.wide[..im.wide_len()];
                im.forward(&self.wt, xp, yw);
                im.narrow(yw, ob);
            } else if g.direct() {
                gemm([g.co, hw, kk], (self.w, Op::N), (xb, Op::N), ob, Out::Set);
            } else {
                grow(&mut sc.col, kk * hw);
                let col = &mut sc.col[..kk * hw];
                im2col(g, xb, col);
                gemm([g.co, hw, kk], (self.w, Op::N), (col, Op::N), ob, Out::Set);
            }
            if let Some(b) = bias {
                for (c, &bv) in b.iter().enumerate() {
                    ob[c * hw..(c + 1) * hw].iter_mut().for_each(|v| *v += bv);
                }
            }
        }
    }

    /// Accumulates dW (tap-major for the implicit path) into `dw` and writes dx.
    fn backward(
        &self,
        first: usize,
        count: usize,
        dy: &[f32],
        dx: Option<&mut [f32]>,
        dw: &mut [f32],
        sc: &mut Scratch,
    ) {
        let g = &self.g;
        let (kk, hw, xplane) = (g.kk(), g.ho * g.wo, g.ci * g.h * g.w);
        if let Some(wg) = &self.wino {
            // The input gradient of a 3×3 stride-1 convolution is always taken
            // as a forward convolution (`conv2d_backward`), never here.
            assert!(
                dx.is_none(),
                "Winograd backward computes the weight gradient only"
            );
            let x = &self.x[first * xplane..(first + count) * xplane];
            let dy = &dy[first * g.co * hw..(first + count) * g.co * hw];
            wg.weight_grad(x, dy, count, dw, (&mut sc.col, &mut sc.wide, &mut sc.dcol));
            return;
        }
        let mut dx = dx;
        for i in 0..count {
            let bi = first + i;
            let xb = &self.x[bi * xplane..(bi + 1) * xplane];
            let dyb = &dy[bi * g.co * hw..(bi + 1) * g.co * hw];
            let dxb = dx
                .as_deref_mut()
                .map(|d| &mut d[i * xplane..(i + 1) * xplane]);
            if let Some(im) = &self.im {
                grow(&mut sc.col, im.padded_len());
                grow(&mut sc.wide, im.wide_len());
                let xp = &mut sc.col[..im.padded_len()];
                im.pad(xb, xp);
                let dyw = &mut sc.wide[..im.wide_len()];
                im.widen(dyb, dyw);
                im.weight_grad(dyw, xp, dw);
                if let Some(dxb) = dxb {
                    grow(&mut sc.dcol, im.padded_len());
                    let dxp = &mut sc.dcol[..im.padded_len()];
                    im.input_grad(&self.wt, dyw, dxp);
                    im.unpad_add(dxp, dxb);
                }
            } else if g.direct() {
                gemm([g.co, kk, hw], (dyb, Op::N), (xb, Op::T), dw, Out::Add);
                if let Some(dxb) = dxb {
                    gemm([kk, hw, g.co], (self.w, Op::T), (dyb, Op::N), dxb, Out::Set);
                }
            } else {
                grow(&mut sc.col, kk * hw);
                let col = &mut sc.col[..kk * hw];
                im2col(g, xb, col);
                gemm([g.co, kk, hw], (dyb, Op::N), (col, Op::T), dw, Out::Add);
                if let Some(dxb) = dxb {
                    grow(&mut sc.dcol, kk * hw);
                    let dcol = &mut sc.dcol[..kk * hw];
                    gemm(
                        [kk, hw, g.co],
                        (self.w, Op::T),
                        (dyb, Op::N),
                        dcol,
                        Out::Set,
                    );
                    col2im_add(g, dcol, dxb);
                }
            }
        }
    }
}

impl Backend for CpuBackend {
    fn device(&self) -> Device {
        Device::Cpu
    }

    fn conv2d(&self, x: &Tensor, w: &Tensor, b: Option<&Tensor>, p: ConvParams) -> Result<Tensor> {
        let g = ConvGeom::new(x, w, p)?;
        if let Some(b) = b {
            check_vec(b, g.co, "conv2d bias")?;
        }
        if let Some(ph) = self.phased(&g) {
            return self.conv2d(&ph.input(x), &ph.weight(w), b, STRIDE1_UNPADDED);
        }
        let run = self.conv_run(g, x, w);
        let per_sample = g.co * g.ho * g.wo;
        let mut out = vec![0.0f32; g.n * per_sample];
        let bias = b.map(|b| b.data());
        let chunk = self.sample_chunks(&g);
        if chunk >= g.n || per_sample == 0 {
            let mut sc = self.take_scratch();
            run.forward(0, &mut out, bias, &mut sc);
            self.put_scratch(sc);
        } else {
            out.par_chunks_mut(chunk * per_sample)
                .enumerate()
                .for_each(|(ci, oc)| {
                    let mut sc = self.take_scratch();
                    gemm::sequential(|| run.forward(ci * chunk, oc, bias, &mut sc));
                    self.put_scratch(sc);
                });
        }
        Tensor::new(&[g.n, g.co, g.ho, g.wo], out)
    }

    fn conv2d_backward(
        &self,
        x: &Tensor,
        w: &Tensor,
        dy: &Tensor,
        p: ConvParams,
        has_bias: bool,
        need_dx: bool,
    ) -> Result<ConvGrads> {
        let g = ConvGeom::new(x, w, p)?;
        check_same(&[g.n, g.co, g.ho, g.wo], dy.shape(), "conv2d backward dy")?;
        if let Some(ph) = self.phased(&g) {
            let (xq, wq) = (ph.input(x), ph.weight(w));
            let r = self.conv2d_backward(&xq, &wq, dy, STRIDE1_UNPADDED, has_bias, need_dx)?;
            return Ok(ConvGrads {
                dx: r.dx.map(|d| ph.input_grad(&d)),
                dw: ph.weight_grad(&r.dw),
                db: r.db,
            });
        }
        // Stride 1, k > 1: dx is the convolution of dy with the flipped,
        // transposed kernel (padding k − 1 − p), a GEMM of depth Co·k² rather
        // than the depth-Co products (+ col2im) of the transposed lowering.
        if need_dx && g.s == 1 && g.k > 1 && g.p < g.k {
            let dx = self.conv2d(
                dy,
                &flip_transpose(w, &g),
                None,
                ConvParams {
                    stride: 1,
                    padding: g.k - 1 - g.p,
                },
            )?;
            check_same(x.shape(), dx.shape(), "conv2d backward dx")?;
            let r = self.conv2d_backward(x, w, dy, p, has_bias, false)?;
            return Ok(ConvGrads { dx: Some(dx), ..r });
        }
        let hw = g.ho * g.wo;
        let run = self.conv_run(g, x, w);
        let xplane = g.ci * g.h * g.w;
        let mut dx = if need_dx {
            vec![0.0f32; x.len()]
        } else {
            Vec::new()
        };
        let chunk = self.sample_chunks(&g);
        let dw_len = if run.wino.is_some() {
            16 * g.co * g.ci
        } else {
            w.len()
        };
        let mut dw = if chunk >= g.n || xplane == 0 {
            let mut dw = vec![0.0f32; dw_len];
            let mut sc = self.take_scratch();
            run.backward(
                0,
                g.n,
                dy.data(),
                need_dx.then_some(&mut dx[..]),
                &mut dw,
                &mut sc,
            );
            self.put_scratch(sc);
            dw
        } else {
            let n_chunks = g.n.div_ceil(chunk);
            let dx_parts: Vec<Option<&mut [f32]>> = if need_dx {
                dx.chunks_mut(chunk * xplane).map(Some).collect()
            } else {
                (0..n_chunks).map(|_| None).collect()
            };
            let parts: Vec<Vec<f32>> = dx_parts
                .into_par_iter()
                .enumerate()
                .map(|(ci, dxc)| {
                    let first = ci * chunk;
                    let count = chunk.min(g.n - first);
                    let mut dw = vec![0.0f32; dw_len];
                    let mut sc = self.take_scratch();
                    gemm::sequential(|| {
                        run.backward(first, count, dy.data(), dxc, &mut dw, &mut sc)
                    });
                    self.put_scratch(sc);
                    dw
                })
                .collect();
            let mut it = parts.into_iter();
            let mut dw = it.next().unwrap_or_else(|| vec![0.0f32; dw_len]);
            for part in it {
                dw.iter_mut().zip(&part).for_each(|(a, b)| *a += *b);
            }
            dw
        };
        if let Some(im) = &run.im {
            dw = im.untap(&dw);
        } else if let Some(wg) = &run.wino {
            dw = wg.weight_grad_out(&dw);
        }
        let db = if has_bias {
            // One task per channel, its planes summed in batch order (as
            // before, when the channels were summed on the calling thread).
            let dyd = dy.data();
            let db = map_indices(g.co, par_worth(dyd.len()), |c| {
                let mut s = 0.0f64;
                for bi in 0..g.n {
                    s += sum_f64(&dyd[(bi * g.co + c) * hw..(bi * g.co + c + 1) * hw]);
                }
                s as f32
            });
            Some(Tensor::new(&[g.co], db)?)
        } else {
            None
        };
        Ok(ConvGrads {
            dx: if need_dx {
                Some(Tensor::new(x.shape(), dx)?)
            } else {
                None
            },
            dw: Tensor::new(w.shape(), dw)?,
            db,
        })
    }

    fn batch_norm_train(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        eps: f32,
    ) -> Result<(Tensor, BnBatchStats)> {
        bn_train(x, gamma, beta, eps, false)
    }

    fn batch_norm_relu_train(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        eps: f32,
    ) -> Result<(Tensor, BnBatchStats)> {
        bn_train(x, gamma, beta, eps, true)
    }

    fn batch_norm_train_backward(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        st: &BnBatchStats,
        dy: &Tensor,
    ) -> Result<(Tensor, Tensor, Tensor)> {
        let (n, c, hw) = per_channel(x, "batch_norm backward input")?;
        check_same(x.shape(), dy.shape(), "batch_norm backward dy")?;
        check_vec(gamma, c, "batch_norm weight")?;
        if st.mean.len() != c || st.var.len() != c {
            return Err(NnError::Shape {
                what: "batch_norm backward batch statistics".into(),
                expected: vec![c],
                got: vec![st.mean.len()],
            });
        }
        let recomputed;
        let invstd: &[f32] = match &st.invstd {
            Some(t) if t.len() == c => t.try_data()?,
            _ => {
                recomputed = st
                    .var
                    .try_data()?
                    .iter()
                    .map(|&v| (1.0 / (v as f64 + st.eps as f64).sqrt()) as f32)
                    .collect::<Vec<f32>>();
                &recomputed
            }
        };
        let mean = st.mean.try_data()?;
        let (xd, dyd) = (x.data(), dy.data());
        let par = par_worth(x.len());
        let cnt = (n * hw) as f64;
        // Per channel: Σdy and Σdy·x̂ in f64.
        let sums = map_indices(c, par, |ch| {
            let (m, is) = (mean[ch] as f64, invstd[ch] as f64);
            let (mut sdy, mut sdyx) = (0.0f64, 0.0f64);
            for b in 0..n {
                let r = (b * c + ch) * hw..(b * c + ch + 1) * hw;
                let (a, bb) = dy_sums(&xd[r.clone()], &dyd[r], m);
                sdy += a;
                sdyx += bb * is;
            }
            (sdy, sdyx)
        });
        let dg: Vec<f32> = sums.iter().map(|s| s.1 as f32).collect();
        let db: Vec<f32> = sums.iter().map(|s| s.0 as f32).collect();
        // dx = k·(dy − a − x̂·bq) per channel, with k = γ·invstd,
        // a = Σdy / count, bq = Σdy·x̂ / count, x̂ = (x − m)·invstd: the
        // coefficients in f64, then per element k·dy − k·a − (k·bq·invstd)·(x − m)
        // in f32 (as PyTorch's CPU kernel computes it), which vectorises four
        // wide where the f64 form ran two wide.
        let coef: Vec<[f32; 4]> = (0..c)
            .map(|ch| {
                let (m, is) = (mean[ch] as f64, invstd[ch] as f64);
                let k = gamma.data()[ch] as f64 * is;
                let (a, bq) = (sums[ch].0 / cnt, sums[ch].1 / cnt);
                [k as f32, (k * a) as f32, (k * bq * is) as f32, m as f32]
            })
            .collect();
        let mut dx = vec![0.0f32; x.len()];
        for_planes(&mut dx, hw, par, |pl, o| {
            let [k, ka, kb, m] = coef[pl % c];
            let r = pl * hw..(pl + 1) * hw;
            for ((o, &xv), &d) in o.iter_mut().zip(&xd[r.clone()]).zip(&dyd[r]) {
                *o = k * d - ka - kb * (xv - m);
            }
        });
        Ok((
            Tensor::new(x.shape(), dx)?,
            Tensor::new(&[c], dg)?,
            Tensor::new(&[c], db)?,
        ))
    }

    fn batch_norm_eval(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        mean: &Tensor,
        var: &Tensor,
        eps: f32,
    ) -> Result<Tensor> {
        bn_eval(x, gamma, beta, mean, var, eps, false)
    }

    fn batch_norm_relu_eval(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        mean: &Tensor,
        var: &Tensor,
        eps: f32,
    ) -> Result<Tensor> {
        bn_eval(x, gamma, beta, mean, var, eps, true)
    }

    fn batch_norm_eval_backward(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        mean: &Tensor,
        var: &Tensor,
        eps: f32,
        dy: &Tensor,
    ) -> Result<(Tensor, Tensor, Tensor)> {
        let (n, c, hw) = per_channel(x, "batch_norm backward input")?;
        check_same(x.shape(), dy.shape(), "batch_norm backward dy")?;
        for (t, what) in [
            (gamma, "weight"),
            (mean, "running_mean"),
            (var, "running_var"),
        ] {
            check_vec(t, c, &format!("batch_norm backward {what}"))?;
        }
        let (xd, dyd) = (x.data(), dy.data());
        let par = par_worth(x.len());
        let is: Vec<f64> = (0..c)
            .map(|ch| 1.0 / (var.data()[ch] as f64 + eps as f64).sqrt())
            .collect();
        let sums = map_indices(c, par, |ch| {
            let m = mean.data()[ch] as f64;
            let (mut sdy, mut sdyx) = (0.0f64, 0.0f64);
            for b in 0..n {
                let r = (b * c + ch) * hw..(b * c + ch + 1) * hw;
                let (a, bb) = dy_sums(&xd[r.clone()], &dyd[r], m);
                sdy += a;
                sdyx += bb * is[ch];
            }
            (sdy, sdyx)
        });
        let k: Vec<f32> = (0..c)
            .map(|ch| (gamma.data()[ch] as f64 * is[ch]) as f32)
            .collect();
        let mut dx = vec![0.0f32; x.len()];
        for_planes(&mut dx, hw, par, |pl, o| {
            let kc = k[pl % c];
            for (o, &d) in o.iter_mut().zip(&dyd[pl * hw..(pl + 1) * hw]) {
                *o = d * kc;
            }
        });
        Ok((
            Tensor::new(x.shape(), dx)?,
            Tensor::new(&[c], sums.iter().map(|s| s.1 as f32).collect())?,
            Tensor::new(&[c], sums.iter().map(|s| s.0 as f32).collect())?,
        ))
    }

    fn relu(&self, x: &Tensor) -> Tensor {
        let f = |&v: &f32| if v > 0.0 { v } else { 0.0 };
        let d: Vec<f32> = if par_worth(x.len()) {
            x.data()
                .par_iter()
                .with_min_len(PAR_MIN_LEN)
                .map(f)
                .collect()
        } else {
            x.data().iter().map(f).collect()
        };
        Tensor::new(x.shape(), d).expect("same length")
    }

    fn relu_backward(&self, x: &Tensor, dy: &Tensor) -> Result<Tensor> {
        check_same(x.shape(), dy.shape(), "relu backward dy")?;
        let f = |(&v, &g): (&f32, &f32)| if v > 0.0 { g } else { 0.0 };
        let d: Vec<f32> = if par_worth(x.len()) {
            x.data()
                .par_iter()
                .zip(dy.data())
                .with_min_len(PAR_MIN_LEN)
                .map(f)
                .collect()
        } else {
            x.data().iter().zip(dy.data()).map(f).collect()
        };
        Tensor::new(x.shape(), d)
    }

    fn max_pool2d(&self, x: &Tensor, p: PoolParams) -> Result<(Tensor, PoolIndices)> {
        let [n, c, h, w] = x.dims4("max_pool2d input")?;
        if p.kernel == 0 || p.stride == 0 || 2 * p.padding > p.kernel {
            return Err(NnError::Invalid(format!(
                "max_pool2d: kernel {} stride {} padding {} (need kernel, stride >= 1 and padding <= kernel/2)",
                p.kernel, p.stride, p.padding
            )));
        }
        let cp = ConvParams {
            stride: p.stride,
            padding: p.padding,
        };
        let (ho, wo) = (cp.out_len(h, p.kernel)?, cp.out_len(w, p.kernel)?);
        let mut y = vec![0.0f32; n * c * ho * wo];
        let mut idx = vec![0u32; y.len()];
        let plane_out = ho * wo;
        let pool_plane = |pl: usize, yp: &mut [f32], ip: &mut [u32]| {
            let src = &x.data()[pl * h * w..(pl + 1) * h * w];
            for oy in 0..ho {
                let y0 = (oy * p.stride) as isize - p.padding as isize;
                let ys = y0.max(0) as usize;
                let ye = ((y0 + p.kernel as isize) as usize).min(h);
                for ox in 0..wo {
                    let x0 = (ox * p.stride) as isize - p.padding as isize;
                    let xs = x0.max(0) as usize;
                    let xe = ((x0 + p.kernel as isize) as usize).min(w);
                    // PyTorch CPU: start at the first valid cell, take v > best or NaN.
                    let mut best = f32::NEG_INFINITY;
                    let mut bi = ys * w + xs;
                    for iy in ys..ye {
                        for ix in xs..xe {
                            let v = src[iy * w + ix];
                            if v > best || v.is_nan() {
                                best = v;
                                bi = iy * w + ix;
                            }
                        }
                    }
                    yp[oy * wo + ox] = best;
                    ip[oy * wo + ox] = bi as u32;
                }
            }
        };
        if plane_out > 0 {
            if par_worth(x.len()) {
                y.par_chunks_mut(plane_out)
                    .zip(idx.par_chunks_mut(plane_out))
                    .enumerate()
                    .for_each(|(pl, (yp, ip))| pool_plane(pl, yp, ip));
            } else {
                y.chunks_mut(plane_out)
                    .zip(idx.chunks_mut(plane_out))
                    .enumerate()
                    .for_each(|(pl, (yp, ip))| pool_plane(pl, yp, ip));
            }
        }
        Ok((Tensor::new(&[n, c, ho, wo], y)?, PoolIndices::Host(idx)))
    }

    fn max_pool2d_backward(
        &self,
        x_shape: &[usize],
        argmax: &PoolIndices,
        dy: &Tensor,
        _p: PoolParams,
    ) -> Result<Tensor> {
        let argmax = argmax.to_host()?;
        let argmax = &argmax[..];
        let (n, c, h, w) = match x_shape {
            [n, c, h, w] => (*n, *c, *h, *w),
            _ => {
                return Err(NnError::Invalid(format!(
                    "max_pool2d backward: input shape {x_shape:?} is not 4-d"
                )));
            }
        };
        if argmax.len() != dy.len() || dy.shape().first() != Some(&n) {
            return Err(NnError::Invalid(format!(
                "max_pool2d backward: arg-max has {} entries and dy shape {:?}, expected equal counts and batch {n}",
                argmax.len(),
                dy.shape()
            )));
        }
        let per = dy.len() / (n * c).max(1);
        if let Some(&bad) = argmax.iter().find(|&&i| i as usize >= h * w) {
            return Err(NnError::Invalid(format!(
                "max_pool2d backward: arg-max index {bad} outside the {h}x{w} input plane"
            )));
        }
        let mut dx = vec![0.0f32; n * c * h * w];
        let par = par_worth(dx.len());
        for_planes(&mut dx, h * w, par, |pl, d| {
            for o in pl * per..(pl + 1) * per {
                d[argmax[o] as usize] += dy.data()[o];
            }
        });
        Tensor::new(x_shape, dx)
    }

    fn upsample_bilinear2x(&self, x: &Tensor) -> Result<Tensor> {
        let [n, c, h, w] = x.dims4("upsample input")?;
        let (ty, tx) = (upsample_taps(h), upsample_taps(w));
        let (ho, wo) = (2 * h, 2 * w);
        let mut y = vec![0.0f32; n * c * ho * wo];
        let par = par_worth(y.len());
        let runs = UpsampleRuns::new(&tx);
        for_planes(&mut y, ho * wo, par, |pl, d| {
            let s = &x.data()[pl * h * w..(pl + 1) * h * w];
            // Separable: every input row interpolated along x once, then each
            // output row blends two of those rows. The same products and sums
            // as blending the two interpolated rows per output pixel, so the
            // result is bit for bit the direct formula's.
            let mut rows = vec![0.0f32; h * wo];
            for (r, src) in rows.chunks_exact_mut(wo).zip(s.chunks_exact(w)) {
                runs.apply(src, r);
            }
            for (drow, &(y0, y1, wy)) in d.chunks_exact_mut(wo).zip(&ty) {
                let (top, bot) = (&rows[y0 * wo..(y0 + 1) * wo], &rows[y1 * wo..(y1 + 1) * wo]);
                for ((o, &t), &b) in drow.iter_mut().zip(top).zip(bot) {
                    *o = (1.0 - wy) * t + wy * b;
                }
            }
        });
        Tensor::new(&[n, c, ho, wo], y)
    }

    fn upsample_bilinear2x_backward(&self, x_shape: &[usize], dy: &Tensor) -> Result<Tensor> {
        let (n, c, h, w) = match x_shape {
            [n, c, h, w] => (*n, *c, *h, *w),
            _ => {
                return Err(NnError::Invalid(format!(
                    "upsample backward: input shape {x_shape:?} is not 4-d"
                )));
            }
        };
        check_same(&[n, c, 2 * h, 2 * w], dy.shape(), "upsample backward dy")?;
        let (ty, tx) = (upsample_taps(h), upsample_taps(w));
        let (ho, wo) = (2 * h, 2 * w);
        let mut dx = vec![0.0f32; n * c * h * w];
        let plan = GatherPlan::new(&tx, w);
        for_planes(&mut dx, h * w, par_worth(dy.len()), |pl, d| {
            let g = &dy.data()[pl * ho * wo..(pl + 1) * ho * wo];
            let mut t = vec![0.0f32; wo];
            for (grow_, &(y0, y1, wy)) in g.chunks_exact(wo).zip(&ty) {
                if y0 == y1 {
                    // Both vertical taps on one row: keep the per-pixel order
                    // of the four additions.
                    let dr = &mut d[y0 * w..(y0 + 1) * w];
                    for (&v, &(x0, x1, wx)) in grow_.iter().zip(&tx) {
                        let (top, bot) = ((1.0 - wy) * v, wy * v);
                        dr[x0] += (1.0 - wx) * top;
                        dr[x1] += wx * top;
                        dr[x0] += (1.0 - wx) * bot;
                        dr[x1] += wx * bot;
                    }
                    continue;
                }
                // Distinct rows: each input cell gathers its additions in the
                // order the per-pixel loop made them (`plan`), so the sums
                // are bit for bit the same.
                for (row, f) in [(y0, 1.0 - wy), (y1, wy)] {
                    for (tv, &v) in t.iter_mut().zip(grow_) {
                        *tv = f * v;
                    }
                    plan.apply(&t, &mut d[row * w..(row + 1) * w]);
                }
            }
        });
        Tensor::new(x_shape, dx)
    }

    fn add(&self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        check_same(a.shape(), b.shape(), "add")?;
        let d: Vec<f32> = if par_worth(a.len()) {
            a.data()
                .par_iter()
                .zip(b.data())
                .with_min_len(PAR_MIN_LEN)
                .map(|(x, y)| x + y)
                .collect()
        } else {
            a.data().iter().zip(b.data()).map(|(x, y)| x + y).collect()
        };
        Tensor::new(a.shape(), d)
    }

    fn concat_channels(&self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        let [n, ca, h, w] = a.dims4("concat a")?;
        let [nb, cb, hb, wb] = b.dims4("concat b")?;
        if (n, h, w) != (nb, hb, wb) {
            return Err(NnError::Shape {
                what: "concat b (batch and spatial dims)".into(),
                expected: vec![n, cb, h, w],
                got: b.shape().to_vec(),
            });
        }
        let (pa, pb) = (ca * h * w, cb * h * w);
        let mut o = vec![0.0f32; a.len() + b.len()];
        let par = par_worth(o.len());
        for_planes(&mut o, pa + pb, par, |i, d| {
            d[..pa].copy_from_slice(&a.data()[i * pa..(i + 1) * pa]);
            d[pa..].copy_from_slice(&b.data()[i * pb..(i + 1) * pb]);
        });
        Tensor::new(&[n, ca + cb, h, w], o)
    }

    fn split_channels(&self, x: &Tensor, ca: usize) -> Result<(Tensor, Tensor)> {
        let [n, c, h, w] = x.dims4("split input")?;
        if ca > c {
            return Err(NnError::Invalid(format!(
                "split_channels: {ca} > {c} channels"
            )));
        }
        let (pa, pb) = (ca * h * w, (c - ca) * h * w);
        let (mut a, mut b) = (vec![0.0f32; n * pa], vec![0.0f32; n * pb]);
        let src = |i: usize| &x.data()[i * (pa + pb)..(i + 1) * (pa + pb)];
        // Each output is filled by its own pass (one of them may be empty).
        let par = par_worth(x.len());
        for_planes(&mut a, pa, par, |i, d| d.copy_from_slice(&src(i)[..pa]));
        for_planes(&mut b, pb, par, |i, d| d.copy_from_slice(&src(i)[pa..]));
        Ok((
            Tensor::new(&[n, ca, h, w], a)?,
            Tensor::new(&[n, c - ca, h, w], b)?,
        ))
    }

    fn cross_entropy(
        &self,
        logits: &Tensor,
        target: &Labels,
        opts: &CeOptions,
    ) -> Result<(Tensor, Tensor)> {
        let sh = logits.shape();
        if sh.len() < 2 {
            return Err(NnError::Invalid(format!(
                "cross_entropy: logits shape {sh:?} needs [N, C, ...]"
            )));
        }
        let (b, c) = (sh[0], sh[1]);
        let s: usize = sh[2..].iter().product();
        let mut tshape = vec![b];
        tshape.extend_from_slice(&sh[2..]);
        check_same(&tshape, target.shape(), "cross_entropy target")?;
        if let Some(wt) = &opts.class_weights
            && wt.len() != c
        {
            return Err(NnError::Shape {
                what: "cross_entropy class weights".into(),
                expected: vec![c],
                got: vec![wt.len()],
            });
        }
        let z = logits.data();
        let tg = target.data();
        for (i, &t) in tg.iter().enumerate() {
            if opts.ignore_index != Some(t) && (t < 0 || t as usize >= c) {
                return Err(NnError::Invalid(format!(
                    "cross_entropy: target {t} at position {i} outside 0..{c}"
                )));
            }
        }
        // Position weights (0 when ignored) and their sum, in batch and
        // position order, before the logits: the gradient is then scaled by
        // 1 / Σw in the same pass that writes it.
        let weight = |t: i64| -> f64 {
            if opts.ignore_index == Some(t) {
                0.0
            } else {
                opts.class_weights
                    .as_ref()
                    .map_or(1.0, |w| w[t as usize] as f64)
            }
        };
        let wsum: f64 = tg.iter().map(|&t| weight(t)).sum();
        if wsum == 0.0 {
            // Every position ignored or weighted 0: no loss, no gradient.
            return Ok((Tensor::scalar(0.0), Tensor::zeros(sh)));
        }
        let inv = 1.0 / wsum;
        let mut grad = vec![0.0f32; z.len()];
        // One task per batch item (its [C, S] block of logits and gradient);
        // partial sums are added in batch order, so the result does not depend
        // on the thread count. Planes are walked contiguously (a per-position
        // loop over classes would stride by a whole plane); exp in f32
        // ([`exp_nonpositive`], relative error below 2e-7 (1 + |x|), terms
        // below e^-87 flushed to 0) and the softmax sums in f32 (C terms of
        // at most 1, one of them 1: relative error below C · 6e-8), so that
        // the loop vectorises (14.1 -> 9.7 ms for [20, 27, 64, 64] on one
        // thread, with libm's expf and f64 sums before); the loss in f64.
        let item = |bi: usize, gb: &mut [f32]| -> f64 {
            let zb = &z[bi * c * s..(bi + 1) * c * s];
            let tb = &tg[bi * s..(bi + 1) * s];
            let mut mx = vec![f32::NEG_INFINITY; s];
            for plane in zb.chunks(s) {
                for (m, &v) in mx.iter_mut().zip(plane) {
                    *m = m.max(v);
                }
            }
            let mut se = vec![0.0f32; s];
            for (plane, gp) in zb.chunks(s).zip(gb.chunks_mut(s)) {
                for (((g, &v), &m), acc) in gp.iter_mut().zip(plane).zip(&mx).zip(se.iter_mut()) {
                    let e = exp_nonpositive(v - m);
                    *g = e;
                    *acc += e;
                }
            }
            // Per position: the loss term, then grad = w·(p − onehot) / Σw as
            // e · (w / (se · Σw)) − [c = t] · w / Σw.
            let mut total = 0.0f64;
            let (mut cp, mut ct) = (vec![0.0f32; s], vec![0.0f32; s]);
            for (si, &t) in tb.iter().enumerate() {
                let wt = weight(t);
                if wt == 0.0 {
                    continue;
                }
                let sum = se[si] as f64;
                let lse = mx[si] as f64 + sum.ln();
                total += wt * (lse - zb[t as usize * s + si] as f64);
                cp[si] = (wt * inv / sum) as f32;
                ct[si] = (wt * inv) as f32;
            }
            for (ci, gp) in gb.chunks_mut(s).enumerate() {
                let ci = ci as i64;
                for (((g, &t), &p), &q) in gp.iter_mut().zip(tb).zip(&cp).zip(&ct) {
                    *g = *g * p - if t == ci { q } else { 0.0 };
                }
            }
            total
        };
        let block = c * s;
        let parts: Vec<f64> = if block == 0 {
            Vec::new()
        } else if par_worth(z.len()) {
            grad.par_chunks_mut(block)
                .enumerate()
                .map(|(bi, gb)| item(bi, gb))
                .collect()
        } else {
            grad.chunks_mut(block)
                .enumerate()
                .map(|(bi, gb)| item(bi, gb))
                .collect()
        };
        let total: f64 = parts.iter().sum();
        Ok((
            Tensor::scalar((total / wsum) as f32),
            Tensor::new(sh, grad)?,
        ))
    }

    fn adam_update_all(&self, items: Vec<AdamItem<'_>>, h: AdamStep) -> Result<()> {
        // The tensors are updated in parallel (most are too small to split
        // on their own); element-wise, so the order cannot matter.
        items
            .into_par_iter()
            .map(|it| self.adam_update(it.p, it.g, it.m, it.v, AdamStep { t: it.t, ..h }))
            .collect::<Result<Vec<()>>>()?;
        Ok(())
    }

    fn bn_running_update(
        &self,
        running: &mut Tensor,
        batch: &Tensor,
        momentum: f32,
        unbias: Option<f64>,
    ) -> Result<()> {
        check_same(
            running.shape(),
            batch.shape(),
            "batch norm running statistic",
        )?;
        let b = batch.try_data()?;
        let m = momentum;
        match unbias {
            None => {
                for (r, &mu) in running.data_mut().iter_mut().zip(b) {
                    *r = (1.0 - m) * *r + m * mu;
                }
            }
            Some(u) => {
                for (r, &v) in running.data_mut().iter_mut().zip(b) {
                    *r = ((1.0 - m as f64) * *r as f64 + m as f64 * v as f64 * u) as f32;
                }
            }
        }
        Ok(())
    }

    fn accumulate(&self, acc: &mut Tensor, g: &Tensor) -> Result<()> {
        acc.add_assign(g)
    }

    fn scale(&self, x: &Tensor, s: f32) -> Result<Tensor> {
        Tensor::new(x.shape(), x.try_data()?.iter().map(|v| v * s).collect())
    }

    fn adam_update(
        &self,
        p: &mut Tensor,
        g: &Tensor,
        m: &mut Tensor,
        v: &mut Tensor,
        h: AdamStep,
    ) -> Result<()> {
        check_same(p.shape(), g.shape(), "adam gradient")?;
        check_same(p.shape(), m.shape(), "adam first moment")?;
        check_same(p.shape(), v.shape(), "adam second moment")?;
        if h.t == 0 {
            return Err(NnError::Invalid("adam: step number starts at 1".into()));
        }
        let (b1, b2) = (h.beta1 as f64, h.beta2 as f64);
        let bc1 = 1.0 - b1.powi(h.t as i32);
        let bc2s = (1.0 - b2.powi(h.t as i32)).sqrt();
        let step = h.lr as f64 / bc1;
        let eps = h.eps as f64;
        let wd = h.weight_decay;
        // Element-wise, so any split gives bit-identical results.
        let update = |(((pv, &gv), mv), vv): (((&mut f32, &f32), &mut f32), &mut f32)| {
            // Weight decay in f32, as torch adds it to the gradient.
            let gd = if wd != 0.0 { gv + wd * *pv } else { gv } as f64;
            let mn = b1 * *mv as f64 + (1.0 - b1) * gd;
            let vn = b2 * *vv as f64 + (1.0 - b2) * gd * gd;
            *mv = mn as f32;
            *vv = vn as f32;
            let denom = vn.sqrt() / bc2s + eps;
            *pv = (*pv as f64 - step * mn / denom) as f32;
        };
        if par_worth(p.len()) {
            p.data_mut()
                .par_iter_mut()
                .zip(g.data())
                .zip(m.data_mut())
                .zip(v.data_mut())
                .with_min_len(PAR_MIN_LEN)
                .for_each(update);
        } else {
            p.data_mut()
                .iter_mut()
                .zip(g.data())
                .zip(m.data_mut())
                .zip(v.data_mut())
                .for_each(update);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn randn(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
        let n = shape.iter().product();
        Tensor::new(shape, (0..n).map(|_| rng.normal() as f32).collect()).unwrap()
    }

    fn close(a: &Tensor, b: &Tensor, what: &str) {
        assert_eq!(a.shape(), b.shape(), "{what}");
        let s = b.max_abs().max(1.0);
        for (i, (x, y)) in a.data().iter().zip(b.data()).enumerate() {
            assert!((x - y).abs() <= 1e-5 * s, "{what}[{i}]: {x} vs {y}");
        }
    }

    /// `close` on dx (when either has it: both must), dw and db (likewise).
    fn close_grads(a: &ConvGrads, r: &ConvGrads, what: &str) {
        assert_eq!(a.dx.is_some(), r.dx.is_some(), "{what} dx present");
        if let (Some(x), Some(y)) = (&a.dx, &r.dx) {
            close(x, y, &format!("{what} dx"));
        }
        close(&a.dw, &r.dw, &format!("{what} dw"));
        assert_eq!(a.db.is_some(), r.db.is_some(), "{what} db present");
        if let (Some(x), Some(y)) = (&a.db, &r.db) {
            close(x, y, &format!("{what} db"));
        }
    }

    /// The default picks Winograd on wide layers: forward, dx, dw and db
    /// agree with the GEMM lowerings, for batches the workers split evenly
    /// and unevenly, and for odd output sizes (partial tiles).
    #[test]
    fn winograd_layers_match_the_gemm_lowerings() {
        let mut rng = SplitMix64::new(11);
        for &(n, ci, co, hw, pad) in &[
            (1, 64, 64, 64, 1),
            (3, 128, 128, 17, 1),
            (1, 128, 192, 18, 0),
        ] {
            let g = ConvGeom {
                n,
                ci,
                h: hw,
                w: hw,
                co,
                k: 3,
                ho: hw + 2 * pad - 2,
                wo: hw + 2 * pad - 2,
                s: 1,
                p: pad,
            };
            assert!(
                CpuBackend::new().winograd(&g).is_some(),
                "{g:?} should take Winograd"
            );
            let x = randn(&[n, ci, hw, hw], &mut rng);
            let w = randn(&[co, ci, 3, 3], &mut rng);
            let b = randn(&[co], &mut rng);
            let p = ConvParams {
                stride: 1,
                padding: pad,
            };
            let (wino, gemm) = (
                CpuBackend::new(),
                CpuBackend::with_conv_algo(ConvAlgo::GemmOnly),
            );
            let what = format!("n{n} ci{ci} co{co} {hw}x{hw} p{pad}");
            let yw = wino.conv2d(&x, &w, Some(&b), p).unwrap();
            close(
                &yw,
                &gemm.conv2d(&x, &w, Some(&b), p).unwrap(),
                &format!("{what} y"),
            );
            let dy = randn(yw.shape(), &mut rng);
            let a = wino.conv2d_backward(&x, &w, &dy, p, true, true).unwrap();
            let r = gemm.conv2d_backward(&x, &w, &dy, p, true, true).unwrap();
            assert!(a.dx.is_some() && a.db.is_some());
            close_grads(&a, &r, &what);
        }
    }

    /// The per-pixel formulas the upsampling kernels were first written as:
    /// the separable forward and the row-wise backward must give the same
    /// bits (the bundled models' results were computed with these).
    #[test]
    fn upsampling_is_bit_for_bit_the_per_pixel_formula() {
        let mut rng = SplitMix64::new(5);
        let be = CpuBackend::new();
        // The backward's fixed-shape interior loop covers most columns.
        let (lo, hi) = GatherPlan::new(&upsample_taps(16), 16).interior;
        assert!(hi - lo >= 12, "interior {lo}..{hi}");
        for &(n, c, h, w) in &[(2, 3, 5, 7), (1, 2, 1, 4), (1, 1, 3, 1), (2, 64, 16, 16)] {
            let x = randn(&[n, c, h, w], &mut rng);
            let (ty, tx) = (upsample_taps(h), upsample_taps(w));
            let (ho, wo) = (2 * h, 2 * w);
            let mut want = vec![0.0f32; n * c * ho * wo];
            for pl in 0..n * c {
                let s = &x.data()[pl * h * w..(pl + 1) * h * w];
                for (oy, &(y0, y1, wy)) in ty.iter().enumerate() {
                    for (ox, &(x0, x1, wx)) in tx.iter().enumerate() {
                        let top = (1.0 - wx) * s[y0 * w + x0] + wx * s[y0 * w + x1];
                        let bot = (1.0 - wx) * s[y1 * w + x0] + wx * s[y1 * w + x1];
                        want[(pl * ho + oy) * wo + ox] = (1.0 - wy) * top + wy * bot;
                    }
                }
            }
            let got = be.upsample_bilinear2x(&x).unwrap();
            assert_eq!(got.data(), &want[..], "forward {n}x{c}x{h}x{w}");
            let dy = randn(&[n, c, ho, wo], &mut rng);
            let mut want = vec![0.0f32; n * c * h * w];
            for pl in 0..n * c {
                let g = &dy.data()[pl * ho * wo..(pl + 1) * ho * wo];
                let d = &mut want[pl * h * w..(pl + 1) * h * w];
                for (oy, &(y0, y1, wy)) in ty.iter().enumerate() {
                    for (ox, &(x0, x1, wx)) in tx.iter().enumerate() {
                        let v = g[oy * wo + ox];
                        let (top, bot) = ((1.0 - wy) * v, wy * v);
                        d[y0 * w + x0] += (1.0 - wx) * top;
                        d[y0 * w + x1] += wx * top;
                        d[y1 * w + x0] += (1.0 - wx) * bot;
                        d[y1 * w + x1] += wx * bot;
                    }
                }
            }
            let got = be.upsample_bilinear2x_backward(&[n, c, h, w], &dy).unwrap();
            assert_eq!(got.data(), &want[..], "backward {n}x{c}x{h}x{w}");
        }
    }

    /// Implicit GEMM and im2col agree on forward, dx, dw and db for several
    /// kernel sizes and paddings (including padding 0 and asymmetric shapes).
    #[test]
    fn implicit_gemm_matches_im2col() {
        let (a, b) = (
            CpuBackend::with_conv_algo(ConvAlgo::Im2col),
            CpuBackend::with_conv_algo(ConvAlgo::Implicit),
        );
        let mut rng = SplitMix64::new(42);
        for (ci, co, h, w, k, p) in [
            (3, 4, 6, 7, 3, 1),
            (5, 2, 5, 9, 3, 0),
            (2, 3, 9, 8, 7, 3),
            (4, 4, 4, 4, 2, 1),
            (1, 1, 3, 3, 3, 2),
        ] {
            let x = randn(&[2, ci, h, w], &mut rng);
            let wt = randn(&[co, ci, k, k], &mut rng);
            let bias = randn(&[co], &mut rng);
            let cp = ConvParams {
                stride: 1,
                padding: p,
            };
            let ya = a.conv2d(&x, &wt, Some(&bias), cp).unwrap();
            let yb = b.conv2d(&x, &wt, Some(&bias), cp).unwrap();
            close(&yb, &ya, "forward");
            let dy = randn(ya.shape(), &mut rng);
            let ga = a.conv2d_backward(&x, &wt, &dy, cp, true, true).unwrap();
            let gb = b.conv2d_backward(&x, &wt, &dy, cp, true, true).unwrap();
            assert!(gb.dx.is_some() && gb.db.is_some());
            close_grads(&gb, &ga, "implicit against im2col");
        }
    }

    /// The phase split of stride-2 convolutions (k ≥ 5) agrees with im2col
    /// on forward, dx, dw and db: the small predictor's 7 × 7 stem, odd and
    /// non-square inputs, padding 0 and an even kernel; the geometries it
    /// must not take stay on im2col.
    #[test]
    fn phase_split_stride2_matches_im2col() {
        let (im2col, auto) = (
            CpuBackend::with_conv_algo(ConvAlgo::Im2col),
            CpuBackend::new(),
        );
        let mut rng = SplitMix64::new(23);
        for &(n, ci, co, h, w, k, p, takes) in &[
            (2, 30, 8, 64, 64, 7, 3, true),
            (3, 3, 8, 33, 20, 7, 3, true),
            (1, 4, 5, 17, 18, 5, 2, true),
            (2, 2, 3, 19, 21, 5, 0, true),
            (1, 2, 4, 20, 16, 6, 2, true),
            (1, 2, 4, 19, 19, 6, 2, false),
            (2, 8, 8, 16, 16, 3, 1, false),
            (1, 1, 4, 16, 16, 7, 3, false),
        ] {
            let cp = ConvParams {
                stride: 2,
                padding: p,
            };
            let x = randn(&[n, ci, h, w], &mut rng);
            let wt = randn(&[co, ci, k, k], &mut rng);
            let b = randn(&[co], &mut rng);
            let g = ConvGeom::new(&x, &wt, cp).unwrap();
            let what = format!("n{n} ci{ci} co{co} {h}x{w} k{k} p{p}");
            assert_eq!(
                auto.phased(&g).is_some(),
                takes,
                "{what}: phase split taken"
            );
            let y = auto.conv2d(&x, &wt, Some(&b), cp).unwrap();
            close(
                &y,
                &im2col.conv2d(&x, &wt, Some(&b), cp).unwrap(),
                &format!("{what} y"),
            );
            let dy = randn(y.shape(), &mut rng);
            for need_dx in [true, false] {
                let a = auto
                    .conv2d_backward(&x, &wt, &dy, cp, true, need_dx)
                    .unwrap();
                let r = im2col
                    .conv2d_backward(&x, &wt, &dy, cp, true, need_dx)
                    .unwrap();
                assert_eq!(a.dx.is_some(), need_dx);
                assert!(a.db.is_some());
                close_grads(&a, &r, &what);
            }
        }
    }

    /// im2col against a direct six-loop convolution.
    #[test]
    fn im2col_conv_matches_direct_loops() {
        let be = CpuBackend::with_conv_algo(ConvAlgo::Im2col);
        let mut rng = SplitMix64::new(3);
        for (k, s, p) in [(3, 2, 1), (7, 2, 3), (1, 2, 0), (3, 1, 0)] {
            let (n, ci, co, h, w) = (2, 3, 2, 9, 8);
            let x = randn(&[n, ci, h, w], &mut rng);
            let wt = randn(&[co, ci, k, k], &mut rng);
            let y = be
                .conv2d(
                    &x,
                    &wt,
                    None,
                    ConvParams {
                        stride: s,
                        padding: p,
                    },
                )
                .unwrap();
            let (ho, wo) = ((h + 2 * p - k) / s + 1, (w + 2 * p - k) / s + 1);
            assert_eq!(y.shape(), &[n, co, ho, wo]);
            for b in 0..n {
                for o in 0..co {
                    for oy in 0..ho {
                        for ox in 0..wo {
                            let mut acc = 0.0f64;
                            for c in 0..ci {
                                for ky in 0..k {
                                    for kx in 0..k {
                                        let (iy, ix) = (
                                            (oy * s + ky) as isize - p as isize,
                                            (ox * s + kx) as isize - p as isize,
                                        );
                                        if iy >= 0
                                            && ix >= 0
                                            && (iy as usize) < h
                                            && (ix as usize) < w
                                        {
                                            acc += x.data()
                                                [((b * ci + c) * h + iy as usize) * w + ix as usize]
                                                as f64
                                                * wt.data()[((o * ci + c) * k + ky) * k + kx]
                                                    as f64;
                                        }
                                    }
                                }
                            }
                            let got = y.data()[((b * co + o) * ho + oy) * wo + ox] as f64;
                            assert!((got - acc).abs() < 1e-4, "k{k} s{s} p{p}: {got} vs {acc}");
                        }
                    }
                }
            }
        }
    }

    /// dx of every lowering (the flipped-kernel convolution for stride 1,
    /// the transposed GEMM + col2im otherwise) against the defining sum
    /// dx[c, iy, ix] = Σ_o Σ_ky Σ_kx dy[o, oy, ox] · w[o, c, ky, kx] with
    /// iy = oy·s + ky − p, ix = ox·s + kx − p.
    #[test]
    fn input_gradient_matches_direct_sum() {
        let mut rng = SplitMix64::new(11);
        for algo in [ConvAlgo::Auto, ConvAlgo::Im2col, ConvAlgo::Implicit] {
            let be = CpuBackend::with_conv_algo(algo);
            for (ci, co, h, w, k, s, p) in [
                (9, 8, 10, 9, 3, 1, 1),
                (3, 10, 7, 8, 3, 1, 0),
                (8, 9, 9, 9, 3, 1, 2),
                (2, 3, 9, 11, 5, 1, 2),
                (3, 2, 9, 8, 3, 2, 1),
                (4, 3, 11, 20, 5, 2, 2),
                (4, 3, 6, 6, 1, 1, 0),
            ] {
                let n = 3;
                let x = randn(&[n, ci, h, w], &mut rng);
                let wt = randn(&[co, ci, k, k], &mut rng);
                let cp = ConvParams {
                    stride: s,
                    padding: p,
                };
                let (ho, wo) = (cp.out_len(h, k).unwrap(), cp.out_len(w, k).unwrap());
                let dy = randn(&[n, co, ho, wo], &mut rng);
                let got = be.conv2d_backward(&x, &wt, &dy, cp, false, true).unwrap();
                let mut want = vec![0.0f64; x.len()];
                for b in 0..n {
                    for o in 0..co {
                        for oy in 0..ho {
                            for ox in 0..wo {
                                let d = dy.data()[((b * co + o) * ho + oy) * wo + ox] as f64;
                                for c in 0..ci {
                                    for ky in 0..k {
                                        for kx in 0..k {
                                            let iy = (oy * s + ky) as isize - p as isize;
                                            let ix = (ox * s + kx) as isize - p as isize;
                                            if iy < 0
                                                || ix < 0
                                                || iy >= h as isize
                                                || ix >= w as isize
                                            {
                                                continue;
                                            }
                                            want[((b * ci + c) * h + iy as usize) * w
                                                + ix as usize] += d * wt.data()
                                                [((o * ci + c) * k + ky) * k + kx]
                                                as f64;
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
                let want =
                    Tensor::new(x.shape(), want.iter().map(|&v| v as f32).collect()).unwrap();
                close(
                    got.dx.as_ref().unwrap(),
                    &want,
                    &format!("{algo:?} dx k{k} s{s} p{p}"),
                );
            }
        }
    }

    #[test]
    fn scratch_is_reused_across_calls() {
        let be = CpuBackend::new();
        let x = Tensor::full(&[2, 3, 8, 8], 1.0);
        let w = Tensor::full(&[4, 3, 3, 3], 0.5);
        let p = ConvParams {
            stride: 2,
            padding: 1,
        };
        be.conv2d(&x, &w, None, p).unwrap();
        let after_first = be.scratch_len();
        assert!(after_first > 0);
        for _ in 0..3 {
            be.conv2d(&x, &w, None, p).unwrap();
            be.conv2d_backward(&x, &w, &Tensor::full(&[2, 4, 4, 4], 1.0), p, false, true)
                .unwrap();
        }
        let steady = be.scratch_len();
        for _ in 0..3 {
            be.conv2d(&x, &w, None, p).unwrap();
            be.conv2d_backward(&x, &w, &Tensor::full(&[2, 4, 4, 4], 1.0), p, false, true)
                .unwrap();
        }
        // Convolutions split across worker threads take their buffers from
        // the pool concurrently, so the pool may hold one set per thread
        // that ran at once; beyond that it must not grow.
        let bound = steady.max(after_first) * rayon::current_num_threads().max(2);
        assert!(
            be.scratch_len() <= bound,
            "no growth once every shape has been seen: {} > {bound}",
            be.scratch_len()
        );
    }
}
