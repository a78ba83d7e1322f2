//! Dense f32 tensors (row-major, NCHW for images) and int64 class targets.
//!
//! A [`Tensor`] keeps its values in one of two stores: host memory (a
//! shared `Vec<f32>`, what the CPU backend computes on) or a device buffer of the
//! wgpu backend ([`crate::gpu_backend::GpuBackend`]), which keeps
//! parameters, activations, gradients and optimiser moments on the device
//! for their whole life. The host sees a device tensor's values only when
//! it asks ([`Tensor::data`], [`Tensor::try_data`], [`Tensor::into_data`]):
//! the first read downloads them once (counted by the context's
//! [`crate::gpu::GpuContext::transfers`]) and keeps the copy until the
//! tensor is written. Clones share the values (host or device: binding a
//! parameter or an input to a graph copies nothing); writes go through
//! [`Tensor::data_mut`] (which moves the tensor to the host) or through a
//! backend's in-place op, which copies a shared buffer first, so a clone
//! never sees another's writes.

use std::sync::{Arc, OnceLock};

use crate::error::{NnError, Result};
use crate::gpu::{GpuContext, GpuTensor};

/// A contiguous row-major f32 tensor, on the host or on a device. Images are NCHW.
#[derive(Clone)]
pub struct Tensor {
    shape: Vec<usize>,
    store: Store,
}

#[derive(Clone)]
enum Store {
    /// Host values, shared by clones until one of them is written
    /// ([`Tensor::data_mut`] copies shared values first).
    Host(Arc<Vec<f32>>),
    Device(Arc<DeviceData>),
}

/// A device buffer and the context it lives in, with the host copy made by
/// the first read.
pub(crate) struct DeviceData {
    /// The buffer (its own shape is not used: the tensor's shape is).
    pub(crate) buf: GpuTensor,
    /// The context that owns the buffer.
    pub(crate) ctx: Arc<GpuContext>,
    host: OnceLock<Vec<f32>>,
}

impl DeviceData {
    fn host(&self) -> Result<&[f32]> {
        if let Some(v) = self.host.get() {
            return Ok(v);
        }
        let v = self
            .ctx
            .download(&self.buf)
            .map_err(|e| NnError::Device(format!("reading a device tensor back: {e}")))?;
        // Another thread may have set it meanwhile: both copies are equal.
        let _ = self.host.set(v);
        Ok(self.host.get().map_or(&[][..], |v| &v[..]))
    }
}

impl std::fmt::Debug for Tensor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut d = f.debug_struct("Tensor");
        d.field("shape", &self.shape);
        match &self.store {
            Store::Host(v) if v.len() <= 16 => d.field("data", v),
            Store::Host(v) => d.field("data", &format_args!("[{} values]", v.len())),
            Store::Device(_) => d.field("data", &"<device>"),
        };
        d.finish()
    }
}

impl PartialEq for Tensor {
    /// Same shape and same values (a device tensor is read back to compare).
    fn eq(&self, other: &Self) -> bool {
        self.shape == other.shape
            && matches!((self.try_data(), other.try_data()), (Ok(a), Ok(b)) if a == b)
    }
}

