//! The noise flags shared by `eval`, `collect`, `collect-active`,
//! `map-eval` and `render` (off by default, as in the paper).

use anyhow::Result;
use l2m_world::noise::{DepthNoise, MotionNoise, Noise};

/// Sensor and motion noise of the simulator (`l2m_world::noise`).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct NoiseArgs {
    /// Depth noise: multiplicative Gaussian with this standard deviation
    /// (0.03 is a good Kinect-like value), with returns missing beyond 80
    /// degrees of incidence and 0.5 % at random. Off by default.
    #[arg(long, value_name = "SIGMA")]
    pub depth_noise: Option<f32>,
    /// Actuation noise with the pose from noisy odometry, scaled (1:
    /// LoCoBot-like, forward 0.025 m, slip 0.01 m, heading 1.5 degrees per
    /// action; odometry 0.01 m and 0.5 degrees per step). Off by default.
    #[arg(long, value_name = "SCALE")]
    pub motion_noise: Option<f32>,
    /// Seed of the noise streams (each episode's stream also depends on its
    /// start, so results do not depend on the thread count).
    #[arg(long, default_value_t = 0)]
    pub noise_seed: u64,
}

impl NoiseArgs {
    /// The settings, checked.
    pub fn noise(&self) -> Result<Noise> {
        if let Some(s) = self.motion_noise
            && !(s.is_finite() && s >= 0.0)
        {
            anyhow::bail!("--motion-noise must be a finite scale >= 0, got {s}");
        }
        let n = Noise {
            depth: self.depth_noise.map(DepthNoise::with_sigma),
            motion: self.motion_noise.map(MotionNoise::scaled),
            seed: self.noise_seed,
        };
        n.validate()
            .map_err(|e| anyhow::anyhow!("--depth-noise / --motion-noise: {e}"))?;
        Ok(n)
    }
}
