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

use l2m_core::{Action, CameraIntrinsics, EnvError, Environment, Observation, Pose2, StepOutcome};

use crate::agent::{AgentConfig, CollisionWorld};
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
        }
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

    fn render_now(&self) -> Observation {
        self.renderer
            .render(&self.pose, &self.camera, &self.options)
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
        let (pose, collided) = self.collision.step(self.pose, action);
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
