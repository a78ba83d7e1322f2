//! Grids: a dense 2-D array, the world top-down grid geometry, and the
//! egocentric crop geometry.

use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::geometry::Pose2;

/// Default map cell size, metres (reference: 0.1 m everywhere).
pub const CELL_SIZE: f32 = 0.1;
/// Default egocentric crop size, cells.
pub const CROP_SIZE: usize = 64;
/// Default global map size, cells.
pub const GLOBAL_SIZE: usize = 384;

/// A dense row-major 2-D array.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grid<T> {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    /// `rows * cols` values, row-major.
    pub data: Vec<T>,
}

impl<T: Clone> Grid<T> {
    /// A grid filled with `value`.
    pub fn new(rows: usize, cols: usize, value: T) -> Self {
        Self {
            rows,
            cols,
            data: vec![value; rows * cols],
        }
    }
}

impl<T> Grid<T> {
    /// Wraps existing row-major data. Panics if the length is not `rows * cols`.
    pub fn from_vec(rows: usize, cols: usize, data: Vec<T>) -> Self {
        assert_eq!(
            data.len(),
            rows * cols,
            "grid data length must be rows * cols"
        );
        Self { rows, cols, data }
    }

    /// True if `(row, col)` is inside the grid (signed indices allowed).
    pub fn contains(&self, row: i64, col: i64) -> bool {
        row >= 0 && col >= 0 && (row as usize) < self.rows && (col as usize) < self.cols
    }

    /// The value at `(row, col)`, or `None` outside.
    pub fn get(&self, row: i64, col: i64) -> Option<&T> {
        if self.contains(row, col) {
            Some(&self.data[row as usize * self.cols + col as usize])
        } else {
            None
        }
    }

    /// Linear index of `(row, col)`.
    pub fn index(&self, row: usize, col: usize) -> usize {
        debug_assert!(row < self.rows && col < self.cols);
        row * self.cols + col
    }
}

impl<T> std::ops::Index<(usize, usize)> for Grid<T> {
    type Output = T;
    fn index(&self, (r, c): (usize, usize)) -> &T {
        assert!(
            r < self.rows && c < self.cols,
            "grid index ({r}, {c}) out of {}x{}",
            self.rows,
            self.cols
        );
        &self.data[r * self.cols + c]
    }
}

impl<T> std::ops::IndexMut<(usize, usize)> for Grid<T> {
    fn index_mut(&mut self, (r, c): (usize, usize)) -> &mut T {
        assert!(
            r < self.rows && c < self.cols,
            "grid index ({r}, {c}) out of {}x{}",
            self.rows,
            self.cols
        );
        &mut self.data[r * self.cols + c]
    }
}

/// Geometry of a north-up world grid: row 0 is the north edge.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// West edge (`x` of column 0's left side), metres.
    pub x_min: f32,
    /// North edge (`y` of row 0's top side), metres.
    pub y_max: f32,
    /// Cell side, metres.
    pub cell: f32,
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
}

impl GridSpec {
    /// The smallest grid of cell size `cell` covering the rectangle
    /// `[min, max]`, plus `margin` cells on every side.
    pub fn covering(min: Vec2, max: Vec2, cell: f32, margin: usize) -> Self {
        let m = margin as f32 * cell;
        let cols = (((max.x - min.x) + 2.0 * m) / cell).ceil().max(1.0) as usize;
        let rows = (((max.y - min.y) + 2.0 * m) / cell).ceil().max(1.0) as usize;
        Self {
            x_min: min.x - m,
            y_max: max.y + m,
            cell,
            rows,
            cols,
        }
    }

    /// The (row, col) containing world point `p`, as signed indices (may be
    /// outside the grid).
    pub fn world_to_cell(&self, p: Vec2) -> (i64, i64) {
        let col = ((p.x - self.x_min) / self.cell).floor() as i64;
        let row = ((self.y_max - p.y) / self.cell).floor() as i64;
        (row, col)
    }

    /// The world point at the centre of cell (row, col).
    pub fn cell_center(&self, row: i64, col: i64) -> Vec2 {
        Vec2::new(
            self.x_min + (col as f32 + 0.5) * self.cell,
            self.y_max - (row as f32 + 0.5) * self.cell,
        )
    }

