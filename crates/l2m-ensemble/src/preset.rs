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
    /// Fine-tuning on active data (§4.5, §8.5): lr 1e-4, loss scale 0.2,
    /// batches of 6 sequences, a checkpoint every 4 000 steps, 10 epochs
    /// (the paper bounds it by 24 h per member instead).
    Paper,
    /// A CPU budget: width 1/8 (channel counts divided by 8: 8 instead of
    /// 64 in the first layers), Adam lr 1e-3 instead of 2e-4 (so that
    /// the few steps make progress; betas and decay as the paper), N = 4.
    /// Segmenter: batches of 8 sequences × every 5th frame (16 frames from
    /// 8 rooms: with one sequence per batch, batch-norm statistics were a
    /// single room's and the validation loss swung by 2× between epochs),
    /// 30 epochs over those frames (2 520 steps; 19.5 min with validation
    /// at 47 samples/s on 2 cores, 2026-12-22), keeping the epoch with the
    /// lowest validation
    /// loss: after 8 epochs it still confused bed with sofa and cushion
    /// with chair and never output toilet, counter or tv_monitor (9-class
    /// pixel IoU 29.9 %); 30 epochs give 74.6 % (docs/results.md).
    /// Predictor: a 27-channel segmentation squeeze, a class-weighted
    /// semantic loss (floor 0.02), batches of 2 sequences, 10 epochs
    /// with the paper's exponential schedule (6 epochs were the setting
    /// until 2026-12-22: one member's semantic mIoU rose from 25.1 to 26.5 %
    /// with 10 epochs, while a cosine schedule or the lower floor alone
    /// moved it by less than a point; docs/results.md). Every
    /// collected sequence (the pipeline collects 12 per training house, 672
    /// in all). It gives up capacity
    /// (about 1/64 of the parameters), data (a few thousand frames instead
    /// of ~900K) and training length (minutes instead of 24-72 h per model),
    /// so its maps are much blurrier than the paper's.
    ///
    /// Fine-tuning: loss scale 0.2 and betas/decay as the paper, the
    /// offline predictor batch (2 sequences), 2 epochs, a checkpoint every
    /// 50 steps, and lr 2e-4. The paper fine-tunes at half its offline lr
    /// (1e-4 against 2e-4). Our offline lr is already 5× the paper's so that
    /// a few thousand steps make progress; fine-tuning starts from trained
    /// weights and must refine them, not undo them, so we do not carry that
    /// 5× over in full: 2e-4 is offline / 5 and twice the paper's fine-tune
    /// lr. Two epochs keep fine-tuning 4 members on ~300 active sequences
    /// (~3 000 frames) within about 10 minutes at ~50 samples/s on 2 cores.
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
                segm_channels: 1,
                adam,
                members: 4,
                segmenter_batch_sequences: 5,
                segmenter_frame_stride: 1,
                segmenter_epochs: 10,
                segmenter_select_best: false,
                balanced_semantic_loss: false,
                semantic_weight_floor: 0.25,
                predictor_batch_sequences: 12,
                member_lr_schedule: LrSchedule::Exponential,
                epochs: 10,
                checkpoint_every: 30_000,
                max_sequences: None,
                finetune_lr: 1e-4,
                finetune_loss_scale: 0.2,
                finetune_batch_sequences: 6,
                finetune_epochs: 10,
                finetune_checkpoint_every: 4_000,
            },
            Preset::Small => PresetConfig {
                preset: self,
                width: 0.125,
                segm_channels: 27,
                adam: AdamConfig { lr: 1e-3, ..adam },
                members: 4,
                segmenter_batch_sequences: 8,
                segmenter_frame_stride: 5,
                segmenter_epochs: 30,
                segmenter_select_best: true,
                balanced_semantic_loss: true,
                semantic_weight_floor: 0.02,
                predictor_batch_sequences: 2,
                member_lr_schedule: LrSchedule::Exponential,
                epochs: 10,
                checkpoint_every: 50,
                max_sequences: None,
                finetune_lr: 2e-4,
                finetune_loss_scale: 0.2,
                finetune_batch_sequences: 2,
                finetune_epochs: 2,
                finetune_checkpoint_every: 50,
            },
        }
    }
}

/// The value of `all` whose `name` is `s`, or an error naming `what`, `s`
/// and every accepted name.
fn parse_named<T: Copy>(s: &str, all: &[T], name: fn(T) -> &'static str, what: &str) -> Result<T> {
    all.iter().copied().find(|&v| name(v) == s).ok_or_else(|| {
        let names: Vec<String> = all.iter().map(|&v| format!("`{}`", name(v))).collect();
        EnsembleError::Invalid(format!("{what} `{s}`: expected {}", names.join(" or ")))
    })
}

impl std::str::FromStr for Preset {
    type Err = EnsembleError;
    fn from_str(s: &str) -> Result<Self> {
        parse_named(s, &[Preset::Paper, Preset::Small], Preset::name, "preset")
    }
}

/// How the map-predictor members' learning rate moves during offline
/// training.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    /// lr × `lr_decay` after each epoch (the paper's; torch `ExponentialLR`).
    #[default]
    Exponential,
    /// Per optimiser step: the epoch's exponential lr times a half cosine
    /// that falls from 1 at the first step towards 0 at the last,
    /// `0.5 · (1 + cos(π · step / total_steps))`.
    Cosine,
}

