//! Training presets: `paper` (reference sizes and hyper-parameters, §4.5) and
//! `small` (a CPU width and data budget).

use l2m_nn::optim::AdamConfig;
use serde::{Deserialize, Serialize};

use crate::error::{EnsembleError, Result};

/// A named preset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The reference: width 1, Adam lr 2e-4, betas (0.5, 0.999), lr × 0.99
    /// per epoch, N = 4 members, batches of 5 sequences (segmenter) and
    /// 12 sequences × T = 10 (predictor), checkpoints every 30 000 steps.
    Paper,
    /// A CPU budget: width 1/8 (channel counts divided by 8: 8 instead of
    /// 64 in the first layers), Adam lr 1e-3 instead of 2e-4 (so that
    /// the few steps make progress; betas and decay as the paper), N = 4, batches of
    /// 1 sequence (segmenter) and 2 sequences (predictor), at most 120
    /// training sequences, 2 epochs per model. It gives up capacity
    /// (about 1/64 of the parameters), data (a few thousand frames instead
    /// of ~900K) and training length (minutes instead of 24-72 h per model),
    /// so its maps are much blurrier than the paper's.
    Small,
}

impl Preset {
    /// The preset's name (`paper`, `small`).
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Small => "small",
        }
    }
    /// The preset's settings.
    pub fn config(self) -> PresetConfig {
        let adam = AdamConfig {
            lr: 2e-4,
            beta1: 0.5,
            beta2: 0.999,
            eps: 1e-8,
            lr_decay: 0.99,
            weight_decay: 0.0,
        };
        match self {
            Preset::Paper => PresetConfig {
                preset: self,
                width: 1.0,
                adam,
                members: 4,
                segmenter_batch_sequences: 5,
                predictor_batch_sequences: 12,
                epochs: 10,
                checkpoint_every: 30_000,
                max_sequences: None,
            },
            Preset::Small => PresetConfig {
                preset: self,
                width: 0.125,
                adam: AdamConfig { lr: 1e-3, ..adam },
                members: 4,
                segmenter_batch_sequences: 1,
                predictor_batch_sequences: 2,
                epochs: 2,
                checkpoint_every: 50,
                max_sequences: Some(120),
            },
        }
    }
}

impl std::str::FromStr for Preset {
    type Err = EnsembleError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Preset::Paper),
            "small" => Ok(Preset::Small),
            other => Err(EnsembleError::Invalid(format!(
                "preset `{other}`: expected `paper` or `small`"
            ))),
        }
    }
}

/// The numbers a preset fixes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PresetConfig {
    /// Which preset these came from.
    pub preset: Preset,
    /// Network width factor w.
    pub width: f64,
    /// The optimiser (decay applied once per epoch).
    pub adam: AdamConfig,
    /// Ensemble size N.
    pub members: usize,
    /// Segmenter batch, in sequences (all T frames of each).
    pub segmenter_batch_sequences: usize,
    /// Map-predictor batch, in sequences (all T frames of each).
    pub predictor_batch_sequences: usize,
    /// Epochs per model.
    pub epochs: usize,
    /// Checkpoint interval in optimiser steps (plus one at the end).
    pub checkpoint_every: u64,
    /// At most this many training sequences (the first ones in file order).
    pub max_sequences: Option<usize>,
}
