//! The two networks, the [`Segmenter`] and [`MapPredictor`] traits, and
//! loading trained models from a directory (safetensors + JSON manifest).

use std::path::Path;
use std::sync::Arc;

use l2m_core::image::{LabelImage, RgbImage};
use l2m_nn::model::{Architecture, Model, ModelConfig};
use l2m_nn::{Backend, Tensor};
use serde::{Deserialize, Serialize};

use l2m_core::fsio::write_atomic;

use crate::error::{EnsembleError, Result};
use crate::preset::Preset;
use crate::stats::EnsembleStats;

/// Occupancy classes (free, occupied, unknown... §2.1).
pub const OCC_CLASSES: usize = 3;
/// Semantic classes (§2.2).
pub const SEM_CLASSES: usize = 27;
/// The manifest format tag.
pub const MANIFEST_FORMAT: &str = "l2m-ensemble/1";
/// File name of the segmenter weights in its directory.
pub const SEGMENTER_FILE: &str = "segmenter.safetensors";
/// File name of the segmenter manifest.
pub const SEGMENTER_MANIFEST: &str = "segmenter.json";
/// File name of the ensemble manifest.
pub const ENSEMBLE_MANIFEST: &str = "ensemble.json";

/// The image segmenter (§4.2): RGB/255, 3 × H × W -> 27 × H × W logits.
pub fn segmenter_config(width: f64) -> ModelConfig {
    ModelConfig {
        arch: Architecture::ResnetUnet {
            n_in: 3,
            n_out: SEM_CLASSES,
        },
        width,
    }
}

/// The two-stage map predictor (§4.4) as published: occupancy 3 × G × G and
/// projected segmentation 27 × G × G -> occupancy logits and 27-class
/// logits, the segmentation squeezed to one channel.
pub fn predictor_config(width: f64) -> ModelConfig {
    predictor_config_with(width, 1)
}

/// The two-stage map predictor with the segmentation squeezed to
/// `segm_channels` channels (1: as published, ⚠D3).
pub fn predictor_config_with(width: f64, segm_channels: usize) -> ModelConfig {
    ModelConfig {
        arch: Architecture::Hierarchical {
            n_occ: OCC_CLASSES,
            n_sem: SEM_CLASSES,
            segm_channels,
        },
        width,
    }
}

/// File name of member `k`'s weights.
pub fn member_file(k: usize) -> String {
    format!("member_{k}.safetensors")
}

/// File name of member `k`'s training record.
pub fn member_info_file(k: usize) -> String {
    format!("member_{k}.json")
}

/// What one training run did (stored in the manifests).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    /// The model's seed (initialisation and data order).
    pub seed: u64,
    /// Epochs trained.
    pub epochs: usize,
    /// Optimiser steps.
    pub steps: u64,
    /// Frames seen.
    pub samples: u64,
    /// Mean training loss of the last epoch: the sum of the cross-entropy
    /// terms, without a fine-tuning loss scale (so that offline and
    /// fine-tuned records compare).
    pub train_loss: f64,
    /// Validation loss after the last epoch, if a validation set was given
    /// (unscaled, like `train_loss`); with best-epoch selection, that of the
    /// selected epoch.
    pub val_loss: Option<f64>,
    /// The epoch (1-based) whose weights were kept, when the run selected
    /// the best validation epoch (absent: the last epoch's weights).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selected_epoch: Option<usize>,
    /// The learning-rate schedule when it was not the paper's exponential
    /// one (absent: exponential).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lr_schedule: Option<crate::preset::LrSchedule>,
    /// The training dataset file.
    pub dataset: String,
    /// Wall-clock seconds of training (summed over resumed runs).
    pub seconds: f64,
    /// Set when this run fine-tuned earlier weights (absent in offline
    /// records and in manifests written before fine-tuning existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finetune: Option<FinetuneInfo>,
}

/// How a fine-tuning run started and what it used (§8.5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FinetuneInfo {
    /// The weights file the run started from (an offline member).
    pub from: String,
    /// A digest of that file's bytes (FNV-1a 64, hex).
    pub from_digest: String,
    /// The training record of the starting weights, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<Box<TrainingInfo>>,
    /// The collection objective of the active dataset (`objective` in its
    /// collection parameters), if it records one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective: Option<String>,
    /// Initial learning rate.
    pub lr: f32,
    /// The loss scale λ multiplying both cross-entropy terms.
    pub loss_scale: f64,
    /// Batch size in sequences.
    pub batch_sequences: usize,
}

