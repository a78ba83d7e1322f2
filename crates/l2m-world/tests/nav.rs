//! Navigable grid, geodesic distances, path following and the scene oracle,
//! against analytic shortest paths in hand-built scenes.

use glam::Vec2;
use l2m_core::{Action, Oracle, Pose2, SemanticClass};
use l2m_world::agent::{AgentConfig, CollisionWorld};
use l2m_world::nav::{NAV_CELL, NavGrid, SceneOracle, path_length};
use l2m_world::{Instance, Room, RoomKind, Scene, Solid};

fn room(id: u32, min: [f32; 2], max: [f32; 2]) -> Room {
    Room {
        id,
        kind: RoomKind::Hallway,
        min,
        max,
        ambient: None,
        floor_material: None,
        parts: Vec::new(),
    }
}

/// An axis-aligned wall box from `min` to `max` (floor plan), 2.5 m high.
fn wall(instance: u32, min: [f32; 2], max: [f32; 2]) -> Solid {
    Solid {
        center: [0.5 * (min[0] + max[0]), 0.5 * (min[1] + max[1]), 1.25],
        half_extents: [0.5 * (max[0] - min[0]), 0.5 * (max[1] - min[1]), 1.25],
        yaw: 0.0,
        class: SemanticClass::Structure,
        instance,
        material: None,
    }
}

fn scene(rooms: Vec<Room>, solids: Vec<Solid>) -> Scene {
    let instances = solids
        .iter()
        .map(|s| Instance {
            id: s.instance,
            class: s.class,
            room: None,
        })
        .collect();
    Scene {
        format_version: l2m_world::scene::SCENE_FORMAT_VERSION,
        name: "test".into(),
        seed: 0,
        ceiling_height: 2.5,
        rooms,
        doors: Vec::new(),
        instances,
        solids,
        lighting: None,
        materials: Vec::new(),
    }
}

/// Relative error bound of the 32-neighbour stencil plus two cells of
/// discretisation, as stated in docs/geodesic.md.
fn assert_geodesic(got: f32, expected: f32, what: &str) {
    println!(
        "{what}: geodesic {got:.4} m, analytic {expected:.4} m, error {:+.2} %",
        100.0 * (got - expected) / expected
    );
    let tol = 0.013 * expected + 2.0 * NAV_CELL;
    assert!(
        got >= expected - 2.0 * NAV_CELL && got <= expected + tol,
        "{what}: geodesic {got:.4} m, analytic {expected:.4} m (tolerance +{tol:.3})"
    );
}

/// L-shaped corridor made of two overlapping rooms, no walls: the agent's
/// centre may go anywhere on the floor, so the configuration space has a
/// sharp inner corner at (5, 1).
fn l_floor() -> Scene {
    scene(
        vec![
            room(0, [0.0, 0.0], [6.0, 1.0]),
            room(1, [5.0, 0.0], [6.0, 6.0]),
        ],
        vec![],
    )
}

#[test]
fn l_corridor_sharp_corner_matches_analytic() {
    let nav = NavGrid::build(&l_floor(), &AgentConfig::default(), NAV_CELL);
    let a = Vec2::new(0.5, 0.5);
    let b = Vec2::new(5.5, 5.5);
    let k = Vec2::new(5.0, 1.0);
    let expected = a.distance(k) + k.distance(b);
    let g = nav.geodesic(a, b).expect("reachable");
    assert_geodesic(g, expected, "L corridor");
    let raw = nav.distance_field(&[b]).distance_to(&nav, a).unwrap();
    assert_geodesic(raw, expected, "L corridor, raw field");
    // Symmetric within the grid error.
    let back = nav.geodesic(b, a).unwrap();
    assert!((back - g).abs() < 0.05, "{back} vs {g}");
    // The extracted path has the field's length (within a cell) and ends at b.
    let path = nav.shortest_path(a, b).unwrap();
    assert_eq!(*path.last().unwrap(), b);
    assert!(
        (path_length(&path) - g).abs() < 0.1,
        "path {}",
        path_length(&path)
    );
}

