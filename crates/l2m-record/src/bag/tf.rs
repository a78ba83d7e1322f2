//! A transform tree over time, as ROS's tf2 keeps it: every frame has one
//! parent; dynamic edges are interpolated between their stamps (linear in
//! translation, spherical in rotation), static ones (`/tf_static`) hold at
//! every time.

use std::collections::{BTreeMap, BTreeSet};

use glam::{DQuat, DVec3};

use super::msgs::TransformMsg;

/// A rigid transform: `p_parent = q * p_child + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iso {
    /// Translation, metres.
    pub t: DVec3,
    /// Rotation.
    pub q: DQuat,
}

impl Iso {
    /// The identity.
    pub const IDENTITY: Self = Self {
        t: DVec3::ZERO,
        q: DQuat::IDENTITY,
    };

    /// `self * other`: `other`'s child in `self`'s parent.
    pub fn then(&self, other: &Iso) -> Iso {
        Iso {
            t: self.t + self.q * other.t,
            q: (self.q * other.q).normalize(),
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Iso {
        let qi = self.q.conjugate();
        Iso {
            t: -(qi * self.t),
            q: qi,
        }
    }

    fn lerp(&self, other: &Iso, s: f64) -> Iso {
        Iso {
            t: self.t.lerp(other.t, s),
            q: self.q.slerp(other.q, s).normalize(),
        }
    }
}

#[derive(Clone, Debug, Default)]
struct Edge {
    parent: String,
    fixed: Option<Iso>,
    samples: Vec<(u64, Iso)>,
}

/// The transform tree of a recording.
#[derive(Clone, Debug, Default)]
pub struct TfBuffer {
    /// Child frame -> its edge to the parent.
    edges: BTreeMap<String, Edge>,
}

/// Why a lookup failed.
#[derive(Clone, Debug, PartialEq)]
pub enum LookupError {
    /// The frames are not connected in the tree.
    Unconnected(String),
    /// An edge has no sample near the time.
    OutOfRange(String),
}

impl std::fmt::Display for LookupError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Unconnected(s) | Self::OutOfRange(s) => f.write_str(s),
        }
    }
}

impl TfBuffer {
    /// Adds a transform; `fixed` for static ones. A frame given two
    /// different parents is an error naming both, as are non-finite values
    /// and a zero quaternion.
    pub fn insert(&mut self, m: &TransformMsg, fixed: bool, log_time: u64) -> Result<(), String> {
        if m.parent.is_empty() || m.child.is_empty() {
            return Err(format!(
                "a transform with an empty frame id (parent `{}`, child `{}`)",
                m.parent, m.child
            ));
        }
        if m.parent == m.child {
            return Err(format!("a transform from `{}` to itself", m.child));
        }
        let [x, y, z, w] = m.rotation;
        let q = DQuat::from_xyzw(x, y, z, w);
        let t = DVec3::from_array(m.translation);
        if !t.is_finite() || !q.is_finite() || q.length() < 1e-9 {
            return Err(format!(
                "the transform `{}` -> `{}` is not finite or has a zero rotation \
                 (translation {:?}, rotation {:?})",
                m.parent, m.child, m.translation, m.rotation
            ));
        }
        let iso = Iso {
            t,
            q: q.normalize(),
        };
        let e = self.edges.entry(m.child.clone()).or_insert_with(|| Edge {
            parent: m.parent.clone(),
            ..Edge::default()
        });
        if e.parent != m.parent {
            return Err(format!(
                "frame `{}` has two parents, `{}` and `{}` (a transform tree gives each frame one)",
                m.child, e.parent, m.parent
            ));
        }
        if fixed {
            e.fixed = Some(iso);
        } else {
            e.samples.push((m.stamp.unwrap_or(log_time), iso));
        }
        Ok(())
    }

    /// Sorts the samples by stamp; call once everything is inserted.
    pub fn finish(&mut self) {
        for e in self.edges.values_mut() {
            e.samples.sort_by_key(|s| s.0);
        }
    }

    /// Every frame named, sorted.
    pub fn frames(&self) -> BTreeSet<&str> {
        let mut s = BTreeSet::new();
        for (child, e) in &self.edges {
            s.insert(child.as_str());
            s.insert(e.parent.as_str());
        }
        s
    }

    /// True if `frame` appears in the tree.
    pub fn has_frame(&self, frame: &str) -> bool {
        self.edges.contains_key(frame) || self.edges.values().any(|e| e.parent == frame)
    }

    /// The frames from `frame` up to its root (`frame` first).
    fn ancestors<'a>(&'a self, frame: &'a str) -> Vec<&'a str> {
        let mut out = vec![frame];
        let mut at = frame;
        while let Some(e) = self.edges.get(at) {
            if out.contains(&e.parent.as_str()) {
                break;
            }
            at = &e.parent;
            out.push(at);
        }
        out
    }

    /// The root of `frame`'s tree (`frame` itself if it has no parent).
    pub fn root<'a>(&'a self, frame: &'a str) -> &'a str {
        self.ancestors(frame).last().copied().unwrap_or(frame)
    }

    /// True if `a` and `b` are connected.
    pub fn connected(&self, a: &str, b: &str) -> bool {
        self.ancestors(a).last() == self.ancestors(b).last()
    }

