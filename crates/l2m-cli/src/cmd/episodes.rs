//! `l2m episodes`: generate ObjectNav episodes for a split.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use l2m_world::sets::{DEFAULT_WORLD, Split, World};

use crate::data;

/// Generate ObjectNav episodes (habitat's gzip JSON layout) over a split's
/// scenes. Default: 11 goal categories x 20 episodes, easy and hard.
#[derive(clap::Args)]
pub struct Args {
    /// Which split: train or val.
    #[arg(long, value_parser = data::parse_split)]
    split: Split,
    /// Output file (default: datasets/episodes/<split>.json.gz).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Scene folder (default: datasets/scenes/<split>, or the seeded set).
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// The paper-sized set: 2,480 episodes, 1,685 easy and 795 hard.
    #[arg(long)]
    paper_size: bool,
    /// Seed.
    #[arg(long, default_value_t = data::EPISODE_SEED)]
    seed: u64,
    /// Which world's scene set (v2: 1,100 validation episodes by default).
    #[arg(long, value_parser = data::parse_world, default_value_t = DEFAULT_WORLD)]
    world: World,
}

impl Args {
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        let scenes = data::load_world_scenes(self.world, self.split, self.scenes.as_deref())?;
        eprintln!(
            "loaded {} {} scenes; generating episodes ...",
            scenes.len(),
            self.split.name()
        );
        let cfg = if self.paper_size {
            l2m_world::EpisodeConfig::paper()
        } else {
            l2m_world::EpisodeConfig::for_world(self.world)
        };
        let set = l2m_world::generate_episodes(&scenes, self.split, &cfg, self.seed)?;
        let out = self
            .out
            .unwrap_or_else(|| data::default_episodes_path(self.split));
        if let Some(dir) = out.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        set.save(&out)
            .with_context(|| format!("writing {}", out.display()))?;
        let (easy, hard) = set.difficulty_counts();
        eprintln!(
            "wrote {} episodes ({easy} easy, {hard} hard) to {} in {:.1} s",
            set.episodes.len(),
            out.display(),
            t0.elapsed().as_secs_f32()
        );
        Ok(())
    }
}
