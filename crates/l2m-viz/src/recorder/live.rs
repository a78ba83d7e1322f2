//! The rerun SDK behind [`Recorder`] and [`EpisodeViz`] (the `rerun` feature).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use l2m_core::classes::{NUM_SEMANTIC, OCCUPANCY_PALETTE, SEMANTIC_PALETTE, semantic_names};
use l2m_core::{Action, OccupancyClass};
use l2m_record::Array;
use re_sdk::{RecordingStream, RecordingStreamBuilder};
use re_sdk_types::archetypes::{
    AnnotationContext, Arrows2D, DepthImage, Image, LineStrips2D, Pinhole, Points2D, Scalars,
    SegmentationImage, TextLog, Transform3D, ViewCoordinates,
};
use re_sdk_types::components::ImageFormat;
use re_sdk_types::datatypes::{ChannelDatatype, ClassDescriptionMapElem, ColorModel, Rgba32};

use crate::error::{Result, VizError};
use crate::frame::{EpisodeHeader, GroundTruth, VizStep, maps};

use super::{
    APPLICATION_ID, EntityInfo, STEP_TIMELINE, Sink, VizOptions, episode_prefix, labels_of, paths,
};

/// A rerun recording, or nothing ([`Recorder::disabled`], the default).
/// Clones share the recording; it is finished (the file's footer written)
/// when the last clone is dropped, and [`Recorder::flush`] waits for what
/// was logged. A file recording is written under a temporary name and put
/// at its path by the first successful flush; one dropped without a flush
/// (the run failed) is discarded, so an existing file is never lost.
#[derive(Clone, Default)]
pub struct Recorder {
    inner: Option<Inner>,
}

#[derive(Clone)]
struct Inner {
    // Dropped first: the last clone's stream writes the file's footer
    // before the guard below decides what becomes of the file.
    rec: RecordingStream,
    opts: VizOptions,
    target: String,
    file: Option<std::sync::Arc<FileGuard>>,
}

/// A file recording is written under a temporary name beside its target
/// and renamed by the first successful [`Recorder::flush`]; a recording
/// dropped without one (an error, a panic) is removed, so an existing file
/// at the target is never truncated or half-written.
struct FileGuard {
    tmp: std::path::PathBuf,
    target: std::path::PathBuf,
    committed: std::sync::atomic::AtomicBool,
}

impl FileGuard {
    fn commit(&self) -> Result<()> {
        use std::sync::atomic::Ordering;
        if self.committed.swap(true, Ordering::SeqCst) {
            return Ok(());
        }
        std::fs::rename(&self.tmp, &self.target).map_err(|e| VizError::Flush {
            target: self.target.display().to_string(),
            message: format!("renaming {} into place: {e}", self.tmp.display()),
        })
    }
}

