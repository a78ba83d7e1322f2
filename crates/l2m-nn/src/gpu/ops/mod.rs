//! The kernels, as free functions over [`GpuTensor`]s.
//!
//! Every function checks shapes and dtypes on the host first, records its dispatches
//! into one command encoder and submits it without waiting; results are read with
//! [`GpuContext::download`](super::GpuContext::download). Outputs are new tensors unless the function says it works
//! in place. Layouts are contiguous row-major NCHW; convolution weights are
//! `[out, in, kh, kw]`.

mod conv;
mod elementwise;
mod gemm;
mod loss;
mod norm;
mod optim;
mod pool;

pub use conv::{
    Conv2dGrads, Conv2dOpts, conv2d_backward, conv2d_backward_bias, conv2d_backward_input,
    conv2d_backward_weight, conv2d_forward,
};
pub use elementwise::{
    add, add_assign, add_relu, concat_channels, relu_backward, relu_forward, scale, split_channels,
};
pub use gemm::{Transpose, matmul};
pub use loss::{CrossEntropyOpts, CrossEntropyOut, cross_entropy_backward, cross_entropy_forward};
pub use norm::{
    BatchNormGrads, BatchNormStats, RunningStats, batch_norm_backward, batch_norm_eval_forward,
    batch_norm_eval_forward_act, batch_norm_train_forward, batch_norm_train_forward_act,
    running_update,
};
pub use optim::{AdamConfig, AdamTensors, adam_step, adam_step_all};
pub use pool::{
    MaxPool2dOpts, MaxPoolOut, max_pool2d_backward, max_pool2d_forward,
    upsample_bilinear2x_backward, upsample_bilinear2x_forward,
};

use super::tensor::expect_dtype;
use super::{DType, GpuError, GpuTensor};

/// Workgroup size of the 1-D kernels.
pub(crate) const WG: u32 = 256;

pub(crate) fn shape_err(op: &'static str, detail: impl Into<String>) -> GpuError {
    GpuError::Shape {
        op,
        detail: detail.into(),
    }
}

/// A size as a shader word. Buffers never exceed the binding limit (< 2^32 bytes),
/// so element counts and offsets fit.
pub(crate) fn w(x: usize) -> u32 {
    u32::try_from(x).expect("size exceeds u32; buffers are limited below 4 GiB")
}

pub(crate) fn fw(x: f32) -> u32 {
    x.to_bits()
}

/// Checks an f32 tensor of rank 4 and returns its dimensions.
pub(crate) fn nchw(
    op: &'static str,
    arg: &'static str,
    t: &GpuTensor,
) -> Result<[usize; 4], GpuError> {
    expect_dtype(op, arg, t, DType::F32)?;
    match t.shape[..] {
        [n, c, h, w] => Ok([n, c, h, w]),
        _ => Err(shape_err(
            op,
            format!("`{arg}` must be 4-D [N, C, H, W], got shape {:?}", t.shape),
        )),
    }
}

/// Checks an f32 vector of length `len`.
pub(crate) fn vector(
    op: &'static str,
    arg: &'static str,
    t: &GpuTensor,
    len: usize,
) -> Result<(), GpuError> {
    expect_dtype(op, arg, t, DType::F32)?;
    if t.shape != [len] {
        return Err(shape_err(
            op,
            format!("`{arg}` must have shape [{len}], got {:?}", t.shape),
        ));
    }
    Ok(())
}

/// Checks that two tensors have the same shape.
pub(crate) fn same_shape(
    op: &'static str,
    (an, a): (&'static str, &GpuTensor),
    (bn, b): (&'static str, &GpuTensor),
) -> Result<(), GpuError> {
    if a.shape != b.shape {
        return Err(shape_err(
            op,
            format!(
                "`{bn}` must have the shape of `{an}` {:?}, got {:?}",
                a.shape, b.shape
            ),
        ));
    }
    Ok(())
}
