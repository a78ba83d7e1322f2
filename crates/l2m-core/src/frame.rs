//! [`StepFrame`]: what one step of a modular agent shows, as named borrowed
//! arrays (the observation, the egocentric crops and predictions, the
//! global map layers, the goal and the action). Observers (the rerun
//! visualiser, the episode recorder) consume it through [`FrameSource`], so
//! they need neither the agent's types nor the models behind it.

use crate::classes::SemanticClass;
use crate::geometry::Pose2;
use crate::grid::EgoGrid;
use crate::image::LabelImage;
use crate::obs::{Action, Observation};

/// The global map's layers after a step, all `N x N` planes channel-major.
#[derive(Clone, Debug)]
pub struct MapLayers<'a> {
    /// Map side N, cells.
    pub size: usize,
    /// Occupancy probabilities `P`, `3 x N x N` (void, occupied, free).
    pub occupancy: &'a [f32],
    /// The semantic layer the agent decides on, `27 x N x N` (the
    /// Bayes-fused `M`, or the current frame's for a single-view map).
    pub semantic: &'a [f32],
    /// The accumulated per-class uncertainty `V`, `27 x N x N`, when the
    /// semantic source gives a variance (an ensemble).
    pub uncertainty: Option<&'a [f32]>,
    /// The explored mask handed to the goal policy, `N x N`.
    pub explored: &'a [bool],
    /// The active-training scalar uncertainty `U`, `N x N` (active goals only).
    pub active_uncertainty: Option<Vec<f32>>,
}

/// The semantic source's egocentric outputs of a step, `G x G` crops.
#[derive(Clone, Debug)]
pub struct EgoLayers<'a> {
    /// The crop geometry.
    pub grid: EgoGrid,
    /// The accumulated occupancy crop `p_t` given to the source, `3 x G x G`.
    pub occupancy_input: Option<&'a [f32]>,
    /// Predicted occupancy probabilities, `3 x G x G` (learned sources).
    pub predicted_occupancy: Option<&'a [f32]>,
    /// The semantic distribution, `27 x G x G` (ensemble mean or projected sensor).
    pub semantic_mean: &'a [f32],
    /// Per-class ensemble variance, `27 x G x G`, if any.
    pub semantic_variance: Option<&'a [f32]>,
    /// The image segmentation the crop was projected from (learned segmenter).
    pub segmentation: Option<&'a LabelImage>,
    /// The blurred active-training uncertainty crop `u_t`, `G x G` (active goals).
    pub active_uncertainty: Option<&'a [f32]>,
}

/// One step of a modular agent, borrowed from it.
#[derive(Clone, Debug)]
pub struct StepFrame<'a> {
    /// The step just taken (0 for the first observation).
    pub step: usize,
    /// The pose of the observation.
    pub pose: Pose2,
    /// The episode's start pose (the map frame's origin).
    pub start: Pose2,
    /// The target class.
    pub target: SemanticClass,
    /// The observation of the step, when the caller attached it
    /// ([`StepFrame::with_step`]).
    pub obs: Option<&'a Observation>,
    /// The action chosen for it, when attached.
    pub action: Option<Action>,
    /// The global map.
    pub map: MapLayers<'a>,
    /// The semantic source's crops, once it has produced one.
    pub ego: Option<EgoLayers<'a>>,
    /// The agent's map cell `(row, col)`.
    pub agent_cell: Option<(usize, usize)>,
    /// The current long-term goal cell.
    pub goal: Option<(usize, usize)>,
    /// The local policy's planned path from the agent cell (may be empty).
    pub path: Vec<(usize, usize)>,
    /// True if the stop rule ended the episode at this step.
    pub stopped: bool,
}

impl<'a> StepFrame<'a> {
    /// The frame with the step's observation and action attached.
    pub fn with_step(mut self, obs: &'a Observation, action: Action) -> Self {
        self.obs = Some(obs);
        self.action = Some(action);
        self
    }

    /// The target's plane of the semantic layer, `N x N`.
    pub fn target_probability(&self) -> &'a [f32] {
        plane(self.map.semantic, self.map.size, self.target.index())
    }

    /// The target's plane of the uncertainty layer, `N x N`, if the map has one.
    pub fn target_uncertainty(&self) -> Option<&'a [f32]> {
        self.map
            .uncertainty
            .map(|u| plane(u, self.map.size, self.target.index()))
    }
}

fn plane(layer: &[f32], n: usize, k: usize) -> &[f32] {
    let cells = n * n;
    layer.get(k * cells..(k + 1) * cells).unwrap_or(&[])
}

/// Something that can show its last step as a [`StepFrame`] (the modular
/// agent); `None` before the first step. Building a frame may copy the
/// planned path, so observers call it only when something listens.
pub trait FrameSource {
    /// The last step.
    fn step_frame(&self) -> Option<StepFrame<'_>>;
}
