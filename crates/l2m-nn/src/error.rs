//! Typed errors of the crate.

use thiserror::Error;

/// Everything that can go wrong in `l2m-nn`.
#[derive(Debug, Error)]
pub enum NnError {
    /// Two shapes that must agree do not.
    #[error("shape mismatch in {what}: expected {expected:?}, got {got:?}")]
    Shape {
        /// Which operand or tensor.
        what: String,
        /// The shape that was required.
        expected: Vec<usize>,
        /// The shape that was found.
        got: Vec<usize>,
    },
    /// A tensor's element count does not match its shape.
    #[error("tensor {what}: shape {shape:?} needs {expected} elements, data has {got}")]
    DataLength {
        /// Which tensor.
        what: String,
        /// The declared shape.
        shape: Vec<usize>,
        /// Product of the shape.
        expected: usize,
        /// Length of the data.
        got: usize,
    },
    /// An argument is out of its valid range.
    #[error("invalid argument: {0}")]
    Invalid(String),
    /// A checkpoint tensor holds NaN or an infinity (a diverged or corrupted
    /// model).
    #[error(
        "checkpoint {file}: tensor `{name}` holds a non-finite value ({value}) at element {index}; the weights are diverged or corrupt"
    )]
    NonFinite {
        /// File being read.
        file: String,
        /// Parameter name.
        name: String,
        /// Flat index of the first bad element.
        index: usize,
        /// Its value.
        value: f32,
    },
    /// A checkpoint lacks a parameter the model needs.
    #[error("checkpoint {file}: missing tensor `{name}` (expected shape {expected:?})")]
    MissingTensor {
        /// File (or description) being read.
        file: String,
        /// Parameter name.
        name: String,
        /// The model's shape for it.
        expected: Vec<usize>,
    },
    /// A checkpoint tensor has the wrong shape.
    #[error("checkpoint {file}: tensor `{name}` has shape {got:?}, model expects {expected:?}")]
    WrongShape {
        /// File being read.
        file: String,
        /// Parameter name.
        name: String,
        /// The model's shape.
        expected: Vec<usize>,
        /// The checkpoint's shape.
        got: Vec<usize>,
    },
    /// A checkpoint tensor has an unsupported dtype.
    #[error("{file}: tensor `{name}` has dtype {dtype}, expected {expected}")]
    WrongDtype {
        /// File being read.
        file: String,
        /// Tensor name.
        name: String,
        /// The dtype found.
        dtype: String,
        /// The dtype(s) accepted.
        expected: String,
    },
    /// A checkpoint holds a tensor the model does not know.
    #[error("checkpoint {file}: unexpected tensor `{name}` (not a parameter of this model)")]
    UnexpectedTensor {
        /// File being read.
        file: String,
        /// Tensor name.
        name: String,
    },
    /// A fixture's metadata is missing an entry or holds an unusable value.
    #[error("fixture {file}: metadata `{key}`: {problem}")]
    Metadata {
        /// Fixture file.
        file: String,
        /// Metadata key.
        key: String,
        /// What is wrong.
        problem: String,
    },
    /// The requested device cannot be used.
    #[error("device unavailable: {0}")]
    Device(String),
    /// File system error.
    #[error("{path}: {source}")]
    Io {
        /// The path involved.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Safetensors (de)serialisation error.
    #[error("{path}: safetensors: {message}")]
    Safetensors {
        /// The path involved.
        path: String,
        /// The library's message.
        message: String,
    },
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, NnError>;
