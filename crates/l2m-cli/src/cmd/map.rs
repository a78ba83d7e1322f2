//! `l2m map`: the L2M mapping of a recorded run (a ROS 2 bag or a
//! Foxglove-schema MCAP): depth to occupancy, the segmenter to semantics,
//! the ensemble's predictions and uncertainty Bayes-fused into the global
//! map, frame by frame, exactly as the agent of `eval` maps (the same
//! `SensorMapAgent`, without its navigator). See `docs/robot.md`.
//!
//! Outputs in `--out DIR`: `map.safetensors` (every layer, with the grid's
//! placement in the fixed frame as metadata), `occupancy.png`,
//! `semantic.png`, `uncertainty.png`, `map.mcap` (the map over time in the
//! Foxglove schemas, an episode recording that `l2m replay` reads) and
//! `summary.json` (frames used, skipped and why, cameras, timings).

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use l2m_agent::SensorMapAgent;
use l2m_core::classes::{NUM_SEMANTIC, SEMANTIC_PALETTE};
use l2m_core::{Agent, CameraIntrinsics, FrameSource, GoalCategory, Observation, SemanticClass};
use l2m_projection::PinholeRemap;
use l2m_record::bag::{self, PlanOptions, RobotRun, SkippedFrame, Topics};
use l2m_record::episode::MapGeometry;
use l2m_record::{EpisodeMeta, EpisodeRecorder};
use l2m_viz::{EpisodeHeader, GroundTruth, StepObserver};
use l2m_world::agent::AgentConfig;
use serde_json::json;

use crate::cmd::eval::MapKind;
use crate::cmd::eval::{ModelArgs, Policy, agent_config, load_source};
use crate::cmd::viz::VizArgs;

/// Map a recorded robot run with the learned models.
#[derive(clap::Args)]
pub struct Args {
    /// The recorded run: a ROS 2 bag (MCAP, CDR messages) or a
    /// Foxglove-schema MCAP (an `eval --record` file, for instance).
    #[arg(long, value_name = "RUN.mcap")]
    input: PathBuf,
    /// Output folder.
    #[arg(long, default_value = "out/map")]
    out: PathBuf,
    /// Colour images (`sensor_msgs/msg/Image` rgb8, bgr8, rgba8, bgra8, or
    /// `foxglove.RawImage`).
    #[arg(long, default_value = "/camera/color/image_raw")]
    rgb_topic: String,
    /// Depth images registered to the colour camera (16UC1 millimetres or
    /// 32FC1 metres).
    #[arg(long, default_value = "/camera/depth/image_raw")]
    depth_topic: String,
    /// The colour camera's calibration (`sensor_msgs/msg/CameraInfo` or
    /// `foxglove.CameraCalibration`).
    #[arg(long, default_value = "/camera/color/camera_info")]
    camera_info_topic: String,
    /// Transform topics (repeatable); a topic ending in `tf_static` holds at
    /// every time; missing ones are skipped.
    #[arg(long = "tf-topic", default_values_t = ["/tf".to_string(), "/tf_static".to_string()])]
    tf_topics: Vec<String>,
    /// An odometry topic (`nav_msgs/msg/Odometry`), read as the transform
    /// from its `header.frame_id` to its `child_frame_id`.
    #[arg(long)]
    odom_topic: Option<String>,
    /// The world frame of the map (default `map`, else `odom`: the first
    /// connected to the camera).
    #[arg(long)]
    fixed_frame: Option<String>,
    /// The camera's optical frame (default: the depth images' `frame_id`).
    #[arg(long)]
    camera_frame: Option<String>,
    /// Pair a depth image with the RGB image nearest in time within this
    /// many milliseconds.
    #[arg(long, default_value_t = 20.0)]
    sync_tolerance_ms: f64,
    /// Hold a moving transform this many milliseconds past its first or
    /// last sample.
    #[arg(long, default_value_t = 100.0)]
    tf_tolerance_ms: f64,
    /// Map every N-th usable frame.
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// Map at most N frames.
    #[arg(long)]
    max_frames: Option<usize>,
    /// The camera's height above the floor, metres (default: its height in
    /// the fixed frame at the first frame, the floor being `z = 0`).
    #[arg(long)]
    camera_height: Option<f64>,
    /// Skip frames whose camera height differs from the mapping height by
    /// more than this, metres.
    #[arg(long, default_value_t = 0.05)]
    height_tolerance: f64,
    /// Skip frames whose camera is tilted (pitch or roll) by more than this
    /// many degrees: the projection assumes a level camera.
    #[arg(long, default_value_t = 5.0)]
    max_tilt_deg: f64,
    /// The class whose probability and uncertainty the figures and the
    /// visualisation show (a goal category: chair, bed, ...).
    #[arg(long, default_value = "chair")]
    target: String,
    /// Map snapshots in `map.mcap` every N frames from frame 0, and at the
    /// last frame (0: only the last).
    #[arg(long, default_value_t = 10)]
    snapshot_interval: u32,
    #[command(flatten)]
    models: ModelArgs,
    #[command(flatten)]
    viz: VizArgs,
}

