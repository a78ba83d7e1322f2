//! Map-quality evaluation along shortest paths (reference sections 4.4,
//! 5.6, 9.4 and the appendix table of section 10.5): the projection
//! baselines and any number of learned map predictors scored frame by frame
//! against the ground-truth crops. `l2m map-eval` is this module plus model
//! loading and file output.
//!
//! Trajectories are the oracle follower's shortest paths
//! ([`l2m_world::NavGrid::drive`]) from each episode's start to its nearest
//! goal view point (10-degree turns, 0.25 m steps), replayed in the
//! simulator by the same [`Replay`] that offline collection uses. At every
//! frame each row's egocentric 64 x 64 prediction is scored against the
//! ground-truth crops cut from the scene's top-down maps in the same frame.
//!
//! Occupancy rows (3 classes):
//!
//! * Depth Proj.: the single-frame occupancy projection (section 3.6);
//! * Multi-view Depth Proj.: the Bayes-accumulated occupancy re-cut into the
//!   current ego frame, i.e. the predictor's input `p_t` (section 5.6 step 3,
//!   the same crop the offline collection stores as `occ_accum`);
//! * one row per predictor (its label): the argmax of the ensemble-mean
//!   occupancy softmax for that frame.
//!
//! Semantic rows (27 classes, scored over the 9 metric classes):
//!
//! * Image Segm. Proj.: the segmenter's argmax labels ground projected with
//!   the same histogram as Sem. Sensor Proj. (section 3.7), single frame.
//!   This crop is also the predictor's segmentation input `s_t`, made by
//!   [`l2m_projection::projected_segmentation`], the recipe training and
//!   the agent use;
//! * Sem. Sensor Proj.: the single-frame semantic-sensor histogram;
//! * Multi-view Sem. Sensor Proj.: the Bayes-accumulated semantic-sensor map
//!   re-cut into the current ego frame;
//! * per predictor, its single-frame row: the argmax of the ensemble-mean
//!   semantic softmax of the current frame's crop alone (the paper's
//!   protocol, section 9.4: each frame is an independent prediction);
//! * and its `(multi-view)` row: the ensemble means of every frame so far
//!   Bayes-registered into a global semantic map along the trajectory
//!   (`GlobalMap::register_semantic`, as the navigating agent does, section
//!   5.3) and re-cut into the current ego frame. This is the map the agent
//!   plans on; it is not a row of the paper's table.
//!
//! Predictions are per-cell argmaxes (first maximum, so a cell without
//! evidence is void), and every cell of every crop is counted, void
//! included. The learned rows go through `l2m-core`'s [`Segmenter`] and
//! [`MapPredictor`] contracts, so any predictor (a trained ensemble, a test
//! double) can be scored; the ensemble mean is
//! [`l2m_core::member_mean_variance`].

use std::collections::BTreeMap;

use l2m_core::classes::{NUM_OCCUPANCY, NUM_SEMANTIC};
use l2m_core::{
    BoxError, CameraIntrinsics, EgoGrid, EnvError, MapPredictor, Observation, Segmenter,
    SemanticInput, SemanticSource,
};
use l2m_map::{GlobalMap, Layer};
use l2m_projection::{
    GtCropOptions, ProjectionParams, SegmProjection, SensorProjection, gt_crop, occupancy_crop,
};
use l2m_runner::{ConfusionMatrix, MapEvalError, MapScores, argmax_labels};
use l2m_world::Scene;
use l2m_world::agent::AgentConfig;
use l2m_world::env::SimEnv;
use l2m_world::episodes::EpisodeTask;
use l2m_world::nav::{FollowerParams, NavGrid, SUCCESS_DISTANCE};
use l2m_world::topdown::TopDownMaps;
use serde::Serialize;

use crate::replay::Replay;
use crate::sequence::Trajectory;