    /// True if the signed cell is inside.
    pub fn contains(&self, row: i64, col: i64) -> bool {
        row >= 0 && col >= 0 && (row as usize) < self.rows && (col as usize) < self.cols
    }

    /// A grid of this shape filled with `value`.
    pub fn grid<T: Clone>(&self, value: T) -> Grid<T> {
        Grid::new(self.rows, self.cols, value)
    }
}

/// Geometry of an egocentric crop: the agent at cell `(a, a)` with
/// `a = (size - 1) / 2`, facing row 0, its right toward increasing column.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EgoGrid {
    /// Crop side in cells (64 by default).
    pub size: usize,
    /// Cell side, metres (0.1 by default).
    pub cell: f32,
}

impl Default for EgoGrid {
    fn default() -> Self {
        Self {
            size: CROP_SIZE,
            cell: CELL_SIZE,
        }
    }
}

impl EgoGrid {
    /// A crop geometry.
    pub fn new(size: usize, cell: f32) -> Self {
        Self { size, cell }
    }

    /// The agent's cell index along both axes (`31` for 64, `191` for 384).
    pub fn agent_cell(&self) -> usize {
        (self.size - 1) / 2
    }

    /// The (row, col) of a point `forward` m ahead of and `right` m to the
    /// right of the agent, as signed indices (the reference discretisation,
    /// section 3.4: `row = a + floor(-forward / s)`, `col = a + floor(right / s)`).
    pub fn cell_of(&self, forward: f32, right: f32) -> (i64, i64) {
        let a = self.agent_cell() as i64;
        let row = a + (-forward / self.cell).floor() as i64;
        let col = a + (right / self.cell).floor() as i64;
        (row, col)
    }

    /// The (forward, right) metres of the centre of cell (row, col).
    pub fn cell_center(&self, row: i64, col: i64) -> (f32, f32) {
        let a = self.agent_cell() as f32;
        let forward = -((row as f32 - a) + 0.5) * self.cell;
        let right = ((col as f32 - a) + 0.5) * self.cell;
        (forward, right)
    }

    /// The crop cell of world point `p` seen from `pose`.
    pub fn world_to_cell(&self, pose: &Pose2, p: Vec2) -> (i64, i64) {
        let (f, r) = pose.world_to_ego(p);
        self.cell_of(f, r)
    }

    /// The world point at the centre of crop cell (row, col) seen from `pose`.
    pub fn cell_to_world(&self, pose: &Pose2, row: i64, col: i64) -> Vec2 {
        let (f, r) = self.cell_center(row, col);
        pose.ego_to_world(f, r)
    }

    /// True if the signed cell is inside the crop.
    pub fn contains(&self, row: i64, col: i64) -> bool {
        row >= 0 && col >= 0 && (row as usize) < self.size && (col as usize) < self.size
    }
}

/// A `C x G x G` egocentric crop kept as one window of its cells: every
/// cell outside the window holds `fill` in every channel. A single depth
/// frame touches a few thousand cells of the reference's 384 x 384 grid,
/// so projection and registration work on the window instead of
/// writing and scanning the whole crop; [`WindowedCrop::to_dense`] gives
/// the dense crop back, value for value.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowedCrop {
    /// Number of channels `C`.
    pub channels: usize,
    /// The crop's geometry (side `G`).
    pub grid: EgoGrid,
    /// The value of every channel outside the window.
    pub fill: f32,
    /// First row of the window.
    pub row0: usize,
    /// First column of the window.
    pub col0: usize,
    /// Rows of the window (0: no cell differs from `fill`).
    pub rows: usize,
    /// Columns of the window.
    pub cols: usize,
    /// `C * rows * cols` values, channel-major, row-major within the window.
    pub data: Vec<f32>,
}

impl WindowedCrop {
    /// A crop whose every cell holds `fill` (an empty window).
    pub fn uniform(channels: usize, grid: EgoGrid, fill: f32) -> Self {
        Self {
            channels,
            grid,
            fill,
            row0: 0,
            col0: 0,
            rows: 0,
            cols: 0,
            data: Vec::new(),
        }
    }

