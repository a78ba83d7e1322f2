//! L2M's uncertainty-aware goal selection (reference section 6.1–6.2,
//! D6 and Q4).
//!
//! For the target class `c` every candidate cell `i` scores
//!
//! `s(i) = mu_c(i) + sgn(a2 - mu_c(i)) * a1 * sigma_c(i)`, with `sgn(0) = 0`,
//!
//! where `mu_c` is the accumulated (Bayes-fused) semantic probability and
//! `sigma_c = sqrt(V_c)` the square root of the accumulated per-class
//! ensemble variance. The goal is the candidate of largest score, the first
//! one in raster order on ties. The four published strategies are settings
//! of `(a1, a2)` ([`Strategy::params`]).
//!
//! # Candidates
//!
//! By default ([`Candidates::Predicted`]) the candidates are the cells not
//! yet observed by depth (the reference code's rule and issue 6's, with
//! quirk Q4 fixed: explored cells are *excluded*, not zeroed) that the map
//! predictor has covered at least once ([`MapView::coverage`]): goals lie
//! beyond what the agent has seen but inside what it has predicted. Without
//! a learned map it is [`Candidates::Unexplored`], every unexplored cell;
//! there, cells no prediction has reached sit at the prior and tie, and the
//! raster-order tie rule sends the agent to the map's corner (see
//! [`Candidates::Predicted`]). [`Candidates::ObservedOrPredicted`] is the
//! paper's wording, "map regions the agent has observed or hallucinated"
//! (D6): the explored cells compete as well, so a target already seen stays
//! a goal. The published code multiplies the score by `1 - explored`
//! ([`Candidates::UnexploredZeroed`]): with LowerBound or Mixed every
//! candidate can score below 0, and the goal becomes the first explored cell
//! in raster order.
//!
//! # Reachability
//!
//! The score knows nothing of reachability, so by default
//! ([`UncertaintyGoalConfig::reachable_only`]) the goal is the best
//! candidate the planner can reach: one whose goal disk touches the agent's
//! geodesic field over the traversable map ([`crate::planner::agent_field`],
//! the field the frontier policy uses). In recorded validation episodes the
//! score-only policy spent stretches of up to 90 steps choosing a new
//! unreachable goal every step, one rejected disk at a time. Only when no
//! candidate is reachable (the agent's map has closed it in) does it fall
//! back to the best one regardless, and the rejections below take over.
//!
//! A goal can still turn out unreachable: the unexplored cell the grid
//! planner treats as free may be walled in by obstacles seen later (or, with
//! [`Candidates::All`], lie inside an obstacle whose goal disk holds no free
//! cell), or the planner's own map may differ. Then the [`crate::Navigator`] passes the planner's
//! `GoalUnreachable` to [`GoalPolicy::reject`], and this policy excludes a
//! disk of `reject_radius_m` around that goal for the rest of the episode and
//! is asked again at once: the next best cell outside the disk. If that one
//! fails as well, the navigator takes one seeded random action and selects
//! again at the next step, so an unreachable region is carved away a disk at
//! a time. When the agent comes within `reject_radius_m` of its goal (the
//! planner reports `AtGoal`, or the scheduler's 0.2 m rule fires) the next
//! selection marks that goal reached and, with
//! [`UncertaintyGoalConfig::skip_reached`] (the default), excludes its disk
//! too: an arrival normally explores the goal by depth, but a cell the
//! camera cannot see would otherwise stay the argmax forever.

use std::fmt;
use std::str::FromStr;

use l2m_core::SemanticClass;

use crate::GoalPolicy;
use crate::planner::{agent_field, disk_offsets, metres_to_cells, reachable_goals};
use crate::view::{Cell, MapView, cell_distance};

/// A name that is not one of the accepted ones.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} `{name}`: expected one of {expected}")]
pub struct ParseNameError {
    /// What was being parsed ("goal strategy", "goal candidates").
    pub what: &'static str,
    /// The name given.
    pub name: String,
    /// The accepted names.
    pub expected: &'static str,
}

/// The published goal-selection strategies (reference section 6.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Strategy {
    /// `argmax mu + a1 sigma` (the proposed strategy): `a1 = 0.1`, `a2 = 1`.
    #[default]
    UpperBound,
    /// `argmax mu - a1 sigma`: `a1 = 0.1`, `a2 = 0` (`sgn(0 - mu) = -1` for
    /// every `mu > 0`; a cell with `mu = 0` scores 0).
    LowerBound,
    /// Upper bound below `a2`, lower bound above: `a1 = 0.1`, `a2 = 0.75`
    /// (the paper's values).
    Mixed,
    /// `argmax mu`: `a1 = 0`.
    Mean,
}

impl Strategy {
    /// Every strategy.
    pub const ALL: [Strategy; 4] = [
        Strategy::UpperBound,
        Strategy::LowerBound,
        Strategy::Mixed,
        Strategy::Mean,
    ];

