//! `l2m train-segmenter`, `l2m train` and `l2m finetune`: train the image
//! segmenter, then the ensemble members of the map predictor, on collected
//! MCAP datasets; then fine-tune the members on active data (§8.5).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Parser;
use l2m_ensemble::finetune::finetune_member_of;
use l2m_ensemble::{
    ImageSegmenter, LrSchedule, ModelKind, OfflineEnsemble, Preset, TrainOptions, project_dataset,
    train_model, write_ensemble_manifest,
};
use l2m_nn::{Device, backend_for};
use l2m_record::DatasetReader;

/// The command-line overrides that `train`, `train-segmenter` and
/// `finetune` share, applied on top of the preset's options (`None`: keep
/// the preset's value).
struct Overrides {
    epochs: Option<usize>,
    lr: Option<f32>,
    batch_sequences: Option<usize>,
    max_sequences: Option<usize>,
    checkpoint_every: Option<u64>,
    resume: bool,
}

impl Overrides {
    fn apply(self, o: &mut TrainOptions) {
        if let Some(e) = self.epochs {
            o.epochs = e;
        }
        if let Some(lr) = self.lr {
            o.preset.adam.lr = lr;
        }
        if let Some(b) = self.batch_sequences {
            o.batch_sequences = b;
        }
        if let Some(m) = self.max_sequences {
            o.max_sequences = Some(m);
        }
        if let Some(c) = self.checkpoint_every {
            o.checkpoint_every = c;
        }
        o.resume = self.resume;
        o.progress = crate::progress::training();
    }
}

/// Options shared by both commands.
#[derive(Parser, Debug, Clone)]
pub struct Common {
    /// Training dataset (MCAP from `l2m collect`).
    #[arg(long)]
    data: PathBuf,
    /// Held-out validation dataset.
    #[arg(long)]
    val: Option<PathBuf>,
    /// Output directory (weights, manifest, checkpoints).
    #[arg(long)]
    out: PathBuf,
    /// `small` or `paper`.
    #[arg(long, default_value = "small")]
    preset: String,
    /// Epochs (default: the preset's).
    #[arg(long)]
    epochs: Option<usize>,
    /// Run seed; each model derives its own from it.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Use at most this many training sequences (default: the preset's).
    #[arg(long)]
    max_sequences: Option<usize>,
    /// Checkpoint interval in steps (default: the preset's).
    #[arg(long)]
    checkpoint_every: Option<u64>,
    /// Continue from the checkpoint in --out.
    #[arg(long)]
    resume: bool,
    /// cpu, gpu or auto.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Adam learning rate (default: the preset's).
    #[arg(long)]
    lr: Option<f32>,
    /// Batch size in sequences (default: the preset's).
    #[arg(long)]
    batch_sequences: Option<usize>,
    /// Use every k-th frame of each sequence (default: the preset's; the
    /// small segmenter uses 5, the members 1).
    #[arg(long)]
    frame_stride: Option<usize>,
    /// Weight the members' semantic loss by class (inverse square-root
    /// frequency of the ground-truth crop labels, clipped to [0.25, 4]).
    /// (default: the preset's; `--balanced-semantic-loss` alone means true).
    #[arg(long, num_args = 0..=1, default_missing_value = "true")]
    balanced_semantic_loss: Option<bool>,
    /// Lower clip of those weights (default: the preset's; the upper is 4).
    #[arg(long)]
    semantic_weight_floor: Option<f32>,
    /// Members: channels the 1 x 1 squeeze of the projected segmentation
    /// gives the semantic stage (default: the preset's; 1 is the published
    /// model, 27 the paper's description).
    #[arg(long)]
    segm_channels: Option<usize>,
    /// Members' learning-rate schedule: `exponential` (lr x 0.99 per epoch,
    /// the paper's) or `cosine` (that, times a half cosine over all steps
    /// falling to 0 at the last). Default: the preset's.
    #[arg(long)]
    lr_schedule: Option<LrSchedule>,
}

