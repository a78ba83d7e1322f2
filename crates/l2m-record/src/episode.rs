//! Episode recordings: one MCAP file per evaluation episode with, per step,
//! the observation (RGB, depth, optional ground-truth labels), the step
//! record (pose, action, goal cell, stop decision) and, every
//! `snapshot_interval` steps, named map snapshots; the episode record (any
//! JSON) goes into the file metadata when the recorder finishes.
//!
//! Every message of step `s` has `log_time = publish_time = sequence = s`.
//!
//! The observation and the poses are in standard schemas on the topics a
//! ROS 2 camera driver uses: the colour image, the camera and the poses in
//! the Foxglove schemas (protobuf `foxglove.RawImage`,
//! `foxglove.CameraCalibration`, `foxglove.FrameTransforms`), the depth as
//! a ROS 2 `sensor_msgs/msg/Image` (CDR, `32FC1`), so Foxglove shows the
//! images and `rerun mcap convert` turns them into Image, DepthImage (it
//! makes a depth image only of a ROS 2 image), Pinhole and Transform3D
//! entities; the step records are JSON with a JSON Schema, and the map
//! snapshots `foxglove.Grid` (or `l2m.tensor` arrays).
//! Frames: `map` (the world: x east, y north, z up, metres), `base_link`
//! (the agent on the floor: x forward, y left, z up) and `camera` (the
//! optical frame at the camera height: x right, y down, z forward).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::Path;

use foxglove::messages::line_primitive::Type as LineType;
use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::scene_entity_deletion::Type as DeletionType;
use foxglove::messages::{
    CameraCalibration, Color, FrameTransform, FrameTransforms, Grid, LinePrimitive,
    PackedElementField, Point3, Pose, Quaternion, RawImage, SceneEntity, SceneEntityDeletion,
    SceneUpdate, SpherePrimitive, Timestamp, Vector2, Vector3,
};
use l2m_core::image::{DepthImage, Image, LabelImage, RgbImage};
use l2m_core::{Action, CameraIntrinsics, EgoGrid, Pose2};
use serde::{Deserialize, Serialize};

use crate::container::{self, AtomicMcap, McapFile, MessageCursor};
use crate::error::{Error, Result};
use crate::tensor::{self, Array, Dtype, shape_str};

/// Version of the episode layout written by this build (version 1 stored
/// the images as `l2m.tensor` arrays on `/rgb`, `/depth` and `/semantic`;
/// version 2 the depth as a `foxglove.RawImage`). Readers take versions 2
/// and 3 and reject others.
pub const EPISODE_FORMAT_VERSION: u32 = 3;

/// The episode layout versions this build reads.
pub const EPISODE_FORMAT_VERSIONS_READ: [u32; 2] = [2, 3];
/// Name of the file-level metadata record.
pub const EPISODE_METADATA: &str = "l2m.episode";
/// The MCAP header profile of episode files.
pub const EPISODE_PROFILE: &str = "l2m.episode";

/// The channel topics of an episode file.
pub mod topics {
    /// The step record (JSON, [`StepRecord`](super::StepRecord)).
    pub const STEP: &str = "/step";
    /// RGB, `foxglove.RawImage`, encoding `rgb8`, row 0 at the top.
    pub const RGB: &str = "/camera/color/image_raw";
    /// Planar depth in metres, ROS 2 `sensor_msgs/msg/Image` in CDR
    /// (schema encoding `ros2msg`), encoding `32FC1` (little-endian), 0
    /// where nothing is within range (`foxglove.RawImage` in version 2).
    pub const DEPTH: &str = "/camera/depth/image_raw";
    /// Ground-truth image labels (27-class indices), `foxglove.RawImage`,
    /// encoding `mono8` (only if recorded).
    pub const SEMANTIC: &str = "/camera/semantic/image_raw";
    /// The camera's intrinsics, `foxglove.CameraCalibration`, every step
    /// (only if the recorder was given the camera).
    pub const CAMERA_INFO: &str = "/camera/color/camera_info";
    /// `map` → `base_link` (the pose) and `base_link` → `camera`,
    /// `foxglove.FrameTransforms`, every step.
    pub const TF: &str = "/tf";
    /// The trajectory so far (entity `trajectory`, a line strip) and the
    /// long-term goal (entity `goal`, a sphere, when the recorder knows the
    /// map's grid), `foxglove.SceneUpdate` in `map`, every step.
    pub const MARKERS: &str = "/markers";
    /// Prefix of the map snapshot channels: `/map/<name>`, f32, `[C, H, W]`.
    pub const MAP_PREFIX: &str = "/map/";
}

/// What an episode recorder is told up front.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMeta {
    /// The episode's index in its evaluation run (stored in every tensor
    /// message's id field).
    pub episode_index: u64,
    /// Map snapshots are due every this many steps (0: never); see
    /// [`EpisodeRecorder::snapshot_due`].
    pub snapshot_interval: u32,
    /// Free-form parameters (scene, goal category, method, ...).
    pub params: serde_json::Value,
    /// The camera the observations come from: its intrinsics go to
    /// [`topics::CAMERA_INFO`] and its height to the `base_link` →
    /// `camera` transform (without it, no calibration is written and the
    /// camera sits at the floor).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraIntrinsics>,
    /// The global map's grid, which turns the steps' goal cells into the
    /// goal marker's position (without it, no goal marker is written).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map: Option<MapGeometry>,
}

/// The grid of an episode's global map (`l2m-map`'s `MapFrame`): `size`
/// cells of `cell` metres a side, placed at the episode's first pose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapGeometry {
    /// The first pose of the episode (world frame).
    pub start: Pose2,
    /// Cells per side.
    pub size: usize,
    /// Cell side, metres.
    pub cell: f32,
}

impl MapGeometry {
    /// The world position of the centre of cell `[row, col]`.
    pub fn cell_centre(&self, [row, col]: [usize; 2]) -> [f64; 2] {
        let p =
            EgoGrid::new(self.size, self.cell).cell_to_world(&self.start, row as i64, col as i64);
        [f64::from(p.x), f64::from(p.y)]
    }
}

impl EpisodeMeta {
    /// Meta with no parameters.
    pub fn new(episode_index: u64, snapshot_interval: u32) -> Self {
        Self {
            episode_index,
            snapshot_interval,
            params: serde_json::Value::Null,
            camera: None,
            map: None,
        }
    }

    /// The same meta with the global map's grid.
    pub fn with_map(mut self, map: MapGeometry) -> Self {
        self.map = Some(map);
        self
    }

