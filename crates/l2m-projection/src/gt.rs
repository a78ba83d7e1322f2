//! Ground-truth egocentric crops cut from a world top-down map.

use l2m_core::{EgoGrid, Grid, GridSpec, Pose2};

use crate::error::ProjectionError;

/// Options of [`gt_crop`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct GtCropOptions {
    /// Shift of the labels toward the agent, in cells (default 0).
    ///
    /// Our crops are cut in exactly the frame of the projected inputs, so 0
    /// is correct. The published code appears to place ground truth two cells
    /// closer to the agent than its inputs (quirk Q2: a point `f` m ahead
    /// lands in GT row `192 - floor(f/0.1)` but input row
    /// `190 - floor(f/0.1)`); `forward_offset_cells = 2` reproduces that:
    /// crop cell `(row, col)` then shows the world at the centre of cell
    /// `(row - 2, col)`, i.e. 0.2 m farther ahead.
    pub forward_offset_cells: i32,
}

/// Cuts the `G x G` egocentric crop seen from `pose` out of a north-up world
/// map (`world` with geometry `spec`, row 0 = north).
///
/// Every crop cell takes the world cell containing its centre,
/// [`EgoGrid::cell_to_world`] (the same frame function the projections use
/// through [`EgoGrid::cell_of`]), so inputs and labels agree by
/// construction. Crop cells whose centre falls outside the world map get
/// `void` (0 for both the 3- and 27-class maps).
pub fn gt_crop<T: Copy>(
    world: &Grid<T>,
    spec: &GridSpec,
    pose: &Pose2,
    grid: &EgoGrid,
    void: T,
    options: GtCropOptions,
) -> Result<Grid<T>, ProjectionError> {
    if world.rows != spec.rows
        || world.cols != spec.cols
        || world.data.len() != spec.rows * spec.cols
    {
        return Err(ProjectionError::WorldShape {
            rows: world.rows,
            cols: world.cols,
            spec_rows: spec.rows,
            spec_cols: spec.cols,
        });
    }
    let g = grid.size;
    let mut out = Grid::new(g, g, void);
    let off = options.forward_offset_cells as i64;
    for row in 0..g {
        for col in 0..g {
            let p = grid.cell_to_world(pose, row as i64 - off, col as i64);
            let (wr, wc) = spec.world_to_cell(p);
            if let Some(&v) = world.get(wr, wc) {
                out.data[row * g + col] = v;
            }
        }
    }
    Ok(out)
}

/// [`gt_crop`] of a `u8` class map, widened to `i64` (the reference's label
/// dtype); void is 0.
pub fn gt_crop_i64(
    world: &Grid<u8>,
    spec: &GridSpec,
    pose: &Pose2,
    grid: &EgoGrid,
    options: GtCropOptions,
) -> Result<Grid<i64>, ProjectionError> {
    let g = gt_crop(world, spec, pose, grid, 0u8, options)?;
    Ok(Grid::from_vec(
        g.rows,
        g.cols,
        g.data.into_iter().map(i64::from).collect(),
    ))
}