/// The most members a manifest may list.
pub const MAX_MEMBERS: usize = 64;
/// The largest width factor a manifest may give (the published model is 1).
pub const MAX_WIDTH: f64 = 4.0;
/// The largest segmentation squeeze width a manifest may give.
pub const MAX_SEGM_CHANNELS: usize = 64;

/// The JSON manifest of a trained segmenter or ensemble directory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`MANIFEST_FORMAT`].
    pub format: String,
    /// `segmenter` or `ensemble`.
    pub kind: String,
    /// The preset trained with.
    pub preset: Preset,
    /// The width factor.
    pub width: f64,
    /// Ensembles: the members' segmentation squeeze width
    /// ([`predictor_config_with`]); 1 (the published model) when absent.
    #[serde(default = "one")]
    pub segm_channels: usize,
    /// Number of models (1 for the segmenter, N for the ensemble).
    pub members: usize,
    /// The weight files, relative to the directory, one per model.
    pub files: Vec<String>,
    /// The training record of each model.
    pub training: Vec<TrainingInfo>,
    /// A digest of each weight file's bytes (FNV-1a 64, 16 hex digits), in
    /// `files` order; loading checks it, so a changed or corrupt weight
    /// file (one flipped bit) is an error naming it. Manifests written
    /// before digests existed have none and load unchecked.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub digests: Vec<String>,
}

fn one() -> usize {
    1
}

impl Manifest {
    /// Reads and checks a manifest (`kind` must match).
    pub fn read(path: &Path, kind: &str) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| EnsembleError::io(path, "reading manifest", e))?;
        let m: Manifest = serde_json::from_str(&text)
            .map_err(|e| EnsembleError::bad(path, format!("invalid manifest JSON: {e}")))?;
        if m.format != MANIFEST_FORMAT {
            return Err(EnsembleError::bad(
                path,
                format!("format `{}`, expected `{MANIFEST_FORMAT}`", m.format),
            ));
        }
        if m.kind != kind {
            return Err(EnsembleError::bad(
                path,
                format!("kind `{}`, expected `{kind}`", m.kind),
            ));
        }
        if m.files.len() != m.members || m.members == 0 {
            return Err(EnsembleError::bad(
                path,
                format!(
                    "`members` is {} but {} weight files are listed (expected equal and at least 1)",
                    m.members,
                    m.files.len()
                ),
            ));
        }
        if kind == "segmenter" && m.members != 1 {
            return Err(EnsembleError::bad(
                path,
                format!("`members` is {}, expected 1 for a segmenter", m.members),
            ));
        }
        if m.members > MAX_MEMBERS {
            return Err(EnsembleError::bad(
                path,
                format!("`members` is {}, at most {MAX_MEMBERS}", m.members),
            ));
        }
        if !(m.width.is_finite() && m.width > 0.0 && m.width <= MAX_WIDTH) {
            return Err(EnsembleError::bad(
                path,
                format!(
                    "`width` is {}, expected a width factor in (0, {MAX_WIDTH}]",
                    m.width
                ),
            ));
        }
        if m.segm_channels == 0 || m.segm_channels > MAX_SEGM_CHANNELS {
            return Err(EnsembleError::bad(
                path,
                format!(
                    "`segm_channels` is {}, expected 1 to {MAX_SEGM_CHANNELS}",
                    m.segm_channels
                ),
            ));
        }
        if !m.digests.is_empty() && m.digests.len() != m.files.len() {
            return Err(EnsembleError::bad(
                path,
                format!(
                    "{} `digests` for {} weight files (expected one per file, or none)",
                    m.digests.len(),
                    m.files.len()
                ),
            ));
        }
        if let Some((i, d)) = m.digests.iter().enumerate().find(|(_, d)| {
            d.len() != 16
                || !d
                    .bytes()
                    .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
        }) {
            return Err(EnsembleError::bad(
                path,
                format!("`digests[{i}]` is {d:?}, expected 16 lowercase hex digits"),
            ));
        }
        let mut seen = std::collections::HashSet::new();
        for (i, f) in m.files.iter().enumerate() {
            let p = Path::new(f);
            let inside = !f.is_empty()
                && p.components()
                    .all(|c| matches!(c, std::path::Component::Normal(_)));
            if !inside {
                return Err(EnsembleError::bad(
                    path,
                    format!(
                        "`files[{i}]` is {f:?}: weight files must be named relative to the manifest's folder, without `..` or a root"
                    ),
                ));
            }
            if !seen.insert(f.as_str()) {
                return Err(EnsembleError::bad(
                    path,
                    format!("`files[{i}]` lists {f:?} again: each member needs its own weights"),
                ));
            }
        }
        Ok(m)
    }
    /// The digests of the weight files `files` in `dir`, for
    /// [`Manifest::digests`].
    pub fn digests_of(dir: &Path, files: &[String]) -> Result<Vec<String>> {
        files
            .iter()
            .map(|f| crate::train::file_digest(&dir.join(f)))
            .collect()
    }

    /// Checks weight file `k` (in `dir`, the manifest's folder) against its
    /// digest, when the manifest has digests; the error names the file and
    /// the manifest.
    pub fn verify_file(&self, dir: &Path, k: usize) -> Result<()> {
        let (Some(want), Some(f)) = (self.digests.get(k), self.files.get(k)) else {
            return Ok(());
        };
        let path = dir.join(f);
        let got = crate::train::file_digest(&path)?;
        if &got != want {
            return Err(EnsembleError::bad(
                &path,
                format!(
                    "its bytes do not match the digest {want} in the {} manifest (got {got}): the file was changed or is corrupt",
                    self.kind
                ),
            ));
        }
        Ok(())
    }

    /// Writes the manifest atomically (temporary file, then rename).
    pub fn write(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).expect("manifest serialises");
        Ok(write_atomic(path, text.as_bytes())?)
    }
}

