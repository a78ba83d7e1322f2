//! Ego-to-global and global-to-ego resampling of `C x G x G` crops.
//!
//! Both directions are bilinear resamplings through the affine maps of
//! [`crate::frame`], in continuous indices whose integers are cell centres
//! (PyTorch's `align_corners = false` pixel-centre convention).
//!
//! * **Ego to global** ([`ego_to_global`]): a global cell is *covered* when
//!   its centre falls inside the crop's square (continuous crop index in
//!   `[-0.5, G - 0.5)` on both axes). Its value is the bilinear interpolation
//!   of the crop's in-bounds neighbours, with the weights renormalised over
//!   those neighbours (at the crop border this extends the edge value rather
//!   than blending toward zero). Uncovered cells carry no observation. Only
//!   the bounding box of the rotated crop is visited.
//! * **Global to ego** ([`global_to_ego`]): each crop cell samples the map
//!   bilinearly; neighbours outside the map count as `fill`.
//!
//! For poses whose relative yaw is a multiple of 90 degrees and whose
//! displacement is a whole number of cells, every sample lands on a cell
//! centre and both transforms are exact copies.

use l2m_core::{EgoGrid, Pose2};

use crate::error::{MapError, check_buffer};
use crate::frame::MapFrame;

/// A rectangle of global cells: rows `row0..row0 + rows`, columns
/// `col0..col0 + cols`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Window {
    /// First row.
    pub row0: usize,
    /// First column.
    pub col0: usize,
    /// Number of rows (0 if empty).
    pub rows: usize,
    /// Number of columns (0 if empty).
    pub cols: usize,
}

impl Window {
    /// True if the window holds no cell.
    pub fn is_empty(&self) -> bool {
        self.rows == 0 || self.cols == 0
    }

    /// True if global cell `(row, col)` is inside.
    pub fn contains(&self, row: usize, col: usize) -> bool {
        row >= self.row0
            && row < self.row0 + self.rows
            && col >= self.col0
            && col < self.col0 + self.cols
    }

    /// Number of cells.
    pub fn area(&self) -> usize {
        self.rows * self.cols
    }
}

/// One bilinear sample: up to four source indices and their weights
/// (renormalised to sum to 1 over in-bounds neighbours for ego-to-global).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Tap {
    /// Linear index of the target cell.
    pub target: usize,
    pub src: [usize; 4],
    pub w: [f32; 4],
}

impl Tap {
    #[inline]
    pub fn sample(&self, plane: &[f32]) -> f32 {
        self.w[0] * plane[self.src[0]]
            + self.w[1] * plane[self.src[1]]
            + self.w[2] * plane[self.src[2]]
            + self.w[3] * plane[self.src[3]]
    }
}

/// Bilinear neighbours of continuous index `(y, x)` in an `n x n` plane:
/// `(src, w, coverage)` with zero weight (and index 0) for neighbours
/// outside.
#[inline]
fn bilinear(y: f64, x: f64, n: usize) -> ([usize; 4], [f32; 4], f32) {
    let y0 = y.floor();
    let x0 = x.floor();
    let fy = (y - y0) as f32;
    let fx = (x - x0) as f32;
    let (y0, x0) = (y0 as i64, x0 as i64);
    let mut src = [0usize; 4];
    let mut w = [0f32; 4];
    let mut cov = 0f32;
    let cand = [
        (y0, x0, (1.0 - fy) * (1.0 - fx)),
        (y0, x0 + 1, (1.0 - fy) * fx),
        (y0 + 1, x0, fy * (1.0 - fx)),
        (y0 + 1, x0 + 1, fy * fx),
    ];
    for (k, &(r, c, wk)) in cand.iter().enumerate() {
        if wk > 0.0 && r >= 0 && c >= 0 && (r as usize) < n && (c as usize) < n {
            src[k] = r as usize * n + c as usize;
            w[k] = wk;
            cov += wk;
        }
    }
    (src, w, cov)
}

/// The sampling plan of one ego-to-global transform.
#[derive(Clone, Debug)]
pub(crate) struct Plan {
    pub window: Window,
    pub taps: Vec<Tap>,
}

/// A rectangle of crop cells, rows `r0..=r1`, columns `c0..=c1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct CropRect {
    pub r0: usize,
    pub r1: usize,
    pub c0: usize,
    pub c1: usize,
}

