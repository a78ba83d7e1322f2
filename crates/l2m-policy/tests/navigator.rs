//! End to end on a tiny simulated house: frontier exploration, the grid
//! planner and the stop rule find a target that starts out of sight.

mod common;

use common::{OwnedMap, Sim, TARGET};
use l2m_core::{Action, SemanticClass};
use l2m_policy::{
    Frontier, GridPlanner, LocalPolicy, Navigator, PlannerConfig, RandomActions, RandomWalk,
    StopRule,
};

const HOUSE: &str = "
##############################
#............#...............#
#............#...............#
#............#...............#
#............................#
#............................#
#............................#
#............................#
#............................#
#............................#
#............#...............#
#............#.........TT....#
#............#.........TT....#
##############################
";

/// Reveals every cell within `range` cells of the agent with a clear line
/// of sight (walls are revealed but block what is behind them).
fn sense(world: &OwnedMap, known: &mut OwnedMap, at: (f32, f32), range: f32) {
    let hw = world.rows * world.cols;
    for r in 0..world.rows {
        for c in 0..world.cols {
            let (cr, cc) = (r as f32 + 0.5, c as f32 + 0.5);
            let d = ((cr - at.0).powi(2) + (cc - at.1).powi(2)).sqrt();
            if d > range {
                continue;
            }
            let n = (d * 3.0).ceil() as usize;
            let visible = (1..n).all(|k| {
                let t = k as f32 / n as f32;
                let (pr, pc) = (at.0 + (cr - at.0) * t, at.1 + (cc - at.1) * t);
                let (ir, ic) = (pr as usize, pc as usize);
                (ir, ic) == (r, c) || !world.walls[ir * world.cols + ic]
            });
            if !visible {
                continue;
            }
            let i = r * world.cols + c;
            known.explored[i] = true;
            for k in 0..3 {
                known.occ[k * hw + i] = world.occ[k * hw + i];
            }
            for k in 0..27 {
                known.sem[k * hw + i] = world.sem[k * hw + i];
            }
        }
    }
}

fn target_distance(world: &OwnedMap, at: (f32, f32)) -> f32 {
    let hw = world.rows * world.cols;
    (0..hw)
        .filter(|&i| world.sem[TARGET.index() * hw + i] > 0.5)
        .map(|i| {
            let (r, c) = ((i / world.cols) as f32 + 0.5, (i % world.cols) as f32 + 0.5);
            ((r - at.0).powi(2) + (c - at.1).powi(2)).sqrt() * world.cell
        })
        .fold(f32::INFINITY, f32::min)
}

/// Runs the navigator; returns (steps, stopped, final distance to the target in m).
fn episode(nav: &mut Navigator, budget: usize) -> (usize, bool, f32) {
    let world = OwnedMap::from_ascii(HOUSE);
    let mut known = world.forget();
    let mut sim = Sim::new((2, 3), 0.0);
    nav.reset(&sim.pose(world.cell), 42);
    for step in 0..budget {
        sense(&world, &mut known, (sim.r, sim.c), 20.0);
        if step == 0 {
            let hw = known.rows * known.cols;
            let seen = known.sem[TARGET.index() * hw..][..hw]
                .iter()
                .any(|&p| p > 0.5);
            assert!(!seen, "the target must start out of sight");
        }
        let a = nav.step(&known.view(sim.cell(), sim.yaw), TARGET, step);
        if a == Action::Stop {
            return (step, true, target_distance(&world, (sim.r, sim.c)));
        }
        let out = sim.step(&world, a);
        nav.notify(&out);
    }
    (budget, false, target_distance(&world, (sim.r, sim.c)))
}

#[test]
fn frontier_planner_and_stop_rule_find_a_hidden_target() {
    let mut nav = Navigator::new(
        Box::new(Frontier::default()),
        Box::new(GridPlanner::new(PlannerConfig::default())),
        Some(StopRule::default()),
    );
    let (steps, stopped, dist) = episode(&mut nav, 500);
    assert!(
        stopped,
        "no stop in {steps} steps, {dist} m from the target, {:?}",
        nav.stats()
    );
    // The stop rule fires within 0.5 m of a target cell centre (+ the
    // agent's offset inside its cell).
    assert!(dist <= 0.5 + 0.08, "stopped {dist} m from the target");
    assert!(steps > 30, "the target is far: {steps} steps");
    assert!(nav.stats().selections >= 1);
}