impl Common {
    fn options(&self, kind: ModelKind) -> anyhow::Result<(Preset, TrainOptions)> {
        let preset: Preset = self.preset.parse()?;
        let mut o = TrainOptions::from_preset(preset, kind, self.seed);
        Overrides {
            epochs: self.epochs,
            lr: self.lr,
            batch_sequences: self.batch_sequences,
            max_sequences: self.max_sequences,
            checkpoint_every: self.checkpoint_every,
            resume: self.resume,
        }
        .apply(&mut o);
        if let Some(k) = self.frame_stride {
            o.frame_stride = k;
        }
        if let Some(b) = self.balanced_semantic_loss {
            o.balanced_semantic_loss = b && kind != ModelKind::Segmenter;
        }
        if let Some(f) = self.semantic_weight_floor {
            anyhow::ensure!(
                f > 0.0 && f <= 4.0,
                "--semantic-weight-floor {f}: expected a number in (0, 4]"
            );
            o.semantic_weight_floor = f;
        }
        if let Some(sched) = self.lr_schedule {
            anyhow::ensure!(
                kind != ModelKind::Segmenter,
                "--lr-schedule applies to the map-predictor members only"
            );
            o.lr_schedule = sched;
        }
        if let Some(k) = self.segm_channels {
            anyhow::ensure!(k >= 1, "--segm-channels {k}: expected at least 1");
            o.preset.segm_channels = k;
        }
        Ok((preset, o))
    }
    fn backend(&self) -> anyhow::Result<std::sync::Arc<dyn l2m_nn::Backend>> {
        let d: Device = self.device.parse()?;
        Ok(backend_for(d)?)
    }
}

/// The mean training loss of each epoch run here, for the summary line:
/// `train loss per epoch [l1, l2, …]` (6 decimals; what a comparison of
/// two runs, e.g. on two devices, reads).
fn loss_curve(out: &l2m_ensemble::train::TrainOutcome) -> String {
    let v: Vec<String> = out.epoch_losses.iter().map(|l| format!("{l:.6}")).collect();
    format!("train loss per epoch [{}]", v.join(", "))
}

/// Train the image segmenter.
#[derive(Parser, Debug)]
pub struct SegmenterArgs {
    #[command(flatten)]
    common: Common,
}

impl SegmenterArgs {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        let c = &self.common;
        let (_, opts) = c.options(ModelKind::Segmenter)?;
        let out = train_model(
            ModelKind::Segmenter,
            &c.data,
            c.val.as_deref(),
            &c.out,
            &opts,
            c.backend()?,
        )?;
        eprintln!(
            "segmenter: {} steps, {:.1} samples/s, {}, weights {}",
            out.steps,
            out.samples_per_second,
            loss_curve(&out),
            out.weights
                .map(|p| p.display().to_string())
                .unwrap_or_default()
        );
        Ok(())
    }
}

/// Train ensemble members of the map predictor.
#[derive(Parser, Debug)]
pub struct Args {
    #[command(flatten)]
    common: Common,
    /// Trained segmenter directory (for the projected segmentation when the
    /// dataset has no `segm_proj`).
    #[arg(long)]
    segmenter: Option<PathBuf>,
    /// `all` or a member index.
    #[arg(long, default_value = "all")]
    member: String,
    /// Members trained at once, each on its own share of the cores (a
    /// rayon pool of cores / lanes threads). 0: one per core.
    #[arg(long, default_value_t = 0)]
    lanes: usize,
    /// Ensemble size (default: the preset's).
    #[arg(long)]
    members: Option<usize>,
}

