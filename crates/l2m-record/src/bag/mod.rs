//! Robot recordings in: the RGB-D frames and camera poses of a ROS 2 bag
//! (MCAP, CDR messages as rosbag2 writes them) or of a Foxglove-schema
//! recording (ours included), for mapping a recorded run.
//!
//! [`RobotRun::open`] finds the topics ([`Topics`]) and checks their
//! schemas; [`RobotRun::index`] reads everything but the pixels (camera
//! calibration, the transform tree of `/tf`, `/tf_static` and odometry, the
//! image stamps and layouts); [`RunIndex::plan`] pairs each depth image with
//! the nearest RGB image in time and looks up the camera's pose in the fixed
//! frame at the depth stamp, listing every frame it skips and why;
//! [`RobotRun::read_frames`] then decodes just the planned images, in stamp
//! order, holding only the images still waiting for their partner.
//!
//! Images keep their camera: resampling to the models' camera is
//! `l2m_projection::PinholeRemap`'s job, the pose's reduction to the floor
//! plane the caller's.

pub mod cdr;
pub mod msgs;
pub mod tf;

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use l2m_core::image::{DepthImage, RgbImage};

use crate::container::{McapFile, cursor, open_buffered, open_mcap};
use crate::error::{Error, Result};
pub use msgs::{CameraInfoMsg, ImageMsg, TransformMsg};
use msgs::{Codec, Kind};
pub use tf::{Iso, LookupError, TfBuffer};

/// The topics of a recorded run.
#[derive(Clone, Debug, PartialEq)]
pub struct Topics {
    /// Colour images.
    pub rgb: String,
    /// Depth images, registered to the colour camera (same size and
    /// calibration).
    pub depth: String,
    /// The colour camera's calibration.
    pub camera_info: String,
    /// Transform topics; those whose name ends in `tf_static` hold at
    /// every time. Missing ones are skipped, but at least one transform
    /// topic or the odometry must be present.
    pub tf: Vec<String>,
    /// An odometry topic, read as transforms (`header.frame_id` →
    /// `child_frame_id`), if any.
    pub odometry: Option<String>,
}

impl Default for Topics {
    /// The ROS 2 camera-driver names, and the names of our own recordings.
    fn default() -> Self {
        Self {
            rgb: "/camera/color/image_raw".into(),
            depth: "/camera/depth/image_raw".into(),
            camera_info: "/camera/color/camera_info".into(),
            tf: vec!["/tf".into(), "/tf_static".into()],
            odometry: None,
        }
    }
}

/// One topic of the file.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Message encoding.
    pub encoding: String,
    /// Messages in the file.
    pub messages: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Rgb,
    Depth,
    CameraInfo,
    Transforms { kind: Kind, fixed: bool },
}

#[derive(Clone, Debug)]
struct ChannelRole {
    role: Role,
    codec: Codec,
    topic: String,
    schema: String,
}

/// An opened recorded run.
pub struct RobotRun<R> {
    file: McapFile<R>,
    topics: Topics,
    channels: HashMap<u16, ChannelRole>,
}

/// The layout of one image message (no pixels).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ImageInfo {
    /// Position among its topic's messages, in file order.
    pub seq: usize,
    /// Stamp, ns (the header's, else the log time).
    pub stamp: u64,
    /// The camera frame.
    pub frame_id: String,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Pixel encoding.
    pub encoding: String,
}

/// Everything but the pixels.
#[derive(Clone, Debug)]
pub struct RunIndex {
    /// The file.
    pub path: PathBuf,
    /// The topics read.
    pub topics: Topics,
    /// RGB messages in file order.
    pub rgb: Vec<ImageInfo>,
    /// Depth messages in file order.
    pub depth: Vec<ImageInfo>,
    /// The first camera calibration.
    pub camera: CameraInfoMsg,
    /// Calibration messages read.
    pub camera_infos: usize,
    /// The transform tree.
    pub tf: TfBuffer,
    /// Transforms read.
    pub transforms: usize,
}