    /// The command-line name: `upper-bound`, `lower-bound`, `mixed`, `mean`.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::UpperBound => "upper-bound",
            Strategy::LowerBound => "lower-bound",
            Strategy::Mixed => "mixed",
            Strategy::Mean => "mean",
        }
    }

    /// The `(a1, a2)` of the single score formula.
    pub fn params(self) -> (f32, f32) {
        match self {
            Strategy::UpperBound => (0.1, 1.0),
            Strategy::LowerBound => (0.1, 0.0),
            Strategy::Mixed => (0.1, 0.75),
            Strategy::Mean => (0.0, 1.0),
        }
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Strategy {
    type Err = ParseNameError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Strategy::ALL
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| ParseNameError {
                what: "goal strategy",
                name: s.to_string(),
                expected: "upper-bound, lower-bound, mixed, mean",
            })
    }
}

/// Which cells may become the goal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Candidates {
    /// Cells not explored by depth that the map predictor has covered
    /// (hallucinated) at least once, [`MapView::coverage`]; explored cells
    /// are excluded. This is the paper's "observed or hallucinated" regions
    /// (D6) without the observed ones: a goal lies beyond what the agent has
    /// seen but inside what it has predicted. Without a coverage layer (no
    /// learned map), or when no such cell is left, it is [`Self::Unexplored`].
    ///
    /// Why it replaced [`Self::Unexplored`]: under that rule a cell no
    /// prediction has reached keeps the prior `1/27` and no uncertainty, so
    /// once the predictions rule the target out nearby, the thousands of
    /// never-predicted cells tie at the prior, win, and the first in raster
    /// order is the map's corner, cell `(0, 0)`: the agent walks toward the
    /// top-left of its map until walls stop it, then scans the top row one
    /// rejected disk at a time (seen in recorded validation episodes).
    ///
    /// The default: the cells not yet observed by depth, as the reference
    /// code and issue 6 have it, less the never-predicted ones.
    #[default]
    Predicted,
    /// Cells not explored by depth; explored cells are excluded (Q4 fixed).
    Unexplored,
    /// The published code: every cell competes, explored ones score 0 (Q4).
    UnexploredZeroed,
    /// Every cell competes with its own score.
    All,
    /// The paper's "any map region the agent has observed or hallucinated"
    /// (D6), literally: explored cells and the unexplored cells the map
    /// predictor has covered compete with their own scores; only cells
    /// neither seen nor predicted are out. Without a coverage layer (no
    /// learned map), or when no such cell is left, it is [`Self::All`].
    ///
    /// Unlike [`Self::Predicted`], a target the agent has already seen stays
    /// a candidate: under the unexplored rules its cells leave the
    /// candidates the moment depth observes them, so an agent that saw the
    /// target from 3 m away was sent on to unexplored cells elsewhere and
    /// never came within the stop distance (most of the 500-step timeouts
    /// of L2M-Active-UpperBound on the validation episodes).
    ///
    /// With the 6-epoch ensembles of 2026-12-18 it raised
    /// L2M-Active-UpperBound from 8 successes ([`Self::Predicted`]) to 12 on
    /// the 22 validation episodes of the tables, and it was the default
    /// until 2026-12-22; `docs/results.md` compares the two rules.
    ObservedOrPredicted,
}

impl Candidates {
    /// Every option.
    pub const ALL: [Candidates; 5] = [
        Candidates::Predicted,
        Candidates::Unexplored,
        Candidates::UnexploredZeroed,
        Candidates::All,
        Candidates::ObservedOrPredicted,
    ];

    /// The command-line name: `predicted`, `unexplored`,
    /// `unexplored-zeroed`, `all`, `observed-or-predicted`.
    pub fn name(self) -> &'static str {
        match self {
            Candidates::Predicted => "predicted",
            Candidates::Unexplored => "unexplored",
            Candidates::UnexploredZeroed => "unexplored-zeroed",
            Candidates::All => "all",
            Candidates::ObservedOrPredicted => "observed-or-predicted",
        }
    }
}

impl fmt::Display for Candidates {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Candidates {
    type Err = ParseNameError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Candidates::ALL
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| ParseNameError {
                what: "goal candidates",
                name: s.to_string(),
                expected: "predicted, unexplored, unexplored-zeroed, all, observed-or-predicted",
            })
    }
}

/// The single score `mu + sgn(a2 - mu) * a1 * sigma`, with `sgn(0) = 0`.
pub fn score(mu: f32, sigma: f32, a1: f32, a2: f32) -> f32 {
    let d = a2 - mu;
    let sign = if d > 0.0 {
        1.0
    } else if d < 0.0 {
        -1.0
    } else {
        0.0
    };
    mu + sign * a1 * sigma
}

