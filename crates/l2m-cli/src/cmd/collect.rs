//! `l2m collect`: offline training data for the map predictor (reference
//! section 8.1) into one MCAP dataset file.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use l2m_collect::{CollectConfig, ImageMode, RunOptions, TrajectorySource, collect};
use l2m_record::Shard;
use l2m_world::sets::Split;

use crate::cmd::viz::VizArgs;
use crate::data;

/// Where the trajectories come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Source {
    /// Replay each episode's stored shortest path (the code's recipe, D8).
    Episodes,
    /// Shortest paths between random navigable pairs (the paper's recipe).
    RandomPairs,
}

/// How RGB and labels reach the segmenter size.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Images {
    /// One 256 render per frame: RGB area-averaged, labels nearest.
    Downsample,
    /// A second render of RGB and labels at the image size.
    Render,
}

/// Collect offline training sequences (T frames each) along shortest paths
/// in a split's houses and write them to one MCAP dataset
/// (`docs/formats.md`, "Dataset files"). Output is identical whatever `--threads`;
/// `--shard i/n` runs merged by `l2m-record::merge_shards` equal the
/// unsharded file. A run that was killed, started again with the same
/// arguments, goes on after the last whole sequence it had written, and
/// its file equals an uninterrupted run's.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    noise: crate::noise_args::NoiseArgs,
    /// Which split's houses: train (training data) or val (held-out
    /// validation data).
    #[arg(long, value_parser = data::parse_split, required_unless_present = "merge")]
    split: Option<Split>,
    /// Episode file to replay (default: datasets/episodes/<split>.json.gz,
    /// or the seeded default episodes).
    #[arg(long)]
    episodes: Option<PathBuf>,
    /// Scene folder (default: datasets/scenes/<split>, or the seeded set).
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// Output file (default: out/data/<split>.mcap, or
    /// out/data/<split>.shard-<i>-of-<n>.mcap with --shard).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Trajectory source.
    #[arg(long, value_enum, default_value = "episodes")]
    source: Source,
    /// At most N sequences per scene (reference default 2500).
    #[arg(long, default_value_t = 2500)]
    sequences_per_scene: usize,
    /// Windows drawn from each replayed episode (reference 1).
    #[arg(long, default_value_t = 1)]
    windows_per_episode: usize,
    /// Use only the first N scenes of the split.
    #[arg(long)]
    max_scenes: Option<usize>,
    /// Skip paths with more actions than this (STOP included). The
    /// reference's 50 at 30-degree turns, scaled for our 10-degree turns.
    #[arg(long, default_value_t = 150)]
    max_actions: usize,
    /// Frames stored per sequence (T).
    #[arg(long, default_value_t = 10)]
    steps: usize,
    /// Side of the stored RGB / depth / labels (the segmenter input).
    #[arg(long, default_value_t = 128)]
    image_size: usize,
    /// How RGB and labels are made at the image size.
    #[arg(long, value_enum, default_value = "downsample")]
    images: Images,
    /// Collection seed (sequence k draws from Rng::derive(seed, k)).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Collect only shard i of n (every n-th sequence id, from i).
    #[arg(long, default_value = "0/1")]
    shard: Shard,
    /// Worker threads (0: one per core); does not change the output.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Preset name recorded in the file.
    #[arg(long, default_value = "paper")]
    preset: String,
    /// Instead of collecting: merge these shard files (all `i/n` of one run,
    /// any order) into `--out`, giving the file of the unsharded run.
    #[arg(long, num_args = 1.., requires = "out")]
    merge: Vec<PathBuf>,
    /// Rerun output: the collected sequences are logged from the written
    /// file once collection is done (under `sequence/<id>/`).
    #[command(flatten)]
    viz: VizArgs,
}

fn fmt_duration(d: Duration) -> String {
    let s = d.as_secs();
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{:.1}s", d.as_secs_f64())
    }
}

