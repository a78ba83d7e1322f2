//! `l2m map-eval`: map-quality evaluation of the projection baselines and
//! the learned L2M map predictors on validation crops (reference sections
//! 4.4, 5.6, 9.4 and the appendix table of section 10.5).
//!
//! Trajectories are the oracle's shortest paths from each episode's start
//! to its nearest goal view point (10-degree turns, 0.25 m steps). At every
//! frame each row's egocentric 64 x 64 prediction is scored against the
//! ground-truth crops cut from the scene's top-down maps in the same frame.
//!
//! Occupancy rows (3 classes):
//!
//! * Depth Proj.: the single-frame occupancy projection (section 3.6);
//! * Multi-view Depth Proj.: the Bayes-accumulated occupancy re-cut into the
//!   current ego frame, i.e. the predictor's input `p_t` (section 5.6 step 3,
//!   the same crop the offline collection stores as `occ_accum`);
//! * L2M-Offline (or the `--label` / `NAME=` of each predictor): the argmax
//!   of the ensemble-mean occupancy softmax for that frame.
//!
//! Semantic rows (27 classes, scored over the 9 metric classes):
//!
//! * Image Segm. Proj.: the learned segmenter's argmax labels (RGB
//!   area-downsampled to 128 x 128, as the collection stores it) ground
//!   projected with the same histogram as Sem. Sensor Proj. (section 3.7),
//!   single frame. This crop is also the predictor's segmentation input
//!   `s_t`, computed exactly as `l2m_ensemble::project_dataset` computes it
//!   for training (depth resized to the label size by nearest neighbour, the
//!   camera at that size, the default projection parameters);
//! * Sem. Sensor Proj.: the single-frame semantic-sensor histogram;
//! * Multi-view Sem. Sensor Proj.: the Bayes-accumulated semantic-sensor map
//!   re-cut into the current ego frame;
//! * L2M-Offline: the argmax of the ensemble-mean semantic softmax of the
//!   current frame's crop alone (the paper's protocol, section 9.4: each
//!   frame is an independent prediction);
//! * L2M-Offline (multi-view): the ensemble means of every frame so far are
//!   Bayes-registered into a global semantic map along the trajectory
//!   (`GlobalMap::register_semantic`, as the navigating agent does, section
//!   5.3) and that map is re-cut into the current ego frame. This is the map
//!   the agent plans on; it is not a row of the paper's table.
//!
//! Predictions are per-cell argmaxes (first maximum, so a cell without
//! evidence is void), and every cell of every crop is counted, void
//! included. The learned rows go through the [`Segmenter`] and
//! [`MapPredictor`] traits, so any predictor (a trained ensemble, a test
//! double) can be scored.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use l2m_agent::{SemanticFrame, SemanticInput, SemanticSource, SensorProjection};
use l2m_core::classes::{NUM_OCCUPANCY, NUM_SEMANTIC};
use l2m_core::{Action, CameraIntrinsics, EgoGrid, Environment, Observation};
use l2m_ensemble::models::ENSEMBLE_MANIFEST;
use l2m_ensemble::{
    Ensemble, ImageSegmenter, MapPredictor, PredictStats, SegmProjection, Segmenter,
};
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

/// Evaluate the map quality of the projection baselines and the L2M map
/// predictors; write `map_metrics.json` and `summary.md`.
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
    /// Worker threads (0: one per core). Each worker loads its own copy of
    /// the models.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// A trained ensemble directory (`ensemble.json`), as `DIR` or
    /// `NAME=DIR`; repeat `NAME=DIR` to score several ensembles in one run.
    /// A NAME becomes the row `L2M-NAME` (kept as is when it already starts
    /// with `L2M`). Default: the bundled `datasets/models/small/offline`.
    #[arg(long = "predictor", value_name = "[NAME=]DIR")]
    predictors: Vec<String>,
    /// Row name of a single predictor given as a plain DIR (or of the
    /// default one), e.g. `L2M-Active`.
    #[arg(long)]
    label: Option<String>,
    /// The image segmenter directory (`segmenter.json`). Default: the one
    /// the first ensemble's manifest names (key `segmenter`, relative to the
    /// ensemble directory), else the `segmenter` folder beside it.
    #[arg(long)]
    segmenter: Option<PathBuf>,
    /// Score only the four projection baselines (no models loaded).
    #[arg(long)]
    baselines_only: bool,
    /// cpu, gpu or auto (the backend of the learned models).
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// What a row predicts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// 3 occupancy classes.
    Occupancy,
    /// 27 semantic classes (scored over the 9 metric classes).
    Semantic,
}

/// Where a row's prediction comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// Single-frame depth projection.
    DepthProj,
    /// Accumulated occupancy re-cut into the ego frame (`p_t`).
    MultiViewDepthProj,
    /// Ensemble-mean occupancy of predictor `i`.
    L2mOccupancy(usize),
    /// Segmenter labels ground-projected (single frame).
    ImageSegmProj,
    /// Semantic-sensor labels ground-projected (single frame).
    SemSensorProj,
    /// Accumulated semantic-sensor map re-cut into the ego frame.
    MultiViewSemSensorProj,
    /// Ensemble-mean semantics of predictor `i` (single frame).
    L2mSemantic(usize),
    /// Ensemble means of predictor `i` Bayes-accumulated along the
    /// trajectory, re-cut into the ego frame.
    L2mSemanticMultiView(usize),
}

/// One row of the tables.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Row {
    /// The row's name in the tables.
    pub name: String,
    /// Occupancy or semantics.
    pub kind: Kind,
    /// Where its prediction comes from.
    #[serde(skip)]
    pub source: Source,
}

/// Name of the segmenter-projection row.
pub const IMAGE_SEGM_PROJ: &str = "Image Segm. Proj.";
/// Row name of the default (bundled, offline-trained) ensemble.
pub const DEFAULT_LABEL: &str = "L2M-Offline";
/// Suffix of a predictor's accumulated semantic row.
pub const MULTI_VIEW_SUFFIX: &str = " (multi-view)";
/// The bundled ensemble, relative to the `datasets/` folder.
pub const DEFAULT_PREDICTOR: &str = "models/small/offline";

