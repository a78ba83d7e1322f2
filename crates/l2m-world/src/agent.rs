//! Agent motion and collisions.
//!
//! The agent is a vertical cylinder of radius [`AgentConfig::radius`] and
//! height [`AgentConfig::height`] standing on the floor. Collisions are
//! decided in the floor plan: every solid whose height range overlaps the
//! agent's body `(FLOOR_EPSILON, height)` contributes its oriented-rectangle
//! footprint, and the agent's disc must overlap none of them (an exact
//! disc-versus-oriented-rectangle distance test). The disc's centre must also
//! lie on the house floor (inside a room or a door opening).
//!
//! `MOVE_FORWARD` either moves the full [`AgentConfig::forward_step`] or not
//! at all: the destination and points every [`SWEEP_STEP`] metres along the
//! way must fit, so a thin wall cannot be tunnelled; a blocked move leaves
//! the agent where it was and reports a collision (no sliding, as in the
//! reference). `TURN_LEFT` adds [`AgentConfig::turn_angle`] to the yaw
//! (counter-clockwise), `TURN_RIGHT` subtracts it, `STOP` changes nothing.

use glam::Vec2;
use l2m_core::{Action, CameraIntrinsics, Pose2};
use serde::{Deserialize, Serialize};

use crate::scene::{Door, Room, Scene, Solid};

/// Solids whose top is at or below this height (metres) do not block the
/// agent (floor-level decals, thresholds).
pub const FLOOR_EPSILON: f32 = 0.01;

/// Spacing (metres) of the points checked along a forward move.
pub const SWEEP_STEP: f32 = 0.02;

/// Slack (metres) added to door openings across the wall, so that the door
/// floor joins the floors of the two rooms without a crack.
const DOOR_SLACK: f32 = 1e-3;

/// The agent's body and action magnitudes (the reference's habitat agent).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentConfig {
    /// Cylinder radius, metres (0.18).
    pub radius: f32,
    /// Cylinder height, metres (1.5).
    pub height: f32,
    /// Distance of one `MOVE_FORWARD`, metres (0.25).
    pub forward_step: f32,
    /// Angle of one turn, radians (10 degrees).
    pub turn_angle: f32,
    /// Camera height above the floor, metres (1.25).
    pub camera_height: f32,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            radius: 0.18,
            height: 1.5,
            forward_step: 0.25,
            turn_angle: 10f32.to_radians(),
            camera_height: 1.25,
        }
    }
}

impl AgentConfig {
    /// The reference camera (256 x 256, 90 degrees, 0-10 m) mounted at this
    /// agent's camera height.
    pub fn camera(&self) -> CameraIntrinsics {
        CameraIntrinsics {
            camera_height: self.camera_height,
            ..CameraIntrinsics::default()
        }
    }
}

/// A floor-plan rectangle: centre, unit axis along its local `x`, and half
/// extents along its local `x` and `y`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    /// Centre, metres.
    pub center: Vec2,
    /// Unit vector of the local `x` axis (the local `y` axis is its CCW
    /// perpendicular).
    pub axis: Vec2,
    /// Half extents along local `x` and `y`, metres.
    pub half: Vec2,
}

impl Footprint {
    /// The footprint of a solid.
    pub fn of_solid(s: &Solid) -> Self {
        let (sin, cos) = s.yaw.sin_cos();
        Self {
            center: Vec2::new(s.center[0], s.center[1]),
            axis: Vec2::new(cos, sin),
            half: Vec2::new(s.half_extents[0], s.half_extents[1]),
        }
    }

    /// The floor area of a door opening (width along the wall, depth across
    /// it, plus a millimetre of slack across).
    pub fn of_door(d: &Door) -> Self {
        let (sin, cos) = d.yaw.sin_cos();
        Self {
            center: Vec2::from(d.center),
            axis: Vec2::new(cos, sin),
            half: Vec2::new(0.5 * d.width, 0.5 * d.depth + DOOR_SLACK),
        }
    }

    /// `p` in the rectangle's local frame.
    pub fn to_local(&self, p: Vec2) -> Vec2 {
        let d = p - self.center;
        Vec2::new(d.dot(self.axis), d.dot(self.axis.perp()))
    }

