//! Dense arrays and the `l2m.tensor` binary message encoding.
//!
//! Every array message is a fixed 24-byte little-endian header, the
//! dimensions, then the raw little-endian values in row-major (C) order:
//!
//! | offset | size | field |
//! |-------:|-----:|-------|
//! | 0 | 4 | magic `L2MT` |
//! | 4 | 1 | encoding version, `1` |
//! | 5 | 1 | dtype: `1` = u8, `2` = f32 (IEEE-754) |
//! | 6 | 1 | `ndim`, 1 to 8 |
//! | 7 | 1 | reserved, `0` |
//! | 8 | 8 | sequence (or episode) id, u64 |
//! | 16 | 4 | step within the sequence, u32 |
//! | 20 | 4 | reserved, `0` |
//! | 24 | 4 * ndim | dimensions, u32 each, outermost first |
//! | 24 + 4 * ndim | prod(dims) * size(dtype) | values |

use serde::{Deserialize, Serialize};

/// Magic bytes opening every `l2m.tensor` message.
pub const TENSOR_MAGIC: [u8; 4] = *b"L2MT";
/// Version of the `l2m.tensor` message encoding.
pub const TENSOR_ENCODING_VERSION: u8 = 1;
/// Size of the fixed part of the header, bytes.
pub const TENSOR_HEADER_LEN: usize = 24;
/// Most dimensions a tensor message may have.
pub const MAX_NDIM: usize = 8;

/// Element types an [`Array`] can hold in a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dtype {
    /// Unsigned 8-bit integers.
    U8,
    /// 32-bit IEEE-754 floats, little-endian.
    F32,
}

impl Dtype {
    /// The dtype code stored at byte 5 of the header.
    pub fn code(self) -> u8 {
        match self {
            Self::U8 => 1,
            Self::F32 => 2,
        }
    }

    /// The dtype with this code.
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            1 => Some(Self::U8),
            2 => Some(Self::F32),
            _ => None,
        }
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Self::U8 => 1,
            Self::F32 => 4,
        }
    }

    /// Lower-case name (`u8`, `f32`).
    pub fn name(self) -> &'static str {
        match self {
            Self::U8 => "u8",
            Self::F32 => "f32",
        }
    }
}

/// An element type that can be stored in a tensor message.
pub trait Element: Copy + PartialEq + std::fmt::Debug + sealed::Sealed {
    /// Its dtype.
    const DTYPE: Dtype;
    /// Appends the little-endian bytes of `values` to `out`.
    fn extend_le(values: &[Self], out: &mut Vec<u8>);
    /// Decodes little-endian bytes (length a multiple of the element size).
    fn from_le(bytes: &[u8]) -> Vec<Self>;
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for u8 {}
    impl Sealed for f32 {}
}

impl Element for u8 {
    const DTYPE: Dtype = Dtype::U8;
    fn extend_le(values: &[Self], out: &mut Vec<u8>) {
        out.extend_from_slice(values);
    }
    fn from_le(bytes: &[u8]) -> Vec<Self> {
        bytes.to_vec()
    }
}

