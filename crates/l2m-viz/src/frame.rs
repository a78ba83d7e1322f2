//! What one step shows, in the form both the live agent and an episode
//! recording (`l2m-record`'s `l2m.episode` MCAP) can supply: the step record,
//! the observation, named map arrays and a few extras. Live runs build it
//! from the agent's [`l2m_core::StepFrame`] ([`crate::capture`]); replay reads it
//! back from the file, so both log the same entities.

use std::collections::BTreeMap;

use l2m_core::image::{DepthImage, LabelImage, RgbImage};
use l2m_core::{CameraIntrinsics, Pose2};
use l2m_record::{Array, StepRecord};
use serde::{Deserialize, Serialize};

/// Named map arrays (`C x H x W`, f32), the `/map/<name>` channels of an
/// episode recording.
pub type MapSet = BTreeMap<String, Array<f32>>;

/// The map names written by [`crate::capture`] and read by the visualiser
/// and the figure strips.
pub mod maps {
    /// Accumulated occupancy crop `p_t` given to the predictor, `[3, G, G]`
    /// (void, occupied, free probabilities).
    pub const EGO_OCCUPANCY_INPUT: &str = "ego/occupancy_input";
    /// Predicted occupancy crop, `[3, G, G]` (learned maps only).
    pub const EGO_OCCUPANCY: &str = "ego/occupancy";
    /// Predicted egocentric semantic distribution, `[27, G, G]`.
    pub const EGO_SEMANTIC: &str = "ego/semantic";
    /// Argmax of the global semantic map, class index as f32, `[1, N, N]`.
    pub const GLOBAL_SEMANTIC: &str = "global/semantic";
    /// Argmax of the global occupancy map (0 void, 1 occupied, 2 free), `[1, N, N]`.
    pub const GLOBAL_OCCUPANCY: &str = "global/occupancy";
    /// Probability of the target class in the global map, `[1, N, N]`.
    pub const TARGET_PROBABILITY: &str = "global/target_probability";
    /// Accumulated uncertainty (ensemble variance) of the target class, `[1, N, N]`.
    pub const TARGET_UNCERTAINTY: &str = "global/target_uncertainty";
    /// Explored mask handed to the goal policy (0 or 1), `[1, N, N]`.
    pub const EXPLORED: &str = "global/explored";
    /// The learned segmenter's image labels, 27-class indices as f32, `[1, H, W]`.
    pub const SEGMENTATION: &str = "image/segmentation";
    /// Ground-truth top-down semantics of the house in the map frame, `[1, N, N]`
    /// (step 0 only, when ground truth is recorded).
    pub const GT_SEMANTIC: &str = "gt/semantic";
}

/// Per-step values beside the step record, stored in its `extra` field.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepExtra {
    /// The agent's global map cell `[row, col]`.
    #[serde(default)]
    pub agent_cell: Option<[usize; 2]>,
    /// The local policy's planned path, `[row, col]` cells from the agent.
    #[serde(default)]
    pub path: Vec<[usize; 2]>,
    /// Geodesic distance to the nearest goal view point, metres (oracle).
    #[serde(default)]
    pub distance_to_goal: Option<f32>,
    /// Mean entropy (nats) of the semantic distribution over explored cells.
    #[serde(default)]
    pub map_entropy: Option<f32>,
}

impl StepExtra {
    /// Parses the `extra` JSON of a step record (missing fields default).
    pub fn from_json(v: &serde_json::Value) -> Result<Self, serde_json::Error> {
        if v.is_null() {
            Ok(Self::default())
        } else {
            serde_json::from_value(v.clone())
        }
    }
}

/// What is fixed for an episode: stored in the recording's `params`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeHeader {
    /// Episode id (`val_12`).
    pub episode_id: String,
    /// Scene id.
    pub scene: String,
    /// The target class's name (27-class vocabulary).
    pub target: String,
    /// The target's 27-class index.
    pub target_index: usize,
    /// The camera of the observations.
    pub camera: CameraIntrinsics,
    /// The episode's first pose: the global map's frame.
    pub start: Pose2,
    /// Side of the global map, cells.
    pub map_size: usize,
    /// Cell side of the global map, metres.
    pub map_cell: f32,
    /// Method label (`L2M-Active-UpperBound`, ...).
    #[serde(default)]
    pub method: String,
    /// Ground-truth goal view points as global map cells `[row, col]`
    /// (those inside the map), when ground truth is recorded.
    #[serde(default)]
    pub gt_view_points: Vec<[usize; 2]>,
}

impl EpisodeHeader {
    /// The header as the recording's `params` JSON.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("the header serialises")
    }
}

/// Ground truth shown beside the predictions (when switched on).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GroundTruth {
    /// Top-down semantics in the map frame, `[1, N, N]` class indices.
    pub semantic: Option<Array<f32>>,
    /// Goal view points, global map cells `[row, col]`.
    pub view_points: Vec<[usize; 2]>,
}

/// One step, borrowed: everything [`crate::EpisodeViz::log_step`] shows.
#[derive(Clone, Copy, Debug)]
pub struct VizStep<'a> {
    /// Step, pose, action, goal cell, stop decision.
    pub record: &'a StepRecord,
    /// Agent cell, planned path, distance to goal, map entropy.
    pub extra: &'a StepExtra,
    /// RGB observation.
    pub rgb: &'a RgbImage,
    /// Depth observation, metres.
    pub depth: &'a DepthImage,
    /// Ground-truth image labels, if the observation has them.
    pub labels: Option<&'a LabelImage>,
    /// The map arrays of this step (may be empty: replayed steps without a
    /// snapshot).
    pub maps: &'a MapSet,
}
