//! A toy world for the runner tests: an open square room, a single goal view
//! point, geodesic = Euclidean.
#![allow(dead_code)]

use glam::Vec2;
use l2m_core::{
    Action, CameraIntrinsics, EnvError, Environment, GoalCategory, Image, Observation, Oracle,
    Pose2, Rng, StepOutcome,
};
use l2m_runner::{Agent, EpisodeSpec};

/// A square room `[0, size]^2`; forward 0.25 m, turns 10 degrees; a forward
/// step that would leave the room is blocked.
pub struct ToyEnv {
    pub pose: Pose2,
    pub size: f32,
    pub running: bool,
}

impl ToyEnv {
    pub fn new(size: f32) -> Self {
        Self {
            pose: Pose2::default(),
            size,
            running: false,
        }
    }
    fn obs(&self) -> Observation {
        Observation {
            rgb: Image::new(1, 1, 3, 0),
            depth: Image::new(1, 1, 1, 0.0),
            semantic: None,
            pose: self.pose,
        }
    }
}

impl Environment for ToyEnv {
    fn camera(&self) -> CameraIntrinsics {
        CameraIntrinsics::default()
    }
    fn reset(&mut self, start: Pose2) -> Result<Observation, EnvError> {
        self.pose = start;
        self.running = true;
        Ok(self.obs())
    }
    fn step(&mut self, action: Action) -> Result<StepOutcome, EnvError> {
        if !self.running {
            return Err(EnvError::NotRunning("toy".into()));
        }
        let mut collided = false;
        let p = self.pose;
        match action {
            Action::Stop => self.running = false,
            Action::TurnLeft => self.pose = Pose2::new(p.x, p.y, p.yaw + 10f32.to_radians()),
            Action::TurnRight => self.pose = Pose2::new(p.x, p.y, p.yaw - 10f32.to_radians()),
            Action::MoveForward => {
                let q = p.position() + p.forward() * 0.25;
                if q.x < 0.0 || q.y < 0.0 || q.x > self.size || q.y > self.size {
                    collided = true;
                } else {
                    self.pose = Pose2::new(q.x, q.y, p.yaw);
                }
            }
        }
        Ok(StepOutcome {
            pose: self.pose,
            collided,
            stopped: action == Action::Stop,
        })
    }
    fn observe(&mut self) -> Result<Observation, EnvError> {
        if !self.running {
            return Err(EnvError::NotRunning("toy".into()));
        }
        Ok(self.obs())
    }
    fn pose(&self) -> Pose2 {
        self.pose
    }
}

/// One goal view point on an open plane.
pub struct ToyOracle {
    pub goal: Vec2,
    pub success: f32,
}

impl Oracle for ToyOracle {
    fn distance_to_goal(&self, p: Vec2) -> Option<f32> {
        Some(p.distance(self.goal))
    }
    fn geodesic(&self, from: Vec2, to: Vec2) -> Option<f32> {
        Some(from.distance(to))
    }
    fn shortest_path_action(&self, _pose: &Pose2, _goal: Vec2) -> Option<Action> {
        None
    }
    fn success_distance(&self) -> f32 {
        self.success
    }
}

/// Plays a fixed action list, then repeats its last action.
pub struct Scripted {
    pub actions: Vec<Action>,
    pub next: usize,
    pub notified: usize,
}

impl Scripted {
    pub fn new(actions: Vec<Action>) -> Self {
        Self {
            actions,
            next: 0,
            notified: 0,
        }
    }
}

impl Agent for Scripted {
    fn reset(&mut self, _obs: &Observation, _target: GoalCategory, _seed: u64) {
        self.next = 0;
    }
    fn act(&mut self, _obs: &Observation) -> Action {
        let a = self.actions[self.next.min(self.actions.len() - 1)];
        self.next += 1;
        a
    }
    fn notify(&mut self, _outcome: &StepOutcome) {
        self.notified += 1;
    }
}

/// Heads for a known goal with seeded random detours; stops within 0.3 m.
pub struct Noisy {
    pub goal: Vec2,
    pub rng: Rng,
    pub pose: Pose2,
}

impl Agent for Noisy {
    fn reset(&mut self, obs: &Observation, _target: GoalCategory, seed: u64) {
        self.rng = Rng::new(seed);
        self.pose = obs.pose;
    }
    fn act(&mut self, obs: &Observation) -> Action {
        self.pose = obs.pose;
        let d = self.goal - self.pose.position();
        if d.length() < 0.3 {
            return Action::Stop;
        }
        if self.rng.chance(0.3) {
            return [Action::MoveForward, Action::TurnLeft, Action::TurnRight][self.rng.below(3)];
        }
        let delta = l2m_core::wrap_angle(d.y.atan2(d.x) - self.pose.yaw);
        if delta > 0.09 {
            Action::TurnLeft
        } else if delta < -0.09 {
            Action::TurnRight
        } else {
            Action::MoveForward
        }
    }
}

pub fn spec(
    id: &str,
    category: GoalCategory,
    difficulty: &str,
    start: Pose2,
    d0: f32,
) -> EpisodeSpec {
    EpisodeSpec {
        id: id.into(),
        scene: "toy".into(),
        category,
        difficulty: difficulty.into(),
        start,
        geodesic_distance: d0,
    }
}
