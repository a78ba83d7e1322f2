//! Device tensors and host transfers.

use std::fmt;
use std::sync::mpsc;

use super::pool::DeviceBuffer;
use super::{GpuContext, GpuError};

/// Element type of a [`GpuTensor`]; every type is 4 bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DType {
    /// 32-bit float (activations, parameters, gradients).
    F32,
    /// 32-bit unsigned integer (max-pool arg-max indices).
    U32,
    /// 32-bit signed integer (class targets).
    I32,
}

impl fmt::Display for DType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DType::F32 => "f32",
            DType::U32 => "u32",
            DType::I32 => "i32",
        })
    }
}

/// A contiguous row-major tensor in a wgpu storage buffer.
///
/// The buffer holds at least `shape.iter().product()` 4-byte elements (at least one
/// element is allocated, since wgpu cannot bind empty buffers). Cloning shares the
/// buffer: in-place kernels ([`super::ops::adam_step`], running statistics) write
/// through every clone.
#[derive(Clone)]
pub struct GpuTensor {
    /// The storage buffer (usages STORAGE | COPY_SRC | COPY_DST), from the
    /// context's pool.
    pub buffer: DeviceBuffer,
    /// The shape, outermost first.
    pub shape: Vec<usize>,
    /// The element type.
    pub dtype: DType,
}

impl fmt::Debug for GpuTensor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("GpuTensor")
            .field("shape", &self.shape)
            .field("dtype", &self.dtype)
            .field("buffer_bytes", &self.buffer.size())
            .finish()
    }
}

impl GpuTensor {
    /// The same buffer viewed with another shape of the same element count (no copy;
    /// writes through either view are seen by both).
    pub fn reshape(&self, shape: &[usize]) -> Result<GpuTensor, GpuError> {
        let n: usize = shape.iter().product();
        if n != self.len() {
            return Err(GpuError::Shape {
                op: "reshape",
                detail: format!(
                    "cannot view {:?} ({} elements) as {shape:?} ({n} elements)",
                    self.shape,
                    self.len()
                ),
            });
        }
        Ok(GpuTensor {
            buffer: self.buffer.clone(),
            shape: shape.to_vec(),
            dtype: self.dtype,
        })
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// True when the tensor has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Bytes of payload (`4 * len`).
    pub fn byte_len(&self) -> u64 {
        4 * self.len() as u64
    }
}

impl GpuContext {
    fn check_size(&self, op: &'static str, elems: usize) -> Result<u64, GpuError> {
        let bytes = (elems.max(1) as u64) * 4;
        let limit = self.max_binding_bytes();
        if bytes > limit {
            return Err(GpuError::TooLarge { op, bytes, limit });
        }
        Ok(bytes)
    }

    /// A zero-filled tensor: a buffer from the pool, cleared on the device
    /// before the next submitted work (wgpu zero-fills new buffers).
    pub fn zeros(&self, shape: &[usize], dtype: DType) -> Result<GpuTensor, GpuError> {
        self.alloc(shape, dtype, true)
    }

    fn alloc(&self, shape: &[usize], dtype: DType, zeroed: bool) -> Result<GpuTensor, GpuError> {
        let elems: usize = shape.iter().product();
        let size = self.check_size("zeros", elems)?;
        Ok(GpuTensor {
            buffer: self.pool.take(&self.device, size, zeroed),
            shape: shape.to_vec(),
            dtype,
        })
    }

    fn upload_words(
        &self,
        data: &[u32],
        shape: &[usize],
        dtype: DType,
    ) -> Result<GpuTensor, GpuError> {
        let expected: usize = shape.iter().product();
        if data.len() != expected {
            return Err(GpuError::HostLength {
                op: "upload",
                shape: shape.to_vec(),
                expected,
                got: data.len(),
            });
        }
        // Overwritten whole below (an empty tensor's one element is never read).
        let t = self.alloc(shape, dtype, false)?;
        if !data.is_empty() {
            // A clear still owed to this buffer by an earlier owner would
            // run after the write: owed clears go first.
            self.flush_clears();
            self.counters.upload(4 * data.len() as u64);
            self.queue
                .write_buffer(&t.buffer, 0, bytemuck::cast_slice(data));
        }
        Ok(t)
    }

    /// Uploads f32 host data with the given shape.
    pub fn upload(&self, data: &[f32], shape: &[usize]) -> Result<GpuTensor, GpuError> {
        self.upload_words(bytemuck::cast_slice(data), shape, DType::F32)
    }

