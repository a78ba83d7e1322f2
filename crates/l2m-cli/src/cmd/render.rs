//! `l2m render`: render an episode's observations and its top-down map.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use l2m_core::{Action, CameraIntrinsics, Environment, Observation, Pose2};
use l2m_world::agent::AgentConfig;
use l2m_world::env::SimEnv;
use l2m_world::episodes::{EpisodeSet, EpisodeTask};
use l2m_world::nav::NavGrid;
use l2m_world::sets::Split;
use l2m_world::topdown::{TopDownConfig, topdown_maps};

use crate::{data, draw::Canvas, imageio};

/// Render an episode: the RGB, depth (16-bit PNG, millimetres) and
/// colourised semantics of its start view and of the first steps along the
/// shortest path, a top-down semantic map with the agent and goal view
/// points, and the camera intrinsics as JSON.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    noise: crate::noise_args::NoiseArgs,
    /// Split whose default episodes to use.
    #[arg(long, value_parser = data::parse_split, default_value = "val")]
    split: Split,
    /// Episode file (default: the split's default episodes).
    #[arg(long)]
    episodes: Option<PathBuf>,
    /// Folder with the scene files the episodes name (default: the split's
    /// default set of `--world`).
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// Which world's default set, when `--scenes` is not given.
    #[arg(long, value_parser = data::parse_world, default_value_t = l2m_world::sets::DEFAULT_WORLD)]
    world: l2m_world::sets::World,
    /// Episode id, or its index in the file.
    #[arg(long, default_value = "0")]
    episode: String,
    /// Frames along the shortest path after the start view.
    #[arg(long, default_value_t = 0)]
    steps: usize,
    /// Image width, pixels.
    #[arg(long, default_value_t = 256)]
    width: usize,
    /// Image height, pixels.
    #[arg(long, default_value_t = 256)]
    height: usize,
    /// Horizontal field of view, degrees.
    #[arg(long, default_value_t = 90.0)]
    hfov: f32,
    /// Output folder.
    #[arg(long, default_value = "out/render")]
    out: PathBuf,
}

/// Finds an episode by id or index.
pub fn find_episode<'a>(
    set: &'a EpisodeSet,
    key: &str,
) -> Result<&'a l2m_world::episodes::Episode> {
    if let Some(e) = set.episodes.iter().find(|e| e.episode_id == key) {
        return Ok(e);
    }
    match key.parse::<usize>() {
        Ok(i) if i < set.episodes.len() => Ok(&set.episodes[i]),
        Ok(i) => bail!(
            "episode index {i} out of range: the file has {} episodes",
            set.episodes.len()
        ),
        Err(_) => bail!("no episode with id `{key}`"),
    }
}

/// Writes one observation's images as `<stem>_rgb.png`, `<stem>_depth.png`
/// and `<stem>_semantic.png`.
pub fn write_observation(dir: &Path, stem: &str, obs: &Observation) -> Result<()> {
    imageio::write_rgb_image(&dir.join(format!("{stem}_rgb.png")), &obs.rgb)?;
    imageio::write_depth_mm(&dir.join(format!("{stem}_depth.png")), &obs.depth)?;
    if let Some(sem) = &obs.semantic {
        imageio::write_labels(&dir.join(format!("{stem}_semantic.png")), sem)?;
    }
    Ok(())
}

/// Writes the top-down semantic map of a scene with the agent's trajectory
/// and the goal view points.
pub fn write_topdown(
    path: &Path,
    scene: &l2m_world::Scene,
    task: &EpisodeTask,
    poses: &[Pose2],
) -> Result<()> {
    let maps = topdown_maps(scene, &TopDownConfig::default());
    let mut canvas = Canvas::semantic(maps.spec, &maps.semantic, 4);
    for v in &task.view_points {
        canvas.disc(*v, 0.03, [0, 200, 0]);
    }
    for w in poses.windows(2) {
        canvas.line(w[0].position(), w[1].position(), [255, 255, 255]);
    }
    if let Some(p) = poses.last() {
        canvas.agent(p, 0.18);
    }
    imageio::write_rgb(path, canvas.px.width, canvas.px.height, &canvas.px.rgb)
}

