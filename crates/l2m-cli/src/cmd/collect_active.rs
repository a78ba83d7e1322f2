//! `l2m collect-active`: active-training data (reference section 8.2).
//!
//! Each sequence starts from the start pose of a training episode (and,
//! with `--random-starts-per-scene`, from seeded random navigable poses),
//! runs the frozen offline ensemble for `T = 10` steps while the scalar
//! uncertainty `U` accumulates the blurred per-crop disagreement (variance,
//! entropy or BALD), drives toward the argmax of `U` over unexplored cells
//! with the grid planner (no stop test), and stores every step in the
//! offline dataset format (`l2m-collect`'s frame layout), so `finetune`
//! reads it like offline data. Sequences are numbered in plan order;
//! `--shard i/n` keeps every n-th, and merged shards equal the whole run.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use l2m_active::Objective;
use l2m_agent::{ActiveGoalConfig, GoalKind, MapAgentConfig, SensorMapAgent};
use l2m_collect::CollectConfig;
use l2m_collect::sequence::{SceneData, frame_sample};
use l2m_core::{Environment, FrameSource, GoalCategory, Pose2, Rng, wrap_angle};
use l2m_projection::occupancy_crop;
use l2m_record::{DatasetMeta, DatasetWriter, FrameSample, Shard};
use l2m_runner::Agent;
use l2m_viz::{EpisodeHeader, GroundTruth, Recorder, StepObserver};
use l2m_world::env::SimEnv;
use l2m_world::sets::Split;

use crate::cmd::eval::{ModelArgs, load_source};
use crate::cmd::viz::{VizArgs, gt_semantic_in_map};
use crate::data;

/// Collect active-training sequences with the offline ensemble. A run
/// that was killed, started again with the same arguments, goes on after
/// the last whole sequence it had written.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    noise: crate::noise_args::NoiseArgs,
    /// Disagreement objective: variance (the paper's), entropy or bald.
    #[arg(long, default_value = "variance")]
    objective: Objective,
    #[command(flatten)]
    models: ModelArgs,
    /// Which split's houses and episodes (train for fine-tuning data, val
    /// for its held-out validation).
    #[arg(long, value_parser = data::parse_split, default_value = "train")]
    split: Split,
    /// Episode file whose start poses begin sequences (default: the split's).
    #[arg(long)]
    episodes: Option<PathBuf>,
    /// Scene folder (default: datasets/scenes/<split>).
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// Additional sequences per scene from seeded random navigable poses.
    #[arg(long, default_value_t = 0)]
    random_starts_per_scene: usize,
    /// At most this many sequences in all, spread evenly over the plan
    /// (episode files are ordered by category, so a prefix would not be).
    #[arg(long)]
    max_sequences: Option<usize>,
    /// Steps per sequence (T).
    #[arg(long, default_value_t = 10)]
    steps: usize,
    /// Seed of the random starts and the agents.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Collect only shard i of n.
    #[arg(long, default_value = "0/1")]
    shard: Shard,
    /// Output file (default: out/active/<objective>-<split>.mcap).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Preset name recorded in the file.
    #[arg(long, default_value = "small")]
    preset: String,
    #[command(flatten)]
    viz: VizArgs,
}

/// One planned sequence: a scene and a start pose.
#[derive(Clone, Debug, PartialEq)]
struct Start {
    scene: usize,
    pose: Pose2,
    category: GoalCategory,
}

