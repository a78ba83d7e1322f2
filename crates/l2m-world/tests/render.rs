//! Renderer checks against analytic geometry in hand-built scenes.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::f32::consts::FRAC_PI_2;

use glam::Vec3;
use l2m_core::{CameraIntrinsics, Observation, Pose2, SemanticClass};
use l2m_world::RoomKind;
use l2m_world::render::{RenderOptions, Renderer};
use l2m_world::scene::{Scene, SceneBuilder};

const FREE: u8 = 17;

fn cam(w: usize, h: usize, hfov_deg: f32) -> CameraIntrinsics {
    CameraIntrinsics {
        width: w,
        height: h,
        hfov: hfov_deg.to_radians(),
        camera_height: 1.25,
        max_depth: 10.0,
    }
}

/// A 10 x 6 m room with ceiling 2.5 m and a full-height wall whose west face
/// is the plane x = 5.
fn wall_scene() -> Scene {
    SceneBuilder::new("wall")
        .ceiling_height(2.5)
        .room(RoomKind::LivingRoom, [0.0, 0.0], [10.0, 6.0])
        .wall_box([5.0, 0.0], [5.2, 6.0])
        .build()
}

fn render(scene: &Scene, pose: Pose2, c: &CameraIntrinsics) -> Observation {
    Renderer::new(scene).render(&pose, c, &RenderOptions::default())
}

fn depth(o: &Observation, u: usize, v: usize) -> f32 {
    o.depth.pixel(u, v)[0]
}

fn label(o: &Observation, u: usize, v: usize) -> u8 {
    o.semantic.as_ref().unwrap().pixel(u, v)[0]
}

/// Independent analytic normalised coordinates (reference section 3.1).
fn yn(v: usize, h: usize) -> f32 {
    1.0 - 2.0 * v as f32 / (h - 1) as f32
}
fn xn(u: usize, w: usize) -> f32 {
    -1.0 + 2.0 * u as f32 / (w - 1) as f32
}

#[test]
fn depth_facing_a_wall_is_planar() {
    let s = wall_scene();
    let c = cam(65, 65, 90.0);
    let o = render(&s, Pose2::new(2.0, 3.0, 0.0), &c);
    // Centre pixel: straight at the wall, 3 m away.
    assert!((depth(&o, 32, 32) - 3.0).abs() < 1e-5);
    assert_eq!(label(&o, 32, 32), SemanticClass::Structure.index() as u8);
    // Off-centre pixels that still hit the wall read the same planar depth
    // (their Euclidean range is longer).
    for &(u, v) in &[(50usize, 30usize), (5, 25), (60, 40), (2, 32)] {
        let z = 1.25 + yn(v, 65) * 3.0;
        let y = 3.0 - xn(u, 65) * 3.0;
        assert!((0.0..=2.5).contains(&z) && (0.0..=6.0).contains(&y));
        assert!(
            (depth(&o, u, v) - 3.0).abs() < 1e-4,
            "pixel ({u},{v}) depth {}",
            depth(&o, u, v)
        );
    }
    // Floor below the horizon: rows whose floor hit is nearer than the wall
    // read camera_height / (-yn * tan_y).
    for v in 46..65 {
        let expect = 1.25 / (-yn(v, 65) * 1.0);
        assert!(expect < 3.0);
        for u in [0usize, 20, 32, 64] {
            assert!(
                (depth(&o, u, v) - expect).abs() < 1e-4,
                "floor ({u},{v}): {} vs {expect}",
                depth(&o, u, v)
            );
            assert_eq!(label(&o, u, v), FREE);
        }
    }
    // Ceiling above: (2.5 - 1.25) / (yn * tan_y).
    for v in 0..18 {
        let expect = 1.25 / yn(v, 65);
        assert!((depth(&o, 32, v) - expect).abs() < 1e-4);
        assert_eq!(label(&o, 32, v), FREE);
    }
}

