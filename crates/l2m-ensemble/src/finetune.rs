//! Fine-tuning ensemble members on active data (§8.5).
//!
//! Each member starts from its final offline weights (`member_k.safetensors`
//! of a trained ensemble directory) and is trained on the active dataset
//! with the fine-tuning settings of the preset ([`TrainOptions::finetune_from_preset`]:
//! paper lr 1e-4, loss scale 0.2, batches of 6 sequences, a checkpoint every
//! 4 000 steps). It is [`train_model`] with [`TrainOptions::init`] set, so
//! checkpoints, progress lines, validation and bit-exact `resume` are those
//! of offline training. The segmenter is not trained here: the active
//! frames' projected segmentation comes from the frozen segmenter
//! ([`crate::project_dataset`]).
//!
//! The result is a new ensemble directory (`member_k.safetensors`,
//! `member_k.json`, then `ensemble.json` through
//! [`crate::write_ensemble_manifest`]) whose training records carry a
//! [`FinetuneInfo`](crate::models::FinetuneInfo): the starting weights and
//! their digest, the offline record, the active data's objective, lr, loss
//! scale and batch.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use l2m_nn::Backend;

use crate::error::{EnsembleError, Result};
use crate::models::{ENSEMBLE_MANIFEST, Manifest};
use crate::train::{InitWeights, ModelKind, TrainOptions, TrainOutcome, train_model};

/// A trained (offline) ensemble directory to fine-tune from, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct OfflineEnsemble {
    /// The directory.
    pub dir: PathBuf,
    /// Its `ensemble.json`.
    pub manifest: Manifest,
}

impl OfflineEnsemble {
    /// Reads `dir/ensemble.json` and checks that every listed member file
    /// exists; an error names the missing file.
    pub fn open(dir: &Path) -> Result<Self> {
        let mpath = dir.join(ENSEMBLE_MANIFEST);
        let manifest = Manifest::read(&mpath, "ensemble")?;
        for (k, f) in manifest.files.iter().enumerate() {
            let w = dir.join(f);
            if !w.is_file() {
                return Err(EnsembleError::bad(
                    &w,
                    format!(
                        "weights of member {k} listed in {} are missing",
                        mpath.display()
                    ),
                ));
            }
            manifest.verify_file(dir, k)?;
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest,
        })
    }
    /// Number of members N.
    pub fn members(&self) -> usize {
        self.manifest.members
    }
    /// The weights file of member `k`.
    pub fn member_weights(&self, k: usize) -> Result<PathBuf> {
        let f = self.manifest.files.get(k).ok_or_else(|| {
            EnsembleError::bad(
                self.dir.join(ENSEMBLE_MANIFEST),
                format!(
                    "member {k} requested but the ensemble has {} members (0..{})",
                    self.manifest.members,
                    self.manifest.members.saturating_sub(1)
                ),
            )
        })?;
        Ok(self.dir.join(f))
    }
    /// The starting point of member `k`: its weights and offline record.
    pub fn init(&self, k: usize) -> Result<InitWeights> {
        Ok(InitWeights {
            path: self.member_weights(k)?,
            base: self.manifest.training.get(k).cloned(),
        })
    }
}

/// True if `a` and `b` name the same existing directory.
fn same_dir(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Fine-tunes member `k` of the ensemble in `from` on `data` (with
/// validation on `val` after each epoch if given) into `out`. `opts` are
/// usually [`TrainOptions::finetune_from_preset`]; their `init` is replaced
/// by member `k`'s offline weights. The options' width must be the
/// ensemble's, and `out` must differ from `from` (the offline ensemble is
/// never overwritten). Every frame of `data` and `val` must carry
/// `segm_proj`.
pub fn finetune_member(
    from: &Path,
    k: usize,
    data: &Path,
    val: Option<&Path>,
    out: &Path,
    opts: &TrainOptions,
    backend: Arc<dyn Backend>,
) -> Result<TrainOutcome> {
    let offline = OfflineEnsemble::open(from)?;
    finetune_member_of(&offline, k, data, val, out, opts, backend)
}

/// [`finetune_member`] for an already opened ensemble.
pub fn finetune_member_of(
    offline: &OfflineEnsemble,
    k: usize,
    data: &Path,
    val: Option<&Path>,
    out: &Path,
    opts: &TrainOptions,
    backend: Arc<dyn Backend>,
) -> Result<TrainOutcome> {
    let init = offline.init(k)?;
    let width = offline.manifest.width;
    if width != opts.preset.width {
        return Err(EnsembleError::bad(
            offline.dir.join(ENSEMBLE_MANIFEST),
            format!(
                "the ensemble has width {width} (preset `{}`) but the fine-tuning options have width {} (preset `{}`); fine-tune with the ensemble's preset",
                offline.manifest.preset.name(),
                opts.preset.width,
                opts.preset.preset.name()
            ),
        ));
    }
    if same_dir(&offline.dir, out) {
        return Err(EnsembleError::Invalid(format!(
            "fine-tuning output {} is the offline ensemble's directory; choose another --out",
            out.display()
        )));
    }
    let mut o = opts.clone();
    o.init = Some(init);
    // The members' architecture is the ensemble's, whatever the preset says.
    o.preset.segm_channels = offline.manifest.segm_channels;
    train_model(ModelKind::Member(k), data, val, out, &o, backend)
}