impl Drop for FileGuard {
    fn drop(&mut self) {
        if !self.committed.load(std::sync::atomic::Ordering::SeqCst) {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// The messages a memory recorder collected, for tests.
pub struct MemoryLog {
    rec: RecordingStream,
    storage: re_sdk::sink::MemorySinkStorage,
}

impl MemoryLog {
    /// Flushes the recording and summarises every message received so far,
    /// by entity path (`/episode/val_0/camera/rgb`, ...).
    pub fn entities(&self) -> Result<BTreeMap<String, EntityInfo>> {
        self.rec.flush_blocking().map_err(|e| VizError::Flush {
            target: "memory".into(),
            message: e.to_string(),
        })?;
        let mut out: BTreeMap<String, EntityInfo> = BTreeMap::new();
        for msg in self.storage.take() {
            let re_sdk::log::LogMsg::ArrowMsg(_, arrow) = msg else {
                continue;
            };
            let chunk =
                re_sdk::log::Chunk::from_arrow_msg(&arrow).map_err(|e| VizError::Flush {
                    target: "memory".into(),
                    message: format!("undecodable chunk: {e}"),
                })?;
            let e = out.entry(chunk.entity_path().to_string()).or_default();
            for d in chunk.component_descriptors() {
                e.components.insert(d.component.to_string());
            }
            if chunk.is_static() {
                e.is_static = true;
            }
            let step = re_sdk::TimelineName::from_static_str(STEP_TIMELINE);
            if let Some(col) = chunk.timelines().get(&step) {
                e.steps.extend(col.times_raw().iter().copied());
            }
        }
        Ok(out)
    }
}

impl Recorder {
    /// Logs nothing and costs nothing.
    pub fn disabled() -> Self {
        Self { inner: None }
    }

    /// A recording into `sink`; `recording_id` names it (the same id merges
    /// in the viewer).
    pub fn open(sink: &Sink, recording_id: &str, opts: VizOptions) -> Result<Self> {
        let builder = RecordingStreamBuilder::new(APPLICATION_ID).recording_id(recording_id);
        let mut file = None;
        let (rec, target) = match sink {
            Sink::File(path) => {
                let target = path.display().to_string();
                let name = path
                    .file_name()
                    .map(|n| n.to_string_lossy().to_string())
                    .unwrap_or_else(|| "recording.rrd".into());
                let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
                let rec = builder.save(&tmp).map_err(|source| VizError::Sink {
                    target: target.clone(),
                    source,
                })?;
                file = Some(std::sync::Arc::new(FileGuard {
                    tmp,
                    target: path.clone(),
                    committed: std::sync::atomic::AtomicBool::new(false),
                }));
                (rec, target)
            }
            Sink::Connect(addr) => {
                let url = Sink::connect_url(addr.as_deref());
                let rec =
                    builder
                        .connect_grpc_opts(url.clone())
                        .map_err(|source| VizError::Sink {
                            target: url.clone(),
                            source,
                        })?;
                (rec, url)
            }
        };
        let mut r = Self::start(rec, opts, target);
        if let Some(i) = r.inner.as_mut() {
            i.file = file;
        }
        Ok(r)
    }

    /// A recording into `path` (`.rrd`).
    pub fn save(path: impl AsRef<Path>, recording_id: &str, opts: VizOptions) -> Result<Self> {
        Self::open(&Sink::File(path.as_ref().to_path_buf()), recording_id, opts)
    }

    /// A recording kept in memory (tests): the second value reads it back.
    pub fn memory(recording_id: &str, opts: VizOptions) -> Result<(Self, MemoryLog)> {
        let (rec, storage) = RecordingStreamBuilder::new(APPLICATION_ID)
            .recording_id(recording_id)
            .memory()
            .map_err(|source| VizError::Sink {
                target: "memory".into(),
                source,
            })?;
        let log = MemoryLog {
            rec: rec.clone(),
            storage,
        };
        Ok((Self::start(rec, opts, "memory".into()), log))
    }

    fn start(rec: RecordingStream, opts: VizOptions, target: String) -> Self {
        // Only the `step` timeline: wall-clock and tick timelines would make
        // two runs of the same episodes differ.
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        let r = Self {
            inner: Some(Inner {
                rec,
                opts,
                target,
                file: None,
            }),
        };
        r.log_static_context();
        r
    }

    /// Logs the 27-class annotation context at the root, once.
    fn log_static_context(&self) {
        let Some(inner) = &self.inner else { return };
        let names = semantic_names();
        let classes: Vec<ClassDescriptionMapElem> = (0..NUM_SEMANTIC)
            .map(|k| {
                let [r, g, b] = SEMANTIC_PALETTE[k];
                (k as u16, names[k], Rgba32::from_rgb(r, g, b)).into()
            })
            .collect();
        // Logging only fails on serialisation of these fixed values.
        let _ = inner.rec.log_static("/", &AnnotationContext::new(classes));
    }

    /// The underlying stream, for loggers of other data (datasets).
    pub(crate) fn stream(&self) -> Option<&RecordingStream> {
        self.inner.as_ref().map(|i| &i.rec)
    }

    /// True unless disabled.
    pub fn is_enabled(&self) -> bool {
        self.inner.is_some()
    }

    /// The settings (default when disabled).
    pub fn options(&self) -> VizOptions {
        self.inner.as_ref().map(|i| i.opts).unwrap_or_default()
    }

    /// The visualiser of one episode, logged under `episode/<id>/` (the id
    /// with characters other than ASCII letters, digits, `_` and `-`
    /// replaced by `_`). Disabled when the recorder is.
    pub fn episode(&self, id: &str) -> EpisodeViz {
        EpisodeViz {
            inner: self.inner.as_ref().map(|i| EpisodeInner {
                rec: i.rec.clone(),
                target: i.target.clone(),
                opts: i.opts,
                prefix: episode_prefix(id),
                start: None,
                camera_height: 0.0,
                trajectory: Vec::new(),
            }),
        }
    }

    /// Waits until everything logged so far reached the sink (up to 60 s
    /// for a viewer connection).
    pub fn flush(&self) -> Result<()> {
        let Some(i) = &self.inner else { return Ok(()) };
        i.rec
            .flush_with_timeout(Duration::from_secs(60))
            .map_err(|e| VizError::Flush {
                target: i.target.clone(),
                message: e.to_string(),
            })?;
        // A file recording goes into place at its first successful flush
        // (what is logged after that still reaches the same file).
        match &i.file {
            Some(f) => f.commit(),
            None => Ok(()),
        }
    }
}

/// One episode's visualiser; see [`Recorder::episode`].
#[derive(Default)]
pub struct EpisodeViz {
    inner: Option<EpisodeInner>,
}

struct EpisodeInner {
    rec: RecordingStream,
    target: String,
    opts: VizOptions,
    prefix: String,
    start: Option<l2m_core::Pose2>,
    camera_height: f32,
    trajectory: Vec<[f32; 2]>,
}

impl EpisodeInner {
    fn path(&self, rel: &str) -> String {
        format!("{}/{rel}", self.prefix)
    }

    fn err(&self, source: re_sdk::RecordingStreamError) -> VizError {
        VizError::Sink {
            target: self.target.clone(),
            source,
        }
    }

    fn log(&self, rel: &str, a: &impl re_sdk::AsComponents) -> Result<()> {
        self.rec.log(self.path(rel), a).map_err(|e| self.err(e))
    }

    fn log_static(&self, rel: &str, a: &impl re_sdk::AsComponents) -> Result<()> {
        self.rec
            .log_static(self.path(rel), a)
            .map_err(|e| self.err(e))
    }
}

/// The reference name of an action (`MOVE_FORWARD`, ...).
fn action_name(a: Action) -> &'static str {
    match a {
        Action::Stop => "STOP",
        Action::MoveForward => "MOVE_FORWARD",
        Action::TurnLeft => "TURN_LEFT",
        Action::TurnRight => "TURN_RIGHT",
    }
}

/// Map cell `[row, col]` to 2-D view coordinates (x = column, y = row, at
/// the cell centre).
fn cell_xy(c: [usize; 2]) -> [f32; 2] {
    [c[1] as f32 + 0.5, c[0] as f32 + 0.5]
}

/// The 3-class occupancy annotation context.
pub(crate) fn occupancy_context() -> AnnotationContext {
    let classes: Vec<ClassDescriptionMapElem> = OccupancyClass::ALL
        .iter()
        .map(|c| {
            let [r, g, b] = OCCUPANCY_PALETTE[c.index()];
            (c.index() as u16, c.name(), Rgba32::from_rgb(r, g, b)).into()
        })
        .collect();
    AnnotationContext::new(classes)
}

fn segmentation(labels: Vec<u8>, w: usize, h: usize) -> SegmentationImage {
    SegmentationImage::new(
        labels,
        ImageFormat::segmentation([w as u32, h as u32], ChannelDatatype::U8),
    )
}

fn plane_image(a: &Array<f32>) -> Result<Image> {
    let s = a.shape();
    if s.len() != 3 || s[0] != 1 {
        return Err(VizError::Shape {
            what: "map plane".into(),
            expected: "[1, H, W]".into(),
            found: format!("{s:?}"),
        });
    }
    Ok(Image::from_elements(
        a.data(),
        [s[2] as u32, s[1] as u32],
        ColorModel::L,
    ))
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(v.len() * 4);
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
    out
}

impl EpisodeViz {
    /// A visualiser that logs nothing.
    pub fn disabled() -> Self {
        Self { inner: None }
    }

    /// True unless disabled: callers build a [`VizStep`] only then.
    pub fn is_enabled(&self) -> bool {
        self.inner.is_some()
    }

    /// Logs what is fixed for the episode (statically): the view
    /// coordinates (z up), the pinhole camera, the occupancy annotation
    /// contexts and, when ground truth is on, the ground-truth top-down
    /// semantics and goal view points.
    pub fn begin(&mut self, header: &EpisodeHeader, gt: &GroundTruth) -> Result<()> {
        let Some(i) = self.inner.as_mut() else {
            return Ok(());
        };
        i.start = Some(header.start);
        i.camera_height = header.camera.camera_height;
        i.trajectory.clear();
        let root = i.prefix.clone();
        i.rec
            .log_static(root, &ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(|e| i.err(e))?;
        let cam = header.camera;
        let (fx, fy, cx, cy) = cam.pinhole();
        i.log_static(
            paths::CAMERA,
            &Pinhole::new([[fx, 0.0, 0.0], [0.0, fy, 0.0], [cx, cy, 1.0]])
                .with_resolution([cam.width as f32, cam.height as f32]),
        )?;
        for p in [
            paths::EGO_OCCUPANCY_INPUT,
            paths::EGO_OCCUPANCY,
            paths::MAP_OCCUPANCY,
        ] {
            i.log_static(p, &occupancy_context())?;
        }
        if i.opts.ground_truth {
            if let Some(sem) = &gt.semantic {
                let (labels, w, h) = labels_of(sem)?;
                i.log_static(paths::GT_SEMANTIC, &segmentation(labels, w, h))?;
            }
            let pts: Vec<[f32; 2]> = gt.view_points.iter().map(|&c| cell_xy(c)).collect();
            let marks = || {
                Points2D::new(pts.iter().copied())
                    .with_radii([1.5])
                    .with_colors([Rgba32::from_rgb(0, 200, 255)])
            };
            i.log_static(paths::GT_VIEW_POINTS, &marks())?;
            i.log_static(paths::MAP_VIEW_POINTS, &marks())?;
        }
        Ok(())
    }

    /// Logs one step on the `step` timeline.
    pub fn log_step(&mut self, s: &VizStep<'_>) -> Result<()> {
        let Some(i) = self.inner.as_mut() else {
            return Ok(());
        };
        let r = s.record;
        i.rec.set_time_sequence(STEP_TIMELINE, i64::from(r.step));
        // Camera pose: the RDF camera axes (right, down, forward) in the
        // z-up world, at the camera height above the agent.
        let (sy, cy) = r.pose.yaw.sin_cos();
        i.log(
            paths::CAMERA,
            &Transform3D::from_translation_mat3x3(
                [r.pose.x, r.pose.y, i.camera_height],
                [[sy, -cy, 0.0], [0.0, 0.0, -1.0], [cy, sy, 0.0]],
            ),
        )?;
        let (w, h) = (s.rgb.width as u32, s.rgb.height as u32);
        i.log(paths::RGB, &Image::from_rgb24(s.rgb.data.clone(), [w, h]))?;
        i.log(
            paths::DEPTH,
            &DepthImage::from_data_type_and_bytes(
                f32_bytes(&s.depth.data),
                [s.depth.width as u32, s.depth.height as u32],
                ChannelDatatype::F32,
            )
            .with_meter(1.0),
        )?;
        if i.opts.ground_truth
            && let Some(l) = s.labels
        {
            i.log(
                paths::LABELS,
                &segmentation(l.data.clone(), l.width, l.height),
            )?;
        }
        for (name, path) in [
            (maps::SEGMENTATION, paths::SEGMENTATION),
            (maps::EGO_OCCUPANCY_INPUT, paths::EGO_OCCUPANCY_INPUT),
            (maps::EGO_OCCUPANCY, paths::EGO_OCCUPANCY),
            (maps::EGO_SEMANTIC, paths::EGO_SEMANTIC),
            (maps::GLOBAL_SEMANTIC, paths::MAP_SEMANTIC),
            (maps::GLOBAL_OCCUPANCY, paths::MAP_OCCUPANCY),
        ] {
            if let Some(a) = s.maps.get(name) {
                let (labels, w, h) = labels_of(a)?;
                i.log(path, &segmentation(labels, w, h).with_draw_order(0.0))?;
            }
        }
        for (name, path) in [
            (maps::TARGET_PROBABILITY, paths::MAP_TARGET_PROBABILITY),
            (maps::TARGET_UNCERTAINTY, paths::MAP_TARGET_UNCERTAINTY),
        ] {
            if let Some(a) = s.maps.get(name) {
                i.log(path, &plane_image(a)?.with_draw_order(-1.0))?;
            }
        }
        if let Some(a) = s.maps.get(maps::EXPLORED) {
            let sh = a.shape();
            let mask: Vec<u8> = a
                .data()
                .iter()
                .map(|&v| if v > 0.5 { 255 } else { 0 })
                .collect();
            if sh.len() == 3 {
                i.log(
                    paths::MAP_EXPLORED,
                    &Image::from_l8(mask, [sh[2] as u32, sh[1] as u32]).with_draw_order(-2.0),
                )?;
            }
        }
        let e = s.extra;
        if let Some(c) = e.agent_cell {
            let p = cell_xy(c);
            i.trajectory.push(p);
            let rel = i.start.map_or(0.0, |st| r.pose.yaw - st.yaw);
            // Map frame: the start heading points to row 0, left is -col.
            let dir = [-rel.sin() * 4.0, -rel.cos() * 4.0];
            i.log(
                paths::MAP_AGENT,
                &Points2D::new([p])
                    .with_radii([1.5])
                    .with_colors([Rgba32::from_rgb(255, 40, 40)])
                    .with_draw_order(30.0),
            )?;
            i.log(
                &format!("{}/heading", paths::MAP_AGENT),
                &Arrows2D::from_vectors([dir])
                    .with_origins([p])
                    .with_colors([Rgba32::from_rgb(255, 40, 40)]),
            )?;
            i.log(
                paths::MAP_TRAJECTORY,
                &LineStrips2D::new([i.trajectory.clone()])
                    .with_colors([Rgba32::from_rgb(255, 140, 0)])
                    .with_draw_order(20.0),
            )?;
        }
        match r.goal_cell {
            Some(g) => i.log(
                paths::MAP_GOAL,
                &Points2D::new([cell_xy(g)])
                    .with_radii([2.0])
                    .with_colors([Rgba32::from_rgb(0, 220, 0)])
                    .with_draw_order(31.0),
            )?,
            None => i.log(paths::MAP_GOAL, &Points2D::clear_fields())?,
        }
        let path: Vec<[f32; 2]> = e.path.iter().map(|&c| cell_xy(c)).collect();
        i.log(
            paths::MAP_PATH,
            &LineStrips2D::new([path])
                .with_colors([Rgba32::from_rgb(0, 160, 255)])
                .with_draw_order(25.0),
        )?;
        if let Some(a) = r.action {
            i.log(paths::ACTION, &TextLog::new(action_name(a)))?;
        }
        if r.stop {
            i.log(
                paths::STOP,
                &TextLog::new(format!("STOP at step {}", r.step)),
            )?;
        }
        if let Some(d) = e.distance_to_goal {
            i.log(paths::DISTANCE_TO_GOAL, &Scalars::single(f64::from(d)))?;
        }
        if let Some(h) = e.map_entropy {
            i.log(paths::MAP_ENTROPY, &Scalars::single(f64::from(h)))?;
        }
        Ok(())
    }
}