#[test]
fn labels_chair_ahead_floor_below_ceiling_above() {
    // A chair-class box 1.25 m ahead (front face x = 3.25), 1 m tall.
    let s = SceneBuilder::new("chair")
        .ceiling_height(2.5)
        .room(RoomKind::Office, [0.0, 0.0], [8.0, 6.0])
        .solid(
            SemanticClass::Chair,
            [3.5, 3.0, 0.5],
            [0.25, 0.25, 0.5],
            0.0,
        )
        .wall_box([7.0, 0.0], [7.2, 6.0])
        .build();
    let c = cam(65, 65, 90.0);
    let o = render(&s, Pose2::new(2.0, 3.0, 0.0), &c);
    // Row 51: yn = -0.59375, the ray is at z = 1.25 - 0.742 = 0.508 at the
    // chair's front face.
    assert_eq!(label(&o, 32, 51), SemanticClass::Chair.index() as u8);
    assert!((depth(&o, 32, 51) - 1.25).abs() < 1e-5);
    // Row 44: yn = -0.375, z = 0.78 at the front face (d = 1.25).
    assert_eq!(label(&o, 32, 44), SemanticClass::Chair.index() as u8);
    // Row 36: yn = -0.125, z = 1.09 at the front face and 1.03 at the back
    // (d = 1.75): over the chair, then the wall at d = 5.
    assert_eq!(label(&o, 32, 36), SemanticClass::Structure.index() as u8);
    assert!((depth(&o, 32, 36) - 5.0).abs() < 1e-4);
    // Row 38: yn = -0.1875: z = 1.0156 at d = 1.25 (above), 0.92 at d = 1.75
    // (below): enters through the top at d = 0.25 / 0.1875 = 1.3333.
    assert_eq!(label(&o, 32, 38), SemanticClass::Chair.index() as u8);
    assert!((depth(&o, 32, 38) - 0.25 / 0.1875).abs() < 1e-4);
    // Bottom-left corner: floor at d = 1.25, 1.25 m left of the chair.
    assert_eq!(label(&o, 0, 64), FREE);
    assert!((depth(&o, 0, 64) - 1.25).abs() < 1e-4);
    // Ceiling above; columns beside the chair see floor at row 51.
    assert_eq!(label(&o, 32, 0), FREE);
    assert_eq!(label(&o, 0, 51), FREE);
}

#[test]
fn depth_sees_under_a_table() {
    // Table top 0.70..0.75 m over x in [3, 4], y in [2.4, 3.6]; legs at the
    // corners.
    let mut boxes = vec![([3.5, 3.0, 0.725], [0.5, 0.6, 0.025], 0.0)];
    for (x, y) in [(3.03, 2.43), (3.97, 2.43), (3.03, 3.57), (3.97, 3.57)] {
        boxes.push(([x, y, 0.35], [0.03, 0.03, 0.35], 0.0));
    }
    let s = SceneBuilder::new("table")
        .ceiling_height(2.5)
        .room(RoomKind::DiningRoom, [0.0, 0.0], [8.0, 6.0])
        .object(SemanticClass::Table, &boxes)
        .wall_box([7.0, 0.0], [7.2, 6.0])
        .build();
    let c = cam(129, 129, 90.0);
    let o = render(&s, Pose2::new(2.0, 3.0, 0.0), &c);
    let t = SemanticClass::Table.index() as u8;
    // A ray to the floor under the table: yn = -5/6 hits the floor at d = 1.5
    // (x = 3.5), at z = 0.42 under the top's front edge (x = 3).
    let v = ((1.0 + 5.0 / 6.0) * 64.0_f32).round() as usize;
    let expect = 1.25 / -yn(v, 129);
    assert!(expect > 1.0 && expect < 2.0);
    assert_eq!(label(&o, 64, v), FREE);
    assert!((depth(&o, 64, v) - expect).abs() < 1e-4);
    // The front face of the top (z in [0.70, 0.75] at d = 1): yn = -0.525.
    let v = 98; // yn = 1 - 196/128 = -0.53125, z = 0.719 at d = 1
    assert_eq!(label(&o, 64, v), t);
    assert!((depth(&o, 64, v) - 1.0).abs() < 1e-4);
    // From above, the top surface: yn = -0.3125 (row 84) crosses z = 0.75 at
    // d = 0.5 / 0.3125 = 1.6.
    assert_eq!(label(&o, 64, 84), t);
    assert!((depth(&o, 64, 84) - 1.6).abs() < 1e-4);
}

