//! The global map of one episode: occupancy, semantics, per-class
//! uncertainty, the explored mask, registered by Bayes updates in the first
//! pose's frame (reference section 5).

use l2m_core::classes::{NUM_OCCUPANCY, NUM_SEMANTIC};
use l2m_core::grid::{CELL_SIZE, CROP_SIZE, GLOBAL_SIZE};
use l2m_core::{EgoGrid, Pose2, WindowedCrop};

use crate::error::{MapError, check_buffer, check_windowed};
use crate::frame::MapFrame;
use crate::warp::{
    CropRect, Plan, Tap, Window, ego_to_global_plan, ego_to_global_plan_rect, sample_global,
};

/// The constant the reference adds to every warped observation.
pub const OBSERVATION_EPS: f32 = 1e-12;

/// How a class distribution is updated with an observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BayesMode {
    /// The reference rule (section 5.3): `O <- O + 1e-12`, then
    /// `P_k <- P_k O_k / sum_j P_j O_j`, in `f32` probability space without
    /// clamping. A cell whose denominator is 0 or not finite keeps its prior.
    /// Repeated consistent evidence drives the other classes to exactly 0
    /// (below `f32`'s range after a few tens of observations), after which
    /// no evidence can revive them.
    Exact,
    /// The numerically safe rule: the observation is clamped to at least
    /// `floor`, the posterior is computed as above, then every class is
    /// clamped to at least `floor` and the cell renormalised. Probabilities
    /// never reach 0 (they stay at least `floor / (1 + C floor)`), so
    /// contradicting evidence can always change the map, and no NaN arises.
    Floor {
        /// Smallest probability kept (e.g. `1e-6`).
        floor: f32,
    },
}

impl Default for BayesMode {
    /// The reference rule, [`BayesMode::Exact`].
    fn default() -> Self {
        Self::Exact
    }
}

/// How per-class uncertainty (ensemble variance) accumulates over time.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum UncertaintyMode {
    /// A true running mean (quirk Q1 fixed): each cell counts the crops that
    /// covered it, `n <- n + 1`, and every class gets `V <- V + (v - V) / n`.
    #[default]
    RunningMean,
    /// The published halving (section 5.4): `V <- (V + v) / 2` for every
    /// entry whose warped value `v` exceeds `threshold` (`1e-7` in the
    /// reference); other entries are untouched.
    Halving {
        /// Entries with `v <= threshold` are skipped.
        threshold: f32,
    },
}

impl UncertaintyMode {
    /// The reference halving with its `1e-7` threshold.
    pub fn published() -> Self {
        Self::Halving { threshold: 1e-7 }
    }
}

/// Configuration of a [`GlobalMap`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapConfig {
    /// Side of the map, cells (384).
    pub size: usize,
    /// Cell side, metres (0.1).
    pub cell: f32,
    /// Occupancy classes (3).
    pub occupancy_classes: usize,
    /// Semantic classes (27).
    pub semantic_classes: usize,
    /// Bayes rule for occupancy and semantics.
    pub bayes: BayesMode,
    /// Uncertainty accumulation.
    pub uncertainty: UncertaintyMode,
    /// A cell is explored when its largest occupancy probability exceeds
    /// this (0.5).
    pub explored_threshold: f32,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            size: GLOBAL_SIZE,
            cell: CELL_SIZE,
            occupancy_classes: NUM_OCCUPANCY,
            semantic_classes: NUM_SEMANTIC,
            bayes: BayesMode::default(),
            uncertainty: UncertaintyMode::default(),
            explored_threshold: 0.5,
        }
    }
}

impl MapConfig {
    fn validate(&self) -> Result<(), MapError> {
        if self.size == 0 {
            return Err(MapError::InvalidConfig {
                field: "size",
                expected: "at least 1 cell",
            });
        }
        if !(self.cell.is_finite() && self.cell > 0.0) {
            return Err(MapError::InvalidConfig {
                field: "cell",
                expected: "a positive cell size in metres",
            });
        }
        if self.occupancy_classes == 0 || self.semantic_classes == 0 {
            return Err(MapError::InvalidConfig {
                field: "occupancy_classes / semantic_classes",
                expected: "at least 1 class",
            });
        }
        if let BayesMode::Floor { floor } = self.bayes
            && !(floor > 0.0
                && floor * (self.semantic_classes.max(self.occupancy_classes) as f32) < 1.0)
        {
            return Err(MapError::InvalidConfig {
                field: "bayes.floor",
                expected: "a floor > 0 with classes * floor < 1",
            });
        }
        Ok(())
    }
}

