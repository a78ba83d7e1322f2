//! The visualisation and recording options shared by `eval`, `collect` and
//! `collect-active` (`--rrd`, `--connect`, `--ground-truth`), the episode
//! hooks of `eval` (`--record DIR`: one MCAP per episode; the rerun
//! recording), and `l2m replay` (recording to `.rrd` and PNG strips).
//!
//! Parallel episodes: every episode logs under its own `episode/<id>/`
//! prefix on the `step` timeline, so what a recording holds does not depend
//! on the worker count or the scheduling; only the order in which the
//! workers' chunks reach the file does (use `--threads 1` for a
//! byte-for-byte stable order).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result, bail};
use glam::Vec2;
use l2m_agent::{ArcOracle, SensorMapAgent};
use l2m_core::{Action, CameraIntrinsics, GoalCategory, Observation, StepOutcome};
use l2m_record::episode::MapGeometry;
use l2m_record::{Array, EpisodeMeta, EpisodeRecorder};
use l2m_runner::{Agent, EpisodeRecord, RunError};
use l2m_viz::{
    EpisodeHeader, EpisodeViz, GroundTruth, Recorder, Sink, StepObserver, StripOptions, VizOptions,
};
use l2m_world::Scene;
use l2m_world::topdown::{TopDownConfig, TopDownMaps, topdown_maps};

/// Rerun output of a command.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct VizArgs {
    /// Save a rerun recording of the run to FILE (`.rrd`; open it with
    /// `rerun FILE`). Nothing is logged without --rrd or --connect.
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Stream the run to a running rerun viewer (default address
    /// 127.0.0.1:9876; ADDR is host:port or a rerun+http:// URL).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "")]
    pub connect: Option<String>,
    /// Also log the ground truth beside the predictions: the house's
    /// top-down semantics in the map frame, the goal view points and the
    /// image labels.
    #[arg(long)]
    pub ground_truth: bool,
}

impl VizArgs {
    /// Refuses contradictory options before any work is done.
    pub fn check(&self) -> Result<()> {
        if self.rrd.is_some() && self.connect.is_some() {
            bail!("give --rrd FILE or --connect [ADDR], not both");
        }
        Ok(())
    }

    /// The recorder these options ask for (disabled without --rrd and
    /// --connect); `id` names the recording.
    pub fn recorder(&self, id: &str) -> Result<Recorder> {
        let opts = VizOptions {
            ground_truth: self.ground_truth,
        };
        let sink = match (&self.rrd, &self.connect) {
            (Some(_), Some(_)) => bail!("give --rrd FILE or --connect [ADDR], not both"),
            (Some(f), None) => {
                if let Some(d) = f.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(d)
                        .with_context(|| format!("creating {}", d.display()))?;
                }
                Sink::File(f.clone())
            }
            (None, Some(a)) => Sink::Connect((!a.is_empty()).then(|| a.clone())),
            (None, None) => return Ok(Recorder::disabled()),
        };
        let rec = Recorder::open(&sink, id, opts)?;
        match &sink {
            Sink::File(f) => eprintln!("[viz] rerun recording: {}", f.display()),
            Sink::Connect(a) => eprintln!(
                "[viz] streaming to the rerun viewer at {}",
                Sink::connect_url(a.as_deref())
            ),
        }
        Ok(rec)
    }
}

/// Ground-truth top-down semantics of `maps` resampled into the global map
/// of `frame`: `[1, N, N]` class indices (void outside the house).
pub fn gt_semantic_in_map(maps: &TopDownMaps, frame: &l2m_map::MapFrame) -> Array<f32> {
    let n = frame.size();
    let mut data = vec![0.0f32; n * n];
    for r in 0..n {
        for c in 0..n {
            let p = frame.cell_to_world(r as i64, c as i64);
            if let Some(k) = maps.semantic_at(p) {
                data[r * n + c] = k.index() as f32;
            }
        }
    }
    Array::new(vec![1, n, n], data).expect("n x n values")
}

