//! The active-collection destination: argmax of `U` over unexplored cells
//! (reference section 8.2).

use crate::ActiveError;

/// A grid cell, `(row, col)`, row 0 first.
pub type Cell = (usize, usize);

/// The destination of an active-collection sequence: the cell of largest
/// accumulated uncertainty `u` (`size x size`, row-major) among the cells
/// that are not `explored` (same shape), taking the first maximum in raster
/// order.
///
/// Cells within `reject_radius` cells (Euclidean, inclusive) of a cell in
/// `rejected` (goals the local policy could not reach) are skipped; a radius
/// of 0 skips only the rejected cells themselves.
///
/// Returns `Ok(None)` when every cell is explored or rejected, or when no
/// candidate has `u > 0` (nothing has been scored yet). The published code
/// instead takes the argmax of `u * (1 - explored)` over all cells, which
/// in that case returns cell (0, 0); here the caller decides what to do
/// (keep the previous goal, look around). Non-finite `u` never wins.
pub fn destination(
    u: &[f32],
    explored: &[bool],
    size: usize,
    rejected: &[Cell],
    reject_radius: f32,
) -> Result<Option<Cell>, ActiveError> {
    let expected = size * size;
    let shape = |what: &'static str, got: usize| ActiveError::GridShape {
        what,
        got,
        rows: size,
        cols: size,
        expected,
    };
    if u.len() != expected {
        return Err(shape("destination uncertainty", u.len()));
    }
    if explored.len() != expected {
        return Err(shape("destination explored mask", explored.len()));
    }
    let mut blocked = vec![false; expected];
    let r = reject_radius.max(0.0);
    let reach = r.floor() as i64;
    for &(gr, gc) in rejected {
        let (gr, gc) = (gr as i64, gc as i64);
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let (rr, cc) = (gr + dr, gc + dc);
                let inside = rr >= 0 && cc >= 0 && (rr as usize) < size && (cc as usize) < size;
                if inside && ((dr * dr + dc * dc) as f32).sqrt() <= r {
                    blocked[rr as usize * size + cc as usize] = true;
                }
            }
        }
    }
    let mut best: Option<(usize, f32)> = None;
    for (i, &v) in u.iter().enumerate() {
        if explored[i] || blocked[i] || !v.is_finite() || v <= 0.0 {
            continue;
        }
        if best.is_none_or(|(_, b)| v > b) {
            best = Some((i, v));
        }
    }
    Ok(best.map(|(i, _)| (i / size, i % size)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explored_cells_never_win() {
        // 3 x 3; the largest value (0.9 at (0, 1)) is explored.
        let u = [0.1, 0.9, 0.2, 0.3, 0.5, 0.0, 0.4, 0.0, 0.0];
        let mut explored = [false; 9];
        explored[1] = true;
        assert_eq!(
            destination(&u, &explored, 3, &[], 0.0).unwrap(),
            Some((1, 1))
        );
        explored[4] = true;
        assert_eq!(
            destination(&u, &explored, 3, &[], 0.0).unwrap(),
            Some((2, 0))
        );
        assert_eq!(destination(&u, &[true; 9], 3, &[], 0.0).unwrap(), None);
    }

    #[test]
    fn ties_go_to_the_first_cell_in_raster_order() {
        let u = [0.0, 0.7, 0.0, 0.7, 0.0, 0.0, 0.0, 0.0, 0.7];
        assert_eq!(
            destination(&u, &[false; 9], 3, &[], 0.0).unwrap(),
            Some((0, 1))
        );
    }

    #[test]
    fn no_positive_uncertainty_means_no_destination() {
        let u = [0.0; 9];
        assert_eq!(destination(&u, &[false; 9], 3, &[], 0.0).unwrap(), None);
        let mut u = [0.0f32; 9];
        u[2] = f32::NAN;
        u[5] = f32::INFINITY;
        assert_eq!(destination(&u, &[false; 9], 3, &[], 0.0).unwrap(), None);
    }

    #[test]
    fn rejected_disks_are_skipped() {
        // 5 x 5 ramp: the largest value is the last cell (4, 4).
        let u: Vec<f32> = (1..=25).map(|v| v as f32).collect();
        let e = [false; 25];
        assert_eq!(
            destination(&u, &e, 5, &[(4, 4)], 0.0).unwrap(),
            Some((4, 3))
        );
        // Radius 1 also drops (4, 3) = 24 and (3, 4) = 20; the best left is
        // (4, 2) = 23.
        assert_eq!(
            destination(&u, &e, 5, &[(4, 4)], 1.0).unwrap(),
            Some((4, 2))
        );
        // Radius 1.5 also drops (3, 3): still (4, 2).
        assert_eq!(
            destination(&u, &e, 5, &[(4, 4)], 1.5).unwrap(),
            Some((4, 2))
        );
        // Radius 2 drops (4, 2) too (distance 2, inclusive): (4, 1) = 22.
        assert_eq!(
            destination(&u, &e, 5, &[(4, 4)], 2.0).unwrap(),
            Some((4, 1))
        );
    }

    #[test]
    fn shape_errors_name_the_buffer() {
        let err = destination(&[0.0; 8], &[false; 9], 3, &[], 0.0).unwrap_err();
        assert!(
            err.to_string()
                .contains("destination uncertainty: 8 values, expected 3 x 3 = 9"),
            "{err}"
        );
        let err = destination(&[0.0; 9], &[false; 4], 3, &[], 0.0).unwrap_err();
        assert!(err.to_string().contains("explored mask"), "{err}");
    }
}