/// The rows of a run in the order of the paper's appendix table: occupancy
/// (Depth Proj., Multi-view Depth Proj., one row per predictor), then
/// semantics (Image Segm. Proj. when a segmenter is used, Sem. Sensor
/// Proj., Multi-view Sem. Sensor Proj., then per predictor its single-frame
/// row and its multi-view row).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Layout {
    /// The rows.
    pub rows: Vec<Row>,
    /// Whether a segmenter is used.
    pub segmenter: bool,
    /// Number of predictors.
    pub predictors: usize,
}

impl Layout {
    /// The rows for `labels` (one per predictor); a predictor requires the
    /// segmenter (its input is the projected segmentation).
    pub fn new(segmenter: bool, labels: &[String]) -> Result<Self> {
        if !labels.is_empty() && !segmenter {
            bail!("a map predictor needs the image segmenter for its segmentation input");
        }
        let row = |name: &str, kind, source| Row {
            name: name.to_string(),
            kind,
            source,
        };
        let mut rows = vec![
            row("Depth Proj.", Kind::Occupancy, Source::DepthProj),
            row(
                "Multi-view Depth Proj.",
                Kind::Occupancy,
                Source::MultiViewDepthProj,
            ),
        ];
        for (i, l) in labels.iter().enumerate() {
            rows.push(row(l, Kind::Occupancy, Source::L2mOccupancy(i)));
        }
        if segmenter {
            rows.push(row(IMAGE_SEGM_PROJ, Kind::Semantic, Source::ImageSegmProj));
        }
        rows.push(row(
            "Sem. Sensor Proj.",
            Kind::Semantic,
            Source::SemSensorProj,
        ));
        rows.push(row(
            "Multi-view Sem. Sensor Proj.",
            Kind::Semantic,
            Source::MultiViewSemSensorProj,
        ));
        for (i, l) in labels.iter().enumerate() {
            rows.push(row(l, Kind::Semantic, Source::L2mSemantic(i)));
            rows.push(row(
                &format!("{l}{MULTI_VIEW_SUFFIX}"),
                Kind::Semantic,
                Source::L2mSemanticMultiView(i),
            ));
        }
        Ok(Self {
            rows,
            segmenter,
            predictors: labels.len(),
        })
    }

    /// Empty matrices, one per row.
    pub fn matrices(&self) -> Matrices {
        Matrices {
            m: self
                .rows
                .iter()
                .map(|r| match r.kind {
                    Kind::Occupancy => ConfusionMatrix::occupancy(),
                    Kind::Semantic => ConfusionMatrix::semantic(),
                })
                .collect(),
            frames: 0,
        }
    }
}

/// The confusion matrices of a run's rows, in [`Layout`] order.
#[derive(Clone, Debug, PartialEq)]
pub struct Matrices {
    /// One matrix per row.
    pub m: Vec<ConfusionMatrix>,
    /// Frames scored.
    pub frames: usize,
}

impl Matrices {
    /// Adds another run's counts (same layout).
    pub fn merge(&mut self, other: &Matrices) -> Result<()> {
        if self.m.len() != other.m.len() {
            bail!(
                "cannot merge map metrics of {} rows with {} rows",
                self.m.len(),
                other.m.len()
            );
        }
        for (a, b) in self.m.iter_mut().zip(&other.m) {
            a.merge(b)?;
        }
        self.frames += other.frames;
        Ok(())
    }
}

/// The learned models one worker runs.
#[derive(Default)]
pub struct Models {
    /// The image segmenter (needed by the predictors and the Image Segm.
    /// Proj. row).
    pub segmenter: Option<Box<dyn Segmenter + Send>>,
    /// The map predictors, in label order.
    pub predictors: Vec<Box<dyn MapPredictor + Send>>,
}

/// One frame along a trajectory, with the projection baselines' inputs and
/// the ground truth (all crops `C x G x G` channel-major, G = 64).
pub struct Frame<'a> {
    /// Frame index (0 at the episode start).
    pub step: usize,
    /// The observation (256 x 256 RGB, depth, semantic labels, pose).
    pub obs: &'a Observation,
    /// The camera of the observation.
    pub camera: &'a CameraIntrinsics,
    /// The crop geometry.
    pub grid: &'a EgoGrid,
    /// Single-frame occupancy projection, `3 x G x G`.
    pub occ_single: &'a [f32],
    /// Accumulated occupancy re-cut into the ego frame, `p_t`, `3 x G x G`.
    pub occ_input: &'a [f32],
    /// Single-frame semantic-sensor histogram, `27 x G x G`.
    pub sensor_single: &'a [f32],
    /// Accumulated semantic-sensor map re-cut into the ego frame.
    pub sensor_multi: &'a [f32],
    /// Ground-truth occupancy labels, `G x G`.
    pub gt_occ: &'a [u8],
    /// Ground-truth semantic labels, `G x G`.
    pub gt_sem: &'a [u8],
}