impl CropRect {
    pub fn full(g: usize) -> Self {
        Self {
            r0: 0,
            r1: g - 1,
            c0: 0,
            c1: g - 1,
        }
    }

    /// Continuous crop-index bounds `[lo, hi)` of the samples that can
    /// depend on a cell of the rectangle, per axis (rows, then cols).
    fn bounds(&self, g: usize) -> ([f64; 2], [f64; 2]) {
        let hi = g as f64 - 0.5;
        (
            [
                (self.r0 as f64 - 1.0).max(-0.5),
                (self.r1 as f64 + 1.0).min(hi),
            ],
            [
                (self.c0 as f64 - 1.0).max(-0.5),
                (self.c1 as f64 + 1.0).min(hi),
            ],
        )
    }
}

/// The bounding box, clamped to the map, of the global cells whose centres
/// may fall inside the crop square seen from `pose`.
pub fn crop_window(frame: &MapFrame, pose: &Pose2, crop: &EgoGrid) -> Window {
    rect_window(frame, pose, crop, CropRect::full(crop.size))
}

fn rect_window(frame: &MapFrame, pose: &Pose2, crop: &EgoGrid, rect: CropRect) -> Window {
    let c2g = frame.crop_to_global(pose, crop);
    let ([ylo, yhi], [xlo, xhi]) = rect.bounds(crop.size);
    let corners = [[ylo, xlo], [ylo, xhi], [yhi, xlo], [yhi, xhi]].map(|p| c2g.apply(p));
    let n = frame.size();
    let min_r = corners.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
    let max_r = corners
        .iter()
        .map(|p| p[0])
        .fold(f64::NEG_INFINITY, f64::max);
    let min_c = corners.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    let max_c = corners
        .iter()
        .map(|p| p[1])
        .fold(f64::NEG_INFINITY, f64::max);
    let clamp = |v: f64| v.clamp(0.0, n as f64) as usize;
    // One cell of slack on each side absorbs rounding at the corners.
    let r0 = clamp(min_r.floor() - 1.0);
    let r1 = clamp(max_r.ceil() + 2.0);
    let c0 = clamp(min_c.floor() - 1.0);
    let c1 = clamp(max_c.ceil() + 2.0);
    Window {
        row0: r0,
        col0: c0,
        rows: r1.saturating_sub(r0),
        cols: c1.saturating_sub(c0),
    }
}

pub(crate) fn ego_to_global_plan(frame: &MapFrame, pose: &Pose2, crop: &EgoGrid) -> Plan {
    ego_to_global_plan_rect(frame, pose, crop, CropRect::full(crop.size))
}

/// The plan restricted to the global cells whose samples can depend on the
/// crop cells of `rect`.
pub(crate) fn ego_to_global_plan_rect(
    frame: &MapFrame,
    pose: &Pose2,
    crop: &EgoGrid,
    rect: CropRect,
) -> Plan {
    let n = frame.size();
    let g = crop.size;
    let g2c = frame.global_to_crop(pose, crop);
    let window = rect_window(frame, pose, crop, rect);
    let ([ylo, yhi], [xlo, xhi]) = rect.bounds(g);
    let mut taps = Vec::with_capacity(window.area());
    for row in window.row0..window.row0 + window.rows {
        for col in window.col0..window.col0 + window.cols {
            let [y, x] = g2c.apply([row as f64, col as f64]);
            if !(y >= ylo && y < yhi && x >= xlo && x < xhi) {
                continue;
            }
            let (src, mut w, cov) = bilinear(y, x, g);
            if cov <= 0.0 {
                continue;
            }
            for wk in &mut w {
                *wk /= cov;
            }
            taps.push(Tap {
                target: row * n + col,
                src,
                w,
            });
        }
    }
    Plan { window, taps }
}

/// A crop resampled into the global frame: the window it covers, the
/// resampled values (`C x rows x cols`, channel-major, window-local) and
/// which window cells are covered.
#[derive(Clone, Debug, PartialEq)]
pub struct GlobalPatch {
    /// The bounding box of the crop in the map.
    pub window: Window,
    /// Number of channels.
    pub channels: usize,
    /// `channels * rows * cols` values, channel-major within the window;
    /// uncovered cells hold 0.
    pub data: Vec<f32>,
    /// `rows * cols` flags: true where the cell's centre is inside the crop.
    pub covered: Vec<bool>,
}