/// Settings of [`UncertaintyGoal`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UncertaintyGoalConfig {
    /// Weight of `sigma` (0.1).
    pub a1: f32,
    /// Probability above which `sigma` counts against a cell.
    pub a2: f32,
    /// Which cells compete.
    pub candidates: Candidates,
    /// Radius of the disk excluded around a rejected (or reached) goal,
    /// metres (at least one cell; 0.3 m, the planner's goal disk, like
    /// [`crate::Frontier`]).
    pub reject_radius_m: f32,
    /// Never choose a goal again once the agent has come within
    /// `reject_radius_m` of it (true by default). The published agent
    /// explores a goal by depth on arrival, which removes it from the
    /// candidates; a cell the camera cannot see (behind a wall, under
    /// furniture) would otherwise stay the argmax and hold the agent in
    /// place for the rest of the episode. Set it to `false` for the
    /// published behaviour.
    pub skip_reached: bool,
    /// Choose only goals the planner can reach from the agent (true by
    /// default; see the module documentation). `false` is the published
    /// behaviour, where the score alone decides.
    pub reachable_only: bool,
    /// Obstacle threshold on `P_occupied` of the reachability test (the
    /// planner's 0.5).
    pub occupied_threshold: f32,
    /// Obstacle dilation of the reachability test, metres (the planner's
    /// 0.18 m).
    pub agent_radius_m: f32,
}

impl Default for UncertaintyGoalConfig {
    /// UpperBound over predicted, unexplored cells.
    fn default() -> Self {
        Self::for_strategy(Strategy::default())
    }
}

impl UncertaintyGoalConfig {
    /// The settings of a published strategy, the default candidates.
    pub fn for_strategy(strategy: Strategy) -> Self {
        let (a1, a2) = strategy.params();
        Self {
            a1,
            a2,
            candidates: Candidates::default(),
            reject_radius_m: 0.3,
            skip_reached: true,
            reachable_only: true,
            occupied_threshold: 0.5,
            agent_radius_m: 0.18,
        }
    }
}

/// The L2M goal policy: the argmax of the score over the candidate cells of
/// the accumulated semantic map for the target class (see the module
/// documentation for the candidates and for unreachable goals).
///
/// [`GoalPolicy::select`] returns `None` when the view is inconsistent
/// ([`MapView::validate`] fails), has no semantic layer, or no candidate is
/// left. Without an uncertainty layer `sigma = 0` everywhere, so every
/// strategy reduces to Mean.
#[derive(Clone, Debug, Default)]
pub struct UncertaintyGoal {
    /// Settings.
    pub cfg: UncertaintyGoalConfig,
    rejected: Vec<Cell>,
    reached: Vec<Cell>,
    last_goal: Option<Cell>,
}

impl UncertaintyGoal {
    /// A policy with these settings.
    pub fn new(cfg: UncertaintyGoalConfig) -> Self {
        Self {
            cfg,
            rejected: Vec::new(),
            reached: Vec::new(),
            last_goal: None,
        }
    }

    /// A published strategy over the default candidates.
    pub fn from_strategy(strategy: Strategy) -> Self {
        Self::new(UncertaintyGoalConfig::for_strategy(strategy))
    }

    /// Goals rejected this episode.
    pub fn rejected(&self) -> &[Cell] {
        &self.rejected
    }

    /// Goals reached this episode (excluded when
    /// [`UncertaintyGoalConfig::skip_reached`] is set).
    pub fn reached(&self) -> &[Cell] {
        &self.reached
    }

    fn radius_cells(&self, cell_size: f32) -> usize {
        metres_to_cells(self.cfg.reject_radius_m, cell_size).max(1)
    }

    /// The candidate score of every cell (`rows x cols`, row-major) for
    /// `target`: the formula's value, 0 for explored cells under
    /// [`Candidates::UnexploredZeroed`], and `-inf` for cells that cannot be
    /// chosen (explored under [`Candidates::Unexplored`] and
    /// [`Candidates::Predicted`], unexplored and never predicted under the
    /// latter and [`Candidates::ObservedOrPredicted`] while any of their
    /// candidates is left, or near a rejected or reached goal).
    /// `None` if the view is inconsistent or has no
    /// semantic layer.
    pub fn scores(&self, map: &MapView, target: SemanticClass) -> Option<Vec<f32>> {
        map.validate().ok()?;
        let mu = map.semantic_channel(target)?;
        let hw = map.rows * map.cols;
        let var = map
            .uncertainty
            .map(|u| &u[target.index() * hw..(target.index() + 1) * hw]);
        let blocked = self.rejected_mask(map);
        let (a1, a2) = (self.cfg.a1, self.cfg.a2);
        // The coverage rules (Predicted, ObservedOrPredicted) apply while a
        // coverage layer exists and leaves some cell open; otherwise
        // Predicted falls back to Unexplored and ObservedOrPredicted to All.
        let cand = self.cfg.candidates;
        let in_rule = |i: usize| {
            let covered = map.coverage.is_some_and(|c| c[i] > 0);
            match cand {
                Candidates::Predicted => !map.explored[i] && covered,
                Candidates::ObservedOrPredicted => map.explored[i] || covered,
                _ => true,
            }
        };
        let restrict = matches!(
            cand,
            Candidates::Predicted | Candidates::ObservedOrPredicted
        ) && map.coverage.is_some()
            && (0..hw).any(|i| !blocked[i] && in_rule(i));
        let out = (0..hw)
            .map(|i| {
                if blocked[i] || (restrict && !in_rule(i)) {
                    return f32::NEG_INFINITY;
                }
                let explored = map.explored[i];
                match cand {
                    Candidates::Predicted | Candidates::Unexplored if explored => {
                        return f32::NEG_INFINITY;
                    }
                    Candidates::UnexploredZeroed if explored => return 0.0,
                    _ => {}
                }
                let sigma = var.map_or(0.0, |v| v[i].max(0.0).sqrt());
                score(mu[i], sigma, a1, a2)
            })
            .collect();
        Some(out)
    }