/// The view points inside the map, as cells.
pub fn view_point_cells(points: &[Vec2], frame: &l2m_map::MapFrame) -> Vec<[usize; 2]> {
    let n = frame.size() as i64;
    points
        .iter()
        .map(|&p| frame.world_to_cell(p))
        .filter(|&(r, c)| r >= 0 && c >= 0 && r < n && c < n)
        .map(|(r, c)| [r as usize, c as usize])
        .collect()
}

#[derive(Default)]
struct Shared {
    pending: Mutex<HashMap<String, (EpisodeRecorder, PathBuf)>>,
    written: Mutex<Vec<PathBuf>>,
    errors: Mutex<Vec<String>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// What `eval` does around each episode besides running it: the rerun
/// recording and the per-episode MCAP recordings.
pub struct EpisodeHooks {
    viz: Recorder,
    ground_truth: bool,
    record_dir: Option<PathBuf>,
    snapshot_interval: u32,
    method: String,
    first: Option<usize>,
    shared: Arc<Shared>,
}

impl EpisodeHooks {
    /// No recording at all.
    pub fn none() -> Self {
        Self {
            viz: Recorder::disabled(),
            ground_truth: false,
            record_dir: None,
            snapshot_interval: 0,
            method: String::new(),
            first: None,
            shared: Arc::default(),
        }
    }

