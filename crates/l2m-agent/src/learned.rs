//! The learned semantic source of L2M (reference section 5.6, steps 3 to 5):
//! the image segmenter's labels ground-projected into the `27 x 64 x 64`
//! histogram `s_t`, and the ensemble of two-stage map predictors run on the
//! accumulated occupancy crop `p_t` and `s_t`. Its frame carries the
//! ensemble mean and per-class variance (registered into `M` and `V`), the
//! predicted occupancy, the segmentation and every member's semantic
//! probabilities (the active-training objectives need them).
//!
//! The images are brought to the segmenter size exactly as the training
//! data were made (`l2m-collect`'s `downsample` mode): RGB area-averaged,
//! depth nearest-resized, the camera rescaled to that size.

use std::borrow::Cow;
use std::path::Path;
use std::sync::Arc;

use l2m_core::EgoGrid;
use l2m_core::classes::NUM_SEMANTIC;
use l2m_core::image::{DepthImage, RgbImage};
use l2m_ensemble::{Ensemble, ImageSegmenter, MapPredictor, Segmenter};
use l2m_nn::Backend;
use l2m_projection::{ProjectionParams, downsample_area, resize_nearest, semantic_histogram};

use crate::error::AgentError;
use crate::source::{SemanticFrame, SemanticInput, SemanticSource};

/// The segmenter + ensemble source.
pub struct LearnedSource {
    segmenter: ImageSegmenter,
    ensemble: Ensemble,
    /// Point filters of the segmentation projection (the reference's).
    pub params: ProjectionParams,
    /// The crop geometry (64 x 64 at 0.1 m).
    pub grid: EgoGrid,
    /// Side of the segmenter input (128).
    pub image_size: usize,
    name: String,
}

impl std::fmt::Debug for LearnedSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LearnedSource")
            .field("name", &self.name)
            .field("members", &self.ensemble.n_members())
            .field("image_size", &self.image_size)
            .finish()
    }
}

impl LearnedSource {
    /// A source from loaded models, named `name` in messages and tables.
    pub fn new(segmenter: ImageSegmenter, ensemble: Ensemble, name: impl Into<String>) -> Self {
        Self {
            segmenter,
            ensemble,
            params: ProjectionParams::default(),
            grid: EgoGrid::default(),
            image_size: 128,
            name: name.into(),
        }
    }

    /// Loads the segmenter from `segmenter_dir` (`segmenter.json`) and the
    /// ensemble from `ensemble_dir` (`ensemble.json`).
    pub fn load(
        segmenter_dir: &Path,
        ensemble_dir: &Path,
        backend: Arc<dyn Backend>,
        name: impl Into<String>,
    ) -> Result<Self, AgentError> {
        let segmenter = ImageSegmenter::load(segmenter_dir, backend.clone()).map_err(|e| {
            AgentError::Model {
                what: format!("segmenter in {}", segmenter_dir.display()),
                message: e.to_string(),
            }
        })?;
        let ensemble = Ensemble::load(ensemble_dir, backend).map_err(|e| AgentError::Model {
            what: format!("ensemble in {}", ensemble_dir.display()),
            message: e.to_string(),
        })?;
        Ok(Self::new(segmenter, ensemble, name))
    }

    /// Number of ensemble members.
    pub fn n_members(&self) -> usize {
        self.ensemble.n_members()
    }

    fn rgb_at_size<'a>(
        &self,
        rgb: &'a RgbImage,
        step: usize,
    ) -> Result<Cow<'a, RgbImage>, AgentError> {
        let n = self.image_size;
        if rgb.width == n && rgb.height == n {
            return Ok(Cow::Borrowed(rgb));
        }
        if !rgb.width.is_multiple_of(n)
            || !rgb.height.is_multiple_of(n)
            || rgb.width == 0
            || rgb.height == 0
        {
            return Err(AgentError::Model {
                what: format!("segmenter input at step {step}"),
                message: format!(
                    "RGB is {}x{}; expected a multiple of the segmenter size {n}x{n} (area downsampling)",
                    rgb.width, rgb.height
                ),
            });
        }
        Ok(Cow::Owned(downsample_area(rgb, n, n)))
    }

    fn depth_at_size<'a>(&self, depth: &'a DepthImage) -> Cow<'a, DepthImage> {
        let n = self.image_size;
        if depth.width == n && depth.height == n {
            Cow::Borrowed(depth)
        } else {
            Cow::Owned(resize_nearest(depth, n, n))
        }
    }
}

impl SemanticSource for LearnedSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn wants_occupancy_input(&self) -> bool {
        true
    }

    fn frame(&mut self, input: &SemanticInput<'_>) -> Result<SemanticFrame, AgentError> {
        let step = input.step;
        let occ = input.occupancy_input.ok_or_else(|| AgentError::Model {
            what: format!("map predictor at step {step}"),
            message: "no accumulated occupancy crop p_t was given".into(),
        })?;
        let model_err = |what: &str, e: l2m_ensemble::EnsembleError| AgentError::Model {
            what: format!("{what} at step {step}"),
            message: e.to_string(),
        };
        let rgb = self.rgb_at_size(&input.obs.rgb, step)?;
        let depth = self.depth_at_size(&input.obs.depth);
        let camera = input.camera.with_size(depth.width, depth.height);
        let labels = self
            .segmenter
            .segment_labels(&rgb)
            .map_err(|e| model_err("segmenter", e))?;
        let segm = semantic_histogram(
            &labels,
            &depth,
            &camera,
            &self.params,
            &self.grid,
            NUM_SEMANTIC,
        )
        .map_err(|source| AgentError::Projection {
            what: "segmentation",
            step,
            source,
        })?;
        let pred = self
            .ensemble
            .predict_mean_variance(occ, &segm.data, self.grid.size)
            .map_err(|e| model_err("map predictor", e))?;
        Ok(SemanticFrame {
            grid: self.grid,
            mean: pred.semantic.mean,
            variance: Some(pred.semantic.variance),
            occupancy: Some(pred.occupancy.mean),
            segmentation: Some(labels),
            projected_segmentation: Some(segm.data),
            members: pred.semantic.members,
        })
    }
}