    /// The same meta with the observations' camera.
    pub fn with_camera(mut self, camera: CameraIntrinsics) -> Self {
        self.camera = Some(camera);
        self
    }
}

/// The frame names of an episode file (see the module documentation).
pub mod frames {
    /// The world.
    pub const MAP: &str = "map";
    /// The agent on the floor.
    pub const BASE: &str = "base_link";
    /// The camera's optical frame.
    pub const CAMERA: &str = "camera";
}

/// Where a map snapshot lies in space: given to
/// [`EpisodeRecorder::record_placed_maps`], the snapshot is stored as a
/// `foxglove.Grid` (one float32 field per channel, `c0`, `c1`, ...) that
/// Foxglove's 3D panel draws in `frame_id`.
#[derive(Clone, Debug, PartialEq)]
pub struct GridPlacement {
    /// The frame the map is drawn in ([`frames::MAP`], [`frames::BASE`]).
    pub frame_id: String,
    /// The centre of array cell (row 0, column 0), metres in that frame.
    pub origin: [f64; 2],
    /// The offset from one column to the next, metres.
    pub col_step: [f64; 2],
    /// The offset from one row to the next, metres (perpendicular to
    /// `col_step` and as long, within 1e-4 of its length).
    pub row_step: [f64; 2],
}

impl GridPlacement {
    fn check(&self, name: &str) -> Result<f64> {
        let [a, b] = self.col_step;
        let [c, d] = self.row_step;
        let (lc, lr) = (a.hypot(b), c.hypot(d));
        let ok = [a, b, c, d, self.origin[0], self.origin[1]]
            .iter()
            .all(|v| v.is_finite())
            && lc > 0.0
            && (lc - lr).abs() <= 1e-4 * lc
            && (a * c + b * d).abs() <= 1e-4 * lc * lr;
        if ok {
            Ok(lc)
        } else {
            Err(Error::invalid(
                "map placement",
                format!(
                    "map `{name}`: column step {:?} and row step {:?} must be finite, perpendicular and of one length",
                    self.col_step, self.row_step
                ),
            ))
        }
    }

    /// Whether rows run clockwise from columns (as in l2m's maps, where
    /// rows go backwards and columns to the right): a Grid's rows must run
    /// counter-clockwise, so such a map is stored with its rows reversed.
    fn reversed(&self) -> bool {
        let [a, b] = self.col_step;
        let [c, d] = self.row_step;
        a * d - b * c < 0.0
    }
}

/// The channel metadata key that says a Grid channel holds its map's rows
/// in reverse order (`"true"` or `"false"`).
pub const ROWS_REVERSED: &str = "l2m.rows_reversed";

/// The per-step record, stored as JSON on [`topics::STEP`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Step index; strictly increasing within an episode.
    pub step: u32,
    /// The agent pose when the observation was taken.
    pub pose: Pose2,
    /// The action chosen at this step (`None` if none was taken).
    pub action: Option<Action>,
    /// The current long-term goal, `[row, col]` in the global map.
    pub goal_cell: Option<[usize; 2]>,
    /// True if the agent decided to stop at this step.
    pub stop: bool,
    /// Anything else worth keeping (planned path, distances, ...).
    #[serde(default)]
    pub extra: serde_json::Value,
}

/// One step read back from a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedStep {
    /// The step record.
    pub record: StepRecord,
    /// RGB observation.
    pub rgb: RgbImage,
    /// Depth observation, metres.
    pub depth: DepthImage,
    /// Ground-truth labels, if recorded.
    pub semantic: Option<LabelImage>,
    /// Map snapshots taken at this step, by name.
    pub maps: BTreeMap<String, Array<f32>>,
}

/// The file-level metadata of a finished episode file.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeInfo {
    /// The layout version ([`EPISODE_FORMAT_VERSION`]).
    pub format_version: u32,
    /// What the recorder was told.
    pub meta: EpisodeMeta,
    /// Number of steps.
    pub steps: u64,
    /// Number of map snapshot messages.
    pub snapshots: u64,
    /// Names of the snapshot maps, sorted.
    pub map_names: Vec<String>,
    /// The episode record given to [`EpisodeRecorder::finish`].
    pub record: serde_json::Value,
}

impl EpisodeInfo {
    fn to_metadata(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            (
                "format_version".to_string(),
                self.format_version.to_string(),
            ),
            (
                "episode_index".to_string(),
                self.meta.episode_index.to_string(),
            ),
            (
                "snapshot_interval".to_string(),
                self.meta.snapshot_interval.to_string(),
            ),
            ("steps".to_string(), self.steps.to_string()),
            ("snapshots".to_string(), self.snapshots.to_string()),
            ("depth_unit".to_string(), "m".to_string()),
            ("map_names".to_string(), json(&self.map_names)),
            ("params".to_string(), json(&self.meta.params)),
            ("camera".to_string(), json(&self.meta.camera)),
            ("map".to_string(), json(&self.meta.map)),
            ("record".to_string(), json(&self.record)),
        ])
    }

    fn from_metadata(m: &BTreeMap<String, String>, path: &Path) -> Result<Self> {
        const R: &str = EPISODE_METADATA;
        let version = container::field(m, path, R, "format_version")?;
        let Some(format_version) = EPISODE_FORMAT_VERSIONS_READ
            .into_iter()
            .find(|v| version == v.to_string())
        else {
            return Err(Error::UnsupportedVersion {
                path: path.to_path_buf(),
                kind: EPISODE_METADATA,
                found: version.to_string(),
                expected: EPISODE_FORMAT_VERSION,
            });
        };
        Ok(Self {
            format_version,
            meta: EpisodeMeta {
                episode_index: container::parse_field(m, path, R, "episode_index")?,
                snapshot_interval: container::parse_field(m, path, R, "snapshot_interval")?,
                params: container::json_field(m, path, R, "params")?,
                camera: container::json_field(m, path, R, "camera")?,
                map: container::json_field(m, path, R, "map")?,
            },
            steps: container::parse_field(m, path, R, "steps")?,
            snapshots: container::parse_field(m, path, R, "snapshots")?,
            map_names: container::json_field(m, path, R, "map_names")?,
            record: container::json_field(m, path, R, "record")?,
        })
    }
}

/// Compact JSON of any serialisable value.
fn json<T: Serialize>(v: &T) -> String {
    serde_json::to_string(v).expect("JSON values serialise")
}