/// Follows an episode's shortest path to its nearest goal view point for
/// at most `max_frames` frames, maintaining the accumulated occupancy and
/// semantic-sensor maps, and calls `visit` on every frame. Returns the
/// number of frames visited.
pub fn walk_trajectory(
    task: &EpisodeTask,
    sd: &SceneData,
    td: &TopDownMaps,
    max_frames: usize,
    mut visit: impl FnMut(&Frame<'_>) -> Result<()>,
) -> Result<usize> {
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
    let mut frames = 0;
    for step in 0..max_frames {
        let pose = obs.pose;
        let occ = occupancy_crop(&obs.depth, &camera, &params, &grid).with_context(|| {
            format!("episode {} frame {step}: depth projection", task.episode_id)
        })?;
        map.register_occupancy(&pose, &occ.data, &grid)?;
        let frame: SemanticFrame = sensor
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
        let occ_input = map.occupancy_input(&pose);
        let sensor_multi = map.ego_crop(Layer::Semantic, &pose, &grid);
        visit(&Frame {
            step,
            obs: &obs,
            camera: &camera,
            grid: &grid,
            occ_single: &occ.data,
            occ_input: &occ_input,
            sensor_single: &frame.mean,
            sensor_multi: &sensor_multi,
            gt_occ: &gt_occ.data,
            gt_sem: &gt_sem.data,
        })
        .with_context(|| format!("episode {} frame {step}", task.episode_id))?;
        frames += 1;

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
    Ok(frames)
}

/// The projected segmentation `s_t` of one observation (`27 x G x G`):
/// [`l2m_ensemble::projected_segmentation`], the recipe that training and
/// the agent use, into `grid`.
pub fn projected_segmentation(
    segmenter: &mut dyn Segmenter,
    obs: &Observation,
    camera: &CameraIntrinsics,
    grid: &EgoGrid,
) -> Result<Vec<f32>> {
    let how = SegmProjection {
        grid: *grid,
        ..SegmProjection::default()
    };
    Ok(
        l2m_ensemble::projected_segmentation(segmenter, &obs.rgb, &obs.depth, camera, &how)
            .context("projecting the segmenter labels")?
            .crop,
    )
}

/// Scores one episode's shortest-path trajectory for every row of
/// `layout`, running `models` (which must match the layout).
pub fn score_episode(
    task: &EpisodeTask,
    sd: &SceneData,
    td: &TopDownMaps,
    max_frames: usize,
    layout: &Layout,
    models: &mut Models,
) -> Result<Matrices> {
    if layout.segmenter != models.segmenter.is_some()
        || layout.predictors != models.predictors.len()
    {
        bail!(
            "the table layout has {} predictors and {} segmenter, the models {} and {}",
            layout.predictors,
            if layout.segmenter { "a" } else { "no" },
            models.predictors.len(),
            if models.segmenter.is_some() {
                "a"
            } else {
                "no"
            }
        );
    }
    let mut out = layout.matrices();
    let mut sem_maps: Vec<GlobalMap> = Vec::new();
    walk_trajectory(task, sd, td, max_frames, |f| {
        let pose = f.obs.pose;
        if f.step == 0 {
            sem_maps = (0..models.predictors.len())
                .map(|_| GlobalMap::with_defaults(pose))
                .collect();
        }
        let segm = match models.segmenter.as_mut() {
            Some(s) => Some(projected_segmentation(s.as_mut(), f.obs, f.camera, f.grid)?),
            None => None,
        };
        let mut l2m_occ = Vec::with_capacity(models.predictors.len());
        let mut l2m_sem = Vec::with_capacity(models.predictors.len());
        let mut l2m_multi = Vec::with_capacity(models.predictors.len());
        for (i, p) in models.predictors.iter_mut().enumerate() {
            let segm = segm
                .as_deref()
                .expect("checked: predictors come with a segmenter");
            let pred = p
                .predict(f.occ_input, segm, f.grid.size)
                .with_context(|| format!("map predictor {i}"))?;
            l2m_occ.push(argmax_labels(&pred.occupancy.mean, NUM_OCCUPANCY)?);
            l2m_sem.push(argmax_labels(&pred.semantic.mean, NUM_SEMANTIC)?);
            sem_maps[i].register_semantic(&pose, &pred.semantic.mean, f.grid)?;
            l2m_multi.push(argmax_labels(
                &sem_maps[i].ego_crop(Layer::Semantic, &pose, f.grid),
                NUM_SEMANTIC,
            )?);
        }
        for (row, m) in layout.rows.iter().zip(out.m.iter_mut()) {
            let owned;
            let pred: &[u8] = match row.source {
                Source::DepthProj => {
                    owned = argmax_labels(f.occ_single, NUM_OCCUPANCY)?;
                    &owned
                }
                Source::MultiViewDepthProj => {
                    owned = argmax_labels(f.occ_input, NUM_OCCUPANCY)?;
                    &owned
                }
                Source::L2mOccupancy(i) => &l2m_occ[i],
                Source::ImageSegmProj => {
                    owned = argmax_labels(
                        segm.as_deref().expect("the layout has a segmenter"),
                        NUM_SEMANTIC,
                    )?;
                    &owned
                }
                Source::SemSensorProj => {
                    owned = argmax_labels(f.sensor_single, NUM_SEMANTIC)?;
                    &owned
                }
                Source::MultiViewSemSensorProj => {
                    owned = argmax_labels(f.sensor_multi, NUM_SEMANTIC)?;
                    &owned
                }
                Source::L2mSemantic(i) => &l2m_sem[i],
                Source::L2mSemanticMultiView(i) => &l2m_multi[i],
            };
            let truth = match row.kind {
                Kind::Occupancy => f.gt_occ,
                Kind::Semantic => f.gt_sem,
            };
            m.accumulate(truth, pred)
                .with_context(|| format!("row {}", row.name))?;
        }
        out.frames += 1;
        Ok(())
    })?;
    Ok(out)
}

fn scores(m: &ConfusionMatrix, kind: Kind) -> MapScores {
    match kind {
        Kind::Occupancy => m.occupancy_scores(),
        Kind::Semantic => m.semantic_scores(),
    }
}

/// The appendix tables (Acc / IoU / F1 means) and the per-class IoU of
/// every row.
pub fn summary_markdown(layout: &Layout, all: &Matrices, episodes: usize) -> String {
    let mut s = format!(
        "## Map quality: {episodes} episodes, {} frames (64 x 64 crops)\n\n",
        all.frames
    );
    for (title, kind) in [
        ("Occupancy (3 classes)", Kind::Occupancy),
        ("Semantics (9 classes)", Kind::Semantic),
    ] {
        s.push_str(&format!(
            "| {title} | Acc (%) | IoU (%) | F1 (%) |\n|---|---|---|---|\n"
        ));
        for (row, m) in layout.rows.iter().zip(&all.m) {
            if row.kind != kind {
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
                "| {} | {:.1} | {:.1} | {:.1} |\n",
                row.name,
                100.0 * acc,
                100.0 * sc.mean_iou,
                100.0 * sc.mean_f1
            ));
        }
        s.push('\n');
    }
    if layout.predictors > 0 {
        s.push_str(
            "L2M rows: the argmax of the ensemble-mean softmax of each frame's crop \
             (input: the accumulated occupancy `p_t` and the segmenter labels projected \
             into the current frame); the semantic row without a suffix scores each frame \
             alone, as the paper does, and the `(multi-view)` row scores the ensemble means \
             Bayes-registered into a global map along the trajectory (as the agent does) \
             and re-cut into the current ego frame.\n\n",
        );
    }
    for (title, kind) in [
        ("Occupancy", Kind::Occupancy),
        ("Semantics", Kind::Semantic),
    ] {
        s.push_str(&format!("{title}, per-class IoU (%):\n\n"));
        for (row, m) in layout.rows.iter().zip(&all.m) {
            if row.kind != kind {
                continue;
            }
            let cells: Vec<String> = scores(m, kind)
                .per_class
                .iter()
                .map(|c| format!("{} {:.1}", c.name, 100.0 * c.iou))
                .collect();
            s.push_str(&format!("* {}: {}\n", row.name, cells.join(", ")));
        }
        s.push('\n');
    }
    s
}

/// A predictor to score: its row name and directory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PredictorSpec {
    /// Row name (e.g. `L2M-Offline`).
    pub label: String,
    /// The ensemble directory.
    pub dir: PathBuf,
}