    /// Cells within the reject disk of a rejected or reached goal,
    /// `rows x cols`.
    fn rejected_mask(&self, map: &MapView) -> Vec<bool> {
        let mut mask = vec![false; map.rows * map.cols];
        let offsets = disk_offsets(self.radius_cells(map.cell_size));
        for &(gr, gc) in self.rejected.iter().chain(&self.reached) {
            for &(dr, dc) in &offsets {
                let (r, c) = (gr as i64 + dr, gc as i64 + dc);
                if map.contains(r, c) {
                    mask[r as usize * map.cols + c as usize] = true;
                }
            }
        }
        mask
    }

    /// The goal for `target`: the first cell of largest candidate score
    /// (NaN and `-inf` never win), or `None`.
    ///
    /// With [`UncertaintyGoalConfig::reachable_only`] only cells the planner
    /// can reach compete, unless none of them is a candidate.
    pub fn best(&self, map: &MapView, target: SemanticClass) -> Option<Cell> {
        let scores = self.scores(map, target)?;
        let argmax = |allowed: Option<&[bool]>| {
            let mut best: Option<(usize, f32)> = None;
            for (i, &s) in scores.iter().enumerate() {
                if s == f32::NEG_INFINITY || s.is_nan() || allowed.is_some_and(|a| !a[i]) {
                    continue;
                }
                if best.is_none_or(|(_, b)| s > b) {
                    best = Some((i, s));
                }
            }
            best.map(|(i, _)| map.cell_of(i))
        };
        if self.cfg.reachable_only {
            let field = agent_field(map, self.cfg.occupied_threshold, self.cfg.agent_radius_m);
            let reachable =
                reachable_goals(&field, map.rows, map.cols, self.radius_cells(map.cell_size));
            if let Some(cell) = argmax(Some(&reachable)) {
                return Some(cell);
            }
        }
        argmax(None)
    }
}

impl GoalPolicy for UncertaintyGoal {
    fn reset(&mut self, _seed: u64) {
        self.rejected.clear();
        self.reached.clear();
        self.last_goal = None;
    }

    fn select(&mut self, map: &MapView, target: SemanticClass, _step: usize) -> Option<Cell> {
        if self.cfg.skip_reached
            && let Some(goal) = self.last_goal
            && map.validate().is_ok()
            && cell_distance(goal, map.agent_cell) <= self.radius_cells(map.cell_size) as f32
            && !self.reached.contains(&goal)
        {
            self.reached.push(goal);
        }
        let goal = self.best(map, target);
        self.last_goal = goal;
        goal
    }