impl Args {
    pub fn run(self) -> Result<()> {
        anyhow::ensure!(
            self.width > 0 && self.height > 0 && self.width <= 8192 && self.height <= 8192,
            "--width and --height must be in 1..=8192 pixels, got {} x {}",
            self.width,
            self.height
        );
        anyhow::ensure!(
            self.hfov > 0.0 && self.hfov < 180.0,
            "--hfov must be in (0, 180) degrees, got {}",
            self.hfov
        );
        let set = data::load_episodes(self.split, self.episodes.as_deref())?;
        let episode = find_episode(&set, &self.episode)?;
        let task = set.task(episode)?;
        let scene = match &self.scenes {
            Some(dir) => {
                let f = data::scene_file(dir, &task.scene_id).with_context(|| {
                    let (id, scene) = (&task.episode_id, &task.scene_id);
                    format!(
                        "episode {id} names scene `{scene}`: no {scene}.json.gz or {scene}.json in {}",
                        dir.display()
                    )
                })?;
                l2m_world::Scene::load(&f)
                    .with_context(|| format!("loading scene {}", f.display()))?
            }
            None => data::load_world_scenes(self.world, self.split, None)?
                .into_iter()
                .find(|s| s.name == task.scene_id)
                .with_context(|| {
                    format!(
                        "episode {} names scene `{}`, not in the {} set of world {}",
                        task.episode_id,
                        task.scene_id,
                        self.split.name(),
                        self.world
                    )
                })?,
        };
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating {}", self.out.display()))?;

        let agent = AgentConfig::default();
        let camera = CameraIntrinsics {
            hfov: self.hfov.to_radians(),
            ..agent.camera()
        }
        .with_size(self.width, self.height);
        let nav = NavGrid::build(&scene, &agent, 0.05);
        let noise = self.noise.noise()?;
        let mut env = SimEnv::new(scene.clone(), camera, agent).with_noise(noise);
        let obs = env.reset(task.start)?;
        write_observation(&self.out, "step000", &obs)?;
        let mut poses = vec![task.start];
        let goal = task
            .view_points
            .iter()
            .copied()
            .min_by(|a, b| {
                let da = nav
                    .geodesic(task.start.position(), *a)
                    .unwrap_or(f32::INFINITY);
                let db = nav
                    .geodesic(task.start.position(), *b)
                    .unwrap_or(f32::INFINITY);
                da.total_cmp(&db)
            })
            .context("episode has no view points")?;
        for i in 1..=self.steps {
            let action = nav
                .next_action(&env.pose(), goal, &agent, 0.1)
                .unwrap_or(Action::Stop);
            if action == Action::Stop {
                break;
            }
            env.step(action)?;
            let obs = env.observe()?;
            write_observation(&self.out, &format!("step{i:03}"), &obs)?;
            poses.push(env.pose());
        }
        write_topdown(&self.out.join("topdown.png"), &scene, &task, &poses)?;
        let intr = serde_json::json!({
            "width": camera.width, "height": camera.height, "hfov_deg": self.hfov,
            "camera_height_m": camera.camera_height, "max_depth_m": camera.max_depth,
            "pinhole": { "fx": camera.pinhole().0, "fy": camera.pinhole().1, "cx": camera.pinhole().2, "cy": camera.pinhole().3 },
            "convention": "xn = -1 + 2u/(W-1), yn = 1 - 2v/(H-1); X = xn*tan(hfov/2)*d, Y = yn*tan(hfov/2)*(H/W)*d, Z = -d (planar depth d)",
            "episode": task.episode_id, "scene": task.scene_id, "category": task.category.name(),
            "start": { "x": task.start.x, "y": task.start.y, "yaw": task.start.yaw },
            "noise": noise.describe(),
        });
        let p = self.out.join("intrinsics.json");
        l2m_core::fsio::write_atomic(&p, serde_json::to_string_pretty(&intr)?.as_bytes())?;
        eprintln!(
            "rendered episode {} ({}, {}) in {}: {} frame(s), topdown.png, intrinsics.json -> {} (noise: {})",
            task.episode_id,
            task.scene_id,
            task.category.name(),
            self.split.name(),
            poses.len(),
            self.out.display(),
            noise.describe()
        );
        Ok(())
    }
}
