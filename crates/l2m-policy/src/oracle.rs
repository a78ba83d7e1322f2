//! Oracle modes for the ablations: OracleStop and GtPath. Agents never see
//! the oracle otherwise.

use glam::Vec2;
use l2m_core::{Action, EgoGrid, Oracle, Pose2, StepOutcome};

use crate::LocalPolicy;
use crate::planner::PlanError;
use crate::view::{Cell, MapView};

/// Stop as soon as the true geodesic distance to the nearest goal view
/// point is at most the oracle's success distance.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OracleStop;

impl OracleStop {
    /// True if the agent at `position` should stop (`distance_to_goal <=
    /// success_distance`); an unreachable position never stops.
    pub fn should_stop(&self, oracle: &dyn Oracle, position: Vec2) -> bool {
        oracle
            .distance_to_goal(position)
            .is_some_and(|d| d <= oracle.success_distance())
    }
}

/// The world point of a global-map cell for a map laid out in the ego frame
/// of `start` with the agent at cell `(a, a)` of a `size`-cell grid (the
/// [`EgoGrid`] convention of `l2m-core`). Use it as [`GtPath`]'s transform
/// when the map follows that convention.
pub fn start_frame_cell_to_world(start: Pose2, grid: EgoGrid) -> impl Fn(Cell) -> Vec2 {
    move |(r, c)| grid.cell_to_world(&start, r as i64, c as i64)
}

/// One GtPath step: the oracle's next action from `pose` toward `target`,
/// the world point of goal cell `goal`; at the goal, [`PlanError::AtGoal`];
/// without a path, [`PlanError::GoalUnreachable`]. Every GtPath policy
/// ([`GtPath`], `l2m-agent`'s shared-oracle one) steps through it.
pub fn gt_path_action(
    oracle: &dyn Oracle,
    pose: &Pose2,
    target: Vec2,
    map: &MapView,
    goal: Cell,
) -> Result<Action, PlanError> {
    let (row, col) = map.agent_cell;
    match oracle.shortest_path_action(pose, target) {
        None => Err(PlanError::GoalUnreachable {
            row: goal.0,
            col: goal.1,
            agent_row: row,
            agent_col: col,
            reason: "the oracle finds no path on the true navigable grid",
        }),
        Some(Action::Stop) => Err(PlanError::AtGoal { row, col }),
        Some(a) => Ok(a),
    }
}

/// Follows [`Oracle::shortest_path_action`] toward the chosen goal cell,
/// converted to world coordinates by a caller-supplied transform.
pub struct GtPath<'a> {
    oracle: &'a dyn Oracle,
    to_world: Box<dyn Fn(Cell) -> Vec2 + 'a>,
    pose: Pose2,
}

impl<'a> GtPath<'a> {
    /// A GtPath policy over `oracle`, mapping cells to world points with `to_world`.
    pub fn new(oracle: &'a dyn Oracle, to_world: impl Fn(Cell) -> Vec2 + 'a) -> Self {
        Self {
            oracle,
            to_world: Box::new(to_world),
            pose: Pose2::default(),
        }
    }

    /// The pose the policy believes the agent is at.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }
}

impl LocalPolicy for GtPath<'_> {
    fn reset(&mut self, start: &Pose2) {
        self.pose = *start;
    }

    fn act(&mut self, map: &MapView, goal: Cell) -> Result<Action, PlanError> {
        gt_path_action(self.oracle, &self.pose, (self.to_world)(goal), map, goal)
    }

    fn notify(&mut self, outcome: &StepOutcome) {
        self.pose = outcome.pose;
    }
}
