//! `l2m train-segmenter` and `l2m train`: train the image segmenter, then
//! the ensemble members of the map predictor, on collected MCAP datasets.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Parser;
use l2m_ensemble::{
    ImageSegmenter, ModelKind, Preset, TrainOptions, project_dataset, train_model,
    write_ensemble_manifest,
};
use l2m_nn::{Device, backend_for};
use l2m_record::DatasetReader;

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
}

impl Common {
    fn options(&self, kind: ModelKind) -> anyhow::Result<(Preset, TrainOptions)> {
        let preset: Preset = self.preset.parse()?;
        let mut o = TrainOptions::from_preset(preset, kind, self.seed);
        if let Some(e) = self.epochs {
            o.epochs = e;
        }
        if let Some(m) = self.max_sequences {
            o.max_sequences = Some(m);
        }
        if let Some(c) = self.checkpoint_every {
            o.checkpoint_every = c;
        }
        o.resume = self.resume;
        Ok((preset, o))
    }
    fn backend(&self) -> anyhow::Result<std::sync::Arc<dyn l2m_nn::Backend>> {
        let d: Device = self.device.parse()?;
        Ok(backend_for(d)?)
    }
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
            "segmenter: {} steps, {:.1} samples/s, weights {}",
            out.steps,
            out.samples_per_second,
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
    /// Ensemble size (default: the preset's).
    #[arg(long)]
    members: Option<usize>,
}

/// Returns a dataset with `segm_proj`: the input itself if it has it, else a
/// cached projected copy in `out` (made with the segmenter once).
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
    let cached = out.join(format!("{tag}_projected.mcap"));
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
    std::fs::create_dir_all(out)?;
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
        for k in members {
            let kind = ModelKind::Member(k);
            let (_, opts) = c.options(kind)?;
            let out = train_model(kind, &data, val.as_deref(), &c.out, &opts, backend.clone())?;
            eprintln!(
                "member {k}: {} steps, {:.1} samples/s",
                out.steps, out.samples_per_second
            );
        }
        match write_ensemble_manifest(&c.out, preset, probe.preset.width, n) {
            Ok(_) => eprintln!("wrote {}", c.out.join("ensemble.json").display()),
            Err(e) => eprintln!("ensemble manifest not written yet: {e}"),
        }
        Ok(())
    }
}