/// L-shaped corridor with walls: a 0.2 m wall along y = 1 (x < 5) and along
/// x = 5 (y > 1) meeting at the inner corner K = (5, 1); the inflated corner
/// is an arc of radius r = 0.18 around K, so the shortest path is two
/// tangents plus an arc.
#[test]
fn l_corridor_with_walls_wraps_the_inflated_corner() {
    let s = scene(
        vec![
            room(0, [0.0, 0.0], [6.0, 1.0]),
            room(1, [5.0, 0.0], [6.0, 6.0]),
        ],
        vec![
            wall(1, [0.0, 1.0], [5.0, 1.2]),
            wall(2, [4.8, 1.0], [5.0, 6.0]),
            wall(3, [-0.2, -0.2], [6.2, 0.0]),
            wall(4, [6.0, -0.2], [6.2, 6.2]),
        ],
    );
    let cfg = AgentConfig::default();
    let nav = NavGrid::build(&s, &cfg, NAV_CELL);
    let a = Vec2::new(0.5, 0.5);
    let b = Vec2::new(5.5, 5.5);
    let k = Vec2::new(5.0, 1.0);
    let r = cfg.radius;
    let (da, db) = (a.distance(k), b.distance(k));
    // Angle from K->a to K->b through the free side (the side without wall).
    let ang = |v: Vec2| v.y.atan2(v.x);
    let mut span = ang(b - k) - ang(a - k);
    while span < 0.0 {
        span += std::f32::consts::TAU;
    }
    let arc = span - (r / da).acos() - (r / db).acos();
    assert!(arc > 0.0);
    let expected = (da * da - r * r).sqrt() + (db * db - r * r).sqrt() + r * arc;
    let g = nav.geodesic(a, b).expect("reachable");
    assert_geodesic(g, expected, "L corridor with walls");
    let raw = nav.distance_field(&[b]).distance_to(&nav, a).unwrap();
    assert_geodesic(raw, expected, "L corridor with walls, raw field");
    // The same corridor without the disc's clearance would be shorter.
    let sharp = da + db;
    assert!(g > sharp, "{g} should exceed the zero-radius path {sharp}");
    // Every cell of the path is navigable for the agent.
    let world = CollisionWorld::new(&s, &cfg);
    for p in nav.shortest_path(a, b).unwrap() {
        assert!(world.fits(p), "path point {p} does not fit");
    }
}

/// U-shaped corridor: down the left leg, across the top, down the right
/// leg; the path bends around (1, 4) and (3, 4).
#[test]
fn u_corridor_matches_analytic() {
    let s = scene(
        vec![
            room(0, [0.0, 0.0], [1.0, 5.0]),
            room(1, [0.0, 4.0], [4.0, 5.0]),
            room(2, [3.0, 0.0], [4.0, 5.0]),
        ],
        vec![],
    );
    let nav = NavGrid::build(&s, &AgentConfig::default(), NAV_CELL);
    let a = Vec2::new(0.5, 0.5);
    let b = Vec2::new(3.5, 0.5);
    let (k1, k2) = (Vec2::new(1.0, 4.0), Vec2::new(3.0, 4.0));
    let expected = a.distance(k1) + k1.distance(k2) + k2.distance(b);
    let g = nav.geodesic(a, b).expect("reachable");
    assert_geodesic(g, expected, "U corridor");
    let raw = nav.distance_field(&[b]).distance_to(&nav, a).unwrap();
    assert_geodesic(raw, expected, "U corridor, raw field");
    // The Euclidean distance is 3 m: the geodesic is three times longer.
    assert!(g > 2.9 * a.distance(b));
}