fn step_schema() -> serde_json::Value {
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "l2m.EpisodeStep",
        "description": "One episode step: pose (world frame x east, y north, metres; yaw CCW from +x, radians), the action chosen (STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT or null), the long-term goal [row, col] in the global map or null, the stop decision and free-form extras.",
        "type": "object",
        "properties": {
            "step": {"type": "integer", "minimum": 0},
            "pose": {
                "type": "object",
                "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "yaw": {"type": "number"}},
                "required": ["x", "y", "yaw"]
            },
            "action": {"enum": ["STOP", "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT", null]},
            "goal_cell": {
                "oneOf": [
                    {"type": "null"},
                    {"type": "array", "items": {"type": "integer", "minimum": 0}, "minItems": 2, "maxItems": 2}
                ]
            },
            "stop": {"type": "boolean"},
            "extra": {}
        },
        "required": ["step", "pose", "action", "goal_cell", "stop"]
    })
}

/// The Foxglove timestamp of log time `t` (nanoseconds: step `s` is at
/// `s` ns, as its log time).
fn timestamp(t: u64) -> Timestamp {
    Timestamp::new((t / 1_000_000_000) as u32, (t % 1_000_000_000) as u32)
}

/// Height of the trajectory and goal markers above the floor, metres.
const MARKER_HEIGHT: f64 = 0.05;

/// The trajectory (`trajectory`, a green line strip through `points`) and
/// the goal (`goal`, a red sphere; deleted when there is none), in `map`.
fn markers(points: &[Point3], goal: Option<[f64; 2]>, stamp: Option<Timestamp>) -> SceneUpdate {
    let entity = |id: &str| SceneEntity {
        timestamp: stamp,
        frame_id: frames::MAP.into(),
        id: id.into(),
        frame_locked: true,
        ..SceneEntity::default()
    };
    let colour = |r: f64, g: f64, b: f64| Some(Color { r, g, b, a: 1.0 });
    let identity = || {
        Some(Pose {
            position: Some(Vector3::default()),
            orientation: Some(Quaternion {
                w: 1.0,
                ..Quaternion::default()
            }),
        })
    };
    let mut entities = vec![SceneEntity {
        lines: vec![LinePrimitive {
            r#type: LineType::LineStrip as i32,
            pose: identity(),
            thickness: 0.05,
            points: points.to_vec(),
            color: colour(0.1, 0.8, 0.2),
            ..LinePrimitive::default()
        }],
        ..entity("trajectory")
    }];
    let mut deletions = Vec::new();
    match goal {
        Some([x, y]) => entities.push(SceneEntity {
            spheres: vec![SpherePrimitive {
                pose: Some(Pose {
                    position: Some(Vector3 {
                        x,
                        y,
                        z: MARKER_HEIGHT,
                    }),
                    orientation: identity().and_then(|p| p.orientation),
                }),
                size: Some(Vector3 {
                    x: 0.3,
                    y: 0.3,
                    z: 0.3,
                }),
                color: colour(0.9, 0.1, 0.1),
            }],
            ..entity("goal")
        }),
        None => deletions.push(SceneEntityDeletion {
            timestamp: stamp,
            r#type: DeletionType::MatchingId as i32,
            id: "goal".into(),
        }),
    }
    SceneUpdate {
        deletions,
        entities,
    }
}

/// The pinhole of `camera` as a calibration of the `camera` frame: no
/// distortion, `K` from [`CameraIntrinsics::pinhole`], `R` the identity and
/// `P = [K | 0]`.
fn calibration(camera: &CameraIntrinsics, stamp: Option<Timestamp>) -> CameraCalibration {
    let (fx, fy, cx, cy) = camera.pinhole();
    let (fx, fy, cx, cy) = (f64::from(fx), f64::from(fy), f64::from(cx), f64::from(cy));
    CameraCalibration {
        timestamp: stamp,
        frame_id: frames::CAMERA.into(),
        width: camera.width as u32,
        height: camera.height as u32,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: vec![fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    }
}

/// `map` → `base_link` (the agent's pose: its position on the floor, its
/// yaw about z) and `base_link` → `camera` (up by the camera height; the
/// optical frame's z along the agent's x, its x along -y, its y along -z).
fn transforms(pose: &Pose2, camera_height: f32, stamp: Option<Timestamp>) -> FrameTransforms {
    let half = 0.5 * f64::from(pose.yaw);
    let tf = |parent: &str, child: &str, t: [f64; 3], q: [f64; 4]| FrameTransform {
        timestamp: stamp,
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(Vector3 {
            x: t[0],
            y: t[1],
            z: t[2],
        }),
        rotation: Some(Quaternion {
            x: q[0],
            y: q[1],
            z: q[2],
            w: q[3],
        }),
    };
    FrameTransforms {
        transforms: vec![
            tf(
                frames::MAP,
                frames::BASE,
                [f64::from(pose.x), f64::from(pose.y), 0.0],
                [0.0, 0.0, half.sin(), half.cos()],
            ),
            tf(
                frames::BASE,
                frames::CAMERA,
                [0.0, 0.0, f64::from(camera_height)],
                [-0.5, 0.5, -0.5, 0.5],
            ),
        ],
    }
}

/// The `foxglove.Grid` of a `C x H x W` map placed by `p`: cells
/// interleaved (`c0 .. c{C-1}` float32 per cell), rows reversed when `p`
/// says so, the pose at the corner of the grid's first cell with its x
/// axis along the columns.
fn grid_message(a: &Array<f32>, p: &GridPlacement, stamp: Option<Timestamp>) -> Grid {
    let (c, h, w) = (a.shape()[0], a.shape()[1], a.shape()[2]);
    let reversed = p.reversed();
    let mut data = Vec::with_capacity(4 * c * h * w);
    let v = a.data();
    for g in 0..h {
        let r = if reversed { h - 1 - g } else { g };
        for col in 0..w {
            for k in 0..c {
                data.extend_from_slice(&v[(k * h + r) * w + col].to_le_bytes());
            }
        }
    }
    let cell = p.col_step[0].hypot(p.col_step[1]);
    let first_row = if reversed { (h.max(1) - 1) as f64 } else { 0.0 };
    let y_step = if reversed {
        [-p.row_step[0], -p.row_step[1]]
    } else {
        p.row_step
    };
    let centre = [
        p.origin[0] + first_row * p.row_step[0],
        p.origin[1] + first_row * p.row_step[1],
    ];
    let corner = [
        centre[0] - 0.5 * (p.col_step[0] + y_step[0]),
        centre[1] - 0.5 * (p.col_step[1] + y_step[1]),
    ];
    let half = 0.5 * p.col_step[1].atan2(p.col_step[0]);
    Grid {
        timestamp: stamp,
        frame_id: p.frame_id.clone(),
        pose: Some(Pose {
            position: Some(Vector3 {
                x: corner[0],
                y: corner[1],
                z: 0.0,
            }),
            orientation: Some(Quaternion {
                x: 0.0,
                y: 0.0,
                z: half.sin(),
                w: half.cos(),
            }),
        }),
        column_count: w as u32,
        cell_size: Some(Vector2 { x: cell, y: cell }),
        row_stride: (4 * c * w) as u32,
        cell_stride: (4 * c) as u32,
        fields: (0..c)
            .map(|k| PackedElementField {
                name: format!("c{k}"),
                offset: (4 * k) as u32,
                r#type: NumericType::Float32 as i32,
            })
            .collect(),
        data: data.into(),
    }
}

/// The `C x H x W` array of a recorded Grid (the layout of [`grid_message`]).
fn grid_part(m: &Grid, reversed: bool) -> std::result::Result<Array<f32>, String> {
    let c = m.fields.len();
    for (k, f) in m.fields.iter().enumerate() {
        if f.r#type != NumericType::Float32 as i32 || f.offset as usize != 4 * k {
            return Err(format!(
                "field `{}` is not float32 at offset {} (fields must be c0.. in order)",
                f.name,
                4 * k
            ));
        }
    }
    let w = m.column_count as usize;
    let row = c.checked_mul(4).and_then(|b| b.checked_mul(w));
    if c == 0
        || w == 0
        || m.cell_stride as usize != 4 * c
        || row != Some(m.row_stride as usize)
        || !m.data.len().is_multiple_of(m.row_stride.max(1) as usize)
    {
        return Err(format!(
            "{c} fields, {w} columns, cell stride {}, row stride {}, {} bytes: not a whole grid of float32 cells",
            m.cell_stride,
            m.row_stride,
            m.data.len()
        ));
    }
    let h = m.data.len() / m.row_stride as usize;
    let mut out = vec![0f32; c * h * w];
    for (i, b) in m.data.chunks_exact(4).enumerate() {
        let (k, cell) = (i % c, i / c);
        let (g, col) = (cell / w, cell % w);
        let r = if reversed { h - 1 - g } else { g };
        out[(k * h + r) * w + col] = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    }
    Ok(Array::new(vec![c, h, w], out).expect("the sizes were checked"))
}

