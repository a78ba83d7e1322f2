//! Episode recordings: one MCAP file per evaluation episode with, per step,
//! the observation (RGB, depth, optional ground-truth labels), the step
//! record (pose, action, goal cell, stop decision) and, every
//! `snapshot_interval` steps, named map snapshots; the episode record (any
//! JSON) goes into the file metadata when the recorder finishes.
//!
//! Every message of step `s` has `log_time = publish_time = sequence = s`.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::Path;

use l2m_core::image::{DepthImage, Image, LabelImage, RgbImage};
use l2m_core::{Action, Pose2};
use serde::{Deserialize, Serialize};

use crate::container::{self, AtomicMcap, McapFile, MessageCursor};
use crate::error::{Error, Result};
use crate::tensor::{self, Array, Dtype, shape_str};

/// Version of the episode layout written by this build; readers reject others.
pub const EPISODE_FORMAT_VERSION: u32 = 1;
/// Name of the file-level metadata record.
pub const EPISODE_METADATA: &str = "l2m.episode";
/// The MCAP header profile of episode files.
pub const EPISODE_PROFILE: &str = "l2m.episode";

/// The channel topics of an episode file.
pub mod topics {
    /// The step record (JSON, [`StepRecord`](super::StepRecord)).
    pub const STEP: &str = "/step";
    /// RGB, u8, `[H, W, 3]`.
    pub const RGB: &str = "/rgb";
    /// Planar depth in metres, f32, `[H, W]`.
    pub const DEPTH: &str = "/depth";
    /// Ground-truth image labels, u8, `[H, W]` (only if recorded).
    pub const SEMANTIC: &str = "/semantic";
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
}

impl EpisodeMeta {
    /// Meta with no parameters.
    pub fn new(episode_index: u64, snapshot_interval: u32) -> Self {
        Self {
            episode_index,
            snapshot_interval,
            params: serde_json::Value::Null,
        }
    }
}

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
            ("record".to_string(), json(&self.record)),
        ])
    }

    fn from_metadata(m: &BTreeMap<String, String>, path: &Path) -> Result<Self> {
        const R: &str = EPISODE_METADATA;
        let version = container::field(m, path, R, "format_version")?;
        if version != EPISODE_FORMAT_VERSION.to_string() {
            return Err(Error::UnsupportedVersion {
                path: path.to_path_buf(),
                kind: EPISODE_METADATA,
                found: version.to_string(),
                expected: EPISODE_FORMAT_VERSION,
            });
        }
        Ok(Self {
            format_version: EPISODE_FORMAT_VERSION,
            meta: EpisodeMeta {
                episode_index: container::parse_field(m, path, R, "episode_index")?,
                snapshot_interval: container::parse_field(m, path, R, "snapshot_interval")?,
                params: container::json_field(m, path, R, "params")?,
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
    maps: BTreeMap<String, u16>,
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
        let rgb_ch = out.add_tensor_channel(
            topics::RGB,
            Dtype::U8,
            &["height", "width", "channel"],
            "RGB observation, 0..255, row 0 at the top",
        )?;
        let depth_ch = out.add_tensor_channel(
            topics::DEPTH,
            Dtype::F32,
            &["height", "width"],
            "planar depth observation in metres, 0 where nothing is within range",
        )?;
        Ok(Self {
            out,
            meta,
            step_ch,
            rgb_ch,
            depth_ch,
            semantic_ch: None,
            maps: BTreeMap::new(),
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
            (Some(_), None) => Some(self.out.add_tensor_channel(
                topics::SEMANTIC,
                Dtype::U8,
                &["height", "width"],
                "ground-truth image labels, 27-class indices",
            )?),
            (_, ch) => ch,
        };
        self.semantic_ch = semantic_ch;
        let id = self.meta.episode_index;
        let t = u64::from(s);
        self.out.write_raw(self.step_ch, s, t, &json)?;
        let (h, w) = (rgb.height, rgb.width);
        self.out
            .write_tensor(("rgb", self.rgb_ch), s, t, id, s, &[h, w, 3], &rgb.data)?;
        self.out
            .write_tensor(("depth", self.depth_ch), s, t, id, s, &[h, w], &depth.data)?;
        if let (Some(l), Some(ch)) = (semantic, semantic_ch) {
            self.out
                .write_tensor(("semantic", ch), s, t, id, s, &[h, w], &l.data)?;
        }
        self.last_step = Some(s);
        self.steps += 1;
        Ok(())
    }

    /// Records map snapshots (`C x H x W` arrays, any names) for `step`,
    /// which must be the step recorded last; call it once per step. Whether
    /// a snapshot is due is up to the caller ([`snapshot_due`](Self::snapshot_due)),
    /// e.g. to add one at the final step.
    pub fn record_maps(&mut self, step: u32, maps: &[(&str, &Array<f32>)]) -> Result<()> {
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
        for (k, (name, a)) in maps.iter().enumerate() {
            check_map_name(name)?;
            if maps[..k].iter().any(|(n, _)| n == name) {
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
        for (name, a) in maps {
            let ch = match self.maps.get(*name) {
                Some(&ch) => ch,
                None => {
                    let topic = format!("{}{name}", topics::MAP_PREFIX);
                    let ch = self.out.add_tensor_channel(
                        &topic,
                        Dtype::F32,
                        &["channel", "row", "col"],
                        &format!("map snapshot `{name}`"),
                    )?;
                    self.maps.insert(name.to_string(), ch);
                    ch
                }
            };
            let field = format!("map `{name}`");
            self.out.write_tensor(
                (&field, ch),
                step,
                u64::from(step),
                self.meta.episode_index,
                step,
                a.shape(),
                a.data(),
            )?;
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

struct Decoder<'a> {
    path: &'a Path,
    streams: &'a HashMap<u16, Stream>,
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
            _ => {
                let v = tensor::decode(data).map_err(|d| {
                    self.corrupt(stream, format!("at log time {}: {d}", header.log_time))
                })?;
                let arr = match stream {
                    Stream::Rgb | Stream::Semantic => v.to_array::<u8>().map(PartData::U8),
                    _ => v.to_array::<f32>().map(PartData::F32),
                }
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
        Ok(Self {
            file,
            info,
            streams,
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