/// Converts an interleaved RGB image into a `[1, 3, H, W]` tensor / 255.
pub fn rgb_tensor(rgb: &RgbImage) -> Result<Tensor> {
    if rgb.channels != 3 {
        return Err(EnsembleError::Shape {
            what: "segmenter input image (H x W x C)".into(),
            expected: vec![rgb.height, rgb.width, 3],
            got: vec![rgb.height, rgb.width, rgb.channels],
        });
    }
    let (h, w) = (rgb.height, rgb.width);
    let mut data = vec![0.0f32; 3 * h * w];
    for (i, px) in rgb.data.chunks_exact(3).enumerate() {
        for c in 0..3 {
            data[c * h * w + i] = px[c] as f32 / 255.0;
        }
    }
    Ok(Tensor::new(&[1, 3, h, w], data)?)
}

/// Per-pixel argmax labels of channel-major class scores `[C * H * W]`
/// (first maximum on ties).
pub fn argmax_labels(probs: &[f32], classes: usize, width: usize, height: usize) -> LabelImage {
    LabelImage::from_vec(
        width,
        height,
        1,
        l2m_core::image::channel_argmax(probs, classes),
    )
}

l2m_core::avx2_dispatch!(
    /// Softmax over the classes of one channel-major `classes x cells` logit
    /// map, max-subtracted, with [`exp_nonpositive`] instead of libm's `expf`
    /// (which is slow enough on some machines to dominate an agent step).
    /// Cells are taken [`SOFTMAX_LANES`] at a time, each class plane read
    /// contiguously, so the loops vectorise; every cell's sum runs over the
    /// classes in order, so the result is that of the cell-by-cell formula.
    pub fn softmax_planes(logits: &[f32], classes: usize, cells: usize) -> Vec<f32>
        => softmax_planes_any
);

#[inline(always)]
fn softmax_planes_any(logits: &[f32], classes: usize, cells: usize) -> Vec<f32> {
    debug_assert_eq!(logits.len(), classes * cells);
    let mut out = vec![0.0f32; classes * cells];
    if classes == 0 {
        return out;
    }
    let whole = cells - cells % SOFTMAX_LANES;
    for c0 in (0..whole).step_by(SOFTMAX_LANES) {
        softmax_block(logits, classes, cells, c0, SOFTMAX_LANES, &mut out);
    }
    if whole < cells {
        softmax_block(logits, classes, cells, whole, cells - whole, &mut out);
    }
    out
}

