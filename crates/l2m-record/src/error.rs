//! The typed errors of this crate.

use std::path::PathBuf;

/// Everything that can go wrong while writing or reading l2m MCAP files.
///
/// Every variant that concerns a file names it; shape and field errors name
/// the field and say what was expected.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An operating-system I/O error on `path`.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// What we were doing ("creating", "renaming to ...", ...).
        action: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic bytes.
    #[error("{path}: not an MCAP file (the first 8 bytes are not the MCAP magic)")]
    NotMcap {
        /// The file concerned.
        path: PathBuf,
    },
    /// The file is truncated or was never finished by its writer.
    #[error(
        "{path}: truncated or incomplete MCAP file ({detail}); it was probably not finished by its writer or was cut short"
    )]
    Truncated {
        /// The file concerned.
        path: PathBuf,
        /// What is missing.
        detail: String,
    },
    /// The `mcap` crate reported an error while reading or writing `path`.
    #[error("{path}: MCAP error while {action}: {source}")]
    Mcap {
        /// The file concerned.
        path: PathBuf,
        /// What we were doing.
        action: String,
        /// The underlying error.
        source: mcap::McapError,
    },
    /// The file is a complete MCAP file but not of the expected l2m kind.
    #[error("{path}: not an l2m {expected} file: {detail}")]
    WrongKind {
        /// The file concerned.
        path: PathBuf,
        /// `dataset` or `episode`.
        expected: &'static str,
        /// Why.
        detail: String,
    },
    /// The file's l2m format version is not the one this build reads.
    #[error(
        "{path}: unsupported {kind} format version {found} (this build reads version {expected})"
    )]
    UnsupportedVersion {
        /// The file concerned.
        path: PathBuf,
        /// `l2m.dataset` or `l2m.episode`.
        kind: &'static str,
        /// The version stored in the file.
        found: String,
        /// The version this build reads.
        expected: u32,
    },
    /// A metadata field is missing or malformed.
    #[error("{path}: metadata record `{record}` field `{field}`: {detail}")]
    Metadata {
        /// The file concerned.
        path: PathBuf,
        /// The metadata record name.
        record: &'static str,
        /// The field.
        field: String,
        /// What is wrong.
        detail: String,
    },
    /// A message's payload is malformed, or the messages are inconsistent.
    #[error("{path}: corrupt data on `{topic}`: {detail}")]
    Corrupt {
        /// The file concerned.
        path: PathBuf,
        /// The channel topic.
        topic: String,
        /// What is wrong.
        detail: String,
    },
    /// A recorded run lacks a topic it needs.
    #[error("{path}: no `{topic}` topic for {role}; the file has: {present}")]
    MissingTopic {
        /// The file concerned.
        path: PathBuf,
        /// The topic looked for.
        topic: String,
        /// What it was for.
        role: String,
        /// The topics present, with schemas and counts.
        present: String,
    },
    /// A topic's schema, pixel encoding or sizes are not what this build
    /// reads (a recorded run's stream that cannot be used as it is).
    #[error("{path}: topic `{topic}`: {detail}")]
    Topic {
        /// The file concerned.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// What is not supported, and what is.
        detail: String,
    },
    /// The camera's frame cannot be placed in the world frame.
    #[error("{path}: {detail}")]
    NoTransform {
        /// The file concerned.
        path: PathBuf,
        /// Which frames, and which exist.
        detail: String,
    },
    /// A value given to a writer has the wrong shape.
    #[error("field `{field}`: expected shape {expected}, got {found}")]
    Shape {
        /// The field, e.g. `occ_accum`.
        field: String,
        /// The expected shape.
        expected: String,
        /// The shape given.
        found: String,
    },
    /// A value given to a writer is invalid (ordering, ids, non-finite numbers).
    #[error("invalid {what}: {detail}")]
    Invalid {
        /// What was being written.
        what: String,
        /// What is wrong.
        detail: String,
    },
    /// A `--shard i/n` string could not be parsed.
    #[error("invalid shard `{input}`: {detail} (expected `i/n` with 0 <= i < n, e.g. `0/4`)")]
    Shard {
        /// The string given.
        input: String,
        /// What is wrong.
        detail: String,
    },
    /// Shard files cannot be merged.
    #[error("cannot merge shards: {detail}")]
    Merge {
        /// Why.
        detail: String,
    },
}

/// This crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn io(
        path: impl Into<PathBuf>,
        action: impl Into<String>,
        source: std::io::Error,
    ) -> Self {
        Self::Io {
            path: path.into(),
            action: action.into(),
            source,
        }
    }

    pub(crate) fn mcap(
        path: impl Into<PathBuf>,
        action: impl Into<String>,
        source: mcap::McapError,
    ) -> Self {
        Self::Mcap {
            path: path.into(),
            action: action.into(),
            source,
        }
    }

    pub(crate) fn invalid(what: impl Into<String>, detail: impl Into<String>) -> Self {
        Self::Invalid {
            what: what.into(),
            detail: detail.into(),
        }
    }
}
