//! [`StepObserver`]: what an episode loop calls after each agent step to
//! feed a rerun recording ([`EpisodeViz`]) and an episode recording
//! ([`EpisodeRecorder`], one MCAP file per episode). The disabled observer
//! holds no buffers and returns at the first branch, so an agent loop that
//! always calls it pays nothing when nothing listens (measured by
//! `cargo bench -p l2m-viz --bench observer`).

use l2m_core::{Action, ArcOracle, EgoGrid, FrameSource, Observation, Pose2, StepFrame};
use l2m_record::episode::{GridPlacement, frames};
use l2m_record::{Array, EpisodeRecorder, StepRecord};

use crate::capture::{capture_maps, step_extra};
use crate::error::Result;
use crate::frame::{EpisodeHeader, GroundTruth, MapSet, VizStep, maps};
use crate::recorder::EpisodeViz;

/// Where map snapshot `name` lies, for its `foxglove.Grid`: the global and
/// ground-truth maps (`global/`, `gt/`) in the `map` frame, on the grid of
/// the episode's first pose; the egocentric crops (`ego/`) in `base_link`;
/// image-space layers and square-less arrays are not placed.
fn placement(name: &str, a: &Array<f32>, map_frame: Option<(Pose2, f32)>) -> Option<GridPlacement> {
    let (start, cell) = map_frame?;
    let &[_, h, w] = a.shape() else {
        return None;
    };
    if h != w || h == 0 {
        return None;
    }
    let (frame, pose) = if name.starts_with("global/") || name.starts_with("gt/") {
        (frames::MAP, start)
    } else if name.starts_with("ego/") {
        (frames::BASE, Pose2::new(0.0, 0.0, 0.0))
    } else {
        return None;
    };
    let grid = EgoGrid::new(h, cell);
    let at = |r: i64, c: i64| {
        let p = grid.cell_to_world(&pose, r, c);
        [f64::from(p.x), f64::from(p.y)]
    };
    // The steps over the whole side, so that the f32 positions' rounding
    // is spread over it.
    let n = (h - 1).max(1) as i64;
    let (o, c1, r1) = (at(0, 0), at(0, n), at(n, 0));
    let step = |p: [f64; 2]| [(p[0] - o[0]) / n as f64, (p[1] - o[1]) / n as f64];
    Some(GridPlacement {
        frame_id: frame.into(),
        origin: o,
        col_step: step(c1),
        row_step: step(r1),
    })
}

/// Feeds the rerun visualiser and the episode recorder of one episode.
#[derive(Default)]
pub struct StepObserver {
    viz: EpisodeViz,
    mcap: Option<EpisodeRecorder>,
    oracle: Option<ArcOracle>,
    maps: MapSet,
    gt_semantic: Option<Array<f32>>,
    /// The global map's first pose and cell size (from the header).
    map_frame: Option<(Pose2, f32)>,
    last_step: Option<u32>,
    last_snapshot: Option<u32>,
    error: Option<String>,
}

impl StepObserver {
    /// Observes nothing.
    pub fn disabled() -> Self {
        Self::default()
    }

    /// Observes into `viz` (possibly disabled) and `mcap` (if any);
    /// `oracle` gives the distance to the goal for the scalar series.
    pub fn new(viz: EpisodeViz, mcap: Option<EpisodeRecorder>, oracle: Option<ArcOracle>) -> Self {
        Self {
            viz,
            mcap,
            oracle,
            ..Self::default()
        }
    }

    /// True if anything listens.
    #[inline]
    pub fn is_active(&self) -> bool {
        self.viz.is_enabled() || self.mcap.is_some()
    }

    /// Starts the episode: the static entities of the visualiser; the
    /// ground-truth top-down map, if given, goes into the recording's
    /// step-0 snapshot.
    pub fn begin(&mut self, header: &EpisodeHeader, gt: &GroundTruth) -> Result<()> {
        if !self.is_active() {
            return Ok(());
        }
        self.gt_semantic = gt.semantic.clone();
        self.map_frame = Some((header.start, header.map_cell));
        self.viz.begin(header, gt)
    }

