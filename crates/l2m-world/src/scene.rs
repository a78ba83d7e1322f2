//! The scene model and its JSON file format (documented in `docs/formats.md`).
//!
//! A scene is a single-floor house: axis-aligned rectangular rooms joined by
//! doors, and a flat list of solids. Every solid is an oriented box (a
//! rotation about `z` only) with its semantic class and the instance id of
//! the object it belongs to; an object (a chair, a wall segment) is one or
//! more boxes sharing an instance id. The floor (`z = 0`, free-space) spans the
//! rooms and door openings; the ceiling at `ceiling_height` is free-space too
//! (mpcat40 `ceiling` maps to free-space, quirk Q18). Outside the house is void.

use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::path::Path;

use glam::{Vec2, Vec3};
use l2m_core::{GoalCategory, SemanticClass};
use serde::{Deserialize, Serialize};

/// Version of scene files without appearance data (world v1's houses and
/// hand-built scenes).
pub const SCENE_FORMAT_VERSION: u32 = 1;
/// Version of scene files that carry the world-v2 fields: rooms made of
/// several rectangles (`parts`), a material library (`materials`,
/// `solids[].material`, `rooms[].floor_material`) and lighting (`lighting`,
/// `rooms[].ambient`). Readers accept both versions.
pub const SCENE_FORMAT_VERSION_2: u32 = 2;

/// Room kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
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

/// A room: a rectangle `min..max`, or, when `parts` is not empty, the union
/// of the rectangles in `parts` (an L- or T-shaped room) with `min..max`
/// their bounding box.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// Room id, unique in the scene.
    pub id: u32,
    /// Kind.
    pub kind: RoomKind,
    /// South-west corner `[x, y]`, metres (of the bounding box when the room
    /// has parts).
    pub min: [f32; 2],
    /// North-east corner `[x, y]`, metres.
    pub max: [f32; 2],
    /// The room's floor as axis-aligned rectangles `[x0, y0, x1, y1]` that
    /// do not overlap (they may share edges); empty: the room is `min..max`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub parts: Vec<[f32; 4]>,
    /// Index into [`Scene::materials`] of the floor's material (format 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor_material: Option<u32>,
    /// Ambient light level of the room in `[0, 1]` (format 2, with
    /// [`Scene::lighting`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ambient: Option<f32>,
}

impl Room {
    /// A rectangular room with no appearance data.
    pub fn rect(id: u32, kind: RoomKind, min: [f32; 2], max: [f32; 2]) -> Room {
        Room {
            id,
            kind,
            min,
            max,
            parts: Vec::new(),
            floor_material: None,
            ambient: None,
        }
    }
    /// South-west corner.
    pub fn min(&self) -> Vec2 {
        Vec2::from(self.min)
    }
    /// North-east corner.
    pub fn max(&self) -> Vec2 {
        Vec2::from(self.max)
    }
    /// The room's floor rectangles `(south-west, north-east)`: its parts, or
    /// `min..max` when it has none.
    pub fn rects(&self) -> Vec<(Vec2, Vec2)> {
        if self.parts.is_empty() {
            vec![(self.min(), self.max())]
        } else {
            self.parts
                .iter()
                .map(|p| (Vec2::new(p[0], p[1]), Vec2::new(p[2], p[3])))
                .collect()
        }
    }
    /// Floor area, square metres (of the rectangles, walls not subtracted).
    pub fn area(&self) -> f32 {
        self.rects()
            .iter()
            .map(|(a, b)| (b.x - a.x) * (b.y - a.y))
            .sum()
    }
    /// True if the floor point is inside the room's interior.
    pub fn contains(&self, p: Vec2) -> bool {
        let inside =
            |a: [f32; 2], b: [f32; 2]| p.x >= a[0] && p.x <= b[0] && p.y >= a[1] && p.y <= b[1];
        if self.parts.is_empty() {
            inside(self.min, self.max)
        } else {
            self.parts
                .iter()
                .any(|q| inside([q[0], q[1]], [q[2], q[3]]))
        }
    }
}

/// Kinds of surface in the material library (world v2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaterialKind {
    /// Wood: grain along one axis.
    Wood,
    /// Woven fabric: fine grain.
    Fabric,
    /// Leather: soft mottling.
    Leather,
    /// Metal: smooth, bright highlights.
    Metal,
    /// Glazed ceramic: smooth.
    Ceramic,
    /// Painted surface: nearly flat.
    Painted,
    /// Stone: blotches.
    Stone,
    /// Glass (a dark, smooth screen or a pane).
    Glass,
    /// Leaves.
    Foliage,
}

impl MaterialKind {
    /// All kinds.
    pub const ALL: [MaterialKind; 9] = [
        Self::Wood,
        Self::Fabric,
        Self::Leather,
        Self::Metal,
        Self::Ceramic,
        Self::Painted,
        Self::Stone,
        Self::Glass,
        Self::Foliage,
    ];
}

/// One entry of a scene's material library.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Surface kind (chooses the procedural texture).
    pub kind: MaterialKind,
    /// Base colour, linear RGB in `[0, 1]`.
    pub colour: [f32; 3],
    /// Texture frequency, cycles per metre.
    pub frequency: f32,
    /// Texture contrast in `[0, 1]`.
    pub contrast: f32,
}

