//! Map layers the agent keeps beside the [`GlobalMap`](crate::GlobalMap):
//! the single-view semantic layer (the latest frame only, the paper's
//! single-view baselines) and the explored mask's swept disk.

use l2m_core::classes::NUM_SEMANTIC;
use l2m_core::{EgoGrid, Pose2};

use crate::error::MapError;
use crate::frame::MapFrame;
use crate::map::OBSERVATION_EPS;
use crate::warp::{Window, ego_to_global};

/// The single-view semantic layer: only the latest frame's projection.
pub struct SingleView {
    /// The `27 x N x N` layer.
    pub layer: Vec<f32>,
    last: Window,
    size: usize,
}

impl SingleView {
    /// A uniform layer of side `size`.
    pub fn new(size: usize) -> Self {
        Self {
            layer: vec![1.0 / NUM_SEMANTIC as f32; NUM_SEMANTIC * size * size],
            last: Window::default(),
            size,
        }
    }

    /// Resets the previous frame's window to uniform, then writes the new
    /// frame as a Bayes update of a uniform prior (the posterior is the
    /// observation plus the reference's `1e-12`, normalised per cell).
    pub fn replace(
        &mut self,
        frame: &MapFrame,
        pose: &Pose2,
        mean: &[f32],
        grid: &EgoGrid,
    ) -> Result<(), MapError> {
        let n = self.size;
        let plane = n * n;
        let uniform = 1.0 / NUM_SEMANTIC as f32;
        let w = self.last;
        for r in w.row0..w.row0 + w.rows {
            for c in w.col0..w.col0 + w.cols {
                for k in 0..NUM_SEMANTIC {
                    self.layer[k * plane + r * n + c] = uniform;
                }
            }
        }
        let patch = ego_to_global(frame, pose, mean, NUM_SEMANTIC, grid)?;
        let pw = patch.window;
        let area = pw.area();
        for r in 0..pw.rows {
            for c in 0..pw.cols {
                let i = r * pw.cols + c;
                if !patch.covered[i] {
                    continue;
                }
                let g = (pw.row0 + r) * n + pw.col0 + c;
                let sum: f32 = (0..NUM_SEMANTIC)
                    .map(|k| patch.data[k * area + i] + OBSERVATION_EPS)
                    .sum();
                if !(sum > 0.0 && sum.is_finite()) {
                    continue;
                }
                for k in 0..NUM_SEMANTIC {
                    self.layer[k * plane + g] = (patch.data[k * area + i] + OBSERVATION_EPS) / sum;
                }
            }
        }
        self.last = pw;
        Ok(())
    }
}

/// Marks every cell within `radius` cells of `agent` in the `n x n` mask
/// `swept` (a disk: `dr^2 + dc^2 <= radius^2`, clipped to the map).
pub fn sweep_disk(swept: &mut [bool], n: usize, agent: (usize, usize), radius: i64) {
    let (ar, ac) = (agent.0 as i64, agent.1 as i64);
    for dr in -radius..=radius {
        for dc in -radius..=radius {
            let (rr, cc) = (ar + dr, ac + dc);
            if dr * dr + dc * dc <= radius * radius
                && rr >= 0
                && cc >= 0
                && (rr as usize) < n
                && (cc as usize) < n
            {
                swept[rr as usize * n + cc as usize] = true;
            }
        }
    }
}

/// The observed-or-swept explored mask: a cell is known if depth observed
/// it, the agent swept it, or its occupancy (`3 x N x N`: void, occupied,
/// free) is more occupied or free than void.
pub fn observed_or_swept(known: &mut [bool], explored: &[bool], swept: &[bool], occupancy: &[f32]) {
    let plane = known.len();
    let (void, occupied, free) = (
        &occupancy[..plane],
        &occupancy[plane..2 * plane],
        &occupancy[2 * plane..3 * plane],
    );
    for i in 0..plane {
        known[i] = explored[i] || swept[i] || void[i] < occupied[i].max(free[i]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_swept_disk_is_clipped_to_the_map() {
        let n = 5;
        let mut swept = vec![false; n * n];
        sweep_disk(&mut swept, n, (0, 0), 1);
        let on: Vec<usize> = (0..n * n).filter(|&i| swept[i]).collect();
        assert_eq!(on, vec![0, 1, 5]);
        let mut known = vec![false; 2];
        // Cell 0: swept; cell 1: occupancy says free.
        observed_or_swept(
            &mut known,
            &[false, false],
            &[true, false],
            &[0.9, 0.2, 0.05, 0.3, 0.05, 0.5],
        );
        assert_eq!(known, vec![true, true]);
    }
}
