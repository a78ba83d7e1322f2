//! `l2m demo`: the main job on the embedded defaults.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use l2m_core::{Environment, GoalCategory};
use l2m_world::agent::AgentConfig;
use l2m_world::env::SimEnv;
use l2m_world::sets::Split;

use crate::cmd::render::{write_observation, write_topdown};
use crate::data;

/// The main job on the embedded defaults: load (or reproduce from their
/// seeds) the default scene sets and validation episodes, summarise them,
/// and render the start view of one episode per goal category.
#[derive(clap::Args)]
pub struct Args {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Episodes to render (one per category, in category order).
    #[arg(long, default_value_t = 11)]
    samples: usize,
}

impl Args {
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating {}", self.out.display()))?;
        let mut summary = String::from(
            "| set | houses | rooms | objects | solids | classes present |\n|---|---|---|---|---|---|\n",
        );
        let mut val_scenes = Vec::new();
        for split in Split::ALL {
            let scenes = data::load_scenes(split, None)?;
            let rooms: usize = scenes.iter().map(|s| s.rooms.len()).sum();
            let objects: usize = scenes.iter().map(|s| s.instances.len()).sum();
            let solids: usize = scenes.iter().map(|s| s.solids.len()).sum();
            let classes: std::collections::BTreeSet<_> =
                scenes.iter().flat_map(|s| s.classes_present()).collect();
            summary.push_str(&format!(
                "| {} | {} | {rooms} | {objects} | {solids} | {} of 27 |\n",
                split.name(),
                scenes.len(),
                classes.len()
            ));
            if split == Split::Val {
                val_scenes = scenes;
            }
        }
        eprintln!("scene sets ready ({:.1} s)", t0.elapsed().as_secs_f32());
        let set = data::load_episodes(Split::Val, None)?;
        let mut per_cat: BTreeMap<String, (usize, usize, f32)> = BTreeMap::new();
        for e in &set.episodes {
            let entry = per_cat.entry(e.object_category.clone()).or_default();
            if e.info.difficulty == l2m_world::episodes::Difficulty::Hard {
                entry.1 += 1;
            } else {
                entry.0 += 1;
            }
            entry.2 += e.info.geodesic_distance;
        }
        summary.push_str("\n| category | easy | hard | mean geodesic (m) |\n|---|---|---|---|\n");
        for (cat, (easy, hard, sum)) in &per_cat {
            summary.push_str(&format!(
                "| {cat} | {easy} | {hard} | {:.2} |\n",
                sum / (easy + hard).max(1) as f32
            ));
        }
        eprintln!(
            "episodes ready: {} ({:.1} s)",
            set.episodes.len(),
            t0.elapsed().as_secs_f32()
        );

        let agent = AgentConfig::default();
        let camera = agent.camera();
        let mut rendered = 0;
        let t_render = Instant::now();
        for cat in GoalCategory::ALL.iter().take(self.samples) {
            let Some(ep) = set
                .episodes
                .iter()
                .find(|e| e.object_category == cat.name())
            else {
                continue;
            };
            let task = set.task(ep)?;
            let scene = val_scenes
                .iter()
                .find(|s| s.name == task.scene_id)
                .with_context(|| {
                    format!(
                        "episode {} names unknown scene {}",
                        task.episode_id, task.scene_id
                    )
                })?;
            let mut env = SimEnv::new(scene.clone(), camera, agent);
            let obs = env.reset(task.start)?;
            let dir = self.out.join(cat.name());
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            write_observation(&dir, "start", &obs)?;
            write_topdown(&dir.join("topdown.png"), scene, &task, &[task.start])?;
            rendered += 1;
            eprintln!(
                "[{rendered}/{}] {} in {} -> {}",
                self.samples.min(11),
                cat.name(),
                task.scene_id,
                dir.display()
            );
        }
        let secs = t_render.elapsed().as_secs_f32();
        summary.push_str(&format!(
            "\nrendered {rendered} episode starts (RGB, depth, semantics, top-down) in {secs:.1} s into {}\n",
            self.out.display()
        ));
        let p = self.out.join("summary.md");
        std::fs::write(&p, &summary).with_context(|| format!("writing {}", p.display()))?;
        println!("{summary}");
        eprintln!("demo done in {:.1} s", t0.elapsed().as_secs_f32());
        Ok(())
    }
}