#[test]
fn yaw_convention_right_is_image_right() {
    // Facing north (yaw pi/2), the agent's right is east: a tall box to the
    // north-east appears in the right half of the image.
    let s = SceneBuilder::new("ne")
        .ceiling_height(2.5)
        .room(RoomKind::Bedroom, [0.0, 0.0], [10.0, 10.0])
        .solid(SemanticClass::Bed, [6.0, 7.0, 1.0], [0.3, 0.3, 1.0], 0.0)
        .build();
    let c = cam(64, 64, 90.0);
    let o = render(&s, Pose2::new(5.0, 3.0, FRAC_PI_2), &c);
    let sem = o.semantic.as_ref().unwrap();
    let bed = SemanticClass::Bed.index() as u8;
    let cols: Vec<usize> = (0..64)
        .filter(|&u| (0..64).any(|v| sem.pixel(u, v)[0] == bed))
        .collect();
    assert!(!cols.is_empty());
    assert!(cols.iter().all(|&u| u > 32), "bed columns {cols:?}");
    // The box's centre direction: 1 m right, 4 m ahead -> xn = 0.25, column
    // 0.625 * 63 = 39.4; its faces span [0.7/4.3, 1.3/3.7] = [0.163, 0.351].
    let (lo, hi) = ((1.163f32 * 31.5) as usize, (1.351f32 * 31.5) as usize + 1);
    assert!(
        cols.iter().all(|&u| u >= lo && u <= hi),
        "{cols:?} vs {lo}..{hi}"
    );
}

#[test]
fn any_size_and_hfov_matches_the_analytic_ray() {
    let s = wall_scene();
    let c = cam(64, 48, 70.0);
    let o = render(&s, Pose2::new(2.0, 3.0, 0.0), &c);
    assert_eq!((o.depth.width, o.depth.height), (64, 48));
    assert_eq!((o.rgb.width, o.rgb.height, o.rgb.channels), (64, 48, 3));
    let tx = 35f32.to_radians().tan();
    let ty = tx * 48.0 / 64.0;
    // A wall pixel: planar depth 3.
    assert!((depth(&o, 10, 20) - 3.0).abs() < 1e-4);
    // Check the analytic wall hit point lies on the wall.
    let z = 1.25 + yn(20, 48) * ty * 3.0;
    let y = 3.0 - xn(10, 64) * tx * 3.0;
    assert!((0.0..2.5).contains(&z) && (0.0..6.0).contains(&y));
    // Floor pixels: camera_height / (-yn * tan_y).
    for v in [44usize, 45, 46, 47] {
        let expect = 1.25 / (-yn(v, 48) * ty);
        assert!(expect < 3.0);
        assert!(
            (depth(&o, 50, v) - expect).abs() < 1e-4,
            "row {v}: {} vs {expect}",
            depth(&o, 50, v)
        );
    }
    // Degenerate sizes: a single pixel looks straight ahead.
    let one = render(&s, Pose2::new(2.0, 3.0, 0.0), &cam(1, 1, 60.0));
    assert!((depth(&one, 0, 0) - 3.0).abs() < 1e-5);
    let wide = render(&s, Pose2::new(2.0, 3.0, 0.0), &cam(301, 7, 120.0));
    assert!((depth(&wide, 150, 3) - 3.0).abs() < 1e-5);
    // Rotated pose: facing south-west at 45 degrees the planar depth to the
    // floor is unchanged by the yaw.
    let o2 = render(&s, Pose2::new(4.0, 4.0, -2.356), &c);
    let expect = 1.25 / (-yn(47, 48) * ty);
    assert!((depth(&o2, 31, 47) - expect).abs() < 1e-4);
}

#[test]
fn void_and_out_of_range() {
    // A 4 x 4 room with no walls: rays that miss the floor see void.
    let s = SceneBuilder::new("open")
        .ceiling_height(2.5)
        .room(RoomKind::Hallway, [0.0, 0.0], [4.0, 4.0])
        .solid(SemanticClass::Plant, [14.5, 2.0, 1.0], [0.2, 2.0, 1.0], 0.0)
        .build();
    let c = cam(65, 65, 90.0);
    let o = render(&s, Pose2::new(2.0, 2.0, 0.0), &c);
    // Row 40 (yn = -0.25): floor at d = 5, beyond the room's east edge.
    assert_eq!(label(&o, 32, 40), 0);
    assert_eq!(depth(&o, 32, 40), 0.0);
    assert_eq!(o.rgb.pixel(32, 40), &[0, 0, 0]);
    // Row 60 (yn = -0.875): floor at d = 1.43 inside the room.
    assert_eq!(label(&o, 32, 60), FREE);
    // The horizon row hits the plant 12.3 m away: labelled, but no depth
    // return beyond max_depth 10 m.
    assert_eq!(label(&o, 32, 32), SemanticClass::Plant.index() as u8);
    assert_eq!(depth(&o, 32, 32), 0.0);
    assert_ne!(o.rgb.pixel(32, 32), &[0, 0, 0]);
    // Clamped instead on request; a miss still reads 0.
    let clamped = Renderer::new(&s).render(
        &Pose2::new(2.0, 2.0, 0.0),
        &c,
        &RenderOptions {
            clamp_far: true,
            ..RenderOptions::default()
        },
    );
    assert_eq!(depth(&clamped, 32, 32), 10.0);
    assert_eq!(depth(&clamped, 32, 40), 0.0);
    // Semantics can be switched off.
    let r = Renderer::new(&s);
    let no_sem = r.render(
        &Pose2::new(2.0, 2.0, 0.0),
        &c,
        &RenderOptions {
            semantic: false,
            ..RenderOptions::default()
        },
    );
    assert!(no_sem.semantic.is_none());
    assert_eq!(no_sem.depth, o.depth);
}

