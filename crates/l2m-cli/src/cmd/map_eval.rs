//! `l2m map-eval`: map-quality evaluation of the projection baselines on
//! validation crops (reference section 9.4 and the appendix table of
//! section 10.5).
//!
//! Trajectories are the oracle's shortest paths from each episode's start
//! to its nearest goal view point (10-degree turns, 0.25 m steps). At every
//! frame four egocentric 64 x 64 predictions are scored against the
//! ground-truth crops cut from the scene's top-down maps in the same frame:
//!
//! * Depth Proj.: the single-frame occupancy projection (section 3.6);
//! * Multi-view Depth Proj.: the Bayes-accumulated occupancy re-cut into the
//!   current ego frame (the predictor's input `p_t`);
//! * Sem. Sensor Proj.: the single-frame semantic-sensor histogram (3.7);
//! * Multi-view Sem. Sensor Proj.: the Bayes-accumulated semantic map re-cut
//!   into the current ego frame.
//!
//! Predictions are per-cell argmaxes (first maximum, so a cell without
//! evidence is void), and every cell of every crop is counted, void
//! included.

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result};
use l2m_agent::{SemanticInput, SemanticSource, SensorProjection};
use l2m_core::classes::{NUM_OCCUPANCY, NUM_SEMANTIC};
use l2m_core::{Action, EgoGrid, Environment};
use l2m_map::{GlobalMap, Layer};
use l2m_projection::{GtCropOptions, ProjectionParams, gt_crop, occupancy_crop};
use l2m_runner::{ConfusionMatrix, MapScores, argmax_labels};
use l2m_world::agent::AgentConfig;
use l2m_world::env::SimEnv;
use l2m_world::episodes::EpisodeTask;
use l2m_world::nav::{FollowerParams, SUCCESS_DISTANCE, SceneOracle};
use l2m_world::topdown::{TopDownConfig, TopDownMaps, topdown_maps};
use serde::Serialize;

use crate::cmd::eval::{SceneData, load_tasks, resolve_scenes, resolve_threads, scene_data};

/// Evaluate the projection baselines' map quality and write
/// `map_metrics.json` and `summary.md`.
#[derive(clap::Args)]
pub struct Args {
    /// Output folder.
    #[arg(long, default_value = "out/map-eval")]
    out: PathBuf,
    /// Use only N episodes, evenly spaced over the file.
    #[arg(long)]
    limit: Option<usize>,
    /// Episode file (default: the default validation episodes).
    #[arg(long)]
    episodes: Option<PathBuf>,
    /// Folder with the scene files the episodes name.
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// Most frames scored per trajectory.
    #[arg(long, default_value_t = 500)]
    max_frames: usize,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

/// The four projection baselines, in table order.
pub const METHODS: [(&str, Kind); 4] = [
    ("Depth Proj.", Kind::Occupancy),
    ("Multi-view Depth Proj.", Kind::Occupancy),
    ("Sem. Sensor Proj.", Kind::Semantic),
    ("Multi-view Sem. Sensor Proj.", Kind::Semantic),
];

/// What a method predicts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// 3 occupancy classes.
    Occupancy,
    /// 27 semantic classes (scored over the 9 metric classes).
    Semantic,
}

/// The confusion matrices of the four methods, in [`METHODS`] order.
#[derive(Clone, Debug, PartialEq)]
pub struct Matrices {
    /// One matrix per method.
    pub m: [ConfusionMatrix; 4],
    /// Frames scored.
    pub frames: usize,
}

impl Default for Matrices {
    fn default() -> Self {
        Self {
            m: METHODS.map(|(_, k)| match k {
                Kind::Occupancy => ConfusionMatrix::occupancy(),
                Kind::Semantic => ConfusionMatrix::semantic(),
            }),
            frames: 0,
        }
    }
}

impl Matrices {
    fn merge(&mut self, other: &Matrices) -> Result<()> {
        for (a, b) in self.m.iter_mut().zip(&other.m) {
            a.merge(b)?;
        }
        self.frames += other.frames;
        Ok(())
    }
}

/// One method's entry of `map_metrics.json`.
#[derive(Serialize)]
struct MethodMetrics<'a> {
    name: &'a str,
    kind: Kind,
    /// Mean per-class accuracy (recall) over the scored classes.
    mean_accuracy: f64,
    mean_iou: f64,
    mean_f1: f64,
    /// Overall pixel accuracy `trace / sum` (the occupancy "Acc", Q17).
    pixel_accuracy: f64,
    per_class: &'a [l2m_runner::ClassScores],
    /// The full confusion matrix, row-major `[truth][pred]`.
    confusion: &'a [u64],
    classes: usize,
}