/// Checks a snapshot map name: non-empty ASCII letters, digits, `_`, `-`,
/// `.` and `/` (not at either end).
fn check_map_name(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && !name.starts_with('/')
        && !name.ends_with('/')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/'));
    if ok {
        Ok(())
    } else {
        Err(Error::invalid(
            "map name",
            format!("`{name}`: use ASCII letters, digits, `_`, `-`, `.` and inner `/`"),
        ))
    }
}

/// Writes one episode recording atomically (see [`crate::DatasetWriter`]
/// for the temporary-file rule).
pub struct EpisodeRecorder {
    out: AtomicMcap,
    meta: EpisodeMeta,
    step_ch: u16,
    rgb_ch: u16,
    depth_ch: u16,
    semantic_ch: Option<u16>,
    camera_ch: Option<u16>,
    tf_ch: u16,
    markers_ch: u16,
    /// The positions recorded so far (the trajectory marker).
    trajectory: Vec<Point3>,
    maps: BTreeMap<String, u16>,
    /// Per map channel: `Some(rows reversed)` for a Grid, `None` for tensors.
    grids: HashMap<u16, Option<bool>>,
    last_step: Option<u32>,
    snapshot_step: Option<u32>,
    steps: u64,
    snapshots: u64,
}

impl EpisodeRecorder {
    /// Starts a recording that will appear at `path` when finished.
    pub fn create(path: impl AsRef<Path>, meta: EpisodeMeta) -> Result<Self> {
        let mut out = AtomicMcap::create(path.as_ref(), EPISODE_PROFILE)?;
        let step_ch = out.add_json_channel(topics::STEP, "l2m.EpisodeStep", &step_schema())?;
        let rgb_ch = out.add_foxglove_channel::<RawImage>(topics::RGB)?;
        let depth_ch = out.add_ros2_channel(
            topics::DEPTH,
            "sensor_msgs/msg/Image",
            crate::bag::msgs::IMAGE_MSGDEF,
        )?;
        let camera_ch = match meta.camera {
            Some(_) => Some(out.add_foxglove_channel::<CameraCalibration>(topics::CAMERA_INFO)?),
            None => None,
        };
        let tf_ch = out.add_foxglove_channel::<FrameTransforms>(topics::TF)?;
        let markers_ch = out.add_foxglove_channel::<SceneUpdate>(topics::MARKERS)?;
        Ok(Self {
            out,
            meta,
            step_ch,
            rgb_ch,
            depth_ch,
            semantic_ch: None,
            camera_ch,
            tf_ch,
            markers_ch,
            trajectory: Vec::new(),
            maps: BTreeMap::new(),
            grids: HashMap::new(),
            last_step: None,
            snapshot_step: None,
            steps: 0,
            snapshots: 0,
        })
    }

    /// The temporary file being written.
    pub fn temp_path(&self) -> &Path {
        self.out.temp()
    }

    /// True if map snapshots are due at `step` (every `snapshot_interval`
    /// steps, starting at step 0), so callers can skip computing them.
    pub fn snapshot_due(&self, step: u32) -> bool {
        self.meta.snapshot_interval > 0 && step.is_multiple_of(self.meta.snapshot_interval)
    }

