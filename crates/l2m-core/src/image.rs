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
