//! Offline training data: one MCAP file per collection shard, one channel per
//! stream, streamed back sequence by sequence.
//!
//! Layout (see `docs/formats.md (MCAP section)`): every frame of every sequence writes
//! one message on each of [`topics::ALL`] (and [`topics::SEGM_PROJ`] when the
//! file carries the projected segmentation), all with
//! `log_time = publish_time = sequence_id * steps_per_sequence + step` (a
//! global step counter, identical whichever shard wrote the frame) and the
//! MCAP `sequence` field set to the frame's index in the file. The file-level
//! metadata record [`DATASET_METADATA`] is written when the writer finishes.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};

use l2m_core::Pose2;
use l2m_core::classes::{NUM_OCCUPANCY, NUM_SEMANTIC};
use l2m_core::image::{DepthImage, Image, LabelImage, RgbImage};
use serde::{Deserialize, Serialize};

use crate::container::{self, AtomicMcap, McapFile, MessageCursor};
use crate::error::{Error, Result};
use crate::shard::Shard;
use crate::tensor::{self, Array, Dtype, shape_str};

/// Version of the dataset layout written by this build; readers reject others.
pub const DATASET_FORMAT_VERSION: u32 = 1;
/// Name of the file-level metadata record.
pub const DATASET_METADATA: &str = "l2m.dataset";
/// The MCAP header profile of dataset files.
pub const DATASET_PROFILE: &str = "l2m.dataset";

/// The channel topics of a dataset file.
pub mod topics {
    /// Pose, scene and ids (JSON).
    pub const POSE: &str = "/pose";
    /// RGB, u8, `[H, W, 3]`.
    pub const RGB: &str = "/rgb";
    /// Planar depth in metres, f32, `[H, W]`.
    pub const DEPTH: &str = "/depth";
    /// Ground-truth image labels (27 classes), u8, `[H, W]`.
    pub const LABELS: &str = "/labels";
    /// Single-view occupancy crop, f32, `[3, h, w]`.
    pub const OCC_SINGLE: &str = "/occ_single";
    /// Accumulated occupancy crop (the network input), f32, `[3, h, w]`.
    pub const OCC_ACCUM: &str = "/occ_accum";
    /// Ground-truth occupancy crop (3 classes), u8, `[1, h, w]`.
    pub const GT_OCC: &str = "/gt_occ";
    /// Ground-truth semantic crop (27 classes), u8, `[1, h, w]`.
    pub const GT_SEM: &str = "/gt_sem";
    /// Projected image segmentation, f32, `[27, h, w]` (optional per file).
    pub const SEGM_PROJ: &str = "/segm_proj";
    /// The channels every frame has, in the order they are written.
    pub const ALL: [&str; 8] = [
        POSE, RGB, DEPTH, LABELS, OCC_SINGLE, OCC_ACCUM, GT_OCC, GT_SEM,
    ];
}

/// One stored frame (step) of a training sequence.
///
/// Images are interleaved `H x W x C` ([`l2m_core::Image`]); map crops are
/// `C x H x W` [`Array`]s. Sizes are not fixed by the format (128 x 128
/// images and 64 x 64 crops by default) but must be the same for every frame
/// of a file.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameSample {
    /// The sequence (window) id; unique and increasing within a dataset.
    pub sequence_id: u64,
    /// Step within the sequence, `0..steps_per_sequence`.
    pub step: u32,
    /// The scene (house) id.
    pub scene_id: String,
    /// The agent pose.
    pub pose: Pose2,
    /// RGB at the segmenter size, 3 channels.
    pub rgb: RgbImage,
    /// Planar depth, metres (quirk Q5 fixed), 1 channel, same size as `rgb`.
    pub depth: DepthImage,
    /// Ground-truth image labels (27 classes), 1 channel, same size as `rgb`.
    pub labels: LabelImage,
    /// Single-view occupancy crop, `3 x h x w`.
    pub occ_single: Array<f32>,
    /// Accumulated occupancy crop, `3 x h x w`.
    pub occ_accum: Array<f32>,
    /// Ground-truth occupancy crop, `1 x h x w`, class indices.
    pub gt_occ: Array<u8>,
    /// Ground-truth semantic crop, `1 x h x w`, class indices.
    pub gt_sem: Array<u8>,
    /// Projected segmentation `27 x h x w`, if the file carries it.
    pub segm_proj: Option<Array<f32>>,
}

/// What a dataset writer is told about the collection run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetMeta {
    /// The preset name (`paper`, `small`, ...).
    pub preset: String,
    /// The collection seed.
    pub seed: u64,
    /// Which shard this file holds (`0/1` for a whole run).
    pub shard: Shard,
    /// Frames per sequence (`T = 10` in the reference).
    pub steps_per_sequence: u32,
    /// Free-form collection parameters (split, houses, sizes, ...), stored
    /// as JSON; merging requires them to be equal across shards.
    pub params: serde_json::Value,
}

/// The file-level metadata of a finished dataset file.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetInfo {
    /// The layout version ([`DATASET_FORMAT_VERSION`]).
    pub format_version: u32,
    /// The run description given to the writer.
    pub meta: DatasetMeta,
    /// Number of sequences.
    pub sequences: u64,
    /// Number of frames (`sequences * steps_per_sequence`).
    pub frames: u64,
    /// True if every frame has the projected segmentation.
    pub has_segm_proj: bool,
    /// The sequence ids in file order (strictly increasing).
    pub sequence_ids: Vec<u64>,
}

impl DatasetInfo {
    fn to_metadata(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        let mut put = |k: &str, v: String| {
            m.insert(k.to_string(), v);
        };
        put("format_version", self.format_version.to_string());
        put("preset", self.meta.preset.clone());
        put("seed", self.meta.seed.to_string());
        put("shard", self.meta.shard.to_string());
        put(
            "steps_per_sequence",
            self.meta.steps_per_sequence.to_string(),
        );
        put("sequences", self.sequences.to_string());
        put("frames", self.frames.to_string());
        put("has_segm_proj", self.has_segm_proj.to_string());
        put("depth_unit", "m".to_string());
        put(
            "params",
            serde_json::to_string(&self.meta.params).expect("JSON values serialise"),
        );
        put(
            "sequence_ids",
            serde_json::to_string(&self.sequence_ids).expect("ids serialise"),
        );
        m
    }

