//! The scalar uncertainty `U` on the global grid (reference sections 5.1
//! and 8.2, quirk Q1).

use crate::ActiveError;

/// How warped uncertainty values accumulate into `U`.
///
/// Mirrors `l2m_map::UncertaintyMode` (the per-class `V`), so both maps can
/// be switched together.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum AccumulationMode {
    /// A true running mean (quirk Q1 fixed, the default): every covered
    /// cell counts one more observation, `n <- n + 1`, and
    /// `U <- U + (v - U) / n`.
    #[default]
    RunningMean,
    /// The published halving: `U <- (U + v) / 2` for every covered cell
    /// whose value `v` exceeds `threshold` (`1e-7` in the reference); other
    /// cells are untouched. The first observation enters as `v / 2` and old
    /// evidence decays geometrically.
    Halving {
        /// Values `v <= threshold` are skipped.
        threshold: f32,
    },
}

impl AccumulationMode {
    /// The reference halving with its `1e-7` threshold.
    pub fn published() -> Self {
        Self::Halving { threshold: 1e-7 }
    }
}

/// The accumulated scalar uncertainty `U` of one active-collection
/// sequence, `size x size` cells in raster order (initially 0).
///
/// The caller warps each blurred objective crop into the global frame
/// (the map crate's ego-to-global resampling) and registers the result with
/// the mask of cells the crop covered. For bit parity with the published
/// code (which halves wherever the warped canvas exceeds `1e-7`), use
/// [`AccumulationMode::published`] and a mask that is true everywhere.
#[derive(Clone, Debug, PartialEq)]
pub struct UncertaintyAccumulator {
    size: usize,
    mode: AccumulationMode,
    values: Vec<f32>,
    counts: Vec<u32>,
}

impl UncertaintyAccumulator {
    /// An all-zero accumulator of `size x size` cells.
    pub fn new(size: usize, mode: AccumulationMode) -> Result<Self, ActiveError> {
        if size == 0 {
            return Err(ActiveError::EmptyGrid {
                what: "uncertainty accumulator",
            });
        }
        Ok(Self {
            size,
            mode,
            values: vec![0.0; size * size],
            counts: vec![0; size * size],
        })
    }

    /// Side of the grid, cells.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The accumulation rule.
    pub fn mode(&self) -> AccumulationMode {
        self.mode
    }

    /// `U`, `size x size`, row-major.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// How many registered crops covered each cell, `size x size`.
    pub fn counts(&self) -> &[u32] {
        &self.counts
    }

    /// `U` at `(row, col)`.
    ///
    /// # Panics
    /// If the cell is outside the grid.
    pub fn get(&self, row: usize, col: usize) -> f32 {
        assert!(
            row < self.size && col < self.size,
            "cell ({row}, {col}) outside the {0} x {0} grid",
            self.size
        );
        self.values[row * self.size + col]
    }

    /// Back to all zeros (a new sequence).
    pub fn reset(&mut self) {
        self.values.fill(0.0);
        self.counts.fill(0);
    }

    /// Registers a global-size grid of warped values (`size x size`) with
    /// the mask of cells the crop covered. Returns how many cells changed
    /// `U`. Nothing is modified if a covered value is not a finite number
    /// `>= 0` or a buffer has the wrong length.
    pub fn register(&mut self, warped: &[f32], coverage: &[bool]) -> Result<usize, ActiveError> {
        let n = self.size;
        self.register_patch(0, 0, n, n, warped, Some(coverage))
    }

    /// Registers a `rows x cols` patch (row-major) whose first cell is global
    /// `(row0, col0)`, for example the window a warp touched. `coverage`
    /// (same shape as the patch) limits the update to covered cells; `None`
    /// covers the whole patch. Returns how many cells changed `U`.
    pub fn register_patch(
        &mut self,
        row0: usize,
        col0: usize,
        rows: usize,
        cols: usize,
        patch: &[f32],
        coverage: Option<&[bool]>,
    ) -> Result<usize, ActiveError> {
        let size = self.size;
        if row0 + rows > size || col0 + cols > size {
            return Err(ActiveError::PatchOutside {
                row0,
                col0,
                rows,
                cols,
                size,
            });
        }
        let shape = |what: &'static str, got: usize| ActiveError::GridShape {
            what,
            got,
            rows,
            cols,
            expected: rows * cols,
        };
        if patch.len() != rows * cols {
            return Err(shape("uncertainty patch", patch.len()));
        }
        if let Some(m) = coverage
            && m.len() != rows * cols
        {
            return Err(shape("uncertainty coverage mask", m.len()));
        }
        let covered = |j: usize| coverage.is_none_or(|m| m[j]);
        if let Some(j) = (0..patch.len()).find(|&j| covered(j) && !valid(patch[j])) {
            return Err(ActiveError::InvalidValue {
                what: "uncertainty patch",
                row: row0 + j / cols,
                col: col0 + j % cols,
                value: patch[j],
            });
        }
        let mut changed = 0;
        for r in 0..rows {
            for c in 0..cols {
                let j = r * cols + c;
                if !covered(j) {
                    continue;
                }
                let i = (row0 + r) * size + col0 + c;
                let v = patch[j];
                self.counts[i] = self.counts[i].saturating_add(1);
                let old = self.values[i];
                let new = match self.mode {
                    AccumulationMode::RunningMean => old + (v - old) / self.counts[i] as f32,
                    AccumulationMode::Halving { threshold } => {
                        if v > threshold {
                            0.5 * (old + v)
                        } else {
                            old
                        }
                    }
                };
                if new != old {
                    changed += 1;
                }
                self.values[i] = new;
            }
        }
        Ok(changed)
    }
}

