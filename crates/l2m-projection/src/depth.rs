//! Depth to camera points, the reference point filters, the occupancy label
//! of a point and the per-cell occupancy construction (reference sections
//! 3.1 to 3.6).

use glam::Vec3;
use l2m_core::classes::NUM_OCCUPANCY;
use l2m_core::image::DepthImage;
use l2m_core::{CameraIntrinsics, EgoGrid, Grid, OccupancyClass, WindowedCrop};

use crate::crop::EgoCrop;
use crate::error::ProjectionError;

/// The constant the reference adds to a non-zero count (sections 3.6, 3.7).
pub const COUNT_EPS: f32 = 1e-5;

/// What to do with a point whose cell falls outside the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum OutOfGrid {
    /// Clamp the row and column to `[0, G-1]`, as the reference does
    /// (quirk Q14). With the default 3 m depth filter no point leaves a
    /// 64-cell crop, so this only matters for other parameters.
    #[default]
    Clamp,
    /// Drop the point.
    Drop,
}

/// The point filters and the occupancy threshold, expressed relative to the
/// floor so that other camera heights work.
///
/// The reference (camera 1.25 m above the floor) keeps points with
/// `0.5 < d < 3.0` m and camera-frame `Y < 1.0`, and labels a point occupied
/// if `Y > -1.0`. A point's height above the floor is
/// `camera_height + Y` (the camera is level), so these are
/// `height < 2.25` m and `height > 0.25` m: the defaults here. The comparison
/// is made in the camera frame against `max_height - camera_height` and
/// `obstacle_height - camera_height`, which are exactly `1.0` and `-1.0` for
/// the reference camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectionParams {
    /// Keep points with planar depth strictly above this, metres (0.5).
    pub min_depth: f32,
    /// Keep points with planar depth strictly below this, metres (3.0).
    pub max_depth: f32,
    /// Keep points strictly lower than this above the floor, metres (2.25).
    pub max_height: f32,
    /// A kept point strictly higher than this above the floor is occupied,
    /// otherwise free, metres (0.25).
    pub obstacle_height: f32,
    /// Handling of points outside the grid (reference: clamp).
    pub out_of_grid: OutOfGrid,
}

impl Default for ProjectionParams {
    fn default() -> Self {
        Self {
            min_depth: 0.5,
            max_depth: 3.0,
            max_height: 2.25,
            obstacle_height: 0.25,
            out_of_grid: OutOfGrid::Clamp,
        }
    }
}

impl ProjectionParams {
    /// Checks that the thresholds are finite and ordered.
    pub fn validate(&self) -> Result<(), ProjectionError> {
        let finite = |name: &'static str, value: f32| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(ProjectionError::InvalidParameter {
                    name,
                    value,
                    expected: "a finite number",
                })
            }
        };
        finite("min_depth", self.min_depth)?;
        finite("max_depth", self.max_depth)?;
        finite("max_height", self.max_height)?;
        finite("obstacle_height", self.obstacle_height)?;
        if self.min_depth < 0.0 {
            return Err(ProjectionError::InvalidParameter {
                name: "min_depth",
                value: self.min_depth,
                expected: "at least 0",
            });
        }
        if self.max_depth <= self.min_depth {
            return Err(ProjectionError::InvalidParameter {
                name: "max_depth",
                value: self.max_depth,
                expected: "greater than min_depth",
            });
        }
        Ok(())
    }

    /// The camera-frame `Y` bound of the height filter (`Y < bound`).
    pub fn max_camera_y(&self, camera: &CameraIntrinsics) -> f32 {
        self.max_height - camera.camera_height
    }

    /// The camera-frame `Y` above which a point is occupied.
    pub fn obstacle_camera_y(&self, camera: &CameraIntrinsics) -> f32 {
        self.obstacle_height - camera.camera_height
    }

    /// True if a point at planar depth `d` and camera-frame `y` passes the
    /// depth and height filters.
    pub fn keeps(&self, camera: &CameraIntrinsics, d: f32, y: f32) -> bool {
        d > self.min_depth && d < self.max_depth && y < self.max_camera_y(camera)
    }

    /// The occupancy label of a kept point at camera-frame `y`.
    pub fn label(&self, camera: &CameraIntrinsics, y: f32) -> OccupancyClass {
        if y > self.obstacle_camera_y(camera) {
            OccupancyClass::Occupied
        } else {
            OccupancyClass::Free
        }
    }

    /// The egocentric cell of camera-frame point `p`: forward `-Z`, right
    /// `X`, discretised by [`EgoGrid::cell_of`]; `None` if it falls outside
    /// the grid and [`OutOfGrid::Drop`] is set.
    pub fn cell(&self, grid: &EgoGrid, p: Vec3) -> Option<(usize, usize)> {
        let (forward, right) = ego_offsets(p);
        let (row, col) = grid.cell_of(forward, right);
        if grid.contains(row, col) {
            return Some((row as usize, col as usize));
        }
        match self.out_of_grid {
            OutOfGrid::Drop => None,
            OutOfGrid::Clamp => {
                let hi = grid.size as i64 - 1;
                Some((row.clamp(0, hi) as usize, col.clamp(0, hi) as usize))
            }
        }
    }
}

