//! The grid planner on known and unknown maps, with a tiny simulator.

mod common;

use std::f32::consts::FRAC_PI_2;

use common::{OwnedMap, Sim};
use l2m_core::{Action, Pose2, StepOutcome};
use l2m_policy::planner::{distance_field, turn_or_forward};
use l2m_policy::{GridPlanner, LocalPolicy, PlanError, PlannerConfig};

/// Drives the planner from `start` to `goal`; returns the steps taken when
/// it reports the goal reached, or panics.
fn drive(
    world: &OwnedMap,
    known: &OwnedMap,
    start: (usize, usize),
    yaw: f32,
    goal: (usize, usize),
    budget: usize,
) -> (usize, usize) {
    let mut planner = GridPlanner::new(PlannerConfig::default());
    let mut sim = Sim::new(start, yaw);
    planner.reset(&sim.pose(world.cell));
    let mut collisions = 0;
    for step in 0..budget {
        match planner.act(&known.view(sim.cell(), sim.yaw), goal) {
            Ok(a) => {
                assert_ne!(a, Action::Stop, "the planner never stops");
                let out = sim.step(world, a);
                collisions += out.collided as usize;
                planner.notify(&out);
            }
            Err(PlanError::AtGoal { .. }) => return (step, collisions),
            Err(e) => panic!("step {step} at {:?}: {e}", sim.cell()),
        }
    }
    panic!(
        "goal {goal:?} not reached in {budget} steps, agent at {:?}",
        sim.cell()
    );
}

const ROOM: &str = "
##############################
#............................#
#............................#
#............................#
#............................#
#............................#
#............................#
#............................#
#............................#
#............................#
##############........########
#............................#
#............................#
#............................#
#............................#
#............................#
#............................#
#............................#
#............................#
##############################
";

#[test]
fn reaches_a_goal_in_a_known_map_through_a_door() {
    let world = OwnedMap::from_ascii(ROOM);
    // Start in the lower room facing up, goal in the upper room's far corner.
    let (steps, collisions) = drive(&world, &world, (15, 4), 0.0, (3, 25), 300);
    assert!(steps > 10, "took {steps} steps");
    assert_eq!(collisions, 0, "a known map needs no collision");
}

#[test]
fn reaches_a_goal_behind_an_unseen_wall_by_collision_marking() {
    let world = OwnedMap::from_ascii(ROOM);
    // The agent knows nothing: it bumps into the dividing wall, marks it and
    // finds the door.
    let known = world.forget();
    let (_, collisions) = drive(&world, &known, (15, 4), 0.0, (3, 4), 500);
    assert!(collisions > 0, "the unseen wall must have been hit");
}