/// One block of `n <= SOFTMAX_LANES` cells from `c0` of [`softmax_planes`].
#[inline(always)]
fn softmax_block(
    logits: &[f32],
    classes: usize,
    cells: usize,
    c0: usize,
    n: usize,
    out: &mut [f32],
) {
    let mut mx = [f32::NEG_INFINITY; SOFTMAX_LANES];
    for k in 0..classes {
        let x = &logits[k * cells + c0..][..n];
        for (m, &x) in mx.iter_mut().zip(x) {
            *m = m.max(x);
        }
    }
    let mut sum = [0.0f32; SOFTMAX_LANES];
    for k in 0..classes {
        let x = &logits[k * cells + c0..][..n];
        let o = &mut out[k * cells + c0..][..n];
        let mut e = [0.0f32; SOFTMAX_LANES];
        for ((e, &x), &m) in e.iter_mut().zip(x).zip(&mx) {
            *e = exp_nonpositive(x - m);
        }
        for ((o, &e), acc) in o.iter_mut().zip(&e).zip(sum.iter_mut()) {
            *o = e;
            *acc += e;
        }
    }
    let mut inv = [0.0f32; SOFTMAX_LANES];
    for (i, &s) in inv.iter_mut().zip(&sum) {
        *i = 1.0 / s;
    }
    for k in 0..classes {
        let o = &mut out[k * cells + c0..][..n];
        for (o, &i) in o.iter_mut().zip(&inv) {
            *o *= i;
        }
    }
}

/// Cells [`softmax_planes`] takes at a time.
pub const SOFTMAX_LANES: usize = 16;

pub use l2m_nn::math::exp_nonpositive;

pub use l2m_core::{MapPredictor, MemberProbs, ModelError, Segmenter};

/// The ensemble statistics of any [`MapPredictor`]'s members (provided for
/// every predictor).
pub trait PredictStats: MapPredictor {
    /// Member probabilities plus the ensemble statistics of both heads
    /// (all of them: mean, variance, entropy, BALD, variance objective).
    fn predict(&mut self, occ: &[f32], segm: &[f32], size: usize) -> Result<EnsemblePrediction> {
        let p = self.predict_members(occ, segm, size)?;
        let cells = size * size;
        Ok(EnsemblePrediction {
            size,
            occupancy: EnsembleStats::from_members(p.occ, OCC_CLASSES, cells)?,
            semantic: EnsembleStats::from_members(p.sem, SEM_CLASSES, cells)?,
        })
    }
    /// Member probabilities with only the mean and variance of both heads
    /// ([`EnsembleStats::mean_variance`]): what the agent registers each step.
    fn predict_mean_variance(
        &mut self,
        occ: &[f32],
        segm: &[f32],
        size: usize,
    ) -> Result<EnsemblePrediction> {
        let p = self.predict_members(occ, segm, size)?;
        let cells = size * size;
        Ok(EnsemblePrediction {
            size,
            occupancy: EnsembleStats::mean_variance(p.occ, OCC_CLASSES, cells)?,
            semantic: EnsembleStats::mean_variance(p.sem, SEM_CLASSES, cells)?,
        })
    }
}

impl<T: MapPredictor + ?Sized> PredictStats for T {}

/// The ensemble's output for one crop.
#[derive(Clone, Debug, PartialEq)]
pub struct EnsemblePrediction {
    /// Crop side G.
    pub size: usize,
    /// Occupancy head statistics (3 classes).
    pub occupancy: EnsembleStats,
    /// Semantic head statistics (27 classes); its `variance_objective` is the
    /// uncertainty u of §8.3.
    pub semantic: EnsembleStats,
}

/// A trained image segmenter.
#[derive(Debug)]
pub struct ImageSegmenter {
    model: Model,
    manifest: Option<Manifest>,
}