fn scores(m: &ConfusionMatrix, kind: Kind) -> MapScores {
    match kind {
        Kind::Occupancy => m.occupancy_scores(),
        Kind::Semantic => m.semantic_scores(),
    }
}

/// Scores one episode's shortest-path trajectory.
pub fn score_episode(
    task: &EpisodeTask,
    sd: &SceneData,
    td: &TopDownMaps,
    max_frames: usize,
) -> Result<Matrices> {
    let body = AgentConfig::default();
    let camera = body.camera();
    let grid = EgoGrid::default();
    let params = ProjectionParams::default();
    let oracle = SceneOracle::new(sd.nav.clone(), task.view_points.clone(), &body);
    let follower = FollowerParams::from_agent(&body, SUCCESS_DISTANCE);
    let mut env = SimEnv::new(sd.scene.clone(), camera, body).with_semantic(true);
    env.set_render_threads(1);
    let mut obs = env
        .reset(task.start)
        .with_context(|| format!("episode {}", task.episode_id))?;
    let mut map = GlobalMap::with_defaults(obs.pose);
    let mut sensor = SensorProjection::default();
    let mut out = Matrices::default();
    for step in 0..max_frames {
        let pose = obs.pose;
        let occ = occupancy_crop(&obs.depth, &camera, &params, &grid).with_context(|| {
            format!("episode {} frame {step}: depth projection", task.episode_id)
        })?;
        map.register_occupancy(&pose, &occ.data, &grid)?;
        let frame = sensor
            .frame(&SemanticInput {
                obs: &obs,
                camera: &camera,
                occupancy_input: None,
                step,
            })
            .with_context(|| format!("episode {} frame {step}", task.episode_id))?;
        map.register_semantic(&pose, &frame.mean, &frame.grid)?;

        let opts = GtCropOptions::default();
        let gt_occ = gt_crop(&td.occupancy, &td.spec, &pose, &grid, 0u8, opts)?;
        let gt_sem = gt_crop(&td.semantic, &td.spec, &pose, &grid, 0u8, opts)?;
        let preds = [
            argmax_labels(&occ.data, NUM_OCCUPANCY)?,
            argmax_labels(&map.occupancy_input(&pose), NUM_OCCUPANCY)?,
            argmax_labels(&frame.mean, NUM_SEMANTIC)?,
            argmax_labels(&map.ego_crop(Layer::Semantic, &pose, &grid), NUM_SEMANTIC)?,
        ];
        for ((m, (_, kind)), pred) in out.m.iter_mut().zip(METHODS).zip(&preds) {
            let truth = match kind {
                Kind::Occupancy => &gt_occ.data,
                Kind::Semantic => &gt_sem.data,
            };
            m.accumulate(truth, pred)?;
        }
        out.frames += 1;

        match oracle
            .nav()
            .next_action_in_field(oracle.goal_field(), &pose, &follower)
        {
            None | Some(Action::Stop) => break,
            Some(a) => {
                env.step(a)?;
                obs = env.observe()?;
            }
        }
    }
    Ok(out)
}

/// The appendix tables (Acc / IoU / F1 means) for the four methods.
pub fn summary_markdown(all: &Matrices, episodes: usize) -> String {
    let mut s = format!(
        "## Map quality of the projection baselines: {episodes} episodes, {} frames (64 x 64 crops)\n\n",
        all.frames
    );
    for (title, kind) in [
        ("Occupancy (3 classes)", Kind::Occupancy),
        ("Semantics (9 classes)", Kind::Semantic),
    ] {
        s.push_str(&format!(
            "| {title} | Acc (%) | IoU (%) | F1 (%) |\n|---|---|---|---|\n"
        ));
        for ((name, k), m) in METHODS.iter().zip(&all.m) {
            if *k != kind {
                continue;
            }
            let sc = scores(m, kind);
            // Occupancy "Acc" is the overall pixel accuracy, semantic "Acc"
            // the mean per-class recall (quirk Q17).
            let acc = match kind {
                Kind::Occupancy => sc.pixel_accuracy,
                Kind::Semantic => sc.mean_accuracy,
            };
            s.push_str(&format!(
                "| {name} | {:.1} | {:.1} | {:.1} |\n",
                100.0 * acc,
                100.0 * sc.mean_iou,
                100.0 * sc.mean_f1
            ));
        }
        s.push('\n');
    }
    s.push_str("Per-class IoU (%):\n\n");
    for ((name, kind), m) in METHODS.iter().zip(&all.m) {
        let sc = scores(m, *kind);
        let cells: Vec<String> = sc
            .per_class
            .iter()
            .map(|c| format!("{} {:.1}", c.name, 100.0 * c.iou))
            .collect();
        s.push_str(&format!("* {name}: {}\n", cells.join(", ")));
    }
    s
}