impl Args {
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        self.viz.check()?;
        if self.steps == 0 {
            bail!("--steps must be at least 1");
        }
        let models = {
            let mut m = self.models.clone();
            if m.predictor.is_none() {
                m.predictor = Some(data::bundled_ensemble_dir("offline"));
            }
            m.resolve()?
        };
        let scenes = data::load_scenes(self.split, self.scenes.as_deref())?;
        let episodes = data::load_episodes(self.split, self.episodes.as_deref())?;
        let cfg = CollectConfig {
            steps_per_sequence: self.steps,
            noise: self.noise.noise()?,
            ..CollectConfig::default()
        };
        cfg.validate()?;
        let index: std::collections::HashMap<&str, usize> = scenes
            .iter()
            .enumerate()
            .map(|(i, s)| (s.name.as_str(), i))
            .collect();
        let data: Vec<SceneData> = scenes
            .iter()
            .map(|s| SceneData::new(s.clone(), &cfg))
            .collect();
        // The plan: every episode start (file order), then the random starts
        // scene by scene; fixed before sharding.
        let mut plan = Vec::new();
        for e in &episodes.episodes {
            let task = episodes
                .task(e)
                .with_context(|| format!("episode {}", e.episode_id))?;
            let Some(&scene) = index.get(task.scene_id.as_str()) else {
                bail!(
                    "episode {} names scene `{}`, which is not in the {} scenes",
                    task.episode_id,
                    task.scene_id,
                    self.split.name()
                );
            };
            plan.push(Start {
                scene,
                pose: task.start,
                category: task.category,
            });
        }
        let turns = (std::f32::consts::TAU / cfg.agent.turn_angle)
            .round()
            .max(1.0) as usize;
        for (i, sd) in data.iter().enumerate() {
            let mut rng = Rng::derive(self.seed, 1_000_000 + i as u64);
            let (nav, cells) = sd.nav();
            if cells.is_empty() {
                continue;
            }
            for _ in 0..self.random_starts_per_scene {
                let p = nav.cell_center(cells[rng.below(cells.len())]);
                let yaw = wrap_angle(rng.below(turns) as f32 * cfg.agent.turn_angle);
                let category = GoalCategory::ALL[rng.below(GoalCategory::ALL.len())];
                plan.push(Start {
                    scene: i,
                    pose: Pose2::new(p.x, p.y, yaw),
                    category,
                });
            }
        }
        if let Some(m) = self.max_sequences {
            plan = spread(plan, m);
        }
        let mut mine: Vec<(u64, &Start)> = plan
            .iter()
            .enumerate()
            .map(|(k, s)| (k as u64, s))
            .filter(|(k, _)| self.shard.contains(*k))
            .collect();
        let out = self.out.clone().unwrap_or_else(|| {
            let base = format!("out/active/{}-{}", self.objective.name(), self.split.name());
            if self.shard == Shard::FULL {
                PathBuf::from(format!("{base}.mcap"))
            } else {
                PathBuf::from(format!(
                    "{base}.shard-{}-of-{}.mcap",
                    self.shard.index(),
                    self.shard.count()
                ))
            }
        });
        if let Some(dir) = out.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        l2m_core::fsio::check_output_file(&out)?;
        let meta = DatasetMeta {
            preset: self.preset.clone(),
            seed: self.seed,
            shard: self.shard,
            steps_per_sequence: self.steps as u32,
            params: serde_json::json!({
                "kind": "active",
                "objective": self.objective.name(),
                "split": self.split.name(),
                "ensemble": models.predictor.display().to_string(),
                "segmenter": models.segmenter.display().to_string(),
                "episodes": episodes.episodes.len(),
                "random_starts_per_scene": self.random_starts_per_scene,
                "planned_sequences": plan.len(),
                "collect": cfg.to_json(),
            }),
        };
        eprintln!(
            "[collect-active] objective {}, ensemble {} ; {} of {} planned sequences in shard {}",
            self.objective.name(),
            models.predictor.display(),
            mine.len(),
            plan.len(),
            self.shard
        );
        let viz = self.viz.recorder(&format!(
            "l2m-collect-active-{}",
            out.file_stem()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default()
        ))?;
        // The models first: a bad predictor or segmenter folder fails
        // before anything is written.
        let mut source = Some(load_source(&models)?);
        // A killed run of the same arguments goes on after its last whole
        // sequence (each depends only on its id, start and the seed).
        let (mut writer, resumed) = DatasetWriter::resume(&out, meta)?;
        if let Some(note) = &resumed.note {
            eprintln!("[collect-active] {note}");
        }
        if let Some(last) = resumed.last_id {
            eprintln!(
                "[collect-active] resuming: {} whole sequences taken over from {}",
                resumed.sequences,
                writer.temp_path().display()
            );
            mine.retain(|(id, _)| *id > last);
        }
        let agent_cfg = MapAgentConfig {
            goal: GoalKind::Active(ActiveGoalConfig {
                objective: self.objective,
                ..ActiveGoalConfig::default()
            }),
            stop: None,
            ..MapAgentConfig::default()
        };
        let camera = cfg.render_camera();
        let grid = cfg.crop_grid();
        let mut env: Option<(usize, SimEnv)> = None;
        let mut agent = SensorMapAgent::with_source(
            agent_cfg,
            camera,
            None,
            Box::new(source.take().expect("loaded above")),
        )?;
        let bar = crate::progress::Progress::new("collect-active", mine.len() as u64, "sequences");
        for (id, start) in &mine {
            let sd = &data[start.scene];
            if env.as_ref().is_none_or(|(s, _)| *s != start.scene) {
                let e = SimEnv::new(sd.scene.clone(), camera, cfg.agent)
                    .with_semantic(true)
                    .with_noise(cfg.noise);
                env = Some((start.scene, e));
            }
            let e = &mut env.as_mut().expect("set above").1;
            let frames =
                active_sequence(e, &mut agent, sd, &cfg, &grid, *id, start, self.seed, &viz)
                    .with_context(|| format!("active sequence {id} in {}", sd.scene.name))?;
            writer.write_sequence(&frames)?;
            bar.inc("");
        }
        bar.finish();
        let info = writer.finish()?;
        viz.flush()?;
        eprintln!(
            "[collect-active] wrote {} ({} sequences) in {:.1} s",
            out.display(),
            info.sequences,
            t0.elapsed().as_secs_f64()
        );
        Ok(())
    }
}