    /// Hooks writing into `viz` and, with `record_dir`, one MCAP file per
    /// episode with map snapshots every `snapshot_interval` steps; with
    /// `ground_truth`, both carry the ground truth.
    pub fn new(
        viz: Recorder,
        ground_truth: bool,
        record_dir: Option<PathBuf>,
        snapshot_interval: u32,
        method: String,
    ) -> Result<Self> {
        if let Some(d) = &record_dir {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
        Ok(Self {
            viz,
            ground_truth,
            record_dir,
            snapshot_interval,
            method,
            first: None,
            shared: Arc::default(),
        })
    }

    /// Records only the episodes of index below `n` (the first `n` of the
    /// run); the others run unobserved.
    pub fn first_episodes(mut self, n: usize) -> Self {
        self.first = Some(n);
        self
    }

    /// True if anything is recorded.
    pub fn is_active(&self) -> bool {
        self.viz.is_enabled() || self.record_dir.is_some()
    }

    /// True if episode `index` is recorded.
    pub fn records(&self, index: usize) -> bool {
        self.is_active() && self.first.is_none_or(|n| index < n)
    }

    /// True if ground truth is shown beside the predictions.
    pub fn ground_truth(&self) -> bool {
        self.ground_truth && self.is_active()
    }

    /// The MCAP file of episode `index` (`<index:04>_<id>.mcap`).
    pub fn record_path(dir: &Path, index: usize, id: &str) -> PathBuf {
        dir.join(format!("{index:04}_{}.mcap", l2m_viz::safe_id(id)))
    }

    /// Wraps the agent of episode `index` so that its steps are recorded.
    #[allow(clippy::too_many_arguments)]
    pub fn wrap(
        &self,
        index: usize,
        id: &str,
        scene: &Scene,
        view_points: &[Vec2],
        oracle: ArcOracle,
        agent: SensorMapAgent<'static>,
        camera: CameraIntrinsics,
    ) -> ObservedAgent {
        let gt = self.ground_truth;
        ObservedAgent {
            inner: agent,
            observer: StepObserver::disabled(),
            viz: Some(self.viz.episode(id)),
            shared: self.shared.clone(),
            id: id.to_string(),
            index,
            scene_id: scene.name.clone(),
            topdown: gt.then(|| topdown_maps(scene, &TopDownConfig::default())),
            view_points: view_points.to_vec(),
            oracle,
            camera,
            method: self.method.clone(),
            record: self
                .record_dir
                .as_ref()
                .map(|d| Self::record_path(d, index, id)),
            snapshot_interval: self.snapshot_interval,
        }
    }

    /// Finishes the episode recording of `result`'s episode with its record
    /// (called from the runner's progress callback).
    pub fn finish(&self, result: &Result<EpisodeRecord, RunError>) {
        let (id, record) = match result {
            Ok(r) => (
                Some(r.id.clone()),
                serde_json::to_value(r).expect("episode records serialise"),
            ),
            Err(e) => {
                let id = match e {
                    RunError::Env { id, .. }
                    | RunError::NoDistance { id, .. }
                    | RunError::Setup { id, .. } => Some(id.clone()),
                    _ => None,
                };
                (id, serde_json::json!({ "error": e.to_string() }))
            }
        };
        let Some(id) = id else { return };
        let Some((rec, path)) = lock(&self.shared.pending).remove(&id) else {
            return;
        };
        match rec.finish(&record) {
            Ok(_) => lock(&self.shared.written).push(path),
            Err(e) => lock(&self.shared.errors).push(format!("episode {id}: {e}")),
        }
    }

    /// Finishes what is left, flushes the rerun recording and reports the
    /// recordings written; fails if any recording failed.
    pub fn close(self) -> Result<Vec<PathBuf>> {
        let leftover: Vec<(String, (EpisodeRecorder, PathBuf))> =
            lock(&self.shared.pending).drain().collect();
        for (id, (rec, path)) in leftover {
            let record = serde_json::json!({ "error": "the episode did not finish" });
            match rec.finish(&record) {
                Ok(_) => lock(&self.shared.written).push(path),
                Err(e) => lock(&self.shared.errors).push(format!("episode {id}: {e}")),
            }
        }
        self.viz.flush()?;
        let errors = std::mem::take(&mut *lock(&self.shared.errors));
        if !errors.is_empty() {
            bail!("recording failed:\n  {}", errors.join("\n  "));
        }
        let mut written = std::mem::take(&mut *lock(&self.shared.written));
        written.sort();
        Ok(written)
    }
}

/// An agent whose steps go to the episode hooks; see [`EpisodeHooks::wrap`].
pub struct ObservedAgent {
    inner: SensorMapAgent<'static>,
    observer: StepObserver,
    viz: Option<EpisodeViz>,
    shared: Arc<Shared>,
    id: String,
    index: usize,
    scene_id: String,
    topdown: Option<TopDownMaps>,
    view_points: Vec<Vec2>,
    oracle: ArcOracle,
    camera: CameraIntrinsics,
    method: String,
    record: Option<PathBuf>,
    snapshot_interval: u32,
}

impl ObservedAgent {
    fn error(&self, e: impl std::fmt::Display) {
        lock(&self.shared.errors).push(format!("episode {}: {e}", self.id));
    }
}

impl Agent for ObservedAgent {
    fn reset(&mut self, obs: &Observation, target: GoalCategory, seed: u64) {
        self.inner.reset(obs, target, seed);
        let map = self.inner.map().expect("reset made the map");
        let frame = *map.frame();
        let gt_on = self.topdown.is_some();
        let header = EpisodeHeader {
            episode_id: self.id.clone(),
            scene: self.scene_id.clone(),
            target: target.semantic().name().to_string(),
            target_index: target.semantic().index(),
            camera: self.camera,
            start: obs.pose,
            map_size: map.size(),
            map_cell: map.config().cell,
            method: self.method.clone(),
            gt_view_points: if gt_on {
                view_point_cells(&self.view_points, &frame)
            } else {
                Vec::new()
            },
        };
        let gt = GroundTruth {
            semantic: self.topdown.as_ref().map(|t| gt_semantic_in_map(t, &frame)),
            view_points: header.gt_view_points.clone(),
        };
        let mcap = match &self.record {
            Some(path) => {
                let meta = EpisodeMeta {
                    episode_index: self.index as u64,
                    snapshot_interval: self.snapshot_interval,
                    params: header.to_json(),
                    camera: Some(self.camera),
                    map: Some(MapGeometry {
                        start: header.start,
                        size: header.map_size,
                        cell: header.map_cell,
                    }),
                };
                match EpisodeRecorder::create(path, meta) {
                    Ok(r) => Some(r),
                    Err(e) => {
                        self.error(e);
                        None
                    }
                }
            }
            None => None,
        };
        let viz = self.viz.take().unwrap_or_default();
        self.observer = StepObserver::new(viz, mcap, Some(self.oracle.clone()));
        if let Err(e) = self.observer.begin(&header, &gt) {
            self.error(e);
        }
    }

