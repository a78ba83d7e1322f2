//! `l2m-nn` (nn-kernels): tensors, a CPU backend on faer and a wgpu backend, autograd, layers, losses, Adam, safetensors checkpoints. Depends on faer, wgpu and format crates only (no other l2m crate).

pub mod gpu;