    fn from_metadata(m: &BTreeMap<String, String>, path: &Path) -> Result<Self> {
        const R: &str = DATASET_METADATA;
        let version = container::field(m, path, R, "format_version")?;
        if version != DATASET_FORMAT_VERSION.to_string() {
            return Err(Error::UnsupportedVersion {
                path: path.to_path_buf(),
                kind: DATASET_METADATA,
                found: version.to_string(),
                expected: DATASET_FORMAT_VERSION,
            });
        }
        let unit = container::field(m, path, R, "depth_unit")?;
        if unit != "m" {
            return Err(Error::Metadata {
                path: path.to_path_buf(),
                record: R,
                field: "depth_unit".into(),
                detail: format!("depth must be stored in metres (`m`), the file says `{unit}`"),
            });
        }
        let info = Self {
            format_version: DATASET_FORMAT_VERSION,
            meta: DatasetMeta {
                preset: container::field(m, path, R, "preset")?.to_string(),
                seed: container::parse_field(m, path, R, "seed")?,
                shard: container::parse_field(m, path, R, "shard")?,
                steps_per_sequence: container::parse_field(m, path, R, "steps_per_sequence")?,
                params: container::json_field(m, path, R, "params")?,
            },
            sequences: container::parse_field(m, path, R, "sequences")?,
            frames: container::parse_field(m, path, R, "frames")?,
            has_segm_proj: container::parse_field(m, path, R, "has_segm_proj")?,
            sequence_ids: container::json_field(m, path, R, "sequence_ids")?,
        };
        let bad = |field: &str, detail: String| Error::Metadata {
            path: path.to_path_buf(),
            record: R,
            field: field.into(),
            detail,
        };
        if info.meta.steps_per_sequence == 0 {
            return Err(bad("steps_per_sequence", "must be at least 1".into()));
        }
        if info.sequence_ids.len() as u64 != info.sequences {
            return Err(bad(
                "sequence_ids",
                format!(
                    "lists {} ids but `sequences` is {}",
                    info.sequence_ids.len(),
                    info.sequences
                ),
            ));
        }
        if info.sequence_ids.windows(2).any(|w| w[0] >= w[1]) {
            return Err(bad(
                "sequence_ids",
                "ids are not strictly increasing".into(),
            ));
        }
        if Some(info.frames)
            != info
                .sequences
                .checked_mul(u64::from(info.meta.steps_per_sequence))
        {
            return Err(bad(
                "frames",
                format!(
                    "{} frames is not {} sequences x {} steps",
                    info.frames, info.sequences, info.meta.steps_per_sequence
                ),
            ));
        }
        Ok(info)
    }
}

/// The JSON message of the `/pose` channel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct PoseMessage {
    sequence_id: u64,
    step: u32,
    scene_id: String,
    x: f32,
    y: f32,
    yaw: f32,
}

fn pose_schema() -> serde_json::Value {
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "l2m.Pose",
        "description": "Agent pose of one frame: world frame x east, y north (metres), yaw counter-clockwise from +x (radians, (-pi, pi]).",
        "type": "object",
        "properties": {
            "sequence_id": {"type": "integer", "minimum": 0},
            "step": {"type": "integer", "minimum": 0},
            "scene_id": {"type": "string"},
            "x": {"type": "number"},
            "y": {"type": "number"},
            "yaw": {"type": "number"}
        },
        "required": ["sequence_id", "step", "scene_id", "x", "y", "yaw"]
    })
}

#[derive(Clone, Copy)]
struct Channels {
    pose: u16,
    rgb: u16,
    depth: u16,
    labels: u16,
    occ_single: u16,
    occ_accum: u16,
    gt_occ: u16,
    gt_sem: u16,
    segm_proj: u16,
}

/// The sizes every frame of one file shares.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct FrameShapes {
    image: (usize, usize),
    crop: (usize, usize),
    segm: bool,
}

fn shape_err(field: &str, expected: String, found: String) -> Error {
    Error::Shape {
        field: field.to_string(),
        expected,
        found,
    }
}

fn check_image<T>(
    field: &str,
    img: &Image<T>,
    channels: usize,
    hw: Option<(usize, usize)>,
) -> Result<(usize, usize)> {
    let (h, w) = hw.unwrap_or((img.height, img.width));
    if img.channels != channels
        || img.height != h
        || img.width != w
        || img.data.len() != h * w * channels
    {
        return Err(shape_err(
            field,
            format!("[{h}, {w}, {channels}] (H x W x C)"),
            format!(
                "[{}, {}, {}] with {} values",
                img.height,
                img.width,
                img.channels,
                img.data.len()
            ),
        ));
    }
    if h == 0 || w == 0 {
        return Err(shape_err(
            field,
            "a non-empty image".into(),
            format!("[{h}, {w}, {channels}]"),
        ));
    }
    Ok((h, w))
}

fn check_crop<T>(
    field: &str,
    a: &Array<T>,
    channels: usize,
    hw: Option<(usize, usize)>,
) -> Result<(usize, usize)> {
    let s = a.shape();
    let ok = s.len() == 3
        && s[0] == channels
        && s[1] > 0
        && s[2] > 0
        && hw.is_none_or(|(h, w)| s[1] == h && s[2] == w);
    if !ok {
        let expected = match hw {
            Some((h, w)) => format!("[{channels}, {h}, {w}] (C x H x W)"),
            None => format!("[{channels}, h, w] (C x H x W)"),
        };
        return Err(shape_err(field, expected, shape_str(s)));
    }
    Ok((s[1], s[2]))
}