impl Tensor {
    /// Builds a tensor from a shape and its data; fails when the lengths differ.
    pub fn new(shape: &[usize], data: Vec<f32>) -> Result<Self> {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(NnError::DataLength {
                what: "Tensor::new".into(),
                shape: shape.to_vec(),
                expected: n,
                got: data.len(),
            });
        }
        Ok(Self {
            shape: shape.to_vec(),
            store: Store::Host(Arc::new(data)),
        })
    }
    /// All-zero tensor.
    pub fn zeros(shape: &[usize]) -> Self {
        Self::full(shape, 0.0)
    }
    /// Tensor filled with `v`.
    pub fn full(shape: &[usize], v: f32) -> Self {
        Self {
            shape: shape.to_vec(),
            store: Store::Host(Arc::new(vec![v; shape.iter().product()])),
        }
    }
    /// Scalar as a shape-[1] tensor.
    pub fn scalar(v: f32) -> Self {
        Self::full(&[1], v)
    }
    /// A tensor of `shape` in the device buffer `buf` of `ctx` (which must
    /// hold at least that many elements).
    pub(crate) fn from_device(shape: &[usize], buf: GpuTensor, ctx: Arc<GpuContext>) -> Self {
        Self {
            shape: shape.to_vec(),
            store: Store::Device(Arc::new(DeviceData {
                buf,
                ctx,
                host: OnceLock::new(),
            })),
        }
    }
    /// True when the values live in a device buffer.
    pub fn is_on_device(&self) -> bool {
        matches!(self.store, Store::Device(_))
    }
    /// The device buffer when the tensor lives in `ctx`, viewed with the
    /// tensor's shape.
    pub(crate) fn device_view(&self, ctx: &Arc<GpuContext>) -> Option<GpuTensor> {
        match &self.store {
            Store::Device(d) if Arc::ptr_eq(&d.ctx, ctx) => d.buf.reshape(&self.shape).ok(),
            _ => None,
        }
    }
    /// The device buffer of a tensor living in `ctx`, for an in-place write:
    /// a buffer shared with a clone is copied first, and the host copy is
    /// dropped. `None` when the tensor is not in `ctx`.
    pub(crate) fn device_for_write(&mut self, ctx: &Arc<GpuContext>) -> Result<Option<GpuTensor>> {
        let Store::Device(d) = &mut self.store else {
            return Ok(None);
        };
        if !Arc::ptr_eq(&d.ctx, ctx) {
            return Ok(None);
        }
        if Arc::get_mut(d).is_none() {
            let copy = ctx
                .duplicate(&d.buf)
                .map_err(|e| NnError::Device(e.to_string()))?;
            *d = Arc::new(DeviceData {
                buf: copy,
                ctx: ctx.clone(),
                host: OnceLock::new(),
            });
        }
        let Some(dd) = Arc::get_mut(d) else {
            return Ok(None);
        };
        dd.host = OnceLock::new();
        Ok(dd.buf.reshape(&self.shape).ok())
    }
    /// The shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    /// True when the tensor has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The data, row-major. A device tensor is read back on the first call.
    ///
    /// # Panics
    /// When the device fails to read a device tensor back (a lost device);
    /// [`Tensor::try_data`] returns that as an error instead.
    pub fn data(&self) -> &[f32] {
        match self.try_data() {
            Ok(d) => d,
            Err(e) => panic!("{e}"),
        }
    }
    /// The data, row-major; a device tensor is read back on the first call,
    /// and a device failure is an [`NnError::Device`].
    pub fn try_data(&self) -> Result<&[f32]> {
        match &self.store {
            Store::Host(v) => Ok(&v[..]),
            Store::Device(d) => d.host(),
        }
    }
    /// Mutable data, row-major. A device tensor moves to the host first.
    pub fn data_mut(&mut self) -> &mut [f32] {
        if let Store::Device(d) = &self.store {
            let v = d
                .host()
                .map(<[f32]>::to_vec)
                .unwrap_or_else(|e| panic!("{e}"));
            self.store = Store::Host(Arc::new(v));
        }
        match &mut self.store {
            Store::Host(v) => Arc::make_mut(v).as_mut_slice(),
            Store::Device(_) => unreachable!("moved to the host above"),
        }
    }
    /// The same values in host memory (a host tensor is returned as it is).
    pub fn to_host(self) -> Result<Self> {
        match self.store {
            Store::Host(_) => Ok(self),
            Store::Device(d) => {
                let v = match Arc::try_unwrap(d) {
                    Ok(dd) => match dd.host.into_inner() {
                        Some(v) => v,
                        None => dd
                            .ctx
                            .download(&dd.buf)
                            .map_err(|e| NnError::Device(e.to_string()))?,
                    },
                    Err(d) => d.host()?.to_vec(),
                };
                Tensor::new(&self.shape, v)
            }
        }
    }
    /// Consumes the tensor into its data (read back from a device).
    pub fn into_data(self) -> Vec<f32> {
        match self.to_host() {
            Ok(Tensor {
                store: Store::Host(v),
                ..
            }) => Arc::try_unwrap(v).unwrap_or_else(|shared| (*shared).clone()),
            Ok(_) => unreachable!("to_host gives a host tensor"),
            Err(e) => panic!("{e}"),
        }
    }
    /// Same data, new shape of equal element count.
    pub fn reshape(mut self, shape: &[usize]) -> Result<Self> {
        let n: usize = shape.iter().product();
        if n != self.len() {
            return Err(NnError::Shape {
                what: "reshape".into(),
                expected: self.shape.clone(),
                got: shape.to_vec(),
            });
        }
        self.shape = shape.to_vec();
        Ok(self)
    }
    /// The four dimensions of an NCHW tensor; fails for other ranks.
    pub fn dims4(&self, what: &str) -> Result<[usize; 4]> {
        match self.shape[..] {
            [n, c, h, w] => Ok([n, c, h, w]),
            _ => Err(NnError::Invalid(format!(
                "{what}: expected a 4-d NCHW tensor, got shape {:?}",
                self.shape
            ))),
        }
    }
    /// Largest absolute value (0 for an empty tensor).
    pub fn max_abs(&self) -> f32 {
        self.data().iter().fold(0.0f32, |m, v| m.max(v.abs()))
    }
    /// Sum of all elements, accumulated in f64.
    pub fn sum(&self) -> f64 {
        self.data().iter().map(|&v| v as f64).sum()
    }
    /// Element-wise `self += other`; fails on a shape mismatch.
    pub fn add_assign(&mut self, other: &Tensor) -> Result<()> {
        check_same(&self.shape, &other.shape, "add_assign")?;
        let src = other.try_data()?;
        let dst = self.data_mut();
        // Element-wise, so the parallel split cannot change the result.
        if dst.len() >= 1 << 15 && rayon::current_num_threads() > 1 {
            use rayon::prelude::*;
            dst.par_iter_mut()
                .zip(src)
                .with_min_len(1 << 14)
                .for_each(|(a, b)| *a += *b);
        } else {
            for (a, b) in dst.iter_mut().zip(src) {
                *a += *b;
            }
        }
        Ok(())
    }

    /// Softmax over dimension 1 (classes) of a `[B, C, ...]` tensor, computed
    /// stably (max subtracted), with the per-position sum in f64.
    pub fn softmax_dim1(&self) -> Result<Tensor> {
        if self.shape.len() < 2 {
            return Err(NnError::Invalid(format!(
                "softmax_dim1: shape {:?} needs [B, C, ...]",
                self.shape
            )));
        }
        let (b, c) = (self.shape[0], self.shape[1]);
        let s: usize = self.shape[2..].iter().product();
        let data = self.try_data()?;
        let mut out = vec![0.0f32; data.len()];
        // Channel-major planes are walked contiguously (a per-position loop
        // over channels strides by a whole plane and thrashes the TLB).
        let mut mx = vec![f32::NEG_INFINITY; s];
        let mut se = vec![0.0f64; s];
        for bi in 0..b {
            mx.fill(f32::NEG_INFINITY);
            se.fill(0.0);
            let base = bi * c * s;
            for ci in 0..c {
                let plane = &data[base + ci * s..base + (ci + 1) * s];
                for (m, &x) in mx.iter_mut().zip(plane) {
                    *m = m.max(x);
                }
            }
            for ci in 0..c {
                let plane = &data[base + ci * s..base + (ci + 1) * s];
                let o = &mut out[base + ci * s..base + (ci + 1) * s];
                for (((o, &x), &m), acc) in o.iter_mut().zip(plane).zip(&mx).zip(se.iter_mut()) {
                    // One f32 exp per element (within an ulp); sums in f64.
                    // Below -87.3 expf's result is subnormal (libm takes a
                    // slow path there): such terms are flushed to exactly 0.
                    let d = x - m;
                    let e = if d < -87.0 { 0.0 } else { d.exp() };
                    *o = e;
                    *acc += e as f64;
                }
            }
            for ci in 0..c {
                let o = &mut out[base + ci * s..base + (ci + 1) * s];
                for (o, &acc) in o.iter_mut().zip(&se) {
                    *o = (*o as f64 / acc) as f32;
                }
            }
        }
        Tensor::new(&self.shape, out)
    }
}