impl GlobalPatch {
    /// The value of channel `k` at global cell `(row, col)`, or `None` if
    /// that cell is not covered.
    pub fn get(&self, k: usize, row: usize, col: usize) -> Option<f32> {
        if !self.window.contains(row, col) {
            return None;
        }
        let i = (row - self.window.row0) * self.window.cols + (col - self.window.col0);
        self.covered[i].then(|| self.data[k * self.window.area() + i])
    }

    /// Writes the covered cells into a full `C x N x N` layer.
    pub fn paint(&self, layer: &mut [f32], map_size: usize) {
        let plane = map_size * map_size;
        assert_eq!(layer.len(), self.channels * plane, "layer shape");
        let w = self.window;
        for r in 0..w.rows {
            for c in 0..w.cols {
                let i = r * w.cols + c;
                if self.covered[i] {
                    let g = (w.row0 + r) * map_size + w.col0 + c;
                    for k in 0..self.channels {
                        layer[k * plane + g] = self.data[k * w.area() + i];
                    }
                }
            }
        }
    }
}

/// Resamples a `channels x G x G` egocentric crop (the `crop` geometry, seen
/// from `pose`) into the global frame. See the module documentation for the
/// sampling rule. The crop must hold finite values `>= 0`.
pub fn ego_to_global(
    frame: &MapFrame,
    pose: &Pose2,
    data: &[f32],
    channels: usize,
    crop: &EgoGrid,
) -> Result<GlobalPatch, MapError> {
    check_buffer("crop", data, channels, crop.size)?;
    let plan = ego_to_global_plan(frame, pose, crop);
    let w = plan.window;
    let n = frame.size();
    let cplane = crop.size * crop.size;
    let mut out = vec![0f32; channels * w.area()];
    let mut covered = vec![false; w.area()];
    for tap in &plan.taps {
        let (r, c) = (tap.target / n, tap.target % n);
        let i = (r - w.row0) * w.cols + (c - w.col0);
        covered[i] = true;
        for k in 0..channels {
            out[k * w.area() + i] = tap.sample(&data[k * cplane..(k + 1) * cplane]);
        }
    }
    Ok(GlobalPatch {
        window: w,
        channels,
        data: out,
        covered,
    })
}

/// Resamples `channels` layers of a global `C x N x N` map (`layer`,
/// channel-major) into the `crop` geometry seen from `pose`: a
/// `channels.len() x G x G` channel-major buffer. Map neighbours outside the
/// `N x N` map count as `fill`.
pub fn global_to_ego(
    frame: &MapFrame,
    pose: &Pose2,
    layer: &[f32],
    layer_channels: usize,
    channels: &[usize],
    crop: &EgoGrid,
    fill: f32,
) -> Result<Vec<f32>, MapError> {
    let n = frame.size();
    if layer.len() != layer_channels * n * n {
        return Err(MapError::Shape {
            what: "global layer",
            len: layer.len(),
            channels: layer_channels,
            size: n,
            expected: layer_channels * n * n,
        });
    }
    if let Some(&k) = channels.iter().find(|&&k| k >= layer_channels) {
        return Err(MapError::ChannelOutOfRange {
            layer: "global",
            channel: k,
            channels: layer_channels,
        });
    }
    Ok(sample_global(frame, pose, layer, channels, crop, fill))
}

pub(crate) fn sample_global(
    frame: &MapFrame,
    pose: &Pose2,
    layer: &[f32],
    channels: &[usize],
    crop: &EgoGrid,
    fill: f32,
) -> Vec<f32> {
    let n = frame.size();
    let plane = n * n;
    let g = crop.size;
    let cplane = g * g;
    let c2g = frame.crop_to_global(pose, crop);
    let mut out = vec![fill; channels.len() * cplane];
    for row in 0..g {
        for col in 0..g {
            let [y, x] = c2g.apply([row as f64, col as f64]);
            let (src, w, cov) = bilinear(y, x, n);
            if cov <= 0.0 {
                continue;
            }
            let tap = Tap { target: 0, src, w };
            let i = row * g + col;
            let rest = (1.0 - cov).max(0.0) * fill;
            for (o, &k) in channels.iter().enumerate() {
                out[o * cplane + i] = tap.sample(&layer[k * plane..(k + 1) * plane]) + rest;
            }
        }
    }
    out
}
