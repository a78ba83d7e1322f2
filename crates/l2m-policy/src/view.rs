//! The borrowed map view the policies read, and the heading convention.
//!
//! # Frame
//!
//! The global map is laid out in the ego frame of the episode's **first**
//! pose (reference section 5.1): row 0 is "up", the start heading; columns
//! grow to the start's right. The agent's heading in this frame is
//! `yaw_map = yaw - start_yaw` (wrapped): `0` faces row 0, positive values
//! are counter-clockwise as drawn (left turns increase it).
//!
//! A grid direction `(drow, dcol)` has the heading angle
//! [`direction_angle`]` = atan2(-dcol, -drow)`: up `(-1, 0)` is `0`, left
//! `(0, -1)` is `+pi/2`, right `(0, 1)` is `-pi/2`, down `(1, 0)` is `pi`.
//! Conversely a heading `phi` points along [`heading_vector`]
//! `(drow, dcol) = (-cos phi, -sin phi)` and its right-hand side along
//! `(-sin phi, cos phi)`.

use l2m_core::classes::{NUM_OCCUPANCY, NUM_SEMANTIC};
use l2m_core::{OccupancyClass, SemanticClass, wrap_angle};

/// A map cell, `(row, col)`.
pub type Cell = (usize, usize);

/// An inconsistent [`MapView`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// A slice has the wrong length for the view's `rows x cols`.
    #[error(
        "map view field `{field}` has {got} values, expected {expected} ({channels} x {rows} x {cols})"
    )]
    Shape {
        /// The field of [`MapView`].
        field: &'static str,
        /// Its length.
        got: usize,
        /// The expected length.
        expected: usize,
        /// Channels expected.
        channels: usize,
        /// Rows of the view.
        rows: usize,
        /// Columns of the view.
        cols: usize,
    },
    /// The view is empty or its cell size is not a positive finite number.
    #[error(
        "map view geometry invalid: {rows} x {cols} cells of {cell_size} m (expected non-empty, cell size > 0)"
    )]
    Geometry {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// Cell side, metres.
        cell_size: f32,
    },
    /// The agent cell lies outside the view.
    #[error("map view `agent_cell` ({row}, {col}) is outside the {rows} x {cols} map")]
    AgentOutside {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
        /// Rows of the view.
        rows: usize,
        /// Columns of the view.
        cols: usize,
    },
}

/// A borrowed view of the agent's global map, as the map crate hands it out.
///
/// All slices are channel-major `C x H x W` (`index = (c * rows + row) * cols + col`).
#[derive(Clone, Copy, Debug)]
pub struct MapView<'a> {
    /// Rows (`H`).
    pub rows: usize,
    /// Columns (`W`).
    pub cols: usize,
    /// Cell side, metres (0.1 by default).
    pub cell_size: f32,
    /// Occupancy probabilities `P`, 3 channels (0 void, 1 occupied, 2 free).
    pub occupancy: &'a [f32],
    /// Semantic probabilities `M`, 27 channels, if the agent holds one.
    pub semantic: Option<&'a [f32]>,
    /// Per-class uncertainty `V`, 27 channels, if the agent holds one.
    pub uncertainty: Option<&'a [f32]>,
    /// Explored mask (`max_k P_k > 0.5`), `H x W`.
    pub explored: &'a [bool],
    /// How many map-predictor crops have covered each cell, `H x W`, if the
    /// agent holds a learned map: a cell with a count above 0 has been
    /// predicted ("hallucinated") at least once.
    pub coverage: Option<&'a [u32]>,
    /// The agent's cell.
    pub agent_cell: Cell,
    /// The agent's heading in the map frame, radians (`yaw - start_yaw`).
    pub agent_yaw_in_map: f32,
}