/// How frames are paired and placed.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanOptions {
    /// The most an RGB stamp may differ from its depth stamp, ns.
    pub sync_tolerance: u64,
    /// How far past its first or last sample a dynamic transform is held, ns.
    pub tf_tolerance: u64,
    /// The world frame; default `map`, else `odom`, whichever reaches the camera.
    pub fixed_frame: Option<String>,
    /// The camera's frame; default the depth images' `frame_id`.
    pub camera_frame: Option<String>,
    /// Use every `stride`-th frame that can be used (1: all).
    pub stride: usize,
    /// Stop after this many frames.
    pub max_frames: Option<usize>,
}

impl Default for PlanOptions {
    fn default() -> Self {
        Self {
            sync_tolerance: 20_000_000,
            tf_tolerance: 100_000_000,
            fixed_frame: None,
            camera_frame: None,
            stride: 1,
            max_frames: None,
        }
    }
}

/// A frame to map.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedFrame {
    /// Position in the plan (0, 1, ...).
    pub frame: usize,
    /// The depth stamp, ns.
    pub stamp: u64,
    /// The RGB message (`seq`).
    pub rgb: usize,
    /// The depth message (`seq`).
    pub depth: usize,
    /// The camera's optical frame in the fixed frame at `stamp`.
    pub camera_pose: Iso,
}

/// A depth image that is not mapped, and why.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SkippedFrame {
    /// The depth message (`seq`).
    pub depth: usize,
    /// Its stamp, ns.
    pub stamp: u64,
    /// The kind of reason: `unpaired` (no RGB image near in time),
    /// `no_transform` (no camera pose at the stamp), or the caller's.
    pub kind: &'static str,
    /// Why, in words.
    pub reason: String,
}

/// The frames of a run, in stamp order, and those left out.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The world frame the poses are in.
    pub fixed_frame: String,
    /// The camera frame.
    pub camera_frame: String,
    /// Frames to map.
    pub frames: Vec<PlannedFrame>,
    /// Frames left out.
    pub skipped: Vec<SkippedFrame>,
}

impl RobotRun<BufReader<File>> {
    /// Opens a recorded run and finds `topics` in it.
    pub fn open(path: impl AsRef<Path>, topics: Topics) -> Result<Self> {
        let path = path.as_ref();
        Self::from_reader(open_buffered(path)?, path, topics)
    }
}

impl<R: Read + Seek> RobotRun<R> {
    /// [`RobotRun::open`] on any reader; `name` names it in errors.
    pub fn from_reader(reader: R, name: impl AsRef<Path>, topics: Topics) -> Result<Self> {
        let file = open_mcap(reader, name.as_ref())?;
        let mut run = Self {
            file,
            topics,
            channels: HashMap::new(),
        };
        run.assign()?;
        Ok(run)
    }

    /// Every topic of the file.
    pub fn topics_present(&self) -> Vec<TopicInfo> {
        let stats = self.file.summary.stats.as_ref();
        let mut by: BTreeMap<String, TopicInfo> = BTreeMap::new();
        for c in self.file.summary.channels.values() {
            let n = stats
                .and_then(|s| s.channel_message_counts.get(&c.id).copied())
                .unwrap_or(0);
            let e = by.entry(c.topic.clone()).or_insert_with(|| TopicInfo {
                topic: c.topic.clone(),
                schema: c
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                encoding: c.message_encoding.clone(),
                messages: 0,
            });
            e.messages += n;
        }
        by.into_values().collect()
    }

    fn missing(&self, topic: &str, role: &str) -> Error {
        let present = self
            .topics_present()
            .iter()
            .map(|t| format!("{} ({}, {} messages)", t.topic, t.schema, t.messages))
            .collect::<Vec<_>>();
        Error::MissingTopic {
            path: self.file.path.clone(),
            topic: topic.to_string(),
            role: role.to_string(),
            present: if present.is_empty() {
                "none".into()
            } else {
                present.join(", ")
            },
        }
    }

