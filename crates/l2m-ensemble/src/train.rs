//! Training: the segmenter and the ensemble members on MCAP datasets.
//!
//! Each epoch visits the training sequences in an order shuffled by
//! `Rng::derive(seed, epoch)`; a batch is `batch_sequences` whole sequences
//! (all their frames). The loss is the sum of the mean cross-entropies of
//! the outputs (segmenter: 27-class pixels; predictor: λ·CE(occupancy) +
//! λ·CE(semantics), §4.4) times the loss scale λ of
//! [`TrainOptions::loss_scale`] (1 offline, 0.2 when fine-tuning). Adam,
//! lr × decay after each epoch. The losses reported (progress lines,
//! [`TrainOutcome`], the training record) are the unscaled sums, so that
//! offline and fine-tuning runs compare; λ only scales what is
//! back-propagated.
//!
//! A run starts from a fresh initialisation drawn from the model seed, or
//! from given weights ([`TrainOptions::init`]: fine-tuning, see
//! [`crate::finetune`]); the data order depends only on the model seed
//! either way.
//!
//! Checkpoints are one safetensors file per model (`checkpoint_<name>.safetensors`):
//! weights under `model/<param>`, Adam moments under `adam_m/<param>` and
//! `adam_v/<param>`, and the loop state (epoch, batch, step, lr, Adam step
//! counts, seed, samples, timing) as JSON in the metadata key `state`. They are
//! written through a temporary file and a rename, every `checkpoint_every`
//! steps and at the end. Because the data order of an epoch depends only on
//! (seed, epoch), resuming from a checkpoint reproduces the uninterrupted
//! run bit for bit (on the same backend).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use crate::source::{SegmProjection, projected_segmentation};
use l2m_core::Rng;
use l2m_core::camera::CameraIntrinsics;
use l2m_core::grid::EgoGrid;
use l2m_nn::autograd::Graph;
use l2m_nn::backend::{AdamItem, AdamStep, CeOptions};
use l2m_nn::model::{Model, ModelConfig};
use l2m_nn::optim::AdamConfig;
use l2m_nn::params::{ParamKind, write_safetensors};
use l2m_nn::{Backend, Labels, Tensor};
use l2m_record::{DatasetReader, DatasetWriter, FrameSample};
use serde::{Deserialize, Serialize};

use l2m_core::fsio::write_atomic;

use crate::error::{EnsembleError, Result};
use crate::models::{
    ENSEMBLE_MANIFEST, FinetuneInfo, MANIFEST_FORMAT, Manifest, OCC_CLASSES, SEGMENTER_FILE,
    SEGMENTER_MANIFEST, SEM_CLASSES, Segmenter, TrainingInfo, member_file, member_info_file,
    predictor_config_with, segmenter_config,
};
use crate::preset::{LrSchedule, Preset, PresetConfig};

/// Which model a training run produces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelKind {
    /// The image segmenter.
    Segmenter,
    /// Ensemble member `k` of the map predictor.
    Member(usize),
}

impl ModelKind {
    /// `segmenter` or `member_k` (file stems, progress lines).
    pub fn name(self) -> String {
        match self {
            ModelKind::Segmenter => "segmenter".into(),
            ModelKind::Member(k) => format!("member_{k}"),
        }
    }
    /// The model's seed derived from the run seed: members differ in
    /// initialisation and data order.
    pub fn model_seed(self, seed: u64) -> u64 {
        let stream = match self {
            ModelKind::Segmenter => 0,
            ModelKind::Member(k) => 1 + k as u64,
        };
        Rng::derive(seed, stream).next_u64()
    }
    fn config(self, p: &PresetConfig) -> ModelConfig {
        match self {
            ModelKind::Segmenter => segmenter_config(p.width),
            ModelKind::Member(_) => predictor_config_with(p.width, p.segm_channels),
        }
    }
}

/// Settings of one training run.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainOptions {
    /// The preset (width, optimiser, batch sizes).
    pub preset: PresetConfig,
    /// Epochs to train.
    pub epochs: usize,
    /// The run seed (each model derives its own, [`ModelKind::model_seed`]).
    pub seed: u64,
    /// Batch size in sequences.
    pub batch_sequences: usize,
    /// Use every `frame_stride`-th frame of each sequence (1: all), starting
    /// at offset `(position + epoch) % frame_stride`, so successive epochs
    /// see different frames.
    pub frame_stride: usize,
    /// With a validation set: the final weights are those of the epoch with
    /// the lowest validation loss (kept in `best_<model>.safetensors` as
    /// training goes), not the last epoch's; the record says which epoch.
    pub select_best: bool,
    /// Members: weight the semantic head's cross-entropy by class
    /// ([`balanced_semantic_crop_weights`]); the occupancy head stays
    /// unweighted. From the preset (`PresetConfig::balanced_semantic_loss`;
    /// the paper's loss is unweighted).
    pub balanced_semantic_loss: bool,
    /// The lower clip of those semantic-head weights (the upper is 4; the
    /// segmenter's weights keep `[0.25, 4]`). Lower values let the rare
    /// object classes outweigh floor and void more.
    pub semantic_weight_floor: f32,
    /// How the learning rate moves ([`LrSchedule`]): the preset's
    /// `member_lr_schedule` for offline members, exponential otherwise.
    pub lr_schedule: LrSchedule,
    /// Use at most this many training sequences (file order); `None`: all.
    pub max_sequences: Option<usize>,
    /// Checkpoint interval in steps (also one at the end).
    pub checkpoint_every: u64,
    /// Stop (with a checkpoint) once this many steps are done in total;
    /// for interrupting on purpose. `None`: run to the end.
    pub stop_after_steps: Option<u64>,
    /// Continue from the checkpoint in the output directory if there is one.
    pub resume: bool,
    /// Where progress goes: lines on stderr (the default), a callback, or
    /// nowhere.
    pub progress: TrainProgress,
    /// The loss scale λ: both cross-entropy terms (all outputs) are
    /// multiplied by it before back-propagation. 1.0 for offline training,
    /// the preset's `finetune_loss_scale` (0.2) for fine-tuning.
    pub loss_scale: f64,
    /// Start from these weights instead of a fresh initialisation
    /// (fine-tuning). `None`: initialise from the model seed.
    pub init: Option<InitWeights>,
}

/// One progress report of a training run.
#[derive(Clone, Debug, PartialEq)]
pub enum TrainEvent {
    /// A note (resuming, fine-tuning from a file).
    Note(String),
    /// An optimiser step is done.
    Step {
        /// Epoch (from 1) and epochs in the run.
        epoch: (usize, usize),
        /// Steps done in total and steps of the whole run.
        step: (u64, u64),
        /// The step's loss.
        loss: f64,
        /// Training throughput of this run so far.
        samples_per_second: f64,
    },
    /// An epoch is done.
    Epoch {
        /// Epoch (from 1) and epochs in the run.
        epoch: (usize, usize),
        /// Mean training loss of the epoch.
        train_loss: f64,
        /// Validation loss, when there is validation data.
        val_loss: Option<f64>,
    },
}