/// (forward, right) metres of camera-frame point `p` relative to the agent:
/// the camera looks along `-Z` and its `X` is the agent's right.
pub fn ego_offsets(p: Vec3) -> (f32, f32) {
    (-p.z, p.x)
}

/// A back-projected depth pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraPoint {
    /// Pixel column.
    pub u: usize,
    /// Pixel row.
    pub v: usize,
    /// Planar depth, metres.
    pub depth: f32,
    /// Camera-frame point (`X` right, `Y` up, `Z` backwards).
    pub point: Vec3,
}

/// A depth value counts as a return if it is finite and positive; NaN,
/// infinities, zero and negative values are "no return" and produce no point.
pub fn is_return(d: f32) -> bool {
    d.is_finite() && d > 0.0
}

pub(crate) fn check_depth(
    depth: &DepthImage,
    camera: &CameraIntrinsics,
) -> Result<(), ProjectionError> {
    if depth.width != camera.width || depth.height != camera.height || depth.channels != 1 {
        return Err(ProjectionError::DepthShape {
            width: depth.width,
            height: depth.height,
            channels: depth.channels,
            expected_width: camera.width,
            expected_height: camera.height,
        });
    }
    if depth.width == 0 || depth.height == 0 {
        return Err(ProjectionError::EmptyImage {
            what: "depth",
            width: depth.width,
            height: depth.height,
        });
    }
    Ok(())
}

/// Back-projects every returning pixel of a planar depth image (metres) with
/// the reference camera model ([`CameraIntrinsics::unproject`]), unfiltered.
/// Pixels without a return (see [`is_return`]) are skipped.
pub fn camera_points(
    depth: &DepthImage,
    camera: &CameraIntrinsics,
) -> Result<Vec<CameraPoint>, ProjectionError> {
    check_depth(depth, camera)?;
    let mut out = Vec::with_capacity(depth.width * depth.height);
    visit_points(depth, camera, |_, _| true, |p| out.push(*p));
    Ok(out)
}

/// The points of [`camera_points`] that pass the reference filters
/// (`min_depth < d < max_depth`, height below `max_height`).
pub fn filtered_points(
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    params: &ProjectionParams,
) -> Result<Vec<CameraPoint>, ProjectionError> {
    let mut out = Vec::new();
    for_each_filtered_point(depth, camera, params, |p| out.push(*p))?;
    Ok(out)
}

/// Calls `f` on each point of [`filtered_points`], in pixel order, without
/// collecting them (the per-step occupancy crops only bin them).
fn for_each_filtered_point(
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    params: &ProjectionParams,
    f: impl FnMut(&CameraPoint),
) -> Result<(), ProjectionError> {
    params.validate()?;
    check_depth(depth, camera)?;
    visit_points(depth, camera, |d, y| params.keeps(camera, d, y), f);
    Ok(())
}

/// The one back-projection loop: every returning pixel of a checked depth
/// image whose planar depth and camera-frame `y` pass `keep`, in pixel
/// order (rows top to bottom).
fn visit_points(
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    keep: impl Fn(f32, f32) -> bool,
    mut f: impl FnMut(&CameraPoint),
) {
    let rays = camera.ray_table();
    for (v, row) in depth.data.chunks_exact(depth.width).enumerate() {
        for (u, &d) in row.iter().enumerate() {
            if !is_return(d) {
                continue;
            }
            let point = rays.unproject(u, v, d);
            if keep(d, point.y) {
                f(&CameraPoint {
                    u,
                    v,
                    depth: d,
                    point,
                });
            }
        }
    }
}

/// Per-cell counts of occupied- and free-labelled points of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyCounts {
    /// Geometry of the grid.
    pub grid: EgoGrid,
    /// Occupied-labelled points per cell, `G x G`.
    pub occupied: Grid<u32>,
    /// Free-labelled points per cell, `G x G`.
    pub free: Grid<u32>,
}

impl OccupancyCounts {
    /// The reference per-cell probabilities (section 3.6) as a `3 x G x G`
    /// crop: every channel starts at 1/3; in a cell with `n_k > 0` points of
    /// class `k` (occupied or free), channel `k` becomes `n_k + 1e-5`; the
    /// void channel stays 1/3; then each cell is divided by its sum. Cells
    /// without points stay `(1/3, 1/3, 1/3)`.
    pub fn probabilities(&self) -> EgoCrop {
        let g = self.grid.size;
        let n = g * g;
        let third = 1.0f32 / 3.0;
        let mut crop = EgoCrop::filled(NUM_OCCUPANCY, g, third);
        for i in 0..n {
            if let Some(p) = cell_probabilities(self.occupied.data[i], self.free.data[i]) {
                for (k, pk) in p.into_iter().enumerate() {
                    crop.data[k * n + i] = pk;
                }
            }
        }
        crop
    }
}