/// Scene-wide lighting (format 2): each room's ambient level plus one
/// directional light with Lambert shading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lighting {
    /// Unit direction towards the light, world frame (z up).
    pub direction: [f32; 3],
    /// Intensity of the directional light.
    pub intensity: f32,
    /// Ambient level where a hit is in no room.
    pub ambient: f32,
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
    /// Index into [`Scene::materials`] (format 2); `None`: the class's
    /// colour (format 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material: Option<u32>,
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
    /// Material library (format 2).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub materials: Vec<Material>,
    /// Lighting (format 2); `None`: the fixed lights of format 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lighting: Option<Lighting>,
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
    /// Writing the file failed.
    #[error(transparent)]
    Write(#[from] l2m_core::fsio::WriteError),
    /// The JSON is malformed or a field has the wrong type.
    #[error("{path}: invalid scene JSON at `{field}`: {message}")]
    Parse {
        /// File.
        path: String,
        /// JSON path of the offending field (`solids[3].center[1]`), `.` for
        /// the document itself.
        field: String,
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

/// The largest side of a scene's floor-plan bounding box, metres: the
/// navigable grid and the top-down maps are rasters of it at 5 cm, so a
/// bigger house would need gigabytes (a house of 250 m is 5 000 cells a
/// side).
pub const MAX_SCENE_EXTENT: f32 = 250.0;
/// The highest ceiling, metres.
pub const MAX_CEILING_HEIGHT: f32 = 20.0;
/// The most solids a scene may hold.
pub const MAX_SOLIDS: usize = 1_000_000;

/// The path used in errors for scenes that did not come from a file.
pub const MEMORY_PATH: &str = "<memory>";

/// Every value finite and in `lo..=hi`, or an error naming `field[k]`.
fn finite_in(path: &str, field: &str, v: &[f32], lo: f32, hi: f32) -> Result<(), SceneError> {
    for (k, x) in v.iter().enumerate() {
        if !(x.is_finite() && *x >= lo && *x <= hi) {
            let f = if v.len() == 1 {
                field.to_string()
            } else {
                format!("{field}[{k}]")
            };
            return Err(invalid(
                path,
                f,
                format!("must be finite and in [{lo}, {hi}], got {x}"),
            ));
        }
    }
    Ok(())
}

fn invalid(path: &str, field: impl Into<String>, message: impl Into<String>) -> SceneError {
    SceneError::Invalid {
        path: path.to_string(),
        field: field.into(),
        message: message.into(),
    }
}

impl Scene {
    /// Parses a scene from JSON text and validates it. `path` only names the
    /// source in errors.
    pub fn from_json_str(text: &str, path: &str) -> Result<Scene, SceneError> {
        let scene: Scene = crate::textio::parse_json(text).map_err(|e| SceneError::Parse {
            path: path.to_string(),
            field: e.field,
            message: e.message,
        })?;
        scene.validate_at(path)?;
        Ok(scene)
    }

    /// The scene as pretty-printed JSON (the layout of `docs/formats.md`).
    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(self).expect("a scene always serialises")
    }

    /// Reads and validates a scene file: gzip-compressed JSON (detected by
    /// its magic bytes, as `scene.json.gz` is written) or plain JSON.
    pub fn load(path: impl AsRef<Path>) -> Result<Scene, SceneError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        let io = |source| SceneError::Io {
            path: shown.clone(),
            source,
        };
        let text = crate::textio::read_text(path).map_err(io)?;
        Scene::from_json_str(&text, &shown)
    }

    /// Validates the scene and writes it atomically (a temporary file in the
    /// same folder, then a rename), gzip-compressed if the name ends in
    /// `.gz`. An existing file is never left half-written.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), SceneError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        self.validate_at(&shown)?;
        Ok(crate::textio::write_text(path, &self.to_json_string())?)
    }

    /// The floor plan fits [`MAX_SCENE_EXTENT`]; the error names the room
    /// or solid that lies farthest out.
    fn validate_extent(&self, path: &str) -> Result<(), SceneError> {
        let err = |field: String, msg: String| invalid(path, field, msg);
        let (lo, hi) = self.bounds();
        let ext = hi - lo;
        if ext.x > MAX_SCENE_EXTENT || ext.y > MAX_SCENE_EXTENT {
            // Name the room or solid that lies farthest out.
            let far = |p: Vec2| (p - (lo + hi) / 2.0).abs().max_element();
            let mut worst = ("rooms".to_string(), 0.0f32);
            for (i, r) in self.rooms.iter().enumerate() {
                for p in [r.min(), r.max()] {
                    if far(p) > worst.1 {
                        worst = (format!("rooms[{i}]"), far(p));
                    }
                }
            }
            for (i, s) in self.solids.iter().enumerate() {
                for p in s.footprint() {
                    if far(p) > worst.1 {
                        worst = (format!("solids[{i}]"), far(p));
                    }
                }
            }
            return Err(err(
                worst.0,
                format!(
                    "the scene spans {:.1} m x {:.1} m, more than the {MAX_SCENE_EXTENT} m a side a scene may span",
                    ext.x, ext.y
                ),
            ));
        }
        Ok(())
    }

    /// The format-2 material library and lighting.
    fn validate_appearance(&self, path: &str) -> Result<(), SceneError> {
        let err = |field: String, msg: String| invalid(path, field, msg);
        for (k, m) in self.materials.iter().enumerate() {
            finite_in(path, &format!("materials[{k}].colour"), &m.colour, 0.0, 1.0)?;
            finite_in(
                path,
                &format!("materials[{k}].frequency"),
                &[m.frequency],
                0.0,
                1000.0,
            )?;
            finite_in(
                path,
                &format!("materials[{k}].contrast"),
                &[m.contrast],
                0.0,
                1.0,
            )?;
        }
        if let Some(l) = &self.lighting {
            finite_in(path, "lighting.direction", &l.direction, -1.0, 1.0)?;
            let n = Vec3::from(l.direction).length();
            if (n - 1.0).abs() > 1e-3 {
                return Err(err(
                    "lighting.direction".into(),
                    format!("must be a unit vector, got length {n}"),
                ));
            }
            finite_in(path, "lighting.intensity", &[l.intensity], 0.0, 4.0)?;
            finite_in(path, "lighting.ambient", &[l.ambient], 0.0, 1.0)?;
        }
        Ok(())
    }

    /// `rooms[i].parts`: finite, ordered, inside the bounding box, disjoint.
    fn validate_parts(path: &str, i: usize, r: &Room) -> Result<(), SceneError> {
        let err = |field: String, msg: String| invalid(path, field, msg);
        for (j, q) in r.parts.iter().enumerate() {
            finite_in(path, &format!("rooms[{i}].parts[{j}]"), q, -1e6, 1e6)?;
            let tol = 1e-3;
            if q[0] >= q[2] || q[1] >= q[3] {
                return Err(err(
                    format!("rooms[{i}].parts[{j}]"),
                    format!("must be [x0, y0, x1, y1] with x0 < x1 and y0 < y1, got {q:?}"),
                ));
            }
            if q[0] < r.min[0] - tol
                || q[1] < r.min[1] - tol
                || q[2] > r.max[0] + tol
                || q[3] > r.max[1] + tol
            {
                return Err(err(
                    format!("rooms[{i}].parts[{j}]"),
                    format!(
                        "{q:?} lies outside the room's min..max {:?}..{:?}",
                        r.min, r.max
                    ),
                ));
            }
            for (k, o) in r.parts.iter().enumerate().take(j) {
                let ov = (q[2].min(o[2]) - q[0].max(o[0])).min(q[3].min(o[3]) - q[1].max(o[1]));
                if ov > tol {
                    return Err(err(
                        format!("rooms[{i}].parts[{j}]"),
                        format!("overlaps rooms[{i}].parts[{k}]"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Checks every field for impossible values (see `docs/formats.md`,
    /// "Validation"); the error names the field by its JSON path.
    pub fn validate(&self) -> Result<(), SceneError> {
        self.validate_at(MEMORY_PATH)
    }

    /// [`Scene::validate`], naming `path` as the source in errors.
    pub fn validate_at(&self, path: &str) -> Result<(), SceneError> {
        let err = |field: String, msg: String| invalid(path, field, msg);
        if self.format_version != SCENE_FORMAT_VERSION
            && self.format_version != SCENE_FORMAT_VERSION_2
        {
            return Err(err(
                "format_version".into(),
                format!(
                    "unsupported version {}, expected {SCENE_FORMAT_VERSION} or {SCENE_FORMAT_VERSION_2}",
                    self.format_version
                ),
            ));
        }
        if self.format_version == SCENE_FORMAT_VERSION
            && (!self.materials.is_empty() || self.lighting.is_some())
        {
            return Err(err(
                "format_version".into(),
                format!("materials and lighting need format_version {SCENE_FORMAT_VERSION_2}"),
            ));
        }
        self.validate_appearance(path)?;
        let n_mat = self.materials.len() as u32;
        let material_ok = |field: String, m: Option<u32>| match m {
            Some(m) if m >= n_mat => Err(err(
                field,
                format!("material {m} out of range: the scene has {n_mat} materials"),
            )),
            _ => Ok(()),
        };
        if self.name.trim().is_empty() {
            return Err(err("name".into(), "must not be empty".into()));
        }
        if !(self.ceiling_height.is_finite()
            && self.ceiling_height > 0.0
            && self.ceiling_height <= MAX_CEILING_HEIGHT)
        {
            return Err(err(
                "ceiling_height".into(),
                format!(
                    "must be finite, positive and at most {MAX_CEILING_HEIGHT} m, got {}",
                    self.ceiling_height
                ),
            ));
        }
        if self.solids.len() > MAX_SOLIDS {
            return Err(err(
                "solids".into(),
                format!("at most {MAX_SOLIDS} solids, got {}", self.solids.len()),
            ));
        }
        let finite = |field: String, v: &[f32]| -> Result<(), SceneError> {
            for (k, x) in v.iter().enumerate() {
                if !x.is_finite() {
                    return Err(err(
                        format!("{field}[{k}]"),
                        format!("must be finite, got {x}"),
                    ));
                }
            }
            Ok(())
        };
        let mut room_ids = HashSet::new();
        for (i, r) in self.rooms.iter().enumerate() {
            if !room_ids.insert(r.id) {
                return Err(err(
                    format!("rooms[{i}].id"),
                    format!("duplicate room id {}", r.id),
                ));
            }
            finite(format!("rooms[{i}].min"), &r.min)?;
            finite(format!("rooms[{i}].max"), &r.max)?;
            for k in 0..2 {
                if r.min[k] >= r.max[k] {
                    return Err(err(
                        format!("rooms[{i}].max[{k}]"),
                        format!("must exceed min[{k}] = {}, got {}", r.min[k], r.max[k]),
                    ));
                }
            }
            Self::validate_parts(path, i, r)?;
            material_ok(format!("rooms[{i}].floor_material"), r.floor_material)?;
            if let Some(a) = r.ambient {
                finite_in(path, &format!("rooms[{i}].ambient"), &[a], 0.0, 1.0)?;
            }
        }
        let mut door_ids = HashSet::new();
        for (i, d) in self.doors.iter().enumerate() {
            if !door_ids.insert(d.id) {
                return Err(err(
                    format!("doors[{i}].id"),
                    format!("duplicate door id {}", d.id),
                ));
            }
            for (k, r) in d.rooms.iter().enumerate() {
                if !room_ids.contains(r) {
                    return Err(err(
                        format!("doors[{i}].rooms[{k}]"),
                        format!("unknown room id {r}"),
                    ));
                }
            }
            if d.rooms[0] == d.rooms[1] {
                return Err(err(
                    format!("doors[{i}].rooms"),
                    format!(
                        "a door must join two different rooms, got {0} and {0}",
                        d.rooms[0]
                    ),
                ));
            }
            finite(format!("doors[{i}].center"), &d.center)?;
            for (name, v) in [("width", d.width), ("depth", d.depth)] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(err(
                        format!("doors[{i}].{name}"),
                        format!("must be finite and positive, got {v}"),
                    ));
                }
            }
            finite(format!("doors[{i}].yaw"), &[d.yaw]).map_err(|_| {
                err(
                    format!("doors[{i}].yaw"),
                    format!("must be finite, got {}", d.yaw),
                )
            })?;
        }
        let mut instances = BTreeMap::new();
        for (i, inst) in self.instances.iter().enumerate() {
            if instances.insert(inst.id, (i, inst.class)).is_some() {
                return Err(err(
                    format!("instances[{i}].id"),
                    format!("duplicate instance id {}", inst.id),
                ));
            }
            if let Some(r) = inst.room
                && !room_ids.contains(&r)
            {
                return Err(err(
                    format!("instances[{i}].room"),
                    format!("unknown room id {r}"),
                ));
            }
        }
        let mut used = HashSet::new();
        for (i, s) in self.solids.iter().enumerate() {
            finite(format!("solids[{i}].center"), &s.center)?;
            for (k, h) in s.half_extents.iter().enumerate() {
                if !(h.is_finite() && *h > 0.0) {
                    return Err(err(
                        format!("solids[{i}].half_extents[{k}]"),
                        format!("must be finite and positive, got {h}"),
                    ));
                }
            }
            if !s.yaw.is_finite() {
                return Err(err(
                    format!("solids[{i}].yaw"),
                    format!("must be finite, got {}", s.yaw),
                ));
            }
            material_ok(format!("solids[{i}].material"), s.material)?;
            match instances.get(&s.instance) {
                None => {
                    return Err(err(
                        format!("solids[{i}].instance"),
                        format!("unknown instance id {}", s.instance),
                    ));
                }
                Some((j, class)) if *class != s.class => {
                    return Err(err(
                        format!("solids[{i}].class"),
                        format!(
                            "`{}` differs from the class `{}` of its instance (instances[{j}])",
                            s.class.name(),
                            class.name()
                        ),
                    ));
                }
                Some(_) => {}
            }
            used.insert(s.instance);
        }
        for (i, inst) in self.instances.iter().enumerate() {
            if !used.contains(&inst.id) {
                return Err(err(
                    format!("instances[{i}]"),
                    format!("instance {} has no solids", inst.id),
                ));
            }
        }
        self.validate_extent(path)
    }

    /// Floor-plan bounding box `(south-west, north-east)` of the rooms and
    /// every solid (walls included); `(0, 0), (0, 0)` for an empty scene.
    pub fn bounds(&self) -> (Vec2, Vec2) {
        let mut lo = Vec2::splat(f32::INFINITY);
        let mut hi = Vec2::splat(f32::NEG_INFINITY);
        for r in &self.rooms {
            lo = lo.min(r.min());
            hi = hi.max(r.max());
        }
        for s in &self.solids {
            for c in s.footprint() {
                lo = lo.min(c);
                hi = hi.max(c);
            }
        }
        if lo.x > hi.x {
            (Vec2::ZERO, Vec2::ZERO)
        } else {
            (lo, hi)
        }
    }

    /// The instances of one class, in file order.
    pub fn instances_of(&self, class: SemanticClass) -> impl Iterator<Item = &Instance> + '_ {
        self.instances.iter().filter(move |i| i.class == class)
    }

    /// The solids of one instance, in file order.
    pub fn solids_of_instance(&self, id: u32) -> impl Iterator<Item = &Solid> + '_ {
        self.solids.iter().filter(move |s| s.instance == id)
    }

    /// The instance with this id.
    pub fn instance(&self, id: u32) -> Option<&Instance> {
        self.instances.iter().find(|i| i.id == id)
    }

    /// The room with this id.
    pub fn room(&self, id: u32) -> Option<&Room> {
        self.rooms.iter().find(|r| r.id == id)
    }

    /// The first room whose interior contains the floor point.
    pub fn room_at(&self, p: Vec2) -> Option<&Room> {
        self.rooms.iter().find(|r| r.contains(p))
    }

    /// The set of semantic classes that have at least one instance.
    pub fn classes_present(&self) -> BTreeSet<SemanticClass> {
        self.instances.iter().map(|i| i.class).collect()
    }

    /// The goal categories that have at least one instance.
    pub fn categories_present(&self) -> BTreeSet<GoalCategory> {
        let classes = self.classes_present();
        GoalCategory::ALL
            .into_iter()
            .filter(|c| classes.contains(&c.semantic()))
            .collect()
    }
}

/// An axis-aligned wall box in the floor plan (it spans the full height).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallBox {
    /// South-west corner.
    pub min: Vec2,
    /// North-east corner.
    pub max: Vec2,
}

const WALL_EPS: f32 = 1e-4;

fn quant(v: f32) -> i64 {
    (v * 1000.0).round() as i64
}

fn open_overlap(amin: Vec2, amax: Vec2, r: &Room) -> bool {
    amin.x < r.max[0] - WALL_EPS
        && r.min[0] < amax.x - WALL_EPS
        && amin.y < r.max[1] - WALL_EPS
        && r.min[1] < amax.y - WALL_EPS
}

fn subtract(intervals: &mut Vec<(f32, f32)>, lo: f32, hi: f32) {
    let mut out = Vec::with_capacity(intervals.len() + 1);
    for &(a, b) in intervals.iter() {
        if hi <= a || lo >= b {
            out.push((a, b));
            continue;
        }
        if lo > a {
            out.push((a, lo));
        }
        if hi < b {
            out.push((hi, b));
        }
    }
    out.retain(|(a, b)| b - a > 1e-3);
    *intervals = out;
}

/// Walls of thickness `thickness` around the free floor of `rooms`, with a
/// gap at every door.
///
/// Each room edge gets a wall strip on its outer side wherever the floor
/// just beyond the edge belongs to no room; rooms that touch (share an edge)
/// are therefore open to each other, and rooms separated by exactly
/// `thickness` share one wall. Strip ends are extended by `thickness` to
/// close corners unless that would enter a room. A door whose yaw is a
/// multiple of 90 degrees cuts a gap of `door.width + 2 * frame` centred on
/// `door.center` out of every wall strip parallel to it that contains its
/// centre (`frame` leaves room for door-frame jambs); other yaws cut nothing.
/// The result is sorted and free of duplicates.
pub fn wall_boxes(rooms: &[Room], doors: &[Door], thickness: f32, frame: f32) -> Vec<WallBox> {
    let t = thickness;
    // (vertical?, band lo key, band hi key) -> (band lo, band hi, intervals)
    let mut strips: BTreeMap<(bool, i64, i64), (f32, f32, Vec<(f32, f32)>)> = BTreeMap::new();
    for r in rooms {
        // Four edges: (vertical, line coordinate, outward sign, along lo, along hi).
        let edges = [
            (false, r.min[1], -1.0f32, r.min[0], r.max[0]),
            (false, r.max[1], 1.0, r.min[0], r.max[0]),
            (true, r.min[0], -1.0, r.min[1], r.max[1]),
            (true, r.max[0], 1.0, r.min[1], r.max[1]),
        ];
        for (vertical, line, sign, lo, hi) in edges {
            let probe = line + sign * WALL_EPS * 10.0;
            let mut iv = vec![(lo, hi)];
            for o in rooms {
                let (olo_n, ohi_n, olo_a, ohi_a) = if vertical {
                    (o.min[0], o.max[0], o.min[1], o.max[1])
                } else {
                    (o.min[1], o.max[1], o.min[0], o.max[0])
                };
                if olo_n <= probe && probe <= ohi_n {
                    subtract(&mut iv, olo_a, ohi_a);
                }
            }
            let (b0, b1) = if sign < 0.0 {
                (line - t, line)
            } else {
                (line, line + t)
            };
            for (mut a, mut b) in iv {
                let to_box = |a0: f32, a1: f32| {
                    if vertical {
                        (Vec2::new(b0, a0), Vec2::new(b1, a1))
                    } else {
                        (Vec2::new(a0, b0), Vec2::new(a1, b1))
                    }
                };
                let (lmin, lmax) = to_box(a - t, a);
                if !rooms.iter().any(|o| open_overlap(lmin, lmax, o)) {
                    a -= t;
                }
                let (hmin, hmax) = to_box(b, b + t);
                if !rooms.iter().any(|o| open_overlap(hmin, hmax, o)) {
                    b += t;
                }
                let e = strips
                    .entry((vertical, quant(b0), quant(b1)))
                    .or_insert_with(|| (b0, b1, Vec::new()));
                e.2.push((a, b));
            }
        }
    }
    let mut out = Vec::new();
    for ((vertical, _, _), (b0, b1, mut iv)) in strips {
        iv.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut merged: Vec<(f32, f32)> = Vec::new();
        for (a, b) in iv {
            match merged.last_mut() {
                Some(last) if a <= last.1 + 1e-4 => last.1 = last.1.max(b),
                _ => merged.push((a, b)),
            }
        }
        for d in doors {
            let q = (d.yaw / std::f32::consts::FRAC_PI_2).round();
            if (d.yaw - q * std::f32::consts::FRAC_PI_2).abs() > 1e-3 {
                continue;
            }
            // Even multiples: the wall runs along x (a horizontal strip).
            let door_vertical = (q as i64).rem_euclid(2) == 1;
            if door_vertical != vertical {
                continue;
            }
            let (across, along) = if vertical {
                (d.center[0], d.center[1])
            } else {
                (d.center[1], d.center[0])
            };
            if across < b0 - 1e-3 || across > b1 + 1e-3 {
                continue;
            }
            let half = d.width / 2.0 + frame;
            subtract(&mut merged, along - half, along + half);
        }
        for (a, b) in merged {
            out.push(if vertical {
                WallBox {
                    min: Vec2::new(b0, a),
                    max: Vec2::new(b1, b),
                }
            } else {
                WallBox {
                    min: Vec2::new(a, b0),
                    max: Vec2::new(b, b1),
                }
            });
        }
    }
    out
}

/// A small API to build scenes by hand (tests, examples, custom worlds).
///
/// Rooms get ids `0, 1, 2, ...` in the order they are added, doors likewise,
/// and every object gets the next instance id. An object's room is the room
/// containing the floor point of its first box's centre, if any.
///
/// ```
/// use l2m_core::SemanticClass;
/// use l2m_world::scene::SceneBuilder;
/// use l2m_world::RoomKind;
///
/// let scene = SceneBuilder::new("tiny")
///     .room(RoomKind::LivingRoom, [0.0, 0.0], [4.0, 3.0])
///     .walls(0.1)
///     .solid(SemanticClass::Table, [2.0, 1.5, 0.375], [0.5, 0.3, 0.375], 0.0)
///     .build();
/// assert_eq!(scene.instances_of(SemanticClass::Table).count(), 1);
/// assert_eq!(scene.rooms.len(), 1);
/// ```
#[derive(Clone, Debug)]
pub struct SceneBuilder {
    scene: Scene,
}

impl SceneBuilder {
    /// An empty scene named `name`, seed 0, ceiling 2.6 m.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            scene: Scene {
                format_version: SCENE_FORMAT_VERSION,
                name: name.into(),
                seed: 0,
                ceiling_height: 2.6,
                rooms: Vec::new(),
                doors: Vec::new(),
                instances: Vec::new(),
                solids: Vec::new(),
                materials: Vec::new(),
                lighting: None,
            },
        }
    }

    /// Sets the recorded seed.
    pub fn seed(mut self, seed: u64) -> Self {
        self.scene.seed = seed;
        self
    }

    /// Sets the ceiling height (also the height of walls added afterwards).
    pub fn ceiling_height(mut self, h: f32) -> Self {
        self.scene.ceiling_height = h;
        self
    }

    /// Adds a room (interior floor rectangle) and returns its id.
    pub fn add_room(&mut self, kind: RoomKind, min: [f32; 2], max: [f32; 2]) -> u32 {
        let id = self.scene.rooms.iter().map(|r| r.id + 1).max().unwrap_or(0);
        self.scene.rooms.push(Room::rect(id, kind, min, max));
        id
    }

    /// Adds a room (see [`SceneBuilder::add_room`]).
    pub fn room(mut self, kind: RoomKind, min: [f32; 2], max: [f32; 2]) -> Self {
        self.add_room(kind, min, max);
        self
    }

    /// Adds a door record and returns its id. Add doors before
    /// [`SceneBuilder::walls`] so that the walls get their gaps.
    pub fn add_door(
        &mut self,
        rooms: [u32; 2],
        center: [f32; 2],
        width: f32,
        depth: f32,
        yaw: f32,
    ) -> u32 {
        let id = self.scene.doors.iter().map(|d| d.id + 1).max().unwrap_or(0);
        self.scene.doors.push(Door {
            id,
            rooms,
            center,
            width,
            depth,
            yaw,
        });
        id
    }

    /// Adds a door (see [`SceneBuilder::add_door`]).
    pub fn door(
        mut self,
        rooms: [u32; 2],
        center: [f32; 2],
        width: f32,
        depth: f32,
        yaw: f32,
    ) -> Self {
        self.add_door(rooms, center, width, depth, yaw);
        self
    }

    fn next_instance(&self) -> u32 {
        self.scene
            .instances
            .iter()
            .map(|i| i.id + 1)
            .max()
            .unwrap_or(0)
    }

    /// Adds an object made of boxes `(center, half_extents, yaw)` (world
    /// frame) with one class and a fresh instance id, which it returns. The
    /// room is `room`, or, when `None`, the room containing the first box's
    /// centre.
    pub fn add_object(
        &mut self,
        class: SemanticClass,
        room: Option<u32>,
        boxes: &[([f32; 3], [f32; 3], f32)],
    ) -> u32 {
        let id = self.next_instance();
        let room = room.or_else(|| {
            boxes
                .first()
                .and_then(|b| self.scene.room_at(Vec2::new(b.0[0], b.0[1])).map(|r| r.id))
        });
        self.scene.instances.push(Instance { id, class, room });
        for &(center, half_extents, yaw) in boxes {
            self.scene.solids.push(Solid {
                center,
                half_extents,
                yaw,
                class,
                instance: id,
                material: None,
            });
        }
        id
    }

    /// Adds a one-box object (see [`SceneBuilder::add_object`]).
    pub fn solid(
        mut self,
        class: SemanticClass,
        center: [f32; 3],
        half_extents: [f32; 3],
        yaw: f32,
    ) -> Self {
        self.add_object(class, None, &[(center, half_extents, yaw)]);
        self
    }

    /// Adds a multi-box object (see [`SceneBuilder::add_object`]).
    pub fn object(mut self, class: SemanticClass, boxes: &[([f32; 3], [f32; 3], f32)]) -> Self {
        self.add_object(class, None, boxes);
        self
    }

    /// Adds an axis-aligned `structure` box from the floor to the ceiling
    /// covering the floor rectangle `min..max`, as its own instance with no
    /// room.
    pub fn wall_box(mut self, min: [f32; 2], max: [f32; 2]) -> Self {
        self.push_wall(Vec2::from(min), Vec2::from(max));
        self
    }

    fn push_wall(&mut self, min: Vec2, max: Vec2) {
        let h = self.scene.ceiling_height;
        let c = (min + max) / 2.0;
        let e = (max - min) / 2.0;
        let id = self.next_instance();
        self.scene.instances.push(Instance {
            id,
            class: SemanticClass::Structure,
            room: None,
        });
        self.scene.solids.push(Solid {
            center: [c.x, c.y, h / 2.0],
            half_extents: [e.x, e.y, h / 2.0],
            yaw: 0.0,
            class: SemanticClass::Structure,
            instance: id,
            material: None,
        });
    }

    /// Surrounds the rooms added so far with walls of `thickness` metres
    /// (floor to ceiling, one `structure` instance per wall box), leaving a
    /// gap of `door.width` at every door added so far (see [`wall_boxes`]).
    pub fn walls(mut self, thickness: f32) -> Self {
        for w in wall_boxes(&self.scene.rooms, &self.scene.doors, thickness, 0.0) {
            self.push_wall(w.min, w.max);
        }
        self
    }

    /// The scene so far, not validated.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The scene, validated.
    pub fn try_build(self) -> Result<Scene, SceneError> {
        self.scene.validate()?;
        Ok(self.scene)
    }

    /// The scene.
    ///
    /// # Panics
    /// If the scene is invalid (see [`Scene::validate`]); use
    /// [`SceneBuilder::try_build`] for an error instead.
    pub fn build(self) -> Scene {
        match self.try_build() {
            Ok(s) => s,
            Err(e) => panic!("SceneBuilder::build: {e}"),
        }
    }
}