    /// Euclidean distance from `p` to the rectangle (0 inside).
    pub fn distance(&self, p: Vec2) -> f32 {
        let l = self.to_local(p);
        let q = (l.abs() - self.half).max(Vec2::ZERO);
        q.length()
    }

    /// True if `p` is inside or on the boundary.
    pub fn contains(&self, p: Vec2) -> bool {
        let l = self.to_local(p).abs();
        l.x <= self.half.x && l.y <= self.half.y
    }

    /// Axis-aligned bounding box `(min, max)`.
    pub fn aabb(&self) -> (Vec2, Vec2) {
        let ex = self.axis.abs() * self.half.x + self.axis.perp().abs() * self.half.y;
        (self.center - ex, self.center + ex)
    }
}

/// Uniform bucket grid over the obstacle footprints, for `fits` queries.
#[derive(Clone, Debug)]
struct Buckets {
    origin: Vec2,
    cell: f32,
    cols: usize,
    rows: usize,
    /// `cells[r * cols + c]`: obstacles whose footprint, inflated by the
    /// radius, touches the cell.
    cells: Vec<Vec<u32>>,
}

impl Buckets {
    fn cell_of(&self, p: Vec2) -> Option<usize> {
        let q = (p - self.origin) / self.cell;
        if q.x < 0.0 || q.y < 0.0 {
            return None;
        }
        let (c, r) = (q.x as usize, q.y as usize);
        (c < self.cols && r < self.rows).then_some(r * self.cols + c)
    }
}

/// The floor-plan obstacles of a scene for an agent of a given size.
#[derive(Clone, Debug)]
pub struct CollisionWorld {
    cfg: AgentConfig,
    obstacles: Vec<Footprint>,
    rooms: Vec<(Vec2, Vec2)>,
    doors: Vec<Footprint>,
    buckets: Buckets,
}

/// Bucket size of the acceleration grid, metres.
const BUCKET: f32 = 0.5;

impl CollisionWorld {
    /// Collects the footprints of every solid that overlaps the agent's body
    /// height `(FLOOR_EPSILON, cfg.height)` and buckets them.
    pub fn new(scene: &Scene, cfg: &AgentConfig) -> Self {
        let obstacles: Vec<Footprint> = scene
            .solids
            .iter()
            .filter(|s| {
                let (z0, z1) = s.z_range();
                z1 > FLOOR_EPSILON && z0 < cfg.height
            })
            .map(Footprint::of_solid)
            .collect();
        let rooms = scene.rooms.iter().flat_map(Room::rects).collect();
        let doors: Vec<Footprint> = scene.doors.iter().map(Footprint::of_door).collect();

        let r = cfg.radius.max(0.0);
        let mut lo = Vec2::splat(f32::INFINITY);
        let mut hi = Vec2::splat(f32::NEG_INFINITY);
        for o in &obstacles {
            let (a, b) = o.aabb();
            lo = lo.min(a - r);
            hi = hi.max(b + r);
        }
        let buckets = if obstacles.is_empty() {
            Buckets {
                origin: Vec2::ZERO,
                cell: BUCKET,
                cols: 0,
                rows: 0,
                cells: Vec::new(),
            }
        } else {
            let cols = (((hi.x - lo.x) / BUCKET).ceil() as usize).max(1);
            let rows = (((hi.y - lo.y) / BUCKET).ceil() as usize).max(1);
            let mut cells = vec![Vec::new(); cols * rows];
            for (i, o) in obstacles.iter().enumerate() {
                let (a, b) = o.aabb();
                let c0 = (((a.x - r - lo.x) / BUCKET).floor().max(0.0)) as usize;
                let r0 = (((a.y - r - lo.y) / BUCKET).floor().max(0.0)) as usize;
                let c1 = ((((b.x + r - lo.x) / BUCKET).floor()) as usize).min(cols - 1);
                let r1 = ((((b.y + r - lo.y) / BUCKET).floor()) as usize).min(rows - 1);
                for row in r0..=r1 {
                    for col in c0..=c1 {
                        cells[row * cols + col].push(i as u32);
                    }
                }
            }
            Buckets {
                origin: lo,
                cell: BUCKET,
                cols,
                rows,
                cells,
            }
        };
        Self {
            cfg: *cfg,
            obstacles,
            rooms,
            doors,
            buckets,
        }
    }