impl Element for f32 {
    const DTYPE: Dtype = Dtype::F32;
    fn extend_le(values: &[Self], out: &mut Vec<u8>) {
        out.reserve(values.len() * 4);
        for v in values {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    fn from_le(bytes: &[u8]) -> Vec<Self> {
        bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    }
}

/// A dense row-major array of any rank, e.g. a `C x H x W` map crop; its
/// length is always the product of its shape.
#[derive(Clone, Debug, PartialEq)]
pub struct Array<T> {
    shape: Vec<usize>,
    data: Vec<T>,
}

impl<T> Array<T> {
    /// Wraps `data` with `shape`; `None` if the length is not the product of
    /// the shape.
    pub fn new(shape: Vec<usize>, data: Vec<T>) -> Option<Self> {
        (shape.iter().product::<usize>() == data.len()).then_some(Self { shape, data })
    }

    /// The dimensions, outermost first.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// The values, row-major.
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// Mutable values, row-major.
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// The shape and values.
    pub fn into_parts(self) -> (Vec<usize>, Vec<T>) {
        (self.shape, self.data)
    }
}

impl<T: Clone> Array<T> {
    /// An array of `shape` filled with `value`.
    pub fn filled(shape: Vec<usize>, value: T) -> Self {
        let n = shape.iter().product();
        Self {
            shape,
            data: vec![value; n],
        }
    }
}

/// Formats a shape as `[a, b, c]`.
pub(crate) fn shape_str(shape: &[usize]) -> String {
    format!("{shape:?}")
}

/// Appends one tensor message to `out` (which is cleared first).
pub(crate) fn encode<T: Element>(
    out: &mut Vec<u8>,
    id: u64,
    step: u32,
    shape: &[usize],
    values: &[T],
) -> Result<(), String> {
    if shape.is_empty() || shape.len() > MAX_NDIM {
        return Err(format!(
            "tensor rank must be 1 to {MAX_NDIM}, got shape {}",
            shape_str(shape)
        ));
    }
    if shape.iter().product::<usize>() != values.len() {
        return Err(format!(
            "shape {} needs {} values, got {}",
            shape_str(shape),
            shape.iter().product::<usize>(),
            values.len()
        ));
    }
    out.clear();
    out.extend_from_slice(&TENSOR_MAGIC);
    out.push(TENSOR_ENCODING_VERSION);
    out.push(T::DTYPE.code());
    out.push(shape.len() as u8);
    out.push(0);
    out.extend_from_slice(&id.to_le_bytes());
    out.extend_from_slice(&step.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    for &d in shape {
        let d = u32::try_from(d).map_err(|_| format!("dimension {d} does not fit in u32"))?;
        out.extend_from_slice(&d.to_le_bytes());
    }
    T::extend_le(values, out);
    Ok(())
}

/// A decoded tensor message header and a view of its values.
#[derive(Debug)]
pub(crate) struct TensorView<'a> {
    pub id: u64,
    pub step: u32,
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub bytes: &'a [u8],
}

impl TensorView<'_> {
    /// The values as an array of `T`; an error if the dtype differs.
    pub fn to_array<T: Element>(&self) -> Result<Array<T>, String> {
        if self.dtype != T::DTYPE {
            return Err(format!(
                "expected dtype {}, the message holds {}",
                T::DTYPE.name(),
                self.dtype.name()
            ));
        }
        Ok(Array {
            shape: self.shape.clone(),
            data: T::from_le(self.bytes),
        })
    }
}

/// Parses a tensor message, checking the magic, version, dtype and that the
/// payload length matches the dimensions.
pub(crate) fn decode(msg: &[u8]) -> Result<TensorView<'_>, String> {
    if msg.len() < TENSOR_HEADER_LEN {
        return Err(format!(
            "tensor message of {} bytes is shorter than the {TENSOR_HEADER_LEN}-byte header",
            msg.len()
        ));
    }
    if msg[0..4] != TENSOR_MAGIC {
        return Err(format!(
            "bad tensor magic {:?}, expected `L2MT`",
            &msg[0..4]
        ));
    }
    if msg[4] != TENSOR_ENCODING_VERSION {
        return Err(format!(
            "tensor encoding version {}, expected {TENSOR_ENCODING_VERSION}",
            msg[4]
        ));
    }
    let dtype = Dtype::from_code(msg[5]).ok_or_else(|| format!("unknown dtype code {}", msg[5]))?;
    let ndim = msg[6] as usize;
    if ndim == 0 || ndim > MAX_NDIM {
        return Err(format!("tensor rank {ndim} is not in 1..={MAX_NDIM}"));
    }
    let id = u64::from_le_bytes(msg[8..16].try_into().expect("8 bytes"));
    let step = u32::from_le_bytes(msg[16..20].try_into().expect("4 bytes"));
    let dims_end = TENSOR_HEADER_LEN + 4 * ndim;
    if msg.len() < dims_end {
        return Err(format!(
            "tensor message of {} bytes ends inside its {ndim} dimensions",
            msg.len()
        ));
    }
    let shape: Vec<usize> = msg[TENSOR_HEADER_LEN..dims_end]
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as usize)
        .collect();
    let expected = shape
        .iter()
        .try_fold(dtype.size(), |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| format!("shape {} overflows", shape_str(&shape)))?;
    let bytes = &msg[dims_end..];
    if bytes.len() != expected {
        return Err(format!(
            "shape {} of {} needs {expected} value bytes, the message has {}",
            shape_str(&shape),
            dtype.name(),
            bytes.len()
        ));
    }
    Ok(TensorView {
        id,
        step,
        dtype,
        shape,
        bytes,
    })
}

