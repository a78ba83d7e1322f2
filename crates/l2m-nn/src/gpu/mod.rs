//! The wgpu backend: device selection, pipeline cache, and one WGSL compute kernel per op.