impl ImageSegmenter {
    /// Wraps a segmenter model (architecture checked).
    pub fn new(model: Model) -> Result<Self> {
        match model.config().arch {
            Architecture::ResnetUnet { n_in: 3, n_out } if n_out == SEM_CLASSES => Ok(Self {
                model,
                manifest: None,
            }),
            other => Err(EnsembleError::Invalid(format!(
                "segmenter must be ResnetUnet 3 -> {SEM_CLASSES}, got {other:?}"
            ))),
        }
    }
    /// Loads `segmenter.json` and `segmenter.safetensors` from `dir`.
    pub fn load(dir: &Path, backend: Arc<dyn Backend>) -> Result<Self> {
        let mpath = dir.join(SEGMENTER_MANIFEST);
        let manifest = Manifest::read(&mpath, "segmenter")?;
        let wpath = dir.join(&manifest.files[0]);
        if wpath.is_file() {
            manifest.verify_file(dir, 0)?;
        }
        let model = Model::from_checkpoint(segmenter_config(manifest.width), &wpath, backend)?;
        let mut s = Self::new(model)?;
        s.manifest = Some(manifest);
        Ok(s)
    }
    /// The manifest, if loaded from a directory.
    pub fn manifest(&self) -> Option<&Manifest> {
        self.manifest.as_ref()
    }
    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }
}

impl ImageSegmenter {
    fn probs(&mut self, rgb: &RgbImage) -> Result<Vec<f32>> {
        let x = rgb_tensor(rgb)?;
        let out = self.model.predict_probs(&[x])?;
        Ok(out[0].data().to_vec())
    }

    fn labels(&mut self, rgb: &RgbImage) -> Result<LabelImage> {
        let x = rgb_tensor(rgb)?;
        let out = self.model.predict(&[x])?;
        Ok(argmax_labels(
            out[0].data(),
            SEM_CLASSES,
            rgb.width,
            rgb.height,
        ))
    }
}

impl Segmenter for ImageSegmenter {
    fn classes(&self) -> usize {
        SEM_CLASSES
    }
    fn segment(&mut self, rgb: &RgbImage) -> std::result::Result<Vec<f32>, ModelError> {
        self.probs(rgb).map_err(ModelError::new)
    }
    /// The argmax of the logits (the same labels as the argmax of the
    /// softmax, without computing it).
    fn segment_labels(&mut self, rgb: &RgbImage) -> std::result::Result<LabelImage, ModelError> {
        self.labels(rgb).map_err(ModelError::new)
    }
}

/// The ensemble of N two-stage map predictors.
#[derive(Debug)]
pub struct Ensemble {
    members: Vec<Model>,
    manifest: Option<Manifest>,
}

impl Ensemble {
    /// Wraps trained members (each must be the hierarchical predictor).
    pub fn new(members: Vec<Model>) -> Result<Self> {
        if members.is_empty() {
            return Err(EnsembleError::Invalid(
                "an ensemble needs at least one member".into(),
            ));
        }
        for (k, m) in members.iter().enumerate() {
            if !matches!(
                m.config().arch,
                Architecture::Hierarchical {
                    n_occ: 3,
                    n_sem: 27,
                    ..
                }
            ) {
                return Err(EnsembleError::Invalid(format!(
                    "member {k}: expected the hierarchical 3/27 predictor, got {:?}",
                    m.config().arch
                )));
            }
        }
        Ok(Self {
            members,
            manifest: None,
        })
    }
    /// Loads `ensemble.json` and every listed member file from `dir`.
    pub fn load(dir: &Path, backend: Arc<dyn Backend>) -> Result<Self> {
        let mpath = dir.join(ENSEMBLE_MANIFEST);
        let manifest = Manifest::read(&mpath, "ensemble")?;
        let mut members = Vec::with_capacity(manifest.members);
        for (k, f) in manifest.files.iter().enumerate() {
            let wpath = dir.join(f);
            if !wpath.is_file() {
                return Err(EnsembleError::bad(
                    &wpath,
                    format!("member weights listed in {} are missing", mpath.display()),
                ));
            }
            manifest.verify_file(dir, k)?;
            members.push(Model::from_checkpoint(
                predictor_config_with(manifest.width, manifest.segm_channels),
                &wpath,
                backend.clone(),
            )?);
        }
        let mut e = Self::new(members)?;
        e.manifest = Some(manifest);
        Ok(e)
    }
    /// The manifest, if loaded from a directory.
    pub fn manifest(&self) -> Option<&Manifest> {
        self.manifest.as_ref()
    }
    /// The member models.
    pub fn members(&self) -> &[Model] {
        &self.members
    }
}