impl FrameSample {
    /// Checks channel counts and that all images and all crops agree in
    /// size; with `expected`, also that they match it.
    fn shapes(&self, expected: Option<FrameShapes>) -> Result<FrameShapes> {
        let image = check_image("rgb", &self.rgb, 3, expected.map(|e| e.image))?;
        check_image("depth", &self.depth, 1, Some(image))?;
        check_image("labels", &self.labels, 1, Some(image))?;
        let crop = check_crop(
            "occ_single",
            &self.occ_single,
            NUM_OCCUPANCY,
            expected.map(|e| e.crop),
        )?;
        check_crop("occ_accum", &self.occ_accum, NUM_OCCUPANCY, Some(crop))?;
        check_crop("gt_occ", &self.gt_occ, 1, Some(crop))?;
        check_crop("gt_sem", &self.gt_sem, 1, Some(crop))?;
        if let Some(s) = &self.segm_proj {
            check_crop("segm_proj", s, NUM_SEMANTIC, Some(crop))?;
        }
        let shapes = FrameShapes {
            image,
            crop,
            segm: self.segm_proj.is_some(),
        };
        if let Some(e) = expected
            && e.segm != shapes.segm
        {
            return Err(shape_err(
                "segm_proj",
                if e.segm {
                    "present (as in the file's first frame)"
                } else {
                    "absent (as in the file's first frame)"
                }
                .into(),
                if shapes.segm { "present" } else { "absent" }.into(),
            ));
        }
        Ok(shapes)
    }
}

/// Writes one dataset file atomically: everything goes to
/// [`temp_path`](crate::temp_path)`(path)` and [`finish`](Self::finish)
/// renames it to `path`. A writer dropped (or a process killed) before
/// `finish` leaves only the incomplete temporary file, which
/// [`DatasetReader::open`] rejects as truncated.
pub struct DatasetWriter {
    out: AtomicMcap,
    meta: DatasetMeta,
    channels: Channels,
    shapes: Option<FrameShapes>,
    sequence_ids: Vec<u64>,
    frames: u64,
    /// The resume marker of a [`resume`](Self::resume)d file, removed by
    /// [`finish`](Self::finish).
    marker: Option<PathBuf>,
}

/// What [`DatasetWriter::resume`] found of an interrupted run.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Resumed {
    /// Whole sequences recovered from the interrupted run's temporary file
    /// and written again.
    pub sequences: u64,
    /// The largest recovered sequence id: the run goes on after it.
    pub last_id: Option<u64>,
    /// Why a temporary file that was there was not used, if it was not.
    pub note: Option<String>,
}

/// The marker beside a resumable temporary dataset file: the run's
/// [`DatasetMeta`] as JSON (`<name>.tmp.json`).
pub fn resume_marker(path: &Path) -> PathBuf {
    container::with_suffix(path, ".tmp.json")
}

impl DatasetWriter {
    /// Starts a dataset file that will appear at `path` when finished.
    pub fn create(path: impl AsRef<Path>, meta: DatasetMeta) -> Result<Self> {
        if meta.steps_per_sequence == 0 {
            return Err(Error::invalid(
                "dataset meta",
                "steps_per_sequence must be at least 1",
            ));
        }
        let mut out = AtomicMcap::create(path.as_ref(), DATASET_PROFILE)?;
        let pose = out.add_json_channel(topics::POSE, "l2m.Pose", &pose_schema())?;
        let hwc = ["height", "width", "channel"];
        let hw = ["height", "width"];
        let chw = ["channel", "row", "col"];
        let rgb = out.add_tensor_channel(
            topics::RGB,
            Dtype::U8,
            &hwc,
            "RGB image, 0..255, row 0 at the top",
        )?;
        let depth = out.add_tensor_channel(
            topics::DEPTH,
            Dtype::F32,
            &hw,
            "planar depth in metres, 0 where nothing is within range",
        )?;
        let labels = out.add_tensor_channel(
            topics::LABELS,
            Dtype::U8,
            &hw,
            "ground-truth image labels, 27-class indices",
        )?;
        let crop_doc = "egocentric crop: agent at ((h-1)/2, (w-1)/2) facing row 0, right = +col";
        let occ_single = out.add_tensor_channel(
            topics::OCC_SINGLE,
            Dtype::F32,
            &chw,
            &format!("single-view occupancy crop, 3 channels (void, occupied, free); {crop_doc}"),
        )?;
        let occ_accum = out.add_tensor_channel(
            topics::OCC_ACCUM,
            Dtype::F32,
            &chw,
            &format!("accumulated occupancy crop (network input), 3 channels (void, occupied, free); {crop_doc}"),
        )?;
        let gt_occ = out.add_tensor_channel(
            topics::GT_OCC,
            Dtype::U8,
            &chw,
            &format!("ground-truth occupancy crop, 1 channel of 3-class indices; {crop_doc}"),
        )?;
        let gt_sem = out.add_tensor_channel(
            topics::GT_SEM,
            Dtype::U8,
            &chw,
            &format!("ground-truth semantic crop, 1 channel of 27-class indices; {crop_doc}"),
        )?;
        let segm_proj = out.add_tensor_channel(
            topics::SEGM_PROJ,
            Dtype::F32,
            &chw,
            &format!("projected image segmentation, 27 class channels; {crop_doc}"),
        )?;
        Ok(Self {
            out,
            meta,
            channels: Channels {
                pose,
                rgb,
                depth,
                labels,
                occ_single,
                occ_accum,
                gt_occ,
                gt_sem,
                segm_proj,
            },
            shapes: None,
            sequence_ids: Vec::new(),
            frames: 0,
            marker: None,
        })
    }

