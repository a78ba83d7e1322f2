//! `l2m scenes`: write a default scene set as scene files.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use l2m_world::sets::{DEFAULT_WORLD, Split, World, generate_world_scene};

use crate::data;

/// Generate a default scene set (world v1: 56 train or 11 val houses; world
/// v2: 200 or 40) and write one JSON scene file per house. The sets are reproduced exactly from their
/// documented seeds.
#[derive(clap::Args)]
pub struct Args {
    /// Which set: train or val.
    #[arg(long, value_parser = data::parse_split)]
    split: Split,
    /// Output folder (default: datasets/scenes/<split>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write plain `.json` instead of `.json.gz`.
    #[arg(long)]
    plain: bool,
    /// Which world's generator: v1 or v2 (the default sets).
    #[arg(long, value_parser = data::parse_world, default_value_t = DEFAULT_WORLD)]
    world: World,
}

impl Args {
    pub fn run(self) -> Result<()> {
        let out = self
            .out
            .unwrap_or_else(|| data::default_scenes_dir(self.split));
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let n = self.world.count(self.split);
        let t0 = Instant::now();
        for i in 0..n {
            let scene = generate_world_scene(self.world, self.split, i);
            let ext = if self.plain { "json" } else { "json.gz" };
            let path = out.join(format!("{}.{ext}", scene.name));
            scene
                .save(&path)
                .with_context(|| format!("writing {}", path.display()))?;
            eprintln!(
                "[{}/{n}] {} ({} rooms, {} objects) -> {}",
                i + 1,
                scene.name,
                scene.rooms.len(),
                scene.instances.len(),
                path.display()
            );
        }
        eprintln!(
            "wrote {n} {} scenes in {:.1} s",
            self.split.name(),
            t0.elapsed().as_secs_f32()
        );
        Ok(())
    }
}