/// The row name of `NAME=DIR`: `L2M-NAME`, or NAME itself when it already
/// starts with `L2M`.
pub fn row_label(name: &str) -> String {
    if name.starts_with("L2M") {
        name.to_string()
    } else {
        format!("L2M-{name}")
    }
}

/// Parses the `--predictor` values: none gives `default_dir` named `label`
/// (or [`DEFAULT_LABEL`]); a single plain `DIR` is named `label` (or
/// [`DEFAULT_LABEL`]); `NAME=DIR` values are named by [`row_label`] and
/// exclude `--label`.
pub fn parse_predictors(
    values: &[String],
    label: Option<&str>,
    default_dir: &Path,
) -> Result<Vec<PredictorSpec>> {
    let plain_label = || label.unwrap_or(DEFAULT_LABEL).to_string();
    if values.is_empty() {
        return Ok(vec![PredictorSpec {
            label: plain_label(),
            dir: default_dir.to_path_buf(),
        }]);
    }
    let mut out = Vec::new();
    let mut seen = BTreeSet::new();
    for v in values {
        let named = v
            .split_once('=')
            .filter(|(n, _)| !n.is_empty() && !n.contains(['/', '\\']));
        let spec = match named {
            Some((name, dir)) => {
                if label.is_some() {
                    bail!(
                        "--label names a single plain --predictor DIR; `{v}` already names its row (NAME=DIR)"
                    );
                }
                if dir.is_empty() {
                    bail!("--predictor `{v}`: expected NAME=DIR with a directory after `=`");
                }
                PredictorSpec {
                    label: row_label(name),
                    dir: PathBuf::from(dir),
                }
            }
            None => {
                if values.len() > 1 {
                    bail!(
                        "--predictor `{v}`: with several predictors each must be NAME=DIR so the rows have distinct names"
                    );
                }
                PredictorSpec {
                    label: plain_label(),
                    dir: PathBuf::from(v),
                }
            }
        };
        if !seen.insert(spec.label.clone()) {
            bail!("two predictors are both named `{}`", spec.label);
        }
        out.push(spec);
    }
    Ok(out)
}

/// The segmenter directory: `explicit`, else the `segmenter` key of the
/// first ensemble's manifest (relative to its directory), else a
/// `segmenter` folder beside that ensemble holding `segmenter.json`.
pub fn resolve_segmenter(explicit: Option<&Path>, predictor_dir: &Path) -> Result<PathBuf> {
    if let Some(p) = explicit {
        return Ok(p.to_path_buf());
    }
    let manifest = predictor_dir.join(ENSEMBLE_MANIFEST);
    if let Ok(text) = std::fs::read_to_string(&manifest) {
        let v: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: invalid JSON", manifest.display()))?;
        if let Some(s) = v.get("segmenter").and_then(|s| s.as_str()) {
            return Ok(predictor_dir.join(s));
        }
    }
    let sibling = predictor_dir
        .parent()
        .map(|p| p.join("segmenter"))
        .unwrap_or_else(|| PathBuf::from("segmenter"));
    if sibling
        .join(l2m_ensemble::models::SEGMENTER_MANIFEST)
        .is_file()
    {
        return Ok(sibling);
    }
    bail!(
        "no segmenter for the ensemble {}: its manifest names none and {} holds no {}; pass --segmenter DIR",
        predictor_dir.display(),
        sibling.display(),
        l2m_ensemble::models::SEGMENTER_MANIFEST
    )
}

/// Where the models come from.
#[derive(Clone, Debug)]
pub struct ModelPaths {
    /// The segmenter directory.
    pub segmenter: PathBuf,
    /// The predictors.
    pub predictors: Vec<PredictorSpec>,
}

impl ModelPaths {
    /// Loads one worker's copy of every model on `backend`.
    pub fn load(&self, backend: &std::sync::Arc<dyn l2m_nn::Backend>) -> Result<Models> {
        let seg = ImageSegmenter::load(&self.segmenter, backend.clone())
            .with_context(|| format!("loading the segmenter {}", self.segmenter.display()))?;
        let mut predictors: Vec<Box<dyn MapPredictor + Send>> = Vec::new();
        for p in &self.predictors {
            let e = Ensemble::load(&p.dir, backend.clone()).with_context(|| {
                format!("loading the ensemble {} ({})", p.dir.display(), p.label)
            })?;
            predictors.push(Box::new(e));
        }
        Ok(Models {
            segmenter: Some(Box::new(seg)),
            predictors,
        })
    }
}