/// Runs `job` for every member, `lanes` members at a time (0: one lane per
/// core), each lane taking members in order on a rayon pool of its own with
/// an equal share of the global pool's threads (at least one); the first
/// error stops the lane that hit it and is returned once the others finish
/// (their checkpoints stay, so `--resume` continues).
///
/// Lanes used to share the global pool: every op of both members was split
/// across the same two workers, and two lanes trained at 46.5 samples/s
/// each where two single-threaded processes gave 54-56 (docs/benchmarks.md).
/// A member's numbers depend on how many threads it trains on (the CPU
/// backend splits a batch into one range per thread and sums their weight
/// gradients), so a member trained alone reproduces its `--member all` run
/// when given that lane's threads (`RAYON_NUM_THREADS`).
fn in_lanes<F>(members: &[usize], lanes: usize, job: F) -> anyhow::Result<()>
where
    F: Fn(usize) -> anyhow::Result<()> + Sync,
{
    let lanes = match lanes {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
    .clamp(1, members.len().max(1));
    if lanes == 1 {
        return members
            .iter()
            .try_for_each(|&k| job(k).with_context(|| format!("member {k}")));
    }
    let threads = (rayon::current_num_threads() / lanes).max(1);
    let results: Vec<anyhow::Result<()>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..lanes)
            .map(|lane| {
                let job = &job;
                s.spawn(move || {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .thread_name(move |i| format!("lane{lane}-{i}"))
                        .build()
                        .with_context(|| format!("starting lane {lane}'s {threads} threads"))?;
                    pool.install(|| {
                        members
                            .iter()
                            .skip(lane)
                            .step_by(lanes)
                            .try_for_each(|&k| job(k).with_context(|| format!("member {k}")))
                    })
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a training lane panicked")))
            })
            .collect()
    });
    results.into_iter().collect()
}

/// Returns a dataset with `segm_proj`: the input itself if it has it, else a
/// cached projected copy in `out`, made with the segmenter once and named by
/// the digests of the segmenter's weights and of the input dataset's bytes.
fn with_projection(
    data: &Path,
    out: &Path,
    tag: &str,
    segmenter: Option<&Path>,
    backend: &std::sync::Arc<dyn l2m_nn::Backend>,
    max_sequences: Option<usize>,
) -> anyhow::Result<PathBuf> {
    let reader = DatasetReader::open(data)?;
    if reader.info().has_segm_proj {
        return Ok(data.to_path_buf());
    }
    // The cache is keyed by the segmenter's weights and by the dataset it
    // projects: retraining the segmenter, or collecting the data again
    // (with the same number of sequences), must not reuse old projections.
    let data_digest = l2m_ensemble::train::file_digest(data)
        .with_context(|| format!("reading dataset {}", data.display()))?;
    let cached = match segmenter {
        Some(dir) => {
            let weights = dir.join(l2m_ensemble::models::SEGMENTER_FILE);
            let digest = l2m_ensemble::train::file_digest(&weights)
                .with_context(|| format!("reading segmenter weights {}", weights.display()))?;
            out.join(format!(
                "{tag}_projected_{}_{}.mcap",
                &digest[..12],
                &data_digest[..12]
            ))
        }
        None => out.join(format!("{tag}_projected_{}.mcap", &data_digest[..12])),
    };
    if cached.is_file() {
        let n = DatasetReader::open(&cached)?.len();
        let want = max_sequences.map_or(reader.len(), |m| m.min(reader.len()));
        if n == want {
            eprintln!("using cached projected dataset {}", cached.display());
            return Ok(cached);
        }
    }
    let Some(seg_dir) = segmenter else {
        bail!(
            "{} has no projected segmentation (segm_proj); pass --segmenter DIR",
            data.display()
        );
    };
    let mut seg = ImageSegmenter::load(seg_dir, backend.clone())
        .with_context(|| format!("loading segmenter from {}", seg_dir.display()))?;
    std::fs::create_dir_all(out)
        .with_context(|| format!("creating the output folder {}", out.display()))?;
    eprintln!("projecting segmenter labels for {} ...", data.display());
    let n = project_dataset(data, &cached, &mut seg, max_sequences)?;
    eprintln!("wrote {} ({n} frames)", cached.display());
    Ok(cached)
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        let c = &self.common;
        let (preset, probe) = c.options(ModelKind::Member(0))?;
        let n = self.members.unwrap_or(probe.preset.members);
        if n == 0 {
            bail!("--members 0: an ensemble needs at least one member");
        }
        let members: Vec<usize> = if self.member == "all" {
            (0..n).collect()
        } else {
            let k: usize = self.member.parse().with_context(|| {
                format!("--member `{}`: expected `all` or an index", self.member)
            })?;
            if k >= n {
                bail!("--member {k}: the ensemble has {n} members (0..{})", n - 1);
            }
            vec![k]
        };
        let backend = c.backend()?;
        let seg = self.segmenter.as_deref();
        let data = with_projection(&c.data, &c.out, "train", seg, &backend, probe.max_sequences)?;
        let val = match &c.val {
            Some(v) => Some(with_projection(v, &c.out, "val", seg, &backend, None)?),
            None => None,
        };
        in_lanes(&members, self.lanes, |k| {
            let kind = ModelKind::Member(k);
            let (_, opts) = c.options(kind)?;
            let out = train_model(kind, &data, val.as_deref(), &c.out, &opts, backend.clone())?;
            eprintln!(
                "member {k}: {} steps, {:.1} samples/s, {}",
                out.steps,
                out.samples_per_second,
                loss_curve(&out)
            );
            Ok(())
        })?;
        match write_ensemble_manifest(
            &c.out,
            preset,
            probe.preset.width,
            probe.preset.segm_channels,
            n,
        ) {
            Ok(_) => eprintln!("wrote {}", c.out.join("ensemble.json").display()),
            Err(e) => eprintln!("ensemble manifest not written yet: {e}"),
        }
        Ok(())
    }
}

