//! Typed errors of the visualiser, the observer and replay.

use std::path::PathBuf;

/// What can go wrong while logging, recording or replaying.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    /// A rerun recording was asked for from a build without the rerun SDK.
    #[error(
        "{target}: this l2m was built without rerun; `cargo xtask` builds it with rerun when the command asks for a recording (--rrd, --connect, replay --rrd), or build it with `--features rerun`"
    )]
    NoRerun {
        /// The file or address asked for.
        target: String,
    },
    /// The rerun sink (file, gRPC connection, memory) could not be set up.
    #[cfg(feature = "rerun")]
    #[error("{target}: cannot open the rerun sink: {source}")]
    Sink {
        /// The file or address.
        target: String,
        /// The SDK's error.
        #[source]
        source: re_sdk::RecordingStreamError,
    },
    /// Flushing the rerun sink failed.
    #[error("{target}: flushing the rerun recording failed: {message}")]
    Flush {
        /// The file or address.
        target: String,
        /// What the SDK said.
        message: String,
    },
    /// Reading or writing an episode recording (MCAP) failed.
    #[error(transparent)]
    Record(#[from] l2m_record::Error),
    /// An episode recording holds something this build cannot show.
    #[error("{path}: {detail}")]
    Content {
        /// The recording.
        path: PathBuf,
        /// What was expected and what was found.
        detail: String,
    },
    /// Writing a figure strip failed.
    #[error("{path}: cannot write the PNG figure strip: {detail}")]
    Png {
        /// The PNG file.
        path: PathBuf,
        /// The I/O or encoder error.
        detail: String,
    },
    /// A value handed to the visualiser has the wrong shape.
    #[error("{what}: expected {expected}, got {found}")]
    Shape {
        /// Which input.
        what: String,
        /// The shape expected.
        expected: String,
        /// The shape given.
        found: String,
    },
}

/// Shorthand.
pub type Result<T, E = VizError> = std::result::Result<T, E>;