impl MapPredictor for Ensemble {
    fn n_members(&self) -> usize {
        self.members.len()
    }
    fn predict_members(
        &mut self,
        occ: &[f32],
        segm: &[f32],
        size: usize,
    ) -> std::result::Result<MemberProbs, ModelError> {
        self.run_members(occ, segm, size).map_err(ModelError::new)
    }
}

impl Ensemble {
    fn run_members(&mut self, occ: &[f32], segm: &[f32], size: usize) -> Result<MemberProbs> {
        let cells = size * size;
        if occ.len() != OCC_CLASSES * cells {
            return Err(EnsembleError::Shape {
                what: "occupancy crop".into(),
                expected: vec![OCC_CLASSES, size, size],
                got: vec![occ.len()],
            });
        }
        if segm.len() != SEM_CLASSES * cells {
            return Err(EnsembleError::Shape {
                what: "projected segmentation crop".into(),
                expected: vec![SEM_CLASSES, size, size],
                got: vec![segm.len()],
            });
        }
        let o = Tensor::new(&[1, OCC_CLASSES, size, size], occ.to_vec())?;
        let s = Tensor::new(&[1, SEM_CLASSES, size, size], segm.to_vec())?;
        let mut out = MemberProbs {
            size,
            occ: Vec::new(),
            sem: Vec::new(),
        };
        let run = |members: &mut [Model]| -> Result<Vec<(Vec<f32>, Vec<f32>)>> {
            members
                .iter_mut()
                .map(|m| {
                    let logits = m.predict(&[o.clone(), s.clone()])?;
                    Ok((
                        softmax_planes(logits[0].data(), OCC_CLASSES, cells),
                        softmax_planes(logits[1].data(), SEM_CLASSES, cells),
                    ))
                })
                .collect()
        };
        // With a free pool, two halves of the ensemble run side by side,
        // each member's ops on its own thread: the small members gain
        // nothing from splitting their ops, but a core each. Every member
        // computes exactly what it computes alone.
        let probs = if self.members.len() > 1 && l2m_nn::pool_threads() > 1 {
            let half = self.members.len().div_ceil(2);
            let (a, b) = self.members.split_at_mut(half);
            let (ra, rb) = l2m_nn::join(
                || l2m_nn::sequential(|| run(a)),
                || l2m_nn::sequential(|| run(b)),
            );
            let mut v = ra?;
            v.extend(rb?);
            v
        } else {
            run(&mut self.members)?
        };
        for (occ, sem) in probs {
            out.occ.push(occ);
            out.sem.push(sem);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softmax_planes_equals_the_cell_by_cell_formula_bit_for_bit() {
        let (classes, cells) = (27, 4 * 64 + 5);
        let mut rng = l2m_core::Rng::new(3);
        let mut logits: Vec<f32> = (0..classes * cells)
            .map(|_| rng.range_f32(-30.0, 30.0))
            .collect();
        logits[7] = f32::NEG_INFINITY;
        let p = softmax_planes(&logits, classes, cells);
        for i in 0..cells {
            let z: Vec<f32> = (0..classes).map(|k| logits[k * cells + i]).collect();
            let m = z.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b));
            let e: Vec<f32> = z.iter().map(|&x| exp_nonpositive(x - m)).collect();
            let inv = 1.0 / e.iter().fold(0.0f32, |a, &b| a + b);
            for k in 0..classes {
                assert_eq!(
                    p[k * cells + i].to_bits(),
                    (e[k] * inv).to_bits(),
                    "{k}, {i}"
                );
            }
        }
    }

    #[test]
    fn softmax_planes_matches_the_definition() {
        // 3 classes x 2 cells, channel-major.
        let logits = [1.0f32, -2.0, 2.0, 0.0, 3.0, 50.0];
        let p = softmax_planes(&logits, 3, 2);
        for cell in 0..2 {
            let z: Vec<f64> = (0..3).map(|c| logits[c * 2 + cell] as f64).collect();
            let m = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let den: f64 = z.iter().map(|v| (v - m).exp()).sum();
            for c in 0..3 {
                let want = (z[c] - m).exp() / den;
                assert!((p[c * 2 + cell] as f64 - want).abs() < 1e-6, "{c},{cell}");
            }
        }
    }
}
