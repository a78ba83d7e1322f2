//! `l2m-policy`: goal policies, the stop decision, the grid planner and the
//! oracle modes of L2M (reference sections 6 and 7).
//!
//! Everything here reads the agent's global map through the borrowed
//! [`MapView`] (channel-major slices the map crate hands out), so this crate
//! depends only on `l2m-core` (plus `glam` and `thiserror`), never on
//! `l2m-map`. The frame and the heading convention are documented in
//! [`view`].
//!
//! * [`LocalPolicy`]: one action toward a goal cell. [`GridPlanner`] is the
//!   SemExp / PONI recipe (traversable map, exact-cost Dijkstra distance
//!   field, waypoint ring, turn-or-forward rule, collision marking, stuck
//!   escape); [`RandomActions`] drives the random-walk baseline; [`GtPath`]
//!   follows the true shortest path (oracle ablation).
//! * [`GoalPolicy`]: which cell to head for. [`RandomWalk`] and
//!   [`Frontier`] need no model; [`UncertaintyGoal`] is L2M's score
//!   `mu + sgn(a2 - mu) a1 sigma` over the predicted map ([`Strategy`]:
//!   UpperBound, LowerBound, Mixed, Mean); [`GoalScheduler`] applies the
//!   replanning cadence (every 20 steps or within 0.2 m of the goal, D12).
//! * [`StopRule`]: the reference stop decision (target probability >= 0.75
//!   within 0.5 m; the paper's on-path rule as an option) and
//!   [`OracleStop`].
//! * [`Navigator`]: one agent step in the reference order (goal selection
//!   if due, stop test, local action) with fallbacks on planner failures.

pub mod goals;
pub mod navigator;
pub mod oracle;
pub mod planner;
pub mod stop;
pub mod uncertainty;
pub mod view;

pub use goals::{Frontier, FrontierConfig, GoalScheduler, RandomActions, RandomWalk};
pub use navigator::{NavStats, Navigator};
pub use oracle::{GtPath, OracleStop, gt_path_action};
pub use planner::{GridPlanner, PlanError, PlannerConfig};
pub use stop::{BENCHMARK_STOP_DISTANCE_M, StopMode, StopRule};
pub use uncertainty::{
    Candidates, ParseNameError, Strategy, UncertaintyGoal, UncertaintyGoalConfig,
};
pub use view::{Cell, MapError, MapView};

use l2m_core::{Action, Pose2, SemanticClass, StepOutcome};

/// Produces one action toward a goal cell of the global map.
pub trait LocalPolicy {
    /// Starts a new episode at `start` (clears collision and visited memory).
    fn reset(&mut self, start: &Pose2);

    /// The next action toward `goal`. Never returns [`Action::Stop`]: the
    /// stop decision belongs to [`StopRule`] / [`OracleStop`].
    fn act(&mut self, map: &MapView, goal: Cell) -> Result<Action, PlanError>;

    /// What the last action did (collision marking, stuck detection).
    fn notify(&mut self, outcome: &StepOutcome);

    /// The planned path from `from` to the last goal, `from` first, if the
    /// policy keeps one (for the paper's on-path stop rule); empty otherwise.
    fn planned_path(&self, from: Cell) -> Vec<Cell> {
        let _ = from;
        Vec::new()
    }
}

/// Chooses the goal cell the local policy heads for.
pub trait GoalPolicy {
    /// Starts a new episode; `seed` reseeds any randomness.
    fn reset(&mut self, seed: u64) {
        let _ = seed;
    }

    /// A goal cell for `target` at step `step`, or `None` if there is none
    /// (for example no reachable frontier left).
    fn select(&mut self, map: &MapView, target: SemanticClass, step: usize) -> Option<Cell>;

    /// The local policy could not reach `goal`; a policy may avoid it (and
    /// its neighbourhood) for the rest of the episode.
    fn reject(&mut self, goal: Cell) {
        let _ = goal;
    }
}