    fn reject(&mut self, goal: Cell) {
        if !self.rejected.contains(&goal) {
            self.rejected.push(goal);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StopRule;
    use l2m_core::OccupancyClass;
    use l2m_core::classes::NUM_SEMANTIC;

    const TARGET: SemanticClass = SemanticClass::Chair;
    const OTHER: SemanticClass = SemanticClass::Bed;

    /// An owned map of `rows x cols` 0.1 m cells: everything unexplored,
    /// target probability `mu` and variance `sigma^2` set per cell.
    struct Owned {
        rows: usize,
        cols: usize,
        occ: Vec<f32>,
        sem: Vec<f32>,
        var: Vec<f32>,
        explored: Vec<bool>,
        coverage: Option<Vec<u32>>,
    }

    impl Owned {
        fn new(rows: usize, cols: usize) -> Self {
            let hw = rows * cols;
            Self {
                rows,
                cols,
                occ: vec![1.0 / 3.0; 3 * hw],
                sem: vec![0.0; NUM_SEMANTIC * hw],
                var: vec![0.0; NUM_SEMANTIC * hw],
                explored: vec![false; hw],
                coverage: None,
            }
        }

        fn set(&mut self, class: SemanticClass, cell: Cell, mu: f32, sigma: f32) {
            let i = (class.index() * self.rows + cell.0) * self.cols + cell.1;
            self.sem[i] = mu;
            self.var[i] = sigma * sigma;
        }

        fn explore(&mut self, cell: Cell) {
            self.explored[cell.0 * self.cols + cell.1] = true;
        }

        fn view(&self) -> MapView<'_> {
            MapView {
                rows: self.rows,
                cols: self.cols,
                cell_size: 0.1,
                occupancy: &self.occ,
                semantic: Some(&self.sem),
                uncertainty: Some(&self.var),
                explored: &self.explored,
                coverage: self.coverage.as_deref(),
                agent_cell: (0, 0),
                agent_yaw_in_map: 0.0,
            }
        }
    }

    fn pick(strategy: Strategy, map: &Owned) -> Option<Cell> {
        UncertaintyGoal::from_strategy(strategy).select(&map.view(), TARGET, 0)
    }

    #[test]
    fn score_formula_by_hand() {
        // UpperBound: 0.5 + 0.1 * 0.2 = 0.52.
        assert!((score(0.5, 0.2, 0.1, 1.0) - 0.52).abs() < 1e-7);
        // LowerBound: 0.5 - 0.1 * 0.2 = 0.48.
        assert!((score(0.5, 0.2, 0.1, 0.0) - 0.48).abs() < 1e-7);
        // Mixed on both sides of a2 = 0.75, and sgn(0) = 0 exactly at a2.
        assert!((score(0.7, 0.5, 0.1, 0.75) - 0.75).abs() < 1e-7);
        assert!((score(0.8, 0.5, 0.1, 0.75) - 0.75).abs() < 1e-7);
        assert_eq!(score(0.75, 0.5, 0.1, 0.75), 0.75);
        // LowerBound at mu = 0: sgn(0 - 0) = 0, the score is 0, not -a1 sigma.
        assert_eq!(score(0.0, 0.5, 0.1, 0.0), 0.0);
        // Mean ignores sigma.
        assert_eq!(score(0.3, 0.5, 0.0, 1.0), 0.3);
    }

    #[test]
    fn strategy_names_and_params() {
        for s in Strategy::ALL {
            assert_eq!(s.name().parse::<Strategy>().unwrap(), s);
            assert_eq!(s.to_string(), s.name());
        }
        assert_eq!(Strategy::UpperBound.params(), (0.1, 1.0));
        assert_eq!(Strategy::LowerBound.params(), (0.1, 0.0));
        assert_eq!(Strategy::Mixed.params(), (0.1, 0.75));
        assert_eq!(Strategy::Mean.params(), (0.0, 1.0));
        let err = "upper".parse::<Strategy>().unwrap_err();
        assert!(
            err.to_string()
                .contains("unknown goal strategy `upper`: expected one of upper-bound"),
            "{err}"
        );
        for c in Candidates::ALL {
            assert_eq!(c.name().parse::<Candidates>().unwrap(), c);
        }
        assert!("explored".parse::<Candidates>().is_err());
    }

    /// Four cells whose scores order differently under each strategy:
    ///
    /// | cell   | mu    | sigma | Mean  | UpperBound | LowerBound | Mixed (a2 .75) |
    /// |--------|-------|-------|-------|------------|------------|----------------|
    /// | (0, 1) | 0.80  | 0.1   | 0.80* | 0.81       | 0.79       | 0.79 (minus)   |
    /// | (1, 2) | 0.795 | 0     | 0.795 | 0.795      | 0.795*     | 0.795          |
    /// | (2, 0) | 0.77  | 0.5   | 0.77  | 0.82*      | 0.72       | 0.72 (minus)   |
    /// | (3, 3) | 0.74  | 0.6   | 0.74  | 0.80       | 0.68       | 0.80* (plus)   |
    fn four_cells() -> Owned {
        let mut m = Owned::new(4, 4);
        m.set(TARGET, (0, 1), 0.80, 0.1);
        m.set(TARGET, (1, 2), 0.795, 0.0);
        m.set(TARGET, (2, 0), 0.77, 0.5);
        m.set(TARGET, (3, 3), 0.74, 0.6);
        // Another class is far more likely elsewhere: it must not matter.
        m.set(OTHER, (3, 0), 0.99, 0.5);
        m
    }

    #[test]
    fn each_strategy_picks_its_own_cell() {
        let m = four_cells();
        assert_eq!(pick(Strategy::Mean, &m), Some((0, 1)));
        assert_eq!(pick(Strategy::UpperBound, &m), Some((2, 0)));
        assert_eq!(pick(Strategy::LowerBound, &m), Some((1, 2)));
        assert_eq!(pick(Strategy::Mixed, &m), Some((3, 3)));
    }

    #[test]
    fn without_uncertainty_every_strategy_is_mean() {
        let m = four_cells();
        let mut view = m.view();
        view.uncertainty = None;
        for s in Strategy::ALL {
            let got = UncertaintyGoal::from_strategy(s).select(&view, TARGET, 0);
            assert_eq!(got, Some((0, 1)), "{s}");
        }
    }

    #[test]
    fn predicted_candidates_ignore_the_never_predicted_prior() {
        // 4 x 12 cells, all unexplored. Columns 0-2 were never predicted:
        // the prior 1/27 and no variance. Columns 3-5 were predicted: the
        // target is unlikely there (mu 0.01, sigma 0.05, UpperBound score
        // 0.015), except (2, 4) with mu 0.02 (score 0.025), still below the
        // prior.
        let prior = 1.0 / 27.0;
        let mut m = Owned::new(4, 12);
        let mut cov = vec![0u32; 48];
        for r in 0..4 {
            for c in 0..12 {
                if c < 3 {
                    m.set(TARGET, (r, c), prior, 0.0);
                } else {
                    m.set(TARGET, (r, c), 0.01, 0.05);
                    cov[r * 12 + c] = 2;
                }
            }
        }
        m.set(TARGET, (2, 4), 0.02, 0.05);
        let ub = UncertaintyGoalConfig {
            candidates: Candidates::Predicted,
            ..UncertaintyGoalConfig::for_strategy(Strategy::UpperBound)
        };
        assert_eq!(
            UncertaintyGoalConfig::for_strategy(Strategy::UpperBound).candidates,
            Candidates::Predicted
        );
        let pick = |m: &Owned, cand: Candidates| {
            let mut cfg = ub;
            cfg.candidates = cand;
            UncertaintyGoal::new(cfg).select(&m.view(), TARGET, 0)
        };
        // Without coverage, Predicted is Unexplored: the prior ties and the
        // map's corner wins.
        assert_eq!(pick(&m, Candidates::Predicted), Some((0, 0)));
        m.coverage = Some(cov.clone());
        assert_eq!(pick(&m, Candidates::Predicted), Some((2, 4)));
        assert_eq!(pick(&m, Candidates::Unexplored), Some((0, 0)));
        // A rejected goal's disk is skipped within the predicted cells.
        let mut g = UncertaintyGoal::new(ub);
        g.reject((2, 4));
        let next = g.select(&m.view(), TARGET, 0).unwrap();
        assert!(next.1 >= 3 && cell_distance(next, (2, 4)) > 3.0, "{next:?}");
        // Every predicted cell explored: back to every unexplored cell.
        for r in 0..4 {
            for c in 3..12 {
                m.explore((r, c));
            }
        }
        assert_eq!(pick(&m, Candidates::Predicted), Some((0, 0)));
        // A coverage layer of the wrong size is an inconsistent view.
        m.coverage = Some(vec![1; 47]);
        let err = m.view().validate().unwrap_err().to_string();
        assert!(err.contains("`coverage` has 47 values"), "{err}");
        assert_eq!(pick(&m, Candidates::Predicted), None);
        assert_eq!("predicted".parse::<Candidates>(), Ok(Candidates::Predicted));
    }

    #[test]
    fn observed_or_predicted_keeps_a_seen_target_and_drops_the_prior() {
        // 4 x 12 cells. Columns 0-2: never seen nor predicted (the prior
        // 1/27, no variance). Columns 3-7: explored by depth, the target
        // ruled out (mu 0.001). Columns 8-11: unexplored but predicted
        // (mu 0.01, sigma 0.05: UpperBound 0.015), (1, 9) a little more
        // (mu 0.02: 0.025).
        let prior = 1.0 / 27.0;
        let mut m = Owned::new(4, 12);
        let mut cov = vec![0u32; 48];
        for r in 0..4 {
            for c in 0..12 {
                match c {
                    0..=2 => m.set(TARGET, (r, c), prior, 0.0),
                    3..=7 => {
                        m.set(TARGET, (r, c), 0.001, 0.0);
                        m.explore((r, c));
                        cov[r * 12 + c] = 3;
                    }
                    _ => {
                        m.set(TARGET, (r, c), 0.01, 0.05);
                        cov[r * 12 + c] = 1;
                    }
                }
            }
        }
        m.set(TARGET, (1, 9), 0.02, 0.05);
        m.coverage = Some(cov);
        let pick = |m: &Owned, cand: Candidates| {
            let mut cfg = UncertaintyGoalConfig::for_strategy(Strategy::UpperBound);
            cfg.candidates = cand;
            cfg.reachable_only = false;
            UncertaintyGoal::new(cfg).select(&m.view(), TARGET, 0)
        };
        // Nothing seen of the target: the best predicted cell, as under
        // Predicted; All sends the agent to the prior's corner.
        assert_eq!(pick(&m, Candidates::ObservedOrPredicted), Some((1, 9)));
        assert_eq!(pick(&m, Candidates::Predicted), Some((1, 9)));
        assert_eq!(pick(&m, Candidates::All), Some((0, 0)));
        // The target seen at (2, 5) (mu 0.9 after fusion): it stays the
        // goal, where the unexplored rules look past it.
        m.set(TARGET, (2, 5), 0.9, 0.0);
        assert_eq!(pick(&m, Candidates::ObservedOrPredicted), Some((2, 5)));
        assert_eq!(pick(&m, Candidates::All), Some((2, 5)));
        assert_eq!(pick(&m, Candidates::Predicted), Some((1, 9)));
        assert_eq!(pick(&m, Candidates::Unexplored), Some((0, 0)));
        // Without a coverage layer it is All.
        m.coverage = None;
        m.set(TARGET, (2, 5), 0.001, 0.0);
        assert_eq!(pick(&m, Candidates::ObservedOrPredicted), Some((0, 0)));
    }

    #[test]
    fn walled_in_cells_lose_to_reachable_ones_unless_none_is_reachable() {
        // 12 x 12 open cells; a wall ring (rows/cols 1..=7) encloses a
        // pocket whose centre (4, 4) looks most like the target. The agent
        // stands outside at (10, 10); a reachable cell (10, 2) scores less.
        let mut m = Owned::new(12, 12);
        let occ = OccupancyClass::Occupied.index() * 144;
        for i in 1..=7 {
            for (r, c) in [(1, i), (7, i), (i, 1), (i, 7)] {
                m.occ[occ + r * 12 + c] = 1.0;
            }
        }
        m.set(TARGET, (4, 4), 0.9, 0.0);
        m.set(TARGET, (10, 2), 0.5, 0.0);
        let mut view = m.view();
        view.agent_cell = (10, 10);
        let mut cfg = UncertaintyGoalConfig::for_strategy(Strategy::UpperBound);
        assert!(cfg.reachable_only);
        assert_eq!(UncertaintyGoal::new(cfg).best(&view, TARGET), Some((10, 2)));
        cfg.reachable_only = false;
        assert_eq!(UncertaintyGoal::new(cfg).best(&view, TARGET), Some((4, 4)));
        // Every candidate walled in: the best one regardless.
        let mut m2 = Owned::new(12, 12);
        m2.occ.clone_from(&m.occ);
        m2.explored.fill(true);
        for r in 2..=6 {
            for c in 2..=6 {
                m2.explored[r * 12 + c] = false;
            }
        }
        m2.set(TARGET, (5, 3), 0.4, 0.0);
        let mut view = m2.view();
        view.agent_cell = (10, 10);
        cfg.reachable_only = true;
        // (Under the observed-or-predicted candidates the explored cells
        // outside would compete too; the unexplored rule leaves only the
        // walled-in ones.)
        cfg.candidates = Candidates::Unexplored;
        assert_eq!(UncertaintyGoal::new(cfg).best(&view, TARGET), Some((5, 3)));
    }

    #[test]
    fn explored_cells_are_excluded_or_zeroed() {
        // LowerBound with every unexplored score negative: mu = 0.01 and
        // sigma = 0.3 give 0.01 - 0.03 = -0.02; the best, (2, 2), has
        // mu = 0.02: 0.02 - 0.03 = -0.01. Explored cells (1, 1) and (3, 0)
        // hold a high target probability of their own.
        let mut m = Owned::new(4, 4);
        for r in 0..4 {
            for c in 0..4 {
                m.set(TARGET, (r, c), 0.01, 0.3);
            }
        }
        m.set(TARGET, (2, 2), 0.02, 0.3);
        m.set(TARGET, (1, 1), 0.9, 0.0);
        m.set(TARGET, (3, 0), 0.95, 0.0);
        m.explore((1, 1));
        m.explore((3, 0));
        let mut cfg = UncertaintyGoalConfig::for_strategy(Strategy::LowerBound);
        // The default without a coverage layer is the unexplored rule (Q4
        // fixed): the best unexplored cell, negative as it is.
        assert_eq!(
            UncertaintyGoal::new(cfg).select(&m.view(), TARGET, 0),
            Some((2, 2))
        );
        // The paper's observed-or-hallucinated rule without a coverage
        // layer lets every cell compete: the explored cell with the best
        // own score.
        cfg.candidates = Candidates::ObservedOrPredicted;
        assert_eq!(
            UncertaintyGoal::new(cfg).select(&m.view(), TARGET, 0),
            Some((3, 0))
        );
        // Q4 fixed: the best unexplored cell, negative as it is.
        cfg.candidates = Candidates::Unexplored;
        assert_eq!(
            UncertaintyGoal::new(cfg).select(&m.view(), TARGET, 0),
            Some((2, 2))
        );
        // Published zeroing: explored cells score 0 > -0.01, and the first
        // in raster order wins (Q4).
        cfg.candidates = Candidates::UnexploredZeroed;
        assert_eq!(
            UncertaintyGoal::new(cfg).select(&m.view(), TARGET, 0),
            Some((1, 1))
        );
        // All cells (D6): the explored cell with the best own score.
        cfg.candidates = Candidates::All;
        assert_eq!(
            UncertaintyGoal::new(cfg).select(&m.view(), TARGET, 0),
            Some((3, 0))
        );
        // Every cell explored: nothing to choose unless zeroed or all.
        m.explored.fill(true);
        cfg.candidates = Candidates::Unexplored;
        assert_eq!(UncertaintyGoal::new(cfg).select(&m.view(), TARGET, 0), None);
        cfg.candidates = Candidates::UnexploredZeroed;
        assert_eq!(
            UncertaintyGoal::new(cfg).select(&m.view(), TARGET, 0),
            Some((0, 0))
        );
    }

    #[test]
    fn ties_go_to_the_first_cell_in_raster_order() {
        let mut m = Owned::new(3, 3);
        m.set(TARGET, (2, 0), 0.6, 0.2);
        m.set(TARGET, (1, 2), 0.6, 0.2);
        m.set(TARGET, (2, 2), 0.6, 0.2);
        for s in Strategy::ALL {
            assert_eq!(pick(s, &m), Some((1, 2)), "{s}");
        }
        // An all-zero map: every cell ties at 0, the first cell wins.
        let m = Owned::new(3, 3);
        assert_eq!(pick(Strategy::UpperBound, &m), Some((0, 0)));
    }

    #[test]
    fn missing_layers_and_bad_shapes_give_no_goal() {
        let m = four_cells();
        let mut view = m.view();
        view.semantic = None;
        assert_eq!(
            UncertaintyGoal::default().select(&view, TARGET, 0),
            None,
            "no semantic layer"
        );
        let short = vec![0.0f32; 5];
        let mut view = m.view();
        view.semantic = Some(&short);
        assert_eq!(UncertaintyGoal::default().select(&view, TARGET, 0), None);
        let mut view = m.view();
        view.uncertainty = Some(&short);
        assert_eq!(UncertaintyGoal::default().select(&view, TARGET, 0), None);
        let mut view = m.view();
        view.explored = &[];
        assert!(UncertaintyGoal::default().scores(&view, TARGET).is_none());
    }

    #[test]
    fn nan_and_negative_variance_do_not_win_or_panic() {
        let mut m = four_cells();
        m.set(TARGET, (0, 0), f32::NAN, 0.0);
        // A slightly negative variance (rounding) counts as sigma = 0.
        let i = (TARGET.index() * 4 + 1) * 4 + 2;
        m.var[i] = -1e-9;
        assert_eq!(pick(Strategy::UpperBound, &m), Some((2, 0)));
        assert_eq!(pick(Strategy::Mean, &m), Some((0, 1)));
    }

    #[test]
    fn rejected_goals_are_avoided_until_reset() {
        let mut m = Owned::new(1, 12);
        // Decreasing target probability along the row.
        for c in 0..12 {
            m.set(TARGET, (0, c), 0.9 - 0.05 * c as f32, 0.0);
        }
        let mut policy = UncertaintyGoal::from_strategy(Strategy::Mean);
        assert_eq!(policy.select(&m.view(), TARGET, 0), Some((0, 0)));
        policy.reject((0, 0));
        policy.reject((0, 0));
        assert_eq!(policy.rejected(), &[(0, 0)]);
        // The 0.3 m disk covers cells 0..=3 at 0.1 m cells.
        assert_eq!(policy.select(&m.view(), TARGET, 1), Some((0, 4)));
        policy.reject((0, 4));
        assert_eq!(policy.select(&m.view(), TARGET, 2), Some((0, 8)));
        policy.reset(7);
        assert!(policy.rejected().is_empty());
        assert_eq!(policy.select(&m.view(), TARGET, 3), Some((0, 0)));
    }

    #[test]
    fn reached_goals_are_not_chosen_again() {
        let mut m = Owned::new(1, 12);
        m.set(TARGET, (0, 9), 0.6, 0.0);
        m.set(TARGET, (0, 2), 0.5, 0.0);
        let mut policy = UncertaintyGoal::from_strategy(Strategy::Mean);
        let mut view = m.view();
        view.agent_cell = (0, 0);
        assert_eq!(policy.select(&view, TARGET, 0), Some((0, 9)));
        // Still 4 cells (0.4 m) away: the goal stands.
        view.agent_cell = (0, 5);
        assert_eq!(policy.select(&view, TARGET, 20), Some((0, 9)));
        assert!(policy.reached().is_empty());
        // Within 0.3 m, yet unexplored and still the argmax: skipped.
        view.agent_cell = (0, 7);
        assert_eq!(policy.select(&view, TARGET, 40), Some((0, 2)));
        assert_eq!(policy.reached(), &[(0, 9)]);
        // Without the option the agent would be sent back to it.
        let mut cfg = UncertaintyGoalConfig::for_strategy(Strategy::Mean);
        cfg.skip_reached = false;
        let mut plain = UncertaintyGoal::new(cfg);
        assert_eq!(plain.select(&view, TARGET, 0), Some((0, 9)));
        assert_eq!(plain.select(&view, TARGET, 1), Some((0, 9)));
        policy.reset(0);
        assert!(policy.reached().is_empty());
    }

    #[test]
    fn stop_rule_fires_on_a_hallucinated_target_within_half_a_metre() {
        // A predicted map: the target appears at p = 0.8 in a cell never
        // seen by depth (unexplored); the stop rule reads the semantic layer
        // whatever the explored mask says.
        let mut m = Owned::new(11, 11);
        m.set(TARGET, (5, 9), 0.8, 0.3);
        m.set(OTHER, (5, 6), 0.99, 0.0);
        let rule = StopRule::default();
        let mut view = m.view();
        // 4 cells = 0.4 m away: stop.
        view.agent_cell = (5, 5);
        assert!(rule.should_stop(&view, TARGET, &[]));
        // 3-4-5 offset: exactly 0.5 m, stop (<=).
        view.agent_cell = (1, 6);
        assert!(rule.should_stop(&view, TARGET, &[]));
        // 6 cells = 0.6 m: no stop.
        view.agent_cell = (5, 3);
        assert!(!rule.should_stop(&view, TARGET, &[]));
        // Close, but the hallucination is not confident enough.
        m.set(TARGET, (5, 9), 0.74, 0.3);
        let mut view = m.view();
        view.agent_cell = (5, 8);
        assert!(!rule.should_stop(&view, TARGET, &[]));
        // Another class's confident cell next to the agent never stops it.
        view.agent_cell = (5, 6);
        assert!(!rule.should_stop(&view, TARGET, &[]));
    }
}