/// A progress callback.
pub type ProgressHook = Arc<dyn Fn(ModelKind, &TrainEvent) + Send + Sync>;

/// Where a training run reports its progress.
#[derive(Clone, Default)]
pub enum TrainProgress {
    /// Nowhere.
    Off,
    /// Lines on stderr: a step line every 2 s (with the ETA) and one per
    /// epoch, for logs.
    #[default]
    Lines,
    /// Every event to a callback (the command line drives a progress bar).
    Hook(ProgressHook),
}

impl std::fmt::Debug for TrainProgress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Off => "Off",
            Self::Lines => "Lines",
            Self::Hook(_) => "Hook",
        })
    }
}

impl PartialEq for TrainProgress {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (Self::Off, Self::Off) | (Self::Lines, Self::Lines) => true,
            (Self::Hook(a), Self::Hook(b)) => Arc::ptr_eq(a, b),
            _ => false,
        }
    }
}

impl TrainProgress {
    /// Reports `event` of a `kind` run.
    fn report(&self, kind: ModelKind, event: &TrainEvent, eta_s: Option<f64>) {
        match self {
            Self::Off => {}
            Self::Hook(f) => f(kind, event),
            Self::Lines => {
                let name = kind.name();
                match event {
                    TrainEvent::Note(n) => eprintln!("[{name}] {n}"),
                    TrainEvent::Step {
                        epoch,
                        step,
                        loss,
                        samples_per_second,
                    } => eprintln!(
                        "[{name}] epoch {}/{} step {}/{} loss {loss:.4} {samples_per_second:.1} samples/s ETA {}",
                        epoch.0,
                        epoch.1,
                        step.0,
                        step.1,
                        fmt_secs(eta_s.unwrap_or(0.0))
                    ),
                    TrainEvent::Epoch {
                        epoch,
                        train_loss,
                        val_loss,
                    } => eprintln!(
                        "[{name}] epoch {}/{} done: train loss {train_loss:.4}{}",
                        epoch.0,
                        epoch.1,
                        val_loss.map_or(String::new(), |v| format!(", val loss {v:.4}"))
                    ),
                }
            }
        }
    }
}

/// The starting weights of a fine-tuning run.
#[derive(Clone, Debug, PartialEq)]
pub struct InitWeights {
    /// A weights file of the same architecture and width (every parameter
    /// and BN statistic is loaded, names and shapes checked).
    pub path: PathBuf,
    /// The training record of those weights, kept in the new record.
    pub base: Option<TrainingInfo>,
}

impl TrainOptions {
    /// The preset's settings for `kind`.
    pub fn from_preset(preset: Preset, kind: ModelKind, seed: u64) -> Self {
        let p = preset.config();
        Self {
            preset: p,
            epochs: match kind {
                ModelKind::Segmenter => p.segmenter_epochs,
                ModelKind::Member(_) => p.epochs,
            },
            seed,
            batch_sequences: match kind {
                ModelKind::Segmenter => p.segmenter_batch_sequences,
                ModelKind::Member(_) => p.predictor_batch_sequences,
            },
            frame_stride: match kind {
                ModelKind::Segmenter => p.segmenter_frame_stride,
                ModelKind::Member(_) => 1,
            },
            select_best: kind == ModelKind::Segmenter && p.segmenter_select_best,
            balanced_semantic_loss: matches!(kind, ModelKind::Member(_))
                && p.balanced_semantic_loss,
            semantic_weight_floor: p.semantic_weight_floor,
            lr_schedule: match kind {
                ModelKind::Segmenter => LrSchedule::Exponential,
                ModelKind::Member(_) => p.member_lr_schedule,
            },
            max_sequences: p.max_sequences,
            checkpoint_every: p.checkpoint_every,
            stop_after_steps: None,
            resume: false,
            progress: TrainProgress::Lines,
            loss_scale: 1.0,
            init: None,
        }
    }
    /// The preset's fine-tuning settings for member `k` (§4.5, §8.5): lr
    /// `finetune_lr` (betas and decay as offline), loss scale, batch, epochs
    /// and checkpoint interval from the preset's `finetune_*` fields, every
    /// sequence of the active data. `init` is left `None`: set it, or use
    /// [`crate::finetune::finetune_member`], which sets it from the offline
    /// ensemble.
    pub fn finetune_from_preset(preset: Preset, k: usize, seed: u64) -> Self {
        let mut o = Self::from_preset(preset, ModelKind::Member(k), seed);
        let p = o.preset;
        o.preset.adam.lr = p.finetune_lr;
        o.epochs = p.finetune_epochs;
        o.batch_sequences = p.finetune_batch_sequences;
        o.frame_stride = 1;
        o.select_best = false;
        o.checkpoint_every = p.finetune_checkpoint_every;
        o.loss_scale = p.finetune_loss_scale;
        o.lr_schedule = LrSchedule::Exponential;
        o.max_sequences = None;
        o
    }
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainOutcome {
    /// True if all epochs were done (false: stopped by `stop_after_steps`).
    pub finished: bool,
    /// Total optimiser steps.
    pub steps: u64,
    /// Mean training loss per completed epoch (of this process's epochs;
    /// an epoch resumed midway counts only the batches run here).
    pub epoch_losses: Vec<f64>,
    /// Validation loss after each epoch completed here.
    pub val_losses: Vec<f64>,
    /// Frames per second of this process's training steps.
    pub samples_per_second: f64,
    /// The final weights (when finished).
    pub weights: Option<PathBuf>,
}

/// The loop state stored in a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    /// The model (`segmenter`, `member_k`).
    pub model: String,
    /// The model seed.
    pub seed: u64,
    /// Width factor.
    pub width: f64,
    /// Batch size in sequences.
    pub batch_sequences: usize,
    /// Training sequences used.
    pub sequences: usize,
    /// Current epoch (0-based).
    pub epoch: usize,
    /// Batches of `epoch` already done.
    pub batch: usize,
    /// Optimiser steps done.
    pub step: u64,
    /// Frames seen.
    pub samples: u64,
    /// The current learning rate.
    pub lr: f32,
    /// Adam step count per parameter.
    pub adam_t: BTreeMap<String, u64>,
    /// Sum of losses in the current epoch so far, and the batch count.
    pub epoch_loss_sum: f64,
    /// Batches in `epoch_loss_sum`.
    pub epoch_loss_n: u64,
    /// Mean loss of the last completed epoch.
    pub last_epoch_loss: Option<f64>,
    /// Validation loss after the last completed epoch.
    pub last_val_loss: Option<f64>,
    /// Training seconds so far.
    pub seconds: f64,
    /// The loss scale of the run (absent in older checkpoints: 1).
    #[serde(default = "unit_scale")]
    pub loss_scale: f64,
    /// Digest of the starting weights of a fine-tuning run (`None`: fresh
    /// initialisation).
    #[serde(default)]
    pub init_digest: Option<String>,
    /// Digest of the training dataset's bytes ([`file_digest`]; absent in
    /// older checkpoints, which then resume without this check).
    #[serde(default)]
    pub data_digest: Option<String>,
    /// The frame stride of the run (absent in older checkpoints: 1).
    #[serde(default = "unit_stride")]
    pub frame_stride: usize,
    /// The best validation loss so far and its epoch (1-based), when
    /// selecting the best epoch.
    #[serde(default)]
    pub best_val: Option<(usize, f64)>,
    /// Whether the semantic head's loss is class-weighted (absent: false).
    #[serde(default)]
    pub balanced_semantic_loss: bool,
    /// [`TrainOptions::semantic_weight_floor`] (0.25 when absent).
    #[serde(default = "default_weight_floor")]
    pub semantic_weight_floor: f32,
    /// The learning-rate schedule (absent in older checkpoints: exponential).
    #[serde(default)]
    pub lr_schedule: LrSchedule,
}

