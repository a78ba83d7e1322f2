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

/// Map snapshots of the demo's episode recording, every this many steps.
const DEMO_SNAPSHOT_INTERVAL: u32 = 10;

/// The main job on the embedded defaults: load (or reproduce from their
/// seeds) the default scene sets and validation episodes, summarise them,
/// render the start view of one episode per goal category, then run L2M
/// (the bundled ensemble, UpperBound goals, the learned map) on a sample of
/// validation episodes and print the navigation summary.
#[derive(clap::Args)]
pub struct Args {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Episodes to render (one per category, in category order).
    #[arg(long, default_value_t = 11)]
    samples: usize,
    /// Validation episodes L2M runs (evenly spaced; 0 skips the run).
    #[arg(long, default_value_t = 11)]
    episodes: usize,
    /// Worker threads of the L2M run (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Also write a rerun recording of the L2M run's first episode (camera,
    /// segmentation, egocentric and global maps, uncertainty, goal and path
    /// per step; open it with `rerun FILE`). Needs a build with rerun, which
    /// `cargo xtask demo --rrd FILE` makes.
    #[arg(long, value_name = "FILE")]
    rrd: Option<PathBuf>,
    /// Do not write the episode recording of the first episode (by default
    /// `<out>/recording/`, MCAP with map snapshots every 10 steps, which
    /// `replay` turns into a rerun recording or a figure strip).
    #[arg(long, alias = "no-rrd")]
    no_record: bool,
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
        if self.episodes > 0 {
            summary.push('\n');
            summary.push_str(&self.run_l2m()?);
        }
        let p = self.out.join("summary.md");
        l2m_core::fsio::write_atomic(&p, summary.as_bytes())?;
        println!("{summary}");
        eprintln!("demo done in {:.1} s", t0.elapsed().as_secs_f32());
        Ok(())
    }

    /// L2M-<ensemble>-UpperBound on `self.episodes` validation episodes with
    /// the bundled models (the Active ensemble when bundled, else Offline).
    fn run_l2m(&self) -> Result<String> {
        use crate::cmd::eval::{
            Ablations, EvalPlan, MapKind, ModelArgs, Policy, agent_config, load_source, load_tasks,
            method_name, resolve_scenes, resolve_threads, run_tasks_with, scene_data,
        };
        let t0 = Instant::now();
        let name = if data::bundled_ensemble_dir("active")
            .join("ensemble.json")
            .is_file()
        {
            "active"
        } else {
            "offline"
        };
        let models = ModelArgs {
            predictor: Some(data::bundled_ensemble_dir(name)),
            segmenter: None,
            label: None,
        }
        .resolve()?;
        load_source(&models)?;
        let threads = resolve_threads(self.threads);
        let (tasks, _) = load_tasks(None, Some(self.episodes))?;
        let scenes = scene_data(
            resolve_scenes(&tasks, None)?,
            &AgentConfig::default(),
            threads,
        );
        let method = method_name(
            Policy::UpperBound,
            MapKind::Learned,
            Some(&models.label),
            Ablations::default(),
        );
        eprintln!(
            "running {method} on {} validation episodes ({threads} threads) ...",
            tasks.len()
        );
        let plan = EvalPlan {
            agent: agent_config(Policy::UpperBound, MapKind::Learned),
            run: l2m_runner::RunConfig::default(),
            gt_path: false,
            threads,
            models: Some(models),
            noise: Default::default(),
        };
        let rrd = self.rrd.clone();
        let viz = crate::cmd::viz::VizArgs {
            rrd: rrd.clone(),
            connect: None,
            ground_truth: true,
        };
        let record_dir = (!self.no_record).then(|| self.out.join("recording"));
        let hooks = crate::cmd::viz::EpisodeHooks::new(
            viz.recorder("l2m-demo")?,
            true,
            record_dir,
            DEMO_SNAPSHOT_INTERVAL,
            method.clone(),
        )?
        .first_episodes(1);
        let results = run_tasks_with(&tasks, &scenes, &plan, &hooks, |done, total, r| {
            if let Ok(rec) = r {
                eprintln!(
                    "  [{done}/{total}] {} {}: {} in {} steps",
                    rec.id,
                    rec.category.name(),
                    if rec.success { "success" } else { "failure" },
                    rec.steps
                );
            }
        });
        let recorded = hooks.close()?;
        let records = results.into_iter().collect::<Result<Vec<_>, _>>()?;
        let jsonl = self.out.join("episodes.jsonl");
        l2m_runner::write_jsonl(&jsonl, &records)?;
        let mut md = l2m_runner::summary_markdown(&method, &l2m_runner::summarize(&records));
        md.push_str(&format!(
            "\n{} episodes in {:.1} s; records in {}\n",
            records.len(),
            t0.elapsed().as_secs_f64(),
            jsonl.display()
        ));
        if let (Some(mcap), Some(first)) = (recorded.first(), records.first()) {
            let strip = self.out.join("strips");
            let rrd = self.out.join("first_episode.rrd");
            md.push_str(&format!(
                "episode recording of {} (with ground truth): {}\n\
                 figure strip: `cargo xtask replay {} --png {}`\n\
                 rerun recording: `cargo xtask replay {} --rrd {}`, then `rerun {}`\n",
                first.id,
                mcap.display(),
                mcap.display(),
                strip.display(),
                mcap.display(),
                rrd.display(),
                rrd.display()
            ));
        }
        if let (Some(f), Some(first)) = (&rrd, records.first()) {
            md.push_str(&format!(
                "rerun recording of episode {} (with ground truth): `rerun {}`\n",
                first.id,
                f.display()
            ));
        }
        Ok(md)
    }
}