    /// Records one step: the step record and the observation.
    pub fn record_step(
        &mut self,
        record: &StepRecord,
        rgb: &RgbImage,
        depth: &DepthImage,
        semantic: Option<&LabelImage>,
    ) -> Result<()> {
        let s = record.step;
        if let Some(last) = self.last_step
            && s <= last
        {
            return Err(Error::invalid(
                "episode step",
                format!("step {s} is not after the previous step {last}"),
            ));
        }
        let p = record.pose;
        if !(p.x.is_finite() && p.y.is_finite() && p.yaw.is_finite()) {
            return Err(Error::invalid(
                "episode step",
                format!("step {s} has a non-finite pose {p:?}"),
            ));
        }
        if rgb.channels != 3 || rgb.data.len() != rgb.width * rgb.height * 3 {
            return Err(Error::Shape {
                field: "rgb".into(),
                expected: "[H, W, 3]".into(),
                found: format!(
                    "[{}, {}, {}] with {} values",
                    rgb.height,
                    rgb.width,
                    rgb.channels,
                    rgb.data.len()
                ),
            });
        }
        let one_channel = |field: &str, w: usize, h: usize, c: usize, n: usize| {
            if c != 1 || w != rgb.width || h != rgb.height || n != w * h {
                Err(Error::Shape {
                    field: field.into(),
                    expected: format!("[{}, {}, 1] (the RGB size)", rgb.height, rgb.width),
                    found: format!("[{h}, {w}, {c}] with {n} values"),
                })
            } else {
                Ok(())
            }
        };
        one_channel(
            "depth",
            depth.width,
            depth.height,
            depth.channels,
            depth.data.len(),
        )?;
        if let Some(l) = semantic {
            one_channel("semantic", l.width, l.height, l.channels, l.data.len())?;
        }
        let json = serde_json::to_vec(record)
            .map_err(|e| Error::invalid("episode step", format!("step {s}: {e}")))?;
        let semantic_ch = match (semantic, self.semantic_ch) {
            (Some(_), None) => Some(
                self.out
                    .add_foxglove_channel::<RawImage>(topics::SEMANTIC)?,
            ),
            (_, ch) => ch,
        };
        self.semantic_ch = semantic_ch;
        let t = u64::from(s);
        let stamp = Some(timestamp(t));
        self.out.write_raw(self.step_ch, s, t, &json)?;
        let (h, w) = (rgb.height, rgb.width);
        let image = |encoding: &str, bytes_per_pixel: usize, data: Vec<u8>| RawImage {
            timestamp: stamp,
            frame_id: frames::CAMERA.into(),
            width: w as u32,
            height: h as u32,
            encoding: encoding.into(),
            step: (w * bytes_per_pixel) as u32,
            data: data.into(),
        };
        let depth_bytes: Vec<u8> = depth.data.iter().flat_map(|d| d.to_le_bytes()).collect();
        self.out.write_foxglove(
            ("rgb", self.rgb_ch),
            s,
            t,
            &image("rgb8", 3, rgb.data.clone()),
        )?;
        let depth_msg = crate::bag::msgs::encode_image(
            t,
            frames::CAMERA,
            (w as u32, h as u32),
            "32FC1",
            (w * 4) as u32,
            &depth_bytes,
        );
        self.out.write_raw(self.depth_ch, s, t, &depth_msg)?;
        if let (Some(l), Some(ch)) = (semantic, semantic_ch) {
            self.out
                .write_foxglove(("semantic", ch), s, t, &image("mono8", 1, l.data.clone()))?;
        }
        if let (Some(cam), Some(ch)) = (self.meta.camera, self.camera_ch) {
            self.out
                .write_foxglove(("camera", ch), s, t, &calibration(&cam, stamp))?;
        }
        let height = self.meta.camera.map_or(0.0, |c| c.camera_height);
        self.out.write_foxglove(
            ("tf", self.tf_ch),
            s,
            t,
            &transforms(&record.pose, height, stamp),
        )?;
        self.trajectory.push(Point3 {
            x: f64::from(p.x),
            y: f64::from(p.y),
            z: MARKER_HEIGHT,
        });
        let goal = self
            .meta
            .map
            .zip(record.goal_cell)
            .map(|(m, cell)| m.cell_centre(cell));
        self.out.write_foxglove(
            ("markers", self.markers_ch),
            s,
            t,
            &markers(&self.trajectory, goal, stamp),
        )?;
        self.last_step = Some(s);
        self.steps += 1;
        Ok(())
    }

    /// Records map snapshots as [`record_placed_maps`](Self::record_placed_maps),
    /// none of them placed (all `l2m.tensor` arrays).
    pub fn record_maps(&mut self, step: u32, maps: &[(&str, &Array<f32>)]) -> Result<()> {
        let placed: Vec<(&str, &Array<f32>, Option<GridPlacement>)> =
            maps.iter().map(|&(n, a)| (n, a, None)).collect();
        self.record_placed_maps(step, &placed)
    }

    /// Records map snapshots (`C x H x W` arrays, any names) for `step`,
    /// which must be the step recorded last; call it once per step. Whether
    /// a snapshot is due is up to the caller ([`snapshot_due`](Self::snapshot_due)),
    /// e.g. to add one at the final step.
    /// A snapshot with a [`GridPlacement`] is stored as a `foxglove.Grid`,
    /// one without as an `l2m.tensor` array; a name keeps the kind of its
    /// first snapshot.
    pub fn record_placed_maps(
        &mut self,
        step: u32,
        maps: &[(&str, &Array<f32>, Option<GridPlacement>)],
    ) -> Result<()> {
        if self.last_step != Some(step) {
            return Err(Error::invalid(
                "map snapshot",
                format!(
                    "step {step} is not the step recorded last ({:?})",
                    self.last_step
                ),
            ));
        }
        if self.snapshot_step == Some(step) {
            return Err(Error::invalid(
                "map snapshot",
                format!("step {step} already has its snapshots"),
            ));
        }
        for (k, (name, a, place)) in maps.iter().enumerate() {
            check_map_name(name)?;
            if let Some(p) = place {
                p.check(name)?;
            }
            if maps[..k].iter().any(|(n, _, _)| n == name) {
                return Err(Error::invalid(
                    "map snapshot",
                    format!("map `{name}` given twice at step {step}"),
                ));
            }
            if a.shape().len() != 3 {
                return Err(Error::Shape {
                    field: format!("map `{name}`"),
                    expected: "[C, H, W]".into(),
                    found: shape_str(a.shape()),
                });
            }
        }
        for (name, a, place) in maps {
            let (name, place) = (*name, place.as_ref());
            let ch = match self.maps.get(name) {
                Some(&ch) => ch,
                None => {
                    let topic = format!("{}{name}", topics::MAP_PREFIX);
                    let ch = match place {
                        Some(p) => self.out.add_foxglove_channel_with::<Grid>(
                            &topic,
                            BTreeMap::from([(ROWS_REVERSED.to_string(), p.reversed().to_string())]),
                        )?,
                        None => self.out.add_tensor_channel(
                            &topic,
                            Dtype::F32,
                            &["channel", "row", "col"],
                            &format!("map snapshot `{name}`"),
                        )?,
                    };
                    self.maps.insert(name.to_string(), ch);
                    self.grids.insert(ch, place.map(GridPlacement::reversed));
                    ch
                }
            };
            let field = format!("map `{name}`");
            match (place, self.grids.get(&ch).copied().flatten()) {
                (Some(p), Some(reversed)) if reversed == p.reversed() => {
                    let grid = grid_message(a, p, Some(timestamp(u64::from(step))));
                    self.out
                        .write_foxglove((&field, ch), step, u64::from(step), &grid)?;
                }
                (None, None) => self.out.write_tensor(
                    (&field, ch),
                    step,
                    u64::from(step),
                    self.meta.episode_index,
                    step,
                    a.shape(),
                    a.data(),
                )?,
                _ => {
                    return Err(Error::invalid(
                        "map snapshot",
                        format!(
                            "map `{name}` at step {step}: placed and unplaced snapshots (or rows in both orders) cannot share a channel"
                        ),
                    ));
                }
            }
            self.snapshots += 1;
        }
        self.snapshot_step = Some(step);
        Ok(())
    }