#[test]
fn open_room_straight_lines_at_many_angles() {
    let s = scene(vec![room(0, [0.0, 0.0], [10.0, 10.0])], vec![]);
    let nav = NavGrid::build(&s, &AgentConfig::default(), NAV_CELL);
    let centre = Vec2::new(5.025, 5.025);
    let field = nav.distance_field(&[centre]);
    let mut worst: f32 = 0.0;
    for k in 0..=36 {
        let t = (k as f32 * 2.5).to_radians();
        let p = centre + Vec2::new(t.cos(), t.sin()) * 4.0;
        let d = field.distance_to(&nav, p).unwrap();
        let e = centre.distance(p);
        // Never below the straight line (minus cell-centre rounding).
        assert!(d >= e - 0.5 * NAV_CELL, "angle {k}: {d} < {e}");
        worst = worst.max((d - e) / e);
    }
    assert!(worst < 0.014, "worst relative error {worst}");
    // Along the axis and the diagonal the stencil is exact.
    let axis = field
        .distance_to(&nav, centre + Vec2::new(3.0, 0.0))
        .unwrap();
    assert!((axis - 3.0).abs() < 1e-3, "{axis}");
    let diag = field
        .distance_to(&nav, centre + Vec2::new(2.0, 2.0))
        .unwrap();
    assert!((diag - 8f32.sqrt()).abs() < 1e-3, "{diag}");
}

#[test]
fn unreachable_goal_gives_none_and_separate_components() {
    // Two rooms with a wall between them and no door.
    let s = scene(
        vec![
            room(0, [0.0, 0.0], [3.0, 3.0]),
            room(1, [3.2, 0.0], [6.0, 3.0]),
        ],
        vec![wall(1, [3.0, -0.2], [3.2, 3.2])],
    );
    let nav = NavGrid::build(&s, &AgentConfig::default(), NAV_CELL);
    let a = Vec2::new(1.0, 1.0);
    let b = Vec2::new(5.0, 1.0);
    assert!(nav.geodesic(a, b).is_none());
    assert!(nav.shortest_path(a, b).is_none());
    assert_ne!(nav.component_at(a), nav.component_at(b));
    assert_eq!(nav.component_sizes().len(), 2);
    // A point far outside the house cannot be snapped.
    assert!(nav.geodesic(a, Vec2::new(20.0, 20.0)).is_none());
    // Within one room everything is fine.
    assert!((nav.geodesic(a, Vec2::new(2.0, 1.0)).unwrap() - 1.0).abs() < 0.01);
}

#[test]
fn navigable_cells_are_exactly_where_the_agent_fits() {
    let s = scene(
        vec![room(0, [0.0, 0.0], [4.0, 4.0])],
        vec![Solid {
            center: [2.0, 2.0, 0.4],
            half_extents: [0.5, 0.3, 0.4],
            yaw: 0.3,
            class: SemanticClass::Table,
            instance: 7,
            material: None,
        }],
    );
    let cfg = AgentConfig::default();
    let nav = NavGrid::build(&s, &cfg, NAV_CELL);
    let world = CollisionWorld::new(&s, &cfg);
    let spec = *nav.spec();
    let mut n = 0;
    for r in 0..spec.rows {
        for c in 0..spec.cols {
            let p = spec.cell_center(r as i64, c as i64);
            assert_eq!(nav.is_navigable_cell(r as i64, c as i64), world.fits(p));
            n += world.fits(p) as usize;
        }
    }
    assert_eq!(n, nav.num_navigable());
    // Snapping a point inside the table lands on a navigable cell near it.
    let snapped = nav.snap(Vec2::new(2.0, 2.0), 1.0).expect("snap");
    let q = nav.cell_center(snapped);
    assert!(world.fits(q));
    assert!(q.distance(Vec2::new(2.0, 2.0)) < 0.3 + cfg.radius + NAV_CELL);
}

