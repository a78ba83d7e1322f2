//! The one shortest-path replay: a [`Trajectory`] (a start pose and its
//! actions) driven in a simulator frame by frame. Offline collection stores
//! frames of a replay; map evaluation scores them.

use l2m_core::{Action, EnvError, Environment, Observation};
use l2m_world::env::SimEnv;

use crate::sequence::Trajectory;

/// A trajectory being replayed in a simulator. Frame 0 is the observation
/// at the start; frame `i > 0` the one after the trajectory's action
/// `i - 1`. The replay ends before STOP (the final action takes no
/// observation).
pub struct Replay<'a> {
    env: &'a mut SimEnv,
    actions: &'a [Action],
    taken: usize,
    collisions: usize,
}

impl<'a> Replay<'a> {
    /// Resets `env` to the trajectory's start and returns frame 0 (with the
    /// semantic labels when `semantic`).
    pub fn start(
        env: &'a mut SimEnv,
        traj: &'a Trajectory,
        semantic: bool,
    ) -> Result<(Self, Observation), EnvError> {
        env.set_semantic(semantic);
        let obs = env.reset(traj.start)?;
        Ok((
            Self {
                env,
                actions: &traj.actions,
                taken: 0,
                collisions: 0,
            },
            obs,
        ))
    }

    /// The number of frames of `traj`: one at the start, one after each
    /// action before STOP.
    pub fn frames(traj: &Trajectory) -> usize {
        1 + traj
            .actions
            .iter()
            .take_while(|&&a| a != Action::Stop)
            .count()
    }

    /// Takes the next action and returns the next frame (with the semantic
    /// labels when `semantic`); `None` when the trajectory has no frame
    /// left (the next action is STOP, or there is none).
    pub fn advance(&mut self, semantic: bool) -> Result<Option<Observation>, EnvError> {
        let Some(&a) = self.actions.get(self.taken) else {
            return Ok(None);
        };
        if a == Action::Stop {
            return Ok(None);
        }
        if self.env.step(a)?.collided {
            self.collisions += 1;
        }
        self.taken += 1;
        self.env.set_semantic(semantic);
        self.env.observe().map(Some)
    }

    /// Forward moves blocked so far (0 for a path made with the same agent
    /// and collision model).
    pub fn collisions(&self) -> usize {
        self.collisions
    }

    /// The simulator.
    pub fn env(&self) -> &SimEnv {
        self.env
    }
}