impl Args {
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        let threads = resolve_threads(self.threads);
        let (tasks, _) = load_tasks(self.episodes.as_deref(), self.limit)?;
        let body = AgentConfig::default();
        let scenes = scene_data(
            resolve_scenes(&tasks, self.scenes.as_deref())?,
            &body,
            threads,
        );
        let tds: std::collections::BTreeMap<&String, TopDownMaps> = scenes
            .iter()
            .map(|(id, sd)| (id, topdown_maps(&sd.scene, &TopDownConfig::default())))
            .collect();
        eprintln!(
            "[map-eval] {} episodes over {} scenes ready in {:.1} s",
            tasks.len(),
            scenes.len(),
            t0.elapsed().as_secs_f32()
        );

        let next = AtomicUsize::new(0);
        let done = AtomicUsize::new(0);
        let slots: Mutex<Vec<Option<Result<Matrices>>>> =
            Mutex::new((0..tasks.len()).map(|_| None).collect());
        let t_run = Instant::now();
        std::thread::scope(|s| {
            for _ in 0..threads.clamp(1, tasks.len()) {
                s.spawn(|| {
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= tasks.len() {
                            break;
                        }
                        let t = &tasks[i];
                        let r = match (scenes.get(&t.scene_id), tds.get(&t.scene_id)) {
                            (Some(sd), Some(td)) => score_episode(t, sd, td, self.max_frames),
                            _ => Err(anyhow::anyhow!("scene {} not loaded", t.scene_id)),
                        };
                        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                        let rate = n as f64 / t_run.elapsed().as_secs_f64().max(1e-9);
                        eprintln!(
                            "[map-eval] {n}/{} episodes, {rate:.2} episodes/s, ETA {:.0} s",
                            tasks.len(),
                            (tasks.len() - n) as f64 / rate.max(1e-9)
                        );
                        slots.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
                    }
                });
            }
        });
        let mut all = Matrices::default();
        for (t, r) in tasks
            .iter()
            .zip(slots.into_inner().unwrap_or_else(|e| e.into_inner()))
        {
            let m = r
                .expect("every slot filled")
                .with_context(|| format!("episode {}", t.episode_id))?;
            all.merge(&m)?;
        }

        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating {}", self.out.display()))?;
        let methods: Vec<(MapScores, &ConfusionMatrix, &str, Kind)> = METHODS
            .iter()
            .zip(&all.m)
            .map(|((name, kind), m)| (scores(m, *kind), m, *name, *kind))
            .collect();
        let json: Vec<MethodMetrics> = methods
            .iter()
            .map(|(sc, m, name, kind)| MethodMetrics {
                name,
                kind: *kind,
                mean_accuracy: sc.mean_accuracy,
                mean_iou: sc.mean_iou,
                mean_f1: sc.mean_f1,
                pixel_accuracy: sc.pixel_accuracy,
                per_class: &sc.per_class,
                confusion: &m.counts,
                classes: m.classes,
            })
            .collect();
        let doc = serde_json::json!({
            "episodes": tasks.len(),
            "frames": all.frames,
            "crop": 64,
            "trajectories": "oracle shortest paths from each episode start to its nearest goal view point",
            "methods": json,
        });
        let json_path = self.out.join("map_metrics.json");
        std::fs::write(&json_path, serde_json::to_string_pretty(&doc)?)
            .with_context(|| format!("writing {}", json_path.display()))?;
        let mut md = summary_markdown(&all, tasks.len());
        md.push_str(&format!(
            "\nRun: `{}` in {:.1} s.\n",
            std::env::args().collect::<Vec<_>>().join(" "),
            t_run.elapsed().as_secs_f64()
        ));
        let md_path = self.out.join("summary.md");
        std::fs::write(&md_path, &md).with_context(|| format!("writing {}", md_path.display()))?;
        println!("{md}");
        eprintln!(
            "[map-eval] wrote {} and {}",
            json_path.display(),
            md_path.display()
        );
        Ok(())
    }
}