fn default_weight_floor() -> f32 {
    DEFAULT_WEIGHT_FLOOR
}

/// The default lower clip of the balanced class weights.
pub const DEFAULT_WEIGHT_FLOOR: f32 = 0.25;

fn unit_stride() -> usize {
    1
}

fn unit_scale() -> f64 {
    1.0
}

/// FNV-1a 64 digest of a file's bytes, as 16 hex digits (read in 1 MiB
/// pieces, so a dataset of any size can be digested).
pub fn file_digest(path: &Path) -> Result<String> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| EnsembleError::io(path, "opening", e))?;
    let mut buf = vec![0u8; 1 << 20];
    let mut h = l2m_core::hash::Fnv1a::new();
    loop {
        let n = f
            .read(&mut buf)
            .map_err(|e| EnsembleError::io(path, "reading", e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(format!("{:016x}", h.finish()))
}

/// Train-mode forward pass, loss and backward pass with the loss scaled by
/// `scale`: returns (`scale` × Σ CE, Σ CE, the gradient of the scaled loss
/// for every trainable parameter). With `scale` = 1 this is exactly
/// [`Model::forward_backward`]; otherwise the backward pass is seeded with
/// `scale` (as PyTorch's `(scale * loss).backward()`), so every gradient is
/// `scale` times the unscaled one up to f32 rounding.
pub fn forward_backward_scaled(
    model: &mut Model,
    inputs: &[Tensor],
    targets: &[Labels],
    ce: &[CeOptions],
    scale: f64,
) -> Result<(f64, f64, BTreeMap<String, Tensor>)> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(EnsembleError::Invalid(format!(
            "loss scale {scale}: expected a positive finite number"
        )));
    }
    if scale == 1.0 {
        let (loss, _, grads) = model.forward_backward_per_output(inputs, targets, ce)?;
        return Ok((loss, loss, grads));
    }
    let mut g = Graph::new(model.backend().clone());
    let vars: Vec<_> = inputs.iter().map(|t| g.input(t.clone())).collect();
    let outs = model.forward(&mut g, &vars, true)?;
    let loss = model.loss_per_output(&mut g, &outs, targets, ce)?;
    let value = g.value(loss);
    let ce_sum = value.data()[0] as f64;
    let seed = Tensor::full(value.shape(), scale as f32);
    let grads = g.backward_with(loss, seed)?.named(&g);
    Ok((scale * ce_sum, ce_sum, grads))
}

/// Adam with its state exposed so that it can be checkpointed; the update
/// is the backend's `adam_update`, the same as `l2m_nn::optim::Adam`.
#[derive(Clone, Debug)]
pub struct Optimizer {
    cfg: AdamConfig,
    lr: f32,
    moments: BTreeMap<String, (Tensor, Tensor, u64)>,
}

impl Optimizer {
    /// A fresh optimiser.
    pub fn new(cfg: AdamConfig) -> Self {
        Self {
            cfg,
            lr: cfg.lr,
            moments: BTreeMap::new(),
        }
    }
    /// The current learning rate.
    pub fn lr(&self) -> f32 {
        self.lr
    }
    /// lr ← lr · decay (once per epoch).
    pub fn decay_lr(&mut self) {
        self.lr *= self.cfg.lr_decay;
    }
    /// One update of every parameter that has a gradient.
    pub fn step(
        &mut self,
        backend: &dyn Backend,
        model: &mut Model,
        grads: &BTreeMap<String, Tensor>,
    ) -> Result<()> {
        for name in grads.keys() {
            if model.params().kind(name) != Some(ParamKind::Trainable) {
                return Err(EnsembleError::Invalid(format!(
                    "optimizer: `{name}` is not a trainable parameter"
                )));
            }
            let shape = model.params().get(name)?.shape().to_vec();
            let st = self
                .moments
                .entry(name.clone())
                .or_insert_with(|| (Tensor::zeros(&shape), Tensor::zeros(&shape), 0));
            st.2 += 1;
        }
        // Parameters and moments in name order (both maps are sorted).
        let moments = self
            .moments
            .iter_mut()
            .filter(|(k, _)| grads.contains_key(*k));
        let items: Vec<AdamItem<'_>> = model
            .params_mut()
            .iter_mut()
            .filter(|(k, _, _)| grads.contains_key(*k))
            .zip(moments)
            .map(|((_, p, _), (k, st))| AdamItem {
                p,
                g: &grads[k],
                m: &mut st.0,
                v: &mut st.1,
                t: st.2,
            })
            .collect();
        let h = AdamStep {
            lr: self.lr,
            beta1: self.cfg.beta1,
            beta2: self.cfg.beta2,
            eps: self.cfg.eps,
            t: 1,
            weight_decay: self.cfg.weight_decay,
        };
        backend.adam_update_all(items, h)?;
        Ok(())
    }
}

/// The checkpoint path of `kind` in `out`.
pub fn checkpoint_path(out: &Path, kind: ModelKind) -> PathBuf {
    out.join(format!("checkpoint_{}.safetensors", kind.name()))
}

/// The weights of the best validation epoch so far
/// ([`TrainOptions::select_best`]).
pub fn best_path(out: &Path, kind: ModelKind) -> PathBuf {
    out.join(format!("best_{}.safetensors", kind.name()))
}

fn save_checkpoint(
    path: &Path,
    model: &Model,
    opt: &Optimizer,
    state: &CheckpointState,
) -> Result<()> {
    let mut map = BTreeMap::new();
    for (name, t, _) in model.params().iter() {
        map.insert(format!("model/{name}"), t.clone());
    }
    for (name, (m, v, _)) in &opt.moments {
        map.insert(format!("adam_m/{name}"), m.clone());
        map.insert(format!("adam_v/{name}"), v.clone());
    }
    let mut meta = BTreeMap::new();
    meta.insert("format".into(), "l2m-ensemble checkpoint/1".into());
    meta.insert(
        "state".into(),
        serde_json::to_string(state).expect("state serialises"),
    );
    // Atomic: the writer renames a complete temporary file into place.
    write_safetensors(path, &map, Some(meta))?;
    Ok(())
}

fn tensor_from_view(
    path: &Path,
    name: &str,
    v: &safetensors::tensor::TensorView<'_>,
) -> Result<Tensor> {
    if v.dtype() != safetensors::Dtype::F32 {
        return Err(EnsembleError::bad(
            path,
            format!("tensor `{name}` has dtype {:?}, expected F32", v.dtype()),
        ));
    }
    let data = v
        .data()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok(Tensor::new(v.shape(), data)?)
}