/// Follows `next_action` with the real agent motion and checks that it
/// reaches the goal of the L corridor and stops.
#[test]
fn follower_reaches_goal_around_the_corner() {
    let s = l_floor();
    let cfg = AgentConfig::default();
    let nav = NavGrid::build(&s, &cfg, NAV_CELL);
    let world = CollisionWorld::new(&s, &cfg);
    let goal = Vec2::new(5.5, 5.5);
    let oracle = SceneOracle::new(nav, vec![goal], &cfg);
    let mut pose = Pose2::new(0.5, 0.5, 2.0);
    let mut stopped = false;
    for _ in 0..200 {
        let a = oracle.shortest_path_action(&pose, goal).expect("reachable");
        if a == Action::Stop {
            stopped = true;
            break;
        }
        let (next, collided) = world.step(pose, a);
        assert!(!collided, "collision at {pose:?}");
        pose = next;
    }
    assert!(stopped, "never stopped, ended at {pose:?}");
    assert!(pose.position().distance(goal) <= 0.5 * cfg.forward_step + 0.05);
}

#[test]
fn oracle_distance_is_geodesic_to_nearest_view_point() {
    let s = l_floor();
    let cfg = AgentConfig::default();
    let nav = NavGrid::build(&s, &cfg, NAV_CELL);
    let goals = vec![Vec2::new(5.5, 5.5), Vec2::new(3.0, 0.5)];
    let oracle = SceneOracle::new(nav.clone(), goals.clone(), &cfg);
    assert_eq!(oracle.success_distance(), 0.1);
    for p in [
        Vec2::new(0.5, 0.5),
        Vec2::new(5.5, 3.0),
        Vec2::new(5.2, 0.3),
    ] {
        let expected = goals
            .iter()
            .map(|&g| nav.geodesic(p, g).unwrap())
            .fold(f32::INFINITY, f32::min);
        let got = oracle.distance_to_goal(p).unwrap();
        assert!((got - expected).abs() < 0.02, "at {p}: {got} vs {expected}");
    }
    // At a view point the distance is (nearly) zero.
    assert!(oracle.distance_to_goal(goals[1]).unwrap() < 1e-3);
    assert!(oracle.geodesic(goals[0], goals[1]).is_some());
}

/// The measurements quoted in docs/geodesic.md (run with `--nocapture` to
/// print them): raw field and refined geodesic against the exact straight
/// line in an open room, over every whole degree in [0, 45] and three radii.
#[test]
fn open_room_error_table() {
    let s = scene(vec![room(0, [0.0, 0.0], [12.0, 12.0])], vec![]);
    let nav = NavGrid::build(&s, &AgentConfig::default(), NAV_CELL);
    for (label, centre) in [
        ("source at a cell centre", Vec2::new(6.025, 6.025)),
        ("source at a cell corner", Vec2::new(6.0, 6.0)),
    ] {
        let field = nav.distance_field(&[centre]);
        for radius in [1.0f32, 2.5, 5.0] {
            let (mut raw_max, mut raw_sum, mut ref_max, mut ref_sum) = (0f32, 0f32, 0f32, 0f32);
            let n = 46;
            for deg in 0..n {
                let t = (deg as f32).to_radians();
                let p = centre + Vec2::new(t.cos(), t.sin()) * radius;
                let raw = field.distance_to(&nav, p).unwrap();
                let refined = field.geodesic_from(&nav, p).unwrap();
                let e_raw = (raw - radius) / radius;
                let e_ref = (refined - radius) / radius;
                raw_max = raw_max.max(e_raw.abs());
                ref_max = ref_max.max(e_ref.abs());
                raw_sum += e_raw;
                ref_sum += e_ref;
                assert!(
                    e_ref.abs() < 0.005,
                    "{label} r={radius} deg={deg}: refined {refined}"
                );
                assert!(
                    e_raw < 0.014 + 0.05 / radius,
                    "{label} r={radius} deg={deg}: raw {raw}"
                );
            }
            println!(
                "{label}, r = {radius} m: raw field max {:.2} % mean {:.2} %; refined max {:.3} % mean {:.3} %",
                100.0 * raw_max,
                100.0 * raw_sum / n as f32,
                100.0 * ref_max,
                100.0 * ref_sum / n as f32
            );
        }
    }
}