/// One of the map's layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layer {
    /// Observed occupancy `P` (3 channels, initially 1/3).
    Occupancy,
    /// Semantic map `M` (27 channels, initially 1/27).
    Semantic,
    /// Per-class uncertainty `V` (27 channels, initially 0).
    Uncertainty,
}

/// The layers that [`GlobalMap`] updates by Bayes' rule (`V` is
/// accumulated instead).
#[derive(Clone, Copy)]
enum BayesLayer {
    Occupancy,
    Semantic,
}

impl Layer {
    fn name(self) -> &'static str {
        match self {
            Layer::Occupancy => "occupancy",
            Layer::Semantic => "semantic",
            Layer::Uncertainty => "uncertainty",
        }
    }
}

/// The global map of an episode, in the frame of its first pose.
///
/// Every layer is channel-major `C x N x N` (`N = 384` by default): channel
/// `k` of the occupancy is `&occupancy()[k*N*N..(k+1)*N*N]`, row-major, and
/// [`GlobalMap::occupancy_channel`] returns exactly that slice. Row 0 is
/// ahead of the start pose, columns grow to its right, the start cell is
/// `(191, 191)` ([`MapFrame`]).
///
/// Poses are world-frame poses, as the environment reports them; the map
/// keeps the start pose and works out the relative transform itself.
/// Registrations take egocentric `C x G x G` crops (any `G`, usually 64)
/// with the pose they were taken at, resample them into the map
/// ([`crate::warp`]) and update only the window the rotated crop covers.
#[derive(Clone, Debug)]
pub struct GlobalMap {
    config: MapConfig,
    frame: MapFrame,
    occupancy: Vec<f32>,
    semantic: Vec<f32>,
    uncertainty: Vec<f32>,
    counts: Vec<u32>,
    explored: Vec<bool>,
}

impl GlobalMap {
    /// A fresh map whose frame is the ego frame of `start`.
    pub fn new(config: MapConfig, start: Pose2) -> Result<Self, MapError> {
        config.validate()?;
        let n = config.size;
        let plane = n * n;
        Ok(Self {
            frame: MapFrame::new(start, EgoGrid::new(n, config.cell)),
            occupancy: vec![
                1.0 / config.occupancy_classes as f32;
                config.occupancy_classes * plane
            ],
            semantic: vec![1.0 / config.semantic_classes as f32; config.semantic_classes * plane],
            uncertainty: vec![0.0; config.semantic_classes * plane],
            counts: vec![0; plane],
            explored: vec![false; plane],
            config,
        })
    }

    /// Starts a new episode at `start`: every layer back to its initial
    /// value, reusing the buffers (about 34 MB for the reference sizes).
    pub fn reset(&mut self, start: Pose2) {
        self.frame = MapFrame::new(start, self.frame.grid);
        let (occ, sem) = (
            self.initial_value(Layer::Occupancy),
            self.initial_value(Layer::Semantic),
        );
        self.occupancy.fill(occ);
        self.semantic.fill(sem);
        self.uncertainty.fill(0.0);
        self.counts.fill(0);
        self.explored.fill(false);
    }

    /// The reference map (384 x 384, 0.1 m, 3 and 27 classes) at `start`.
    pub fn with_defaults(start: Pose2) -> Self {
        Self::new(MapConfig::default(), start).expect("the default configuration is valid")
    }

    /// The configuration.
    pub fn config(&self) -> &MapConfig {
        &self.config
    }

    /// The map's frame (start pose and grid geometry).
    pub fn frame(&self) -> &MapFrame {
        &self.frame
    }

