//! Typed errors of data collection.

use l2m_core::EnvError;
use l2m_map::MapError;
use l2m_projection::ProjectionError;

/// What can go wrong while planning or collecting sequences.
#[derive(Debug, thiserror::Error)]
pub enum CollectError {
    /// A [`crate::CollectConfig`] field is out of range.
    #[error("invalid collection config: `{field}` is {found}, expected {expected}")]
    Config {
        /// The field.
        field: &'static str,
        /// Its value.
        found: String,
        /// What it must be.
        expected: String,
    },
    /// An episode's stored path cannot be replayed (for example a STOP
    /// before the end, or an action id outside 0..4).
    #[error("episode `{episode}` (scene `{scene}`): {detail}")]
    Episode {
        /// Episode id.
        episode: String,
        /// Scene name.
        scene: String,
        /// What is wrong.
        detail: String,
    },
    /// The simulator refused a reset, step or observation.
    #[error("sequence {sequence_id} (scene `{scene}`): simulator: {source}")]
    Env {
        /// The sequence being collected.
        sequence_id: u64,
        /// Scene name.
        scene: String,
        /// The simulator's error.
        #[source]
        source: EnvError,
    },
    /// A projection failed (wrong image shapes).
    #[error("sequence {sequence_id} (scene `{scene}`): projection: {source}")]
    Projection {
        /// The sequence being collected.
        sequence_id: u64,
        /// Scene name.
        scene: String,
        /// The projection's error.
        #[source]
        source: ProjectionError,
    },
    /// The global map rejected a configuration or a crop.
    #[error("sequence {sequence_id}: global map: {source}")]
    Map {
        /// The sequence being collected.
        sequence_id: u64,
        /// The map's error.
        #[source]
        source: MapError,
    },
    /// The renderer produced an observation without the semantic labels the
    /// dataset needs, or of an unexpected size.
    #[error("sequence {sequence_id} (scene `{scene}`): observation: {detail}")]
    Observation {
        /// The sequence being collected.
        sequence_id: u64,
        /// Scene name.
        scene: String,
        /// What is wrong.
        detail: String,
    },
    /// Writing the dataset failed.
    #[error(transparent)]
    Record(#[from] l2m_record::Error),
    /// A worker thread panicked.
    #[error("collection worker panicked: {0}")]
    Worker(String),
}

/// Result alias of this crate.
pub type Result<T, E = CollectError> = std::result::Result<T, E>;