/// Loads a checkpoint into `model` and returns the optimiser and loop state.
/// Every model tensor and every moment is checked by name and shape.
pub fn load_checkpoint(
    path: &Path,
    model: &mut Model,
    cfg: AdamConfig,
) -> Result<(Optimizer, CheckpointState)> {
    let bytes =
        std::fs::read(path).map_err(|e| EnsembleError::io(path, "reading checkpoint", e))?;
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| {
        let why = l2m_nn::params::header_fault(&bytes)
            .map(|w| format!(": {w}"))
            .unwrap_or_default();
        EnsembleError::bad(path, format!("not a safetensors checkpoint: {e}{why}"))
    })?;
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes)
        .map_err(|e| EnsembleError::bad(path, format!("unreadable header: {e}")))?;
    let state_json = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get("state"))
        .ok_or_else(|| {
            EnsembleError::bad(
                path,
                "metadata key `state` missing: not an l2m-ensemble checkpoint",
            )
        })?;
    let state: CheckpointState = serde_json::from_str(state_json)
        .map_err(|e| EnsembleError::bad(path, format!("metadata `state` is invalid: {e}")))?;
    let mut tensors = BTreeMap::new();
    for name in st.names() {
        let v = st
            .tensor(name)
            .map_err(|e| EnsembleError::bad(path, format!("tensor `{name}`: {e}")))?;
        tensors.insert(name.clone(), tensor_from_view(path, name, &v)?);
    }
    let file = path.display().to_string();
    let extra: Vec<String> = tensors
        .keys()
        .filter_map(|k| k.strip_prefix("model/").map(str::to_string))
        .collect();
    model.params_mut().assign_from(
        &file,
        |n| tensors.get(&format!("model/{n}")).cloned(),
        &extra,
        true,
    )?;
    let mut opt = Optimizer::new(cfg);
    opt.lr = state.lr;
    for (name, &t) in &state.adam_t {
        let shape = model
            .params()
            .get(name)
            .map_err(|_| {
                EnsembleError::bad(path, format!("Adam state for unknown parameter `{name}`"))
            })?
            .shape()
            .to_vec();
        let mut get = |prefix: &str| -> Result<Tensor> {
            let key = format!("{prefix}/{name}");
            let v = tensors.remove(&key).ok_or_else(|| {
                EnsembleError::bad(path, format!("missing tensor `{key}` (shape {shape:?})"))
            })?;
            if v.shape() != shape.as_slice() {
                return Err(EnsembleError::bad(
                    path,
                    format!(
                        "tensor `{key}` has shape {:?}, expected {shape:?}",
                        v.shape()
                    ),
                ));
            }
            Ok(v)
        };
        let m = get("adam_m")?;
        let v = get("adam_v")?;
        opt.moments.insert(name.clone(), (m, v, t));
    }
    Ok((opt, state))
}

/// One training batch, read and converted ahead of its step.
struct LoadedBatch {
    x: Vec<Tensor>,
    y: Vec<Labels>,
    /// Frames in it.
    frames: usize,
}

/// Reads the sequences at `chunk` (every `stride`-th frame, starting at an
/// offset that moves with the epoch) and makes their batch.
fn load_batch(
    reader: &mut DatasetReader,
    kind: ModelKind,
    chunk: &[usize],
    epoch: usize,
    stride: usize,
) -> Result<LoadedBatch> {
    let mut frames = Vec::new();
    for &pos in chunk {
        let seq = reader.read_sequence(pos)?;
        let offset = (pos + epoch) % stride.min(seq.len().max(1));
        frames.extend(seq.into_iter().skip(offset).step_by(stride));
    }
    let (x, y) = make_batch(kind, &frames)?;
    Ok(LoadedBatch {
        x,
        y,
        frames: frames.len(),
    })
}

/// Builds the network inputs and targets of a batch of frames.
pub fn make_batch(kind: ModelKind, frames: &[FrameSample]) -> Result<(Vec<Tensor>, Vec<Labels>)> {
    let b = frames.len();
    if b == 0 {
        return Err(EnsembleError::Invalid("empty batch".into()));
    }
    match kind {
        ModelKind::Segmenter => {
            let (h, w) = (frames[0].rgb.height, frames[0].rgb.width);
            let mut x = Vec::with_capacity(b * 3 * h * w);
            let mut y = Vec::with_capacity(b * h * w);
            for f in frames {
                let t = crate::models::rgb_tensor(&f.rgb)?;
                if t.shape() != [1, 3, h, w] || f.labels.width != w || f.labels.height != h {
                    return Err(EnsembleError::Shape {
                        what: format!("frame {}/{} rgb and labels", f.sequence_id, f.step),
                        expected: vec![h, w],
                        got: vec![f.labels.height, f.labels.width],
                    });
                }
                x.extend_from_slice(t.data());
                y.extend(f.labels.data.iter().map(|&l| l as i64));
            }
            Ok((
                vec![Tensor::new(&[b, 3, h, w], x)?],
                vec![Labels::new(&[b, h, w], y)?],
            ))
        }
        ModelKind::Member(_) => {
            let g = frames[0].occ_accum.shape().get(1).copied().unwrap_or(0);
            let cells = g * g;
            let mut occ = Vec::with_capacity(b * 3 * cells);
            let mut segm = Vec::with_capacity(b * SEM_CLASSES * cells);
            let mut yo = Vec::with_capacity(b * cells);
            let mut ys = Vec::with_capacity(b * cells);
            for f in frames {
                let what = format!("frame {}/{}", f.sequence_id, f.step);
                let check = |name: &str, got: &[usize], c: usize| -> Result<()> {
                    if got != [c, g, g] {
                        return Err(EnsembleError::Shape {
                            what: format!("{what} {name}"),
                            expected: vec![c, g, g],
                            got: got.to_vec(),
                        });
                    }
                    Ok(())
                };
                check("occ_accum", f.occ_accum.shape(), OCC_CLASSES)?;
                check("gt_occ", f.gt_occ.shape(), 1)?;
                check("gt_sem", f.gt_sem.shape(), 1)?;
                let Some(sp) = &f.segm_proj else {
                    return Err(EnsembleError::Invalid(format!(
                        "{what}: no projected segmentation (segm_proj); run the segmenter over the dataset first (project_dataset)"
                    )));
                };
                check("segm_proj", sp.shape(), SEM_CLASSES)?;
                occ.extend_from_slice(f.occ_accum.data());
                segm.extend_from_slice(sp.data());
                yo.extend(f.gt_occ.data().iter().map(|&l| l as i64));
                ys.extend(f.gt_sem.data().iter().map(|&l| l as i64));
            }
            Ok((
                vec![
                    Tensor::new(&[b, OCC_CLASSES, g, g], occ)?,
                    Tensor::new(&[b, SEM_CLASSES, g, g], segm)?,
                ],
                vec![Labels::new(&[b, g, g], yo)?, Labels::new(&[b, g, g], ys)?],
            ))
        }
    }
}