/// Small hand-built scenes with known geometry, for tests of rendering,
/// collisions, navigation and maps. Walls are 0.1 m thick and 2.6 m high,
/// placed outside the listed room rectangles; the free floor is exactly the
/// union of the rooms.
pub mod hand_built {
    use super::{RoomKind, Scene, SceneBuilder};
    use l2m_core::SemanticClass;

    /// Wall thickness of the hand-built scenes, metres.
    pub const WALL: f32 = 0.1;

    /// One empty `width x depth` room with its south-west interior corner at
    /// the origin: free floor `x in [0, width]`, `y in [0, depth]`.
    pub fn single_room(width: f32, depth: f32) -> Scene {
        SceneBuilder::new("hand_single_room")
            .room(RoomKind::LivingRoom, [0.0, 0.0], [width, depth])
            .walls(WALL)
            .build()
    }

    /// A 6 m x 4 m room (`x in [0, 6]`, `y in [0, 4]`) with one 1 m cube of
    /// class `cabinet` (instance id 4, after the four walls) centred at
    /// `(3, 2, 0.5)`: its faces are the planes `x = 2.5`, `x = 3.5`,
    /// `y = 1.5`, `y = 2.5`, `z = 1`.
    pub fn box_room() -> Scene {
        SceneBuilder::new("hand_box_room")
            .room(RoomKind::LivingRoom, [0.0, 0.0], [6.0, 4.0])
            .walls(WALL)
            .solid(
                SemanticClass::Cabinet,
                [3.0, 2.0, 0.5],
                [0.5, 0.5, 0.5],
                0.0,
            )
            .build()
    }

