//! Frontier, random-walk goals, the replanning cadence and the oracle modes.

mod common;

use common::{OwnedMap, TARGET};
use glam::Vec2;
use l2m_core::{Action, EgoGrid, Oracle, Pose2, StepOutcome};
use l2m_policy::oracle::start_frame_cell_to_world;
use l2m_policy::{
    Frontier, FrontierConfig, GoalPolicy, GoalScheduler, GtPath, LocalPolicy, OracleStop,
    PlanError, RandomWalk,
};

// An explored room (left) with unknown space beyond its open right side, and
// a sealed explored pocket (right, top) that borders unknown cells but
// cannot be reached.
const MAP: &str = "
######################
#.........#..........#
#.........#..........#
#.........#.....???..#
#.........#.....???..#
#.........#..........#
#.........#..........#
#.........#..........#
#.........############
#..............??????#
#..............??????#
#..............??????#
#..............??????#
#..............??????#
######################
";

#[test]
fn frontier_picks_the_nearest_reachable_frontier_and_drops_unreachable_ones() {
    let map = OwnedMap::from_ascii(MAP);
    let frontier = Frontier::new(FrontierConfig {
        min_distance_m: 0.0,
        target_first: false,
        ..FrontierConfig::default()
    });
    // Agent in the left room: the sealed pocket's frontiers (column 15..=19,
    // rows 2..=5) are nearer in a straight line than the open side's
    // (column 14, rows 9..=13), but only the latter are reachable.
    let view = map.view((4, 8), 0.0);
    let all = frontier.frontiers(&view);
    assert!(!all.is_empty());
    for f in &all {
        // Every frontier returned lies in the reachable region: column 14,
        // next to the unknown block starting at column 15.
        assert!(
            f.cell.1 == 14 && (9..=13).contains(&f.cell.0),
            "unreachable frontier kept: {f:?}"
        );
    }
    // Sorted nearest first.
    assert!(all.windows(2).all(|w| w[0].distance_m <= w[1].distance_m));
    let mut policy = frontier.clone();
    let goal = policy.select(&view, TARGET, 0).unwrap();
    assert_eq!(goal, all[0].cell);
    // By hand: the pocket frontier (4, 15) is 7 cells away in a straight
    // line, the open-side frontier (9, 14) is sqrt(61) = 7.8 cells away, so a
    // policy that ignored reachability would have chosen the pocket.
    assert_eq!(goal.1, 14);
    // The chosen frontier is the one whose goal disk is geodesically nearest:
    // its distance is at least the straight-line distance to the corridor.
    assert!(all[0].distance_m >= 0.6, "{:?}", all[0]);
}

#[test]
fn frontier_respects_the_minimum_distance_and_reports_none() {
    let map = OwnedMap::from_ascii(MAP);
    let mut policy = Frontier::new(FrontierConfig {
        min_distance_m: 100.0,
        target_first: false,
        ..FrontierConfig::default()
    });
    assert_eq!(policy.select(&map.view((4, 7), 0.0), TARGET, 0), None);
}

#[test]
fn frontier_heads_for_a_detected_target_first() {
    let mut art: Vec<String> = MAP
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(String::from)
        .collect();
    // A target object inside the left room.
    art[2].replace_range(3..4, "T");
    let map = OwnedMap::from_ascii(&art.join("\n"));
    let mut policy = Frontier::default();
    assert_eq!(
        policy.select(&map.view((6, 6), 0.0), TARGET, 0),
        Some((2, 3))
    );
    let mut no_target = Frontier::new(FrontierConfig {
        target_first: false,
        ..FrontierConfig::default()
    });
    assert_ne!(
        no_target.select(&map.view((6, 6), 0.0), TARGET, 0),
        Some((2, 3))
    );
}

#[test]
fn random_walk_goals_are_seeded_free_and_within_radius() {
    let map = OwnedMap::from_ascii(MAP);
    let view = map.view((4, 4), 0.0);
    let draw = |seed| {
        let mut p = RandomWalk::new(0.5, seed);
        (0..20)
            .map(|s| p.select(&view, TARGET, s).unwrap())
            .collect::<Vec<_>>()
    };
    let a = draw(3);
    assert_eq!(a, draw(3));
    assert_ne!(a, draw(4));
    for &(r, c) in &a {
        assert!(!map.walls[r * map.cols + c], "goal on a wall");
        let d = (((r as f32 - 4.0).powi(2) + (c as f32 - 4.0).powi(2)).sqrt()) * 0.1;
        assert!(d <= 0.5 + 0.08, "goal {d} m away");
    }
}

struct Fixed(Vec<(usize, usize)>, usize);
impl GoalPolicy for Fixed {
    fn select(
        &mut self,
        _: &l2m_policy::MapView,
        _: l2m_core::SemanticClass,
        _: usize,
    ) -> Option<(usize, usize)> {
        self.1 += 1;
        self.0.get(self.1 - 1).copied()
    }
}

