//! Where the agent's per-frame semantic evidence comes from.
//!
//! A [`SemanticSource`] turns one observation into a `27 x G x G`
//! egocentric class distribution (and optionally a per-class variance) that
//! the agent registers into its global map. [`SensorProjection`] is the
//! paper's "Sem. Sensor Proj." baseline: the simulator's semantic sensor
//! ground-projected with the reference histogram (section 3.7). A learned
//! map predictor (the L2M ensemble) implements the same trait, asks for the
//! accumulated occupancy crop `p_t` through
//! [`SemanticSource::wants_occupancy_input`], and returns its ensemble mean
//! and variance.

use l2m_core::classes::NUM_SEMANTIC;
use l2m_core::image::LabelImage;
use l2m_core::{CameraIntrinsics, EgoGrid, Observation};
use l2m_projection::{ProjectionParams, semantic_histogram};

use crate::error::AgentError;

/// What a source sees at one step.
#[derive(Clone, Copy, Debug)]
pub struct SemanticInput<'a> {
    /// The observation (RGB, depth in metres, semantic labels if the sensor is on, pose).
    pub obs: &'a Observation,
    /// The camera of the depth image.
    pub camera: &'a CameraIntrinsics,
    /// The accumulated occupancy re-cut into the current ego frame
    /// (`3 x 64 x 64`, reference section 5.6 step 3), when the source asked
    /// for it.
    pub occupancy_input: Option<&'a [f32]>,
    /// The agent step (0 at the first observation).
    pub step: usize,
}

/// One frame of semantic evidence in the egocentric crop frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SemanticFrame {
    /// Geometry of the crop (64 x 64 at 0.1 m for the reference).
    pub grid: EgoGrid,
    /// Class distribution, `27 x G x G` channel-major.
    pub mean: Vec<f32>,
    /// Per-class variance, `27 x G x G`, if the source has one (an ensemble).
    pub variance: Option<Vec<f32>>,
    /// The predicted occupancy probabilities `3 x G x G` (a learned
    /// predictor's first stage), if any.
    pub occupancy: Option<Vec<f32>>,
    /// The image segmentation the frame was projected from (learned
    /// segmenter labels), if any.
    pub segmentation: Option<LabelImage>,
    /// The projected segmentation `s_t` (`27 x G x G`) the predictor got, if any.
    pub projected_segmentation: Option<Vec<f32>>,
    /// Every ensemble member's semantic probabilities (`[N][27 x G x G]`),
    /// empty for sources without members.
    pub members: Vec<Vec<f32>>,
}

impl SemanticFrame {
    /// Checks the buffer lengths against `27 x G x G`.
    pub fn validate(&self, source_name: &str, step: usize) -> Result<(), AgentError> {
        let g = self.grid.size;
        let expected = NUM_SEMANTIC * g * g;
        let check = |field: &'static str, got: usize| {
            if got == expected {
                Ok(())
            } else {
                Err(AgentError::FrameShape {
                    source_name: source_name.to_string(),
                    field,
                    got,
                    expected,
                    classes: NUM_SEMANTIC,
                    size: g,
                    step,
                })
            }
        };
        check("mean", self.mean.len())?;
        if let Some(v) = &self.variance {
            check("variance", v.len())?;
        }
        Ok(())
    }
}

/// A per-frame semantic map source: the semantic-sensor projection now, a
/// learned ensemble predictor later.
pub trait SemanticSource {
    /// A short name for messages and tables.
    fn name(&self) -> &str;

    /// Starts an episode; `seed` is the episode's seed (derive any randomness from it).
    fn reset(&mut self, seed: u64) {
        let _ = seed;
    }

    /// True if [`SemanticInput::occupancy_input`] should be filled (it costs
    /// one 3-channel re-cut of the global map per step).
    fn wants_occupancy_input(&self) -> bool {
        false
    }

    /// The semantic evidence of one observation.
    fn frame(&mut self, input: &SemanticInput<'_>) -> Result<SemanticFrame, AgentError>;
}

/// The ground projection of the simulator's semantic sensor (the paper's
/// "Sem. Sensor Proj."): hard labels through the reference histogram of
/// section 3.7 into a `27 x G x G` crop, no variance.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorProjection {
    /// Point filters (the reference's by default).
    pub params: ProjectionParams,
    /// The crop geometry (64 x 64 at 0.1 m).
    pub grid: EgoGrid,
    /// Side the label image is resized to (nearest neighbour) before
    /// projection: the reference segments at 128 x 128, so the ground-truth
    /// segmentation option runs at 128 too. `None` keeps the sensor's size.
    pub label_size: Option<usize>,
}

impl Default for SensorProjection {
    fn default() -> Self {
        Self {
            params: ProjectionParams::default(),
            grid: EgoGrid::default(),
            label_size: Some(128),
        }
    }
}

/// Resizes a one-channel label image by nearest neighbour with PyTorch's
/// `nearest` rule: output `(u, v)` takes input
/// `(floor(u * W_in / W_out), floor(v * H_in / H_out))`.
pub fn resize_labels(labels: &LabelImage, width: usize, height: usize) -> LabelImage {
    let mut out = LabelImage::new(width, height, 1, 0);
    if labels.width == 0 || labels.height == 0 {
        return out;
    }
    for v in 0..height {
        let sv = (v * labels.height / height.max(1)).min(labels.height - 1);
        for u in 0..width {
            let su = (u * labels.width / width.max(1)).min(labels.width - 1);
            out.data[v * width + u] = labels.data[(sv * labels.width + su) * labels.channels];
        }
    }
    out
}

impl SemanticSource for SensorProjection {
    fn name(&self) -> &str {
        "sem-sensor-proj"
    }

    fn frame(&mut self, input: &SemanticInput<'_>) -> Result<SemanticFrame, AgentError> {
        let labels = input
            .obs
            .semantic
            .as_ref()
            .ok_or(AgentError::MissingSemantic { step: input.step })?;
        let resized;
        let labels = match self.label_size {
            Some(s) if labels.width != s || labels.height != s => {
                resized = resize_labels(labels, s, s);
                &resized
            }
            _ => labels,
        };
        let crop = semantic_histogram(
            labels,
            &input.obs.depth,
            input.camera,
            &self.params,
            &self.grid,
            NUM_SEMANTIC,
        )
        .map_err(|source| AgentError::Projection {
            what: "semantic sensor",
            step: input.step,
            source,
        })?;
        Ok(SemanticFrame {
            grid: self.grid,
            mean: crop.data,
            variance: None,
            occupancy: None,
            segmentation: None,
            projected_segmentation: None,
            members: Vec::new(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resize_labels_takes_every_second_pixel_from_zero() {
        let data: Vec<u8> = (0..16).collect();
        let img = LabelImage::from_vec(4, 4, 1, data);
        let out = resize_labels(&img, 2, 2);
        // Pixels (0,0), (2,0), (0,2), (2,2) of the 4 x 4 input.
        assert_eq!(out.data, vec![0, 2, 8, 10]);
    }

    #[test]
    fn frame_shape_errors_name_the_field() {
        let f = SemanticFrame {
            grid: EgoGrid::new(4, 0.1),
            mean: vec![0.0; NUM_SEMANTIC * 16],
            variance: Some(vec![0.0; 5]),
            occupancy: None,
            segmentation: None,
            projected_segmentation: None,
            members: Vec::new(),
        };
        let e = f.validate("ens", 3).unwrap_err().to_string();
        assert!(e.contains("`ens` returned variance with 5 values"), "{e}");
        assert!(e.contains("expected 432 (27 x 4 x 4)"), "{e}");
    }
}
