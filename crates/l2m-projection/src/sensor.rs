//! The semantic-sensor source of the agent's per-frame evidence.
//!
//! A [`SemanticSource`] (the trait is `l2m-core`'s) turns one observation into a `27 x G x G`
//! egocentric class distribution (and optionally a per-class variance) that
//! the agent registers into its global map. [`SensorProjection`] is the
//! paper's "Sem. Sensor Proj." baseline: the simulator's semantic sensor
//! ground-projected with the reference histogram (section 3.7). A learned
//! map predictor (the L2M ensemble, `l2m-ensemble`'s `LearnedSource`)
//! implements the same trait, asks for the
//! accumulated occupancy crop `p_t` through
//! [`SemanticSource::wants_occupancy_input`], and returns its ensemble mean
//! and variance.

use crate::{ProjectionParams, resize_nearest, semantic_histogram};
use l2m_core::classes::NUM_SEMANTIC;
#[cfg(test)]
use l2m_core::image::LabelImage;
use l2m_core::{EgoGrid, SemanticFrame, SemanticInput, SemanticSource, SourceError};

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

impl SemanticSource for SensorProjection {
    fn name(&self) -> &str {
        "sem-sensor-proj"
    }

    fn frame(&mut self, input: &SemanticInput<'_>) -> Result<SemanticFrame, SourceError> {
        let labels = input
            .obs
            .semantic
            .as_ref()
            .ok_or(SourceError::MissingSemantic { step: input.step })?;
        let resized;
        let labels = match self.label_size {
            Some(s) if labels.width != s || labels.height != s => {
                resized = resize_nearest(labels, s, s);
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
        .map_err(|source| SourceError::Projection {
            what: "semantic sensor",
            step: input.step,
            source: Box::new(source),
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
    fn label_resize_takes_every_second_pixel_from_zero() {
        let data: Vec<u8> = (0..16).collect();
        let img = LabelImage::from_vec(4, 4, 1, data);
        let out = resize_nearest(&img, 2, 2);
        // Pixels (0,0), (2,0), (0,2), (2,2) of the 4 x 4 input.
        assert_eq!(out.data, vec![0, 2, 8, 10]);
    }
}