    fn assign(&mut self) -> Result<()> {
        let t = self.topics.clone();
        let mut roles: Vec<(&str, &str)> = vec![
            ("RGB", &t.rgb),
            ("depth", &t.depth),
            ("camera calibration", &t.camera_info),
        ];
        roles.extend(t.tf.iter().map(|x| ("transform", x.as_str())));
        roles.extend(t.odometry.iter().map(|x| ("odometry", x.as_str())));
        for (i, (a, x)) in roles.iter().enumerate() {
            if let Some((b, _)) = roles[..i].iter().find(|(_, y)| y == x) {
                let detail = format!("named as both the {b} topic and the {a} topic");
                return Err(self.topic_error(x, detail));
            }
        }
        let mut wanted: Vec<(&str, Option<Role>, Kind)> = vec![
            (&t.rgb, Some(Role::Rgb), Kind::Image),
            (&t.depth, Some(Role::Depth), Kind::Image),
            (&t.camera_info, Some(Role::CameraInfo), Kind::CameraInfo),
        ];
        for topic in &t.tf {
            wanted.push((topic, None, Kind::Transforms));
        }
        if let Some(o) = &t.odometry {
            wanted.push((o, None, Kind::Odometry));
        }
        for c in self.file.summary.channels.values() {
            for &(topic, role, kind) in &wanted {
                if c.topic != topic {
                    continue;
                }
                let schema = c
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default();
                let path = &self.file.path;
                let (found, codec) = msgs::classify(&schema, &c.message_encoding)
                    .map_err(|e| topic_error(path, topic, e))?;
                let role = match (role, found) {
                    // A transform topic may carry transforms or odometry.
                    (None, Kind::Transforms | Kind::Odometry) => Role::Transforms {
                        kind: found,
                        fixed: topic.ends_with("tf_static"),
                    },
                    (None, _) => {
                        let e = format!("schema `{schema}` carries no transforms");
                        return Err(topic_error(path, topic, e));
                    }
                    (Some(r), _) => {
                        msgs::expect_kind(&schema, &c.message_encoding, kind)
                            .map_err(|e| topic_error(path, topic, e))?;
                        r
                    }
                };
                self.channels.insert(
                    c.id,
                    ChannelRole {
                        role,
                        codec,
                        topic: topic.to_string(),
                        schema,
                    },
                );
            }
        }
        let has = |r: &dyn Fn(Role) -> bool| self.channels.values().any(|c| r(c.role));
        if !has(&|r| r == Role::Rgb) {
            return Err(self.missing(&t.rgb, "the RGB images"));
        }
        if !has(&|r| r == Role::Depth) {
            return Err(self.missing(&t.depth, "the depth images"));
        }
        if !has(&|r| r == Role::CameraInfo) {
            return Err(self.missing(&t.camera_info, "the camera calibration"));
        }
        if let Some(o) = &t.odometry
            && !has(&|r| {
                matches!(
                    r,
                    Role::Transforms {
                        kind: Kind::Odometry,
                        ..
                    }
                )
            })
        {
            return Err(self.missing(o, "the odometry"));
        }
        if !has(&|r| matches!(r, Role::Transforms { .. })) {
            return Err(self.missing(&t.tf.join(" or "), "the camera poses (transforms)"));
        }
        Ok(())
    }

    fn topic_error(&self, topic: &str, detail: String) -> Error {
        topic_error(&self.file.path, topic, detail)
    }