#[test]
fn scheduler_replans_every_20_steps_or_near_the_goal() {
    let map = OwnedMap::from_ascii(MAP);
    let mut s = GoalScheduler::default();
    let mut p = Fixed(vec![(1, 1), (9, 9), (7, 7), (2, 2)], 0);
    let far = map.view((5, 5), 0.0);
    assert_eq!(s.update(&mut p, &far, TARGET, 0), Some((1, 1)));
    assert_eq!(s.update(&mut p, &far, TARGET, 19), Some((1, 1)));
    assert_eq!(
        s.update(&mut p, &far, TARGET, 20),
        Some((9, 9)),
        "20 steps later"
    );
    // Within 0.2 m (1 cell) of (9, 9): re-select at once.
    let near = map.view((9, 8), 0.0);
    assert_eq!(s.update(&mut p, &near, TARGET, 21), Some((7, 7)));
    // 3 cells (0.3 m) from the goal is not near: the goal stays.
    let three = map.view((4, 7), 0.0);
    assert_eq!(s.update(&mut p, &three, TARGET, 22), Some((7, 7)));
    s.invalidate();
    assert_eq!(s.update(&mut p, &three, TARGET, 23), Some((2, 2)));
    assert_eq!(s.selections(), 4);
}

/// An oracle on an open plane: the goal is a single view point.
struct PlaneOracle {
    goal: Vec2,
}
impl Oracle for PlaneOracle {
    fn distance_to_goal(&self, p: Vec2) -> Option<f32> {
        Some(p.distance(self.goal))
    }
    fn geodesic(&self, from: Vec2, to: Vec2) -> Option<f32> {
        Some(from.distance(to))
    }
    fn shortest_path_action(&self, pose: &Pose2, goal: Vec2) -> Option<Action> {
        let d = goal - pose.position();
        if d.length() < 0.2 {
            return Some(Action::Stop);
        }
        let delta = l2m_core::wrap_angle(d.y.atan2(d.x) - pose.yaw);
        Some(if delta > 0.09 {
            Action::TurnLeft
        } else if delta < -0.09 {
            Action::TurnRight
        } else {
            Action::MoveForward
        })
    }
    fn success_distance(&self) -> f32 {
        0.1
    }
}

#[test]
fn oracle_stop_uses_the_success_distance_inclusively() {
    let o = PlaneOracle { goal: Vec2::ZERO };
    assert!(OracleStop.should_stop(&o, Vec2::new(0.05, 0.0)));
    // Exactly at the success distance: stops (`<=`).
    assert!(OracleStop.should_stop(&o, Vec2::new(0.1, 0.0)));
    assert!(!OracleStop.should_stop(&o, Vec2::new(0.1001, 0.0)));
}

#[test]
fn gt_path_follows_the_oracle_toward_the_world_point_of_the_goal_cell() {
    // The map is the ego frame of the start pose (facing north, at the
    // origin) with the agent at cell (191, 191) of a 384 grid. A goal cell
    // 10 rows up and 10 columns left is 0.95 m north and 0.95 m west (cell centres).
    let start = Pose2::new(0.0, 0.0, std::f32::consts::FRAC_PI_2);
    let to_world = start_frame_cell_to_world(start, EgoGrid::new(384, 0.1));
    let w = to_world((181, 181));
    assert!(
        (w.x - (-0.95)).abs() < 1e-4 && (w.y - 0.95).abs() < 1e-4,
        "{w}"
    );
    let oracle = PlaneOracle { goal: Vec2::ZERO };
    let mut gt = GtPath::new(&oracle, to_world);
    gt.reset(&start);
    let occ = vec![0.0f32; 3 * 384 * 384];
    let explored = vec![false; 384 * 384];
    let view = l2m_policy::MapView {
        rows: 384,
        cols: 384,
        cell_size: 0.1,
        occupancy: &occ,
        semantic: None,
        uncertainty: None,
        explored: &explored,
        coverage: None,
        agent_cell: (191, 191),
        agent_yaw_in_map: 0.0,
    };
    // Goal up-left (north-west) while facing north: turn left.
    assert_eq!(gt.act(&view, (181, 181)), Ok(Action::TurnLeft));
    // Goal to the east: turn right.
    assert_eq!(gt.act(&view, (191, 211)), Ok(Action::TurnRight));
    // After moving next to the goal the oracle says STOP: reported as AtGoal.
    gt.notify(&StepOutcome {
        pose: Pose2::new(-0.9, 1.0, 0.0),
        collided: false,
        stopped: false,
    });
    assert!(matches!(
        gt.act(&view, (181, 181)),
        Err(PlanError::AtGoal { .. })
    ));
}

#[test]
fn rejected_frontiers_are_skipped_until_reset() {
    let map = OwnedMap::from_ascii(MAP);
    let view = map.view((4, 8), 0.0);
    let mut policy = Frontier::new(FrontierConfig {
        min_distance_m: 0.0,
        target_first: false,
        ..FrontierConfig::default()
    });
    let first = policy.select(&view, TARGET, 0).unwrap();
    // Rejecting a far cell changes nothing.
    policy.reject((1, 1));
    assert_eq!(policy.select(&view, TARGET, 1), Some(first));
    // Rejecting the choice drops every frontier within the goal radius
    // (0.3 m) of it: here the whole 5-cell frontier column (rows 9..=13).
    policy.reject(first);
    assert_eq!(first, (11, 14), "the middle of the column");
    assert_eq!(policy.select(&view, TARGET, 2), None);
    assert_eq!(policy.rejected().len(), 2);
    policy.reset(0);
    assert_eq!(policy.select(&view, TARGET, 2), Some(first));
}