    /// The agent configuration.
    pub fn config(&self) -> &AgentConfig {
        &self.cfg
    }

    /// The obstacle footprints (solids within the agent's height band).
    pub fn obstacles(&self) -> &[Footprint] {
        &self.obstacles
    }

    /// True if `p` lies on the house floor: inside a room or a door opening.
    pub fn on_floor(&self, p: Vec2) -> bool {
        self.rooms
            .iter()
            .any(|(a, b)| p.x >= a.x && p.x <= b.x && p.y >= a.y && p.y <= b.y)
            || self.doors.iter().any(|d| d.contains(p))
    }

    /// True if the agent's disc at `p` is clear of every obstacle footprint
    /// (touching is allowed, overlapping is not), ignoring the floor.
    pub fn clear(&self, p: Vec2) -> bool {
        let Some(cell) = self.buckets.cell_of(p) else {
            // Outside the inflated bounds of every obstacle.
            return true;
        };
        let r = self.cfg.radius;
        self.buckets.cells[cell]
            .iter()
            .all(|&i| self.obstacles[i as usize].distance(p) >= r)
    }

    /// True if the agent can stand at `p`: on the floor and clear of every
    /// obstacle.
    pub fn fits(&self, p: Vec2) -> bool {
        self.on_floor(p) && self.clear(p)
    }

    /// True if the straight move from `a` to `b` is free: `b` and points at
    /// most [`SWEEP_STEP`] apart along the segment all fit.
    pub fn segment_free(&self, a: Vec2, b: Vec2) -> bool {
        let len = (b - a).length();
        let n = ((len / SWEEP_STEP).ceil() as usize).max(1);
        (1..=n).all(|i| self.fits(a.lerp(b, i as f32 / n as f32)))
    }

    /// [`CollisionWorld::step`] with actuation errors: a forward step goes
    /// `forward_step + df` ahead and `dl` to the right, and every action but
    /// STOP turns `dyaw` radians more than asked. A blocked forward step does
    /// not move (its heading error still applies).
    pub fn step_with_error(
        &self,
        pose: Pose2,
        action: Action,
        df: f32,
        dl: f32,
        dyaw: f32,
    ) -> (Pose2, bool) {
        match action {
            Action::Stop => (pose, false),
            Action::TurnLeft | Action::TurnRight => {
                let (p, c) = self.step(pose, action);
                (Pose2::new(p.x, p.y, p.yaw + dyaw), c)
            }
            Action::MoveForward => {
                let a = pose.position();
                let b = a + pose.forward() * (self.cfg.forward_step + df) + pose.right() * dl;
                if self.segment_free(a, b) {
                    (Pose2::new(b.x, b.y, pose.yaw + dyaw), false)
                } else {
                    (Pose2::new(pose.x, pose.y, pose.yaw + dyaw), true)
                }
            }
        }
    }