    fn act(&mut self, obs: &Observation) -> Action {
        let a = self.inner.act(obs);
        self.observer.after_act(obs, a, &self.inner);
        a
    }

    fn notify(&mut self, outcome: &StepOutcome) {
        self.inner.notify(outcome);
    }
}

impl Drop for ObservedAgent {
    fn drop(&mut self) {
        self.observer.finish_maps(&self.inner);
        if let Some(e) = self.observer.take_error() {
            self.error(e);
        }
        if let (Some(rec), Some(path)) = (self.observer.take_recording(), self.record.take()) {
            lock(&self.shared.pending).insert(self.id.clone(), (rec, path));
        }
    }
}

/// Turn an episode recording (`eval --record`) into a rerun recording and
/// / or a PNG figure strip, without running any model.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The episode recording (`.mcap`, written by `eval --record DIR`).
    file: PathBuf,
    /// Write the rerun recording to OUT (`.rrd`).
    #[arg(long, value_name = "OUT")]
    rrd: Option<PathBuf>,
    /// Write the figure strip (rows: RGB, egocentric prediction, global
    /// prediction, target uncertainty) into DIR as `<episode>.png`.
    #[arg(long, value_name = "DIR")]
    png: Option<PathBuf>,
    /// Columns (snapshot steps, evenly spaced) of the strip.
    #[arg(long, default_value_t = 6)]
    columns: usize,
    /// Side of a strip tile, pixels.
    #[arg(long, default_value_t = 192)]
    tile: usize,
    /// Show the recorded ground truth in the rerun recording.
    #[arg(long)]
    ground_truth: bool,
}

impl ReplayArgs {
    pub fn run(self) -> Result<()> {
        if self.rrd.is_none() && self.png.is_none() {
            bail!("nothing to do: give --rrd OUT.rrd and / or --png DIR");
        }
        if !self.file.is_file() {
            bail!(
                "{}: no such episode recording (expected an .mcap file written by `l2m eval --record DIR`)",
                self.file.display()
            );
        }
        if let Some(out) = &self.rrd {
            // The recorder writes under a temporary name beside OUT and
            // renames it at its flush, so an error never truncates OUT.
            let args = VizArgs {
                rrd: Some(out.clone()),
                connect: None,
                ground_truth: self.ground_truth,
            };
            let id = format!(
                "l2m-replay-{}",
                self.file
                    .file_stem()
                    .map(|s| s.to_string_lossy().to_string())
                    .unwrap_or_default()
            );
            // The recording is finished (its footer written) when `rec`
            // goes out of scope at the end of this block.
            let r = {
                let rec = args.recorder(&id)?;
                let r = l2m_viz::replay_to_rerun(&self.file, &rec)
                    .with_context(|| format!("replaying {}", self.file.display()))?;
                rec.flush()?;
                r
            };
            eprintln!(
                "[replay] {}: episode {}, {} steps ({} with map snapshots) -> {}",
                self.file.display(),
                r.header.episode_id,
                r.steps,
                r.snapshot_steps,
                out.display()
            );
        }
        if let Some(dir) = &self.png {
            let f = l2m_viz::write_strip(
                &self.file,
                dir,
                StripOptions {
                    columns: self.columns,
                    tile: self.tile,
                },
            )
            .with_context(|| format!("drawing the strip of {}", self.file.display()))?;
            eprintln!("[replay] figure strip: {}", f.display());
        }
        Ok(())
    }
}