    /// Side of the map, cells.
    pub fn size(&self) -> usize {
        self.config.size
    }

    /// Cells per channel, `N * N`.
    pub fn plane(&self) -> usize {
        self.config.size * self.config.size
    }

    /// Channels of a layer.
    pub fn channels(&self, layer: Layer) -> usize {
        match layer {
            Layer::Occupancy => self.config.occupancy_classes,
            Layer::Semantic | Layer::Uncertainty => self.config.semantic_classes,
        }
    }

    /// The value a layer starts with (and that `ego_crop` uses outside the map).
    pub fn initial_value(&self, layer: Layer) -> f32 {
        match layer {
            Layer::Uncertainty => 0.0,
            _ => 1.0 / self.channels(layer) as f32,
        }
    }

    /// A whole layer, `C x N x N` channel-major.
    pub fn layer(&self, layer: Layer) -> &[f32] {
        match layer {
            Layer::Occupancy => &self.occupancy,
            Layer::Semantic => &self.semantic,
            Layer::Uncertainty => &self.uncertainty,
        }
    }

    /// Channel `k` of a layer, `N x N` row-major. Panics if `k` is out of range.
    pub fn channel(&self, layer: Layer, k: usize) -> &[f32] {
        let c = self.channels(layer);
        assert!(
            k < c,
            "channel {k} of the {} layer with {c} channels",
            layer.name()
        );
        let n = self.plane();
        &self.layer(layer)[k * n..(k + 1) * n]
    }

    /// Observed occupancy `P`, `3 x N x N`.
    pub fn occupancy(&self) -> &[f32] {
        &self.occupancy
    }

    /// Occupancy channel `k` (0 void, 1 occupied, 2 free), `N x N`.
    pub fn occupancy_channel(&self, k: usize) -> &[f32] {
        self.channel(Layer::Occupancy, k)
    }

    /// Semantic map `M`, `27 x N x N`.
    pub fn semantic(&self) -> &[f32] {
        &self.semantic
    }

    /// Semantic channel `k`, `N x N`.
    pub fn semantic_channel(&self, k: usize) -> &[f32] {
        self.channel(Layer::Semantic, k)
    }

    /// Per-class uncertainty `V`, `27 x N x N`.
    pub fn uncertainty(&self) -> &[f32] {
        &self.uncertainty
    }

    /// Uncertainty channel `k`, `N x N`.
    pub fn uncertainty_channel(&self, k: usize) -> &[f32] {
        self.channel(Layer::Uncertainty, k)
    }

    /// How many uncertainty crops covered each cell, `N x N`.
    pub fn uncertainty_counts(&self) -> &[u32] {
        &self.counts
    }

    /// The explored mask, `N x N` row-major: `max_k P_k > explored_threshold`,
    /// recomputed for every cell an occupancy registration touches.
    pub fn explored(&self) -> &[bool] {
        &self.explored
    }

    /// True if global cell `(row, col)` is explored.
    pub fn is_explored(&self, row: usize, col: usize) -> bool {
        self.explored[row * self.size() + col]
    }

    /// The class distribution of a layer at one cell.
    pub fn cell(&self, layer: Layer, row: usize, col: usize) -> Vec<f32> {
        let n = self.plane();
        let i = row * self.size() + col;
        let data = self.layer(layer);
        (0..self.channels(layer)).map(|k| data[k * n + i]).collect()
    }

    /// The agent's global cell `(row, col)` at `pose`, `None` outside the
    /// map (see [`MapFrame::agent_cell`]).
    pub fn agent_cell(&self, pose: &Pose2) -> Option<(usize, usize)> {
        self.frame.agent_cell(pose)
    }

    /// The window a crop of geometry `crop` taken at `pose` touches.
    pub fn window(&self, pose: &Pose2, crop: &EgoGrid) -> Window {
        crate::warp::crop_window(&self.frame, pose, crop)
    }

