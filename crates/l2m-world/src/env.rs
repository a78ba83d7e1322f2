//! The simulator as an [`l2m_core::Environment`].
//!
//! [`SimEnv`] owns a scene, its [`Renderer`] and its [`CollisionWorld`].
//! `reset(start)` places the agent (failing with
//! [`EnvError::InvalidStart`] where the agent does not fit), `step` applies
//! one action with the collision rules of [`crate::agent`], and `observe`
//! renders RGB, planar depth and, unless disabled, semantic labels at the
//! current pose. The camera's own `camera_height` is the one rendered; the
//! agent configuration's `camera_height` is used only by
//! [`AgentConfig::camera`]. After `STOP` the episode is over: `step` and
//! `observe` return [`EnvError::NotRunning`] until the next `reset`.
//!
//! With [`SimEnv::with_noise`] the simulator applies sensor and motion
//! noise ([`crate::noise`]): `step` moves the true pose with actuation
//! errors (what [`Environment::pose`] and [`StepOutcome::pose`] report, for
//! metrics), while every [`Observation::pose`] is the odometry estimate the
//! agent would have.

use l2m_core::{Action, CameraIntrinsics, EnvError, Environment, Observation, Pose2, StepOutcome};

use l2m_core::Rng;

use crate::agent::{AgentConfig, CollisionWorld};
use crate::noise::{Noise, apply_depth_noise};
use crate::render::{RenderOptions, Renderer};
use crate::scene::Scene;

/// Episode state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    Idle,
    Running,
    Stopped,
}

/// The procedural-house simulator.
#[derive(Clone, Debug)]
pub struct SimEnv {
    scene: Scene,
    camera: CameraIntrinsics,
    agent: AgentConfig,
    renderer: Renderer,
    collision: CollisionWorld,
    options: RenderOptions,
    pose: Pose2,
    state: State,
    steps: usize,
    collisions: usize,
    noise: Noise,
    rng: Rng,
    /// The odometry estimate (equal to `pose` without motion noise).
    estimate: Pose2,
}

impl SimEnv {
    /// A simulator over `scene` with the given camera and agent; the
    /// semantic sensor is on.
    pub fn new(scene: Scene, camera: CameraIntrinsics, agent: AgentConfig) -> Self {
        let renderer = Renderer::new(&scene);
        let collision = CollisionWorld::new(&scene, &agent);
        Self {
            scene,
            camera,
            agent,
            renderer,
            collision,
            options: RenderOptions::default(),
            pose: Pose2::default(),
            state: State::Idle,
            steps: 0,
            collisions: 0,
            noise: Noise::default(),
            rng: Rng::new(0),
            estimate: Pose2::default(),
        }
    }

    /// Applies sensor and motion noise (builder style; see [`crate::noise`]).
    pub fn with_noise(mut self, noise: Noise) -> Self {
        self.noise = noise;
        self
    }

    /// The noise applied.
    pub fn noise(&self) -> &Noise {
        &self.noise
    }

    /// The agent's pose estimate (the true pose without motion noise).
    pub fn estimate(&self) -> Pose2 {
        self.estimate
    }

    /// Turns the semantic sensor on or off (builder style).
    pub fn with_semantic(mut self, on: bool) -> Self {
        self.options.semantic = on;
        self
    }

    /// Turns the semantic sensor on or off.
    pub fn set_semantic(&mut self, on: bool) {
        self.options.semantic = on;
    }

    /// Sets the number of render threads (0: all available cores).
    pub fn set_render_threads(&mut self, threads: usize) {
        self.options.threads = threads;
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The agent configuration.
    pub fn agent(&self) -> &AgentConfig {
        &self.agent
    }

    /// The collision world.
    pub fn collision(&self) -> &CollisionWorld {
        &self.collision
    }

    /// The renderer.
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// Actions executed since the last reset (STOP included).
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Blocked forward moves since the last reset.
    pub fn collisions(&self) -> usize {
        self.collisions
    }

    /// True between a successful reset and STOP.
    pub fn is_running(&self) -> bool {
        self.state == State::Running
    }

    fn render_now(&mut self) -> Observation {
        let mut obs = self
            .renderer
            .render(&self.pose, &self.camera, &self.options);
        if let Some(d) = &self.noise.depth {
            apply_depth_noise(&mut obs.depth, &self.camera, d, &mut self.rng);
        }
        obs.pose = self.estimate;
        obs
    }
}

impl Environment for SimEnv {
    fn camera(&self) -> CameraIntrinsics {
        self.camera
    }