/// A room with assorted rotated boxes, for cross-checks.
fn cluttered() -> Scene {
    let mut b = SceneBuilder::new("clutter")
        .ceiling_height(2.6)
        .room(RoomKind::LivingRoom, [0.0, 0.0], [6.0, 5.0])
        .room(RoomKind::Kitchen, [6.1, 0.0], [9.0, 5.0])
        .door([0, 1], [6.05, 2.5], 0.9, 0.1, FRAC_PI_2)
        .walls(0.1);
    b = b
        .solid(SemanticClass::Sofa, [2.0, 4.0, 0.4], [0.9, 0.4, 0.4], 0.3)
        .solid(
            SemanticClass::Cabinet,
            [5.0, 1.0, 0.9],
            [0.3, 0.5, 0.9],
            -0.7,
        )
        .solid(
            SemanticClass::Picture,
            [0.06, 2.5, 1.6],
            [0.01, 0.4, 0.3],
            0.0,
        )
        .solid(
            SemanticClass::Counter,
            [8.0, 4.5, 0.45],
            [0.9, 0.3, 0.45],
            0.0,
        )
        .solid(
            SemanticClass::Cushion,
            [2.0, 4.0, 0.9],
            [0.2, 0.2, 0.1],
            1.0,
        )
        .object(
            SemanticClass::Table,
            &[
                ([3.0, 2.0, 0.72], [0.6, 0.4, 0.03], 0.5),
                ([3.0, 2.0, 0.35], [0.05, 0.05, 0.35], 0.5),
            ],
        );
    b.build()
}

#[test]
fn matches_brute_force_ray_casting() {
    let s = cluttered();
    let r = Renderer::new(&s);
    let c = cam(48, 36, 100.0);
    for pose in [
        Pose2::new(1.0, 1.0, 0.6),
        Pose2::new(4.0, 3.0, 2.8),
        Pose2::new(5.5, 2.5, 0.05),
        Pose2::new(7.5, 1.5, 1.9),
    ] {
        let o = r.render(&pose, &c, &RenderOptions::default());
        let sem = o.semantic.as_ref().unwrap();
        let mut mismatched = 0;
        for v in 0..c.height {
            for u in 0..c.width {
                let d = c.ray(u as f32, v as f32);
                let dir = (pose.right() * d.x + pose.forward() * (-d.z)).extend(d.y);
                let origin = Vec3::new(pose.x, pose.y, c.camera_height);
                let hit = r.cast_ray(origin, dir);
                let (ed, el) = match hit {
                    Some(h) => (
                        if h.t <= c.max_depth { h.t } else { 0.0 },
                        h.class.index() as u8,
                    ),
                    None => (0.0, 0),
                };
                let got = o.depth.pixel(u, v)[0];
                if (got - ed).abs() > 1e-3 || sem.pixel(u, v)[0] != el {
                    mismatched += 1;
                }
            }
        }
        // Only pixels grazing an edge may differ.
        assert!(
            mismatched <= 2,
            "pose {pose:?}: {mismatched} pixels differ from brute force"
        );
    }
}

#[test]
fn deterministic_and_thread_independent() {
    let s = cluttered();
    let r = Renderer::new(&s);
    let c = cam(40, 30, 90.0);
    let pose = Pose2::new(1.5, 2.0, 0.2);
    let one = r.render(
        &pose,
        &c,
        &RenderOptions {
            threads: 1,
            ..RenderOptions::default()
        },
    );
    let three = r.render(
        &pose,
        &c,
        &RenderOptions {
            threads: 3,
            ..RenderOptions::default()
        },
    );
    assert_eq!(one, three);
    assert_eq!(
        Renderer::new(&s).render(&pose, &c, &RenderOptions::default()),
        one
    );
}

