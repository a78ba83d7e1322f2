//! The one recipe for the predictor's segmentation input `s_t`
//! (reference section 5.6, step 4): the segmenter's labels ground-projected
//! into the `27 x G x G` histogram, from an observation of any size. RGB is
//! area-averaged to the segmenter size, depth nearest-resized and the camera
//! rescaled to that size (the training data's `downsample` mode).
//! Training (`l2m_ensemble::project_dataset`), the active data collection,
//! map evaluation and the agent (`l2m_ensemble::LearnedSource`) all call
//! [`projected_segmentation`], so train- and test-time inputs cannot drift
//! apart. The segmenter is any [`Segmenter`] of `l2m-core`.

use std::borrow::Cow;

use l2m_core::classes::NUM_SEMANTIC;
use l2m_core::image::{DepthImage, LabelImage, RgbImage};
use l2m_core::{CameraIntrinsics, EgoGrid, ModelError, Segmenter};

use crate::error::ProjectionError;
use crate::{ProjectionParams, downsample_area, resize_nearest, semantic_histogram};

/// Why `s_t` could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SegmentationError {
    /// The RGB image is neither the segmenter size nor a multiple of it.
    #[error(
        "segmenter input RGB is {width}x{height}; expected {size}x{size} or an integer multiple of it (for area downsampling)"
    )]
    Input {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// The segmenter size.
        size: usize,
    },
    /// The segmenter failed.
    #[error("image segmenter: {0}")]
    Segmenter(#[source] ModelError),
    /// The ground projection rejected the labels or depth.
    #[error("projecting the segmentation: {0}")]
    Projection(#[source] ProjectionError),
}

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
) -> Result<ProjectedSegmentation, SegmentationError> {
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
        return Err(SegmentationError::Input {
            width: rgb.width,
            height: rgb.height,
            size: n,
        });
    };
    let depth: Cow<'_, DepthImage> = if depth.width == n && depth.height == n {
        Cow::Borrowed(depth)
    } else {
        Cow::Owned(resize_nearest(depth, n, n))
    };
    let camera = camera.with_size(n, n);
    let labels = segmenter
        .segment_labels(&rgb)
        .map_err(SegmentationError::Segmenter)?;
    let crop = semantic_histogram(
        &labels,
        &depth,
        &camera,
        &how.params,
        &how.grid,
        NUM_SEMANTIC,
    )
    .map_err(SegmentationError::Projection)?;
    Ok(ProjectedSegmentation {
        labels,
        crop: crop.data,
    })
}
