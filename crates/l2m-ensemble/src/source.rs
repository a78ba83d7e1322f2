//! The learned semantic source of L2M (reference section 5.6, steps 3 to 5).
//!
//! Its input `s_t` comes from [`projected_segmentation`], the one recipe
//! (in `l2m-projection`, re-exported here) that training
//! ([`crate::project_dataset`]), the active data collection, map evaluation
//! and the agent all call, so train- and test-time inputs cannot drift
//! apart.
//!
//! [`LearnedSource`] runs the segmenter and the ensemble on the accumulated
//! occupancy crop `p_t` and `s_t`. Its frame carries the ensemble mean and
//! per-class variance (registered into `M` and `V`), the predicted
//! occupancy, the segmentation and every member's semantic probabilities
//! (the active-training objectives need them).

use std::path::Path;
use std::sync::Arc;

use l2m_core::{MapPredictor, SemanticFrame, SemanticInput, SemanticSource, SourceError};
use l2m_nn::Backend;
pub use l2m_projection::segmentation::{
    ProjectedSegmentation, SEGMENTER_IMAGE_SIZE, SegmProjection, projected_segmentation,
};

use crate::error::{EnsembleError, Result};
use crate::models::{Ensemble, ImageSegmenter, PredictStats};

/// The segmenter + ensemble source.
pub struct LearnedSource {
    segmenter: ImageSegmenter,
    ensemble: Ensemble,
    /// How `s_t` is made.
    pub projection: SegmProjection,
    /// Whether the networks run on the calling thread only
    /// ([`l2m_nn::sequential`]), for callers that keep every core busy
    /// with other episodes.
    sequential: bool,
    name: String,
}

impl std::fmt::Debug for LearnedSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LearnedSource")
            .field("name", &self.name)
            .field("members", &self.ensemble.n_members())
            .field("projection", &self.projection)
            .finish()
    }
}

impl LearnedSource {
    /// A source from loaded models, named `name` in messages and tables.
    pub fn new(segmenter: ImageSegmenter, ensemble: Ensemble, name: impl Into<String>) -> Self {
        Self {
            segmenter,
            ensemble,
            projection: SegmProjection::default(),
            sequential: false,
            name: name.into(),
        }
    }

    /// Runs the segmenter and the members on the calling thread only
    /// (`true`), or lets their ops split across the rayon pool (`false`,
    /// the default). The outputs are the same either way; with one episode
    /// per core (`eval --threads N`) the first keeps each core on its own
    /// episode instead of handing small ops back and forth.
    pub fn with_sequential(mut self, on: bool) -> Self {
        self.sequential = on;
        self
    }

    /// Loads the segmenter from `segmenter_dir` (`segmenter.json`) and the
    /// ensemble from `ensemble_dir` (`ensemble.json`).
    pub fn load(
        segmenter_dir: &Path,
        ensemble_dir: &Path,
        backend: Arc<dyn Backend>,
        name: impl Into<String>,
    ) -> Result<Self> {
        let segmenter = ImageSegmenter::load(segmenter_dir, backend.clone())?;
        let ensemble = Ensemble::load(ensemble_dir, backend)?;
        Ok(Self::new(segmenter, ensemble, name))
    }

    /// Number of ensemble members.
    pub fn n_members(&self) -> usize {
        self.ensemble.n_members()
    }
}

fn source_error(what: &'static str, step: usize, e: EnsembleError) -> SourceError {
    match e {
        EnsembleError::Projection { .. } => SourceError::Projection {
            what,
            step,
            source: Box::new(e),
        },
        e => SourceError::Model {
            what,
            step,
            source: Box::new(e),
        },
    }
}

impl SemanticSource for LearnedSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn wants_occupancy_input(&self) -> bool {
        true
    }

    fn frame(
        &mut self,
        input: &SemanticInput<'_>,
    ) -> std::result::Result<SemanticFrame, SourceError> {
        if self.sequential {
            l2m_nn::sequential(|| self.frame_here(input))
        } else {
            self.frame_here(input)
        }
    }
}

impl LearnedSource {
    fn frame_here(
        &mut self,
        input: &SemanticInput<'_>,
    ) -> std::result::Result<SemanticFrame, SourceError> {
        let step = input.step;
        let occ = input.occupancy_input.ok_or_else(|| SourceError::Model {
            what: "map predictor",
            step,
            source: "no accumulated occupancy crop p_t was given".into(),
        })?;
        let segm = projected_segmentation(
            &mut self.segmenter,
            &input.obs.rgb,
            &input.obs.depth,
            input.camera,
            &self.projection,
        )
        .map_err(|e| match e {
            l2m_projection::SegmentationError::Segmenter(m) => SourceError::Model {
                what: "segmentation",
                step,
                source: Box::new(m),
            },
            e => SourceError::Projection {
                what: "segmentation",
                step,
                source: Box::new(e),
            },
        })?;
        let g = self.projection.grid.size;
        let pred = self
            .ensemble
            .predict_mean_variance(occ, &segm.crop, g)
            .map_err(|e| source_error("map predictor", step, e))?;
        Ok(SemanticFrame {
            grid: self.projection.grid,
            mean: pred.semantic.mean,
            variance: Some(pred.semantic.variance),
            occupancy: Some(pred.occupancy.mean),
            segmentation: Some(segm.labels),
            projected_segmentation: Some(segm.crop),
            members: pred.semantic.members,
        })
    }
}
