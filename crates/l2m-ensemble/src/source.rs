//! The learned semantic source of L2M (reference section 5.6, steps 3 to 5)
//! and the one recipe for its input `s_t`.
//!
//! [`projected_segmentation`] makes `s_t`, the segmenter's labels
//! ground-projected into the `27 x G x G` histogram, from an observation of
//! any size: RGB area-averaged to the segmenter size, depth nearest-resized
//! and the camera rescaled to that size (the training data's `downsample`
//! mode). Training ([`crate::project_dataset`]), the active data collection,
//! `map-eval` and the agent ([`LearnedSource`]) all call it, so train- and
//! test-time inputs cannot drift apart.
//!
//! [`LearnedSource`] runs the segmenter and the ensemble on the accumulated
//! occupancy crop `p_t` and `s_t`. Its frame carries the ensemble mean and
//! per-class variance (registered into `M` and `V`), the predicted
//! occupancy, the segmentation and every member's semantic probabilities
//! (the active-training objectives need them).

use std::borrow::Cow;
use std::path::Path;
use std::sync::Arc;

use l2m_core::classes::NUM_SEMANTIC;
use l2m_core::image::{DepthImage, LabelImage, RgbImage};
use l2m_core::{
    CameraIntrinsics, EgoGrid, MapPredictor, Segmenter, SemanticFrame, SemanticInput,
    SemanticSource, SourceError,
};
use l2m_nn::Backend;
use l2m_projection::{ProjectionParams, downsample_area, resize_nearest, semantic_histogram};

use crate::error::{EnsembleError, Result};
use crate::models::{Ensemble, ImageSegmenter, PredictStats};

/// Side of the segmenter's input images (the reference's 128).
pub const SEGMENTER_IMAGE_SIZE: usize = 128;

/// How `s_t` is made: the segmenter's input size, the point filters and
/// the crop geometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmProjection {
    /// Side of the segmenter input ([`SEGMENTER_IMAGE_SIZE`]).
    pub image_size: usize,
    /// Point filters of the ground projection (the reference's).
    pub params: ProjectionParams,
    /// The crop geometry (64 x 64 at 0.1 m).
    pub grid: EgoGrid,
}

impl Default for SegmProjection {
    fn default() -> Self {
        Self {
            image_size: SEGMENTER_IMAGE_SIZE,
            params: ProjectionParams::default(),
            grid: EgoGrid::default(),
        }
    }
}

/// `s_t` and the labels it was projected from.
#[derive(Clone, Debug, PartialEq)]
pub struct ProjectedSegmentation {
    /// The segmenter's labels at `image_size x image_size`.
    pub labels: LabelImage,
    /// The projected histogram, `27 x G x G` channel-major.
    pub crop: Vec<f32>,
}

/// Makes `s_t` for one observation (see the module docs). `camera` is the
/// camera of `depth`; RGB must be the segmenter size or an integer multiple
/// of it.
pub fn projected_segmentation(
    segmenter: &mut dyn Segmenter,
    rgb: &RgbImage,
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    how: &SegmProjection,
) -> Result<ProjectedSegmentation> {
    let n = how.image_size;
    let rgb: Cow<'_, RgbImage> = if rgb.width == n && rgb.height == n {
        Cow::Borrowed(rgb)
    } else if n > 0
        && rgb.width > 0
        && rgb.height > 0
        && rgb.width.is_multiple_of(n)
        && rgb.height.is_multiple_of(n)
    {
        Cow::Owned(downsample_area(rgb, n, n))
    } else {
        return Err(EnsembleError::Shape {
            what: "segmenter input RGB (the segmenter size or an integer multiple of it, for area downsampling)".into(),
            expected: vec![n, n],
            got: vec![rgb.height, rgb.width],
        });
    };
    let depth: Cow<'_, DepthImage> = if depth.width == n && depth.height == n {
        Cow::Borrowed(depth)
    } else {
        Cow::Owned(resize_nearest(depth, n, n))
    };
    let camera = camera.with_size(n, n);
    let labels = segmenter.segment_labels(&rgb)?;
    let crop = semantic_histogram(
        &labels,
        &depth,
        &camera,
        &how.params,
        &how.grid,
        NUM_SEMANTIC,
    )
    .map_err(|e| EnsembleError::Projection {
        what: "segmentation".into(),
        message: e.to_string(),
    })?;
    Ok(ProjectedSegmentation {
        labels,
        crop: crop.data,
    })
}

/// The segmenter + ensemble source.
pub struct LearnedSource {
    segmenter: ImageSegmenter,
    ensemble: Ensemble,
    /// How `s_t` is made.
    pub projection: SegmProjection,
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
        .map_err(|e| source_error("segmentation", step, e))?;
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
