//! `l2m pipeline`: the small preset's whole learning pipeline, one command
//! (what reproduces the bundled models in `datasets/models/small`).
//!
//! Stages, each a run of this binary's own subcommands, in order:
//!
//! 1. `collect` the offline training and validation data (shortest paths
//!    between random navigable pairs in the training / validation houses);
//! 2. `train-segmenter`;
//! 3. `train` the four offline members (`--member all`);
//! 4. per active objective (variance, entropy, BALD): `collect-active` with
//!    the offline ensemble in the training houses (plus a held-out set in
//!    the validation houses), then `finetune` the offline members on it,
//!    giving the Active, Entropy and BALD ensembles.
//!
//! A stage whose output already exists is skipped, and training stages
//! resume from their own checkpoints, so an interrupted pipeline continues
//! where it stopped. Every stage is seeded; the same seed gives the same
//! models.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use l2m_active::Objective;

use crate::data;

/// Run the small preset's pipeline (offline data, segmenter, offline
/// ensemble, active data and fine-tuned ensembles).
#[derive(clap::Args)]
pub struct Args {
    /// Folder for the datasets and logs.
    #[arg(long, default_value = "out/pipeline")]
    work: PathBuf,
    /// Folder the models go to (default: datasets/models/small).
    #[arg(long)]
    models: Option<PathBuf>,
    /// Only the offline stages (collect, segmenter, offline ensemble).
    #[arg(long)]
    offline_only: bool,
    /// Active objectives to fine-tune with (variance gives `active`).
    #[arg(long, value_delimiter = ',', default_value = "variance,entropy,bald")]
    objectives: Vec<Objective>,
    /// Offline training sequences per training house (3 x 200 world-v2
    /// houses: about as many sequences as 12 x 56 gave on world v1).
    #[arg(long, default_value_t = 3)]
    train_sequences_per_scene: usize,
    /// Offline validation sequences per validation house.
    #[arg(long, default_value_t = 2)]
    val_sequences_per_scene: usize,
    /// Active sequences in the training houses, spread evenly over the
    /// plan of episode starts and random starts (`collect-active
    /// --max-sequences`).
    #[arg(long, default_value_t = 330)]
    active_train_sequences: usize,
    /// Active sequences from the validation episodes' starts.
    #[arg(long, default_value_t = 110)]
    active_val_sequences: usize,
    /// Random active starts per training house, besides the episode starts.
    #[arg(long, default_value_t = 0)]
    active_random_starts: usize,
    /// Base seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// The ensemble folder an objective's fine-tuning produces.
pub fn ensemble_name(o: Objective) -> &'static str {
    match o {
        Objective::Variance => "active",
        Objective::Entropy => "entropy",
        Objective::Bald => "bald",
    }
}

struct Runner {
    exe: PathBuf,
    logs: PathBuf,
}

impl Runner {
    /// Runs `l2m <args>` unless `done` exists; the child's stderr goes to
    /// the terminal and its stdout to `logs/<name>.log`.
    fn stage(&self, name: &str, done: &Path, args: &[String]) -> Result<()> {
        if done.exists() {
            eprintln!("[pipeline] {name}: {} exists, skipped", done.display());
            return Ok(());
        }
        let shown = format!("l2m {}", args.join(" "));
        eprintln!("[pipeline] {name}: {shown}");
        let t0 = Instant::now();
        let log = self.logs.join(format!("{name}.log"));
        let out =
            std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let status = Command::new(&self.exe)
            .args(args)
            .stdout(out)
            .status()
            .with_context(|| format!("starting {shown}"))?;
        if !status.success() {
            bail!("stage {name} failed ({status}): {shown}");
        }
        if !done.exists() {
            bail!(
                "stage {name} finished but {} is missing: {shown}",
                done.display()
            );
        }
        eprintln!(
            "[pipeline] {name}: done in {:.1} min",
            t0.elapsed().as_secs_f64() / 60.0
        );
        Ok(())
    }
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

impl Args {
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        let models = self.models.clone().unwrap_or_else(data::models_dir);
        let logs = self.work.join("logs");
        std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
        std::fs::create_dir_all(&models)
            .with_context(|| format!("creating {}", models.display()))?;
        let r = Runner {
            exe: std::env::current_exe().context("locating the l2m binary")?,
            logs,
        };
        let seed = self.seed.to_string();
        let train = self.work.join("train.mcap");
        let val = self.work.join("val.mcap");
        let seg = models.join("segmenter");
        let offline = models.join("offline");
        for (name, split, file, per_scene) in [
            (
                "collect-train",
                "train",
                &train,
                self.train_sequences_per_scene,
            ),
            ("collect-val", "val", &val, self.val_sequences_per_scene),
        ] {
            r.stage(
                name,
                file,
                &[
                    "collect".into(),
                    "--split".into(),
                    split.into(),
                    "--source".into(),
                    "random-pairs".into(),
                    "--sequences-per-scene".into(),
                    per_scene.to_string(),
                    "--preset".into(),
                    "small".into(),
                    "--seed".into(),
                    seed.clone(),
                    "--out".into(),
                    s(file),
                ],
            )?;
        }
        let common = |data: &Path, val: &Path, out: &Path| -> Vec<String> {
            vec![
                "--data".into(),
                s(data),
                "--val".into(),
                s(val),
                "--out".into(),
                s(out),
                "--preset".into(),
                "small".into(),
                "--seed".into(),
                seed.clone(),
                "--resume".into(),
            ]
        };
        let mut a = vec!["train-segmenter".to_string()];
        a.extend(common(&train, &val, &seg));
        r.stage("train-segmenter", &seg.join("segmenter.json"), &a)?;
        let mut a = vec!["train".to_string()];
        a.extend(common(&train, &val, &offline));
        a.extend([
            "--segmenter".into(),
            s(&seg),
            "--member".into(),
            "all".into(),
        ]);
        r.stage("train-offline", &offline.join("ensemble.json"), &a)?;
        if !self.offline_only {
            for &o in &self.objectives {
                let name = ensemble_name(o);
                let mut files = Vec::new();
                for (split, extra, max) in [
                    (
                        "train",
                        self.active_random_starts,
                        self.active_train_sequences,
                    ),
                    ("val", 0, self.active_val_sequences),
                ] {
                    let file = self.work.join(format!("active-{}-{split}.mcap", o.name()));
                    r.stage(
                        &format!("collect-active-{}-{split}", o.name()),
                        &file,
                        &[
                            "collect-active".into(),
                            "--objective".into(),
                            o.name().into(),
                            "--split".into(),
                            split.into(),
                            "--predictor".into(),
                            s(&offline),
                            "--segmenter".into(),
                            s(&seg),
                            "--random-starts-per-scene".into(),
                            extra.to_string(),
                            "--max-sequences".into(),
                            max.to_string(),
                            "--seed".into(),
                            seed.clone(),
                            "--out".into(),
                            s(&file),
                        ],
                    )?;
                    files.push(file);
                }
                let out = models.join(name);
                let mut a = vec!["finetune".to_string()];
                a.extend(common(&files[0], &files[1], &out));
                a.extend([
                    "--from".into(),
                    s(&offline),
                    "--segmenter".into(),
                    s(&seg),
                    "--member".into(),
                    "all".into(),
                ]);
                r.stage(&format!("finetune-{name}"), &out.join("ensemble.json"), &a)?;
            }
        }
        eprintln!(
            "[pipeline] finished in {:.1} min; models in {}",
            t0.elapsed().as_secs_f64() / 60.0,
            models.display()
        );
        Ok(())
    }
}