    /// The Bayes registration of `P` and `M`: checks `crop`'s shape, plans
    /// the resampling of its informative (non-uniform) part and updates the
    /// layer; `None` when the crop carries no evidence.
    fn register_bayes(
        &mut self,
        layer: BayesLayer,
        pose: &Pose2,
        crop: &[f32],
        crop_grid: &EgoGrid,
    ) -> Result<Option<Plan>, MapError> {
        let plane = self.plane();
        let Self {
            config,
            frame,
            occupancy,
            semantic,
            ..
        } = self;
        let (values, c, what) = match layer {
            BayesLayer::Occupancy => (occupancy, config.occupancy_classes, "occupancy crop"),
            BayesLayer::Semantic => (semantic, config.semantic_classes, "semantic crop"),
        };
        check_buffer(what, crop, c, crop_grid.size)?;
        let Some(rect) = informative_rect(crop, c, crop_grid.size, crop_grid.size) else {
            return Ok(None);
        };
        let plan = ego_to_global_plan_rect(frame, pose, crop_grid, rect);
        let cplane = crop_grid.size * crop_grid.size;
        bayes_update(values, c, plane, &plan.taps, crop, cplane, config.bayes);
        Ok(Some(plan))
    }

    /// [`GlobalMap::register_occupancy`] of a [`WindowedCrop`] (e.g.
    /// `l2m_projection::occupancy_crop_windowed`): the same update, bit for
    /// bit, as registering its dense crop, reading and checking only the
    /// window (every cell outside it holds the fill in every channel, so
    /// carries no evidence). Returns the window of global cells that may
    /// have changed.
    pub fn register_occupancy_windowed(
        &mut self,
        pose: &Pose2,
        crop: &WindowedCrop,
    ) -> Result<Window, MapError> {
        let c = self.config.occupancy_classes;
        check_windowed("occupancy crop", crop, c)?;
        let Some(rect) = informative_rect_windowed(crop) else {
            return Ok(Window::default());
        };
        let plane = self.plane();
        let plan = ego_to_global_plan_rect(&self.frame, pose, &crop.grid, rect);
        // The window's planes with the fill appended to each, and the taps
        // pointing into them: the same values with the same weights.
        let area = crop.window_area();
        let lplane = area + 1;
        let mut local = Vec::with_capacity(c * lplane);
        for k in 0..c {
            local.extend_from_slice(&crop.data[k * area..(k + 1) * area]);
            local.push(crop.fill);
        }
        let g = crop.grid.size;
        let taps: Vec<Tap> = plan
            .taps
            .iter()
            .map(|tap| {
                let mut t = *tap;
                for s in &mut t.src {
                    let (r, col) = (*s / g, *s % g);
                    *s = if r >= crop.row0
                        && r < crop.row0 + crop.rows
                        && col >= crop.col0
                        && col < crop.col0 + crop.cols
                    {
                        (r - crop.row0) * crop.cols + (col - crop.col0)
                    } else {
                        area
                    };
                }
                t
            })
            .collect();
        bayes_update(
            &mut self.occupancy,
            c,
            plane,
            &taps,
            &local,
            lplane,
            self.config.bayes,
        );
        self.refresh_explored(&plan.taps);
        Ok(plan.window)
    }

    /// The explored mask at the targets of `taps`, from the occupancy.
    fn refresh_explored(&mut self, taps: &[Tap]) {
        let c = self.config.occupancy_classes;
        let n = self.plane();
        let t = self.config.explored_threshold;
        for tap in taps {
            let i = tap.target;
            let max = (0..c)
                .map(|k| self.occupancy[k * n + i])
                .fold(f32::MIN, f32::max);
            self.explored[i] = max > t;
        }
    }

    /// Bayes-updates the occupancy `P` with a `3 x G x G` egocentric
    /// observation (e.g. `l2m_projection::occupancy_crop`) taken at `pose`,
    /// and refreshes the explored mask where it changed.
    ///
    /// Cells where the observation is uniform (all channels equal) carry no
    /// evidence, so only the bounding box of the crop's other cells is
    /// resampled: registering the reference's full 384 single-frame grid
    /// costs about as much as its 64 centre. Returns the window of global
    /// cells that may have changed (empty if the crop is uniform).
    pub fn register_occupancy(
        &mut self,
        pose: &Pose2,
        crop: &[f32],
        crop_grid: &EgoGrid,
    ) -> Result<Window, MapError> {
        let Some(plan) = self.register_bayes(BayesLayer::Occupancy, pose, crop, crop_grid)? else {
            return Ok(Window::default());
        };
        self.refresh_explored(&plan.taps);
        Ok(plan.window)
    }

