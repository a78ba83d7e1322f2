//! Planar poses and the habitat axis conversion.
//!
//! See the crate documentation for the convention: world `x` east, `y` north,
//! `z` up; yaw counter-clockwise from `+x`.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};
use std::f32::consts::{PI, TAU};

/// Wraps an angle in radians to `(-pi, pi]`.
pub fn wrap_angle(a: f32) -> f32 {
    let mut w = a.rem_euclid(TAU); // [0, 2pi)
    if w > PI {
        w -= TAU;
    }
    w
}

/// A planar pose: position on the floor plane and yaw.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// East, metres.
    pub x: f32,
    /// North, metres.
    pub y: f32,
    /// Counter-clockwise from `+x`, radians, in `(-pi, pi]`.
    pub yaw: f32,
}

impl Pose2 {
    /// A pose; the yaw is wrapped.
    pub fn new(x: f32, y: f32, yaw: f32) -> Self {
        Self {
            x,
            y,
            yaw: wrap_angle(yaw),
        }
    }

    /// The position.
    pub fn position(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }

    /// Unit vector the agent faces.
    pub fn forward(&self) -> Vec2 {
        Vec2::new(self.yaw.cos(), self.yaw.sin())
    }

    /// Unit vector to the agent's left.
    pub fn left(&self) -> Vec2 {
        Vec2::new(-self.yaw.sin(), self.yaw.cos())
    }

    /// Unit vector to the agent's right.
    pub fn right(&self) -> Vec2 {
        -self.left()
    }

    /// Maps a point given as (forward, right) metres in the agent frame to
    /// the world frame.
    pub fn ego_to_world(&self, forward: f32, right: f32) -> Vec2 {
        self.position() + self.forward() * forward + self.right() * right
    }

    /// Maps a world point to (forward, right) metres in the agent frame.
    pub fn world_to_ego(&self, p: Vec2) -> (f32, f32) {
        let d = p - self.position();
        (d.dot(self.forward()), d.dot(self.right()))
    }

    /// The pose of `self` expressed in the frame of `origin`: `x` forward
    /// and `y` left of `origin`, yaw relative to `origin`'s yaw.
    pub fn relative_to(&self, origin: &Pose2) -> Pose2 {
        let d = self.position() - origin.position();
        Pose2::new(
            d.dot(origin.forward()),
            d.dot(origin.left()),
            self.yaw - origin.yaw,
        )
    }

    /// Inverse of [`Pose2::relative_to`]: `local` expressed in `origin`'s
    /// frame, back in the world frame.
    pub fn compose(origin: &Pose2, local: &Pose2) -> Pose2 {
        let p = origin.position() + origin.forward() * local.x + origin.left() * local.y;
        Pose2::new(p.x, p.y, origin.yaw + local.yaw)
    }
}

/// Conversions between our world frame and habitat's y-up frame.
///
/// habitat position `(hx, hy, hz)` maps to world `(x, y, z) = (-hz, -hx, hy)`
/// (the reference's map coordinates), so `hx = -y`, `hy = z`, `hz = -x`.
/// A habitat agent with yaw `theta` about `+Y` (quaternion
/// `(0, sin(theta/2), 0, cos(theta/2))`, forward `-Z` at `theta = 0`) faces
/// world yaw `theta`.
pub mod habitat {
    use super::*;

    /// World point (z up) to habitat position `[x, y, z]` (y up).
    pub fn position_from_world(p: Vec3) -> [f32; 3] {
        [-p.y, p.z, -p.x]
    }

    /// Habitat position `[x, y, z]` (y up) to a world point (z up).
    pub fn position_to_world(h: [f32; 3]) -> Vec3 {
        Vec3::new(-h[2], -h[0], h[1])
    }

    /// World yaw to a habitat rotation quaternion `[x, y, z, w]`.
    pub fn rotation_from_yaw(yaw: f32) -> [f32; 4] {
        let h = 0.5 * yaw;
        [0.0, h.sin(), 0.0, h.cos()]
    }

    /// Habitat rotation quaternion `[x, y, z, w]` to world yaw. Only the
    /// rotation about `+Y` is kept (the heading of the rotated `-Z` axis).
    pub fn rotation_to_yaw(q: [f32; 4]) -> f32 {
        let [x, y, z, w] = q;
        // Rotated forward vector f = q * (0, 0, -1) * q^-1.
        let fx = -(2.0 * (x * z + w * y));
        let fz = -(1.0 - 2.0 * (x * x + y * y));
        // World forward = (-fz, -fx).
        wrap_angle((-fx).atan2(-fz))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() < 1e-5
    }

    #[test]
    fn wrap_is_half_open() {
        assert!(close(wrap_angle(PI), PI));
        assert!(close(wrap_angle(-PI), PI));
        assert!(close(wrap_angle(3.0 * PI / 2.0), -PI / 2.0));
        assert!(close(wrap_angle(0.1 + 4.0 * TAU), 0.1));
    }

    #[test]
    fn yaw_zero_faces_east_left_is_north() {
        let p = Pose2::new(1.0, 2.0, 0.0);
        assert!(close(p.forward().x, 1.0) && close(p.forward().y, 0.0));
        assert!(close(p.left().x, 0.0) && close(p.left().y, 1.0));
        let q = p.ego_to_world(1.0, 0.5);
        assert!(close(q.x, 2.0) && close(q.y, 1.5));
        let (f, r) = p.world_to_ego(q);
        assert!(close(f, 1.0) && close(r, 0.5));
    }

    #[test]
    fn turning_left_increases_yaw_and_rotates_forward_ccw() {
        let p = Pose2::new(0.0, 0.0, PI / 2.0);
        assert!(close(p.forward().x, 0.0) && close(p.forward().y, 1.0));
        assert!(close(p.right().x, 1.0));
    }

    #[test]
    fn relative_and_compose_round_trip() {
        let o = Pose2::new(3.0, -1.0, 0.7);
        let p = Pose2::new(-2.0, 4.0, -2.9);
        let r = p.relative_to(&o);
        let back = Pose2::compose(&o, &r);
        assert!(close(back.x, p.x) && close(back.y, p.y) && close(back.yaw, p.yaw));
    }

    #[test]
    fn habitat_round_trip_and_axes() {
        let w = Vec3::new(1.0, 2.0, 0.5);
        let h = habitat::position_from_world(w);
        assert_eq!(h, [-2.0, 0.5, -1.0]);
        assert_eq!(habitat::position_to_world(h), w);
        for yaw in [-3.0f32, -1.0, 0.0, 0.4, 1.57, 3.1] {
            let q = habitat::rotation_from_yaw(yaw);
            assert!(
                close(habitat::rotation_to_yaw(q), wrap_angle(yaw)),
                "yaw {yaw}"
            );
        }
        // habitat yaw 0 faces -Z, which is world +x.
        let q = habitat::rotation_from_yaw(0.0);
        assert!(close(habitat::rotation_to_yaw(q), 0.0));
    }
}