    /// An L-shaped corridor 1 m wide: room 0 `x in [0, 5]`, `y in [0, 1]`
    /// (the east-west leg) and room 1 `x in [4, 5]`, `y in [1, 5]` (the
    /// north leg). The inner corner is at `(4, 1)`. Between `(0.5, 0.5)` and
    /// `(4.5, 4.5)` the shortest path for a point has length
    /// `sqrt(3.5^2 + 0.5^2) + sqrt(0.5^2 + 3.5^2)` (it bends at the corner).
    pub fn l_corridor() -> Scene {
        SceneBuilder::new("hand_l_corridor")
            .room(RoomKind::Hallway, [0.0, 0.0], [5.0, 1.0])
            .room(RoomKind::Hallway, [4.0, 1.0], [5.0, 5.0])
            .walls(WALL)
            .build()
    }

    /// A U-shaped corridor 1 m wide, open to the north: room 0 `x in [0, 1]`,
    /// `y in [0, 5]` (west leg), room 1 `x in [1, 4]`, `y in [0, 1]` (the
    /// bottom) and room 2 `x in [4, 5]`, `y in [0, 5]` (east leg). The inner
    /// corners are `(1, 1)` and `(4, 1)`, and walls fill `x in [1, 4]`,
    /// `y in [1, 1.1]` and the legs' inner sides, so the space between the
    /// legs is outside the house. From `(0.5, 4.5)` to `(4.5, 4.5)` the
    /// shortest path for a point goes down the west leg, across the bottom and
    /// up the east leg, bending at both inner corners:
    /// `2 * sqrt(0.5^2 + 3.5^2) + 3` m.
    pub fn u_corridor() -> Scene {
        SceneBuilder::new("hand_u_corridor")
            .room(RoomKind::Hallway, [0.0, 0.0], [1.0, 5.0])
            .room(RoomKind::Hallway, [1.0, 0.0], [4.0, 1.0])
            .room(RoomKind::Hallway, [4.0, 0.0], [5.0, 5.0])
            .walls(WALL)
            .build()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn room(id: u32, min: [f32; 2], max: [f32; 2]) -> Room {
        Room {
            id,
            kind: RoomKind::Hallway,
            min,
            max,
            ambient: None,
            floor_material: None,
            parts: Vec::new(),
        }
    }

    fn close(a: &WallBox, min: [f32; 2], max: [f32; 2]) -> bool {
        (a.min - Vec2::from(min)).length() < 1e-5 && (a.max - Vec2::from(max)).length() < 1e-5
    }

    #[test]
    fn walls_of_one_room_close_its_corners() {
        let w = wall_boxes(&[room(0, [0.0, 0.0], [4.0, 3.0])], &[], 0.1, 0.0);
        assert_eq!(w.len(), 4);
        let want = [
            ([-0.1, -0.1], [4.1, 0.0]),
            ([-0.1, 3.0], [4.1, 3.1]),
            ([-0.1, -0.1], [0.0, 3.1]),
            ([4.0, -0.1], [4.1, 3.1]),
        ];
        for (min, max) in want {
            assert!(
                w.iter().any(|b| close(b, min, max)),
                "missing {min:?}..{max:?} in {w:?}"
            );
        }
    }

    #[test]
    fn touching_rooms_are_open_and_separated_rooms_share_one_wall() {
        // An L: no wall between the legs, none inside either leg.
        let l = [
            room(0, [0.0, 0.0], [5.0, 1.0]),
            room(1, [4.0, 1.0], [5.0, 5.0]),
        ];
        let w = wall_boxes(&l, &[], 0.1, 0.0);
        assert!(w.iter().any(|b| close(b, [3.9, 1.0], [4.0, 5.1])), "{w:?}");
        assert!(w.iter().any(|b| close(b, [-0.1, 1.0], [4.0, 1.1])), "{w:?}");
        assert!(
            !w.iter()
                .any(|b| b.min.x < 4.5 && b.max.x > 4.5 && b.min.y < 0.9 && b.max.y > 0.1)
        );
        // Two rooms 0.1 m apart with a 0.8 m door (0.05 m frames) in the
        // middle wall: exactly two boxes on the shared line, around the gap.
        let two = [
            room(0, [0.0, 0.0], [3.0, 3.0]),
            room(1, [3.1, 0.0], [6.0, 3.0]),
        ];
        let door = Door {
            id: 0,
            rooms: [0, 1],
            center: [3.05, 1.5],
            width: 0.8,
            depth: 0.1,
            yaw: std::f32::consts::FRAC_PI_2,
        };
        let w = wall_boxes(&two, &[door], 0.1, 0.05);
        let mid: Vec<&WallBox> = w
            .iter()
            .filter(|b| (b.min.x - 3.0).abs() < 1e-5 && (b.max.x - 3.1).abs() < 1e-5)
            .collect();
        assert_eq!(mid.len(), 2, "{w:?}");
        assert!(
            mid.iter()
                .any(|b| (b.max.y - 1.05).abs() < 1e-5 && (b.min.y + 0.1).abs() < 1e-5)
        );
        assert!(
            mid.iter()
                .any(|b| (b.min.y - 1.95).abs() < 1e-5 && (b.max.y - 3.1).abs() < 1e-5)
        );
    }

    #[test]
    fn helpers_answer_queries() {
        let s = hand_built::box_room();
        assert_eq!(s.instances.len(), 5);
        assert_eq!(s.instances_of(SemanticClass::Structure).count(), 4);
        assert_eq!(s.solids_of_instance(4).count(), 1);
        assert_eq!(s.instance(4).unwrap().class, SemanticClass::Cabinet);
        assert_eq!(s.room(0).unwrap().kind, RoomKind::LivingRoom);
        assert!(s.room(1).is_none());
        assert!(s.classes_present().contains(&SemanticClass::Cabinet));
        assert!(s.categories_present().contains(&GoalCategory::Cabinet));
        assert_eq!(s.categories_present().len(), 1);
        let empty = SceneBuilder::new("e").scene().clone();
        assert_eq!(empty.bounds(), (Vec2::ZERO, Vec2::ZERO));
    }
}