/// Eval-mode loss (the training loss with running BN statistics).
pub fn eval_loss(model: &mut Model, inputs: &[Tensor], targets: &[Labels]) -> Result<f64> {
    let outs = model.predict(inputs)?;
    let backend = model.backend().clone();
    let mut total = 0.0;
    for (o, t) in outs.iter().zip(targets) {
        total += backend
            .cross_entropy(o, t, &CeOptions::default())?
            .0
            .try_data()?[0] as f64;
    }
    Ok(total)
}

/// Mean eval-mode loss over every `frame_stride`-th frame (from the first)
/// of the first `max_sequences` sequences of `path`, batched like training.
///
/// The trainer passes its own frame stride: the small segmenter trains on
/// every 5th frame, and scoring all ten frames of each validation window
/// took about 5 s of its 33 s epochs (2.5 of the pipeline's minutes) for
/// near-duplicate frames.
pub fn validation_loss(
    model: &mut Model,
    kind: ModelKind,
    path: &Path,
    batch_sequences: usize,
    max_sequences: Option<usize>,
    frame_stride: usize,
) -> Result<f64> {
    let mut reader = DatasetReader::open(path)?;
    let n = max_sequences.map_or(reader.len(), |m| m.min(reader.len()));
    let mut sum = 0.0;
    let mut batches = 0usize;
    let mut frames = Vec::new();
    let mut in_batch = 0;
    for (i, seq) in reader.sequences()?.enumerate() {
        if i >= n {
            break;
        }
        frames.extend(seq?.into_iter().step_by(frame_stride.max(1)));
        in_batch += 1;
        if in_batch == batch_sequences.max(1) {
            let (x, y) = make_batch(kind, &frames)?;
            sum += eval_loss(model, &x, &y)?;
            batches += 1;
            frames.clear();
            in_batch = 0;
        }
    }
    if !frames.is_empty() {
        let (x, y) = make_batch(kind, &frames)?;
        sum += eval_loss(model, &x, &y)?;
        batches += 1;
    }
    if batches == 0 {
        return Err(EnsembleError::Invalid(format!(
            "validation set {} holds no sequence",
            path.display()
        )));
    }
    Ok(sum / batches as f64)
}

fn fmt_secs(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    } else {
        format!("{}m{:02}s", s / 60, s % 60)
    }
}

/// Class weights for the small preset's segmenter loss: `w_c =
/// sqrt(f_median / f_c)`, clipped to `[0.25, 4]`, from the label
/// frequencies `f_c` of the first `n_seq` training sequences (classes
/// absent from the data get 1). With 1/64 of the paper's capacity and a few
/// thousand frames, the unweighted loss is minimised by never predicting
/// the small object classes (walls and floor cover most pixels), and the
/// projected segmentation then carries no object at all; the paper's
/// unweighted loss is kept for the `paper` preset.
pub fn balanced_class_weights(reader: &mut DatasetReader, n_seq: usize) -> Result<Vec<f32>> {
    let mut counts = vec![0u64; SEM_CLASSES];
    for pos in 0..n_seq {
        for f in reader.read_sequence(pos)? {
            for &l in &f.labels.data {
                if let Some(c) = counts.get_mut(l as usize) {
                    *c += 1;
                }
            }
        }
    }
    Ok(weights_from_counts(&counts))
}

/// Class weights for the map predictor's semantic head
/// ([`TrainOptions::balanced_semantic_loss`]): the weights of
/// [`weights_from_counts`] from the ground-truth semantic crops (`gt_sem`)
/// of the first `n_seq` training sequences. Object cells are a few per cent
/// of a crop, so with a small budget the unweighted loss is minimised by
/// predicting void, floor and wall only.
pub fn balanced_semantic_crop_weights(
    reader: &mut DatasetReader,
    n_seq: usize,
    floor: f32,
) -> Result<Vec<f32>> {
    let mut counts = vec![0u64; SEM_CLASSES];
    for pos in 0..n_seq {
        for f in reader.read_sequence(pos)? {
            for &l in f.gt_sem.data() {
                if let Some(c) = counts.get_mut(l as usize) {
                    *c += 1;
                }
            }
        }
    }
    Ok(weights_from_counts_clipped(&counts, floor, 4.0))
}

/// The weights of [`balanced_class_weights`] from per-class pixel counts.
pub fn weights_from_counts(counts: &[u64]) -> Vec<f32> {
    weights_from_counts_clipped(counts, DEFAULT_WEIGHT_FLOOR, 4.0)
}

/// `sqrt(f_median / f_c)` clipped to `[lo, hi]` (classes with no pixel: 1).
pub fn weights_from_counts_clipped(counts: &[u64], lo: f32, hi: f32) -> Vec<f32> {
    let total: u64 = counts.iter().sum();
    let mut present: Vec<f64> = counts
        .iter()
        .filter(|&&c| c > 0)
        .map(|&c| c as f64 / total as f64)
        .collect();
    if present.is_empty() {
        return vec![1.0; counts.len()];
    }
    present.sort_by(f64::total_cmp);
    let median = present[present.len() / 2];
    counts
        .iter()
        .map(|&c| {
            if c == 0 {
                1.0
            } else {
                ((median / (c as f64 / total as f64)).sqrt()).clamp(lo as f64, hi as f64) as f32
            }
        })
        .collect()
}

/// Refuses options that would train nothing or diverge at once.
fn check_options(opts: &TrainOptions) -> Result<()> {
    let bad = |m: String| Err(EnsembleError::Invalid(m));
    if opts.epochs == 0 {
        return bad("epochs is 0: a run must train at least one epoch".into());
    }
    if opts.batch_sequences == 0 {
        return bad("batch_sequences is 0: a batch needs at least one sequence".into());
    }
    if opts.frame_stride == 0 {
        return bad("frame stride 0: expected 1 (every frame) or more".into());
    }
    let lr = opts.preset.adam.lr;
    if !(lr.is_finite() && lr > 0.0 && lr <= 1.0) {
        return bad(format!(
            "learning rate {lr}: expected a finite value in (0, 1]"
        ));
    }
    Ok(())
}

/// Refuses a checkpoint whose progress cannot be this run's: an epoch past
/// the run's last, a batch past the epoch's end, or an impossible learning
/// rate (a corrupt or hand-edited state).
fn check_progress(ckpt: &Path, s: &CheckpointState, epochs: usize, n_batches: usize) -> Result<()> {
    if s.epoch > epochs || (s.epoch == epochs && s.batch > 0) {
        return Err(EnsembleError::bad(
            ckpt,
            format!(
                "checkpoint state: epoch {} is past this run's {epochs} epochs",
                s.epoch
            ),
        ));
    }
    if s.batch > n_batches {
        return Err(EnsembleError::bad(
            ckpt,
            format!(
                "checkpoint state: batch {} is past the epoch's {n_batches} batches",
                s.batch
            ),
        ));
    }
    if !(s.lr.is_finite() && s.lr > 0.0) {
        return Err(EnsembleError::bad(
            ckpt,
            format!(
                "checkpoint state: learning rate {} is not a positive finite number",
                s.lr
            ),
        ));
    }
    Ok(())
}