    /// Like [`create`](Self::create), but continues an interrupted run of
    /// the same `meta`: when a killed writer left the temporary file
    /// together with a [`resume_marker`] holding this `meta`, the whole
    /// sequences in that file (up to where it was cut, each chunk's CRC
    /// checked) are written again into the new file, and
    /// [`Resumed::last_id`] says where the caller goes on. Since a sequence
    /// depends only on its id and the run's settings, the finished file is
    /// byte for byte the one an uninterrupted run writes. A temporary file
    /// of another run (or without a marker) is replaced, and
    /// [`Resumed::note`] says so.
    pub fn resume(path: impl AsRef<Path>, meta: DatasetMeta) -> Result<(Self, Resumed)> {
        let path = path.as_ref();
        let tmp = container::temp_path(path);
        let marker = resume_marker(path);
        // The interrupted file is moved aside while it is copied; a kill
        // during the copy leaves it there for the next attempt.
        let old = container::with_suffix(&tmp, ".old");
        let stamp = serde_json::to_string(&meta).expect("dataset meta serialises");
        let mut found = Resumed::default();
        let same_run = std::fs::read_to_string(&marker).is_ok_and(|m| m == stamp);
        let source = if old.is_file() && same_run {
            Some(old.clone())
        } else if tmp.is_file() && same_run {
            std::fs::rename(&tmp, &old)
                .map_err(|e| Error::io(&tmp, format!("renaming to {}", old.display()), e))?;
            Some(old.clone())
        } else {
            if tmp.is_file() || old.is_file() {
                found.note = Some(format!(
                    "{} is not this run's ({}); starting afresh",
                    tmp.display(),
                    if marker.is_file() {
                        "its marker holds other settings"
                    } else {
                        "no marker"
                    }
                ));
            }
            let _ = std::fs::remove_file(&old);
            None
        };
        l2m_core::fsio::write_atomic(&marker, stamp.as_bytes()).map_err(|e| {
            Error::io(
                e.path,
                format!("{} (the resume marker)", e.action),
                e.source,
            )
        })?;
        let steps = meta.steps_per_sequence;
        let mut w = Self::create(path, meta)?;
        w.marker = Some(marker);
        if let Some(src) = source {
            found.sequences = recover_sequences(&src, steps, &mut |seq| {
                let id = seq[0].sequence_id;
                w.write_sequence(&seq)?;
                found.last_id = Some(id);
                Ok(())
            })?;
            std::fs::remove_file(&src).map_err(|e| Error::io(&src, "removing", e))?;
        }
        Ok((w, found))
    }

    /// The temporary file being written.
    pub fn temp_path(&self) -> &Path {
        self.out.temp()
    }

    /// The path the file will have once finished.
    pub fn path(&self) -> &Path {
        self.out.path()
    }

    /// Sequences written so far.
    pub fn sequences_written(&self) -> u64 {
        self.sequence_ids.len() as u64
    }

    /// Writes one whole sequence: exactly `steps_per_sequence` frames with
    /// steps `0, 1, ...` in order, one sequence id and scene, the id larger
    /// than every id written before. Everything is validated before anything
    /// is written, so a rejected sequence leaves the file unchanged.
    pub fn write_sequence(&mut self, frames: &[FrameSample]) -> Result<()> {
        let t = self.meta.steps_per_sequence;
        let what = "sequence";
        if frames.len() != t as usize {
            return Err(Error::invalid(
                what,
                format!(
                    "{} frames given, the dataset stores {t} per sequence",
                    frames.len()
                ),
            ));
        }
        let id = frames[0].sequence_id;
        if let Some(&last) = self.sequence_ids.last()
            && id <= last
        {
            return Err(Error::invalid(
                what,
                format!(
                    "sequence id {id} is not larger than the previous id {last}; ids must be strictly increasing"
                ),
            ));
        }
        let base = id
            .checked_mul(u64::from(t))
            .and_then(|b| b.checked_add(u64::from(t)))
            .ok_or_else(|| {
                Error::invalid(
                    what,
                    format!("sequence id {id} x {t} steps overflows the u64 log time"),
                )
            })?
            - u64::from(t);
        if self.frames + u64::from(t) > u64::from(u32::MAX) {
            return Err(Error::invalid(
                what,
                "more than u32::MAX frames in one file",
            ));
        }
        let mut shapes = self.shapes;
        for (k, f) in frames.iter().enumerate() {
            if f.sequence_id != id || f.scene_id != frames[0].scene_id || f.step != k as u32 {
                return Err(Error::invalid(
                    what,
                    format!(
                        "frame {k} has sequence {} step {} scene `{}`, expected sequence {id} step {k} scene `{}`",
                        f.sequence_id, f.step, f.scene_id, frames[0].scene_id
                    ),
                ));
            }
            if !(f.pose.x.is_finite() && f.pose.y.is_finite() && f.pose.yaw.is_finite()) {
                return Err(Error::invalid(
                    what,
                    format!("frame {k} has a non-finite pose {:?}", f.pose),
                ));
            }
            shapes = Some(f.shapes(shapes)?);
        }
        self.shapes = shapes;
        let c = self.channels;
        for f in frames {
            let log_time = base + u64::from(f.step);
            let seq = self.frames as u32;
            let pose = PoseMessage {
                sequence_id: id,
                step: f.step,
                scene_id: f.scene_id.clone(),
                x: f.pose.x,
                y: f.pose.y,
                yaw: f.pose.yaw,
            };
            let json = serde_json::to_vec(&pose).expect("pose serialises");
            self.out.write_raw(c.pose, seq, log_time, &json)?;
            let (h, w) = (f.rgb.height, f.rgb.width);
            let o = &mut self.out;
            o.write_tensor(
                ("rgb", c.rgb),
                seq,
                log_time,
                id,
                f.step,
                &[h, w, 3],
                &f.rgb.data,
            )?;
            o.write_tensor(
                ("depth", c.depth),
                seq,
                log_time,
                id,
                f.step,
                &[h, w],
                &f.depth.data,
            )?;
            o.write_tensor(
                ("labels", c.labels),
                seq,
                log_time,
                id,
                f.step,
                &[h, w],
                &f.labels.data,
            )?;
            let arrays: [(&str, u16, &Array<f32>); 2] = [
                ("occ_single", c.occ_single, &f.occ_single),
                ("occ_accum", c.occ_accum, &f.occ_accum),
            ];
            for (name, ch, a) in arrays {
                o.write_tensor((name, ch), seq, log_time, id, f.step, a.shape(), a.data())?;
            }
            for (name, ch, a) in [
                ("gt_occ", c.gt_occ, &f.gt_occ),
                ("gt_sem", c.gt_sem, &f.gt_sem),
            ] {
                o.write_tensor((name, ch), seq, log_time, id, f.step, a.shape(), a.data())?;
            }
            if let Some(a) = &f.segm_proj {
                o.write_tensor(
                    ("segm_proj", c.segm_proj),
                    seq,
                    log_time,
                    id,
                    f.step,
                    a.shape(),
                    a.data(),
                )?;
            }
            self.frames += 1;
        }
        self.sequence_ids.push(id);
        Ok(())
    }