/// A frame left out by the mapping itself (after the bag's plan).
fn skip(frame: &bag::PlannedFrame, kind: &'static str, reason: String) -> SkippedFrame {
    SkippedFrame {
        depth: frame.depth,
        stamp: frame.stamp,
        kind,
        reason,
    }
}

/// The mapping state over the frames of a run.
struct Mapper<'a> {
    args: &'a Args,
    target: GoalCategory,
    camera: CameraIntrinsics,
    height: f64,
    remap: PinholeRemap,
    agent: SensorMapAgent<'static>,
    recorder: &'a l2m_viz::Recorder,
    label: String,
    stem: String,
    observer: StepObserver,
    header: Option<EpisodeHeader>,
    skipped: Vec<SkippedFrame>,
    mapped: usize,
    total: usize,
    map_s: f64,
    failure: Option<anyhow::Error>,
}

impl Mapper<'_> {
    /// Checks a frame's camera, or says why it is skipped.
    fn check(&self, frame: &bag::PlannedFrame, fp: &bag::FloorPose) -> Option<SkippedFrame> {
        let a = self.args;
        if fp.tilt > a.max_tilt_deg.to_radians() {
            return Some(skip(
                frame,
                "tilted",
                format!(
                    "the camera is tilted by {:.1} degrees (pitch {:.1}, roll {:.1}), more than \
                     --max-tilt-deg {:.1}: the projection assumes a level camera",
                    fp.tilt.to_degrees(),
                    fp.pitch.to_degrees(),
                    fp.roll.to_degrees(),
                    a.max_tilt_deg
                ),
            ));
        }
        if (fp.height - self.height).abs() > a.height_tolerance {
            return Some(skip(
                frame,
                "height",
                format!(
                    "the camera is {:.3} m high, not the mapping height {:.3} m \
                     (--height-tolerance {})",
                    fp.height, self.height, a.height_tolerance
                ),
            ));
        }
        None
    }

    /// Starts the map and its recording at the first mapped frame.
    fn start(&mut self, obs: &Observation) -> Result<()> {
        self.agent.reset(obs, self.target, 0);
        let map = self.agent.map().expect("reset made the map");
        let header = EpisodeHeader {
            episode_id: self.stem.clone(),
            scene: self.args.input.display().to_string(),
            target: self.target.semantic().name().to_string(),
            target_index: self.target.semantic().index(),
            camera: self.camera,
            start: obs.pose,
            map_size: map.size(),
            map_cell: map.config().cell,
            method: format!("l2m map ({})", self.label),
            gt_view_points: Vec::new(),
        };
        let meta = EpisodeMeta {
            episode_index: 0,
            snapshot_interval: self.args.snapshot_interval,
            params: header.to_json(),
            camera: Some(self.camera),
            map: Some(MapGeometry {
                start: obs.pose,
                size: map.size(),
                cell: map.config().cell,
            }),
        };
        let mcap = EpisodeRecorder::create(self.args.out.join("map.mcap"), meta)?;
        self.observer = StepObserver::new(self.recorder.episode(&self.stem), Some(mcap), None);
        self.observer.begin(&header, &GroundTruth::default())?;
        self.header = Some(header);
        Ok(())
    }

    /// Maps one frame.
    fn frame(
        &mut self,
        frame: &bag::PlannedFrame,
        rgb: &l2m_core::image::RgbImage,
        depth: &l2m_core::image::DepthImage,
    ) -> Result<()> {
        let fp = bag::floor_pose(&frame.camera_pose);
        if let Some(s) = self.check(frame, &fp) {
            self.skipped.push(s);
            return Ok(());
        }
        let at = || {
            format!(
                "{}: frame {} (depth message {})",
                self.args.input.display(),
                frame.frame,
                frame.depth
            )
        };
        let obs = Observation {
            rgb: self.remap.rgb(rgb).with_context(at)?,
            depth: self.remap.depth(depth).with_context(at)?,
            semantic: None,
            pose: fp.pose,
        };
        let t = Instant::now();
        if self.header.is_none() {
            self.start(&obs)?;
        }
        self.agent.observe(&obs);
        self.map_s += t.elapsed().as_secs_f64();
        self.observer.after_observe(&obs, &self.agent);
        self.mapped += 1;
        if self.mapped.is_multiple_of(100) {
            eprintln!(
                "[map] {} of {} frames, {:.1} frames/s",
                self.mapped,
                self.total,
                self.mapped as f64 / self.map_s
            );
        }
        Ok(())
    }
}