    /// Bayes-updates the semantic map `M` with a `27 x G x G` class
    /// distribution (e.g. the ensemble mean) taken at `pose`. Only the
    /// non-uniform part of the crop is visited, as for
    /// [`GlobalMap::register_occupancy`]; returns the window that may have
    /// changed.
    pub fn register_semantic(
        &mut self,
        pose: &Pose2,
        crop: &[f32],
        crop_grid: &EgoGrid,
    ) -> Result<Window, MapError> {
        Ok(self
            .register_bayes(BayesLayer::Semantic, pose, crop, crop_grid)?
            .map_or_else(Window::default, |plan| plan.window))
    }

    /// Accumulates a `27 x G x G` per-class variance crop taken at `pose`
    /// into `V` with the configured [`UncertaintyMode`]. Every map cell whose
    /// centre falls inside the crop counts as one observation. Returns the
    /// crop's window.
    pub fn register_uncertainty(
        &mut self,
        pose: &Pose2,
        crop: &[f32],
        crop_grid: &EgoGrid,
    ) -> Result<Window, MapError> {
        let c = self.config.semantic_classes;
        check_buffer("uncertainty crop", crop, c, crop_grid.size)?;
        let plan = ego_to_global_plan(&self.frame, pose, crop_grid);
        let n = self.plane();
        let cplane = crop_grid.size * crop_grid.size;
        // Each covered cell counts one observation; then class plane by
        // class plane (each cell's classes are independent).
        let inv: Vec<f32> = plan
            .taps
            .iter()
            .map(|tap| {
                self.counts[tap.target] += 1;
                1.0 / self.counts[tap.target] as f32
            })
            .collect();
        for k in 0..c {
            let src = &crop[k * cplane..(k + 1) * cplane];
            let dst = &mut self.uncertainty[k * n..(k + 1) * n];
            match self.config.uncertainty {
                UncertaintyMode::RunningMean => {
                    for (tap, &inv) in plan.taps.iter().zip(&inv) {
                        let v = tap.sample(src);
                        let old = dst[tap.target];
                        dst[tap.target] = old + (v - old) * inv;
                    }
                }
                UncertaintyMode::Halving { threshold } => {
                    for tap in &plan.taps {
                        let v = tap.sample(src);
                        if v > threshold {
                            let e = &mut dst[tap.target];
                            *e = 0.5 * (*e + v);
                        }
                    }
                }
            }
        }
        Ok(plan.window)
    }

    /// Cuts channels `channels` of `layer` into the ego frame of `pose` as a
    /// `channels.len() x G x G` channel-major buffer (bilinear; outside the
    /// map the layer's initial value).
    pub fn ego_crop_channels(
        &self,
        layer: Layer,
        channels: &[usize],
        pose: &Pose2,
        crop_grid: &EgoGrid,
    ) -> Result<Vec<f32>, MapError> {
        let c = self.channels(layer);
        if let Some(&k) = channels.iter().find(|&&k| k >= c) {
            return Err(MapError::ChannelOutOfRange {
                layer: layer.name(),
                channel: k,
                channels: c,
            });
        }
        Ok(sample_global(
            &self.frame,
            pose,
            self.layer(layer),
            channels,
            crop_grid,
            self.initial_value(layer),
        ))
    }

    /// Cuts a whole layer into the ego frame of `pose`, `C x G x G`.
    pub fn ego_crop(&self, layer: Layer, pose: &Pose2, crop_grid: &EgoGrid) -> Vec<f32> {
        let channels: Vec<usize> = (0..self.channels(layer)).collect();
        sample_global(
            &self.frame,
            pose,
            self.layer(layer),
            &channels,
            crop_grid,
            self.initial_value(layer),
        )
    }

