//! `l2m-projection`: ground projection of one frame into the egocentric
//! crop frame, and the matching ground-truth crops.
//!
//! * [`depth`]: planar depth (metres) to camera points with the reference
//!   camera model ([`l2m_core::CameraIntrinsics::unproject`]), the reference
//!   filters (`0.5 < d < 3.0` m, below 2.25 m above the floor), the occupancy
//!   label (occupied above 0.25 m), and the per-cell occupancy probabilities
//!   of reference section 3.6 ([`occupancy_crop`], `3 x G x G`; `G = 64` for
//!   the predictor, `G = 384` for the full-size single-frame grid).
//! * [`semantic`]: hard labels into the reference histogram
//!   ([`semantic_histogram`], section 3.7, not renormalised, quirk Q12) and
//!   soft per-pixel class probabilities into a per-cell mean
//!   ([`semantic_probabilities`]).
//! * [`segmentation`]: the predictor's segmentation input `s_t`
//!   ([`projected_segmentation`]: any `l2m_core::Segmenter`'s labels through
//!   [`semantic_histogram`]), the one recipe training and the agent share.
//! * [`sensor`]: [`SensorProjection`], the semantic sensor through that
//!   histogram as an `l2m_core::SemanticSource` ("Sem. Sensor Proj.").
//! * [`remap`]: [`PinholeRemap`], images of any pinhole camera (a
//!   robot's) resampled to the model camera.
//! * [`gt`]: ground-truth crops ([`gt_crop`]) cut from a north-up world map
//!   in exactly the frame of the projections (quirk Q2 fixed by
//!   construction; the published offset as an option).
//!
//! Every crop is in the [`l2m_core::EgoGrid`] frame: the agent at cell
//! `((G-1)/2, (G-1)/2)` facing row 0, its right toward increasing column; a
//! camera point goes to (forward `= -Z`, right `= X`) and then to
//! [`l2m_core::EgoGrid::cell_of`]. Crops are channel-major `C x G x G`
//! [`EgoCrop`]s.
//!
//! Depth without a return (NaN, infinite, zero or negative) produces no
//! point; wrong image shapes are typed [`ProjectionError`]s.
//!
//! Dependency rule: depends on `l2m-core`, `glam` and `thiserror` only (the simulator
//! `l2m-world` only as a dev-dependency, for the frame-agreement test).

pub mod crop;
pub mod depth;
pub mod error;
pub mod gt;
pub mod remap;
pub mod resize;
pub mod segmentation;
pub mod semantic;
pub mod sensor;

pub use crop::EgoCrop;
pub use depth::{
    CameraPoint, OccupancyCounts, OutOfGrid, ProjectionParams, camera_points, ego_offsets,
    filtered_points, is_return, occupancy_counts, occupancy_crop, occupancy_crop_windowed,
};
pub use error::ProjectionError;
pub use gt::{GtCropOptions, gt_crop, gt_crop_i64};
pub use remap::PinholeRemap;
pub use resize::{downsample_area, resize_nearest};
pub use segmentation::{
    ProjectedSegmentation, SEGMENTER_IMAGE_SIZE, SegmProjection, SegmentationError,
    projected_segmentation,
};
pub use semantic::{ClassProbabilities, semantic_histogram, semantic_probabilities};
pub use sensor::SensorProjection;