    /// Uploads u32 host data.
    pub fn upload_u32(&self, data: &[u32], shape: &[usize]) -> Result<GpuTensor, GpuError> {
        self.upload_words(data, shape, DType::U32)
    }

    /// Uploads i32 host data.
    pub fn upload_i32(&self, data: &[i32], shape: &[usize]) -> Result<GpuTensor, GpuError> {
        self.upload_words(bytemuck::cast_slice(data), shape, DType::I32)
    }

    /// Uploads int64 class targets (as stored in safetensors fixtures) as i32; fails
    /// with [`GpuError::HostValue`] on a value outside the i32 range.
    pub fn upload_targets(&self, data: &[i64], shape: &[usize]) -> Result<GpuTensor, GpuError> {
        let mut v = Vec::with_capacity(data.len());
        for (index, &value) in data.iter().enumerate() {
            let x = i32::try_from(value).map_err(|_| GpuError::HostValue {
                op: "upload_targets",
                index,
                value,
                dtype: DType::I32,
            })?;
            v.push(x);
        }
        self.upload_i32(&v, shape)
    }

    /// Overwrites an f32 tensor's contents with host data of the same length.
    pub fn write(&self, t: &GpuTensor, data: &[f32]) -> Result<(), GpuError> {
        if t.dtype != DType::F32 {
            return Err(GpuError::DType {
                op: "write",
                arg: "t",
                expected: DType::F32,
                got: t.dtype,
            });
        }
        if data.len() != t.len() {
            return Err(GpuError::HostLength {
                op: "write",
                shape: t.shape.clone(),
                expected: t.len(),
                got: data.len(),
            });
        }
        if !data.is_empty() {
            // Owed clears go first: a clear submitted after this write
            // would wipe it (writes run before the next submit's work).
            self.flush_clears();
            self.counters.upload(4 * data.len() as u64);
            self.queue
                .write_buffer(&t.buffer, 0, bytemuck::cast_slice(data));
        }
        Ok(())
    }

    /// A new tensor with a copy of `t`'s contents.
    pub fn duplicate(&self, t: &GpuTensor) -> Result<GpuTensor, GpuError> {
        let out = self.zeros(&t.shape, t.dtype)?;
        let mut batch = self.batch();
        batch.copy(&t.buffer, &out.buffer, t.byte_len());
        batch.submit();
        Ok(out)
    }

    fn download_words(&self, t: &GpuTensor) -> Result<Vec<u32>, GpuError> {
        let bytes = t.byte_len();
        if bytes == 0 {
            return Ok(Vec::new());
        }
        self.counters.download(bytes);
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("l2m-nn staging"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut batch = self.batch();
        batch.copy(&t.buffer, &DeviceBuffer::unpooled(staging.clone()), bytes);
        batch.submit();
        let (tx, rx) = mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            // The receiver lives until after the poll below.
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| GpuError::Readback(format!("map callback never ran: {e}")))?
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let words = {
            let view = staging
                .get_mapped_range(..)
                .map_err(|e| GpuError::Readback(e.to_string()))?;
            bytemuck::pod_collect_to_vec::<u8, u32>(&view)
        };
        staging.unmap();
        Ok(words)
    }

    /// Downloads an f32 tensor (waits for all submitted work).
    pub fn download(&self, t: &GpuTensor) -> Result<Vec<f32>, GpuError> {
        expect_dtype("download", "t", t, DType::F32)?;
        Ok(self
            .download_words(t)?
            .into_iter()
            .map(f32::from_bits)
            .collect())
    }

    /// Downloads a u32 tensor.
    pub fn download_u32(&self, t: &GpuTensor) -> Result<Vec<u32>, GpuError> {
        expect_dtype("download_u32", "t", t, DType::U32)?;
        self.download_words(t)
    }

    /// Downloads an i32 tensor.
    pub fn download_i32(&self, t: &GpuTensor) -> Result<Vec<i32>, GpuError> {
        expect_dtype("download_i32", "t", t, DType::I32)?;
        Ok(self
            .download_words(t)?
            .into_iter()
            .map(|w| w as i32)
            .collect())
    }
}

/// Fails unless `t` has element type `dtype`.
pub(crate) fn expect_dtype(
    op: &'static str,
    arg: &'static str,
    t: &GpuTensor,
    dtype: DType,
) -> Result<(), GpuError> {
    if t.dtype != dtype {
        return Err(GpuError::DType {
            op,
            arg,
            expected: dtype,
            got: t.dtype,
        });
    }
    Ok(())
}