    fn reset(&mut self, start: Pose2) -> Result<Observation, EnvError> {
        let p = start.position();
        if !p.is_finite() || !start.yaw.is_finite() {
            return Err(EnvError::InvalidStart {
                x: start.x,
                y: start.y,
                reason: "position or yaw is not finite".into(),
            });
        }
        if !self.collision.on_floor(p) {
            return Err(EnvError::InvalidStart {
                x: start.x,
                y: start.y,
                reason: format!(
                    "not on the floor of scene `{}` (outside every room and door)",
                    self.scene.name
                ),
            });
        }
        if !self.collision.clear(p) {
            return Err(EnvError::InvalidStart {
                x: start.x,
                y: start.y,
                reason: format!(
                    "the agent's disc of radius {} m overlaps a solid in scene `{}`",
                    self.agent.radius, self.scene.name
                ),
            });
        }
        self.pose = Pose2::new(start.x, start.y, start.yaw);
        self.estimate = self.pose;
        self.rng = self.noise.episode_rng(start.x, start.y, start.yaw);
        self.state = State::Running;
        self.steps = 0;
        self.collisions = 0;
        Ok(self.render_now())
    }

    fn step(&mut self, action: Action) -> Result<StepOutcome, EnvError> {
        match self.state {
            State::Idle => return Err(EnvError::NotRunning("step called before reset".into())),
            State::Stopped => {
                return Err(EnvError::NotRunning("step called after STOP".into()));
            }
            State::Running => {}
        }
        let (pose, collided) = match self.noise.motion {
            None => self.collision.step(self.pose, action),
            Some(m) => {
                let df = m.forward_sigma * self.rng.normal();
                let dl = m.lateral_sigma * self.rng.normal();
                let dyaw = m.turn_sigma_deg.to_radians() * self.rng.normal();
                self.collision
                    .step_with_error(self.pose, action, df, dl, dyaw)
            }
        };
        self.estimate = match self.noise.motion {
            None => pose,
            Some(m) => {
                // The true motion in the old true frame, plus odometry error,
                // applied in the old estimate's frame.
                let d = pose.position() - self.pose.position();
                let (f, r) = (d.dot(self.pose.forward()), d.dot(self.pose.right()));
                let f = f + m.odometry_sigma * self.rng.normal();
                let r = r + m.odometry_sigma * self.rng.normal();
                let dyaw = l2m_core::wrap_angle(pose.yaw - self.pose.yaw)
                    + m.odometry_turn_sigma_deg.to_radians() * self.rng.normal();
                let e = self.estimate;
                let p = e.position() + e.forward() * f + e.right() * r;
                Pose2::new(p.x, p.y, e.yaw + dyaw)
            }
        };
        self.pose = pose;
        self.steps += 1;
        if collided {
            self.collisions += 1;
        }
        let stopped = action == Action::Stop;
        if stopped {
            self.state = State::Stopped;
        }
        Ok(StepOutcome {
            pose,
            collided,
            stopped,
        })
    }

    fn observe(&mut self) -> Result<Observation, EnvError> {
        match self.state {
            State::Idle => Err(EnvError::NotRunning("observe called before reset".into())),
            State::Stopped => Err(EnvError::NotRunning("observe called after STOP".into())),
            State::Running => Ok(self.render_now()),
        }
    }