/// Fine-tune the members of an offline ensemble on active data.
///
/// Each member starts from its weights in `--from` and is trained with the
/// preset's fine-tuning settings (paper: Adam lr 1e-4, betas 0.5/0.999,
/// lr × 0.99 per epoch, loss scale 0.2, batches of 6 sequences, a
/// checkpoint every 4 000 steps); the segmenter stays frozen and only
/// supplies the projected segmentation. Writes a new ensemble directory
/// (`member_k.safetensors`, `member_k.json`, `ensemble.json` once every
/// member is done); `--resume` continues from the checkpoints in `--out`.
#[derive(Parser, Debug)]
pub struct FinetuneArgs {
    /// The offline ensemble directory (`ensemble.json` + members).
    #[arg(long)]
    from: PathBuf,
    /// Active training dataset (MCAP from `l2m collect-active`).
    #[arg(long)]
    data: PathBuf,
    /// Held-out active validation dataset (validation loss after each epoch).
    #[arg(long)]
    val: Option<PathBuf>,
    /// Trained segmenter directory (for the projected segmentation when the
    /// dataset has no `segm_proj`).
    #[arg(long)]
    segmenter: Option<PathBuf>,
    /// Output directory of the fine-tuned ensemble (must differ from --from).
    #[arg(long)]
    out: PathBuf,
    /// `all` or a member index.
    #[arg(long, default_value = "all")]
    member: String,
    /// Members fine-tuned at once, each on its own share of the cores (a
    /// rayon pool of cores / lanes threads). 0: one per core.
    #[arg(long, default_value_t = 0)]
    lanes: usize,
    /// `small` or `paper` (default: the preset the ensemble was trained with).
    #[arg(long)]
    preset: Option<String>,
    /// Epochs (default: the preset's `finetune_epochs`).
    #[arg(long)]
    epochs: Option<usize>,
    /// Learning rate (default: the preset's `finetune_lr`).
    #[arg(long)]
    lr: Option<f32>,
    /// Loss scale on both cross-entropy terms (default: the preset's, 0.2).
    #[arg(long)]
    loss_scale: Option<f64>,
    /// Batch size in sequences (default: the preset's).
    #[arg(long)]
    batch_sequences: Option<usize>,
    /// Use at most this many active sequences (default: all).
    #[arg(long)]
    max_sequences: Option<usize>,
    /// Checkpoint interval in steps (default: the preset's).
    #[arg(long)]
    checkpoint_every: Option<u64>,
    /// Run seed (data order); each member derives its own from it.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Continue from the checkpoints in --out.
    #[arg(long)]
    resume: bool,
    /// cpu, gpu or auto.
    #[arg(long, default_value = "cpu")]
    device: String,
}