    /// Reads everything but the pixels; layouts and encodings are checked
    /// here, so a bad stream fails before any mapping.
    pub fn index(&mut self) -> Result<RunIndex> {
        let path = self.file.path.clone();
        let mut rgb = Vec::new();
        let mut depth = Vec::new();
        let mut camera: Option<CameraInfoMsg> = None;
        let mut camera_infos = 0;
        let mut tf = TfBuffer::default();
        let mut transforms = 0;
        let channels = self.channels.clone();
        let mut errors: Option<Error> = None;
        {
            let McapFile {
                reader, summary, ..
            } = &mut self.file;
            let mut cur = cursor(reader, &path, summary, None)?;
            while let Some(r) = cur.next_with(|h, data| {
                let Some(c) = channels.get(&h.channel_id) else {
                    return Ok(Ok(None));
                };
                let at = |e: String| format!("message at log time {} ns: {e}", h.log_time);
                let res = match c.role {
                    Role::Rgb | Role::Depth => msgs::image(c.codec, data).and_then(|m| {
                        let d = c.role == Role::Depth;
                        m.check(d)?;
                        Ok(Some(Item::Image(
                            d,
                            ImageInfo {
                                seq: 0,
                                stamp: m.stamp.unwrap_or(h.log_time),
                                frame_id: m.frame_id,
                                width: m.width,
                                height: m.height,
                                encoding: m.encoding,
                            },
                        )))
                    }),
                    Role::CameraInfo => {
                        msgs::camera_info(c.codec, data).map(|m| Some(Item::Camera(m)))
                    }
                    Role::Transforms { kind, fixed } => {
                        msgs::transforms(kind, c.codec, &c.schema, data)
                            .map(|v| Some(Item::Tf(v, fixed, h.log_time, c.topic.clone())))
                    }
                };
                Ok(res.map_err(|e| (c.topic.clone(), at(e))))
            }) {
                match r? {
                    Ok(None) => {}
                    Ok(Some(Item::Image(is_depth, mut info))) => {
                        let list = if is_depth { &mut depth } else { &mut rgb };
                        info.seq = list.len();
                        list.push(info);
                    }
                    Ok(Some(Item::Camera(m))) => {
                        camera_infos += 1;
                        camera.get_or_insert(m);
                    }
                    Ok(Some(Item::Tf(v, fixed, log_time, topic))) => {
                        for m in &v {
                            transforms += 1;
                            if let Err(e) = tf.insert(m, fixed, log_time) {
                                errors.get_or_insert(topic_error(&path, &topic, e));
                            }
                        }
                    }
                    Err((topic, detail)) => {
                        errors.get_or_insert(topic_error(&path, &topic, detail));
                    }
                }
                if errors.is_some() {
                    break;
                }
            }
        }
        if let Some(e) = errors {
            return Err(e);
        }
        tf.finish();
        let t = self.topics.clone();
        let camera = camera.ok_or_else(|| {
            self.topic_error(
                &t.camera_info,
                "the topic has no messages (no camera calibration)".into(),
            )
        })?;
        camera
            .pinhole()
            .map_err(|e| self.topic_error(&t.camera_info, e))?;
        for (list, topic) in [(&rgb, &t.rgb), (&depth, &t.depth)] {
            let Some(first) = list.first() else {
                return Err(self.topic_error(topic, "the topic has no images".into()));
            };
            if let Some(m) = list
                .iter()
                .find(|m| (m.width, m.height) != (first.width, first.height))
            {
                return Err(self.topic_error(
                    topic,
                    format!(
                        "mismatched sizes: image {} is {}x{}, the first is {}x{}",
                        m.seq, m.width, m.height, first.width, first.height
                    ),
                ));
            }
            if (first.width, first.height) != (camera.width, camera.height) {
                return Err(self.topic_error(
                    topic,
                    format!(
                        "mismatched sizes: the images are {}x{} but the calibration on `{}` is \
                         {}x{} (the depth must be registered to the colour camera, e.g. a \
                         driver's aligned_depth_to_color)",
                        first.width, first.height, t.camera_info, camera.width, camera.height
                    ),
                ));
            }
        }
        Ok(RunIndex {
            path,
            topics: t,
            rgb,
            depth,
            camera,
            camera_infos,
            tf,
            transforms,
        })
    }