    fn pose(&self) -> Pose2 {
        self.pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RoomKind;
    use crate::scene::SceneBuilder;
    use l2m_core::SemanticClass;

    fn env() -> SimEnv {
        let scene = SceneBuilder::new("env")
            .ceiling_height(2.5)
            .room(RoomKind::Bedroom, [0.0, 0.0], [4.0, 3.0])
            .walls(0.1)
            .solid(SemanticClass::Bed, [3.0, 1.5, 0.3], [0.6, 0.9, 0.3], 0.0)
            .build();
        let cam = CameraIntrinsics::default().with_size(32, 24);
        SimEnv::new(scene, cam, AgentConfig::default())
    }

    #[test]
    fn reset_rejects_bad_starts() {
        let mut e = env();
        for (x, y, why) in [
            (-1.0, 1.0, "floor"),
            (3.0, 1.5, "overlaps"),
            (0.1, 1.5, "overlaps"),
        ] {
            match e.reset(Pose2::new(x, y, 0.0)) {
                Err(EnvError::InvalidStart { reason, .. }) => {
                    assert!(reason.contains(why), "{reason}")
                }
                other => panic!("({x}, {y}) accepted: {other:?}"),
            }
        }
        assert!(!e.is_running());
        assert!(matches!(
            e.step(Action::MoveForward),
            Err(EnvError::NotRunning(_))
        ));
        assert!(matches!(e.observe(), Err(EnvError::NotRunning(_))));
    }

    #[test]
    fn episode_counts_collisions_and_stops() {
        let mut e = env();
        let o = e.reset(Pose2::new(0.5, 1.5, 0.0)).unwrap();
        assert_eq!((o.rgb.width, o.rgb.height), (32, 24));
        assert!(o.semantic.is_some());
        assert_eq!(o.pose, Pose2::new(0.5, 1.5, 0.0));
        // The bed's west face is at x = 2.4: the agent can reach x <= 2.22.
        let mut moved = 0;
        for _ in 0..10 {
            let out = e.step(Action::MoveForward).unwrap();
            if !out.collided {
                moved += 1;
            }
        }
        // 0.5 + 0.25 * 6 = 2.0; 2.25 would be 0.15 m from the bed.
        assert_eq!(moved, 6);
        assert!((e.pose().x - 2.0).abs() < 1e-5);
        assert_eq!(e.collisions(), 4);
        assert_eq!(e.steps(), 10);
        let t = e.step(Action::TurnLeft).unwrap();
        assert!(!t.collided && !t.stopped);
        assert!((t.pose.yaw - 10f32.to_radians()).abs() < 1e-6);
        let obs = e.observe().unwrap();
        assert_eq!(obs.pose, e.pose());
        let s = e.step(Action::Stop).unwrap();
        assert!(s.stopped);
        assert!(matches!(
            e.step(Action::TurnLeft),
            Err(EnvError::NotRunning(_))
        ));
        // A new reset clears the counters.
        e.reset(Pose2::new(1.0, 1.0, 1.0)).unwrap();
        assert_eq!((e.steps(), e.collisions()), (0, 0));
    }

    #[test]
    fn noise_is_seeded_and_the_estimate_drifts() {
        use crate::noise::{DepthNoise, MotionNoise, Noise};
        let noise = Noise {
            depth: Some(DepthNoise::with_sigma(0.05)),
            motion: Some(MotionNoise::scaled(1.0)),
            seed: 7,
        };
        let run = |noise: Noise| {
            let mut e = env().with_noise(noise);
            let mut obs = vec![e.reset(Pose2::new(0.5, 1.5, 0.3)).unwrap()];
            for a in [
                Action::MoveForward,
                Action::TurnLeft,
                Action::MoveForward,
                Action::MoveForward,
            ] {
                e.step(a).unwrap();
                obs.push(e.observe().unwrap());
            }
            (obs, e.pose(), e.estimate())
        };
        let (a, pa, ea) = run(noise);
        let (b, pb, eb) = run(noise);
        assert_eq!(pa, pb);
        assert_eq!(ea, eb);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.depth.data, y.depth.data);
            assert_eq!(x.pose, y.pose);
        }
        // The estimate is what the agent sees, and it is not the truth.
        assert_eq!(a.last().unwrap().pose, ea);
        assert!(
            pa.position().distance(ea.position()) > 1e-4,
            "{pa:?} {ea:?}"
        );
        // Another seed, other noise.
        let (_, pc, _) = run(Noise { seed: 8, ..noise });
        assert_ne!(pa, pc);
        // Off: exactly the noiseless simulator.
        let (o, po, eo) = run(Noise::default());
        let mut e = env();
        let first = e.reset(Pose2::new(0.5, 1.5, 0.3)).unwrap();
        assert_eq!(first.depth.data, o[0].depth.data);
        assert_eq!(po, eo);
        // Noise changes the depth a little, and drops some returns.
        let clean = &o[0].depth.data;
        let noisy = &a[0].depth.data;
        let both: Vec<(f32, f32)> = clean
            .iter()
            .zip(noisy)
            .filter(|(c, n)| **c > 0.0 && **n > 0.0)
            .map(|(c, n)| (*c, *n))
            .collect();
        let rel: f32 =
            both.iter().map(|(c, n)| ((n - c) / c).powi(2)).sum::<f32>() / both.len() as f32;
        assert!(
            (0.02..0.08).contains(&rel.sqrt()),
            "relative noise {}",
            rel.sqrt()
        );
        let dropped = clean
            .iter()
            .zip(noisy)
            .filter(|(c, n)| **c > 0.0 && **n == 0.0)
            .count();
        assert!(dropped > 0);
    }

    #[test]
    fn bad_noise_is_named() {
        use crate::noise::{DepthNoise, Noise};
        let n = Noise {
            depth: Some(DepthNoise {
                dropout: 2.0,
                ..DepthNoise::with_sigma(0.1)
            }),
            ..Noise::default()
        };
        let e = n.validate().unwrap_err();
        assert_eq!(e.field, "depth.dropout");
        assert!(Noise::default().validate().is_ok());
        assert_eq!(Noise::default().describe(), "none");
    }

    #[test]
    fn semantic_sensor_can_be_disabled() {
        let mut e = env().with_semantic(false);
        let o = e.reset(Pose2::new(1.0, 1.5, 0.0)).unwrap();
        assert!(o.semantic.is_none());
        // The bed straight ahead still shows in depth: 1.4 m to its face.
        let d = o.depth.pixel(16, 23)[0];
        assert!(d > 0.0 && d <= 1.4 + 1e-4, "depth {d}");
        e.set_semantic(true);
        assert!(e.observe().unwrap().semantic.is_some());
    }
}
