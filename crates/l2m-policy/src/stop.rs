//! The stop decision (reference section 6.4 and D7).

use l2m_core::SemanticClass;

use crate::view::{Cell, MapView, cell_distance};

/// Which stop rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum StopMode {
    /// The published code: stop if any cell with target probability
    /// `>= threshold` lies within `distance_m` (Euclidean, `<=`) of the agent.
    #[default]
    Code,
    /// The paper: stop if a cell **on the path to the goal** has target
    /// probability `> threshold` and lies closer than `distance_m` (`<`).
    Paper,
}

/// The stop decision over whichever semantic map the agent holds (the
/// projected semantic sensor or a predicted map).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StopRule {
    /// Target probability threshold (0.75).
    pub threshold: f32,
    /// Distance threshold, metres (0.5).
    pub distance_m: f32,
    /// Which rule.
    pub mode: StopMode,
}

impl Default for StopRule {
    fn default() -> Self {
        Self {
            threshold: 0.75,
            distance_m: 0.5,
            mode: StopMode::Code,
        }
    }
}

/// The stop distance (metres) that `l2m eval`, `tables` and the main job use
/// on this benchmark, where the reference code uses 0.5 m
/// ([`StopRule::default`]). A goal's view points lie up to 1.0 m from the
/// object, and the agent's camera (1.25 m up, 90° field of view) loses a
/// chair seat from view inside about 0.8 m, after which the single-frame
/// predictions wear the target's probability down in the cells nearest the
/// agent: with 0.5 m an agent standing at a view point beside a chair it
/// mapped at p > 0.9 never stops (docs/results.md). 1.0 m is the success
/// radius, so a stop on a true target cell is a success.
pub const BENCHMARK_STOP_DISTANCE_M: f32 = 1.0;

impl StopRule {
    /// The reference rule with this benchmark's distance
    /// ([`BENCHMARK_STOP_DISTANCE_M`]).
    pub fn benchmark() -> Self {
        Self {
            distance_m: BENCHMARK_STOP_DISTANCE_M,
            ..Self::default()
        }
    }

    /// The decision on the map view's semantic layer (`false` without one).
    /// `path` is the planned path (cells) for [`StopMode::Paper`].
    pub fn should_stop(&self, map: &MapView, target: SemanticClass, path: &[Cell]) -> bool {
        match map.semantic_channel(target) {
            Some(channel) => self.should_stop_on(
                channel,
                map.rows,
                map.cols,
                map.cell_size,
                map.agent_cell,
                path,
            ),
            None => false,
        }
    }

    /// The decision on one target-probability channel (`rows x cols`,
    /// row-major). A channel of the wrong length never stops.
    pub fn should_stop_on(
        &self,
        channel: &[f32],
        rows: usize,
        cols: usize,
        cell_size: f32,
        agent: Cell,
        path: &[Cell],
    ) -> bool {
        if channel.len() != rows * cols || cell_size <= 0.0 {
            return false;
        }
        let within = |cell: Cell| cell_distance(cell, agent) * cell_size;
        match self.mode {
            StopMode::Code => {
                let reach = (self.distance_m / cell_size).ceil() as i64 + 1;
                let (ar, ac) = (agent.0 as i64, agent.1 as i64);
                for r in (ar - reach).max(0)..=(ar + reach).min(rows as i64 - 1) {
                    for c in (ac - reach).max(0)..=(ac + reach).min(cols as i64 - 1) {
                        let cell = (r as usize, c as usize);
                        if channel[cell.0 * cols + cell.1] >= self.threshold
                            && within(cell) <= self.distance_m
                        {
                            return true;
                        }
                    }
                }
                false
            }
            StopMode::Paper => path.iter().any(|&cell| {
                cell.0 < rows
                    && cell.1 < cols
                    && channel[cell.0 * cols + cell.1] > self.threshold
                    && within(cell) < self.distance_m
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channel_with(rows: usize, cols: usize, cells: &[(Cell, f32)]) -> Vec<f32> {
        let mut ch = vec![0.0f32; rows * cols];
        for &((r, c), p) in cells {
            ch[r * cols + c] = p;
        }
        ch
    }

    #[test]
    fn code_rule_stops_at_049_not_051() {
        // A target cell 5 cells away; the cell size sets the metric distance.
        let ch = channel_with(11, 11, &[((0, 5), 0.9)]);
        let rule = StopRule::default();
        let agent = (5, 5);
        assert!(
            rule.should_stop_on(&ch, 11, 11, 0.49 / 5.0, agent, &[]),
            "0.49 m"
        );
        assert!(
            !rule.should_stop_on(&ch, 11, 11, 0.51 / 5.0, agent, &[]),
            "0.51 m"
        );
        // Exactly 0.5 m (a 3-4-5 offset at 0.1 m cells) stops: the code uses <=.
        let ch = channel_with(11, 11, &[((2, 9), 0.9)]);
        assert!(rule.should_stop_on(&ch, 11, 11, 0.1, (5, 5), &[]));
    }

    #[test]
    fn benchmark_rule_reaches_one_metre() {
        let rule = StopRule::benchmark();
        assert_eq!(rule.threshold, 0.75);
        assert_eq!(rule.mode, StopMode::Code);
        // A target cell 10 cells (1.0 m) away stops; 11 cells does not.
        let ch = channel_with(23, 23, &[((11, 21), 0.9)]);
        assert!(rule.should_stop_on(&ch, 23, 23, 0.1, (11, 11), &[]));
        let ch = channel_with(23, 23, &[((11, 22), 0.9)]);
        assert!(!rule.should_stop_on(&ch, 23, 23, 0.1, (11, 11), &[]));
        // ... which the reference rule does not.
        let ch = channel_with(23, 23, &[((11, 21), 0.9)]);
        assert!(!StopRule::default().should_stop_on(&ch, 23, 23, 0.1, (11, 11), &[]));
    }

    #[test]
    fn code_rule_threshold_is_inclusive() {
        let rule = StopRule::default();
        let at = channel_with(5, 5, &[((2, 3), 0.75)]);
        let below = channel_with(5, 5, &[((2, 3), 0.7499)]);
        assert!(rule.should_stop_on(&at, 5, 5, 0.1, (2, 2), &[]));
        assert!(!rule.should_stop_on(&below, 5, 5, 0.1, (2, 2), &[]));
    }

    #[test]
    fn paper_rule_needs_the_cell_on_the_path() {
        let rule = StopRule {
            mode: StopMode::Paper,
            ..StopRule::default()
        };
        let ch = channel_with(9, 9, &[((4, 6), 0.9)]);
        let on_path = [(4, 4), (4, 5), (4, 6), (4, 7)];
        let off_path = [(4, 4), (3, 5), (2, 6)];
        assert!(rule.should_stop_on(&ch, 9, 9, 0.1, (4, 4), &on_path));
        assert!(!rule.should_stop_on(&ch, 9, 9, 0.1, (4, 4), &off_path));
        // Strict comparisons: exactly 0.75 or exactly 0.5 m do not stop.
        let at = channel_with(9, 9, &[((4, 6), 0.75)]);
        assert!(!rule.should_stop_on(&at, 9, 9, 0.1, (4, 4), &on_path));
        let far = channel_with(11, 11, &[((5, 10), 0.9)]);
        let path: Vec<Cell> = (5..=10).map(|c| (5, c)).collect();
        assert!(!rule.should_stop_on(&far, 11, 11, 0.1, (5, 5), &path));
    }
}
