//! The egocentric crop tensor: `C x G x G`, channel-major.

use l2m_core::Grid;

/// A `channels x size x size` egocentric tensor in the [`l2m_core::EgoGrid`]
/// frame (agent at cell `((G-1)/2, (G-1)/2)`, facing row 0, right toward
/// increasing column).
///
/// Layout: channel-major, then row-major: the value of channel `k` at
/// `(row, col)` is `data[(k * size + row) * size + col]`, so channel `k` is
/// the slice `data[k*size*size..(k+1)*size*size]`. This is the layout of a
/// PyTorch `C x H x W` tensor and of `l2m-map`'s layers.
#[derive(Clone, Debug, PartialEq)]
pub struct EgoCrop {
    /// Number of channels `C`.
    pub channels: usize,
    /// Side `G` in cells.
    pub size: usize,
    /// `C * G * G` values, channel-major.
    pub data: Vec<f32>,
}

impl EgoCrop {
    /// A crop filled with `value`.
    pub fn filled(channels: usize, size: usize, value: f32) -> Self {
        Self {
            channels,
            size,
            data: vec![value; channels * size * size],
        }
    }

    /// Number of cells per channel, `G * G`.
    pub fn plane(&self) -> usize {
        self.size * self.size
    }

    /// Channel `k` as a row-major `G x G` slice.
    pub fn channel(&self, k: usize) -> &[f32] {
        let n = self.plane();
        &self.data[k * n..(k + 1) * n]
    }

    /// Mutable channel `k`.
    pub fn channel_mut(&mut self, k: usize) -> &mut [f32] {
        let n = self.plane();
        &mut self.data[k * n..(k + 1) * n]
    }

    /// The value of channel `k` at `(row, col)`.
    pub fn at(&self, k: usize, row: usize, col: usize) -> f32 {
        assert!(
            k < self.channels && row < self.size && col < self.size,
            "crop index ({k}, {row}, {col}) out of {}x{}x{}",
            self.channels,
            self.size,
            self.size
        );
        self.data[(k * self.size + row) * self.size + col]
    }

    /// The `channels` values of cell `(row, col)`.
    pub fn cell(&self, row: usize, col: usize) -> Vec<f32> {
        (0..self.channels).map(|k| self.at(k, row, col)).collect()
    }

    /// Per-cell argmax over channels (first maximum wins), as a `G x G` grid.
    pub fn argmax(&self) -> Grid<u8> {
        let mut out = Grid::new(self.size, self.size, 0u8);
        out.data = l2m_core::image::channel_argmax(&self.data, self.channels);
        out
    }
}
