//! `l2m-record`: MCAP storage for l2m's offline training data and for
//! per-episode recordings.
//!
//! * [`dataset`]: [`FrameSample`]s (RGB, depth in metres, image labels,
//!   pose, single-view and accumulated occupancy crops, ground-truth crops,
//!   optional projected segmentation) grouped in fixed-length sequences,
//!   written atomically by [`DatasetWriter`], streamed back sequence by
//!   sequence (or read at random) by [`DatasetReader`]; `--shard i/n` runs
//!   ([`Shard`]) are combined by [`merge_shards`] into the byte-identical file
//!   of an unsharded run.
//! * [`episode`]: [`EpisodeRecorder`] / [`EpisodeReader`] for one evaluation
//!   episode per file: observations, step records, map snapshots and the
//!   episode record.
//!
//! * [`bag`]: robot recordings in: the RGB-D frames and camera poses of a
//!   ROS 2 bag (CDR) or a Foxglove-schema recording, paired and placed for
//!   mapping ([`bag::RobotRun`]).
//!
//! Both use one MCAP channel per stream with documented schemas (the
//! `l2m.tensor` binary array encoding of [`tensor`], JSON for poses and step
//! records, and in episode files the Foxglove protobuf schemas for the
//! images, the camera and the transforms) so other tools, e.g. the Python
//! `mcap` reader, Foxglove and `rerun mcap convert`, can open them; the
//! layout is specified in `docs/formats.md (MCAP section)`. Files appear at their final
//! path only once complete; truncated or unfinished files are rejected with
//! [`Error::Truncated`] naming the file.
//!
//! Dependency rule: this crate depends on `l2m-core` (images, poses,
//! actions, class counts), `mcap`, `foxglove` (its message types only, no
//! default features), `glam` (the transform tree), `serde`, `serde_json` and `thiserror` only; no
//! model, world or runner crate.

pub mod bag;
mod container;
pub mod dataset;
pub mod episode;
pub mod error;
pub mod shard;
pub mod tensor;

pub use container::{TENSOR_MESSAGE_ENCODING, TENSOR_SCHEMA_ENCODING, temp_path};
pub use dataset::{
    DatasetInfo, DatasetMeta, DatasetReader, DatasetWriter, FrameSample, Resumed, Sequences,
    merge_shards, resume_marker,
};
pub use episode::{
    EpisodeInfo, EpisodeMeta, EpisodeReader, EpisodeRecorder, RecordedStep, StepRecord,
};
pub use error::{Error, Result};
pub use shard::Shard;
pub use tensor::{Array, Dtype, Element};
