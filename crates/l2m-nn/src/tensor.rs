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
        for (a, b) in self.data.iter_mut().zip(&other.data) {
            *a += *b;
        }
        Ok(())
    }

    /// Softmax over dimension 1 (classes) of a `[B, C, ...]` tensor, computed
    /// stably (max subtracted) in f64 per position.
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
        for bi in 0..b {
            for si in 0..s {
                let at = |ci: usize| (bi * c + ci) * s + si;
                let mx = (0..c)
                    .map(|ci| self.data[at(ci)] as f64)
                    .fold(f64::NEG_INFINITY, f64::max);
                let se: f64 = (0..c).map(|ci| (self.data[at(ci)] as f64 - mx).exp()).sum();
                for ci in 0..c {
                    out[at(ci)] = ((self.data[at(ci)] as f64 - mx).exp() / se) as f32;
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
