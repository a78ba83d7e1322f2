//! `l2m-nn` (nn-kernels): tensors, a CPU backend on faer and a wgpu backend,
//! autograd, layers, losses, Adam, safetensors checkpoints. Depends on faer,
//! wgpu and format crates only (no other l2m crate).
//!
//! Layers, from the bottom:
//! - [`Tensor`] (f32, contiguous, row-major NCHW) and [`Labels`] (int64 classes).
//! - [`Backend`]: the op families the models need (conv2d forward/backward,
//!   batch norm train/eval, ReLU, max pool, bilinear ×2 upsampling, add,
//!   channel concat, softmax cross-entropy, Adam update).
//!   [`cpu::CpuBackend`] is the reference: faer GEMM (sequential or on the
//!   rayon pool by size), im2col or implicit-GEMM convolutions, scratch
//!   buffers reused across calls. [`backend_for`] picks a backend from a [`Device`].
//! - [`autograd::Graph`]: a tape of those ops with reverse-mode gradients.
//! - [`modules`]: CBR, BasicBlock, the ResNet-UNet (segmenter / map-predictor
//!   stage) and the hierarchical map predictor, with PyTorch state-dict names
//!   and a width factor.
//! - [`model::Model`]: build from a [`model::ModelConfig`], forward in train
//!   or eval mode, loss, backward, [`optim::Adam`] step, save/load
//!   ([`params::ParamStore`], safetensors).
//! - [`conformance`]: runs and checks the PyTorch fixtures of `datasets/fixtures/`.
//!
//! ```
//! use l2m_nn::model::{Architecture, Model, ModelConfig};
//! use l2m_nn::optim::{Adam, AdamConfig};
//! use l2m_nn::backend::CeOptions;
//! use l2m_nn::{Device, Labels, Tensor, backend_for};
//!
//! let cfg = ModelConfig { arch: Architecture::ResnetUnetBlock { n_in: 3, n_out: 3 }, width: 0.0625 };
//! let mut model = Model::new(cfg, 42, backend_for(Device::Cpu)?)?;
//! let x = Tensor::full(&[2, 3, 16, 16], 0.5);
//! let y = Labels::new(&[2, 16, 16], vec![1; 512])?;
//! let mut opt = Adam::new(AdamConfig::default()); // lr 2e-4, betas (0.5, 0.999)
//! let loss = model.train_step(&[x.clone()], &[y], &CeOptions::default(), &mut opt)?;
//! opt.decay_lr(); // once per epoch: lr *= 0.99
//! let probs = model.predict_probs(&[x])?; // eval mode, softmax over classes
//! assert!(loss > 0.0 && probs[0].shape() == [2, 3, 16, 16]);
//! # Ok::<(), l2m_nn::NnError>(())
//! ```

pub mod autograd;
pub mod backend;
pub mod conformance;
pub mod cpu;
pub mod error;
pub mod gpu;
pub mod gpu_backend;
pub mod math;
pub mod model;
pub mod modules;
pub mod optim;
pub mod params;
pub mod rng;
pub mod tensor;

pub use backend::{Backend, Device, backend_for};
pub use error::{NnError, Result};
pub use tensor::{Labels, Tensor};

/// Threads of the rayon pool the CPU backend's ops run on from the calling
/// thread (the global pool, or the pool of an enclosing `install`, such as
/// a training lane's); 1 inside [`sequential`].
pub fn pool_threads() -> usize {
    if cpu::gemm::is_sequential() {
        1
    } else {
        rayon::current_num_threads()
    }
}

/// Runs `f` with every op of the CPU backend on the calling thread: no
/// rayon pool, no threaded GEMM. For callers that already keep every core
/// busy with independent work, such as evaluation running one episode per
/// core: the small models' ops are too short to gain from splitting, and
/// the hand-offs cost more than they save. Results are the same as on the
/// pool (no op's result depends on how it is split).
pub fn sequential<R>(f: impl FnOnce() -> R) -> R {
    cpu::gemm::sequential(f)
}

/// Runs `a` and `b`, in parallel when a worker of that pool is free (`b`
/// may wait until one is; one after the other inside [`sequential`]), and
/// returns both results.
pub fn join<A, B, RA, RB>(a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB + Send,
    RA: Send,
    RB: Send,
{
    if cpu::gemm::is_sequential() {
        (a(), b())
    } else {
        rayon::join(a, b)
    }
}