impl LrSchedule {
    /// The schedule's name (`exponential`, `cosine`).
    pub fn name(self) -> &'static str {
        match self {
            LrSchedule::Exponential => "exponential",
            LrSchedule::Cosine => "cosine",
        }
    }
    /// The learning rate of step `step` (0-based, of `total_steps`) in
    /// epoch `epoch` (0-based) for the optimiser settings `adam`.
    pub fn lr(self, adam: &AdamConfig, epoch: usize, step: u64, total_steps: u64) -> f32 {
        let epoch_lr = adam.lr * adam.lr_decay.powi(epoch as i32);
        match self {
            LrSchedule::Exponential => epoch_lr,
            LrSchedule::Cosine => {
                let t = step as f64 / total_steps.max(1) as f64;
                (epoch_lr as f64 * 0.5 * (1.0 + (std::f64::consts::PI * t.min(1.0)).cos())) as f32
            }
        }
    }
}

impl std::str::FromStr for LrSchedule {
    type Err = EnsembleError;
    fn from_str(s: &str) -> Result<Self> {
        parse_named(
            s,
            &[LrSchedule::Exponential, LrSchedule::Cosine],
            LrSchedule::name,
            "learning-rate schedule",
        )
    }
}

/// The numbers a preset fixes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PresetConfig {
    /// Which preset these came from.
    pub preset: Preset,
    /// Network width factor w.
    pub width: f64,
    /// Channels of the map predictor's 1 × 1 squeeze of the projected
    /// segmentation (`Architecture::Hierarchical::segm_channels`): 1 is the
    /// published code (⚠D3).
    pub segm_channels: usize,
    /// The optimiser (decay applied once per epoch).
    pub adam: AdamConfig,
    /// Ensemble size N.
    pub members: usize,
    /// Segmenter batch, in sequences (all T frames of each).
    pub segmenter_batch_sequences: usize,
    /// Segmenter frames: every `segmenter_frame_stride`-th frame of each
    /// sequence in a batch (1: all T frames). The T frames of a window are
    /// near-duplicates of one room; a stride gives more rooms per batch (so
    /// batch-norm statistics are not those of a single room) for the same
    /// compute.
    pub segmenter_frame_stride: usize,
    /// Segmenter epochs (over the strided frames).
    pub segmenter_epochs: usize,
    /// Keep the segmenter weights of the epoch with the lowest validation
    /// loss (when a validation set is given) instead of the last epoch's.
    pub segmenter_select_best: bool,
    /// Members (and their fine-tuning): class-weight the semantic head's
    /// cross-entropy (`TrainOptions::balanced_semantic_loss`); the paper's
    /// loss is unweighted.
    pub balanced_semantic_loss: bool,
    /// The lower clip of those weights (`TrainOptions::semantic_weight_floor`).
    pub semantic_weight_floor: f32,
    /// Map-predictor batch, in sequences (all T frames of each).
    pub predictor_batch_sequences: usize,
    /// The members' offline learning-rate schedule (the segmenter and
    /// fine-tuning keep the exponential one).
    pub member_lr_schedule: LrSchedule,
    /// Epochs per model.
    pub epochs: usize,
    /// Checkpoint interval in optimiser steps (plus one at the end).
    pub checkpoint_every: u64,
    /// At most this many training sequences (the first ones in file order).
    pub max_sequences: Option<usize>,
    /// Fine-tuning learning rate (Adam betas and decay as `adam`).
    pub finetune_lr: f32,
    /// Fine-tuning loss scale λ: both cross-entropy terms are multiplied by
    /// it (§4.4; 1.0 offline).
    pub finetune_loss_scale: f64,
    /// Fine-tuning batch, in sequences.
    pub finetune_batch_sequences: usize,
    /// Fine-tuning epochs per member.
    pub finetune_epochs: usize,
    /// Fine-tuning checkpoint interval in optimiser steps (plus one at the end).
    pub finetune_checkpoint_every: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedules_give_the_hand_computed_learning_rates() {
        let adam = AdamConfig {
            lr: 1e-3,
            lr_decay: 0.99,
            ..AdamConfig::default()
        };
        let e = LrSchedule::Exponential;
        assert_eq!(e.lr(&adam, 0, 7, 100), 1e-3);
        assert!((e.lr(&adam, 2, 250, 300) - 1e-3 * 0.9801).abs() < 1e-9);
        let c = LrSchedule::Cosine;
        // Step 0: the full rate; a quarter of the way: (1 + cos(pi/4)) / 2;
        // half way (epoch 1 of 2): 0.99 * 1/2; the last step of 4: 0.5 (1 + cos(3 pi / 4)).
        assert!((c.lr(&adam, 0, 0, 400) - 1e-3).abs() < 1e-9);
        assert!((c.lr(&adam, 0, 100, 400) - 1e-3 * 0.853_553_4).abs() < 1e-9);
        assert!((c.lr(&adam, 1, 200, 400) - 1e-3 * 0.99 * 0.5).abs() < 1e-9);
        assert!((c.lr(&adam, 0, 3, 4) - 1e-3 * 0.146_446_6).abs() < 1e-9);
        assert_eq!("cosine".parse::<LrSchedule>().unwrap(), c);
        let err = "linear".parse::<LrSchedule>().unwrap_err().to_string();
        assert!(err.contains("linear") && err.contains("cosine"), "{err}");
    }
}