    /// Writes the metadata record and summary and renames the file into
    /// place. Returns what a reader will see in the metadata.
    pub fn finish(self) -> Result<DatasetInfo> {
        let info = DatasetInfo {
            format_version: DATASET_FORMAT_VERSION,
            meta: self.meta,
            sequences: self.sequence_ids.len() as u64,
            frames: self.frames,
            has_segm_proj: self.shapes.is_some_and(|s| s.segm),
            sequence_ids: self.sequence_ids,
        };
        self.out.finish(DATASET_METADATA, info.to_metadata())?;
        if let Some(m) = &self.marker {
            std::fs::remove_file(m).map_err(|e| Error::io(m, "removing the resume marker", e))?;
        }
        Ok(info)
    }
}

/// Hands the whole sequences of an unfinished dataset file (a killed
/// writer's temporary file) to `each`, in file order, and returns how many.
/// The sequence the file was cut in, and everything from the first message
/// that fails its checks on, are left out; an error from `each` is
/// returned.
fn recover_sequences(
    path: &Path,
    steps: u32,
    each: &mut dyn FnMut(Vec<FrameSample>) -> Result<()>,
) -> Result<u64> {
    let mut streams: HashMap<u16, Stream> = HashMap::new();
    let mut current: Option<(u64, Vec<FrameParts>)> = None;
    let mut has_segm: Option<bool> = None;
    let mut count = 0u64;
    let mut failed: Option<Error> = None;
    let mut finish = |id: u64, frames: Vec<FrameParts>| -> bool {
        let segm = frames[0].segm_proj.is_some();
        if *has_segm.get_or_insert(segm) != segm {
            return false;
        }
        let dec = Decoder {
            path,
            streams: &HashMap::new(),
            steps,
            has_segm: segm,
        };
        let Ok(seq) = dec.finish_sequence(id, frames) else {
            return false;
        };
        match each(seq) {
            Ok(()) => {
                count += 1;
                true
            }
            Err(e) => {
                failed = Some(e);
                false
            }
        }
    };
    container::scan_unfinished(path, &mut |topic, header, data| {
        let Some(stream) = Stream::from_topic(topic) else {
            return true; // a channel this version does not know
        };
        streams.insert(header.channel_id, stream);
        let dec = Decoder {
            path,
            streams: &streams,
            steps,
            has_segm: false,
        };
        let Ok(Some(part)) = dec.decode(header, data) else {
            current = None;
            return false;
        };
        let same = current
            .as_ref()
            .is_some_and(|(id, _)| *id == part.sequence_id);
        if !same {
            if let Some((id, frames)) = current.take()
                && !finish(id, frames)
            {
                return false;
            }
            let frames = (0..steps).map(|_| FrameParts::default()).collect();
            current = Some((part.sequence_id, frames));
        }
        let (_, frames) = current.as_mut().expect("set above");
        if dec.add(frames, part).is_err() {
            current = None;
            return false;
        }
        true
    })?;
    // The last sequence counts only if every step has every stream.
    if let Some((id, frames)) = current {
        finish(id, frames);
    }
    match failed {
        Some(e) => Err(e),
        None => Ok(count),
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stream {
    Pose,
    Rgb,
    Depth,
    Labels,
    OccSingle,
    OccAccum,
    GtOcc,
    GtSem,
    SegmProj,
}

impl Stream {
    fn from_topic(topic: &str) -> Option<Self> {
        Some(match topic {
            topics::POSE => Self::Pose,
            topics::RGB => Self::Rgb,
            topics::DEPTH => Self::Depth,
            topics::LABELS => Self::Labels,
            topics::OCC_SINGLE => Self::OccSingle,
            topics::OCC_ACCUM => Self::OccAccum,
            topics::GT_OCC => Self::GtOcc,
            topics::GT_SEM => Self::GtSem,
            topics::SEGM_PROJ => Self::SegmProj,
            _ => return None,
        })
    }

    fn topic(self) -> &'static str {
        match self {
            Self::Pose => topics::POSE,
            Self::Rgb => topics::RGB,
            Self::Depth => topics::DEPTH,
            Self::Labels => topics::LABELS,
            Self::OccSingle => topics::OCC_SINGLE,
            Self::OccAccum => topics::OCC_ACCUM,
            Self::GtOcc => topics::GT_OCC,
            Self::GtSem => topics::GT_SEM,
            Self::SegmProj => topics::SEGM_PROJ,
        }
    }
}

enum PartData {
    Pose(PoseMessage),
    U8(Array<u8>),
    F32(Array<f32>),
}

/// One decoded message.
struct Part {
    sequence_id: u64,
    step: u32,
    stream: Stream,
    data: PartData,
}

#[derive(Default)]
struct FrameParts {
    pose: Option<PoseMessage>,
    rgb: Option<Array<u8>>,
    depth: Option<Array<f32>>,
    labels: Option<Array<u8>>,
    occ_single: Option<Array<f32>>,
    occ_accum: Option<Array<f32>>,
    gt_occ: Option<Array<u8>>,
    gt_sem: Option<Array<u8>>,
    segm_proj: Option<Array<f32>>,
}

/// Decoding context shared by the streaming and random-access readers.
struct Decoder<'a> {
    path: &'a Path,
    streams: &'a HashMap<u16, Stream>,
    steps: u32,
    has_segm: bool,
}