    /// Decodes the planned frames' images and hands each frame to `f` in
    /// plan order (`f` may stop early with `ControlFlow::Break`).
    pub fn read_frames(
        &mut self,
        plan: &Plan,
        mut f: impl FnMut(&PlannedFrame, RgbImage, DepthImage) -> ControlFlow<()>,
    ) -> Result<()> {
        let path = self.file.path.clone();
        let channels = self.channels.clone();
        // How many planned frames still need each message.
        let mut need_rgb: HashMap<usize, usize> = HashMap::new();
        let mut need_depth: HashMap<usize, usize> = HashMap::new();
        for p in &plan.frames {
            *need_rgb.entry(p.rgb).or_default() += 1;
            *need_depth.entry(p.depth).or_default() += 1;
        }
        let mut rgb: HashMap<usize, RgbImage> = HashMap::new();
        let mut depth: HashMap<usize, DepthImage> = HashMap::new();
        let (mut seq_rgb, mut seq_depth) = (0usize, 0usize);
        let mut next = 0usize;
        let McapFile {
            reader, summary, ..
        } = &mut self.file;
        let mut cur = cursor(reader, &path, summary, None)?;
        while next < plan.frames.len() {
            let Some(r) = cur.next_with(|h, data| {
                let Some(c) = channels.get(&h.channel_id) else {
                    return Ok(None);
                };
                let is_depth = match c.role {
                    Role::Rgb => false,
                    Role::Depth => true,
                    _ => return Ok(None),
                };
                let seq = if is_depth {
                    &mut seq_depth
                } else {
                    &mut seq_rgb
                };
                let s = *seq;
                *seq += 1;
                let wanted = if is_depth { &need_depth } else { &need_rgb };
                if !wanted.contains_key(&s) {
                    return Ok(None);
                }
                let corrupt = |e: String| {
                    corrupt(
                        &path,
                        &c.topic,
                        format!("message at log time {} ns: {e}", h.log_time),
                    )
                };
                let m = msgs::image(c.codec, data).map_err(corrupt)?;
                Ok(Some(if is_depth {
                    Pixels::Depth(s, m.to_depth().map_err(corrupt)?)
                } else {
                    Pixels::Rgb(s, m.to_rgb().map_err(corrupt)?)
                }))
            }) else {
                break;
            };
            match r? {
                None => continue,
                Some(Pixels::Rgb(s, img)) => {
                    rgb.insert(s, img);
                }
                Some(Pixels::Depth(s, img)) => {
                    depth.insert(s, img);
                }
            }
            while let Some(p) = plan.frames.get(next) {
                let (Some(_), Some(_)) = (rgb.get(&p.rgb), depth.get(&p.depth)) else {
                    break;
                };
                let c = take_or_clone(&mut rgb, &mut need_rgb, p.rgb);
                let d = take_or_clone(&mut depth, &mut need_depth, p.depth);
                next += 1;
                if f(p, c, d).is_break() {
                    return Ok(());
                }
            }
        }
        if next < plan.frames.len() {
            return Err(Error::Truncated {
                path,
                detail: format!(
                    "frame {next} of the plan was not found on the second reading of the file"
                ),
            });
        }
        Ok(())
    }
}

/// Hands out an image, keeping it while later frames still need it.
fn take_or_clone<T: Clone>(
    imgs: &mut HashMap<usize, T>,
    need: &mut HashMap<usize, usize>,
    seq: usize,
) -> T {
    let n = need.get_mut(&seq).expect("planned");
    *n -= 1;
    if *n == 0 {
        need.remove(&seq);
        imgs.remove(&seq).expect("present")
    } else {
        imgs[&seq].clone()
    }
}

enum Item {
    Image(bool, ImageInfo),
    Camera(CameraInfoMsg),
    Tf(Vec<TransformMsg>, bool, u64, String),
}