/// The first non-finite weight of `model`, as an error naming the model,
/// the tensor and the step.
fn check_weights(model: &Model, kind: ModelKind, step: u64) -> Result<()> {
    for (name, t, _) in model.params().iter() {
        if let Some((i, v)) = t.data().iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(EnsembleError::Invalid(format!(
                "[{}] weight `{name}` became {v} (element {i}) by step {step}: training diverged; nothing was written",
                kind.name()
            )));
        }
    }
    Ok(())
}

/// Refuses to resume from a checkpoint (`saved`, read from `ckpt`) made
/// with other settings than this run's (`fresh`, its starting state) or on
/// other training data or starting weights.
fn check_resumable(
    ckpt: &Path,
    s: &CheckpointState,
    fresh: &CheckpointState,
    data: &Path,
) -> Result<()> {
    let mismatch = |what: &str, a: String, b: String| {
        EnsembleError::bad(
            ckpt,
            format!("checkpoint {what} is {a} but this run has {b}; resume with the same settings"),
        )
    };
    // Each setting as the checkpoint has it and as this run does, compared
    // by value and shown as text.
    let same = |what: &str, differ: bool, a: String, b: String| {
        if differ {
            Err(mismatch(what, a, b))
        } else {
            Ok(())
        }
    };
    macro_rules! same_field {
        ($what:expr, $field:ident) => {
            same(
                $what,
                s.$field != fresh.$field,
                s.$field.to_string(),
                fresh.$field.to_string(),
            )?
        };
    }
    same_field!("model", model);
    same_field!("seed", seed);
    same_field!("width", width);
    same_field!("batch", batch_sequences);
    same_field!("sequence count", sequences);
    same_field!("balanced semantic loss", balanced_semantic_loss);
    same(
        "semantic weight floor",
        fresh.balanced_semantic_loss && s.semantic_weight_floor != fresh.semantic_weight_floor,
        s.semantic_weight_floor.to_string(),
        fresh.semantic_weight_floor.to_string(),
    )?;
    same(
        "learning-rate schedule",
        s.lr_schedule != fresh.lr_schedule,
        s.lr_schedule.name().to_string(),
        fresh.lr_schedule.name().to_string(),
    )?;
    same_field!("frame stride", frame_stride);
    same_field!("loss scale", loss_scale);
    if let (Some(a), Some(b)) = (&s.data_digest, &fresh.data_digest)
        && a != b
    {
        return Err(mismatch(
            "training data",
            format!("a dataset with digest {a}"),
            format!("{} with digest {b}", data.display()),
        ));
    }
    if s.init_digest != fresh.init_digest {
        let show = |d: &Option<String>| {
            d.as_ref()
                .map_or("a fresh initialisation".to_string(), |d| {
                    format!("starting weights with digest {d}")
                })
        };
        return Err(mismatch(
            "start",
            show(&s.init_digest),
            show(&fresh.init_digest),
        ));
    }
    Ok(())
}