    /// After `agent` chose `action` for `obs`. Errors are kept (the first
    /// one, see [`take_error`](Self::take_error)) so the agent loop goes on.
    #[inline]
    pub fn after_act(&mut self, obs: &Observation, action: Action, agent: &dyn FrameSource) {
        if !self.is_active() {
            return;
        }
        let Some(frame) = agent.step_frame() else {
            return;
        };
        if let Err(e) = self.observe(&frame.with_step(obs, action), obs, Some(action)) {
            self.error.get_or_insert_with(|| e.to_string());
        }
    }

    /// After `agent` integrated `obs` without acting (the mapping of a
    /// recorded run): the step record has no action.
    pub fn after_observe(&mut self, obs: &Observation, agent: &dyn FrameSource) {
        if !self.is_active() {
            return;
        }
        let Some(mut frame) = agent.step_frame() else {
            return;
        };
        frame.obs = Some(obs);
        if let Err(e) = self.observe(&frame, obs, None) {
            self.error.get_or_insert_with(|| e.to_string());
        }
    }

    /// Records and logs one step; `obs` and `action` are the ones attached
    /// to `snap` (taken by reference so that nothing is cloned).
    fn observe(
        &mut self,
        snap: &StepFrame<'_>,
        obs: &Observation,
        action: Option<Action>,
    ) -> Result<()> {
        let step = snap.step as u32;
        let distance = self
            .oracle
            .as_ref()
            .and_then(|o| o.distance_to_goal(snap.pose.position()));
        let extra = step_extra(snap, distance);
        let record = StepRecord {
            step,
            pose: snap.pose,
            action,
            goal_cell: snap.goal.map(|(r, c)| [r, c]),
            stop: action == Some(Action::Stop) || snap.stopped,
            extra: serde_json::to_value(&extra).expect("step extras serialise"),
        };
        let due = self.mcap.as_ref().is_some_and(|m| m.snapshot_due(step));
        if self.viz.is_enabled() || due {
            capture_maps(snap, &mut self.maps);
        }
        self.viz.log_step(&VizStep {
            record: &record,
            extra: &extra,
            rgb: &obs.rgb,
            depth: &obs.depth,
            labels: obs.semantic.as_ref(),
            maps: &self.maps,
        })?;
        if let Some(m) = self.mcap.as_mut() {
            m.record_step(&record, &obs.rgb, &obs.depth, obs.semantic.as_ref())?;
            self.last_step = Some(step);
            if due {
                self.record_maps(step)?;
            }
        }
        Ok(())
    }

    fn record_maps(&mut self, step: u32) -> Result<()> {
        let Some(m) = self.mcap.as_mut() else {
            return Ok(());
        };
        let mut list: Vec<(&str, &Array<f32>)> =
            self.maps.iter().map(|(k, v)| (k.as_str(), v)).collect();
        if self.last_snapshot.is_none()
            && let Some(gt) = &self.gt_semantic
        {
            list.push((maps::GT_SEMANTIC, gt));
        }
        let placed: Vec<(&str, &Array<f32>, Option<GridPlacement>)> = list
            .iter()
            .map(|&(name, a)| (name, a, placement(name, a, self.map_frame)))
            .collect();
        m.record_placed_maps(step, &placed)?;
        self.last_snapshot = Some(step);
        Ok(())
    }

    /// Adds a map snapshot at the last recorded step if it has none (the
    /// final state of the maps); call it once the episode is over, before
    /// [`take_recording`](Self::take_recording).
    pub fn finish_maps(&mut self, agent: &dyn FrameSource) {
        let Some(step) = self.last_step else { return };
        if self.last_snapshot == Some(step) || self.mcap.is_none() {
            return;
        }
        let Some(snap) = agent.step_frame() else {
            return;
        };
        capture_maps(&snap, &mut self.maps);
        if let Err(e) = self.record_maps(step) {
            self.error.get_or_insert_with(|| e.to_string());
        }
    }

    /// The episode recorder, to [`finish`](EpisodeRecorder::finish) with
    /// the episode record once the runner has scored the episode.
    pub fn take_recording(&mut self) -> Option<EpisodeRecorder> {
        self.mcap.take()
    }

    /// The first error met while observing, if any.
    pub fn take_error(&mut self) -> Option<String> {
        self.error.take()
    }
}
