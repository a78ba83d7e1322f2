//! Typed errors of the crate.

use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong in `l2m-ensemble`.
#[derive(Debug, Error)]
pub enum EnsembleError {
    /// An error of the network library (shapes, checkpoint tensors, devices).
    #[error(transparent)]
    Nn(#[from] l2m_nn::NnError),
    /// A model behind a core trait failed with an error that is not ours.
    #[error(transparent)]
    Model(l2m_core::BoxError),
    /// Writing a file failed.
    #[error(transparent)]
    Write(#[from] l2m_core::fsio::WriteError),
    /// An error reading or writing a dataset file.
    #[error(transparent)]
    Record(#[from] l2m_record::Error),
    /// The ground projection failed.
    #[error("projection of frame {what}: {message}")]
    Projection {
        /// Which frame.
        what: String,
        /// The projection error.
        message: String,
    },
    /// The segmentation input `s_t` could not be made.
    #[error(transparent)]
    Segmentation(#[from] l2m_projection::SegmentationError),
    /// An operating-system I/O error on `path`.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// What we were doing.
        action: &'static str,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A manifest or checkpoint file is malformed.
    #[error("{path}: {message}")]
    BadFile {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong and what was expected.
        message: String,
    },
    /// Two shapes that must agree do not.
    #[error("{what}: expected shape {expected:?}, got {got:?}")]
    Shape {
        /// Which input.
        what: String,
        /// The shape required.
        expected: Vec<usize>,
        /// The shape found.
        got: Vec<usize>,
    },
    /// An argument is out of range.
    #[error("invalid argument: {0}")]
    Invalid(String),
}

impl EnsembleError {
    pub(crate) fn io(
        path: impl Into<PathBuf>,
        action: &'static str,
        source: std::io::Error,
    ) -> Self {
        Self::Io {
            path: path.into(),
            action,
            source,
        }
    }
    pub(crate) fn bad(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::BadFile {
            path: path.into(),
            message: message.into(),
        }
    }
}

/// Result alias.
pub type Result<T> = std::result::Result<T, EnsembleError>;

impl From<l2m_core::ModelError> for EnsembleError {
    /// Our own errors come back unwrapped; others are kept as the source.
    fn from(e: l2m_core::ModelError) -> Self {
        match e.downcast::<EnsembleError>() {
            Ok(ours) => ours,
            Err(other) => EnsembleError::Model(other.0),
        }
    }
}