impl Decoder<'_> {
    fn corrupt(&self, stream: Stream, detail: String) -> Error {
        Error::Corrupt {
            path: self.path.to_path_buf(),
            topic: stream.topic().to_string(),
            detail,
        }
    }

    fn decode(&self, header: &mcap::records::MessageHeader, data: &[u8]) -> Result<Option<Part>> {
        let Some(&stream) = self.streams.get(&header.channel_id) else {
            return Ok(None); // a channel this version does not know: skipped
        };
        let t = u64::from(self.steps);
        let (sequence_id, step, data) = if stream == Stream::Pose {
            let p: PoseMessage = serde_json::from_slice(data).map_err(|e| {
                self.corrupt(
                    stream,
                    format!("invalid pose JSON at log time {}: {e}", header.log_time),
                )
            })?;
            (p.sequence_id, p.step, PartData::Pose(p))
        } else {
            let v = tensor::decode(data).map_err(|d| {
                self.corrupt(stream, format!("at log time {}: {d}", header.log_time))
            })?;
            let arr = match stream {
                Stream::Rgb | Stream::Labels | Stream::GtOcc | Stream::GtSem => {
                    v.to_array::<u8>().map(PartData::U8)
                }
                _ => v.to_array::<f32>().map(PartData::F32),
            }
            .map_err(|d| self.corrupt(stream, d))?;
            (v.id, v.step, arr)
        };
        if u64::from(step) >= t
            || sequence_id
                .checked_mul(t)
                .and_then(|b| b.checked_add(u64::from(step)))
                != Some(header.log_time)
        {
            return Err(self.corrupt(
                stream,
                format!(
                    "message at log time {} says sequence {sequence_id} step {step}, which with {t} steps per sequence is not that log time",
                    header.log_time
                ),
            ));
        }
        Ok(Some(Part {
            sequence_id,
            step,
            stream,
            data,
        }))
    }

    fn add(&self, frames: &mut [FrameParts], part: Part) -> Result<()> {
        let f = &mut frames[part.step as usize];
        let stream = part.stream;
        fn put<T>(slot: &mut Option<T>, v: T) -> bool {
            let fresh = slot.is_none();
            *slot = Some(v);
            fresh
        }
        let fresh = match (stream, part.data) {
            (Stream::Pose, PartData::Pose(p)) => put(&mut f.pose, p),
            (Stream::Rgb, PartData::U8(a)) => put(&mut f.rgb, a),
            (Stream::Depth, PartData::F32(a)) => put(&mut f.depth, a),
            (Stream::Labels, PartData::U8(a)) => put(&mut f.labels, a),
            (Stream::OccSingle, PartData::F32(a)) => put(&mut f.occ_single, a),
            (Stream::OccAccum, PartData::F32(a)) => put(&mut f.occ_accum, a),
            (Stream::GtOcc, PartData::U8(a)) => put(&mut f.gt_occ, a),
            (Stream::GtSem, PartData::U8(a)) => put(&mut f.gt_sem, a),
            (Stream::SegmProj, PartData::F32(a)) => put(&mut f.segm_proj, a),
            _ => unreachable!("decode picks the data kind from the stream"),
        };
        if !fresh {
            return Err(self.corrupt(
                stream,
                format!(
                    "sequence {} step {} has two messages",
                    part.sequence_id, part.step
                ),
            ));
        }
        Ok(())
    }

    fn image<T>(&self, stream: Stream, a: Array<T>, channels: usize) -> Result<Image<T>> {
        let s = a.shape().to_vec();
        let ok = match channels {
            3 => s.len() == 3 && s[2] == 3,
            _ => s.len() == 2,
        };
        if !ok {
            return Err(self.corrupt(
                stream,
                format!(
                    "shape {} is not {}",
                    shape_str(&s),
                    if channels == 3 { "[H, W, 3]" } else { "[H, W]" }
                ),
            ));
        }
        let (_, data) = a.into_parts();
        Ok(Image::from_vec(s[1], s[0], channels, data))
    }

    fn finish_sequence(&self, id: u64, frames: Vec<FrameParts>) -> Result<Vec<FrameSample>> {
        let mut out: Vec<FrameSample> = Vec::with_capacity(frames.len());
        let mut shapes = None;
        for (step, f) in frames.into_iter().enumerate() {
            let missing =
                |s: Stream| self.corrupt(s, format!("sequence {id} step {step} has no message"));
            let pose = f.pose.ok_or_else(|| missing(Stream::Pose))?;
            if f.segm_proj.is_some() != self.has_segm {
                return Err(self.corrupt(
                    Stream::SegmProj,
                    format!(
                        "sequence {id} step {step}: the metadata says has_segm_proj = {}, the frame disagrees",
                        self.has_segm
                    ),
                ));
            }
            let sample = FrameSample {
                sequence_id: id,
                step: step as u32,
                scene_id: pose.scene_id,
                pose: Pose2 {
                    x: pose.x,
                    y: pose.y,
                    yaw: pose.yaw,
                },
                rgb: self.image(Stream::Rgb, f.rgb.ok_or_else(|| missing(Stream::Rgb))?, 3)?,
                depth: self.image(
                    Stream::Depth,
                    f.depth.ok_or_else(|| missing(Stream::Depth))?,
                    1,
                )?,
                labels: self.image(
                    Stream::Labels,
                    f.labels.ok_or_else(|| missing(Stream::Labels))?,
                    1,
                )?,
                occ_single: f.occ_single.ok_or_else(|| missing(Stream::OccSingle))?,
                occ_accum: f.occ_accum.ok_or_else(|| missing(Stream::OccAccum))?,
                gt_occ: f.gt_occ.ok_or_else(|| missing(Stream::GtOcc))?,
                gt_sem: f.gt_sem.ok_or_else(|| missing(Stream::GtSem))?,
                segm_proj: f.segm_proj,
            };
            if let Some(first) = out.first()
                && sample.scene_id != first.scene_id
            {
                return Err(self.corrupt(
                    Stream::Pose,
                    format!("sequence {id} changes scene at step {step}"),
                ));
            }
            shapes = Some(sample.shapes(shapes).map_err(|e| {
                self.corrupt(Stream::Rgb, format!("sequence {id} step {step}: {e}"))
            })?);
            out.push(sample);
        }
        Ok(out)
    }
}

/// Reads the next whole sequence from `cursor`; `pending` carries the first
/// message of the following sequence between calls.
fn next_sequence<R: Read + Seek>(
    dec: &Decoder<'_>,
    cursor: &mut MessageCursor<'_, R>,
    pending: &mut Option<Part>,
) -> Option<Result<Vec<FrameSample>>> {
    let mut current: Option<(u64, Vec<FrameParts>)> = None;
    loop {
        let part = match pending.take() {
            Some(p) => p,
            None => match cursor.next_with(|h, d| dec.decode(h, d)) {
                None => break,
                Some(Err(e)) => return Some(Err(e)),
                Some(Ok(None)) => continue,
                Some(Ok(Some(p))) => p,
            },
        };
        match &mut current {
            None => {
                let frames = (0..dec.steps).map(|_| FrameParts::default()).collect();
                current = Some((part.sequence_id, frames));
                let (_, frames) = current.as_mut().expect("just set");
                if let Err(e) = dec.add(frames, part) {
                    return Some(Err(e));
                }
            }
            Some((id, frames)) if *id == part.sequence_id => {
                if let Err(e) = dec.add(frames, part) {
                    return Some(Err(e));
                }
            }
            Some(_) => {
                *pending = Some(part);
                break;
            }
        }
    }
    current.map(|(id, frames)| dec.finish_sequence(id, frames))
}