/// Trains one model (`kind`) on `data` into `out`: checkpoints
/// `checkpoint_<name>.safetensors`, final weights (`segmenter.safetensors`
/// or `member_k.safetensors`) and a training record (`segmenter.json`
/// manifest or `member_k.json`). For members, every frame must carry
/// `segm_proj` (see [`project_dataset`]). With [`TrainOptions::init`] the
/// model starts from those weights and the record gets a
/// [`FinetuneInfo`]; resuming checks that the starting weights, loss scale
/// and the other settings are those of the checkpoint.
#[expect(
    clippy::too_many_lines,
    reason = "the training loop is one pass over its checkpointed state; set-up checks live in check_resumable"
)]
pub fn train_model(
    kind: ModelKind,
    data: &Path,
    val: Option<&Path>,
    out: &Path,
    opts: &TrainOptions,
    backend: Arc<dyn Backend>,
) -> Result<TrainOutcome> {
    check_options(opts)?;
    if out.exists() && !out.is_dir() {
        return Err(EnsembleError::bad(
            out,
            "the output path exists and is not a folder".to_string(),
        ));
    }
    std::fs::create_dir_all(out)
        .map_err(|e| EnsembleError::io(out, "creating output directory", e))?;
    let bs = opts.batch_sequences;
    let width = opts.preset.width;
    let seed = kind.model_seed(opts.seed);
    let mut reader = DatasetReader::open(data)?;
    let n_seq = opts
        .max_sequences
        .map_or(reader.len(), |m| m.min(reader.len()));
    if n_seq == 0 {
        return Err(EnsembleError::Invalid(format!(
            "training set {} holds no sequence",
            data.display()
        )));
    }
    let n_batches = n_seq.div_ceil(bs);
    let data_digest = file_digest(data)?;
    if !(opts.loss_scale.is_finite() && opts.loss_scale > 0.0) {
        return Err(EnsembleError::Invalid(format!(
            "loss scale {}: expected a positive finite number",
            opts.loss_scale
        )));
    }
    let mut model = Model::new(kind.config(&opts.preset), seed, backend.clone())?;
    let init_digest = match &opts.init {
        Some(init) => {
            if !init.path.is_file() {
                return Err(EnsembleError::bad(
                    &init.path,
                    format!("starting weights for {} not found", kind.name()),
                ));
            }
            let d = file_digest(&init.path)?;
            model.load(&init.path, true)?;
            Some(d)
        }
        None => None,
    };
    let objective = reader
        .info()
        .meta
        .params
        .get("objective")
        .and_then(|v| v.as_str())
        .map(str::to_string);
    let ckpt = checkpoint_path(out, kind);
    if opts.frame_stride == 0 {
        return Err(EnsembleError::Invalid(
            "frame stride must be at least 1".into(),
        ));
    }
    let stride = opts.frame_stride;
    let fresh_state = CheckpointState {
        model: kind.name(),
        seed,
        width,
        batch_sequences: bs,
        sequences: n_seq,
        epoch: 0,
        batch: 0,
        step: 0,
        samples: 0,
        lr: opts.preset.adam.lr,
        adam_t: BTreeMap::new(),
        epoch_loss_sum: 0.0,
        epoch_loss_n: 0,
        last_epoch_loss: None,
        last_val_loss: None,
        seconds: 0.0,
        loss_scale: opts.loss_scale,
        init_digest: init_digest.clone(),
        data_digest: Some(data_digest),
        frame_stride: stride,
        best_val: None,
        balanced_semantic_loss: opts.balanced_semantic_loss,
        semantic_weight_floor: opts.semantic_weight_floor,
        lr_schedule: opts.lr_schedule,
    };
    let (mut opt, mut state) = if opts.resume && ckpt.is_file() {
        let (o, s) = load_checkpoint(&ckpt, &mut model, opts.preset.adam)?;
        check_resumable(&ckpt, &s, &fresh_state, data)?;
        check_progress(&ckpt, &s, opts.epochs, n_batches)?;
        opts.progress.report(
            kind,
            &TrainEvent::Note(format!(
                "resuming from {} at epoch {} batch {} step {}",
                ckpt.display(),
                s.epoch + 1,
                s.batch,
                s.step
            )),
            None,
        );
        (o, s)
    } else {
        if let Some(init) = &opts.init {
            opts.progress.report(
                kind,
                &TrainEvent::Note(format!(
                    "fine-tuning from {} (lr {}, loss scale {}, batch {} sequences)",
                    init.path.display(),
                    opts.preset.adam.lr,
                    opts.loss_scale,
                    bs
                )),
                None,
            );
        }
        (Optimizer::new(opts.preset.adam), fresh_state)
    };
    let ce: Vec<CeOptions> = match kind {
        ModelKind::Segmenter => vec![CeOptions {
            class_weights: (opts.preset.preset == Preset::Small)
                .then(|| balanced_class_weights(&mut reader, n_seq))
                .transpose()?,
            ..CeOptions::default()
        }],
        ModelKind::Member(_) if opts.balanced_semantic_loss => vec![
            CeOptions::default(),
            CeOptions {
                class_weights: Some(balanced_semantic_crop_weights(
                    &mut reader,
                    n_seq,
                    opts.semantic_weight_floor,
                )?),
                ..CeOptions::default()
            },
        ],
        ModelKind::Member(_) => vec![CeOptions::default()],
    };
    let t0 = Instant::now();
    let seconds_before = state.seconds;
    let mut run_samples = 0u64;
    let mut run_compute = 0.0f64;
    let mut epoch_losses = Vec::new();
    let mut val_losses = Vec::new();
    let total_steps = (opts.epochs * n_batches) as u64;
    let mut last_print = Instant::now();
    let save = |model: &Model, opt: &Optimizer, state: &mut CheckpointState| -> Result<()> {
        state.seconds = seconds_before + t0.elapsed().as_secs_f64();
        state.lr = opt.lr;
        state.adam_t = opt.moments.iter().map(|(k, v)| (k.clone(), v.2)).collect();
        // A diverged model is not checkpointed either: a resume would
        // carry it on.
        check_weights(model, kind, state.step)?;
        save_checkpoint(&ckpt, model, opt, state)
    };
    while state.epoch < opts.epochs {
        let mut order: Vec<usize> = (0..n_seq).collect();
        Rng::derive(seed, 1_000 + state.epoch as u64).shuffle(&mut order);
        let (epoch, first_batch) = (state.epoch, state.batch);
        let chunk = |b: usize| &order[b * bs..((b + 1) * bs).min(n_seq)];
        // The epoch's batches are read and decoded ahead of their steps (the
        // same batches in the same order), so that decoding does not leave
        // cores idle. On a one-thread pool (a lane of `--member all`) a loader
        // thread reads one or two ahead: 56 -> 58-59 samples/s per lane with
        // two lanes on two cores. On a larger pool a thread of its own would
        // preempt the pool's workers, and every parallel op would wait for
        // the preempted one (the segmenter went from 56 to 48-52 samples/s),
        // so there the next batch is read as the second half of a
        // `rayon::join` with the step: a worker that picks it up leaves the
        // step's ops to the others until it is done. The loader stops at the
        // first error (which the loop returns) or when the loop stops
        // receiving.
        let ahead = l2m_nn::pool_threads() == 1;
        let stopped_early = std::thread::scope(|scope| -> Result<bool> {
            let reader = &mut reader;
            let mut direct = None;
            let mut next: Option<Result<LoadedBatch>> = None;
            let rx = if ahead {
                let (tx, rx) = std::sync::mpsc::sync_channel::<Result<LoadedBatch>>(2);
                scope.spawn(move || {
                    for b in first_batch..n_batches {
                        let batch = load_batch(reader, kind, chunk(b), epoch, stride);
                        let failed = batch.is_err();
                        if tx.send(batch).is_err() || failed {
                            break;
                        }
                    }
                });
                Some(rx)
            } else {
                direct = Some(reader);
                None
            };
            while state.batch < n_batches {
                if opts.stop_after_steps.is_some_and(|s| state.step >= s) {
                    save(&model, &opt, &mut state)?;
                    return Ok(true);
                }
                let ts = Instant::now();
                let LoadedBatch { x, y, frames } = match &rx {
                    Some(rx) => rx.recv().map_err(|_| {
                        EnsembleError::Invalid(format!(
                            "[{}] the batch loader stopped",
                            kind.name()
                        ))
                    })??,
                    None => match next.take() {
                        Some(b) => b?,
                        None => load_batch(
                            direct
                                .as_deref_mut()
                                .expect("a reader when there is no loader"),
                            kind,
                            chunk(state.batch),
                            epoch,
                            stride,
                        )?,
                    },
                };
                if opts.lr_schedule != LrSchedule::Exponential {
                    opt.lr = opts.lr_schedule.lr(
                        &opts.preset.adam,
                        state.epoch,
                        state.step,
                        total_steps,
                    );
                }
                let mut fb = || forward_backward_scaled(&mut model, &x, &y, &ce, opts.loss_scale);
                let fb = match direct.as_deref_mut() {
                    Some(r) if state.batch + 1 < n_batches => {
                        let following = chunk(state.batch + 1);
                        let (fb, b) =
                            l2m_nn::join(fb, || load_batch(r, kind, following, epoch, stride));
                        next = Some(b);
                        fb
                    }
                    _ => fb(),
                };
                let (_, loss, grads) = fb?;
                if !loss.is_finite() {
                    return Err(EnsembleError::Invalid(format!(
                        "[{}] loss became {loss} at step {}",
                        kind.name(),
                        state.step
                    )));
                }
                opt.step(backend.as_ref(), &mut model, &grads)?;
                state.step += 1;
                state.batch += 1;
                state.samples += frames as u64;
                state.epoch_loss_sum += loss;
                state.epoch_loss_n += 1;
                run_samples += frames as u64;
                run_compute += ts.elapsed().as_secs_f64();
                let hook = matches!(opts.progress, TrainProgress::Hook(_));
                if hook || last_print.elapsed().as_secs_f64() >= 2.0 || state.step == 1 {
                    last_print = Instant::now();
                    let sps = run_samples as f64 / run_compute.max(1e-9);
                    let step_s = run_compute / run_samples.max(1) as f64 * (frames as f64);
                    let eta = (total_steps.saturating_sub(state.step)) as f64 * step_s;
                    let event = TrainEvent::Step {
                        epoch: (state.epoch + 1, opts.epochs),
                        step: (state.step, total_steps),
                        loss,
                        samples_per_second: sps,
                    };
                    opts.progress.report(kind, &event, Some(eta));
                }
                if opts.checkpoint_every > 0 && state.step % opts.checkpoint_every == 0 {
                    save(&model, &opt, &mut state)?;
                }
            }
            Ok(false)
        })?;
        if stopped_early {
            return Ok(TrainOutcome {
                finished: false,
                steps: state.step,
                epoch_losses,
                val_losses,
                samples_per_second: run_samples as f64 / run_compute.max(1e-9),
                weights: None,
            });
        }
        let mean = state.epoch_loss_sum / state.epoch_loss_n.max(1) as f64;
        state.last_epoch_loss = Some(mean);
        epoch_losses.push(mean);
        if let Some(v) = val {
            let vl = validation_loss(&mut model, kind, v, bs, None, stride)?;
            state.last_val_loss = Some(vl);
            val_losses.push(vl);
            if opts.select_best && state.best_val.is_none_or(|(_, b)| vl < b) {
                state.best_val = Some((state.epoch + 1, vl));
                // `Model::save` writes atomically.
                model.save(&best_path(out, kind))?;
                // The checkpoint and the best weights must agree on resume.
                save(&model, &opt, &mut state)?;
            }
        }
        opts.progress.report(
            kind,
            &TrainEvent::Epoch {
                epoch: (state.epoch + 1, opts.epochs),
                train_loss: mean,
                val_loss: state.last_val_loss,
            },
            None,
        );
        opt.decay_lr();
        state.epoch += 1;
        state.batch = 0;
        state.epoch_loss_sum = 0.0;
        state.epoch_loss_n = 0;
    }
    save(&model, &opt, &mut state)?;
    let info = TrainingInfo {
        seed,
        epochs: opts.epochs,
        steps: state.step,
        samples: state.samples,
        train_loss: state.last_epoch_loss.unwrap_or(f64::NAN),
        val_loss: match (opts.select_best, state.best_val) {
            (true, Some((_, v))) => Some(v),
            _ => state.last_val_loss,
        },
        selected_epoch: state.best_val.filter(|_| opts.select_best).map(|(e, _)| e),
        lr_schedule: (opts.lr_schedule != LrSchedule::Exponential).then_some(opts.lr_schedule),
        dataset: data.display().to_string(),
        seconds: state.seconds,
        finetune: match (&opts.init, init_digest) {
            (Some(init), Some(digest)) => Some(FinetuneInfo {
                from: init.path.display().to_string(),
                from_digest: digest,
                base: init.base.clone().map(Box::new),
                objective,
                lr: opts.preset.adam.lr,
                loss_scale: opts.loss_scale,
                batch_sequences: bs,
            }),
            _ => None,
        },
    };
    let info_json = serde_json::to_string_pretty(&info).expect("info serialises");
    let best = best_path(out, kind);
    check_weights(&model, kind, state.step)?;
    let save_final = |model: &Model, w: &Path| -> Result<()> {
        if info.selected_epoch.is_some() {
            let bytes = std::fs::read(&best)
                .map_err(|e| EnsembleError::io(&best, "reading the best epoch's weights", e))?;
            Ok(write_atomic(w, &bytes)?)
        } else {
            Ok(model.save(w)?)
        }
    };
    let weights = match kind {
        ModelKind::Segmenter => {
            let w = out.join(SEGMENTER_FILE);
            save_final(&model, &w)?;
            Manifest {
                format: MANIFEST_FORMAT.into(),
                kind: "segmenter".into(),
                preset: opts.preset.preset,
                width,
                segm_channels: 1,
                members: 1,
                files: vec![SEGMENTER_FILE.into()],
                training: vec![info],
                digests: vec![file_digest(&w)?],
            }
            .write(&out.join(SEGMENTER_MANIFEST))?;
            w
        }
        ModelKind::Member(k) => {
            let w = out.join(member_file(k));
            save_final(&model, &w)?;
            write_atomic(out.join(member_info_file(k)), info_json.as_bytes())?;
            w
        }
    };
    Ok(TrainOutcome {
        finished: true,
        steps: state.step,
        epoch_losses,
        val_losses,
        samples_per_second: run_samples as f64 / run_compute.max(1e-9),
        weights: Some(weights),
    })
}

