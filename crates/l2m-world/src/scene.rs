//! The scene model and its JSON file format (documented in `docs/formats.md`).
//!
//! A scene is a single-floor house: axis-aligned rectangular rooms joined by
//! doors, and a flat list of solids. Every solid is an oriented box (a
//! rotation about `z` only) with its semantic class and the instance id of
//! the object it belongs to; an object (a chair, a wall segment) is one or
//! more boxes sharing an instance id. The floor (`z = 0`, free-space) spans the
//! rooms and door openings; the ceiling at `ceiling_height` is free-space too
//! (mpcat40 `ceiling` maps to free-space, quirk Q18). Outside the house is void.

use glam::{Vec2, Vec3};
use l2m_core::SemanticClass;
use serde::{Deserialize, Serialize};

/// Version written into every scene file.
pub const SCENE_FORMAT_VERSION: u32 = 1;

/// Room kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoomKind {
    /// Bed, nightstands, wardrobe.
    Bedroom,
    /// Sofa facing a TV, fireplace.
    LivingRoom,
    /// Counters, cabinets, appliances along walls.
    Kitchen,
    /// Toilet, sink, bathtub or shower.
    Bathroom,
    /// Table with chairs.
    DiningRoom,
    /// Corridor.
    Hallway,
    /// Desk, chair, shelves.
    Office,
}

impl RoomKind {
    /// All kinds.
    pub const ALL: [RoomKind; 7] = [
        Self::Bedroom,
        Self::LivingRoom,
        Self::Kitchen,
        Self::Bathroom,
        Self::DiningRoom,
        Self::Hallway,
        Self::Office,
    ];
}

/// A rectangular room (interior floor area, inside the walls).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// Room id, unique in the scene.
    pub id: u32,
    /// Kind.
    pub kind: RoomKind,
    /// South-west interior corner `[x, y]`, metres.
    pub min: [f32; 2],
    /// North-east interior corner `[x, y]`, metres.
    pub max: [f32; 2],
}

impl Room {
    /// South-west corner.
    pub fn min(&self) -> Vec2 {
        Vec2::from(self.min)
    }
    /// North-east corner.
    pub fn max(&self) -> Vec2 {
        Vec2::from(self.max)
    }
    /// True if the floor point is inside the room's interior.
    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.min[0] && p.x <= self.max[0] && p.y >= self.min[1] && p.y <= self.max[1]
    }
}

/// A door opening in a wall between two rooms (or a room and a hallway).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Door {
    /// Door id, unique in the scene.
    pub id: u32,
    /// The two rooms it joins.
    pub rooms: [u32; 2],
    /// Centre of the opening on the floor, `[x, y]`, metres.
    pub center: [f32; 2],
    /// Clear width of the opening, metres.
    pub width: f32,
    /// Wall thickness crossed by the opening, metres.
    pub depth: f32,
    /// Direction along the wall, radians (0: the wall runs along `x`).
    pub yaw: f32,
}

/// One oriented box.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Solid {
    /// Box centre `[x, y, z]`, metres (z up, floor at 0).
    pub center: [f32; 3],
    /// Half extents along the box's own axes `[x, y, z]`, metres.
    pub half_extents: [f32; 3],
    /// Rotation about `z`, radians.
    pub yaw: f32,
    /// Semantic class.
    pub class: SemanticClass,
    /// Instance id of the object this box belongs to.
    pub instance: u32,
}

impl Solid {
    /// Centre.
    pub fn center(&self) -> Vec3 {
        Vec3::from(self.center)
    }
    /// Half extents.
    pub fn half_extents(&self) -> Vec3 {
        Vec3::from(self.half_extents)
    }
    /// Bottom and top heights.
    pub fn z_range(&self) -> (f32, f32) {
        (
            self.center[2] - self.half_extents[2],
            self.center[2] + self.half_extents[2],
        )
    }
    /// The four floor-plan corners, counter-clockwise.
    pub fn footprint(&self) -> [Vec2; 4] {
        let (s, c) = self.yaw.sin_cos();
        let ax = Vec2::new(c, s) * self.half_extents[0];
        let ay = Vec2::new(-s, c) * self.half_extents[1];
        let o = Vec2::new(self.center[0], self.center[1]);
        [o - ax - ay, o + ax - ay, o + ax + ay, o - ax + ay]
    }
}

/// An object instance: what a group of solids with one id is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Instance {
    /// Instance id (the `instance` of its solids).
    pub id: u32,
    /// Semantic class.
    pub class: SemanticClass,
    /// The room it stands in, if any (walls have none).
    pub room: Option<u32>,
}

/// A house.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Format version ([`SCENE_FORMAT_VERSION`]).
    pub format_version: u32,
    /// Scene id (for example `"val_003"`); used as `scene_id` in episodes.
    pub name: String,
    /// Seed the house was generated from.
    pub seed: u64,
    /// Ceiling height, metres.
    pub ceiling_height: f32,
    /// Rooms.
    pub rooms: Vec<Room>,
    /// Doors.
    pub doors: Vec<Door>,
    /// Object instances.
    pub instances: Vec<Instance>,
    /// Every solid.
    pub solids: Vec<Solid>,
}

/// Errors reading or validating a scene.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The JSON is malformed or a field has the wrong type.
    #[error("{path}: invalid scene JSON: {message}")]
    Parse {
        /// File.
        path: String,
        /// serde's message, naming the field, line and column.
        message: String,
    },
    /// A field has an impossible value.
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        /// File (or `<memory>`).
        path: String,
        /// JSON path of the field, e.g. `solids[12].half_extents`.
        field: String,
        /// What was expected.
        message: String,
    },
}
