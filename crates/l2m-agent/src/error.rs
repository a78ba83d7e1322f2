//! Errors of the agent.

use l2m_core::SourceError;
use l2m_map::MapError;
use l2m_projection::ProjectionError;

/// What went wrong in one step of the agent's pipeline.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// Projecting an observation failed (bad depth or label image).
    #[error("projection of the {what} at step {step}: {source}")]
    Projection {
        /// Which projection (`depth`, `semantic sensor`).
        what: &'static str,
        /// The agent step.
        step: usize,
        /// The projection's error.
        #[source]
        source: ProjectionError,
    },
    /// Registering a crop into the global map failed (shape mismatch).
    #[error("registration of the {what} crop at step {step}: {source}")]
    Map {
        /// Which layer (`occupancy`, `semantic`, `uncertainty`).
        what: &'static str,
        /// The agent step.
        step: usize,
        /// The map's error.
        #[source]
        source: MapError,
    },
    /// The semantic source could not give a frame (missing sensor, wrong
    /// shape, failed projection or model).
    #[error(transparent)]
    Source(#[from] SourceError),
    /// The agent left the global map (its cell is outside the grid).
    #[error("step {step}: the agent at ({x:.2}, {y:.2}) is outside the {size} x {size} global map")]
    OutsideMap {
        /// East, metres.
        x: f32,
        /// North, metres.
        y: f32,
        /// Map side, cells.
        size: usize,
        /// The agent step.
        step: usize,
    },
    /// An invalid agent configuration.
    #[error("invalid agent config: field `{field}`: {message}")]
    Config {
        /// The field.
        field: &'static str,
        /// What was expected.
        message: String,
    },
}