    /// The predictor's input `p_t`: the accumulated occupancy re-cut into
    /// the current ego frame, `3 x 64 x 64` (reference section 5.6 step 3).
    pub fn occupancy_input(&self, pose: &Pose2) -> Vec<f32> {
        self.ego_crop(
            Layer::Occupancy,
            pose,
            &EgoGrid::new(CROP_SIZE, self.config.cell),
        )
    }
}

/// [`informative_rect`] of a windowed crop, in crop coordinates: only the
/// window can hold cells whose channels differ.
fn informative_rect_windowed(crop: &WindowedCrop) -> Option<CropRect> {
    let r = informative_rect(&crop.data, crop.channels, crop.rows, crop.cols)?;
    Some(CropRect {
        r0: crop.row0 + r.r0,
        r1: crop.row0 + r.r1,
        c0: crop.col0 + r.c0,
        c1: crop.col0 + r.c1,
    })
}

/// The bounding box of the crop cells whose channels are not all equal.
/// `crop` is `c x rows x cols`, channel-major.
fn informative_rect(crop: &[f32], c: usize, rows: usize, cols: usize) -> Option<CropRect> {
    let plane = rows * cols;
    let mut rect: Option<CropRect> = None;
    for i in 0..plane {
        let v0 = crop[i];
        if (1..c).all(|k| crop[k * plane + i] == v0) {
            continue;
        }
        let (r, col) = (i / cols, i % cols);
        rect = Some(match rect {
            None => CropRect {
                r0: r,
                r1: r,
                c0: col,
                c1: col,
            },
            Some(q) => CropRect {
                r0: q.r0.min(r),
                r1: q.r1.max(r),
                c0: q.c0.min(col),
                c1: q.c1.max(col),
            },
        });
    }
    rect
}

