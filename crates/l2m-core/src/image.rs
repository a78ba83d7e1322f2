//! A minimal interleaved image buffer.

use serde::{Deserialize, Serialize};

/// An image of `height` rows and `width` columns with `channels` interleaved
/// values per pixel, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Image<T> {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Values per pixel.
    pub channels: usize,
    /// `width * height * channels` values.
    pub data: Vec<T>,
}

impl<T: Clone> Image<T> {
    /// An image filled with `value`.
    pub fn new(width: usize, height: usize, channels: usize, value: T) -> Self {
        Self {
            width,
            height,
            channels,
            data: vec![value; width * height * channels],
        }
    }
}

impl<T> Image<T> {
    /// Wraps data; panics if its length does not match.
    pub fn from_vec(width: usize, height: usize, channels: usize, data: Vec<T>) -> Self {
        assert_eq!(
            data.len(),
            width * height * channels,
            "image data length mismatch"
        );
        Self {
            width,
            height,
            channels,
            data,
        }
    }

    /// The values of pixel (u = column, v = row).
    pub fn pixel(&self, u: usize, v: usize) -> &[T] {
        let i = (v * self.width + u) * self.channels;
        &self.data[i..i + self.channels]
    }

    /// Mutable values of pixel (u, v).
    pub fn pixel_mut(&mut self, u: usize, v: usize) -> &mut [T] {
        let i = (v * self.width + u) * self.channels;
        &mut self.data[i..i + self.channels]
    }
}

/// 8-bit RGB.
pub type RgbImage = Image<u8>;
/// Planar depth in metres, one channel.
pub type DepthImage = Image<f32>;
/// Semantic class indices (0..27), one channel.
pub type LabelImage = Image<u8>;

/// Per-cell argmax of `classes` channel-major planes (`classes x n`
/// values), taking the first maximum on ties (as `torch.argmax` does); an
/// empty result when `classes` is 0 or does not divide the length.
pub fn channel_argmax(planes: &[f32], classes: usize) -> Vec<u8> {
    if classes == 0 || !planes.len().is_multiple_of(classes) {
        return Vec::new();
    }
    let n = planes.len() / classes;
    let mut best = vec![0u8; n];
    let mut val = planes[..n].to_vec();
    for k in 1..classes {
        let p = &planes[k * n..(k + 1) * n];
        for i in 0..n {
            if p[i] > val[i] {
                val[i] = p[i];
                best[i] = k as u8;
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_argmax_takes_the_first_maximum() {
        // 3 planes of 3 cells: cell 0 -> 1, cell 1 ties 0 and 2 -> 0, cell 2 -> 2.
        let p = [0.2, 0.5, 0.1, 0.7, 0.0, 0.2, 0.1, 0.5, 0.7];
        assert_eq!(channel_argmax(&p, 3), vec![1, 0, 2]);
        assert!(channel_argmax(&p, 2).is_empty());
        assert!(channel_argmax(&p, 0).is_empty());
    }
}