/// Int64 class indices (targets), row-major, e.g. `[B, H, W]` or `[N]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Labels {
    shape: Vec<usize>,
    data: Vec<i64>,
}

impl Labels {
    /// Builds labels from a shape and data; fails when the lengths differ.
    pub fn new(shape: &[usize], data: Vec<i64>) -> Result<Self> {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(NnError::DataLength {
                what: "Labels::new".into(),
                shape: shape.to_vec(),
                expected: n,
                got: data.len(),
            });
        }
        Ok(Self {
            shape: shape.to_vec(),
            data,
        })
    }
    /// The shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }
    /// The class indices.
    pub fn data(&self) -> &[i64] {
        &self.data
    }
}

/// Fails with a [`NnError::Shape`] unless `got == expected`.
pub fn check_same(expected: &[usize], got: &[usize], what: &str) -> Result<()> {
    if expected != got {
        return Err(NnError::Shape {
            what: what.into(),
            expected: expected.to_vec(),
            got: got.to_vec(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softmax_hand_values_and_stability() {
        // Two classes at one position: logits (ln 3, 0) -> (0.75, 0.25); huge logits stay finite.
        let t = Tensor::new(&[2, 2, 1], vec![3f32.ln(), 0.0, 1000.0, -1000.0]).unwrap();
        let p = t.softmax_dim1().unwrap();
        assert!((p.data()[0] - 0.75).abs() < 1e-6 && (p.data()[1] - 0.25).abs() < 1e-6);
        assert_eq!(&p.data()[2..], &[1.0, 0.0]);
    }

    #[test]
    fn shape_errors_are_typed() {
        assert!(matches!(
            Tensor::new(&[2, 3], vec![0.0; 5]),
            Err(NnError::DataLength {
                expected: 6,
                got: 5,
                ..
            })
        ));
        let mut a = Tensor::zeros(&[2]);
        assert!(matches!(
            a.add_assign(&Tensor::zeros(&[3])),
            Err(NnError::Shape { .. })
        ));
        assert!(Tensor::zeros(&[4]).reshape(&[2, 2]).is_ok());
    }

    /// Host clones share their values until one is written: the write
    /// copies, so neither sees the other's changes; consuming a shared
    /// tensor copies, an unshared one gives its buffer back.
    #[test]
    fn host_clones_share_until_written() {
        let a = Tensor::new(&[3], vec![1.0, 2.0, 3.0]).unwrap();
        let mut b = a.clone();
        assert_eq!(
            a.data().as_ptr(),
            b.data().as_ptr(),
            "a clone copies nothing"
        );
        b.data_mut()[0] = 9.0;
        assert_eq!(a.data(), &[1.0, 2.0, 3.0]);
        assert_eq!(b.data(), &[9.0, 2.0, 3.0]);
        assert_ne!(a.data().as_ptr(), b.data().as_ptr());
        let c = a.clone();
        let p = a.data().as_ptr();
        assert_eq!(c.into_data(), vec![1.0, 2.0, 3.0]);
        assert_eq!(a.data(), &[1.0, 2.0, 3.0]);
        let v = a.into_data();
        assert_eq!(v.as_ptr(), p, "the last owner gets the buffer back");
        let mut d = b.clone();
        d.data_mut()[1] = 7.0;
        assert_eq!(b.data(), &[9.0, 2.0, 3.0]);
        assert_eq!(d.data(), &[9.0, 7.0, 3.0]);
    }
}