fn valid(v: f32) -> bool {
    v.is_finite() && v >= 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn full(size: usize, cells: &[((usize, usize), f32)]) -> Vec<f32> {
        let mut g = vec![0.0; size * size];
        for &((r, c), v) in cells {
            g[r * size + c] = v;
        }
        g
    }

    #[test]
    fn halving_by_hand() {
        let mut acc = UncertaintyAccumulator::new(3, AccumulationMode::published()).unwrap();
        let all = vec![true; 9];
        // Step 1: v = 0.4 at (0, 0): U = (0 + 0.4) / 2 = 0.2 (the first value
        // enters halved, Q1). v = 1e-8 at (1, 1) is below the threshold.
        let changed = acc
            .register(&full(3, &[((0, 0), 0.4), ((1, 1), 1e-8)]), &all)
            .unwrap();
        assert_eq!(changed, 1);
        assert!((acc.get(0, 0) - 0.2).abs() < 1e-7);
        assert_eq!(acc.get(1, 1), 0.0);
        // Step 2: v = 0.8: U = (0.2 + 0.8) / 2 = 0.5.
        acc.register(&full(3, &[((0, 0), 0.8)]), &all).unwrap();
        assert!((acc.get(0, 0) - 0.5).abs() < 1e-7);
        // Step 3: v = 0 (below threshold) leaves U at 0.5: tiny variance
        // never lowers U under the published rule.
        acc.register(&full(3, &[]), &all).unwrap();
        assert!((acc.get(0, 0) - 0.5).abs() < 1e-7);
        assert_eq!(acc.counts()[0], 3);
    }

    #[test]
    fn running_mean_by_hand() {
        let mut acc = UncertaintyAccumulator::new(3, AccumulationMode::RunningMean).unwrap();
        let all = vec![true; 9];
        // Values 0.4, 0.8, 0.0 at (0, 0): means 0.4, 0.6, 0.4.
        acc.register(&full(3, &[((0, 0), 0.4)]), &all).unwrap();
        assert!((acc.get(0, 0) - 0.4).abs() < 1e-7);
        acc.register(&full(3, &[((0, 0), 0.8)]), &all).unwrap();
        assert!((acc.get(0, 0) - 0.6).abs() < 1e-7);
        acc.register(&full(3, &[]), &all).unwrap();
        assert!((acc.get(0, 0) - 0.4).abs() < 1e-7);
        assert_eq!(acc.counts()[0], 3);
        // Uncovered cells keep both value and count.
        let mut mask = vec![false; 9];
        mask[4] = true;
        acc.register(&full(3, &[((0, 0), 9.0), ((1, 1), 0.3)]), &mask)
            .unwrap();
        assert!((acc.get(0, 0) - 0.4).abs() < 1e-7);
        assert_eq!(acc.counts()[0], 3);
        assert!((acc.get(1, 1) - (0.0 * 3.0 + 0.3) / 4.0).abs() < 1e-7);
    }

    #[test]
    fn patches_land_at_their_offset() {
        let mut acc = UncertaintyAccumulator::new(4, AccumulationMode::published()).unwrap();
        // A 2 x 2 patch at (1, 2): global cells (1,2), (1,3), (2,2), (2,3).
        let changed = acc
            .register_patch(1, 2, 2, 2, &[0.2, 0.4, 0.6, 0.8], None)
            .unwrap();
        assert_eq!(changed, 4);
        assert!((acc.get(1, 2) - 0.1).abs() < 1e-7);
        assert!((acc.get(2, 3) - 0.4).abs() < 1e-7);
        assert_eq!(acc.values().iter().filter(|&&v| v > 0.0).count(), 4);
        acc.reset();
        assert!(acc.values().iter().all(|&v| v == 0.0));
        assert!(acc.counts().iter().all(|&n| n == 0));
    }

    #[test]
    fn bad_input_is_an_error_and_changes_nothing() {
        let mut acc = UncertaintyAccumulator::new(3, AccumulationMode::RunningMean).unwrap();
        let before = acc.clone();
        let err = acc.register(&[0.0; 8], &[true; 9]).unwrap_err();
        assert!(
            err.to_string().contains("8 values, expected 3 x 3 = 9"),
            "{err}"
        );
        assert!(acc.register(&[0.0; 9], &[true; 3]).is_err());
        let mut g = full(3, &[((0, 0), 0.5)]);
        g[7] = f32::NAN;
        let err = acc.register(&g, &[true; 9]).unwrap_err();
        assert!(matches!(
            err,
            ActiveError::InvalidValue { row: 2, col: 1, .. }
        ));
        assert!(err.to_string().contains("cell (2, 1)"), "{err}");
        assert_eq!(acc, before, "a failed register must not modify U");
        // A NaN outside the coverage mask is ignored.
        let mut mask = vec![true; 9];
        mask[7] = false;
        assert!(acc.register(&g, &mask).is_ok());
        assert!(matches!(
            acc.register_patch(2, 2, 2, 1, &[0.0, 0.0], None),
            Err(ActiveError::PatchOutside { .. })
        ));
        assert!(matches!(
            UncertaintyAccumulator::new(0, AccumulationMode::RunningMean),
            Err(ActiveError::EmptyGrid { .. })
        ));
    }
}