impl<'a> MapView<'a> {
    /// Checks every slice length against `rows x cols` and the agent cell.
    pub fn validate(&self) -> Result<(), MapError> {
        let (rows, cols) = (self.rows, self.cols);
        if rows == 0 || cols == 0 || !(self.cell_size.is_finite() && self.cell_size > 0.0) {
            return Err(MapError::Geometry {
                rows,
                cols,
                cell_size: self.cell_size,
            });
        }
        let hw = rows * cols;
        let check = |field: &'static str, got: usize, channels: usize| {
            if got == channels * hw {
                Ok(())
            } else {
                Err(MapError::Shape {
                    field,
                    got,
                    expected: channels * hw,
                    channels,
                    rows,
                    cols,
                })
            }
        };
        check("occupancy", self.occupancy.len(), NUM_OCCUPANCY)?;
        if let Some(s) = self.semantic {
            check("semantic", s.len(), NUM_SEMANTIC)?;
        }
        if let Some(u) = self.uncertainty {
            check("uncertainty", u.len(), NUM_SEMANTIC)?;
        }
        check("explored", self.explored.len(), 1)?;
        if let Some(c) = self.coverage {
            check("coverage", c.len(), 1)?;
        }
        let (row, col) = self.agent_cell;
        if row >= rows || col >= cols {
            return Err(MapError::AgentOutside {
                row,
                col,
                rows,
                cols,
            });
        }
        Ok(())
    }

    /// Flat index of a cell within one channel.
    pub fn index(&self, cell: Cell) -> usize {
        cell.0 * self.cols + cell.1
    }

    /// The cell of a flat index.
    pub fn cell_of(&self, index: usize) -> Cell {
        (index / self.cols, index % self.cols)
    }

    /// True if the signed cell lies inside the map.
    pub fn contains(&self, row: i64, col: i64) -> bool {
        row >= 0 && col >= 0 && (row as usize) < self.rows && (col as usize) < self.cols
    }

    /// Occupancy probability of class `class` at flat index `i`.
    pub fn occupancy_at(&self, class: OccupancyClass, i: usize) -> f32 {
        self.occupancy[class.index() * self.rows * self.cols + i]
    }

    /// The probability of `class` at flat index `i` in the semantic map, if any.
    pub fn semantic_at(&self, class: SemanticClass, i: usize) -> Option<f32> {
        self.semantic
            .map(|s| s[class.index() * self.rows * self.cols + i])
    }

    /// The `class` channel of the semantic map (`H x W`), if any.
    pub fn semantic_channel(&self, class: SemanticClass) -> Option<&'a [f32]> {
        let hw = self.rows * self.cols;
        self.semantic
            .map(|s| &s[class.index() * hw..(class.index() + 1) * hw])
    }

    /// Euclidean distance in metres between two cells (centre to centre).
    pub fn distance_m(&self, a: Cell, b: Cell) -> f32 {
        cell_distance(a, b) * self.cell_size
    }
}

/// Euclidean distance between two cells, in cells.
pub fn cell_distance(a: Cell, b: Cell) -> f32 {
    let dr = a.0 as f32 - b.0 as f32;
    let dc = a.1 as f32 - b.1 as f32;
    (dr * dr + dc * dc).sqrt()
}

/// The heading angle of the grid direction `(drow, dcol)`: `atan2(-dcol, -drow)`,
/// counter-clockwise, `0` toward row 0 (see the module documentation).
pub fn direction_angle(drow: f32, dcol: f32) -> f32 {
    wrap_angle((-dcol).atan2(-drow))
}

/// The unit grid direction `(drow, dcol)` of heading `phi`.
pub fn heading_vector(phi: f32) -> (f32, f32) {
    (-phi.cos(), -phi.sin())
}

/// The unit grid direction `(drow, dcol)` to the right of heading `phi`.
pub fn right_vector(phi: f32) -> (f32, f32) {
    (-phi.sin(), phi.cos())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::{FRAC_PI_2, PI};

    fn close(a: f32, b: f32) -> bool {
        (wrap_angle(a - b)).abs() < 1e-5
    }

    #[test]
    fn direction_angles_follow_the_map_convention() {
        assert!(close(direction_angle(-1.0, 0.0), 0.0), "up is heading 0");
        assert!(close(direction_angle(0.0, -1.0), FRAC_PI_2), "left is +90");
        assert!(close(direction_angle(0.0, 1.0), -FRAC_PI_2), "right is -90");
        assert!(close(direction_angle(1.0, 0.0), PI), "down is 180");
        assert!(
            close(direction_angle(-1.0, -1.0), PI / 4.0),
            "up-left is +45"
        );
    }

    #[test]
    fn heading_vectors_invert_direction_angle() {
        for phi in [-3.0f32, -1.2, 0.0, 0.3, 1.57, 2.9] {
            let (dr, dc) = heading_vector(phi);
            assert!(close(direction_angle(dr, dc), phi), "phi {phi}");
            let (rr, rc) = right_vector(phi);
            // The right-hand side is the heading turned clockwise by 90 degrees.
            assert!(close(direction_angle(rr, rc), phi - FRAC_PI_2), "phi {phi}");
        }
        let (rr, rc) = right_vector(0.0);
        assert!((rr - 0.0).abs() < 1e-6 && (rc - 1.0).abs() < 1e-6);
    }

    #[test]
    fn validate_names_the_bad_field() {
        let occ = vec![0.0f32; 3 * 4 * 5];
        let explored = vec![false; 4 * 5];
        let sem = vec![0.0f32; 26 * 4 * 5];
        let mut v = MapView {
            rows: 4,
            cols: 5,
            cell_size: 0.1,
            occupancy: &occ,
            semantic: None,
            uncertainty: None,
            explored: &explored,
            coverage: None,
            agent_cell: (1, 1),
            agent_yaw_in_map: 0.0,
        };
        assert!(v.validate().is_ok());
        v.semantic = Some(&sem);
        let err = v.validate().unwrap_err();
        assert!(
            err.to_string()
                .contains("`semantic` has 520 values, expected 540")
        );
        v.semantic = None;
        v.agent_cell = (4, 0);
        assert!(matches!(v.validate(), Err(MapError::AgentOutside { .. })));
    }
}
