//! Sharing one episode's oracle between the runner (metrics, OracleStop)
//! and the agent (GtPath).
//!
//! [`l2m_policy::GtPath`] borrows its oracle, but the runner owns the oracle
//! of an episode as a box built by the episode factory, so the agent cannot
//! borrow it. Here the oracle lives in an [`Arc`]: [`SharedOracle`] hands it
//! to the runner and [`SharedGtPath`] drives the agent with it.

#[cfg(doc)]
use std::sync::Arc;

use glam::Vec2;
use l2m_core::{Action, Oracle, Pose2, StepOutcome};
use l2m_map::MapFrame;
use l2m_policy::{Cell, LocalPolicy, MapView, PlanError};

pub use l2m_core::ArcOracle;

/// An [`Oracle`] that forwards to a shared one (give it to the runner's
/// `EpisodeParts` while the agent holds a clone of the same [`Arc`]).
#[derive(Clone)]
pub struct SharedOracle(pub ArcOracle);

impl Oracle for SharedOracle {
    fn distance_to_goal(&self, p: Vec2) -> Option<f32> {
        self.0.distance_to_goal(p)
    }

    fn geodesic(&self, from: Vec2, to: Vec2) -> Option<f32> {
        self.0.geodesic(from, to)
    }

    fn shortest_path_action(&self, pose: &Pose2, goal: Vec2) -> Option<Action> {
        self.0.shortest_path_action(pose, goal)
    }

    fn success_distance(&self) -> f32 {
        self.0.success_distance()
    }
}

/// GtPath (the error analysis ablation): follows the true shortest path to
/// the world point of the chosen goal cell, with the same behaviour as
/// [`l2m_policy::GtPath`] but owning a shared oracle. Goal cells are
/// converted with the global map's [`MapFrame`].
pub struct SharedGtPath {
    oracle: ArcOracle,
    frame: MapFrame,
    pose: Pose2,
}

impl SharedGtPath {
    /// A GtPath policy for a map laid out in `frame`.
    pub fn new(oracle: ArcOracle, frame: MapFrame) -> Self {
        Self {
            oracle,
            pose: frame.start,
            frame,
        }
    }

    /// The world point of a goal cell (its centre).
    pub fn goal_point(&self, goal: Cell) -> Vec2 {
        self.frame.cell_to_world(goal.0 as i64, goal.1 as i64)
    }
}

impl LocalPolicy for SharedGtPath {
    fn reset(&mut self, start: &Pose2) {
        self.pose = *start;
    }

    fn act(&mut self, map: &MapView, goal: Cell) -> Result<Action, PlanError> {
        l2m_policy::gt_path_action(&*self.oracle, &self.pose, self.goal_point(goal), map, goal)
    }

    fn notify(&mut self, outcome: &StepOutcome) {
        self.pose = outcome.pose;
    }
}
