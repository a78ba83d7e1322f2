//! Sensor and motion noise (WORLD.md; off by default, as in the paper).
//!
//! * **Depth** ([`DepthNoise`]): multiplicative Gaussian noise on every
//!   return (`d' = d (1 + sigma n)`), missing returns (0) where the surface
//!   is seen at a grazing angle (the angle between the pixel's ray and the
//!   surface normal, estimated from the neighbouring pixels' 3-D points,
//!   exceeds `grazing_deg`), beyond `max_range`, and at random with
//!   probability `dropout`: the effects of the Redwood and Kinect models
//!   that habitat offers, in a simple form.
//! * **Motion** ([`MotionNoise`]): Gaussian noise on each action (forward
//!   distance, sideways slip and heading for a forward step; the angle for a
//!   turn), as habitat's LoCoBot actuation model does, and a pose estimate
//!   from noisy odometry: the agent's reported pose integrates the true
//!   motion of each step plus Gaussian odometry error, so it drifts from the
//!   truth. Metrics use the true pose.
//!
//! Every draw comes from a stream seeded by [`Noise::seed`] and the
//! episode's start pose, so an episode's noise is the same whatever the
//! thread count or the order in which episodes run.

use l2m_core::image::DepthImage;
use l2m_core::{CameraIntrinsics, Rng};
use serde::{Deserialize, Serialize};

/// Depth-sensor noise.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DepthNoise {
    /// Standard deviation of the multiplicative Gaussian noise.
    pub sigma: f32,
    /// Returns whose ray meets the surface farther than this from its
    /// normal, degrees, are missing.
    pub grazing_deg: f32,
    /// Probability that a return is missing at random.
    pub dropout: f32,
    /// Returns beyond this range, metres, are missing (0: the camera's).
    pub max_range: f32,
}

impl DepthNoise {
    /// A Kinect-like sensor with multiplicative noise `sigma`: returns
    /// missing beyond 80 degrees of incidence and 0.5 % at random.
    pub fn with_sigma(sigma: f32) -> Self {
        Self {
            sigma,
            grazing_deg: 80.0,
            dropout: 0.005,
            max_range: 0.0,
        }
    }
}

/// Actuation noise with the pose from noisy odometry.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionNoise {
    /// Forward step error, standard deviation, metres.
    pub forward_sigma: f32,
    /// Sideways slip of a forward step, standard deviation, metres.
    pub lateral_sigma: f32,
    /// Heading error of any action, standard deviation, degrees.
    pub turn_sigma_deg: f32,
    /// Odometry error per step on each position coordinate, metres.
    pub odometry_sigma: f32,
    /// Odometry error per step on the heading, degrees.
    pub odometry_turn_sigma_deg: f32,
}

impl MotionNoise {
    /// LoCoBot-like actuation noise scaled by `scale` (1: forward 0.025 m,
    /// slip 0.01 m, heading 1.5 degrees; odometry 0.01 m and 0.5 degrees per
    /// step).
    pub fn scaled(scale: f32) -> Self {
        Self {
            forward_sigma: 0.025 * scale,
            lateral_sigma: 0.01 * scale,
            turn_sigma_deg: 1.5 * scale,
            odometry_sigma: 0.01 * scale,
            odometry_turn_sigma_deg: 0.5 * scale,
        }
    }
}

/// Which noise a simulator applies.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    /// Depth-sensor noise, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<DepthNoise>,
    /// Motion noise, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionNoise>,
    /// Seed of the noise streams.
    #[serde(default)]
    pub seed: u64,
}

/// An impossible noise setting.
#[derive(Debug, thiserror::Error)]
#[error("noise: `{field}` must be {expected}, got {value}")]
pub struct NoiseError {
    /// The setting.
    pub field: &'static str,
    /// What it must be.
    pub expected: &'static str,
    /// What it was.
    pub value: f32,
}

