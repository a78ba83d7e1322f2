//! The wgpu backend: device selection, pipeline cache, and one WGSL compute kernel per op.
//!
//! This module works on its own plain data: host slices (`&[f32]`, `&[i32]`, `&[u32]`)
//! go up with [`GpuContext::upload`] and come back with [`GpuContext::download`]; on the
//! device they live in a [`GpuTensor`] (a wgpu storage buffer, a shape and a [`DType`],
//! contiguous row-major NCHW). The kernels are free functions in [`ops`] taking a
//! [`GpuContext`] and `GpuTensor`s; they validate shapes and dtypes on the host and
//! return a [`GpuError`] naming the op, the argument and what was expected.
//!
//! Every kernel is a WGSL file under `gpu/shaders/`, embedded with `include_str!`
//! ([`shader_sources`] lists them all, for validation with naga). Pipelines are
//! compiled once per (shader, entry point, override constants) and cached in the
//! context. Every reduction is written as a fixed-order gather (one workgroup per
//! output, a fixed-shape tree in workgroup memory, no float atomics), so repeated
//! runs on the same device give bit-identical results.
//!
//! [`Device`] is the user-facing `cpu | gpu | auto` choice; [`Device::select`] turns it
//! into a [`SelectedDevice`], falling back to the CPU for `auto` when no adapter exists.

mod context;
pub mod ops;
mod pool;
mod shaders;
mod tensor;

use std::fmt;
use std::str::FromStr;

pub use context::{GpuContext, GpuOptions, Transfers};
pub use pool::{DeviceBuffer, PoolStats};
pub use shaders::shader_sources;
pub use tensor::{DType, GpuTensor};

/// Errors of the wgpu backend.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No GPU adapter could be obtained (no driver, no Vulkan/Metal/DX12 device, or
    /// the backend is disabled by the environment).
    #[error("no GPU adapter available: {0}")]
    NoAdapter(String),
    /// The adapter refused to create a device.
    #[error("GPU device request failed on adapter `{adapter}`: {message}")]
    RequestDevice {
        /// Adapter name.
        adapter: String,
        /// Driver/wgpu message.
        message: String,
    },
    /// A shader failed to compile or a pipeline failed to build.
    #[error("shader `{shader}` entry `{entry}` failed to build: {message}")]
    Shader {
        /// Shader file name.
        shader: &'static str,
        /// Entry point.
        entry: &'static str,
        /// wgpu/naga message.
        message: String,
    },
    /// An argument has the wrong shape.
    #[error("{op}: {detail}")]
    Shape {
        /// The op that rejected its arguments.
        op: &'static str,
        /// What was expected and what was given.
        detail: String,
    },
    /// An argument has the wrong element type.
    #[error("{op}: argument `{arg}` must be {expected}, got {got}")]
    DType {
        /// The op.
        op: &'static str,
        /// The argument name.
        arg: &'static str,
        /// Expected element type.
        expected: DType,
        /// Given element type.
        got: DType,
    },
    /// A buffer would exceed the device limits.
    #[error("{op}: buffer of {bytes} bytes exceeds the device limit of {limit} bytes")]
    TooLarge {
        /// The op (or `upload`/`zeros`).
        op: &'static str,
        /// Requested size.
        bytes: u64,
        /// The device limit.
        limit: u64,
    },
    /// Host data does not match the requested shape.
    #[error("{op}: host data has {got} elements but shape {shape:?} needs {expected}")]
    HostLength {
        /// The op (`upload`, `write`).
        op: &'static str,
        /// Requested shape.
        shape: Vec<usize>,
        /// Elements the shape needs.
        expected: usize,
        /// Elements given.
        got: usize,
    },
    /// A host value does not fit the device type (for example an i64 class index).
    #[error("{op}: value {value} at index {index} does not fit {dtype}")]
    HostValue {
        /// The op.
        op: &'static str,
        /// Element index.
        index: usize,
        /// The value.
        value: i64,
        /// Device type.
        dtype: DType,
    },
    /// Mapping a staging buffer for read-back, or waiting for the device, failed.
    #[error("GPU read-back failed: {0}")]
    Readback(String),
}

/// Which compute device the networks run on.
///
/// Parsed from `cpu`, `gpu` or `auto` (case-insensitive), as given on command lines
/// (`--device`). `Display` writes the same lower-case word back.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Device {
    /// The CPU backend (faer GEMM, multi-threaded).
    Cpu,
    /// The wgpu backend; selecting it fails with [`GpuError::NoAdapter`] when no
    /// adapter exists.
    Gpu,
    /// The wgpu backend when an adapter exists, otherwise the CPU backend, with a
    /// message on stderr saying why.
    #[default]
    Auto,
}

/// The error of parsing a [`Device`] from a string.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown device `{0}`: expected one of cpu, gpu, auto")]
pub struct ParseDeviceError(pub String);

impl FromStr for Device {
    type Err = ParseDeviceError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "cpu" => Ok(Device::Cpu),
            "gpu" => Ok(Device::Gpu),
            "auto" => Ok(Device::Auto),
            _ => Err(ParseDeviceError(s.to_string())),
        }
    }
}

impl fmt::Display for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Device::Cpu => "cpu",
            Device::Gpu => "gpu",
            Device::Auto => "auto",
        })
    }
}

/// The outcome of [`Device::select`]: the backend to run on.
#[derive(Debug)]
pub enum SelectedDevice {
    /// Run on the CPU backend.
    Cpu,
    /// Run on this GPU context (shared: kernels take `&GpuContext`).
    Gpu(std::sync::Arc<GpuContext>),
}

impl SelectedDevice {
    /// True for [`SelectedDevice::Gpu`].
    pub fn is_gpu(&self) -> bool {
        matches!(self, SelectedDevice::Gpu(_))
    }
}

impl Device {
    /// Resolves the choice with the default [`GpuOptions`].
    ///
    /// `Cpu` never touches wgpu. `Gpu` returns the error when no adapter or device can
    /// be created. `Auto` tries the GPU and, on failure, prints
    /// `l2m-nn: device auto: <reason>; falling back to the CPU backend` on stderr and
    /// returns [`SelectedDevice::Cpu`].
    pub fn select(self) -> Result<SelectedDevice, GpuError> {
        self.select_with(&GpuOptions::default())
    }

    /// As [`Device::select`], with explicit adapter options.
    pub fn select_with(self, options: &GpuOptions) -> Result<SelectedDevice, GpuError> {
        match self {
            Device::Cpu => Ok(SelectedDevice::Cpu),
            Device::Gpu => GpuContext::with_options(options).map(|c| SelectedDevice::Gpu(c.into())),
            Device::Auto => match GpuContext::with_options(options) {
                Ok(ctx) => Ok(SelectedDevice::Gpu(ctx.into())),
                Err(e) => {
                    eprintln!("l2m-nn: device auto: {e}; falling back to the CPU backend");
                    Ok(SelectedDevice::Cpu)
                }
            },
        }
    }
}