/// Why an episode could not be scored.
#[derive(Debug, thiserror::Error)]
pub enum ScoreError {
    /// The models do not match the table layout, or the metrics cannot merge.
    #[error("map evaluation: {0}")]
    Layout(String),
    /// The scene of an episode was not given.
    #[error("episode `{episode}`: scene `{scene}` is not loaded")]
    Scene {
        /// Episode id.
        episode: String,
        /// Scene name.
        scene: String,
    },
    /// The navigable grid has no collision model (it was not built from a
    /// scene).
    #[error(
        "episode `{0}`: the navigable grid has no collision model (build it with NavGrid::build)"
    )]
    NoCollisionModel(String),
    /// The simulator refused a reset, step or observation.
    #[error("episode `{episode}`: simulator: {source}")]
    Env {
        /// Episode id.
        episode: String,
        /// The simulator's error.
        #[source]
        source: EnvError,
    },
    /// A projection, the map, a model or the metrics failed on a frame.
    #[error("episode `{episode}` frame {frame}: {what}: {source}")]
    Frame {
        /// Episode id.
        episode: String,
        /// Frame index along the trajectory.
        frame: usize,
        /// What failed.
        what: String,
        /// Its error.
        #[source]
        source: BoxError,
    },
    /// Confusion matrices of different shapes.
    #[error(transparent)]
    Metrics(#[from] MapEvalError),
}

/// What one frame's scoring can fail with, before the episode and frame
/// are attached.
type FrameResult<T> = std::result::Result<T, (String, BoxError)>;

fn at<T, E: Into<BoxError>>(r: std::result::Result<T, E>, what: &str) -> FrameResult<T> {
    r.map_err(|e| (what.to_string(), e.into()))
}