impl FinetuneArgs {
    fn options(&self, preset: Preset, k: usize) -> TrainOptions {
        let mut o = TrainOptions::finetune_from_preset(preset, k, self.seed);
        Overrides {
            epochs: self.epochs,
            lr: self.lr,
            batch_sequences: self.batch_sequences,
            max_sequences: self.max_sequences,
            checkpoint_every: self.checkpoint_every,
            resume: self.resume,
        }
        .apply(&mut o);
        if let Some(s) = self.loss_scale {
            o.loss_scale = s;
        }
        o
    }

    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        let offline = OfflineEnsemble::open(&self.from)
            .with_context(|| format!("--from {}", self.from.display()))?;
        let preset: Preset = match &self.preset {
            Some(p) => p.parse()?,
            None => offline.manifest.preset,
        };
        let n = offline.members();
        let members: Vec<usize> = if self.member == "all" {
            (0..n).collect()
        } else {
            let k: usize = self.member.parse().with_context(|| {
                format!("--member `{}`: expected `all` or an index", self.member)
            })?;
            if k >= n {
                bail!(
                    "--member {k}: the ensemble in {} has {n} members (0..{})",
                    self.from.display(),
                    n - 1
                );
            }
            vec![k]
        };
        let d: Device = self.device.parse()?;
        let backend = backend_for(d)?;
        let probe = self.options(preset, 0);
        let seg = self.segmenter.as_deref();
        let data = with_projection(
            &self.data,
            &self.out,
            "active",
            seg,
            &backend,
            probe.max_sequences,
        )?;
        let val = match &self.val {
            Some(v) => Some(with_projection(
                v,
                &self.out,
                "active_val",
                seg,
                &backend,
                None,
            )?),
            None => None,
        };
        in_lanes(&members, self.lanes, |k| {
            let opts = self.options(preset, k);
            let out = finetune_member_of(
                &offline,
                k,
                &data,
                val.as_deref(),
                &self.out,
                &opts,
                backend.clone(),
            )?;
            eprintln!(
                "member {k}: fine-tuned {} steps, {:.1} samples/s, {}{}",
                out.steps,
                out.samples_per_second,
                loss_curve(&out),
                out.val_losses
                    .last()
                    .map_or(String::new(), |v| format!(", val loss {v:.4}"))
            );
            Ok(())
        })?;
        match write_ensemble_manifest(
            &self.out,
            preset,
            offline.manifest.width,
            offline.manifest.segm_channels,
            n,
        ) {
            Ok(_) => eprintln!("wrote {}", self.out.join("ensemble.json").display()),
            Err(e) => eprintln!("ensemble manifest not written yet: {e}"),
        }
        Ok(())
    }
}

#[cfg(test)]
mod lane_tests {
    use super::in_lanes;
    use std::sync::Mutex;

    #[test]
    fn every_member_runs_once_and_errors_name_the_member() {
        for lanes in [0, 1, 2, 3, 9] {
            let seen = Mutex::new(Vec::new());
            in_lanes(&[0, 1, 2, 3, 4], lanes, |k| {
                seen.lock().unwrap().push(k);
                Ok(())
            })
            .unwrap();
            let mut seen = seen.into_inner().unwrap();
            seen.sort();
            assert_eq!(seen, [0, 1, 2, 3, 4], "lanes {lanes}");
        }
        let err = in_lanes(&[0, 1, 2], 2, |k| {
            if k == 2 {
                anyhow::bail!("boom")
            }
            Ok(())
        })
        .unwrap_err();
        assert!(format!("{err:#}").contains("member 2: boom"), "{err:#}");
    }

    #[test]
    fn each_lane_gets_its_share_of_the_threads() {
        let share = (rayon::current_num_threads() / 2).max(1);
        let seen = Mutex::new(Vec::new());
        in_lanes(&[0, 1, 2, 3], 2, |k| {
            seen.lock().unwrap().push((k, rayon::current_num_threads()));
            Ok(())
        })
        .unwrap();
        let seen = seen.into_inner().unwrap();
        assert_eq!(seen.len(), 4);
        assert!(
            seen.iter().all(|&(_, t)| t == share),
            "{seen:?}, share {share}"
        );
    }
}