/// Runs `score_episode` over `tasks` on one worker per entry of `models`,
/// printing progress; returns the merged matrices.
pub fn score_tasks(
    tasks: &[EpisodeTask],
    scenes: &BTreeMap<String, SceneData>,
    tds: &BTreeMap<String, TopDownMaps>,
    max_frames: usize,
    layout: &Layout,
    models: Vec<Models>,
) -> Result<Matrices> {
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let frames = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<Result<Matrices>>>> =
        Mutex::new((0..tasks.len()).map(|_| None).collect());
    let t_run = Instant::now();
    let bar = crate::progress::Progress::new("map-eval", tasks.len() as u64, "episodes");
    std::thread::scope(|s| {
        for mut worker in models.into_iter().take(tasks.len().max(1)) {
            let (next, done, frames, slots, bar) = (&next, &done, &frames, &slots, &bar);
            s.spawn(move || {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= tasks.len() {
                        break;
                    }
                    let t = &tasks[i];
                    let r = match (scenes.get(&t.scene_id), tds.get(&t.scene_id)) {
                        (Some(sd), Some(td)) => {
                            score_episode(t, sd, td, max_frames, layout, &mut worker)
                        }
                        _ => Err(anyhow::anyhow!("scene {} not loaded", t.scene_id)),
                    };
                    let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                    let nf = frames
                        .fetch_add(r.as_ref().map_or(0, |m| m.frames), Ordering::Relaxed)
                        + r.as_ref().map_or(0, |m| m.frames);
                    let secs = t_run.elapsed().as_secs_f64().max(1e-9);
                    bar.update(n as u64, format!("{:.1} frames/s", nf as f64 / secs));
                    slots.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
                }
            });
        }
    });
    let mut all = layout.matrices();
    for (t, r) in tasks
        .iter()
        .zip(slots.into_inner().unwrap_or_else(|e| e.into_inner()))
    {
        let m = r
            .ok_or_else(|| anyhow::anyhow!("episode {} was not scored (no worker)", t.episode_id))?
            .with_context(|| format!("episode {}", t.episode_id))?;
        all.merge(&m)?;
    }
    Ok(all)
}

/// One row's entry of `map_metrics.json`.
#[derive(Serialize)]
struct RowMetrics<'a> {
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

/// The `map_metrics.json` document of a run.
pub fn metrics_json(
    layout: &Layout,
    all: &Matrices,
    episodes: usize,
    models: Option<&ModelPaths>,
) -> serde_json::Value {
    let scored: Vec<MapScores> = layout
        .rows
        .iter()
        .zip(&all.m)
        .map(|(r, m)| scores(m, r.kind))
        .collect();
    let rows: Vec<RowMetrics> = layout
        .rows
        .iter()
        .zip(&all.m)
        .zip(&scored)
        .map(|((r, m), sc)| RowMetrics {
            name: &r.name,
            kind: r.kind,
            mean_accuracy: sc.mean_accuracy,
            mean_iou: sc.mean_iou,
            mean_f1: sc.mean_f1,
            pixel_accuracy: sc.pixel_accuracy,
            per_class: &sc.per_class,
            confusion: &m.counts,
            classes: m.classes,
        })
        .collect();
    let models = models.map(|p| {
        serde_json::json!({
            "segmenter": p.segmenter.display().to_string(),
            "predictors": p.predictors.iter().map(|s| serde_json::json!({
                "label": s.label,
                "dir": s.dir.display().to_string(),
            })).collect::<Vec<_>>(),
        })
    });
    serde_json::json!({
        "episodes": episodes,
        "frames": all.frames,
        "crop": 64,
        "trajectories": "oracle shortest paths from each episode start to its nearest goal view point",
        "models": models,
        "methods": serde_json::to_value(&rows).expect("metrics serialise"),
    })
}

impl Args {
    fn model_paths(&self) -> Result<Option<ModelPaths>> {
        if self.baselines_only {
            if !self.predictors.is_empty() || self.segmenter.is_some() || self.label.is_some() {
                bail!("--baselines-only excludes --predictor, --segmenter and --label");
            }
            return Ok(None);
        }
        let default_dir = crate::data::datasets_dir().join(DEFAULT_PREDICTOR);
        let predictors = parse_predictors(&self.predictors, self.label.as_deref(), &default_dir)?;
        for p in &predictors {
            let m = p.dir.join(ENSEMBLE_MANIFEST);
            if !m.is_file() {
                let hint = if self.predictors.is_empty() {
                    format!(
                        "the bundled small ensemble is made by `l2m train-segmenter --data TRAIN.mcap --out {seg}` then `l2m train --data TRAIN.mcap --segmenter {seg} --out {dir}` (see datasets/README.md); or pass --predictor DIR, or --baselines-only",
                        seg = default_dir.with_file_name("segmenter").display(),
                        dir = default_dir.display()
                    )
                } else {
                    "train one with `l2m train --out DIR`".to_string()
                };
                bail!(
                    "no trained ensemble for {}: {} does not exist; {hint}",
                    p.label,
                    m.display()
                );
            }
        }
        let segmenter = resolve_segmenter(self.segmenter.as_deref(), &predictors[0].dir)?;
        Ok(Some(ModelPaths {
            segmenter,
            predictors,
        }))
    }

