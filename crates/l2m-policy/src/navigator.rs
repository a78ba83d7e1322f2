//! The per-step decision of an ObjectNav agent: goal selection if due, the
//! stop test, then one local-policy action (reference section 5.6, step 6),
//! with fallbacks when the planner fails.

use l2m_core::{Action, Pose2, Rng, SemanticClass, StepOutcome};

use crate::goals::GoalScheduler;
use crate::planner::PlanError;
use crate::stop::{StopMode, StopRule};
use crate::view::{Cell, MapView};
use crate::{GoalPolicy, LocalPolicy};

/// Counters of one episode's decisions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NavStats {
    /// Goal selections.
    pub selections: usize,
    /// Steps without any goal (the agent turned on the spot to look around).
    pub no_goal: usize,
    /// Planner failures (any [`PlanError`]).
    pub plan_errors: usize,
    /// Steps that fell back to a random action after a failure.
    pub random_fallbacks: usize,
}

/// Joins a goal policy, a local policy, the replanning cadence and a stop rule.
///
/// Each [`Navigator::step`]: (1) re-select the goal if due
/// ([`GoalScheduler`]); (2) if a stop rule is set and fires, return
/// [`Action::Stop`]; (3) ask the local policy for an action. If the local
/// policy reports the goal reached or unreachable, a new goal is selected at
/// once and tried (an unreachable goal is first passed to
/// [`GoalPolicy::reject`]); if that fails too, a seeded random FORWARD /
/// LEFT / RIGHT is taken. Without any goal the agent turns left to look
/// around.
pub struct Navigator<'a> {
    /// Chooses goals.
    pub goal_policy: Box<dyn GoalPolicy + 'a>,
    /// Produces actions toward the goal.
    pub local: Box<dyn LocalPolicy + 'a>,
    /// The replanning cadence.
    pub scheduler: GoalScheduler,
    /// The stop decision, `None` to never stop on its own (for example
    /// when the runner's OracleStop decides).
    pub stop: Option<StopRule>,
    rng: Rng,
    stats: NavStats,
}

impl<'a> Navigator<'a> {
    /// A navigator with the default cadence (20 steps, 0.2 m).
    pub fn new(
        goal_policy: Box<dyn GoalPolicy + 'a>,
        local: Box<dyn LocalPolicy + 'a>,
        stop: Option<StopRule>,
    ) -> Self {
        Self {
            goal_policy,
            local,
            scheduler: GoalScheduler::default(),
            stop,
            rng: Rng::new(0),
            stats: NavStats::default(),
        }
    }

    /// Starts an episode at `start`; `seed` seeds the fallbacks and the goal policy.
    pub fn reset(&mut self, start: &Pose2, seed: u64) {
        self.rng = Rng::derive(seed, 1);
        self.goal_policy.reset(Rng::derive(seed, 2).next_u64());
        self.local.reset(start);
        self.scheduler.reset();
        self.stats = NavStats::default();
    }

    /// This episode's counters.
    pub fn stats(&self) -> NavStats {
        NavStats {
            selections: self.scheduler.selections(),
            ..self.stats
        }
    }

    /// The current goal.
    pub fn goal(&self) -> Option<Cell> {
        self.scheduler.current()
    }

    /// One decision for step `step` on `map`.
    pub fn step(&mut self, map: &MapView, target: SemanticClass, step: usize) -> Action {
        let goal = self
            .scheduler
            .update(self.goal_policy.as_mut(), map, target, step);
        if let Some(rule) = &self.stop {
            let path = match (rule.mode, goal) {
                (StopMode::Paper, Some(_)) => self.local.planned_path(map.agent_cell),
                _ => Vec::new(),
            };
            if rule.should_stop(map, target, &path) {
                return Action::Stop;
            }
        }
        let Some(goal) = goal else {
            self.stats.no_goal += 1;
            return Action::TurnLeft;
        };
        match self.local.act(map, goal) {
            Ok(a) => a,
            Err(e) => {
                self.stats.plan_errors += 1;
                if matches!(e, PlanError::GoalUnreachable { .. }) {
                    self.goal_policy.reject(goal);
                }
                if matches!(
                    e,
                    PlanError::AtGoal { .. } | PlanError::GoalUnreachable { .. }
                ) {
                    self.scheduler.invalidate();
                    if let Some(g) =
                        self.scheduler
                            .update(self.goal_policy.as_mut(), map, target, step)
                    {
                        match self.local.act(map, g) {
                            Ok(a) => return a,
                            Err(e2) => {
                                self.stats.plan_errors += 1;
                                if matches!(e2, PlanError::GoalUnreachable { .. }) {
                                    self.goal_policy.reject(g);
                                }
                            }
                        }
                    } else {
                        self.stats.no_goal += 1;
                        return Action::TurnLeft;
                    }
                    self.scheduler.invalidate();
                }
                self.stats.random_fallbacks += 1;
                [Action::MoveForward, Action::TurnLeft, Action::TurnRight][self.rng.below(3)]
            }
        }
    }

    /// What the last action did.
    pub fn notify(&mut self, outcome: &StepOutcome) {
        self.local.notify(outcome);
    }
}