impl Noise {
    /// True if no noise is applied.
    pub fn is_off(&self) -> bool {
        self.depth.is_none() && self.motion.is_none()
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<(), NoiseError> {
        let check = |field, v: f32, lo: f32, hi: f32, expected| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(NoiseError {
                    field,
                    expected,
                    value: v,
                })
            }
        };
        if let Some(d) = &self.depth {
            check("depth.sigma", d.sigma, 0.0, 1.0, "in [0, 1]")?;
            check("depth.grazing_deg", d.grazing_deg, 0.0, 90.0, "in [0, 90]")?;
            check("depth.dropout", d.dropout, 0.0, 1.0, "in [0, 1]")?;
            check("depth.max_range", d.max_range, 0.0, 1000.0, "in [0, 1000]")?;
        }
        if let Some(m) = &self.motion {
            check(
                "motion.forward_sigma",
                m.forward_sigma,
                0.0,
                1.0,
                "in [0, 1] m",
            )?;
            check(
                "motion.lateral_sigma",
                m.lateral_sigma,
                0.0,
                1.0,
                "in [0, 1] m",
            )?;
            check(
                "motion.turn_sigma_deg",
                m.turn_sigma_deg,
                0.0,
                45.0,
                "in [0, 45] degrees",
            )?;
            check(
                "motion.odometry_sigma",
                m.odometry_sigma,
                0.0,
                1.0,
                "in [0, 1] m",
            )?;
            check(
                "motion.odometry_turn_sigma_deg",
                m.odometry_turn_sigma_deg,
                0.0,
                45.0,
                "in [0, 45] degrees",
            )?;
        }
        Ok(())
    }

    /// A one-line description for run summaries (`"none"` when off).
    pub fn describe(&self) -> String {
        if self.is_off() {
            return "none".into();
        }
        let mut parts = Vec::new();
        if let Some(d) = &self.depth {
            parts.push(format!(
                "depth sigma {} (missing beyond {} deg incidence, {} at random{})",
                d.sigma,
                d.grazing_deg,
                d.dropout,
                if d.max_range > 0.0 {
                    format!(", beyond {} m", d.max_range)
                } else {
                    String::new()
                }
            ));
        }
        if let Some(m) = &self.motion {
            parts.push(format!(
                "motion forward {} m, slip {} m, heading {} deg; odometry {} m, {} deg per step",
                m.forward_sigma,
                m.lateral_sigma,
                m.turn_sigma_deg,
                m.odometry_sigma,
                m.odometry_turn_sigma_deg
            ));
        }
        format!("{}; seed {}", parts.join("; "), self.seed)
    }

    /// The stream of an episode that starts at `(x, y, yaw)`.
    pub fn episode_rng(&self, x: f32, y: f32, yaw: f32) -> Rng {
        let key = (u64::from(x.to_bits()) << 32 | u64::from(y.to_bits()))
            ^ u64::from(yaw.to_bits()).rotate_left(17);
        Rng::derive(self.seed ^ 0x4E4F_4953_4500_0000, key)
    }
}

/// Applies depth noise to `depth` in place (see the module docs).
pub fn apply_depth_noise(
    depth: &mut DepthImage,
    camera: &CameraIntrinsics,
    noise: &DepthNoise,
    rng: &mut Rng,
) {
    let (w, h) = (depth.width, depth.height);
    if w == 0 || h == 0 {
        return;
    }
    let orig = depth.data.clone();
    let point = |u: usize, v: usize| {
        let d = orig[v * w + u];
        (d > 0.0).then(|| camera.unproject(u as f32, v as f32, d))
    };
    let cos_max = noise.grazing_deg.to_radians().cos();
    let range = if noise.max_range > 0.0 {
        noise.max_range
    } else {
        f32::INFINITY
    };
    for v in 0..h {
        for u in 0..w {
            let k = v * w + u;
            let d = orig[k];
            let drop = rng.chance(noise.dropout);
            let n = rng.normal();
            if d <= 0.0 {
                continue;
            }
            if drop || d > range {
                depth.data[k] = 0.0;
                continue;
            }
            // Incidence from the neighbours' points (forward or backward
            // differences where the image ends or a neighbour is missing).
            let p = camera.unproject(u as f32, v as f32, d);
            let du = if u + 1 < w {
                point(u + 1, v).map(|q| q - p)
            } else {
                None
            }
            .or_else(|| {
                if u > 0 {
                    point(u - 1, v).map(|q| p - q)
                } else {
                    None
                }
            });
            let dv = if v + 1 < h {
                point(u, v + 1).map(|q| q - p)
            } else {
                None
            }
            .or_else(|| {
                if v > 0 {
                    point(u, v - 1).map(|q| p - q)
                } else {
                    None
                }
            });
            if let (Some(a), Some(b)) = (du, dv) {
                let nrm = a.cross(b);
                let len = nrm.length() * p.length();
                if len > 1e-12 && (nrm.dot(p).abs() / len) < cos_max {
                    depth.data[k] = 0.0;
                    continue;
                }
            }
            depth.data[k] = (d * (1.0 + noise.sigma * n)).max(0.0);
        }
    }
}