    /// Runs the command.
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        let threads = resolve_threads(self.threads);
        let paths = self.model_paths()?;
        let (tasks, _) = load_tasks(self.episodes.as_deref(), self.limit)?;
        let workers = threads.clamp(1, tasks.len().max(1));
        let (layout, models) = match &paths {
            None => (
                Layout::new(false, &[])?,
                (0..workers).map(|_| Models::default()).collect(),
            ),
            Some(p) => {
                let device: l2m_nn::Device = self.device.parse()?;
                let backend = l2m_nn::backend_for(device)?;
                let models = (0..workers)
                    .map(|_| p.load(&backend))
                    .collect::<Result<Vec<_>>>()?;
                let labels: Vec<String> = p.predictors.iter().map(|s| s.label.clone()).collect();
                (Layout::new(true, &labels)?, models)
            }
        };
        let body = AgentConfig::default();
        let scenes = scene_data(
            resolve_scenes(&tasks, self.scenes.as_deref())?,
            &body,
            threads,
        );
        let tds: BTreeMap<String, TopDownMaps> = scenes
            .iter()
            .map(|(id, sd)| {
                (
                    id.clone(),
                    topdown_maps(&sd.scene, &TopDownConfig::default()),
                )
            })
            .collect();
        eprintln!(
            "[map-eval] {} episodes over {} scenes, {} rows, {workers} workers, ready in {:.1} s",
            tasks.len(),
            scenes.len(),
            layout.rows.len(),
            t0.elapsed().as_secs_f32()
        );

        let t_run = Instant::now();
        let all = score_tasks(&tasks, &scenes, &tds, self.max_frames, &layout, models)?;
        let secs = t_run.elapsed().as_secs_f64();

        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating {}", self.out.display()))?;
        let mut doc = metrics_json(&layout, &all, tasks.len(), paths.as_ref());
        doc["seconds"] = serde_json::json!(secs);
        doc["frames_per_second"] = serde_json::json!(all.frames as f64 / secs.max(1e-9));
        let json_path = self.out.join("map_metrics.json");
        l2m_core::fsio::write_atomic(&json_path, serde_json::to_string_pretty(&doc)?.as_bytes())?;
        let mut md = summary_markdown(&layout, &all, tasks.len());
        if let Some(p) = &paths {
            md.push_str(&format!("Segmenter: `{}`.", p.segmenter.display()));
            for s in &p.predictors {
                md.push_str(&format!(" {}: `{}`.", s.label, s.dir.display()));
            }
            md.push('\n');
        }
        md.push_str(&format!(
            "\nRun: `{}` in {:.1} s ({:.1} frames/s, {workers} workers).\n",
            std::env::args().collect::<Vec<_>>().join(" "),
            secs,
            all.frames as f64 / secs.max(1e-9)
        ));
        let md_path = self.out.join("summary.md");
        l2m_core::fsio::write_atomic(&md_path, md.as_bytes())?;
        println!("{md}");
        eprintln!(
            "[map-eval] wrote {} and {}",
            json_path.display(),
            md_path.display()
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::collections::VecDeque;
    use std::sync::{Arc, OnceLock};

    use l2m_core::image::RgbImage;
    use l2m_ensemble::SEGMENTER_IMAGE_SIZE;
    use l2m_ensemble::models::{
        MANIFEST_FORMAT, SEGMENTER_FILE, SEGMENTER_MANIFEST, member_file, predictor_config,
        segmenter_config,
    };
    use l2m_ensemble::{Manifest, MemberProbs, Preset};
    use l2m_nn::model::Model;
    use l2m_projection::{downsample_area, semantic_histogram};

    use super::*;

    const CELLS: usize = 64 * 64;
    const FRAMES: usize = 5;

    /// The first default validation episode, its scene and top-down maps
    /// (built once for all tests).
    fn episode() -> &'static (EpisodeTask, SceneData, TopDownMaps) {
        static E: OnceLock<(EpisodeTask, SceneData, TopDownMaps)> = OnceLock::new();
        E.get_or_init(|| {
            let (tasks, _) = load_tasks(None, Some(1)).expect("default episodes");
            let t = tasks.into_iter().next().expect("one episode");
            let scenes = resolve_scenes(std::slice::from_ref(&t), None).expect("scene");
            let mut sd = scene_data(scenes, &AgentConfig::default(), 1);
            let sd = sd.remove(&t.scene_id).expect("scene data");
            let td = topdown_maps(&sd.scene, &TopDownConfig::default());
            (t, sd, td)
        })
    }

    /// A predictor whose members output the one-hot ground truth of the
    /// frames it is given, in trajectory order.
    struct GtPredictor {
        gt: VecDeque<(Vec<u8>, Vec<u8>)>,
        members: usize,
    }

    fn one_hot(labels: &[u8], classes: usize) -> Vec<f32> {
        let n = labels.len();
        let mut p = vec![0.0; classes * n];
        for (i, &l) in labels.iter().enumerate() {
            p[l as usize * n + i] = 1.0;
        }
        p
    }

    impl MapPredictor for GtPredictor {
        fn n_members(&self) -> usize {
            self.members
        }
        fn predict_members(
            &mut self,
            occ: &[f32],
            segm: &[f32],
            size: usize,
        ) -> Result<MemberProbs, l2m_ensemble::ModelError> {
            assert_eq!(occ.len(), 3 * size * size, "occupancy input shape");
            assert_eq!(segm.len(), 27 * size * size, "segmentation input shape");
            let (o, s) = self.gt.pop_front().expect("one GT crop per frame");
            Ok(MemberProbs {
                size,
                occ: vec![one_hot(&o, NUM_OCCUPANCY); self.members],
                sem: vec![one_hot(&s, NUM_SEMANTIC); self.members],
            })
        }
    }

    /// A segmenter that labels every pixel with one class.
    struct ConstSegmenter(u8);

    impl Segmenter for ConstSegmenter {
        fn classes(&self) -> usize {
            NUM_SEMANTIC
        }
        fn segment(&mut self, rgb: &RgbImage) -> Result<Vec<f32>, l2m_ensemble::ModelError> {
            assert_eq!((rgb.width, rgb.height), (128, 128), "segmenter input size");
            let n = rgb.width * rgb.height;
            let mut p = vec![0.0; NUM_SEMANTIC * n];
            p[self.0 as usize * n..(self.0 as usize + 1) * n].fill(1.0);
            Ok(p)
        }
    }