#[test]
fn without_a_semantic_layer_the_agent_never_stops() {
    let world = OwnedMap::from_ascii(HOUSE);
    let mut nav = Navigator::new(
        Box::new(Frontier::default()),
        Box::new(GridPlanner::new(PlannerConfig::default())),
        Some(StopRule::default()),
    );
    let sim = Sim::new((10, 3), 0.0);
    nav.reset(&sim.pose(0.1), 1);
    let mut v = world.view(sim.cell(), 0.0);
    v.semantic = None;
    assert_ne!(nav.step(&v, SemanticClass::Chair, 0), Action::Stop);
}

#[test]
fn random_walk_baseline_is_seeded_and_moves() {
    let run = || {
        let mut nav = Navigator::new(
            Box::new(RandomWalk::new(3.0, 0)),
            Box::new(RandomActions::new(0)),
            Some(StopRule::default()),
        );
        let world = OwnedMap::from_ascii(HOUSE);
        let known = world.forget();
        let mut sim = Sim::new((10, 3), 0.0);
        nav.reset(&sim.pose(0.1), 9);
        let mut actions = Vec::new();
        for step in 0..60 {
            let a = nav.step(&known.view(sim.cell(), sim.yaw), TARGET, step);
            actions.push(a);
            sim.step(&world, a);
        }
        actions
    };
    let a = run();
    assert_eq!(a, run());
    assert!(
        a.contains(&Action::MoveForward)
            && a.contains(&Action::TurnLeft)
            && a.contains(&Action::TurnRight)
    );
}

#[test]
fn planned_path_descends_to_the_goal_disk() {
    let world = OwnedMap::from_ascii(HOUSE);
    let mut p = GridPlanner::new(PlannerConfig::default());
    p.reset(&l2m_core::Pose2::default());
    p.act(&world.view((10, 3), 0.0), (3, 20)).unwrap();
    let path = p.planned_path((10, 3));
    assert_eq!(path[0], (10, 3));
    let last = *path.last().unwrap();
    let d = (((last.0 as f32 - 3.0).powi(2) + (last.1 as f32 - 20.0).powi(2)).sqrt()) * 0.1;
    assert!(d <= 0.3 + 1e-4, "path ends {d} m from the goal");
    // Consecutive cells are 8-neighbours.
    assert!(
        path.windows(2)
            .all(|w| w[0].0.abs_diff(w[1].0) <= 1 && w[0].1.abs_diff(w[1].1) <= 1)
    );
}

/// Always proposes the same goal and records rejections.
struct Stubborn {
    goal: (usize, usize),
    rejected: std::rc::Rc<std::cell::RefCell<Vec<(usize, usize)>>>,
}

impl l2m_policy::GoalPolicy for Stubborn {
    fn select(
        &mut self,
        _: &l2m_policy::MapView,
        _: SemanticClass,
        _: usize,
    ) -> Option<(usize, usize)> {
        Some(self.goal)
    }
    fn reject(&mut self, goal: (usize, usize)) {
        self.rejected.borrow_mut().push(goal);
    }
}

#[test]
fn unreachable_goals_are_rejected_and_fall_back_to_seeded_random_moves() {
    // The goal sits inside the closed wall block: never reachable.
    let world = OwnedMap::from_ascii(
        "
        ################
        #..............#
        #..........#####
        #..........#####
        #..........#####
        #..............#
        ################
        ",
    );
    let run = || {
        let rejected = std::rc::Rc::new(std::cell::RefCell::new(Vec::new()));
        let mut nav = Navigator::new(
            Box::new(Stubborn {
                goal: (3, 13),
                rejected: rejected.clone(),
            }),
            Box::new(GridPlanner::new(PlannerConfig {
                goal_radius_m: 0.1,
                ..PlannerConfig::default()
            })),
            None,
        );
        nav.reset(&l2m_core::Pose2::default(), 3);
        let actions: Vec<Action> = (0..12)
            .map(|s| nav.step(&world.view((3, 4), 0.0), TARGET, s))
            .collect();
        (actions, nav.stats(), rejected.borrow().len())
    };
    let (a1, stats, rejections) = run();
    assert_eq!(a1, run().0, "seeded fallbacks");
    assert_eq!(stats.random_fallbacks, 12);
    assert_eq!(
        stats.plan_errors, 24,
        "the goal and its immediate re-selection fail every step"
    );
    assert_eq!(rejections, 24);
    assert!(!a1.contains(&Action::Stop));
}
