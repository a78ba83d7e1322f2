//! `l2m-agent`: the modular ObjectNav agent: projection → global map → goal
//! policy → local policy; implements [`l2m_core::Agent`].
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
//! implementing [`SemanticSource`] (`l2m-core`'s trait): `l2m-ensemble`'s
//! `LearnedSource` is the L2M segmenter and ensemble.
//! [`GoalKind::Uncertainty`] selects goals by L2M's upper/lower confidence
//! bounds and [`GoalKind::Active`] by the active-training disagreement
//! objectives (`l2m-active`). The agent shows each step as an
//! `l2m_core::StepFrame` through `l2m_core::FrameSource`.
//!
//! Dependency rule: depends on `l2m-core`, `l2m-projection`, `l2m-map`,
//! `l2m-policy` and `l2m-active` (plus `glam`, `thiserror`): no neural
//! network, model file or recording crate, so a robot that only uses the
//! sensor-projection map builds none of them. Never on the simulator
//! (`l2m-world` is only a dev-dependency for the end-to-end tests and the
//! step benchmark), so a robot's own `Environment` can drive it.

pub mod agent;
pub mod error;
pub mod oracle;

pub use agent::{
    ActiveGoal, ActiveGoalConfig, AgentStats, ExploredMask, FrameOutputs, GoalKind, LocalKind,
    MapAgentConfig, SemanticMode, SensorMapAgent, SharedUncertainty, StepTimings,
};
pub use error::AgentError;
pub use l2m_core::{SemanticFrame, SemanticInput, SemanticSource};
pub use l2m_projection::SensorProjection;
pub use oracle::{ArcOracle, SharedGtPath, SharedOracle};