    fn row<'a>(layout: &Layout, all: &'a Matrices, name: &str, kind: Kind) -> &'a ConfusionMatrix {
        let i = layout
            .rows
            .iter()
            .position(|r| r.name == name && r.kind == kind)
            .unwrap_or_else(|| panic!("no {kind:?} row {name}"));
        &all.m[i]
    }

    fn off_diagonal(m: &ConfusionMatrix) -> u64 {
        m.total() - (0..m.classes).map(|k| m.get(k, k)).sum::<u64>()
    }

    #[test]
    fn layout_follows_the_appendix_table() {
        let labels = vec!["L2M-Offline".to_string(), "L2M-Active".to_string()];
        let l = Layout::new(true, &labels).unwrap();
        let got: Vec<(&str, Kind)> = l.rows.iter().map(|r| (r.name.as_str(), r.kind)).collect();
        use Kind::*;
        assert_eq!(
            got,
            vec![
                ("Depth Proj.", Occupancy),
                ("Multi-view Depth Proj.", Occupancy),
                ("L2M-Offline", Occupancy),
                ("L2M-Active", Occupancy),
                ("Image Segm. Proj.", Semantic),
                ("Sem. Sensor Proj.", Semantic),
                ("Multi-view Sem. Sensor Proj.", Semantic),
                ("L2M-Offline", Semantic),
                ("L2M-Offline (multi-view)", Semantic),
                ("L2M-Active", Semantic),
                ("L2M-Active (multi-view)", Semantic),
            ]
        );
        let base = Layout::new(false, &[]).unwrap();
        assert_eq!(base.rows.len(), 4);
        assert!(Layout::new(false, &labels).is_err());
    }

    #[test]
    fn predictor_arguments() {
        let d = Path::new("/models/offline");
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let p = parse_predictors(&[], None, d).unwrap();
        assert_eq!(
            p,
            vec![PredictorSpec {
                label: "L2M-Offline".into(),
                dir: d.into()
            }]
        );
        let p = parse_predictors(&s(&["a/b"]), Some("L2M-Active"), d).unwrap();
        assert_eq!(
            p,
            vec![PredictorSpec {
                label: "L2M-Active".into(),
                dir: "a/b".into()
            }]
        );
        let p =
            parse_predictors(&s(&["Offline=x", "L2M-BALD=y", "Active=./a=b"]), None, d).unwrap();
        let labels: Vec<&str> = p.iter().map(|p| p.label.as_str()).collect();
        assert_eq!(labels, ["L2M-Offline", "L2M-BALD", "L2M-Active"]);
        assert_eq!(p[2].dir, PathBuf::from("./a=b"));
        // A path with `=` in a folder name is a plain directory.
        let p = parse_predictors(&s(&["out/x=1/ens"]), None, d).unwrap();
        assert_eq!(p[0].dir, PathBuf::from("out/x=1/ens"));
        assert!(parse_predictors(&s(&["a", "b"]), None, d).is_err());
        assert!(parse_predictors(&s(&["A=x"]), Some("L2M-Active"), d).is_err());
        assert!(parse_predictors(&s(&["A=x", "L2M-A=y"]), None, d).is_err());
        assert!(parse_predictors(&s(&["A="]), None, d).is_err());
    }

    #[test]
    fn segmenter_input_matches_the_collection() {
        assert_eq!(
            SEGMENTER_IMAGE_SIZE,
            l2m_collect::CollectConfig::default().image_size
        );
        assert_eq!(
            l2m_collect::CollectConfig::default().image_mode,
            l2m_collect::ImageMode::Downsample
        );
    }

    /// The projected segmentation equals the training recipe of
    /// `project_dataset` applied to the collection's stored frame
    /// (area-downsampled RGB, nearest-resized depth, camera at 128).
    #[test]
    fn projected_segmentation_is_the_training_recipe() {
        let (task, sd, td) = episode();
        let mut seg = ConstSegmenter(5);
        let mut checked = 0;
        walk_trajectory(task, sd, td, 2, |f| {
            let got = projected_segmentation(&mut seg, f.obs, f.camera, f.grid)?;
            let depth = l2m_projection::resize_nearest(&f.obs.depth, 128, 128);
            let cam = CameraIntrinsics::default().with_size(128, 128);
            let labels = seg.segment_labels(&downsample_area(&f.obs.rgb, 128, 128))?;
            let want = semantic_histogram(
                &labels,
                &depth,
                &cam,
                &ProjectionParams::default(),
                &EgoGrid::new(64, l2m_core::grid::CELL_SIZE),
                NUM_SEMANTIC,
            )?;
            assert_eq!(got, want.data);
            checked += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!(checked, 2);
    }

    /// A predictor that returns the ground truth scores 100% on its rows;
    /// every row counts frames x 64 x 64 cells.
    #[test]
    fn ground_truth_predictor_scores_perfectly() {
        let (task, sd, td) = episode();
        let mut gt = VecDeque::new();
        let n = walk_trajectory(task, sd, td, FRAMES, |f| {
            gt.push_back((f.gt_occ.to_vec(), f.gt_sem.to_vec()));
            Ok(())
        })
        .unwrap();
        assert!(n > 1, "the episode has several frames");
        let chair = l2m_core::SemanticClass::Chair.index() as u8;
        let mut models = Models {
            segmenter: Some(Box::new(ConstSegmenter(chair))),
            predictors: vec![Box::new(GtPredictor { gt, members: 2 })],
        };
        let layout = Layout::new(true, &["L2M-Test".to_string()]).unwrap();
        let all = score_episode(task, sd, td, FRAMES, &layout, &mut models).unwrap();
        assert_eq!(all.frames, n);
        for (r, m) in layout.rows.iter().zip(&all.m) {
            assert_eq!(m.total(), (n * CELLS) as u64, "row {}", r.name);
        }
        let occ = row(&layout, &all, "L2M-Test", Kind::Occupancy);
        let sem = row(&layout, &all, "L2M-Test", Kind::Semantic);
        assert_eq!(off_diagonal(occ), 0);
        assert_eq!(off_diagonal(sem), 0);
        assert_eq!(occ.pixel_accuracy(), 1.0);
        for c in occ.occupancy_scores().per_class {
            if occ.row_sum(c.class) > 0 {
                assert!((c.iou - 1.0).abs() < 1e-9 && (c.f1 - 1.0).abs() < 1e-9);
            }
        }
        // The baselines are not perfect on the same frames.
        let depth = row(&layout, &all, "Depth Proj.", Kind::Occupancy);
        assert!(off_diagonal(depth) > 0);
        // Fusing perfect frames is better than fusing the semantic sensor's.
        let mv = row(&layout, &all, "L2M-Test (multi-view)", Kind::Semantic);
        let sensor = row(
            &layout,
            &all,
            "Multi-view Sem. Sensor Proj.",
            Kind::Semantic,
        );
        assert!(mv.pixel_accuracy() > 0.9, "{}", mv.pixel_accuracy());
        assert!(mv.pixel_accuracy() > sensor.pixel_accuracy());
        // The constant segmenter's projection predicts only that class
        // where points land, void elsewhere.
        let img = row(&layout, &all, IMAGE_SEGM_PROJ, Kind::Semantic);
        for p in 0..img.classes {
            if p != 0 && p != chair as usize {
                assert_eq!(img.col_sum(p), 0, "class {p} predicted");
            }
        }
        assert!(img.col_sum(chair as usize) > 0);
        let md = summary_markdown(&layout, &all, 1);
        assert!(md.contains("| L2M-Test | 100.0 |"), "{md}");
        assert!(md.contains("| L2M-Test (multi-view) |"));
    }

    fn temp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("l2m-map-eval-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn manifest(kind: &str, files: Vec<String>) -> Manifest {
        Manifest {
            format: MANIFEST_FORMAT.into(),
            kind: kind.into(),
            preset: Preset::Small,
            width: 0.125,
            segm_channels: 1,
            members: files.len(),
            files,
            training: Vec::new(),
        }
    }

    /// Randomly initialised models written as a segmenter folder and an
    /// ensemble folder side by side: the CLI loader finds the segmenter
    /// beside the ensemble and every row counts every cell.
    #[test]
    fn saved_random_models_load_and_score() {
        let root = temp_dir("models");
        let backend: Arc<dyn l2m_nn::Backend> = l2m_nn::backend_for(l2m_nn::Device::Cpu).unwrap();
        let seg_dir = root.join("segmenter");
        let ens_dir = root.join("offline");
        std::fs::create_dir_all(&seg_dir).unwrap();
        std::fs::create_dir_all(&ens_dir).unwrap();
        Model::new(segmenter_config(0.125), 1, backend.clone())
            .unwrap()
            .save(&seg_dir.join(SEGMENTER_FILE))
            .unwrap();
        manifest("segmenter", vec![SEGMENTER_FILE.into()])
            .write(&seg_dir.join(SEGMENTER_MANIFEST))
            .unwrap();
        for k in 0..2 {
            Model::new(predictor_config(0.125), 10 + k as u64, backend.clone())
                .unwrap()
                .save(&ens_dir.join(member_file(k)))
                .unwrap();
        }
        manifest("ensemble", (0..2).map(member_file).collect())
            .write(&ens_dir.join(ENSEMBLE_MANIFEST))
            .unwrap();

        assert_eq!(resolve_segmenter(None, &ens_dir).unwrap(), seg_dir);
        let paths = ModelPaths {
            segmenter: resolve_segmenter(None, &ens_dir).unwrap(),
            predictors: parse_predictors(&[ens_dir.display().to_string()], None, &ens_dir).unwrap(),
        };
        let mut models = paths.load(&backend).unwrap();
        assert_eq!(models.predictors[0].n_members(), 2);
        let layout = Layout::new(true, &[DEFAULT_LABEL.to_string()]).unwrap();
        let (task, sd, td) = episode();
        let all = score_episode(task, sd, td, 2, &layout, &mut models).unwrap();
        assert_eq!(all.frames, 2);
        assert_eq!(all.m.len(), 8);
        for (r, m) in layout.rows.iter().zip(&all.m) {
            assert_eq!(m.total(), (2 * CELLS) as u64, "row {}", r.name);
        }
        let doc = metrics_json(&layout, &all, 1, Some(&paths));
        let names: Vec<&str> = doc["methods"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["name"].as_str().unwrap())
            .collect();
        assert!(names.contains(&"L2M-Offline (multi-view)"));
        assert_eq!(doc["models"]["predictors"][0]["label"], "L2M-Offline");

        // A manifest naming its segmenter wins over the sibling folder.
        let mut v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(ens_dir.join(ENSEMBLE_MANIFEST)).unwrap(),
        )
        .unwrap();
        v["segmenter"] = "../elsewhere".into();
        std::fs::write(ens_dir.join(ENSEMBLE_MANIFEST), v.to_string()).unwrap();
        assert_eq!(
            resolve_segmenter(None, &ens_dir).unwrap(),
            ens_dir.join("../elsewhere")
        );
        assert!(resolve_segmenter(None, &root.join("nowhere/ens")).is_err());
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_missing_predictor_is_named_in_the_error() {
        let args = Args {
            out: PathBuf::from("unused"),
            limit: None,
            episodes: None,
            scenes: None,
            max_frames: 1,
            threads: 1,
            predictors: vec!["Active=/nonexistent/ens".into()],
            label: None,
            segmenter: None,
            baselines_only: false,
            device: "cpu".into(),
        };
        let e = format!("{:#}", args.model_paths().unwrap_err());
        assert!(e.contains("/nonexistent/ens/ensemble.json"), "{e}");
        assert!(e.contains("L2M-Active"), "{e}");
    }
}