/// One active sequence: `cfg.steps_per_sequence` steps from `start`.
#[allow(clippy::too_many_arguments)]
fn active_sequence(
    env: &mut SimEnv,
    agent: &mut SensorMapAgent<'_>,
    sd: &SceneData,
    cfg: &CollectConfig,
    grid: &l2m_core::EgoGrid,
    id: u64,
    start: &Start,
    seed: u64,
    viz: &Recorder,
) -> Result<Vec<FrameSample>> {
    let camera = cfg.render_camera();
    let mut obs = env.reset(start.pose)?;
    agent.reset(&obs, start.category, Rng::derive(seed, id).next_u64());
    let mut observer = StepObserver::disabled();
    if viz.is_enabled() {
        let seq = format!("seq_{id}");
        let map = agent.map().context("the agent has no map after reset")?;
        let header = EpisodeHeader {
            episode_id: seq.clone(),
            scene: sd.scene.name.clone(),
            target: start.category.semantic().name().to_string(),
            target_index: start.category.semantic().index(),
            camera,
            start: obs.pose,
            map_size: map.size(),
            map_cell: map.config().cell,
            method: "collect-active".into(),
            gt_view_points: Vec::new(),
        };
        let gt = GroundTruth {
            semantic: viz.options().ground_truth.then(|| {
                gt_semantic_in_map(
                    &l2m_world::topdown::topdown_maps(&sd.scene, &Default::default()),
                    map.frame(),
                )
            }),
            view_points: Vec::new(),
        };
        observer = StepObserver::new(viz.episode(&seq), None, None);
        observer.begin(&header, &gt)?;
    }
    let mut frames = Vec::with_capacity(cfg.steps_per_sequence);
    for step in 0..cfg.steps_per_sequence {
        let action = agent.act(&obs);
        observer.after_act(&obs, action, agent);
        if let Some(e) = observer.take_error() {
            bail!("visualising step {step}: {e}");
        }
        let stats = agent.stats();
        if let Some(e) = stats.first_error {
            bail!("agent step {step}: {e}");
        }
        let snap = agent
            .step_frame()
            .context("the agent produced no step frame after a step")?;
        let accum = snap
            .ego
            .and_then(|o| o.occupancy_input.map(<[f32]>::to_vec))
            .context("the learned source got no occupancy input")?;
        let single = occupancy_crop(&obs.depth, &camera, &cfg.projection, grid)?;
        frames.push(frame_sample(
            env,
            &obs,
            sd,
            cfg,
            id,
            step as u32,
            single.data,
            accum,
        )?);
        if step + 1 == cfg.steps_per_sequence {
            break;
        }
        let outcome = env.step(action)?;
        agent.notify(&outcome);
        obs = env.observe()?;
    }
    Ok(frames)
}

/// At most `m` items of `plan`, spread evenly: item `floor(k n / m)` for
/// `k < m`, in order (all of them when `m >= n`).
fn spread<T>(plan: Vec<T>, m: usize) -> Vec<T> {
    let n = plan.len();
    if m >= n {
        return plan;
    }
    let mut keep = (0..m).map(|k| k * n / m).peekable();
    plan.into_iter()
        .enumerate()
        .filter_map(|(i, x)| {
            if keep.peek() == Some(&i) {
                keep.next();
                Some(x)
            } else {
                None
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::spread;

    #[test]
    fn spread_takes_evenly_spaced_items() {
        let v: Vec<usize> = (0..10).collect();
        assert_eq!(spread(v.clone(), 4), vec![0, 2, 5, 7]);
        assert_eq!(spread(v.clone(), 10), v);
        assert_eq!(spread(v.clone(), 99), v);
        assert_eq!(spread(v.clone(), 1), vec![0]);
        assert!(spread(v, 0).is_empty());
        // 1,100 episodes ordered by category, 100 each: 330 picks cover all 11.
        let cats: Vec<usize> = (0..1100).map(|i| i / 100).collect();
        let picked = spread(cats, 330);
        assert_eq!(picked.len(), 330);
        for c in 0..11 {
            assert_eq!(picked.iter().filter(|&&x| x == c).count(), 30);
        }
    }
}
