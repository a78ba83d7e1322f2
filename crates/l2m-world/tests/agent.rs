//! Agent collision checks on generated houses, against an independent
//! polygon-distance computation.

use glam::Vec2;
use l2m_core::{Action, Environment, Pose2, Rng};
use l2m_world::agent::{AgentConfig, CollisionWorld, FLOOR_EPSILON};
use l2m_world::env::SimEnv;
use l2m_world::house::{HouseConfig, generate_house};
use l2m_world::scene::Scene;

/// Distance from `p` to segment `a`-`b`.
fn seg_dist(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    (a + ab * t - p).length()
}

/// Distance from `p` to a convex CCW polygon (0 inside).
fn poly_dist(p: Vec2, c: &[Vec2; 4]) -> f32 {
    let inside = (0..4).all(|i| (c[(i + 1) % 4] - c[i]).perp_dot(p - c[i]) >= 0.0);
    if inside {
        return 0.0;
    }
    (0..4)
        .map(|i| seg_dist(p, c[i], c[(i + 1) % 4]))
        .fold(f32::INFINITY, f32::min)
}

/// Independent reference for `CollisionWorld::fits`.
fn fits_reference(scene: &Scene, cfg: &AgentConfig, p: Vec2) -> Option<bool> {
    let on_floor = scene.rooms.iter().any(|r| r.contains(p))
        || scene.doors.iter().any(|d| {
            let (s, c) = d.yaw.sin_cos();
            let q = p - Vec2::from(d.center);
            let along = q.dot(Vec2::new(c, s)).abs();
            let across = q.dot(Vec2::new(-s, c)).abs();
            // The documented 1 mm of slack across the wall.
            along <= 0.5 * d.width && across <= 0.5 * d.depth + 1e-3
        });
    let mut margin = f32::INFINITY;
    for s in &scene.solids {
        let (z0, z1) = s.z_range();
        if z1 <= FLOOR_EPSILON || z0 >= cfg.height {
            continue;
        }
        margin = margin.min(poly_dist(p, &s.footprint()) - cfg.radius);
    }
    // Skip points within a millimetre of a decision boundary.
    if margin.abs() < 1e-3 {
        return None;
    }
    Some(on_floor && margin > 0.0)
}

#[test]
fn fits_matches_polygon_distance_on_a_generated_house() {
    let scene = generate_house("agent_fits", 4242, &HouseConfig::default());
    let cfg = AgentConfig::default();
    let w = CollisionWorld::new(&scene, &cfg);
    let (lo, hi) = scene.bounds();
    let mut rng = Rng::new(1);
    let (mut checked, mut fit) = (0, 0);
    for _ in 0..4000 {
        let p = Vec2::new(rng.range_f32(lo.x, hi.x), rng.range_f32(lo.y, hi.y));
        let Some(expect) = fits_reference(&scene, &cfg, p) else {
            continue;
        };
        assert_eq!(w.fits(p), expect, "fits({p:?})");
        checked += 1;
        fit += usize::from(expect);
    }
    assert!(checked > 3000 && fit > 300, "checked {checked}, fit {fit}");
}

#[test]
fn random_walks_never_leave_free_space() {
    let cfg = AgentConfig::default();
    for seed in [11u64, 12] {
        let scene = generate_house("agent_walk", seed, &HouseConfig::default());
        let w = CollisionWorld::new(&scene, &cfg);
        let mut rng = Rng::new(seed);
        // A start that fits.
        let start = loop {
            let r = rng.choose(&scene.rooms).unwrap();
            let p = Vec2::new(
                rng.range_f32(r.min[0], r.max[0]),
                rng.range_f32(r.min[1], r.max[1]),
            );
            if w.fits(p) {
                break Pose2::new(p.x, p.y, rng.range_f32(-3.0, 3.0));
            }
        };
        let mut env = SimEnv::new(scene.clone(), cfg.camera().with_size(8, 8), cfg);
        env.reset(start).unwrap();
        let mut pose = start;
        let mut collisions = 0;
        for _ in 0..1500 {
            // Mostly forward, so walls are reached.
            let a = if rng.chance(0.7) {
                Action::MoveForward
            } else if rng.chance(0.5) {
                Action::TurnLeft
            } else {
                Action::TurnRight
            };
            let (next, hit) = w.step(pose, a);
            if hit {
                collisions += 1;
                assert_eq!(next, pose);
            } else if a == Action::MoveForward {
                assert!(((next.position() - pose.position()).length() - 0.25).abs() < 1e-4);
            }
            // The independent reference agrees the agent stands clear.
            assert_ne!(
                fits_reference(&scene, &cfg, next.position()),
                Some(false),
                "walked into a solid at {next:?}"
            );
            // The environment reproduces the same trajectory.
            let out = env.step(a).unwrap();
            assert_eq!((out.pose, out.collided), (next, hit));
            pose = next;
        }
        assert!(collisions > 10, "seed {seed}: only {collisions} collisions");
        assert_eq!(env.collisions(), collisions);
    }
}