/// Reads a dataset file written by [`DatasetWriter`].
///
/// Opening reads only the footer, the summary and the metadata record.
/// [`sequences`](Self::sequences) then streams the file through the MCAP
/// chunk index in log-time order, holding one decompressed chunk and one
/// sequence at a time; [`read_sequence`](Self::read_sequence) seeks to the
/// chunks of one sequence only.
pub struct DatasetReader<R = BufReader<File>> {
    file: McapFile<R>,
    info: DatasetInfo,
    streams: HashMap<u16, Stream>,
}

impl DatasetReader<BufReader<File>> {
    /// Opens and validates `path`: MCAP magic at both ends, a summary, the
    /// `l2m.dataset` metadata with this build's format version, and message
    /// counts that agree with it.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        Self::from_reader(container::open_buffered(path)?, path)
    }
}

impl<R: Read + Seek> DatasetReader<R> {
    /// Like [`open`](DatasetReader::open) over any seekable reader; `name`
    /// is used in error messages.
    pub fn from_reader(reader: R, name: impl AsRef<Path>) -> Result<Self> {
        let path = name.as_ref();
        let (file, meta) = container::open_kind(reader, path, DATASET_METADATA, "dataset")?;
        let info = DatasetInfo::from_metadata(&meta, path)?;
        let streams: HashMap<u16, Stream> = file
            .summary
            .channels
            .iter()
            .filter_map(|(&id, c)| Stream::from_topic(&c.topic).map(|s| (id, s)))
            .collect();
        for topic in topics::ALL.iter().chain([&topics::SEGM_PROJ]) {
            let expected = if *topic != topics::SEGM_PROJ || info.has_segm_proj {
                info.frames
            } else {
                0
            };
            let found = file.message_count(topic);
            if found != expected {
                return Err(Error::Corrupt {
                    path: path.to_path_buf(),
                    topic: topic.to_string(),
                    detail: format!("{found} messages, the metadata promises {expected}"),
                });
            }
        }
        Ok(Self {
            file,
            info,
            streams,
        })
    }

    /// The file name given on opening.
    pub fn path(&self) -> &Path {
        &self.file.path
    }

    /// The file-level metadata.
    pub fn info(&self) -> &DatasetInfo {
        &self.info
    }

    /// Number of sequences.
    pub fn len(&self) -> usize {
        self.info.sequence_ids.len()
    }

    /// True if the file holds no sequence.
    pub fn is_empty(&self) -> bool {
        self.info.sequence_ids.is_empty()
    }

    /// Streams all sequences in file (= sequence id) order.
    pub fn sequences(&mut self) -> Result<Sequences<'_, R>> {
        let cursor = container::cursor(
            &mut self.file.reader,
            &self.file.path,
            &self.file.summary,
            None,
        )?;
        Ok(Sequences {
            dec: Decoder {
                path: &self.file.path,
                streams: &self.streams,
                steps: self.info.meta.steps_per_sequence,
                has_segm: self.info.has_segm_proj,
            },
            cursor,
            pending: None,
            ids: &self.info.sequence_ids,
            next: 0,
            failed: false,
        })
    }

    /// The sequence at `position` in file order (`0..len()`), reading only
    /// the chunks that hold it.
    pub fn read_sequence(&mut self, position: usize) -> Result<Vec<FrameSample>> {
        let id = *self.info.sequence_ids.get(position).ok_or_else(|| {
            Error::invalid(
                "sequence position",
                format!(
                    "{position} is out of range: {} holds {} sequences",
                    self.file.path.display(),
                    self.len()
                ),
            )
        })?;
        self.read_by_id(id)
    }

    /// The sequence with id `id`, if the file holds it.
    pub fn read_sequence_by_id(&mut self, id: u64) -> Result<Option<Vec<FrameSample>>> {
        if self.info.sequence_ids.binary_search(&id).is_err() {
            return Ok(None);
        }
        self.read_by_id(id).map(Some)
    }

    fn read_by_id(&mut self, id: u64) -> Result<Vec<FrameSample>> {
        let t = u64::from(self.info.meta.steps_per_sequence);
        let start = id
            .checked_mul(t)
            .filter(|s| s.checked_add(t).is_some())
            .ok_or_else(|| Error::Metadata {
                path: self.file.path.clone(),
                record: DATASET_METADATA,
                field: "sequence_ids".into(),
                detail: format!("sequence id {id} x {t} steps overflows the u64 log time"),
            })?;
        let dec = Decoder {
            path: &self.file.path,
            streams: &self.streams,
            steps: self.info.meta.steps_per_sequence,
            has_segm: self.info.has_segm_proj,
        };
        let mut cursor = container::cursor(
            &mut self.file.reader,
            &self.file.path,
            &self.file.summary,
            Some((start, start + t)),
        )?;
        let mut pending = None;
        let seq = next_sequence(&dec, &mut cursor, &mut pending).unwrap_or_else(|| {
            Err(Error::Corrupt {
                path: dec.path.to_path_buf(),
                topic: topics::POSE.into(),
                detail: format!("sequence {id} is listed in the metadata but has no messages"),
            })
        })?;
        if seq[0].sequence_id != id || pending.is_some() {
            return Err(dec.corrupt(
                Stream::Pose,
                format!("the log-time range of sequence {id} holds other sequences"),
            ));
        }
        Ok(seq)
    }
}

/// Iterator over the sequences of a dataset file, in file order; see
/// [`DatasetReader::sequences`]. Stops after the first error.
pub struct Sequences<'a, R> {
    dec: Decoder<'a>,
    cursor: MessageCursor<'a, R>,
    pending: Option<Part>,
    ids: &'a [u64],
    next: usize,
    failed: bool,
}