    /// Writes the metadata (with the episode `record`) and the summary, and
    /// renames the file into place.
    pub fn finish(self, record: &serde_json::Value) -> Result<EpisodeInfo> {
        let info = EpisodeInfo {
            format_version: EPISODE_FORMAT_VERSION,
            meta: self.meta,
            steps: self.steps,
            snapshots: self.snapshots,
            map_names: self.maps.keys().cloned().collect(),
            record: record.clone(),
        };
        self.out.finish(EPISODE_METADATA, info.to_metadata())?;
        Ok(info)
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
enum Stream {
    Step,
    Rgb,
    Depth,
    Semantic,
    Map(String),
}

impl Stream {
    fn from_topic(topic: &str) -> Option<Self> {
        Some(match topic {
            topics::STEP => Self::Step,
            topics::RGB => Self::Rgb,
            topics::DEPTH => Self::Depth,
            topics::SEMANTIC => Self::Semantic,
            t => Self::Map(t.strip_prefix(topics::MAP_PREFIX)?.to_string()),
        })
    }

    fn topic(&self) -> String {
        match self {
            Self::Step => topics::STEP.into(),
            Self::Rgb => topics::RGB.into(),
            Self::Depth => topics::DEPTH.into(),
            Self::Semantic => topics::SEMANTIC.into(),
            Self::Map(n) => format!("{}{n}", topics::MAP_PREFIX),
        }
    }
}

enum PartData {
    Step(StepRecord),
    U8(Array<u8>),
    F32(Array<f32>),
}

struct Part {
    step: u32,
    stream: Stream,
    data: PartData,
}

#[derive(Default)]
struct StepParts {
    record: Option<StepRecord>,
    rgb: Option<Array<u8>>,
    depth: Option<Array<f32>>,
    semantic: Option<Array<u8>>,
    maps: BTreeMap<String, Array<f32>>,
}

/// The pixels of a recorded image message as an `[H, W]` or `[H, W, 3]`
/// array, with the encoding, row stride and size checked.
fn raw_image_part(stream: &Stream, m: &RawImage) -> std::result::Result<PartData, String> {
    let (want, bpp) = match stream {
        Stream::Rgb => ("rgb8", 3),
        Stream::Depth => ("32FC1", 4),
        _ => ("mono8", 1),
    };
    if m.encoding != want {
        return Err(format!("encoding `{}`, expected `{want}`", m.encoding));
    }
    let (w, h) = (m.width as usize, m.height as usize);
    let row = w.checked_mul(bpp);
    let len = row.and_then(|r| r.checked_mul(h));
    if row != Some(m.step as usize) || len != Some(m.data.len()) {
        return Err(format!(
            "{w} x {h} {want} image with row stride {} and {} bytes (expected {} bytes per row, {} in all)",
            m.step,
            m.data.len(),
            w.saturating_mul(bpp),
            w.saturating_mul(bpp).saturating_mul(h)
        ));
    }
    let sized = "the checked sizes make an array";
    Ok(match stream {
        Stream::Rgb => PartData::U8(Array::new(vec![h, w, 3], m.data.to_vec()).expect(sized)),
        Stream::Depth => {
            let d = m
                .data
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            PartData::F32(Array::new(vec![h, w], d).expect(sized))
        }
        _ => PartData::U8(Array::new(vec![h, w], m.data.to_vec()).expect(sized)),
    })
}

/// A ROS 2 `sensor_msgs/msg/Image` as the equivalent `foxglove.RawImage`
/// (little-endian pixels only).
fn ros2_raw_image(data: &[u8]) -> std::result::Result<RawImage, String> {
    let m = crate::bag::msgs::image(crate::bag::msgs::Codec::Ros2, data)?;
    if m.big_endian {
        return Err("a big-endian image (recordings hold little-endian pixels)".into());
    }
    Ok(RawImage {
        timestamp: None,
        frame_id: m.frame_id,
        width: m.width,
        height: m.height,
        encoding: m.encoding,
        step: m.step,
        data: m.data.into_owned().into(),
    })
}

struct Decoder<'a> {
    path: &'a Path,
    streams: &'a HashMap<u16, Stream>,
    /// The image channels in ROS 2 CDR (the depth of version 3).
    ros2: &'a std::collections::HashSet<u16>,
    /// The map channels stored as `foxglove.Grid`, with their row order.
    grids: &'a HashMap<u16, bool>,
}

impl Decoder<'_> {
    fn corrupt(&self, stream: &Stream, detail: String) -> Error {
        Error::Corrupt {
            path: self.path.to_path_buf(),
            topic: stream.topic(),
            detail,
        }
    }

    fn decode(&self, header: &mcap::records::MessageHeader, data: &[u8]) -> Result<Option<Part>> {
        let Some(stream) = self.streams.get(&header.channel_id) else {
            return Ok(None);
        };
        let (step, data) = match stream {
            Stream::Step => {
                let r: StepRecord = serde_json::from_slice(data).map_err(|e| {
                    self.corrupt(
                        stream,
                        format!("invalid step JSON at log time {}: {e}", header.log_time),
                    )
                })?;
                (r.step, PartData::Step(r))
            }
            Stream::Rgb | Stream::Depth | Stream::Semantic => {
                let at = |d: String| {
                    self.corrupt(stream, format!("at log time {}: {d}", header.log_time))
                };
                let image = if self.ros2.contains(&header.channel_id) {
                    ros2_raw_image(data).map_err(at)?
                } else {
                    <RawImage as foxglove::Decode>::decode(data)
                        .map_err(|e| at(format!("not a foxglove.RawImage: {e}")))?
                };
                let step = u32::try_from(header.log_time)
                    .map_err(|_| at("the log time is not a step index".into()))?;
                (step, raw_image_part(stream, &image).map_err(at)?)
            }
            Stream::Map(_) if self.grids.contains_key(&header.channel_id) => {
                let at = |d: String| {
                    self.corrupt(stream, format!("at log time {}: {d}", header.log_time))
                };
                let grid = <Grid as foxglove::Decode>::decode(data)
                    .map_err(|e| at(format!("not a foxglove.Grid: {e}")))?;
                let step = u32::try_from(header.log_time)
                    .map_err(|_| at("the log time is not a step index".into()))?;
                let reversed = self.grids[&header.channel_id];
                (step, PartData::F32(grid_part(&grid, reversed).map_err(at)?))
            }
            Stream::Map(_) => {
                let v = tensor::decode(data).map_err(|d| {
                    self.corrupt(stream, format!("at log time {}: {d}", header.log_time))
                })?;
                let arr = v
                    .to_array::<f32>()
                    .map(PartData::F32)
                    .map_err(|d| self.corrupt(stream, d))?;
                (v.step, arr)
            }
        };
        if u64::from(step) != header.log_time {
            return Err(self.corrupt(
                stream,
                format!("message at log time {} says step {step}", header.log_time),
            ));
        }
        Ok(Some(Part {
            step,
            stream: stream.clone(),
            data,
        }))
    }