/// `P <- P O / sum(P O)` over the covered cells of `plan`.
///
/// Class plane by class plane (each pass reads one plane of the crop and
/// of the map in the plan's order, where cell by cell each step touched
/// all 27 planes); every cell's sums still run over the classes in order,
/// so the result is the cell-by-cell formula's, bit for bit.
fn bayes_update(
    layer: &mut [f32],
    c: usize,
    plane: usize,
    taps: &[Tap],
    crop: &[f32],
    cplane: usize,
    mode: BayesMode,
) {
    let t = taps.len();
    if t == 0 {
        return;
    }
    // The observation of each class at each tap, then (in place) the
    // posterior.
    let mut post = vec![0f32; c * t];
    let mut lo = vec![f32::INFINITY; t];
    let mut hi = vec![f32::NEG_INFINITY; t];
    for (k, o) in post.chunks_exact_mut(t).enumerate() {
        let src = &crop[k * cplane..(k + 1) * cplane];
        for (((o, tap), lo), hi) in o.iter_mut().zip(taps).zip(&mut lo).zip(&mut hi) {
            let v = tap.sample(src);
            *o = v;
            *lo = lo.min(v);
            *hi = hi.max(v);
        }
    }
    let mut sum = vec![0f32; t];
    for (k, o) in post.chunks_exact_mut(t).enumerate() {
        let prior = &layer[k * plane..(k + 1) * plane];
        for ((o, tap), s) in o.iter_mut().zip(taps).zip(&mut sum) {
            let p = prior[tap.target];
            *o = match mode {
                BayesMode::Exact => p * (*o + OBSERVATION_EPS),
                BayesMode::Floor { floor } => p.max(floor) * o.max(floor),
            };
            *s += *o;
        }
    }
    let divide = |post: &mut [f32], by: &[f32]| {
        for o in post.chunks_exact_mut(t) {
            o.iter_mut().zip(by).for_each(|(o, &s)| *o /= s);
        }
    };
    divide(&mut post, &sum);
    if let BayesMode::Floor { floor } = mode {
        // Floor the normalised posterior again and renormalise.
        let mut sum2 = vec![0f32; t];
        for o in post.chunks_exact_mut(t) {
            for (o, s2) in o.iter_mut().zip(&mut sum2) {
                *o = o.max(floor);
                *s2 += *o;
            }
        }
        divide(&mut post, &sum2);
    }
    // A uniform observation carries no evidence (the prior stays exactly),
    // nor does one whose posterior cannot be normalised.
    let keep: Vec<bool> = lo
        .iter()
        .zip(&hi)
        .zip(&sum)
        .map(|((lo, hi), &s)| lo != hi && s > 0.0 && s.is_finite())
        .collect();
    for (k, o) in post.chunks_exact(t).enumerate() {
        let dst = &mut layer[k * plane..(k + 1) * plane];
        for ((&o, tap), &keep) in o.iter().zip(taps).zip(&keep) {
            if keep {
                dst[tap.target] = o;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::warp::ego_to_global_plan;

    /// The update cell by cell, as it was written first: the reference.
    fn bayes_update_cellwise(
        layer: &mut [f32],
        c: usize,
        plane: usize,
        plan: &Plan,
        crop: &[f32],
        crop_grid: &EgoGrid,
        mode: BayesMode,
    ) {
        let cplane = crop_grid.size * crop_grid.size;
        let mut obs = vec![0f32; c];
        let mut post = vec![0f32; c];
        for tap in &plan.taps {
            let i = tap.target;
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for k in 0..c {
                let o = tap.sample(&crop[k * cplane..(k + 1) * cplane]);
                obs[k] = o;
                lo = lo.min(o);
                hi = hi.max(o);
            }
            if lo == hi {
                continue;
            }
            let mut sum = 0f32;
            match mode {
                BayesMode::Exact => {
                    for k in 0..c {
                        post[k] = layer[k * plane + i] * (obs[k] + OBSERVATION_EPS);
                        sum += post[k];
                    }
                    if !(sum > 0.0 && sum.is_finite()) {
                        continue;
                    }
                    for k in 0..c {
                        layer[k * plane + i] = post[k] / sum;
                    }
                }
                BayesMode::Floor { floor } => {
                    for k in 0..c {
                        post[k] = layer[k * plane + i].max(floor) * obs[k].max(floor);
                        sum += post[k];
                    }
                    if !(sum > 0.0 && sum.is_finite()) {
                        continue;
                    }
                    let mut sum2 = 0f32;
                    for p in post.iter_mut() {
                        *p = (*p / sum).max(floor);
                        sum2 += *p;
                    }
                    for k in 0..c {
                        layer[k * plane + i] = post[k] / sum2;
                    }
                }
            }
        }
    }

    #[test]
    fn plane_by_plane_bayes_equals_the_cell_by_cell_update() {
        let mut rng = l2m_core::Rng::new(11);
        let (g, c, n) = (16usize, 5usize, 40usize);
        let grid = EgoGrid::new(g, 0.1);
        let frame = MapFrame::new(Pose2::new(0.0, 0.0, 0.0), EgoGrid::new(n, 0.1));
        for (step, mode) in [
            BayesMode::Exact,
            BayesMode::Floor { floor: 1e-3 },
            BayesMode::Exact,
            BayesMode::Floor { floor: 0.05 },
        ]
        .into_iter()
        .enumerate()
        {
            let pose = Pose2::new(0.13 * step as f32, -0.21, 0.4 + step as f32);
            let plan = ego_to_global_plan(&frame, &pose, &grid);
            assert!(!plan.taps.is_empty());
            let mut crop: Vec<f32> = (0..c * g * g).map(|_| rng.f32()).collect();
            // Uniform cells (no evidence), zeros, and one NaN.
            for i in (0..g * g).step_by(7) {
                for k in 0..c {
                    crop[k * g * g + i] = 0.2;
                }
            }
            crop[3] = 0.0;
            crop[g * g + 9] = f32::NAN;
            let mut layer: Vec<f32> = (0..c * n * n).map(|_| rng.f32()).collect();
            layer[5] = 0.0;
            let mut want = layer.clone();
            bayes_update(
                &mut layer,
                c,
                n * n,
                &plan.taps,
                &crop,
                grid.size * grid.size,
                mode,
            );
            bayes_update_cellwise(&mut want, c, n * n, &plan, &crop, &grid, mode);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&layer), bits(&want), "{mode:?}");
        }
    }
}