impl Args {
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        self.viz.check()?;
        if !self.merge.is_empty() {
            let out = self.out.as_ref().expect("clap requires --out with --merge");
            let info = l2m_record::merge_shards(&self.merge, out).with_context(|| {
                format!("merging {} shards into {}", self.merge.len(), out.display())
            })?;
            eprintln!(
                "merged {} shard files into {}: {} sequences ({} frames)",
                self.merge.len(),
                out.display(),
                info.sequences,
                info.frames
            );
            return Ok(());
        }
        let split = self.split.expect("clap requires --split without --merge");
        let mut scenes = data::load_scenes(split, self.scenes.as_deref())?;
        if let Some(n) = self.max_scenes {
            if n == 0 {
                bail!("--max-scenes must be at least 1");
            }
            scenes.truncate(n);
        }
        let episodes = match self.source {
            Source::Episodes => Some(data::load_episodes(split, self.episodes.as_deref())?),
            Source::RandomPairs => None,
        };
        let cfg = CollectConfig {
            source: match self.source {
                Source::Episodes => TrajectorySource::Episodes,
                Source::RandomPairs => TrajectorySource::RandomPairs,
            },
            steps_per_sequence: self.steps,
            min_actions: self.steps + 1,
            max_actions: self.max_actions,
            sequences_per_scene: self.sequences_per_scene,
            windows_per_episode: self.windows_per_episode,
            image_size: self.image_size,
            image_mode: match self.images {
                Images::Downsample => ImageMode::Downsample,
                Images::Render => ImageMode::Render,
            },
            noise: self.noise.noise()?,
            ..CollectConfig::default()
        };
        let out = self.out.clone().unwrap_or_else(|| {
            let name = if self.shard.is_full() {
                format!("{}.mcap", split.name())
            } else {
                format!(
                    "{}.shard-{}-of-{}.mcap",
                    split.name(),
                    self.shard.index(),
                    self.shard.count()
                )
            };
            PathBuf::from("out/data").join(name)
        });
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        l2m_core::fsio::check_output_file(&out)?;
        let opts = RunOptions {
            seed: self.seed,
            shard: self.shard,
            threads: self.threads,
            preset: self.preset.clone(),
            extra: serde_json::json!({
                "split": split.name(),
                "max_scenes": self.max_scenes,
            }),
        };
        eprintln!(
            "collecting {} data from {} scenes ({} trajectories{}), shard {}, into {}",
            split.name(),
            scenes.len(),
            cfg.source.name(),
            episodes
                .as_ref()
                .map(|e| format!(", {} episodes", e.episodes.len()))
                .unwrap_or_default(),
            self.shard,
            out.display()
        );
        // Fail on a bad --rrd / --connect before the collection runs.
        let viz = self.viz.recorder(&format!(
            "l2m-collect-{}",
            out.file_stem()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default()
        ))?;
        let mut bar: Option<crate::progress::Progress> = None;
        let summary = collect(&scenes, episodes.as_ref(), &cfg, &opts, &out, &mut |p| {
            bar.get_or_insert_with(|| {
                crate::progress::Progress::new("collect", p.total as u64, "sequences")
            })
            .update(p.done as u64, "");
        })
        .with_context(|| format!("collecting into {}", out.display()))?;
        if let Some(b) = &bar {
            b.finish();
        }
        if let Some(note) = &summary.resumed.note {
            eprintln!("{note}");
        }
        if summary.resumed.sequences > 0 {
            eprintln!(
                "resumed an interrupted run: {} whole sequences taken over from {}",
                summary.resumed.sequences,
                l2m_record::temp_path(&out).display()
            );
        }
        let size = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
        let n = summary.info.sequences;
        let k = summary.skipped;
        eprintln!(
            "wrote {n} sequences ({} frames) to {} in {} ({:.2} seq/s); {:.1} MB, {:.2} MB per sequence",
            summary.info.frames,
            out.display(),
            fmt_duration(summary.elapsed),
            n as f64 / summary.elapsed.as_secs_f64().max(1e-9),
            size as f64 / 1e6,
            size as f64 / 1e6 / (n.max(1) as f64)
        );
        eprintln!(
            "plan: {} sequences in all shards; skipped episodes: {} too short, {} too long, {} without a path, {} of other scenes; {} over the per-scene cap; {} random pairs given up; {} blocked moves in replays; total {}",
            summary.planned,
            k.too_short,
            k.too_long,
            k.no_path,
            k.other_scene,
            k.capped,
            summary.given_up,
            summary.replay_collisions,
            fmt_duration(t0.elapsed())
        );
        if viz.is_enabled() {
            let frames = l2m_viz::dataset::log_dataset(&out, &viz, &cfg.render_camera())
                .with_context(|| format!("logging {} to rerun", out.display()))?;
            viz.flush()?;
            eprintln!("[viz] logged {frames} frames of {}", out.display());
        }
        Ok(())
    }
}