#[test]
fn instances_of_one_class_differ_and_pixels_vary() {
    // Two chair-class blocks side by side filling the view.
    let s = SceneBuilder::new("two_chairs")
        .ceiling_height(2.5)
        .room(RoomKind::Office, [0.0, 0.0], [6.0, 6.0])
        .solid(SemanticClass::Chair, [3.0, 3.6, 1.0], [0.2, 0.6, 1.0], 0.0)
        .solid(SemanticClass::Chair, [3.0, 2.4, 1.0], [0.2, 0.6, 1.0], 0.0)
        .build();
    let c = cam(64, 64, 90.0);
    let o = render(&s, Pose2::new(1.5, 3.0, 0.0), &c);
    let sem = o.semantic.as_ref().unwrap();
    let chair = SemanticClass::Chair.index() as u8;
    let stats = |cols: std::ops::Range<usize>| {
        let mut px = Vec::new();
        for v in 0..64 {
            for u in cols.clone() {
                if sem.pixel(u, v)[0] == chair {
                    let p = o.rgb.pixel(u, v);
                    px.push([p[0] as f32, p[1] as f32, p[2] as f32]);
                }
            }
        }
        let n = px.len() as f32;
        let mut mean = [0.0f32; 3];
        for p in &px {
            for k in 0..3 {
                mean[k] += p[k] / n;
            }
        }
        let var = px
            .iter()
            .map(|p| (0..3).map(|k| (p[k] - mean[k]).powi(2)).sum::<f32>())
            .sum::<f32>()
            / n;
        (px.len(), mean, var.sqrt())
    };
    // Left of the image is north (instance at y = 3.6), right is south.
    let (nl, ml, sl) = stats(4..28);
    let (nr, mr, sr) = stats(36..60);
    assert!(nl > 200 && nr > 200, "{nl} {nr}");
    let diff: f32 = (0..3).map(|k| (ml[k] - mr[k]).abs()).sum();
    assert!(diff > 6.0, "instance means {ml:?} vs {mr:?}");
    assert!(sl > 2.0 && sr > 2.0, "within-instance spread {sl} {sr}");
}

#[test]
fn generated_house_matches_brute_force_and_is_closed() {
    use l2m_world::agent::{AgentConfig, CollisionWorld};
    use l2m_world::house::{HouseConfig, generate_house};
    let s = generate_house("render_check", 77, &HouseConfig::default());
    let r = Renderer::new(&s);
    let w = CollisionWorld::new(&s, &AgentConfig::default());
    let c = cam(40, 30, 90.0);
    let mut rng = l2m_core::Rng::new(3);
    let (mut poses, mut px, mut mismatched, mut classes) =
        (0, 0, 0, std::collections::BTreeSet::new());
    while poses < 6 {
        let room = rng.choose(&s.rooms).unwrap();
        let p = glam::Vec2::new(
            rng.range_f32(room.min[0], room.max[0]),
            rng.range_f32(room.min[1], room.max[1]),
        );
        if !w.fits(p) {
            continue;
        }
        poses += 1;
        let pose = Pose2::new(p.x, p.y, rng.range_f32(-3.1, 3.1));
        let o = r.render(&pose, &c, &RenderOptions::default());
        let sem = o.semantic.as_ref().unwrap();
        for v in 0..c.height {
            for u in 0..c.width {
                let d = c.ray(u as f32, v as f32);
                let dir = (pose.right() * d.x + pose.forward() * (-d.z)).extend(d.y);
                let hit = r.cast_ray(Vec3::new(pose.x, pose.y, c.camera_height), dir);
                let (ed, el) = hit.map_or((0.0, 0), |h| {
                    (
                        if h.t <= c.max_depth { h.t } else { 0.0 },
                        h.class.index() as u8,
                    )
                });
                px += 1;
                let got = sem.pixel(u, v)[0];
                classes.insert(got);
                // From inside a closed house every ray returns.
                assert_ne!(got, 0, "void pixel ({u},{v}) at {pose:?}");
                if (o.depth.pixel(u, v)[0] - ed).abs() > 1e-3 || got != el {
                    mismatched += 1;
                }
            }
        }
    }
    // Only pixels grazing an edge may differ.
    assert!(mismatched <= 3, "{mismatched} of {px} pixels differ");
    assert!(classes.len() >= 3, "classes seen {classes:?}");
}