    fn add(&self, parts: &mut StepParts, part: Part) -> Result<()> {
        fn put<T>(slot: &mut Option<T>, v: T) -> bool {
            let fresh = slot.is_none();
            *slot = Some(v);
            fresh
        }
        let stream = part.stream.clone();
        let fresh = match (part.stream, part.data) {
            (Stream::Step, PartData::Step(r)) => put(&mut parts.record, r),
            (Stream::Rgb, PartData::U8(a)) => put(&mut parts.rgb, a),
            (Stream::Depth, PartData::F32(a)) => put(&mut parts.depth, a),
            (Stream::Semantic, PartData::U8(a)) => put(&mut parts.semantic, a),
            (Stream::Map(name), PartData::F32(a)) => parts.maps.insert(name, a).is_none(),
            _ => unreachable!("decode picks the data kind from the stream"),
        };
        if !fresh {
            return Err(self.corrupt(&stream, format!("step {} has two messages", part.step)));
        }
        Ok(())
    }

    fn image<T>(&self, stream: Stream, a: Array<T>, channels: usize) -> Result<Image<T>> {
        let s = a.shape().to_vec();
        let ok = if channels == 3 {
            s.len() == 3 && s[2] == 3
        } else {
            s.len() == 2
        };
        if !ok {
            return Err(self.corrupt(
                &stream,
                format!(
                    "shape {} is not an H x W{} image",
                    shape_str(&s),
                    if channels == 3 { " x 3" } else { "" }
                ),
            ));
        }
        Ok(Image::from_vec(s[1], s[0], channels, a.into_parts().1))
    }

    fn finish(&self, step: u32, p: StepParts) -> Result<RecordedStep> {
        let missing = |s: Stream| self.corrupt(&s, format!("step {step} has no message"));
        Ok(RecordedStep {
            record: p.record.ok_or_else(|| missing(Stream::Step))?,
            rgb: self.image(Stream::Rgb, p.rgb.ok_or_else(|| missing(Stream::Rgb))?, 3)?,
            depth: self.image(
                Stream::Depth,
                p.depth.ok_or_else(|| missing(Stream::Depth))?,
                1,
            )?,
            semantic: p
                .semantic
                .map(|a| self.image(Stream::Semantic, a, 1))
                .transpose()?,
            maps: p.maps,
        })
    }
}

/// Reads an episode recording written by [`EpisodeRecorder`]; validation on
/// open and streaming as for [`crate::DatasetReader`].
pub struct EpisodeReader<R = BufReader<File>> {
    file: McapFile<R>,
    info: EpisodeInfo,
    streams: HashMap<u16, Stream>,
    grids: HashMap<u16, bool>,
    ros2: std::collections::HashSet<u16>,
}

impl EpisodeReader<BufReader<File>> {
    /// Opens and validates `path`.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        Self::from_reader(container::open_buffered(path)?, path)
    }
}

impl<R: Read + Seek> EpisodeReader<R> {
    /// Like [`open`](EpisodeReader::open) over any seekable reader; `name`
    /// is used in error messages.
    pub fn from_reader(reader: R, name: impl AsRef<Path>) -> Result<Self> {
        let path = name.as_ref();
        let (file, meta) = container::open_kind(reader, path, EPISODE_METADATA, "episode")?;
        let info = EpisodeInfo::from_metadata(&meta, path)?;
        for topic in [topics::STEP, topics::RGB, topics::DEPTH] {
            let found = file.message_count(topic);
            if found != info.steps {
                return Err(Error::Corrupt {
                    path: path.to_path_buf(),
                    topic: topic.into(),
                    detail: format!(
                        "{found} messages, the metadata promises {} steps",
                        info.steps
                    ),
                });
            }
        }
        let streams = file
            .summary
            .channels
            .iter()
            .filter_map(|(&id, c)| Stream::from_topic(&c.topic).map(|s| (id, s)))
            .collect();
        let grids = file
            .summary
            .channels
            .iter()
            .filter(|(_, c)| c.schema.as_ref().is_some_and(|s| s.name == "foxglove.Grid"))
            .map(|(&id, c)| {
                let reversed = c.metadata.get(ROWS_REVERSED).map(String::as_str) == Some("true");
                (id, reversed)
            })
            .collect();
        let ros2 = file
            .summary
            .channels
            .iter()
            .filter(|(_, c)| c.message_encoding == "cdr")
            .map(|(&id, _)| id)
            .collect();
        Ok(Self {
            file,
            info,
            streams,
            grids,
            ros2,
        })
    }

    /// The file-level metadata.
    pub fn info(&self) -> &EpisodeInfo {
        &self.info
    }

    /// The episode record stored at finish.
    pub fn record(&self) -> &serde_json::Value {
        &self.info.record
    }

    /// Streams the steps in order.
    pub fn steps(&mut self) -> Result<Steps<'_, R>> {
        let cursor = container::cursor(
            &mut self.file.reader,
            &self.file.path,
            &self.file.summary,
            None,
        )?;
        Ok(Steps {
            dec: Decoder {
                path: &self.file.path,
                streams: &self.streams,
                ros2: &self.ros2,
                grids: &self.grids,
            },
            cursor,
            pending: None,
            failed: false,
        })
    }
}

