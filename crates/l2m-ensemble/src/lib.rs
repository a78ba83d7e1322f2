//! `l2m-ensemble`: the learned half of L2M. The image segmenter and the
//! two-stage map predictor built on `l2m-nn` with `paper` and `small`
//! presets ([`preset`]); the ensemble of N members and its per-cell
//! statistics (mean, unbiased variance, entropy, BALD, variance objective;
//! [`stats`]) behind the [`MapPredictor`] and [`Segmenter`] traits
//! ([`models`]); and the training machinery ([`train`]): streaming,
//! seeded-shuffle training on MCAP datasets, validation loss, progress
//! lines, atomic checkpoints and bit-exact resume; and fine-tuning members
//! from an offline ensemble on active data ([`finetune`]).
//!
//! [`LearnedSource`] ([`source`]) is the L2M semantic source the agent
//! drives through `l2m_core::SemanticSource`, and [`projected_segmentation`]
//! the one recipe for its input `s_t`, shared by training, collection,
//! map evaluation and the agent.
//!
//! Depends on l2m-core, l2m-nn, l2m-record, l2m-projection (plus serde,
//! safetensors and thiserror); never on the CLI, world, agent or runner
//! crates. The traits it implements (`Segmenter`, `MapPredictor`,
//! `SemanticSource`) are `l2m-core`'s.

pub mod error;
pub mod finetune;
pub mod models;
pub mod preset;
pub mod source;
pub mod stats;
pub mod train;

pub use error::{EnsembleError, Result};
pub use finetune::{OfflineEnsemble, finetune_member};
pub use models::{
    Ensemble, EnsemblePrediction, FinetuneInfo, ImageSegmenter, Manifest, MapPredictor,
    MemberProbs, ModelError, PredictStats, Segmenter, TrainingInfo,
};
pub use preset::{LrSchedule, Preset, PresetConfig};
pub use source::{
    LearnedSource, ProjectedSegmentation, SEGMENTER_IMAGE_SIZE, SegmProjection,
    projected_segmentation,
};
pub use stats::EnsembleStats;
pub use train::{
    InitWeights, ModelKind, ProgressHook, TrainEvent, TrainOptions, TrainOutcome, TrainProgress,
    project_dataset, train_model, write_ensemble_manifest,
};