impl Args {
    fn topics(&self) -> Topics {
        Topics {
            rgb: self.rgb_topic.clone(),
            depth: self.depth_topic.clone(),
            camera_info: self.camera_info_topic.clone(),
            tf: self.tf_topics.clone(),
            odometry: self.odom_topic.clone(),
        }
    }

    fn check(&self) -> Result<GoalCategory> {
        self.viz.check()?;
        if self.viz.ground_truth {
            bail!("--ground-truth: a recorded run has no ground truth to show");
        }
        if !(self.sync_tolerance_ms >= 0.0 && self.tf_tolerance_ms >= 0.0) {
            bail!("--sync-tolerance-ms and --tf-tolerance-ms must be >= 0");
        }
        if !(self.max_tilt_deg >= 0.0 && self.height_tolerance >= 0.0) {
            bail!("--max-tilt-deg and --height-tolerance must be >= 0");
        }
        if self.stride == 0 {
            bail!("--stride must be at least 1");
        }
        GoalCategory::from_name(&self.target).with_context(|| {
            format!(
                "--target `{}` is not a goal category (one of: {})",
                self.target,
                GoalCategory::ALL
                    .iter()
                    .map(|c| c.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
    }

    /// The camera height: given, or the first frame's.
    fn height(&self, plan: &bag::Plan) -> Result<f64> {
        let Some(first) = plan.frames.first() else {
            bail!(
                "{}: no frame can be mapped: {}",
                self.input.display(),
                reasons(&plan.skipped)
            );
        };
        let height = match self.camera_height {
            Some(h) => h,
            None => bag::floor_pose(&first.camera_pose).height,
        };
        if !(height.is_finite() && height > 0.05) {
            bail!(
                "the camera is {height:.3} m above the fixed frame `{}`'s z = 0 at the first \
                 frame; give its height above the floor with --camera-height",
                plan.fixed_frame
            );
        }
        Ok(height)
    }

    /// Runs the mapping.
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        let target = self.check()?;
        let mut run = RobotRun::open(&self.input, self.topics())?;
        let index = run.index()?;
        let opts = PlanOptions {
            sync_tolerance: (self.sync_tolerance_ms * 1e6).round() as u64,
            tf_tolerance: (self.tf_tolerance_ms * 1e6).round() as u64,
            fixed_frame: self.fixed_frame.clone(),
            camera_frame: self.camera_frame.clone(),
            stride: self.stride,
            max_frames: self.max_frames,
        };
        let plan = index.plan(&opts)?;
        let index_s = t0.elapsed().as_secs_f64();
        eprintln!(
            "[map] {}: {} depth and {} RGB images, {} frames to map ({} skipped), camera \
             `{}` in `{}`; indexed in {index_s:.1} s",
            self.input.display(),
            index.depth.len(),
            index.rgb.len(),
            plan.frames.len(),
            plan.skipped.len(),
            plan.camera_frame,
            plan.fixed_frame,
        );
        let height = self.height(&plan)?;
        let source_camera = index.camera.pinhole().map_err(|e| {
            anyhow::anyhow!(
                "{}: `{}`: {e}",
                self.input.display(),
                index.topics.camera_info
            )
        })?;
        let camera = CameraIntrinsics {
            camera_height: height as f32,
            ..AgentConfig::default().camera()
        };
        let remap = PinholeRemap::new(&source_camera, &camera)
            .context("resampling the recorded camera to the models' camera")?;
        let models = self.models.resolve()?;
        let source = load_source(&models).context("loading the learned models")?;
        let cfg = agent_config(Policy::UpperBound, MapKind::Learned);
        let agent = SensorMapAgent::with_source(cfg, camera, None, Box::new(source))?;
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating {}", self.out.display()))?;
        let stem = self
            .input
            .file_stem()
            .map_or_else(|| "run".into(), |s| s.to_string_lossy().to_string());
        let recorder = self.viz.recorder(&format!("l2m_map_{stem}"))?;
        let mut m = Mapper {
            args: &self,
            target,
            camera,
            height,
            remap,
            agent,
            recorder: &recorder,
            label: models.label.clone(),
            stem,
            observer: StepObserver::disabled(),
            header: None,
            skipped: plan.skipped.clone(),
            mapped: 0,
            total: plan.frames.len(),
            map_s: 0.0,
            failure: None,
        };
        run.read_frames(&plan, |frame, rgb, depth| {
            match m.frame(frame, &rgb, &depth) {
                Ok(()) => ControlFlow::Continue(()),
                Err(e) => {
                    m.failure = Some(e);
                    ControlFlow::Break(())
                }
            }
        })?;
        if let Some(e) = m.failure.take() {
            return Err(e);
        }
        if m.mapped == 0 {
            bail!(
                "{}: no frame can be mapped: {}",
                self.input.display(),
                reasons(&m.skipped)
            );
        }
        m.skipped.sort_by_key(|s| (s.stamp, s.depth));
        m.observer.finish_maps(&m.agent);
        let mcap_path = self.out.join("map.mcap");
        if let Some(e) = m.observer.take_error() {
            bail!("recording {}: {e}", mcap_path.display());
        }
        let map = m.agent.map().expect("mapped at least one frame");
        let grid = grid_json(map, &plan.fixed_frame, m.header.as_ref().map(|h| h.start));
        let layers = write_layers(&self.out, &m.agent, target.semantic(), &grid)?;
        let stats = m.agent.stats();
        let mut by_kind: BTreeMap<&str, usize> = BTreeMap::new();
        for s in &m.skipped {
            *by_kind.entry(s.kind).or_default() += 1;
        }
        let frames_per_s = m.mapped as f64 / m.map_s.max(1e-9);
        let total_s = t0.elapsed().as_secs_f64();
        let summary = json!({
            "input": self.input.display().to_string(),
            "topics_present": run.topics_present(),
            "topics": {
                "rgb": index.topics.rgb,
                "depth": index.topics.depth,
                "camera_info": index.topics.camera_info,
                "tf": index.topics.tf,
                "odometry": index.topics.odometry,
            },
            "fixed_frame": plan.fixed_frame,
            "camera_frame": plan.camera_frame,
            "camera": {
                "source": source_camera,
                "distortion_model": index.camera.distortion_model,
                "distortion_ignored": index.camera.is_distorted(),
                "model": camera,
                "identity": m.remap.is_identity(),
                "coverage": m.remap.coverage(),
            },
            "frames": {
                "depth_images": index.depth.len(),
                "rgb_images": index.rgb.len(),
                "camera_infos": index.camera_infos,
                "transforms": index.transforms,
                "mapped": m.mapped,
                "skipped": m.skipped.len(),
                "skipped_by_kind": by_kind,
                "skipped_frames": m.skipped,
                "agent_errors": stats.errors,
                "first_agent_error": stats.first_error,
            },
            "map": grid,
            "target": target.name(),
            "layers": layers,
            "models": {
                "predictor": models.predictor.display().to_string(),
                "segmenter": models.segmenter.display().to_string(),
                "label": models.label,
            },
            "timing": {
                "index_s": index_s,
                "map_s": m.map_s,
                "frames_per_s": frames_per_s,
                "total_s": total_s,
            },
        });
        let rec = m
            .observer
            .take_recording()
            .expect("the recording was started with the first frame");
        rec.finish(&summary)
            .with_context(|| format!("finishing {}", mcap_path.display()))?;
        recorder.flush()?;
        let text = serde_json::to_string_pretty(&summary)? + "\n";
        l2m_core::fsio::write_atomic(self.out.join("summary.json"), text.as_bytes())
            .context("writing summary.json")?;
        eprintln!(
            "[map] mapped {} frames ({} skipped) at {frames_per_s:.1} frames/s; wrote {} \
             (map.safetensors, occupancy.png, semantic.png, uncertainty.png, map.mcap, \
             summary.json) in {total_s:.1} s",
            m.mapped,
            m.skipped.len(),
            self.out.display()
        );
        if stats.errors > 0 {
            eprintln!(
                "[map] {} frames had a pipeline error; the first: {}",
                stats.errors,
                stats.first_error.as_deref().unwrap_or("?")
            );
        }
        Ok(())
    }
}

/// Where the global map lies in the fixed frame.
fn grid_json(
    map: &l2m_map::GlobalMap,
    fixed_frame: &str,
    start: Option<l2m_core::Pose2>,
) -> serde_json::Value {
    let n = map.size();
    let frame_geo = map.frame();
    let at = |r: i64, c: i64| {
        let p = frame_geo.cell_to_world(r, c);
        [f64::from(p.x), f64::from(p.y)]
    };
    // The steps over the whole side, so that the f32 positions' rounding
    // is spread over it.
    let side = (n.max(2) - 1) as i64;
    let origin = at(0, 0);
    let step = |p: [f64; 2]| {
        [
            (p[0] - origin[0]) / side as f64,
            (p[1] - origin[1]) / side as f64,
        ]
    };
    json!({
        "frame_id": fixed_frame,
        "size": n,
        "cell": map.config().cell,
        "start": start,
        "origin": origin,
        "col_step": step(at(0, side)),
        "row_step": step(at(side, 0)),
        "about": "cell (row, col) has its centre at origin + col * col_step + row * row_step \
                  in frame_id (metres)",
    })
}

/// "N frames: kind (count), ..." for an error message.
fn reasons(skipped: &[SkippedFrame]) -> String {
    if skipped.is_empty() {
        return "the run has no frames".into();
    }
    let mut first: BTreeMap<&str, (usize, &str)> = BTreeMap::new();
    for s in skipped {
        first.entry(s.kind).or_insert((0, &s.reason)).0 += 1;
    }
    let parts: Vec<String> = first
        .iter()
        .map(|(k, (n, why))| format!("{n} skipped as {k} (first: {why})"))
        .collect();
    parts.join("; ")
}

/// Writes `map.safetensors` and the three figures; returns their description.
fn write_layers(
    out: &Path,
    agent: &SensorMapAgent<'_>,
    target: SemanticClass,
    grid: &serde_json::Value,
) -> Result<serde_json::Value> {
    use safetensors::tensor::{Dtype, TensorView};
    let map = agent.map().expect("mapped");
    let n = map.size();
    let plane = n * n;
    let explored: Vec<f32> = map
        .explored()
        .iter()
        .map(|&e| if e { 1.0 } else { 0.0 })
        .collect();
    let stats_var = agent
        .step_frame()
        .is_some_and(|f| f.map.uncertainty.is_some());
    let mut layers: Vec<(&str, Vec<f32>, usize)> = vec![
        (
            "occupancy",
            map.occupancy().to_vec(),
            map.occupancy().len() / plane,
        ),
        ("semantic", map.semantic().to_vec(), NUM_SEMANTIC),
        ("explored", explored.clone(), 1),
    ];
    if stats_var {
        layers.push(("uncertainty", map.uncertainty().to_vec(), NUM_SEMANTIC));
    }
    let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = layers
        .iter()
        .map(|(name, v, c)| {
            (
                name.to_string(),
                v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                vec![*c, n, n],
            )
        })
        .collect();
    let views = bytes
        .iter()
        .map(|(k, b, s)| TensorView::new(Dtype::F32, s.clone(), b).map(|v| (k.clone(), v)))
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| anyhow::anyhow!("building map.safetensors: {e}"))?;
    let classes: Vec<&str> = SemanticClass::ALL.iter().map(|c| c.name()).collect();
    // One metadata entry (a JSON object with sorted keys), so that the
    // file's bytes do not depend on a hash map's order.
    let about = json!({
        "grid": grid,
        "semantic_classes": classes,
        "occupancy_classes": ["void", "occupied", "free"],
        "target": target.name(),
    });
    let metadata: std::collections::HashMap<String, String> =
        [("l2m.map".to_string(), about.to_string())]
            .into_iter()
            .collect();
    let file = safetensors::serialize(views, &Some(metadata))
        .map_err(|e| anyhow::anyhow!("serialising map.safetensors: {e}"))?;
    l2m_core::fsio::write_atomic(out.join("map.safetensors"), &file)
        .context("writing map.safetensors")?;

    // Figures: row 0 at the top, as the map's rows.
    let occ = map.occupancy();
    let occ_c = occ.len() / plane;
    let mut rgb = Vec::with_capacity(plane * 3);
    for i in 0..plane {
        let k = (0..occ_c)
            .max_by(|&a, &b| occ[a * plane + i].total_cmp(&occ[b * plane + i]))
            .unwrap_or(0);
        let v = match (explored[i] > 0.0, k) {
            (false, _) | (true, 0) => 128,
            (true, 1) => 0,
            _ => 255,
        };
        rgb.extend_from_slice(&[v, v, v]);
    }
    crate::imageio::write_rgb(&out.join("occupancy.png"), n, n, &rgb)?;
    let sem = map.semantic();
    let mut rgb = Vec::with_capacity(plane * 3);
    for i in 0..plane {
        let k = (0..NUM_SEMANTIC)
            .max_by(|&a, &b| sem[a * plane + i].total_cmp(&sem[b * plane + i]))
            .unwrap_or(0);
        rgb.extend_from_slice(SEMANTIC_PALETTE.get(k).unwrap_or(&[255, 255, 255]));
    }
    crate::imageio::write_rgb(&out.join("semantic.png"), n, n, &rgb)?;
    let t = target.index();
    let u = if stats_var {
        &map.uncertainty()[t * plane..(t + 1) * plane]
    } else {
        &explored[..0]
    };
    let top = u.iter().copied().fold(0.0f32, f32::max);
    let mut rgb = Vec::with_capacity(plane * 3);
    for i in 0..plane {
        let v = u.get(i).map_or(0, |&x| {
            if top > 0.0 {
                (255.0 * (x / top).clamp(0.0, 1.0)).round() as u8
            } else {
                0
            }
        });
        rgb.extend_from_slice(&[v, v, v]);
    }
    crate::imageio::write_rgb(&out.join("uncertainty.png"), n, n, &rgb)?;
    Ok(json!({
        "file": "map.safetensors",
        "tensors": layers.iter().map(|(name, _, c)| json!({"name": name, "shape": [c, n, n]})).collect::<Vec<_>>(),
        "figures": {
            "occupancy.png": "grey: not explored or void; black: occupied; white: free",
            "semantic.png": "the most probable class per cell (the class palette)",
            "uncertainty.png": format!("the ensemble variance of `{}`, scaled to its maximum {top}", target.name()),
        },
    }))
}
