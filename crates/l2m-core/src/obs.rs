//! Observations, actions and step outcomes.

use serde::{Deserialize, Serialize};

use crate::geometry::Pose2;
use crate::image::{DepthImage, LabelImage, RgbImage};

/// The four discrete actions, with the reference action ids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
#[repr(u8)]
pub enum Action {
    /// End the episode.
    Stop = 0,
    /// Move 0.25 m forward (by default).
    MoveForward = 1,
    /// Turn 10 degrees counter-clockwise (by default).
    TurnLeft = 2,
    /// Turn 10 degrees clockwise (by default).
    TurnRight = 3,
}

impl Action {
    /// All actions by id.
    pub const ALL: [Action; 4] = [
        Self::Stop,
        Self::MoveForward,
        Self::TurnLeft,
        Self::TurnRight,
    ];

    /// The action id (0 STOP, 1 MOVE_FORWARD, 2 TURN_LEFT, 3 TURN_RIGHT).
    pub fn id(self) -> u8 {
        self as u8
    }

    /// The action with this id.
    pub fn from_id(id: u8) -> Option<Self> {
        Self::ALL.get(id as usize).copied()
    }
}

/// What the agent senses at one step.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// RGB, 3 channels.
    pub rgb: RgbImage,
    /// Planar depth, metres, 1 channel; 0 where nothing is within range.
    pub depth: DepthImage,
    /// Ground-truth semantic labels (27 classes), if the sensor is on.
    pub semantic: Option<LabelImage>,
    /// The agent's pose (ground truth, noise-free as in the reference).
    pub pose: Pose2,
}

/// What one action did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepOutcome {
    /// The pose after the action.
    pub pose: Pose2,
    /// True if a forward move was blocked (the agent did not move).
    pub collided: bool,
    /// True once STOP has been called.
    pub stopped: bool,
}