enum Pixels {
    Rgb(usize, RgbImage),
    Depth(usize, DepthImage),
}

/// A topic whose messages cannot be used as they are (schema, encoding,
/// sizes), found before any mapping.
fn topic_error(path: &Path, topic: &str, detail: String) -> Error {
    Error::Topic {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        detail,
    }
}

/// A message that does not decode on the second reading.
fn corrupt(path: &Path, topic: &str, detail: String) -> Error {
    Error::Corrupt {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        detail,
    }
}

impl RunIndex {
    /// The first of `map`, `odom` that reaches `camera`, or the one asked for.
    fn fixed_frame(&self, camera: &str, opts: &PlanOptions) -> Result<String> {
        let frames = || {
            let f: Vec<&str> = self.tf.frames().into_iter().collect();
            if f.is_empty() {
                "none".to_string()
            } else {
                f.join(", ")
            }
        };
        if !self.tf.has_frame(camera) {
            return Err(Error::NoTransform {
                path: self.path.clone(),
                detail: format!(
                    "the camera frame `{camera}` is in no transform (frames: {})",
                    frames()
                ),
            });
        }
        let candidates: Vec<&str> = match &opts.fixed_frame {
            Some(f) => vec![f.as_str()],
            None => vec!["map", "odom"],
        };
        for c in &candidates {
            if self.tf.has_frame(c) && self.tf.connected(c, camera) {
                return Ok(c.to_string());
            }
        }
        let root = self.tf.root(camera);
        Err(Error::NoTransform {
            path: self.path.clone(),
            detail: format!(
                "no transform from {} to the camera frame `{camera}`, whose transforms reach up \
                 to `{root}` only (frames: {}); name the world frame with --fixed-frame, or \
                 the odometry topic with --odom-topic if it is a nav_msgs/msg/Odometry topic",
                candidates
                    .iter()
                    .map(|c| format!("`{c}`"))
                    .collect::<Vec<_>>()
                    .join(" or "),
                frames()
            ),
        })
    }

    /// Pairs and places the frames (see the module docs).
    pub fn plan(&self, opts: &PlanOptions) -> Result<Plan> {
        let camera_frame = match &opts.camera_frame {
            Some(c) => c.clone(),
            None => self.depth[0].frame_id.clone(),
        };
        if camera_frame.is_empty() {
            return Err(Error::NoTransform {
                path: self.path.clone(),
                detail: "the depth images name no frame_id; name the camera frame with \
                         --camera-frame"
                    .into(),
            });
        }
        let fixed_frame = self.fixed_frame(&camera_frame, opts)?;
        let mut rgb: Vec<&ImageInfo> = self.rgb.iter().collect();
        rgb.sort_by_key(|m| (m.stamp, m.seq));
        let mut depth: Vec<&ImageInfo> = self.depth.iter().collect();
        depth.sort_by_key(|m| (m.stamp, m.seq));
        let mut frames = Vec::new();
        let mut skipped = Vec::new();
        let mut usable = 0usize;
        let stride = opts.stride.max(1);
        for d in depth {
            if opts.max_frames.is_some_and(|m| frames.len() >= m) {
                break;
            }
            let skip = |kind: &'static str, reason: String| SkippedFrame {
                depth: d.seq,
                stamp: d.stamp,
                kind,
                reason,
            };
            let i = rgb.partition_point(|m| m.stamp < d.stamp);
            let nearest = [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter_map(|j| rgb.get(j))
                .min_by_key(|m| m.stamp.abs_diff(d.stamp));
            let Some(c) = nearest.filter(|m| m.stamp.abs_diff(d.stamp) <= opts.sync_tolerance)
            else {
                let gap = nearest.map_or(f64::INFINITY, |m| m.stamp.abs_diff(d.stamp) as f64);
                skipped.push(skip(
                    "unpaired",
                    format!(
                        "no RGB image within {} ms (the nearest is {:.1} ms away)",
                        opts.sync_tolerance as f64 * 1e-6,
                        gap * 1e-6
                    ),
                ));
                continue;
            };
            let pose = match self
                .tf
                .lookup(&fixed_frame, &camera_frame, d.stamp, opts.tf_tolerance)
            {
                Ok(p) => p,
                Err(e) => {
                    skipped.push(skip("no_transform", e.to_string()));
                    continue;
                }
            };
            usable += 1;
            if !(usable - 1).is_multiple_of(stride) {
                continue;
            }
            frames.push(PlannedFrame {
                frame: frames.len(),
                stamp: d.stamp,
                rgb: c.seq,
                depth: d.seq,
                camera_pose: pose,
            });
        }
        Ok(Plan {
            fixed_frame,
            camera_frame,
            frames,
            skipped,
        })
    }
}

