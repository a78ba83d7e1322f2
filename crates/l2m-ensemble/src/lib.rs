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
//! Depends on l2m-core, l2m-nn, l2m-record, l2m-projection (plus serde,
//! safetensors and thiserror); never on the CLI, world or runner crates.

pub mod error;
pub mod finetune;
pub mod models;
pub mod preset;
pub mod stats;
pub mod train;

pub use error::{EnsembleError, Result};
pub use finetune::{OfflineEnsemble, finetune_member};
pub use models::{
    Ensemble, EnsemblePrediction, FinetuneInfo, ImageSegmenter, Manifest, MapPredictor,
    MemberProbs, Segmenter, TrainingInfo,
};
pub use preset::{LrSchedule, Preset, PresetConfig};
pub use stats::EnsembleStats;
pub use train::{
    InitWeights, ModelKind, TrainOptions, TrainOutcome, project_dataset, train_model,
    write_ensemble_manifest,
};
