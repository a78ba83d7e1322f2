//! Dense f32 tensors (row-major, NCHW for images) and int64 class targets.

use crate::error::{NnError, Result};

/// A contiguous row-major f32 tensor on the host. Images are NCHW.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    shape: Vec<usize>,
    data: Vec<f32>,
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
            data,
        })
    }
    /// All-zero tensor.
    pub fn zeros(shape: &[usize]) -> Self {
        Self {
            shape: shape.to_vec(),
            data: vec![0.0; shape.iter().product()],
        }
    }
    /// Tensor filled with `v`.
    pub fn full(shape: &[usize], v: f32) -> Self {
        Self {
            shape: shape.to_vec(),
            data: vec![v; shape.iter().product()],
        }
    }
    /// Scalar as a shape-[1] tensor.
    pub fn scalar(v: f32) -> Self {
        Self {
            shape: vec![1],
            data: vec![v],
        }
    }
    /// The shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.data.len()
    }
    /// True when the tensor has no elements.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// The data, row-major.
    pub fn data(&self) -> &[f32] {
        &self.data
    }
    /// Mutable data, row-major.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }
    /// Consumes the tensor into its data.
    pub fn into_data(self) -> Vec<f32> {
        self.data
    }
    /// Same data, new shape of equal element count.
    pub fn reshape(mut self, shape: &[usize]) -> Result<Self> {
        let n: usize = shape.iter().product();
        if n != self.data.len() {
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
        self.data.iter().fold(0.0f32, |m, v| m.max(v.abs()))
    }
    /// Sum of all elements, accumulated in f64.
    pub fn sum(&self) -> f64 {
        self.data.iter().map(|&v| v as f64).sum()
    }
    /// Element-wise `self += other`; fails on a shape mismatch.
    pub fn add_assign(&mut self, other: &Tensor) -> Result<()> {
        check_same(&self.shape, &other.shape, "add_assign")?;
        // Element-wise, so the parallel split cannot change the result.
        if self.data.len() >= 1 << 15 && rayon::current_num_threads() > 1 {
            use rayon::prelude::*;
            self.data
                .par_iter_mut()
                .zip(&other.data)
                .with_min_len(1 << 14)
                .for_each(|(a, b)| *a += *b);
        } else {
            for (a, b) in self.data.iter_mut().zip(&other.data) {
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
        let mut out = vec![0.0f32; self.data.len()];
        // Channel-major planes are walked contiguously (a per-position loop
        // over channels strides by a whole plane and thrashes the TLB).
        let mut mx = vec![f32::NEG_INFINITY; s];
        let mut se = vec![0.0f64; s];
        for bi in 0..b {
            mx.fill(f32::NEG_INFINITY);
            se.fill(0.0);
            let base = bi * c * s;
            for ci in 0..c {
                let plane = &self.data[base + ci * s..base + (ci + 1) * s];
                for (m, &x) in mx.iter_mut().zip(plane) {
                    *m = m.max(x);
                }
            }
            for ci in 0..c {
                let plane = &self.data[base + ci * s..base + (ci + 1) * s];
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
}
