//! `l2m-agent`: the modular ObjectNav agent: projection → global map → goal
//! policy → local policy; implements [`l2m_runner::Agent`].
//!
//! Each step follows reference section 5.6: the depth image is projected
//! into a single-frame occupancy grid (`l2m-projection`) and Bayes-registered
//! into the episode's global map (`l2m-map`); a [`SemanticSource`] turns the
//! observation into a 27-class egocentric distribution (by default the
//! ground projection of the simulator's semantic sensor, the paper's "Sem.
//! Sensor Proj." baselines) that is accumulated over steps (multi-view) or
//! kept for the current frame only (single view); the map's channel-major
//! slices form the [`l2m_policy::MapView`] that the [`l2m_policy::Navigator`]
//! reads (goal selection every 20 steps, the stop rule, one grid-planner or
//! random action). A learned map predictor replaces the sensor projection by
//! implementing [`SemanticSource`].
//!
//! [`LearnedSource`] is that predictor: the L2M segmenter and ensemble
//! (`l2m-ensemble`); [`GoalKind::Uncertainty`] selects goals by L2M's
//! upper/lower confidence bounds and [`GoalKind::Active`] by the
//! active-training disagreement objectives (`l2m-active`).
//! [`SensorMapAgent::snapshot`] exposes each step for visualisation.
//!
//! Dependency rule: depends on `l2m-core`, `l2m-projection`, `l2m-map`,
//! `l2m-policy`, `l2m-runner`, `l2m-ensemble`, `l2m-nn` and `l2m-active`
//! (plus `glam`, `thiserror`); never on the
//! simulator (`l2m-world` is only a dev-dependency for the end-to-end tests
//! and the step benchmark), so a robot's own `Environment` can drive it.

pub mod agent;
pub mod error;
pub mod learned;
pub mod oracle;
pub mod source;

pub use agent::{
    ActiveGoal, ActiveGoalConfig, AgentStats, ExploredMask, FrameOutputs, GoalKind, LocalKind,
    MapAgentConfig, SemanticMode, SensorMapAgent, SharedUncertainty, StepSnapshot, StepTimings,
};
pub use error::AgentError;
pub use learned::LearnedSource;
pub use oracle::{ArcOracle, SharedGtPath, SharedOracle};
pub use source::{SemanticFrame, SemanticInput, SemanticSource, SensorProjection, resize_labels};
