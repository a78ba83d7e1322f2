//! The global map's frame and the affine maps between crop and map cells.
//!
//! Cells are addressed by *continuous indices* `(row, col)` in which integer
//! values are cell centres. For an [`EgoGrid`] of side `G`, cell size `s` and
//! agent index `a = (G-1)/2`, seen from a pose with position `p`, forward `F`
//! and right `R`, the continuous index `(i, j)` is the world point
//! `p + F * (a - 0.5 - i) * s + R * (j - a + 0.5) * s`, the exact
//! continuation of [`EgoGrid::cell_center`]. The agent stands on the corner
//! shared by cells `(a-1, a-1)`, `(a-1, a)`, `(a, a-1)` and `(a, a)`
//! (continuous index `(a - 0.5, a - 0.5)`) and its cell, per
//! [`EgoGrid::cell_of`], is `(a, a)`.
//!
//! **Rotation centre (quirk Q16).** The reference rotates crops about pixel
//! `191.5` of a 384 grid while its agent cell is `191`, a self-consistent
//! sub-cell drift. We do not reproduce it: crops are placed by geometry, so
//! the rotation centre is the agent's true position, the corner at
//! continuous index `(a - 0.5, a - 0.5)` of both the crop and (for the start
//! pose) the global map. Because that is a cell corner, turns by multiples of
//! 90 degrees map cell centres to cell centres, and whole-cell moves shift
//! them by whole cells, so those transforms are exact.

use glam::Vec2;
use l2m_core::{EgoGrid, Pose2};

/// An affine map of the plane, `y = M x + t`, in `f64`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Affine2 {
    /// Row-major 2 x 2 matrix.
    pub m: [[f64; 2]; 2],
    /// Translation.
    pub t: [f64; 2],
}

impl Affine2 {
    /// Applies the map.
    pub fn apply(&self, x: [f64; 2]) -> [f64; 2] {
        [
            self.m[0][0] * x[0] + self.m[0][1] * x[1] + self.t[0],
            self.m[1][0] * x[0] + self.m[1][1] * x[1] + self.t[1],
        ]
    }

    /// `self` after `first`: `x -> self(first(x))`.
    pub fn after(&self, first: &Affine2) -> Affine2 {
        let a = &self.m;
        let b = &first.m;
        let m = [
            [
                a[0][0] * b[0][0] + a[0][1] * b[1][0],
                a[0][0] * b[0][1] + a[0][1] * b[1][1],
            ],
            [
                a[1][0] * b[0][0] + a[1][1] * b[1][0],
                a[1][0] * b[0][1] + a[1][1] * b[1][1],
            ],
        ];
        let t = self.apply(first.t);
        Affine2 { m, t }
    }

    /// The inverse map (the matrix must be invertible).
    pub fn inverse(&self) -> Affine2 {
        let [[a, b], [c, d]] = self.m;
        let det = a * d - b * c;
        let m = [[d / det, -b / det], [-c / det, a / det]];
        let t = [
            -(m[0][0] * self.t[0] + m[0][1] * self.t[1]),
            -(m[1][0] * self.t[0] + m[1][1] * self.t[1]),
        ];
        Affine2 { m, t }
    }

    /// Snaps matrix entries within `1e-6` of an integer and translations
    /// within `1e-4` cells of an integer to that integer, so that 90-degree
    /// turns and whole-cell moves given as `f32` poses (where `cos(pi/2)` is
    /// `-4.4e-8`, not 0) sample exactly at cell centres. The change is below
    /// `1e-4` cells anywhere in a 384 map.
    pub fn snapped(mut self) -> Affine2 {
        for row in &mut self.m {
            for v in row.iter_mut() {
                if (*v - v.round()).abs() < 1e-6 {
                    *v = v.round();
                }
            }
        }
        for v in &mut self.t {
            if (*v - v.round()).abs() < 1e-4 {
                *v = v.round();
            }
        }
        self
    }
}

/// Continuous index `(row, col)` of `grid` seen from `pose` to world `(x, y)`.
pub fn index_to_world(grid: &EgoGrid, pose: &Pose2) -> Affine2 {
    let s = grid.cell as f64;
    let a = grid.agent_cell() as f64;
    let (sy, cy) = (pose.yaw as f64).sin_cos();
    let f = [cy, sy];
    let r = [sy, -cy];
    let (px, py) = (pose.x as f64, pose.y as f64);
    // world = p + F * (a - 0.5 - i) s + R * (j - a + 0.5) s
    Affine2 {
        m: [[-s * f[0], s * r[0]], [-s * f[1], s * r[1]]],
        t: [
            px + (a - 0.5) * s * f[0] - (a - 0.5) * s * r[0],
            py + (a - 0.5) * s * f[1] - (a - 0.5) * s * r[1],
        ],
    }
}

/// The frame of a global map: the [`EgoGrid`] of the map (384 cells of
/// 0.1 m by default) placed at the episode's first pose, so the agent starts
/// at cell `(191, 191)` facing row 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapFrame {
    /// The first pose of the episode (world frame).
    pub start: Pose2,
    /// Geometry of the global grid.
    pub grid: EgoGrid,
}

impl MapFrame {
    /// A frame at `start`.
    pub fn new(start: Pose2, grid: EgoGrid) -> Self {
        Self { start, grid }
    }

    /// Side of the map, cells.
    pub fn size(&self) -> usize {
        self.grid.size
    }

    /// The global cell (row, col) containing world point `p`, as signed
    /// indices (may be outside the map).
    pub fn world_to_cell(&self, p: Vec2) -> (i64, i64) {
        self.grid.world_to_cell(&self.start, p)
    }

    /// The world point at the centre of global cell (row, col).
    pub fn cell_to_world(&self, row: i64, col: i64) -> Vec2 {
        self.grid.cell_to_world(&self.start, row, col)
    }

    /// The agent's global cell `(row, col)` at `pose` (the cell containing
    /// its position, per [`EgoGrid::cell_of`]); `None` outside the map.
    /// `(191, 191)` at the start pose of a 384 map. Note the order: the
    /// reference returns `(col, row)`.
    pub fn agent_cell(&self, pose: &Pose2) -> Option<(usize, usize)> {
        let (r, c) = self.world_to_cell(pose.position());
        self.grid.contains(r, c).then_some((r as usize, c as usize))
    }

    /// `pose` relative to the start: `x` forward and `y` left of the start
    /// pose, yaw relative to its yaw.
    pub fn relative_pose(&self, pose: &Pose2) -> Pose2 {
        pose.relative_to(&self.start)
    }

    /// Continuous global index to continuous index of `crop` seen from
    /// `pose` (snapped, see [`Affine2::snapped`]).
    pub fn global_to_crop(&self, pose: &Pose2, crop: &EgoGrid) -> Affine2 {
        let g2w = index_to_world(&self.grid, &self.start);
        let w2c = index_to_world(crop, pose).inverse();
        w2c.after(&g2w).snapped()
    }

    /// Continuous index of `crop` seen from `pose` to continuous global
    /// index (snapped).
    pub fn crop_to_global(&self, pose: &Pose2, crop: &EgoGrid) -> Affine2 {
        let c2w = index_to_world(crop, pose);
        let w2g = index_to_world(&self.grid, &self.start).inverse();
        w2g.after(&c2w).snapped()
    }
}