    fn edge_at(&self, child: &str, e: &Edge, t: u64, tolerance: u64) -> Result<Iso, LookupError> {
        if let Some(f) = e.fixed {
            return Ok(f);
        }
        let s = &e.samples;
        let i = s.partition_point(|x| x.0 < t);
        let range = || {
            format!(
                "`{}` -> `{child}` is known from {:.3} s to {:.3} s",
                e.parent,
                s[0].0 as f64 * 1e-9,
                s[s.len() - 1].0 as f64 * 1e-9
            )
        };
        if i < s.len() && s[i].0 == t {
            return Ok(s[i].1);
        }
        if i == 0 {
            return if s[0].0 - t <= tolerance {
                Ok(s[0].1)
            } else {
                Err(LookupError::OutOfRange(format!(
                    "no transform at {:.3} s: {}",
                    t as f64 * 1e-9,
                    range()
                )))
            };
        }
        if i == s.len() {
            let last = s[i - 1];
            return if t - last.0 <= tolerance {
                Ok(last.1)
            } else {
                Err(LookupError::OutOfRange(format!(
                    "no transform at {:.3} s: {}",
                    t as f64 * 1e-9,
                    range()
                )))
            };
        }
        let (a, b) = (s[i - 1], s[i]);
        let f = (t - a.0) as f64 / (b.0 - a.0) as f64;
        Ok(a.1.lerp(&b.1, f))
    }

    /// The pose of `frame` in its root frame at `t`, and the root.
    fn in_root<'a>(
        &'a self,
        frame: &'a str,
        t: u64,
        tol: u64,
    ) -> Result<(&'a str, Iso), LookupError> {
        let chain = self.ancestors(frame);
        let mut iso = Iso::IDENTITY;
        for &f in &chain[..chain.len() - 1] {
            let e = &self.edges[f];
            iso = self.edge_at(f, e, t, tol)?.then(&iso);
        }
        Ok((chain[chain.len() - 1], iso))
    }

    /// The pose of `frame` in `fixed` at time `t` (ns): samples within
    /// `tolerance` ns of an edge's first or last stamp are held.
    pub fn lookup(
        &self,
        fixed: &str,
        frame: &str,
        t: u64,
        tolerance: u64,
    ) -> Result<Iso, LookupError> {
        let (ra, a) = self.in_root(fixed, t, tolerance)?;
        let (rb, b) = self.in_root(frame, t, tolerance)?;
        if ra != rb || !self.has_frame(fixed) || !self.has_frame(frame) {
            return Err(LookupError::Unconnected(format!(
                "no transform from `{fixed}` to `{frame}`: they are not connected (frames: {})",
                self.frames().into_iter().collect::<Vec<_>>().join(", ")
            )));
        }
        Ok(a.inverse().then(&b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tf(parent: &str, child: &str, stamp: u64, t: [f64; 3], yaw: f64) -> TransformMsg {
        let h = 0.5 * yaw;
        TransformMsg {
            stamp: Some(stamp),
            parent: parent.into(),
            child: child.into(),
            translation: t,
            rotation: [0.0, 0.0, h.sin(), h.cos()],
        }
    }

    #[test]
    fn chains_compose_and_interpolate() {
        let mut b = TfBuffer::default();
        b.insert(&tf("map", "odom", 0, [1.0, 0.0, 0.0], 0.0), true, 0)
            .unwrap();
        b.insert(&tf("odom", "base", 100, [0.0, 0.0, 0.0], 0.0), false, 0)
            .unwrap();
        b.insert(&tf("odom", "base", 200, [2.0, 0.0, 0.0], 1.0), false, 0)
            .unwrap();
        b.insert(
            &tf(
                "base",
                "cam",
                0,
                [0.5, 0.0, 1.0],
                std::f64::consts::FRAC_PI_2,
            ),
            true,
            0,
        )
        .unwrap();
        b.finish();
        let p = b.lookup("map", "cam", 150, 0).unwrap();
        // base at (1 + 1, 0) with yaw 0.5; the camera 0.5 ahead of it.
        let want = DVec3::new(2.0 + 0.5 * 0.5f64.cos(), 0.5 * 0.5f64.sin(), 1.0);
        assert!((p.t - want).length() < 1e-12, "{:?}", p.t);
        let (axis, angle) = p.q.to_axis_angle();
        assert!((angle - (0.5 + std::f64::consts::FRAC_PI_2)).abs() < 1e-12);
        assert!((axis - DVec3::Z).length() < 1e-12);
        // Inverse direction.
        let back = b.lookup("cam", "map", 150, 0).unwrap();
        assert!((back.then(&p).t).length() < 1e-12);
        // Outside the samples, within and beyond the tolerance.
        assert!(b.lookup("map", "cam", 90, 10).is_ok());
        let e = b.lookup("map", "cam", 50, 10).unwrap_err();
        assert!(matches!(e, LookupError::OutOfRange(_)), "{e}");
        assert!(e.to_string().contains("`odom` -> `base`"), "{e}");
        let e = b.lookup("map", "elsewhere", 150, 0).unwrap_err();
        assert!(matches!(e, LookupError::Unconnected(_)), "{e}");
        assert!(e.to_string().contains("base, cam, map, odom"), "{e}");
    }

    #[test]
    fn bad_transforms_are_refused() {
        let mut b = TfBuffer::default();
        b.insert(&tf("odom", "base", 0, [0.0; 3], 0.0), false, 0)
            .unwrap();
        let e = b
            .insert(&tf("map", "base", 0, [0.0; 3], 0.0), false, 0)
            .unwrap_err();
        assert!(e.contains("two parents"), "{e}");
        let mut m = tf("odom", "x", 0, [f64::NAN, 0.0, 0.0], 0.0);
        assert!(b.insert(&m, false, 0).is_err());
        m.translation = [0.0; 3];
        m.rotation = [0.0; 4];
        assert!(b.insert(&m, false, 0).is_err());
    }
}