#[test]
fn goal_enclosed_by_walls_is_unreachable() {
    let world = OwnedMap::from_ascii(
        "
        ####################
        #..................#
        #..........#######.#
        #..........#.....#.#
        #..........#.....#.#
        #..........#.....#.#
        #..........#######.#
        #..................#
        ####################
        ",
    );
    let mut planner = GridPlanner::new(PlannerConfig {
        goal_radius_m: 0.1,
        ..PlannerConfig::default()
    });
    planner.reset(&Pose2::default());
    let err = planner.act(&world.view((4, 4), 0.0), (4, 14)).unwrap_err();
    assert!(
        matches!(
            err,
            PlanError::GoalUnreachable {
                row: 4,
                col: 14,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn start_inside_an_obstacle_is_blocked() {
    let world = OwnedMap::from_ascii(
        "
        ###############
        #.............#
        #...#######...#
        #...#######...#
        #...#######...#
        #...#######...#
        #...#######...#
        #.............#
        ###############
        ",
    );
    let mut planner = GridPlanner::new(PlannerConfig::default());
    planner.reset(&Pose2::default());
    let err = planner.act(&world.view((4, 7), 0.0), (1, 1)).unwrap_err();
    assert_eq!(err, PlanError::StartBlocked { row: 4, col: 7 });
}

#[test]
fn goal_outside_the_map_is_unreachable_and_a_bad_view_is_named() {
    let world = OwnedMap::from_ascii("......\n......\n......\n");
    let mut planner = GridPlanner::new(PlannerConfig::default());
    planner.reset(&Pose2::default());
    assert!(matches!(
        planner.act(&world.view((1, 1), 0.0), (9, 9)),
        Err(PlanError::GoalUnreachable { .. })
    ));
    let mut v = world.view((1, 1), 0.0);
    v.occupancy = &world.occ[..10];
    let err = planner.act(&v, (1, 4)).unwrap_err();
    assert!(err.to_string().contains("`occupancy`"), "{err}");
}

fn open(n: usize) -> OwnedMap {
    let row = ".".repeat(n);
    OwnedMap::from_ascii(&vec![row; n].join("\n"))
}

#[test]
fn turning_rule_signs() {
    let world = open(41);
    let mut planner = GridPlanner::new(PlannerConfig::default());
    planner.reset(&Pose2::default());
    let agent = (20, 20);
    // Facing up (row 0): a goal to the left (smaller column) turns left.
    assert_eq!(
        planner.act(&world.view(agent, 0.0), (20, 5)),
        Ok(Action::TurnLeft)
    );
    assert_eq!(
        planner.act(&world.view(agent, 0.0), (20, 35)),
        Ok(Action::TurnRight)
    );
    assert_eq!(
        planner.act(&world.view(agent, 0.0), (5, 20)),
        Ok(Action::MoveForward)
    );
    // Facing left (+90 degrees): the goal up is now to the agent's right.
    assert_eq!(
        planner.act(&world.view(agent, FRAC_PI_2), (5, 20)),
        Ok(Action::TurnRight)
    );
    assert_eq!(
        planner.act(&world.view(agent, FRAC_PI_2), (20, 5)),
        Ok(Action::MoveForward)
    );
    // Behind and slightly left: turn left.
    assert_eq!(
        planner.act(&world.view(agent, 0.0), (35, 18)),
        Ok(Action::TurnLeft)
    );
}

#[test]
fn turn_threshold_is_half_a_turn() {
    let turn = 10f32.to_radians();
    assert_eq!(
        turn_or_forward(0.0, 4.9f32.to_radians(), turn),
        Action::MoveForward
    );
    assert_eq!(
        turn_or_forward(0.0, 5.1f32.to_radians(), turn),
        Action::TurnLeft
    );
    assert_eq!(
        turn_or_forward(0.0, -5.1f32.to_radians(), turn),
        Action::TurnRight
    );
    // Wrapping: heading 175 degrees, direction -175 degrees is 10 degrees to the left.
    assert_eq!(
        turn_or_forward(175f32.to_radians(), -175f32.to_radians(), turn),
        Action::TurnLeft
    );
}

#[test]
fn distance_field_is_exact_octile_without_corner_cutting() {
    let (rows, cols) = (5, 5);
    let trav = vec![true; rows * cols];
    let d = distance_field(&trav, rows, cols, &[0], None);
    // Octile distance: max + (sqrt2 - 1) * min.
    let expect = 4.0 + 2.0 * (std::f32::consts::SQRT_2 - 1.0);
    assert!(
        (d[2 * cols + 4] - expect).abs() < 1e-5,
        "{}",
        d[2 * cols + 4]
    );
    // A wall at (0,1) and (1,0) blocks the diagonal out of the corner.
    let mut trav = vec![true; rows * cols];
    trav[1] = false;
    trav[cols] = false;
    let d = distance_field(&trav, rows, cols, &[0], None);
    assert!(d[cols + 1].is_infinite());
}

#[test]
fn collision_marks_the_semexp_patch_ahead() {
    let world = open(41);
    let mut planner = GridPlanner::new(PlannerConfig::default());
    let start = Pose2::new(2.0, -2.0, 0.0);
    planner.reset(&start);
    // Facing up, goal straight ahead: forward.
    let a = planner.act(&world.view((20, 20), 0.0), (5, 20)).unwrap();
    assert_eq!(a, Action::MoveForward);
    planner.notify(&StepOutcome {
        pose: start,
        collided: true,
        stopped: false,
    });
    // First stuck step: width 3 at 5 cm spacing, 0.20 and 0.25 m ahead of the
    // cell centre (20.5, 20.5): rows floor(18.5) = 18 and floor(18.0) = 18,
    // cols floor(20.0), floor(20.5), floor(21.0) = 20, 20, 21.
    let marked: Vec<(usize, usize)> = planner
        .collision_map()
        .iter()
        .enumerate()
        .filter(|(_, m)| **m)
        .map(|(i, _)| (i / 41, i % 41))
        .collect();
    assert_eq!(marked, vec![(18, 20), (18, 21)]);
    // The marked cells are no longer traversable for the planner.
    planner.act(&world.view((20, 20), 0.0), (5, 20)).unwrap();
    let field = planner.last_distance_field();
    assert!(field[18 * 41 + 20].is_infinite() && field[18 * 41 + 21].is_infinite());
    assert!(field[18 * 41 + 19].is_finite());
}

#[test]
fn stuck_escape_is_a_seeded_turn_sequence() {
    let run = |seed: u64| {
        let world = open(41);
        let mut planner = GridPlanner::new(PlannerConfig {
            seed,
            stuck_after: 2,
            ..PlannerConfig::default()
        });
        let pose = Pose2::default();
        planner.reset(&pose);
        let mut actions = Vec::new();
        for _ in 0..40 {
            let a = planner.act(&world.view((20, 20), 0.0), (5, 20)).unwrap();
            actions.push(a);
            // Nothing ever moves: every forward collides.
            planner.notify(&StepOutcome {
                pose,
                collided: a == Action::MoveForward,
                stopped: false,
            });
        }
        (actions, planner.escapes())
    };
    let (a1, e1) = run(7);
    let (a2, _) = run(7);
    assert_eq!(a1, a2, "same seed, same escape");
    assert!(
        e1 >= 1,
        "an escape must start after repeated collisions: {a1:?}"
    );
    // The planner goes straight for the goal until the second collision, then
    // the escape is a run of 3 to 18 identical turns followed by one forward.
    assert_eq!(&a1[..2], &[Action::MoveForward; 2]);
    let turns = a1[2..].iter().take_while(|&&a| a == a1[2]).count();
    assert!(
        a1[2] != Action::MoveForward && (3..=18).contains(&turns),
        "{a1:?}"
    );
    assert_eq!(a1[2 + turns], Action::MoveForward);
    let (a3, _) = run(8);
    let (a4, _) = run(9);
    assert!(
        a3 != a1 || a4 != a1,
        "different seeds give different escapes"
    );
}

#[test]
fn stalling_without_collisions_also_escapes() {
    // The view never turns, so the planner would turn forever; after
    // `stall_after` actions without motion it escapes with a forward step.
    let world = open(41);
    let mut planner = GridPlanner::new(PlannerConfig {
        stall_after: 10,
        ..PlannerConfig::default()
    });
    let pose = Pose2::default();
    planner.reset(&pose);
    let mut actions = Vec::new();
    for _ in 0..40 {
        let a = planner.act(&world.view((20, 20), 0.0), (20, 5)).unwrap();
        actions.push(a);
        planner.notify(&StepOutcome {
            pose,
            collided: false,
            stopped: false,
        });
    }
    assert_eq!(&actions[..10], &[Action::TurnLeft; 10]);
    assert!(planner.escapes() >= 1);
    assert!(actions.contains(&Action::MoveForward), "{actions:?}");
}

#[test]
fn full_size_map_plans_around_a_long_wall() {
    // 384 x 384 cells, a wall across the map with one gap near the right
    // edge: the planner must head right first, although the goal is straight up.
    let n = 384;
    let mut art = vec![".".repeat(n); n];
    let mut wall: Vec<char> = "#".repeat(n).chars().collect();
    for c in 340..350 {
        wall[c] = '.';
    }
    art[150] = wall.into_iter().collect();
    let world = OwnedMap::from_ascii(&art.join("\n"));
    let mut planner = GridPlanner::new(PlannerConfig::default());
    planner.reset(&Pose2::default());
    let t = std::time::Instant::now();
    for _ in 0..10 {
        let a = planner
            .act(&world.view((191, 191), 0.0), (100, 191))
            .unwrap();
        assert_eq!(a, Action::TurnRight, "the gap is to the right");
    }
    let wp = planner.last_waypoint().unwrap();
    assert!(wp.1 > 191, "waypoint {wp:?} heads right");
    eprintln!("10 plans on 384x384: {:?}", t.elapsed());
}

#[test]
fn a_door_closed_by_the_full_dilation_opens_with_the_relaxed_one() {
    // A 4-cell door: the 2-cell dilation closes it, the 1-cell one leaves 2 cells.
    let world = OwnedMap::from_ascii(
        "
        ####################
        #..................#
        #..................#
        #..................#
        #..................#
        #..................#
        ########....########
        #..................#
        #..................#
        #..................#
        #..................#
        #..................#
        ####################
        ",
    );
    let strict = PlannerConfig {
        relax_dilation: false,
        ..PlannerConfig::default()
    };
    let mut planner = GridPlanner::new(strict);
    planner.reset(&Pose2::default());
    let err = planner.act(&world.view((9, 9), 0.0), (2, 9)).unwrap_err();
    assert!(matches!(err, PlanError::GoalUnreachable { .. }), "{err}");
    let mut planner = GridPlanner::new(PlannerConfig::default());
    planner.reset(&Pose2::default());
    assert_eq!(
        planner.act(&world.view((9, 9), 0.0), (2, 9)),
        Ok(Action::MoveForward)
    );
}

#[test]
fn a_start_boxed_in_only_by_the_full_dilation_is_freed_by_the_relaxed_one() {
    // A 3-cell-wide alcove: the 2-cell dilation closes it completely, so the
    // agent at its end is boxed in; with dilation 1 its centre line is free.
    let world = OwnedMap::from_ascii(
        "
        #############
        #...#########
        #...#########
        #...#########
        #...#########
        #...#########
        #...#########
        #...........#
        #...........#
        #...........#
        #...........#
        #...........#
        #...........#
        #############
        ",
    );
    let strict = PlannerConfig {
        relax_dilation: false,
        ..PlannerConfig::default()
    };
    let mut planner = GridPlanner::new(strict);
    planner.reset(&Pose2::default());
    let view = world.view((2, 2), std::f32::consts::PI);
    assert_eq!(
        planner.act(&view, (10, 8)),
        Err(PlanError::StartBlocked { row: 2, col: 2 })
    );
    let mut planner = GridPlanner::new(PlannerConfig::default());
    planner.reset(&Pose2::default());
    // Facing down the alcove (heading pi): straight ahead.
    assert_eq!(planner.act(&view, (10, 8)), Ok(Action::MoveForward));
}

/// The binary-heap Dijkstra the planner used first (settling cells in the
/// order of distance, then index): the reference for `distance_field`.
fn reference_field(
    trav: &[bool],
    rows: usize,
    cols: usize,
    sources: &[usize],
    stop_after: Option<(usize, f32)>,
) -> Vec<f32> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let mut dist = vec![f32::INFINITY; rows * cols];
    let mut heap = BinaryHeap::new();
    for &s in sources {
        if s < trav.len() && trav[s] && dist[s] > 0.0 {
            dist[s] = 0.0;
            heap.push(Reverse((0f32.to_bits(), s)));
        }
    }
    let mut limit = f32::INFINITY;
    let ok = |r: i64, c: i64| {
        r >= 0
            && c >= 0
            && (r as usize) < rows
            && (c as usize) < cols
            && trav[r as usize * cols + c as usize]
    };
    while let Some(Reverse((bits, i))) = heap.pop() {
        let d = f32::from_bits(bits);
        if d > dist[i] {
            continue;
        }
        if d > limit {
            break;
        }
        if let Some((t, m)) = stop_after
            && i == t
        {
            limit = d + m;
        }
        let (r, c) = ((i / cols) as i64, (i % cols) as i64);
        for (dr, dc) in [
            (-1i64, 0i64),
            (1, 0),
            (0, -1),
            (0, 1),
            (-1, -1),
            (-1, 1),
            (1, -1),
            (1, 1),
        ] {
            if !ok(r + dr, c + dc) {
                continue;
            }
            let step = if dr != 0 && dc != 0 {
                if !ok(r + dr, c) || !ok(r, c + dc) {
                    continue;
                }
                std::f32::consts::SQRT_2
            } else {
                1.0
            };
            let j = (r + dr) as usize * cols + (c + dc) as usize;
            let nd = d + step;
            if nd < dist[j] {
                dist[j] = nd;
                heap.push(Reverse((nd.to_bits(), j)));
            }
        }
    }
    dist
}

/// `distance_field` settles cells in the reference's order, so its field is
/// the reference's bit for bit: random obstacle maps, one or several
/// sources, with and without the early stop.
#[test]
fn distance_field_is_the_binary_heap_dijkstra_bit_for_bit() {
    let mut rng = l2m_core::Rng::new(11);
    for case in 0..40 {
        let (rows, cols) = (20 + rng.below(60), 20 + rng.below(60));
        let density = 0.1 + 0.3 * rng.f32();
        let trav: Vec<bool> = (0..rows * cols).map(|_| rng.f32() > density).collect();
        let sources: Vec<usize> = (0..1 + rng.below(4))
            .map(|_| rng.below(rows * cols))
            .collect();
        let stop = (case % 2 == 0).then(|| (rng.below(rows * cols), 1.0 + 5.0 * rng.f32()));
        let want = reference_field(&trav, rows, cols, &sources, stop);
        let got = distance_field(&trav, rows, cols, &sources, stop);
        assert!(
            got.iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "case {case}: {rows} x {cols}, sources {sources:?}, stop {stop:?}"
        );
    }
}