    /// Cells per channel of the window, `rows * cols`.
    pub fn window_area(&self) -> usize {
        self.rows * self.cols
    }

    /// True if the window lies inside the crop and `data` has
    /// `channels * rows * cols` values.
    pub fn is_consistent(&self) -> bool {
        self.row0 + self.rows <= self.grid.size
            && self.col0 + self.cols <= self.grid.size
            && self.data.len() == self.channels * self.window_area()
    }

    /// The value of channel `k` at crop cell `(row, col)`.
    pub fn get(&self, k: usize, row: usize, col: usize) -> f32 {
        if row >= self.row0
            && row < self.row0 + self.rows
            && col >= self.col0
            && col < self.col0 + self.cols
        {
            self.data[k * self.window_area() + (row - self.row0) * self.cols + (col - self.col0)]
        } else {
            self.fill
        }
    }

    /// The dense `C x G x G` crop (channel-major).
    pub fn to_dense(&self) -> Vec<f32> {
        let g = self.grid.size;
        let mut out = vec![self.fill; self.channels * g * g];
        let area = self.window_area();
        for k in 0..self.channels {
            for r in 0..self.rows {
                let src = &self.data[k * area + r * self.cols..][..self.cols];
                let dst = k * g * g + (self.row0 + r) * g + self.col0;
                out[dst..dst + self.cols].copy_from_slice(src);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_grid_row_zero_is_north() {
        let g = GridSpec {
            x_min: 0.0,
            y_max: 10.0,
            cell: 0.1,
            rows: 100,
            cols: 100,
        };
        assert_eq!(g.world_to_cell(Vec2::new(0.05, 9.95)), (0, 0));
        assert_eq!(g.world_to_cell(Vec2::new(0.15, 9.75)), (2, 1));
        let c = g.cell_center(2, 1);
        assert!((c.x - 0.15).abs() < 1e-5 && (c.y - 9.75).abs() < 1e-5);
        assert_eq!(g.world_to_cell(c), (2, 1));
    }

    #[test]
    fn ego_agent_cell_matches_reference() {
        assert_eq!(EgoGrid::new(64, 0.1).agent_cell(), 31);
        assert_eq!(EgoGrid::new(384, 0.1).agent_cell(), 191);
    }

    #[test]
    fn ego_discretisation_matches_reference_formula() {
        // Reference (G = 384): a point f ahead and r right lands at
        // row 190 - floor(f/0.1) (f/0.1 not an integer), col 191 + floor(r/0.1).
        let e = EgoGrid::new(384, 0.1);
        for &(f, r) in &[
            (0.25f32, 0.37f32),
            (1.05, -0.42),
            (2.95, 0.01),
            (0.01, -0.01),
        ] {
            let (row, col) = e.cell_of(f, r);
            assert_eq!(row, 190 - (f / 0.1).floor() as i64, "f={f}");
            assert_eq!(col, 191 + (r / 0.1).floor() as i64, "r={r}");
        }
    }

    #[test]
    fn ego_cell_centres_round_trip_through_world() {
        let e = EgoGrid::default();
        let pose = Pose2::new(2.0, -3.0, 1.1);
        for (row, col) in [(0i64, 0i64), (31, 31), (10, 50), (63, 2)] {
            let w = e.cell_to_world(&pose, row, col);
            assert_eq!(e.world_to_cell(&pose, w), (row, col));
        }
    }

    #[test]
    fn ego_rows_point_forward_cols_point_right() {
        let e = EgoGrid::default();
        // Facing north: a point north of the agent is in a lower row.
        let pose = Pose2::new(0.0, 0.0, std::f32::consts::FRAC_PI_2);
        let (row, col) = e.world_to_cell(&pose, Vec2::new(0.05, 1.05));
        assert_eq!((row, col), (31 - 11, 31));
        // East is to the right when facing north.
        let (row, col) = e.world_to_cell(&pose, Vec2::new(1.05, -0.05));
        assert_eq!((row, col), (31, 31 + 10));
    }
}
