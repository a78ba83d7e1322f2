//! The L2M goal policy inside the navigator: an unreachable argmax is
//! rejected and replaced at once, a reached goal the camera cannot see is
//! left for the next one, and the agent drives to a hallucinated target and
//! stops on the predicted map.

mod common;

use common::{OwnedMap, Sim, TARGET};
use l2m_core::Action;
use l2m_policy::{
    GridPlanner, Navigator, PlannerConfig, StopRule, Strategy, UncertaintyGoal,
    UncertaintyGoalConfig,
};

/// A known house with two unknown pockets: one inside a thick wall block
/// (rows 8-9, cols 10-11), which no goal disk reaches from the room, and one
/// open to the room (rows 8-9, cols 17-20). Corridors are 5 cells wide so
/// the planner's 2-cell obstacle dilation leaves them open.
const HOUSE: &str = "
########################
#......................#
#......................#
#......................#
#......................#
#......................#
#.......######.........#
#.......######.........#
#.......##??##...????..#
#.......##??##...????..#
#.......######.........#
#.......######.........#
#......................#
#......................#
#......................#
#......................#
#......................#
########################
";

/// Runs `steps` navigator steps from `start` on a fixed map; the goal after
/// every step.
fn drive(
    nav: &mut Navigator,
    known: &OwnedMap,
    start: (usize, usize),
    steps: usize,
) -> Vec<Option<(usize, usize)>> {
    let mut sim = Sim::new(start, 0.0);
    nav.reset(&sim.pose(known.cell), 5);
    let mut goals = Vec::new();
    for step in 0..steps {
        let view = known.view(sim.cell(), sim.yaw);
        let a = nav.step(&view, TARGET, step);
        assert_ne!(a, Action::Stop, "p < 0.75 never stops");
        let outcome = sim.step(known, a);
        nav.notify(&outcome);
        goals.push(nav.goal());
    }
    goals
}

#[test]
fn a_reached_but_unseen_goal_is_left_for_the_next_one() {
    // The map never changes (no sensing): the open pocket stays unexplored
    // however close the agent comes, like a cell the camera cannot see.
    let mut known = OwnedMap::from_ascii(HOUSE);
    let hw = known.rows * known.cols;
    let t = TARGET.index() * hw;
    known.sem[t + 8 * known.cols + 17] = 0.6;
    known.sem[t + 9 * known.cols + 20] = 0.4; // 3.2 cells from (8, 17)
    let (first, second) = (Some((8, 17)), Some((9, 20)));

    let planner = || Box::new(GridPlanner::new(PlannerConfig::default()));
    let mut nav = Navigator::new(
        Box::new(UncertaintyGoal::from_strategy(Strategy::UpperBound)),
        planner(),
        Some(StopRule::default()),
    );
    let goals = drive(&mut nav, &known, (14, 3), 150);
    assert_eq!(goals[0], first);
    let switched = goals.iter().position(|&g| g == second);
    let switched = switched.unwrap_or_else(|| panic!("never left {first:?}: {goals:?}"));
    assert!(
        goals[switched..].iter().all(|&g| g != first),
        "went back to a reached goal: {goals:?}"
    );

    // Without skip_reached the reached cell stays the argmax for good and
    // the agent dithers around it on random fallbacks.
    let mut cfg = UncertaintyGoalConfig::for_strategy(Strategy::UpperBound);
    cfg.skip_reached = false;
    let mut nav = Navigator::new(
        Box::new(UncertaintyGoal::new(cfg)),
        planner(),
        Some(StopRule::default()),
    );
    let goals = drive(&mut nav, &known, (14, 3), 150);
    assert!(goals.iter().all(|&g| g == first), "{goals:?}");
    assert!(nav.stats().random_fallbacks > 0, "{:?}", nav.stats());
}

#[test]
fn an_unreachable_argmax_is_rejected_and_the_next_best_is_taken() {
    let mut known = OwnedMap::from_ascii(HOUSE);
    let hw = known.rows * known.cols;
    let t = TARGET.index() * hw;
    // The walled-in pocket looks most like the target; the open pocket less.
    for (r, c) in [(8, 10), (8, 11), (9, 10), (9, 11)] {
        known.sem[t + r * known.cols + c] = 0.6;
    }
    for r in 8..=9 {
        for c in 17..=20 {
            known.sem[t + r * known.cols + c] = 0.4;
        }
    }
    let first_step = |reachable_only: bool| {
        let mut cfg = UncertaintyGoalConfig::for_strategy(Strategy::UpperBound);
        cfg.reachable_only = reachable_only;
        let planner = GridPlanner::new(PlannerConfig::default());
        let mut nav = Navigator::new(
            Box::new(UncertaintyGoal::new(cfg)),
            Box::new(planner),
            Some(StopRule::default()),
        );
        let start = Sim::new((14, 3), 0.0);
        nav.reset(&start.pose(known.cell), 1);
        let view = known.view(start.cell(), start.yaw);
        let action = nav.step(&view, TARGET, 0);
        assert_ne!(action, Action::Stop, "p = 0.6 < 0.75 never stops");
        (nav.goal(), nav.stats())
    };
    // Published behaviour (score only): the first choice, (8, 10), was
    // unreachable; the replacement is the first cell of the open pocket in
    // raster order.
    let (goal, stats) = first_step(false);
    assert_eq!(goal, Some((8, 17)));
    assert_eq!(stats.plan_errors, 1, "{stats:?}");
    assert_eq!(stats.random_fallbacks, 0, "{stats:?}");
    assert_eq!(stats.selections, 2, "{stats:?}");
    // Default: the walled-in pocket is never chosen.
    let (goal, stats) = first_step(true);
    assert_eq!(goal, Some((8, 17)));
    assert_eq!(stats.plan_errors, 0, "{stats:?}");
    assert_eq!(stats.selections, 1, "{stats:?}");
}

#[test]
fn drives_to_a_hallucinated_target_and_stops_within_half_a_metre() {
    let mut known = OwnedMap::from_ascii(HOUSE);
    let hw = known.rows * known.cols;
    let t = TARGET.index() * hw;
    let target_cell = (9, 19);
    known.sem[t + target_cell.0 * known.cols + target_cell.1] = 0.8;
    let mut nav = Navigator::new(
        Box::new(UncertaintyGoal::from_strategy(Strategy::UpperBound)),
        Box::new(GridPlanner::new(PlannerConfig::default())),
        Some(StopRule::default()),
    );
    let mut sim = Sim::new((14, 3), 0.0);
    nav.reset(&sim.pose(known.cell), 3);
    let mut stopped = false;
    for step in 0..300 {
        let view = known.view(sim.cell(), sim.yaw);
        let a = nav.step(&view, TARGET, step);
        if a == Action::Stop {
            stopped = true;
            break;
        }
        let outcome = sim.step(&known, a);
        eprintln!(
            "{step} {a:?} {:?} {:?} {:?}",
            sim.cell(),
            nav.goal(),
            nav.stats()
        );
        nav.notify(&outcome);
    }
    assert!(stopped, "never stopped; agent at {:?}", sim.cell());
    assert_eq!(nav.goal(), Some(target_cell));
    let (r, c) = sim.cell();
    let d = ((r as f32 - target_cell.0 as f32).powi(2) + (c as f32 - target_cell.1 as f32).powi(2))
        .sqrt()
        * known.cell;
    assert!(d <= 0.5 + 1e-6, "stopped {d} m from the target");
    // The planner never needed the random fallback on this open map.
    assert_eq!(nav.stats().random_fallbacks, 0);
}