/// A camera pose reduced to l2m's floor plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorPose {
    /// Position of the optical centre on the floor plane and the heading
    /// of the optical axis (counter-clockwise from the fixed frame's x).
    pub pose: l2m_core::Pose2,
    /// Height of the optical centre above the fixed frame's `z = 0`, metres.
    pub height: f64,
    /// Elevation of the optical axis, radians (positive: looking up).
    pub pitch: f64,
    /// Rotation about the optical axis, radians (positive: the image's
    /// right edge is lower).
    pub roll: f64,
    /// Angle between the image's down direction and the world's, radians
    /// (0 for a level camera).
    pub tilt: f64,
}

/// Reduces the pose of an optical frame (x right, y down, z forward, as
/// REP 103 and `sensor_msgs/CameraInfo` have it) in a z-up fixed frame.
pub fn floor_pose(camera: &Iso) -> FloorPose {
    use glam::DVec3;
    let f = camera.q * DVec3::Z;
    let r = camera.q * DVec3::X;
    let d = camera.q * DVec3::Y;
    let yaw = f.y.atan2(f.x);
    FloorPose {
        pose: l2m_core::Pose2::new(camera.t.x as f32, camera.t.y as f32, yaw as f32),
        height: camera.t.z,
        pitch: f.z.clamp(-1.0, 1.0).asin(),
        roll: (-r.z).clamp(-1.0, 1.0).asin(),
        tilt: (-d.z).clamp(-1.0, 1.0).acos(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DQuat, DVec3};

    #[test]
    fn a_level_optical_frame_gives_the_floor_pose_it_came_from() {
        // base_link at yaw 0.7, the optical frame 1.2 m up, as our
        // recordings write them.
        let base = Iso {
            t: DVec3::new(1.5, -2.0, 0.0),
            q: DQuat::from_rotation_z(0.7),
        };
        let optical = Iso {
            t: DVec3::new(0.0, 0.0, 1.2),
            q: DQuat::from_xyzw(-0.5, 0.5, -0.5, 0.5),
        };
        let p = floor_pose(&base.then(&optical));
        assert!((p.pose.x - 1.5).abs() < 1e-6 && (p.pose.y + 2.0).abs() < 1e-6);
        assert!((p.pose.yaw - 0.7).abs() < 1e-6, "{}", p.pose.yaw);
        assert!((p.height - 1.2).abs() < 1e-12);
        assert!(p.tilt.abs() < 1e-6 && p.pitch.abs() < 1e-9 && p.roll.abs() < 1e-9);
        // Pitched down by 0.2 rad (about the optical x axis).
        let down = Iso {
            t: DVec3::ZERO,
            q: DQuat::from_rotation_x(-0.2),
        };
        let p = floor_pose(&base.then(&optical).then(&down));
        assert!((p.pitch + 0.2).abs() < 1e-9, "{}", p.pitch);
        assert!((p.tilt - 0.2).abs() < 1e-9);
        assert!(p.roll.abs() < 1e-9);
    }
}
