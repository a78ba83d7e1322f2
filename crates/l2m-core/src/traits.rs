//! The narrow traits that join the crates.
//!
//! A robot implements [`Environment`]; everything else in l2m (projection,
//! mapping, prediction, goal selection, planning) works through it. The
//! [`Oracle`] is only for metrics and the oracle ablations (OracleStop,
//! GtPath); agents never see it.

use glam::Vec2;

use crate::camera::CameraIntrinsics;
use crate::geometry::Pose2;
use crate::obs::{Action, Observation, StepOutcome};

/// Errors an environment reports.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The requested start pose is not navigable.
    #[error("start pose ({x:.2}, {y:.2}) is not navigable: {reason}")]
    InvalidStart {
        /// East, metres.
        x: f32,
        /// North, metres.
        y: f32,
        /// Why.
        reason: String,
    },
    /// `step` or `observe` called before `reset`, or after STOP.
    #[error("environment is not running: {0}")]
    NotRunning(String),
    /// Any other failure of the sensor or simulator.
    #[error("environment failure: {0}")]
    Other(String),
}

/// A world the agent acts in: a simulator or a robot.
pub trait Environment {
    /// The camera the observations come from.
    fn camera(&self) -> CameraIntrinsics;

    /// Places the agent at `start` and returns the first observation.
    fn reset(&mut self, start: Pose2) -> Result<Observation, EnvError>;

    /// Executes one action.
    fn step(&mut self, action: Action) -> Result<StepOutcome, EnvError>;

    /// Senses at the current pose.
    fn observe(&mut self) -> Result<Observation, EnvError>;

    /// The current pose.
    fn pose(&self) -> Pose2;
}

/// Privileged knowledge of the true scene, for metrics and oracle ablations.
pub trait Oracle {
    /// Geodesic distance (metres) from `p` to the nearest goal view point of
    /// the current episode, or `None` if unreachable.
    fn distance_to_goal(&self, p: Vec2) -> Option<f32>;

    /// Geodesic distance between two points on the true navigable grid.
    fn geodesic(&self, from: Vec2, to: Vec2) -> Option<f32>;

    /// The next action along the true shortest path from `pose` toward `goal`
    /// (GtPath), or `None` if unreachable; `Some(Action::Stop)` once there.
    fn shortest_path_action(&self, pose: &Pose2, goal: Vec2) -> Option<Action>;

    /// The success distance (metres) to a goal view point.
    fn success_distance(&self) -> f32;
}