/// The reference probabilities of one cell with `occ` occupied- and `free`
/// free-labelled points ([`OccupancyCounts::probabilities`]); `None` for a
/// cell without points (it stays uniform).
fn cell_probabilities(occ: u32, free: u32) -> Option<[f32; NUM_OCCUPANCY]> {
    if occ == 0 && free == 0 {
        return None;
    }
    let third = 1.0f32 / 3.0;
    let mut p = [third; NUM_OCCUPANCY];
    if occ > 0 {
        p[OccupancyClass::Occupied.index()] = occ as f32 + COUNT_EPS;
    }
    if free > 0 {
        p[OccupancyClass::Free.index()] = free as f32 + COUNT_EPS;
    }
    let s: f32 = p.iter().sum();
    Some(p.map(|pk| pk / s))
}

/// Counts the occupied- and free-labelled filtered points of one depth image
/// per egocentric cell.
pub fn occupancy_counts(
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    params: &ProjectionParams,
    grid: &EgoGrid,
) -> Result<OccupancyCounts, ProjectionError> {
    let g = grid.size;
    let mut occupied = Grid::new(g, g, 0u32);
    let mut free = Grid::new(g, g, 0u32);
    for_each_filtered_point(depth, camera, params, |p| {
        let Some((row, col)) = params.cell(grid, p.point) else {
            return;
        };
        match params.label(camera, p.point.y) {
            OccupancyClass::Occupied => occupied[(row, col)] += 1,
            _ => free[(row, col)] += 1,
        }
    })?;
    Ok(OccupancyCounts {
        grid: *grid,
        occupied,
        free,
    })
}

/// The egocentric occupancy crop of one depth image: `3 x G x G`
/// (channels void, occupied, free), the reference construction of
/// section 3.6 (see [`OccupancyCounts::probabilities`]).
///
/// Use `EgoGrid::default()` (64) for the predictor-sized crop and
/// `EgoGrid::new(384, 0.1)` for the reference's full-size single-frame grid;
/// the 64 crop is exactly rows and columns `160..224` of the 384 grid.
pub fn occupancy_crop(
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    params: &ProjectionParams,
    grid: &EgoGrid,
) -> Result<EgoCrop, ProjectionError> {
    Ok(occupancy_counts(depth, camera, params, grid)?.probabilities())
}

/// [`occupancy_crop`] as a [`WindowedCrop`]: the window is the bounding box
/// of the cells that received a point, every other cell is the uniform
/// `1/3`. The values are [`occupancy_crop`]'s, bit for bit (the same
/// points, counts and per-cell arithmetic); only the cells no point fell
/// in are not written. What the agent registers each step: a frame's
/// points cover a few thousand of the 384 x 384 grid's cells.
pub fn occupancy_crop_windowed(
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    params: &ProjectionParams,
    grid: &EgoGrid,
) -> Result<WindowedCrop, ProjectionError> {
    let third = 1.0f32 / 3.0;
    // The cell and label of every filtered point that lands in the grid,
    // and their bounding box.
    let mut hits: Vec<(usize, usize, bool)> = Vec::new();
    let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
    for_each_filtered_point(depth, camera, params, |p| {
        let Some((row, col)) = params.cell(grid, p.point) else {
            return;
        };
        let occupied = params.label(camera, p.point.y) == OccupancyClass::Occupied;
        hits.push((row, col, occupied));
        r0 = r0.min(row);
        r1 = r1.max(row);
        c0 = c0.min(col);
        c1 = c1.max(col);
    })?;
    if hits.is_empty() {
        return Ok(WindowedCrop::uniform(NUM_OCCUPANCY, *grid, third));
    }
    let (rows, cols) = (r1 - r0 + 1, c1 - c0 + 1);
    let area = rows * cols;
    let mut occupied = vec![0u32; area];
    let mut free = vec![0u32; area];
    for &(row, col, occ) in &hits {
        let i = (row - r0) * cols + (col - c0);
        if occ {
            occupied[i] += 1;
        } else {
            free[i] += 1;
        }
    }
    let mut data = vec![third; NUM_OCCUPANCY * area];
    for i in 0..area {
        if let Some(p) = cell_probabilities(occupied[i], free[i]) {
            for (k, pk) in p.into_iter().enumerate() {
                data[k * area + i] = pk;
            }
        }
    }
    Ok(WindowedCrop {
        channels: NUM_OCCUPANCY,
        grid: *grid,
        fill: third,
        row0: r0,
        col0: c0,
        rows,
        cols,
        data,
    })
}