/// Iterator over the steps of a recording; see [`EpisodeReader::steps`].
/// Stops after the first error.
pub struct Steps<'a, R> {
    dec: Decoder<'a>,
    cursor: MessageCursor<'a, R>,
    pending: Option<Part>,
    failed: bool,
}

impl<R: Read + Seek> Steps<'_, R> {
    fn next_step(&mut self) -> Option<Result<RecordedStep>> {
        let mut current: Option<(u32, StepParts)> = None;
        loop {
            let part = match self.pending.take() {
                Some(p) => p,
                None => match self.cursor.next_with(|h, d| self.dec.decode(h, d)) {
                    None => break,
                    Some(Err(e)) => return Some(Err(e)),
                    Some(Ok(None)) => continue,
                    Some(Ok(Some(p))) => p,
                },
            };
            match &mut current {
                Some((s, parts)) if *s == part.step => {
                    if let Err(e) = self.dec.add(parts, part) {
                        return Some(Err(e));
                    }
                }
                Some(_) => {
                    self.pending = Some(part);
                    break;
                }
                None => {
                    let mut parts = StepParts::default();
                    let s = part.step;
                    if let Err(e) = self.dec.add(&mut parts, part) {
                        return Some(Err(e));
                    }
                    current = Some((s, parts));
                }
            }
        }
        current.map(|(s, parts)| self.dec.finish(s, parts))
    }
}

impl<R: Read + Seek> Iterator for Steps<'_, R> {
    type Item = Result<RecordedStep>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        let r = self.next_step();
        if matches!(r, Some(Err(_))) {
            self.failed = true;
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_put_every_cell_where_the_placement_says() {
        let (c, h, w) = (2usize, 3usize, 4usize);
        let a = Array::new(vec![c, h, w], (0..c * h * w).map(|v| v as f32).collect()).unwrap();
        let cell = 0.1f64;
        for (yaw, flip) in [(0.3f64, false), (0.3, true), (-2.0, true), (1.2, false)] {
            let col = [cell * yaw.cos(), cell * yaw.sin()];
            // Rows 90 degrees clockwise from columns (l2m's maps) or counter-clockwise.
            let row = if flip {
                [col[1], -col[0]]
            } else {
                [-col[1], col[0]]
            };
            let p = GridPlacement {
                frame_id: frames::MAP.into(),
                origin: [1.5, -0.25],
                col_step: col,
                row_step: row,
            };
            assert_eq!(p.reversed(), flip);
            let g = grid_message(&a, &p, None);
            let pose = g.pose.unwrap();
            let (pos, q) = (pose.position.unwrap(), pose.orientation.unwrap());
            let theta = 2.0 * q.z.atan2(q.w);
            let back = grid_part(&g, flip).unwrap();
            assert_eq!(back, a);
            for r in 0..h {
                for k in 0..w {
                    let want = [
                        p.origin[0] + k as f64 * col[0] + r as f64 * row[0],
                        p.origin[1] + k as f64 * col[1] + r as f64 * row[1],
                    ];
                    let gr = if flip { h - 1 - r } else { r };
                    let (lx, ly) = ((k as f64 + 0.5) * cell, (gr as f64 + 0.5) * cell);
                    let got = [
                        pos.x + lx * theta.cos() - ly * theta.sin(),
                        pos.y + lx * theta.sin() + ly * theta.cos(),
                    ];
                    assert!((got[0] - want[0]).abs() < 1e-9 && (got[1] - want[1]).abs() < 1e-9);
                    // The cell's values sit at its offset.
                    let at = gr * g.row_stride as usize + k * g.cell_stride as usize;
                    for ch in 0..c {
                        let b = &g.data[at + 4 * ch..at + 4 * ch + 4];
                        let v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                        assert_eq!(v, a.data()[(ch * h + r) * w + k]);
                    }
                }
            }
        }
        let skew = GridPlacement {
            frame_id: frames::MAP.into(),
            origin: [0.0, 0.0],
            col_step: [0.1, 0.0],
            row_step: [0.05, 0.1],
        };
        assert!(skew.check("m").is_err());
    }

    #[test]
    fn recorded_images_are_checked_before_use() {
        let img = |encoding: &str, w: u32, h: u32, step: u32, bytes: usize| RawImage {
            timestamp: None,
            frame_id: frames::CAMERA.into(),
            width: w,
            height: h,
            encoding: encoding.into(),
            step,
            data: vec![7u8; bytes].into(),
        };
        let depth = raw_image_part(&Stream::Depth, &img("32FC1", 3, 2, 12, 24)).unwrap();
        assert!(matches!(depth, PartData::F32(a) if a.shape() == [2, 3]));
        let rgb = raw_image_part(&Stream::Rgb, &img("rgb8", 3, 2, 9, 18)).unwrap();
        assert!(matches!(rgb, PartData::U8(a) if a.shape() == [2, 3, 3]));
        for (stream, m, says) in [
            (
                Stream::Rgb,
                img("bgr8", 3, 2, 9, 18),
                "encoding `bgr8`, expected `rgb8`",
            ),
            (Stream::Depth, img("32FC1", 3, 2, 16, 32), "row stride 16"),
            (Stream::Depth, img("32FC1", 3, 2, 12, 20), "20 bytes"),
            (
                Stream::Semantic,
                img("mono8", u32::MAX, u32::MAX, 0, 4),
                "bytes",
            ),
        ] {
            match raw_image_part(&stream, &m) {
                Err(e) => assert!(e.contains(says), "{e}"),
                Ok(_) => panic!("{m:?} was accepted"),
            }
        }
    }

    #[test]
    fn map_names_are_checked() {
        for ok in ["ego_sem", "global/uncertainty", "a.b-c"] {
            check_map_name(ok).unwrap();
        }
        for bad in ["", "/x", "x/", "sp ace", "é"] {
            assert!(check_map_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn step_json_uses_reference_action_names() {
        let r = StepRecord {
            step: 3,
            pose: Pose2 {
                x: 1.0,
                y: 2.0,
                yaw: 0.5,
            },
            action: Some(Action::TurnLeft),
            goal_cell: Some([10, 20]),
            stop: false,
            extra: serde_json::Value::Null,
        };
        let v: serde_json::Value = serde_json::to_value(&r).unwrap();
        assert_eq!(v["action"], "TURN_LEFT");
        assert_eq!(v["goal_cell"], serde_json::json!([10, 20]));
        assert_eq!(v["pose"]["yaw"], 0.5);
        assert_eq!(
            Stream::from_topic("/map/ego/sem"),
            Some(Stream::Map("ego/sem".into()))
        );
        assert_eq!(Stream::from_topic("/other"), None);
    }
}