/// Writes `ensemble.json` for members `0..n` of `dir` (each needs its
/// `member_k.safetensors` and `member_k.json`); an error names the first
/// missing file. `width` and `segm_channels` are the members' architecture
/// ([`predictor_config_with`]).
pub fn write_ensemble_manifest(
    dir: &Path,
    preset: Preset,
    width: f64,
    segm_channels: usize,
    n: usize,
) -> Result<Manifest> {
    let mut training = Vec::with_capacity(n);
    let mut files = Vec::with_capacity(n);
    for k in 0..n {
        let w = dir.join(member_file(k));
        if !w.is_file() {
            return Err(EnsembleError::bad(
                &w,
                format!("member {k} of {n} has not been trained yet"),
            ));
        }
        let ip = dir.join(member_info_file(k));
        let text =
            std::fs::read_to_string(&ip).map_err(|e| EnsembleError::io(&ip, "reading", e))?;
        let info: TrainingInfo = serde_json::from_str(&text)
            .map_err(|e| EnsembleError::bad(&ip, format!("invalid training record: {e}")))?;
        training.push(info);
        files.push(member_file(k));
    }
    let m = Manifest {
        format: MANIFEST_FORMAT.into(),
        kind: "ensemble".into(),
        preset,
        width,
        segm_channels,
        members: n,
        digests: Manifest::digests_of(dir, &files)?,
        files,
        training,
    };
    m.write(&dir.join(ENSEMBLE_MANIFEST))?;
    Ok(m)
}

/// Copies the first `max_sequences` sequences of `input` to `output`, adding
/// the projected segmentation `s_t` of every frame by
/// [`crate::projected_segmentation`] (the agent's recipe; the default camera
/// of §3.1 at the frame's size, default projection parameters, a G × G grid
/// of 0.1 m cells with G the crop size). Frames that already carry
/// `segm_proj` are replaced. Returns the frames written.
pub fn project_dataset(
    input: &Path,
    output: &Path,
    segmenter: &mut dyn Segmenter,
    max_sequences: Option<usize>,
) -> Result<u64> {
    let mut reader = DatasetReader::open(input)?;
    let n = max_sequences.map_or(reader.len(), |m| m.min(reader.len()));
    let mut writer = DatasetWriter::create(output, reader.info().meta.clone())?;
    let mut frames_written = 0u64;
    for (i, seq) in reader.sequences()?.enumerate() {
        if i >= n {
            break;
        }
        let mut seq = seq?;
        for f in &mut seq {
            let g = f.occ_accum.shape().get(1).copied().unwrap_or(0);
            let how = SegmProjection {
                image_size: f.rgb.width,
                grid: EgoGrid::new(g, l2m_core::grid::CELL_SIZE),
                ..SegmProjection::default()
            };
            let camera = CameraIntrinsics::default().with_size(f.depth.width, f.depth.height);
            let crop = projected_segmentation(segmenter, &f.rgb, &f.depth, &camera, &how)
                .map_err(|e| match e {
                    l2m_projection::SegmentationError::Segmenter(m) => EnsembleError::from(m),
                    e => EnsembleError::Projection {
                        what: format!("{}/{} of {}", f.sequence_id, f.step, input.display()),
                        message: e.to_string(),
                    },
                })?
                .crop;
            f.segm_proj = Some(
                l2m_record::tensor::Array::new(vec![SEM_CLASSES, g, g], crop).ok_or_else(|| {
                    EnsembleError::Invalid("projected crop has the wrong size".into())
                })?,
            );
            frames_written += 1;
        }
        writer.write_sequence(&seq)?;
    }
    writer.finish()?;
    Ok(frames_written)
}