/// The schema data (a JSON descriptor) of a tensor channel.
pub(crate) fn schema_descriptor(dtype: Dtype, axes: &[&str], description: &str) -> Vec<u8> {
    serde_json::to_vec_pretty(&serde_json::json!({
        "encoding": "l2m.tensor",
        "version": TENSOR_ENCODING_VERSION,
        "dtype": dtype.name(),
        "axes": axes,
        "description": description,
        "layout": "little-endian: magic 'L2MT' (4 bytes), version u8, dtype u8 (1=u8, 2=f32), ndim u8, reserved u8, id u64, step u32, reserved u32, ndim x u32 dims (outermost first), then prod(dims) values row-major",
    }))
    .expect("static JSON")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_bytes_match_the_documented_layout() {
        let mut out = Vec::new();
        encode::<f32>(&mut out, 0x0102_0304_0506_0708, 9, &[1, 2], &[1.0, -2.5]).unwrap();
        // Hand-assembled expected bytes.
        let mut expected = b"L2MT".to_vec();
        expected.extend_from_slice(&[1, 2, 2, 0]);
        expected.extend_from_slice(&[8, 7, 6, 5, 4, 3, 2, 1]);
        expected.extend_from_slice(&[9, 0, 0, 0, 0, 0, 0, 0]);
        expected.extend_from_slice(&[1, 0, 0, 0, 2, 0, 0, 0]);
        expected.extend_from_slice(&[0x00, 0x00, 0x80, 0x3f]); // 1.0f32
        expected.extend_from_slice(&[0x00, 0x00, 0x20, 0xc0]); // -2.5f32
        assert_eq!(out, expected);
        let v = decode(&out).unwrap();
        assert_eq!(
            (v.id, v.step, v.dtype),
            (0x0102_0304_0506_0708, 9, Dtype::F32)
        );
        assert_eq!(v.to_array::<f32>().unwrap().data(), &[1.0, -2.5]);
        assert!(
            v.to_array::<u8>()
                .unwrap_err()
                .contains("expected dtype u8")
        );
    }

    #[test]
    fn malformed_messages_are_rejected() {
        let mut out = Vec::new();
        encode::<u8>(&mut out, 1, 2, &[2, 3], &[0, 1, 2, 3, 4, 5]).unwrap();
        assert!(
            decode(&out[..out.len() - 1])
                .unwrap_err()
                .contains("needs 6 value bytes")
        );
        assert!(decode(&out[..10]).unwrap_err().contains("shorter"));
        let mut bad = out.clone();
        bad[0] = b'X';
        assert!(decode(&bad).unwrap_err().contains("magic"));
        let mut bad = out.clone();
        bad[5] = 7;
        assert!(decode(&bad).unwrap_err().contains("dtype code 7"));
        assert!(encode::<u8>(&mut out, 0, 0, &[2, 2], &[0; 3]).is_err());
        assert!(encode::<u8>(&mut out, 0, 0, &[], &[]).is_err());
    }

    #[test]
    fn array_checks_length() {
        assert!(Array::new(vec![2, 3], vec![0u8; 6]).is_some());
        assert!(Array::new(vec![2, 3], vec![0u8; 5]).is_none());
        assert_eq!(Array::filled(vec![3, 4, 4], 0.5f32).data().len(), 48);
    }
}