/// A scene with what scoring needs of it: its navigable grid (built by
/// [`NavGrid::build`], so it has the collision model) and its ground-truth
/// top-down maps.
#[derive(Clone, Copy)]
pub struct ScoredScene<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// Its navigable grid.
    pub nav: &'a NavGrid,
    /// Its ground-truth occupancy and semantic maps.
    pub topdown: &'a TopDownMaps,
    /// Sensor and motion noise of the replay (off by default).
    pub noise: l2m_world::noise::Noise,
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
    pub fn new(segmenter: bool, labels: &[String]) -> Result<Self, ScoreError> {
        if !labels.is_empty() && !segmenter {
            return Err(ScoreError::Layout(
                "a map predictor needs the image segmenter for its segmentation input".into(),
            ));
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
    pub fn merge(&mut self, other: &Matrices) -> Result<(), ScoreError> {
        if self.m.len() != other.m.len() {
            return Err(ScoreError::Layout(format!(
                "cannot merge map metrics of {} rows with {} rows",
                self.m.len(),
                other.m.len()
            )));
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

/// Replays an episode's shortest path to its nearest goal view point
/// (the oracle follower, [`NavGrid::drive`], through [`Replay`]) for at
/// most `max_frames` frames, maintaining the accumulated occupancy and
/// semantic-sensor maps, and calls `visit` on every frame. Returns the
/// number of frames visited.
pub fn walk_trajectory(
    task: &EpisodeTask,
    sd: ScoredScene<'_>,
    max_frames: usize,
    mut visit: impl FnMut(&Frame<'_>) -> FrameResult<()>,
) -> Result<usize, ScoreError> {
    let episode = || task.episode_id.clone();
    let body = AgentConfig::default();
    let camera = body.camera();
    let grid = EgoGrid::default();
    let params = ProjectionParams::default();
    // The oracle's goal field (what `SceneOracle` builds), without copying
    // the navigable grid into an oracle.
    let goal_field = sd.nav.distance_field(&task.view_points);
    let follower = FollowerParams::from_agent(&body, SUCCESS_DISTANCE);
    let world = sd
        .nav
        .collision_world()
        .ok_or_else(|| ScoreError::NoCollisionModel(episode()))?;
    let drive = sd
        .nav
        .drive(world, &goal_field, task.start, &follower, max_frames);
    let traj = Trajectory {
        start: task.start,
        actions: drive.actions,
    };
    let frames = Replay::frames(&traj).min(max_frames);
    let mut env = SimEnv::new(sd.scene.clone(), camera, body).with_noise(sd.noise);
    env.set_render_threads(1);
    let env_err = |source| ScoreError::Env {
        episode: episode(),
        source,
    };
    let (mut replay, mut obs) = Replay::start(&mut env, &traj, true).map_err(env_err)?;
    let mut map = GlobalMap::with_defaults(obs.pose);
    let mut sensor_source = SensorProjection::default();
    let opts = GtCropOptions::default();
    let mut visited = 0;
    for step in 0..frames {
        if step > 0 {
            match replay.advance(true).map_err(env_err)? {
                Some(o) => obs = o,
                None => break,
            }
        }
        let frame_err = |(what, source): (String, BoxError)| ScoreError::Frame {
            episode: episode(),
            frame: step,
            what,
            source,
        };
        (|| -> FrameResult<()> {
            let pose = obs.pose;
            let occ = at(
                occupancy_crop(&obs.depth, &camera, &params, &grid),
                "depth projection",
            )?;
            at(
                map.register_occupancy(&pose, &occ.data, &grid),
                "occupancy registration",
            )?;
            let sensor = at(
                sensor_source.frame(&SemanticInput {
                    obs: &obs,
                    camera: &camera,
                    occupancy_input: None,
                    step,
                }),
                "semantic sensor",
            )?;
            at(
                map.register_semantic(&pose, &sensor.mean, &sensor.grid),
                "semantic registration",
            )?;
            let truth = |world| {
                at(
                    gt_crop(world, &sd.topdown.spec, &pose, &grid, 0u8, opts),
                    "ground-truth crop",
                )
            };
            let gt_occ = truth(&sd.topdown.occupancy)?;
            let gt_sem = truth(&sd.topdown.semantic)?;
            let occ_input = map.occupancy_input(&pose);
            let sensor_multi = map.ego_crop(Layer::Semantic, &pose, &grid);
            visit(&Frame {
                step,
                obs: &obs,
                camera: &camera,
                grid: &grid,
                occ_single: &occ.data,
                occ_input: &occ_input,
                sensor_single: &sensor.mean,
                sensor_multi: &sensor_multi,
                gt_occ: &gt_occ.data,
                gt_sem: &gt_sem.data,
            })
        })()
        .map_err(frame_err)?;
        visited += 1;
    }
    Ok(visited)
}

/// The projected segmentation `s_t` of one observation (`27 x G x G`):
/// [`l2m_projection::projected_segmentation`], the recipe that training and
/// the agent use, into `grid`.
pub fn projected_segmentation(
    segmenter: &mut dyn Segmenter,
    obs: &Observation,
    camera: &CameraIntrinsics,
    grid: &EgoGrid,
) -> Result<Vec<f32>, l2m_projection::SegmentationError> {
    let how = SegmProjection {
        grid: *grid,
        ..SegmProjection::default()
    };
    Ok(l2m_projection::projected_segmentation(segmenter, &obs.rgb, &obs.depth, camera, &how)?.crop)
}

/// Scores one episode's shortest-path trajectory for every row of
/// `layout`, running `models` (which must match the layout).
pub fn score_episode(
    task: &EpisodeTask,
    sd: ScoredScene<'_>,
    max_frames: usize,
    layout: &Layout,
    models: &mut Models,
) -> Result<Matrices, ScoreError> {
    if layout.segmenter != models.segmenter.is_some()
        || layout.predictors != models.predictors.len()
    {
        return Err(ScoreError::Layout(format!(
            "the table layout has {} predictors and {} segmenter, the models {} and {}",
            layout.predictors,
            if layout.segmenter { "a" } else { "no" },
            models.predictors.len(),
            if models.segmenter.is_some() {
                "a"
            } else {
                "no"
            }
        )));
    }
    let mut out = layout.matrices();
    let mut sem_maps: Vec<GlobalMap> = Vec::new();
    walk_trajectory(task, sd, max_frames, |f| {
        let pose = f.obs.pose;
        if f.step == 0 {
            sem_maps = (0..models.predictors.len())
                .map(|_| GlobalMap::with_defaults(pose))
                .collect();
        }
        let segm = match models.segmenter.as_mut() {
            Some(s) => Some(at(
                projected_segmentation(s.as_mut(), f.obs, f.camera, f.grid),
                "segmentation input",
            )?),
            None => None,
        };
        let cells = f.grid.size * f.grid.size;
        let mut l2m_occ = Vec::with_capacity(models.predictors.len());
        let mut l2m_sem = Vec::with_capacity(models.predictors.len());
        let mut l2m_multi = Vec::with_capacity(models.predictors.len());
        if let Some(segm) = segm.as_deref() {
            for (i, p) in models.predictors.iter_mut().enumerate() {
                let what = format!("map predictor {i}");
                let members = at(p.predict_members(f.occ_input, segm, f.grid.size), &what)?;
                let fits = |m: &[Vec<f32>], c: usize| {
                    !m.is_empty() && m.iter().all(|p| p.len() == c * cells)
                };
                if !fits(&members.occ, NUM_OCCUPANCY) || !fits(&members.sem, NUM_SEMANTIC) {
                    return Err((
                        what,
                        format!(
                            "expected at least one member with {} occupancy and {} semantic probabilities each",
                            NUM_OCCUPANCY * cells,
                            NUM_SEMANTIC * cells
                        )
                        .into(),
                    ));
                }
                let (occ, _) = l2m_core::member_mean_variance(&members.occ, NUM_OCCUPANCY * cells);
                let (sem, _) = l2m_core::member_mean_variance(&members.sem, NUM_SEMANTIC * cells);
                l2m_occ.push(at(argmax_labels(&occ, NUM_OCCUPANCY), &what)?);
                l2m_sem.push(at(argmax_labels(&sem, NUM_SEMANTIC), &what)?);
                at(sem_maps[i].register_semantic(&pose, &sem, f.grid), &what)?;
                l2m_multi.push(at(
                    argmax_labels(
                        &sem_maps[i].ego_crop(Layer::Semantic, &pose, f.grid),
                        NUM_SEMANTIC,
                    ),
                    &what,
                )?);
            }
        }
        for (row, m) in layout.rows.iter().zip(out.m.iter_mut()) {
            let what = format!("row {}", row.name);
            // The learned rows' labels are made above; the projection rows
            // take the argmax of their crop here.
            let crop: (&[f32], usize) = match row.source {
                Source::L2mOccupancy(_)
                | Source::L2mSemantic(_)
                | Source::L2mSemanticMultiView(_) => (&[], 0),
                Source::DepthProj => (f.occ_single, NUM_OCCUPANCY),
                Source::MultiViewDepthProj => (f.occ_input, NUM_OCCUPANCY),
                Source::SemSensorProj => (f.sensor_single, NUM_SEMANTIC),
                Source::MultiViewSemSensorProj => (f.sensor_multi, NUM_SEMANTIC),
                Source::ImageSegmProj => (
                    segm.as_deref()
                        .ok_or_else(|| (what.clone(), BoxError::from("no segmenter")))?,
                    NUM_SEMANTIC,
                ),
            };
            let owned;
            let pred: &[u8] = match row.source {
                Source::L2mOccupancy(i) => &l2m_occ[i],
                Source::L2mSemantic(i) => &l2m_sem[i],
                Source::L2mSemanticMultiView(i) => &l2m_multi[i],
                _ => {
                    owned = at(argmax_labels(crop.0, crop.1), &what)?;
                    &owned
                }
            };
            let truth = match row.kind {
                Kind::Occupancy => f.gt_occ,
                Kind::Semantic => f.gt_sem,
            };
            at(m.accumulate(truth, pred), &what)?;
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

/// A run's matrices: over all frames and per house.
#[derive(Clone, Debug, PartialEq)]
pub struct Scored {
    /// Every frame of the run.
    pub all: Matrices,
    /// Per house (scene id): its episodes' frames.
    pub houses: BTreeMap<String, Matrices>,
    /// Episodes per house.
    pub episodes: BTreeMap<String, usize>,
}

impl Scored {
    /// Empty matrices for `layout`.
    pub fn new(layout: &Layout) -> Self {
        Self {
            all: layout.matrices(),
            houses: BTreeMap::new(),
            episodes: BTreeMap::new(),
        }
    }

    /// Adds `episodes` episodes of house `scene` whose matrices are `m`.
    pub fn add_house(
        &mut self,
        layout: &Layout,
        scene: &str,
        m: &Matrices,
        episodes: usize,
    ) -> Result<(), ScoreError> {
        self.all.merge(m)?;
        self.houses
            .entry(scene.to_string())
            .or_insert_with(|| layout.matrices())
            .merge(m)?;
        *self.episodes.entry(scene.to_string()).or_insert(0) += episodes;
        Ok(())
    }

    /// Adds one episode of house `scene`.
    pub fn add(&mut self, layout: &Layout, scene: &str, m: &Matrices) -> Result<(), ScoreError> {
        self.add_house(layout, scene, m, 1)
    }
}

/// Runs [`score_episode`] over `tasks` on one worker per entry of `models`
/// ([`l2m_core::pool::run_ordered`]) and returns the matrices merged in
/// task order, overall and per house; `progress(done, total, frames)` is
/// called after each episode. `scene(id)` gives an episode's scene.
pub fn score_tasks<'s>(
    tasks: &[EpisodeTask],
    scene: impl Fn(&str) -> Option<ScoredScene<'s>> + Sync,
    max_frames: usize,
    layout: &Layout,
    models: Vec<Models>,
    mut progress: impl FnMut(usize, usize, usize),
) -> Result<Scored, ScoreError> {
    let mut out = Scored::new(layout);
    let work = |worker: &mut Models, i: usize| {
        let t = &tasks[i];
        match scene(&t.scene_id) {
            Some(sd) => score_episode(t, sd, max_frames, layout, worker),
            None => Err(ScoreError::Scene {
                episode: t.episode_id.clone(),
                scene: t.scene_id.clone(),
            }),
        }
    };
    let delivered = l2m_core::pool::run_ordered(tasks.len(), models, work, |i, r| {
        out.add(layout, &tasks[i].scene_id, &r?)?;
        progress(i + 1, tasks.len(), out.all.frames);
        Ok::<_, ScoreError>(())
    })?;
    if delivered != tasks.len() {
        return Err(ScoreError::Layout(format!(
            "{delivered} of {} episodes were scored (no model copies were given)",
            tasks.len()
        )));
    }
    Ok(out)
}

/// Name of the occupancy reference row of the paired differences.
pub const OCCUPANCY_REFERENCE: &str = "Multi-view Depth Proj.";
/// Name of the semantic reference row of the paired differences.
pub const SEMANTIC_REFERENCE: &str = "Multi-view Sem. Sensor Proj.";

/// One row against its kind's reference row (the multi-view projection of
/// the sensors), paired over the same frames and resampled by house.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RowDiff {
    /// The row.
    pub row: String,
    /// The reference row.
    pub reference: String,
    /// Occupancy or semantics.
    pub kind: Kind,
    /// Mean IoU over the scored classes: `a` the reference, `b` the row.
    pub mean_iou: l2m_runner::paired::MeanDiff,
    /// The verdict on the mean IoU.
    pub verdict: l2m_runner::Verdict,
    /// Each scored class's IoU.
    pub per_class_iou: Vec<ClassDiff>,
}

/// One class's IoU difference.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClassDiff {
    /// The class name.
    pub class: String,
    /// Its IoU: `a` the reference, `b` the row.
    #[serde(flatten)]
    pub iou: l2m_runner::paired::MeanDiff,
}

/// Every row against its kind's reference row ([`OCCUPANCY_REFERENCE`],
/// [`SEMANTIC_REFERENCE`]): the IoU differences with cluster-bootstrap
/// intervals over houses (`l2m_runner::paired::map_iou_differences`).
pub fn paired_rows(
    layout: &Layout,
    scored: &Scored,
    opts: &l2m_runner::BootstrapOptions,
) -> Result<Vec<RowDiff>, ScoreError> {
    let mut out = Vec::new();
    for (kind, reference) in [
        (Kind::Occupancy, OCCUPANCY_REFERENCE),
        (Kind::Semantic, SEMANTIC_REFERENCE),
    ] {
        let Some(ri) = layout
            .rows
            .iter()
            .position(|r| r.kind == kind && r.name == reference)
        else {
            continue;
        };
        let classes: Vec<usize> = match kind {
            Kind::Occupancy => vec![0, 1, 2],
            Kind::Semantic => l2m_core::classes::METRIC_CLASSES
                .iter()
                .map(|c| c.index())
                .collect(),
        };
        for (i, row) in layout.rows.iter().enumerate() {
            if row.kind != kind || i == ri {
                continue;
            }
            let houses: Vec<_> = scored
                .houses
                .values()
                .map(|m| (&m.m[ri], &m.m[i]))
                .collect();
            let (mean, per) = l2m_runner::paired::map_iou_differences(&houses, &classes, opts)
                .map_err(|e| ScoreError::Layout(e.to_string()))?;
            let names = scores(&scored.all.m[i], kind).per_class;
            out.push(RowDiff {
                row: row.name.clone(),
                reference: reference.to_string(),
                kind,
                verdict: l2m_runner::Verdict::of_interval(mean.ci, true),
                mean_iou: mean,
                per_class_iou: names
                    .into_iter()
                    .zip(per)
                    .map(|(c, iou)| ClassDiff { class: c.name, iou })
                    .collect(),
            });
        }
    }
    Ok(out)
}

/// The paired differences as Markdown (mean IoU in points).
pub fn paired_markdown(
    diffs: &[RowDiff],
    houses: usize,
    opts: &l2m_runner::BootstrapOptions,
) -> String {
    if diffs.is_empty() {
        return String::new();
    }
    let mut s = format!(
        "Paired against the multi-view projection of the same sensor, on the same frames: mean IoU difference (points) with its {:.0} % interval from a cluster bootstrap over {houses} houses ({} resamples, seed {}).\n\n| row | reference | IoU (%) | reference IoU (%) | difference | interval | verdict |\n|---|---|---|---|---|---|---|\n",
        100.0 * opts.level,
        opts.resamples,
        opts.seed
    );
    for d in diffs {
        let m = &d.mean_iou;
        s.push_str(&format!(
            "| {} | {} | {:.1} | {:.1} | {:+.1} | [{:+.1}, {:+.1}] | {} |\n",
            d.row,
            d.reference,
            100.0 * m.b,
            100.0 * m.a,
            100.0 * m.diff,
            100.0 * m.ci[0],
            100.0 * m.ci[1],
            d.verdict.words()
        ));
    }
    s.push('\n');
    s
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

/// The `map_metrics.json` document of a run (`models`: where the models
/// came from, as the caller describes them).
pub fn metrics_json(
    layout: &Layout,
    scored: &Scored,
    paired: &[RowDiff],
    models: Option<serde_json::Value>,
) -> serde_json::Value {
    let all = &scored.all;
    let episodes: usize = scored.episodes.values().sum();
    let houses: serde_json::Map<String, serde_json::Value> = scored
        .houses
        .iter()
        .map(|(h, m)| {
            (
                h.clone(),
                serde_json::json!({
                    "episodes": scored.episodes.get(h).copied().unwrap_or(0),
                    "frames": m.frames,
                    "confusion": m.m.iter().map(|c| &c.counts).collect::<Vec<_>>(),
                }),
            )
        })
        .collect();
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
    serde_json::json!({
        "episodes": episodes,
        "frames": all.frames,
        "crop": 64,
        "trajectories": "oracle shortest paths from each episode start to its nearest goal view point",
        "models": models,
        "methods": rows,
        "paired": paired,
        "houses": houses,
    })
}