    /// Applies `action` to `pose`; returns the new pose and whether a forward
    /// move was blocked (in which case the pose is unchanged).
    pub fn step(&self, pose: Pose2, action: Action) -> (Pose2, bool) {
        match action {
            Action::Stop => (pose, false),
            Action::TurnLeft => (
                Pose2::new(pose.x, pose.y, pose.yaw + self.cfg.turn_angle),
                false,
            ),
            Action::TurnRight => (
                Pose2::new(pose.x, pose.y, pose.yaw - self.cfg.turn_angle),
                false,
            ),
            Action::MoveForward => {
                let a = pose.position();
                let b = a + pose.forward() * self.cfg.forward_step;
                if self.segment_free(a, b) {
                    (
                        Pose2 {
                            x: b.x,
                            y: b.y,
                            yaw: pose.yaw,
                        },
                        false,
                    )
                } else {
                    (pose, true)
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{RoomKind, SCENE_FORMAT_VERSION};
    use l2m_core::SemanticClass;

    fn wall(cx: f32, cy: f32, hx: f32, hy: f32, yaw: f32, id: u32) -> Solid {
        Solid {
            center: [cx, cy, 1.25],
            half_extents: [hx, hy, 1.25],
            yaw,
            class: SemanticClass::Structure,
            instance: id,
            material: None,
        }
    }

    /// A 4 x 4 m room (0..4, 0..4) with a 0.1 m partition wall along x = 2
    /// (from y = 0 to y = 3) and a low rug that must not block.
    fn scene() -> Scene {
        let mut solids = vec![wall(2.0, 1.5, 0.05, 1.5, 0.0, 1)];
        solids.push(Solid {
            center: [3.0, 3.0, 0.004],
            half_extents: [0.5, 0.5, 0.004],
            yaw: 0.0,
            class: SemanticClass::Other,
            instance: 2,
            material: None,
        });
        // A box rotated by 45 degrees at (1, 3.2), half extents 0.2.
        solids.push(Solid {
            center: [1.0, 3.2, 0.4],
            half_extents: [0.2, 0.2, 0.4],
            yaw: std::f32::consts::FRAC_PI_4,
            class: SemanticClass::Cabinet,
            instance: 3,
            material: None,
        });
        // A high shelf above the agent does not block.
        solids.push(Solid {
            center: [3.0, 1.0, 1.8],
            half_extents: [0.4, 0.4, 0.1],
            yaw: 0.0,
            class: SemanticClass::Other,
            instance: 4,
            material: None,
        });
        Scene {
            format_version: SCENE_FORMAT_VERSION,
            name: "agent_test".into(),
            seed: 0,
            ceiling_height: 2.5,
            rooms: vec![Room {
                id: 0,
                kind: RoomKind::LivingRoom,
                min: [0.0, 0.0],
                max: [4.0, 4.0],
                ambient: None,
                floor_material: None,
                parts: Vec::new(),
            }],
            doors: vec![],
            instances: vec![],
            solids,
            lighting: None,
            materials: Vec::new(),
        }
    }

    #[test]
    fn defaults_are_the_reference_agent() {
        let c = AgentConfig::default();
        assert_eq!(c.radius, 0.18);
        assert_eq!(c.height, 1.5);
        assert_eq!(c.forward_step, 0.25);
        assert!((c.turn_angle - std::f32::consts::PI / 18.0).abs() < 1e-7);
        assert_eq!(c.camera().camera_height, 1.25);
    }

    #[test]
    fn exact_disc_rectangle_distance() {
        let w = CollisionWorld::new(&scene(), &AgentConfig::default());
        // Wall face at x = 1.95: a disc centred 0.18 m away just touches.
        assert!(w.fits(Vec2::new(1.95 - 0.1801, 1.0)));
        assert!(!w.fits(Vec2::new(1.95 - 0.179, 1.0)));
        // Past the wall's end (y = 3), diagonal distance to the corner
        // (1.95, 3): at (1.8, 3.1) the distance is sqrt(0.15^2 + 0.1^2) =
        // 0.1803 - fits; at (1.85, 3.05) it is 0.112 - blocked.
        assert!(w.fits(Vec2::new(1.8, 3.1)));
        assert!(!w.fits(Vec2::new(1.85, 3.05)));
        // The 45-degree box: its corner points along +x at distance
        // 0.2 * sqrt(2) = 0.283 from its centre (1, 3.2).
        let corner = 1.0 + 0.2 * std::f32::consts::SQRT_2;
        assert!(w.fits(Vec2::new(corner + 0.181, 3.2)));
        assert!(!w.fits(Vec2::new(corner + 0.17, 3.2)));
        // Rug (top 8 mm) and shelf (bottom 1.7 m) do not block.
        assert!(w.fits(Vec2::new(3.0, 3.0)));
        assert!(w.fits(Vec2::new(3.0, 1.0)));
        // Off the floor.
        assert!(!w.fits(Vec2::new(-0.1, 1.0)));
        assert!(!w.fits(Vec2::new(2.5, 4.01)));
    }

    #[test]
    fn forward_moves_exactly_or_collides_without_moving() {
        let w = CollisionWorld::new(&scene(), &AgentConfig::default());
        let p = Pose2::new(0.5, 1.0, 0.0);
        let (q, hit) = w.step(p, Action::MoveForward);
        assert!(!hit);
        assert!(((q.position() - p.position()).length() - 0.25).abs() < 1e-6);
        assert!((q.x - 0.75).abs() < 1e-6 && (q.y - 1.0).abs() < 1e-6);
        assert_eq!(q.yaw, p.yaw);
        // Walk east until blocked by the partition wall at x = 1.95.
        let mut pose = p;
        let mut blocked = None;
        for i in 0..20 {
            let (n, c) = w.step(pose, Action::MoveForward);
            if c {
                assert_eq!(n, pose, "a blocked move must not change the pose");
                blocked = Some(i);
                break;
            }
            pose = n;
        }
        // 0.5 -> 0.75 -> 1.0 -> 1.25 -> 1.5 -> 1.75 (needs x <= 1.77): the
        // fifth move (to 1.75) works, the sixth (to 2.0) is blocked.
        assert_eq!(blocked, Some(5));
        assert!((pose.x - 1.75).abs() < 1e-5);
    }

    #[test]
    fn turns_change_yaw_by_ten_degrees() {
        let w = CollisionWorld::new(&scene(), &AgentConfig::default());
        let p = Pose2::new(1.0, 1.0, 0.3);
        let (l, c) = w.step(p, Action::TurnLeft);
        assert!(!c);
        assert!((l.yaw - (0.3 + 10f32.to_radians())).abs() < 1e-6);
        assert_eq!(l.position(), p.position());
        let (r, _) = w.step(p, Action::TurnRight);
        assert!((r.yaw - (0.3 - 10f32.to_radians())).abs() < 1e-6);
        // 36 left turns come back to the start heading.
        let mut q = p;
        for _ in 0..36 {
            q = w.step(q, Action::TurnLeft).0;
        }
        assert!((q.yaw - p.yaw).abs() < 1e-4);
        assert_eq!(w.step(p, Action::Stop), (p, false));
    }

    #[test]
    fn cannot_tunnel_through_a_thin_wall() {
        // A 0.1 m wall with a very large step: both end points fit, the
        // middle does not.
        let cfg = AgentConfig {
            forward_step: 0.8,
            ..AgentConfig::default()
        };
        let w = CollisionWorld::new(&scene(), &cfg);
        let p = Pose2::new(1.6, 1.0, 0.0);
        assert!(w.fits(p.position()) && w.fits(Vec2::new(2.4, 1.0)));
        let (q, hit) = w.step(p, Action::MoveForward);
        assert!(hit);
        assert_eq!(q, p);
        // The same move north of the wall's end is free.
        let p2 = Pose2::new(1.2, 3.6, 0.0);
        let (q2, hit2) = w.step(p2, Action::MoveForward);
        assert!(!hit2);
        assert!((q2.x - 2.0).abs() < 1e-5);
    }

    #[test]
    fn door_openings_are_floor() {
        let mut s = scene();
        s.rooms.push(Room {
            id: 1,
            kind: RoomKind::Hallway,
            min: [0.0, 4.1],
            max: [4.0, 6.0],
            ambient: None,
            floor_material: None,
            parts: Vec::new(),
        });
        s.doors.push(Door {
            id: 0,
            rooms: [0, 1],
            center: [3.0, 4.05],
            width: 0.9,
            depth: 0.1,
            yaw: 0.0,
        });
        let w = CollisionWorld::new(&s, &AgentConfig::default());
        assert!(w.fits(Vec2::new(3.0, 4.05)));
        assert!(w.on_floor(Vec2::new(3.4, 4.05)));
        assert!(!w.on_floor(Vec2::new(2.0, 4.05)));
        // Walk north through the door.
        let mut pose = Pose2::new(3.0, 3.5, std::f32::consts::FRAC_PI_2);
        for _ in 0..6 {
            let (n, c) = w.step(pose, Action::MoveForward);
            assert!(!c, "blocked at {n:?}");
            pose = n;
        }
        assert!((pose.y - 5.0).abs() < 1e-4);
    }
}