impl<R: Read + Seek> Iterator for Sequences<'_, R> {
    type Item = Result<Vec<FrameSample>>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        let r = match next_sequence(&self.dec, &mut self.cursor, &mut self.pending) {
            None if self.next < self.ids.len() => Some(Err(self.dec.corrupt(
                Stream::Pose,
                format!(
                    "the file ends after {} of {} sequences",
                    self.next,
                    self.ids.len()
                ),
            ))),
            None => None,
            Some(Ok(seq)) => match self.ids.get(self.next) {
                Some(&id) if id == seq[0].sequence_id => Some(Ok(seq)),
                expected => Some(Err(self.dec.corrupt(
                    Stream::Pose,
                    format!(
                        "sequence {} found where the metadata lists {:?} at position {}",
                        seq[0].sequence_id, expected, self.next
                    ),
                ))),
            },
            Some(Err(e)) => Some(Err(e)),
        };
        self.next += 1;
        if matches!(r, Some(Err(_))) {
            self.failed = true;
        }
        r
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.ids.len().saturating_sub(self.next);
        (0, Some(left))
    }
}

/// Merges the shard files of one run (`0/n` ... `n-1/n`, given in any order)
/// into `output`, which then equals, byte for byte, the file a single
/// unsharded run (`0/1`) with the same parameters would have written:
/// sequences in increasing id order, the same metadata with shard `0/1`.
///
/// The shards must agree on format version, preset, seed, steps per
/// sequence, parameters and the presence of the projected segmentation, and
/// their sequence ids must be disjoint. Streams: one sequence per shard is in
/// memory at a time.
pub fn merge_shards<P: AsRef<Path>>(inputs: &[P], output: impl AsRef<Path>) -> Result<DatasetInfo> {
    if inputs.is_empty() {
        return Err(Error::Merge {
            detail: "no input files".into(),
        });
    }
    let mut readers = inputs
        .iter()
        .map(DatasetReader::open)
        .collect::<Result<Vec<_>>>()?;
    let first = readers[0].info().clone();
    let n = first.meta.shard.count();
    if readers.len() != n as usize {
        return Err(Error::Merge {
            detail: format!(
                "{} holds shard {} of a {n}-way split, but {} files were given",
                readers[0].path().display(),
                first.meta.shard,
                readers.len()
            ),
        });
    }
    let mut seen = vec![None::<PathBuf>; n as usize];
    for r in &readers {
        let i = r.info();
        let p = r.path().display();
        let differs = |what: &str| Error::Merge {
            detail: format!("{p} differs from {} in {what}", readers[0].path().display()),
        };
        if i.meta.shard.count() != n {
            return Err(Error::Merge {
                detail: format!(
                    "{p} is shard {} but {} is shard {}",
                    i.meta.shard,
                    readers[0].path().display(),
                    first.meta.shard
                ),
            });
        }
        if i.meta.preset != first.meta.preset {
            return Err(differs("preset"));
        }
        if i.meta.seed != first.meta.seed {
            return Err(differs("seed"));
        }
        if i.meta.steps_per_sequence != first.meta.steps_per_sequence {
            return Err(differs("steps_per_sequence"));
        }
        if i.meta.params != first.meta.params {
            return Err(differs("params"));
        }
        if i.has_segm_proj != first.has_segm_proj && i.sequences > 0 && first.sequences > 0 {
            return Err(differs("has_segm_proj"));
        }
        let slot = &mut seen[i.meta.shard.index() as usize];
        if let Some(prev) = slot {
            return Err(Error::Merge {
                detail: format!("{p} and {} are both shard {}", prev.display(), i.meta.shard),
            });
        }
        *slot = Some(r.path().to_path_buf());
    }
    let meta = DatasetMeta {
        shard: Shard::FULL,
        ..first.meta.clone()
    };
    let paths: Vec<PathBuf> = readers.iter().map(|r| r.path().to_path_buf()).collect();
    let mut writer = DatasetWriter::create(output, meta)?;
    let mut iters = readers
        .iter_mut()
        .map(|r| r.sequences())
        .collect::<Result<Vec<_>>>()?;
    let mut heads: Vec<Option<Vec<FrameSample>>> = iters
        .iter_mut()
        .map(|it| it.next().transpose())
        .collect::<Result<_>>()?;
    loop {
        let mut best: Option<usize> = None;
        for (k, h) in heads.iter().enumerate() {
            let Some(h) = h else { continue };
            match best {
                Some(b) => {
                    let bid = heads[b].as_ref().expect("best is some")[0].sequence_id;
                    if h[0].sequence_id == bid {
                        return Err(Error::Merge {
                            detail: format!(
                                "sequence id {bid} is in both {} and {}",
                                paths[b].display(),
                                paths[k].display()
                            ),
                        });
                    }
                    if h[0].sequence_id < bid {
                        best = Some(k);
                    }
                }
                None => best = Some(k),
            }
        }
        let Some(b) = best else { break };
        let seq = heads[b].take().expect("best is some");
        writer.write_sequence(&seq)?;
        heads[b] = iters[b].next().transpose()?;
    }
    drop(iters);
    writer.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_round_trips_through_strings() {
        let info = DatasetInfo {
            format_version: DATASET_FORMAT_VERSION,
            meta: DatasetMeta {
                preset: "small".into(),
                seed: 7,
                shard: Shard::new(1, 3).unwrap(),
                steps_per_sequence: 10,
                params: serde_json::json!({"split": "train", "image": 128}),
            },
            sequences: 2,
            frames: 20,
            has_segm_proj: false,
            sequence_ids: vec![1, 4],
        };
        let m = info.to_metadata();
        assert_eq!(m["shard"], "1/3");
        assert_eq!(m["sequence_ids"], "[1,4]");
        assert_eq!(
            DatasetInfo::from_metadata(&m, Path::new("x.mcap")).unwrap(),
            info
        );
        let mut bad = m.clone();
        bad.insert("frames".into(), "21".into());
        let e = DatasetInfo::from_metadata(&bad, Path::new("x.mcap"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.mcap") && e.contains("`frames`"), "{e}");
        let mut bad = m;
        bad.insert("depth_unit".into(), "normalised".into());
        let e = DatasetInfo::from_metadata(&bad, Path::new("x.mcap"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("metres"), "{e}");
    }
}
