//! What a collection run does: trajectory source, skip rules, window length,
//! image and crop sizes, and the projection / map / ground-truth settings.

use l2m_core::grid::CELL_SIZE;
use l2m_core::{CameraIntrinsics, EgoGrid};
use l2m_map::MapConfig;
use l2m_projection::{GtCropOptions, ProjectionParams};
use l2m_world::agent::AgentConfig;
use l2m_world::topdown::TopDownConfig;

use crate::error::{CollectError, Result};

/// Where the trajectories come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TrajectorySource {
    /// The code's recipe (reference section 8.1, D8): replay each episode's
    /// stored shortest-path action list (`shortest_paths[0]`) from its start
    /// pose.
    #[default]
    Episodes,
    /// The paper's recipe: greedy geodesic follower paths between random
    /// pairs of navigable points of the scene's largest navigable component.
    RandomPairs,
}

impl TrajectorySource {
    /// `episodes` or `random-pairs`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Episodes => "episodes",
            Self::RandomPairs => "random-pairs",
        }
    }
}

/// Parameters of [`TrajectorySource::RandomPairs`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RandomPairConfig {
    /// Smallest geodesic start-goal distance, metres (1.0).
    pub min_geodesic: f32,
    /// Pairs drawn per sequence before the sequence is given up (32).
    pub attempts: usize,
}

impl Default for RandomPairConfig {
    fn default() -> Self {
        Self {
            min_geodesic: 1.0,
            attempts: 32,
        }
    }
}

/// How the stored RGB and labels are made at `image_size` from the
/// `render_size` observation.
///
/// Depth and occupancy always come from one render at `render_size`
/// (256 x 256 in the reference); the stored depth is that depth resized by
/// nearest neighbour (PyTorch's rule, [`l2m_projection::resize_nearest`]),
/// exactly as the reference's segmentation projection resizes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ImageMode {
    /// One render per frame: RGB is area-averaged over the
    /// `render/image`-pixel blocks (box filter, rounded), labels are taken by
    /// nearest neighbour, i.e. at the same pixels as the stored depth.
    #[default]
    Downsample,
    /// A second render of RGB and labels at `image_size` (the camera
    /// resized, same field of view); costs about `(image/render)^2` of a
    /// frame more. Depth is still the nearest-resized `render_size` depth.
    Render,
}

impl ImageMode {
    /// `downsample` or `render`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Downsample => "downsample",
            Self::Render => "render",
        }
    }
}

/// Everything that decides the content of a collected dataset (apart from
/// the scenes, the episodes and the seed).
#[derive(Clone, Debug, PartialEq)]
pub struct CollectConfig {
    /// Trajectory source (default: replayed episodes).
    pub source: TrajectorySource,
    /// Frames stored per sequence, `T` (10).
    pub steps_per_sequence: usize,
    /// Paths with fewer actions (STOP included) are skipped (11 = `T + 1`,
    /// the reference rule).
    pub min_actions: usize,
    /// Paths with more actions (STOP included) are skipped. The reference
    /// skips paths over 50 actions with 30-degree turns; our agent turns by
    /// 10 degrees, so every reference turn is three of ours: 150 keeps every
    /// path the reference rule keeps (and at most 3x as long).
    pub max_actions: usize,
    /// At most this many sequences per scene (the reference default 2 500).
    pub sequences_per_scene: usize,
    /// Windows drawn from each replayed episode (1 in the reference); the
    /// sequences of a scene are episode 0..k window 0, then window 1, ...,
    /// up to `sequences_per_scene`.
    pub windows_per_episode: usize,
    /// Side of the rendered depth used for occupancy, pixels (256).
    pub render_size: usize,
    /// Side of the stored RGB, depth and labels, pixels (128, the segmenter
    /// input).
    pub image_size: usize,
    /// How RGB and labels get to `image_size`.
    pub image_mode: ImageMode,
    /// Side of the stored map crops, cells (64).
    pub crop_size: usize,
    /// The agent (radius, 0.25 m steps, 10-degree turns, camera height).
    pub agent: AgentConfig,
    /// Depth filters and occupancy threshold (reference section 3.2-3.3).
    pub projection: ProjectionParams,
    /// The accumulated map (384 cells, reference Bayes rule).
    pub map: MapConfig,
    /// Ground-truth top-down maps (band 0.2 m below to 2.0 m above the base).
    pub topdown: TopDownConfig,
    /// Ground-truth crop options (no forward offset: quirk Q2 fixed).
    pub gt: GtCropOptions,
    /// Random-pair parameters (used by [`TrajectorySource::RandomPairs`]).
    pub random_pairs: RandomPairConfig,
    /// Sensor and motion noise of the simulator (off by default). With
    /// motion noise the replayed actions drift off their paths, the inputs
    /// are registered at the odometry estimate and the ground truth is cut
    /// at the true pose.
    pub noise: l2m_world::noise::Noise,
}

impl Default for CollectConfig {
    fn default() -> Self {
        Self {
            source: TrajectorySource::default(),
            steps_per_sequence: 10,
            min_actions: 11,
            max_actions: 150,
            sequences_per_scene: 2500,
            windows_per_episode: 1,
            render_size: 256,
            image_size: 128,
            image_mode: ImageMode::default(),
            crop_size: l2m_core::grid::CROP_SIZE,
            agent: AgentConfig::default(),
            projection: ProjectionParams::default(),
            map: MapConfig::default(),
            topdown: TopDownConfig::default(),
            gt: GtCropOptions::default(),
            random_pairs: RandomPairConfig::default(),
            noise: l2m_world::noise::Noise::default(),
        }
    }
}

impl CollectConfig {
    /// Checks the sizes and the skip rules.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, found: String, expected: &str| {
            Err(CollectError::Config {
                field,
                found,
                expected: expected.to_string(),
            })
        };
        if self.steps_per_sequence == 0 {
            return bad("steps_per_sequence", "0".into(), "at least 1");
        }
        if self.min_actions < self.steps_per_sequence + 1 {
            return bad(
                "min_actions",
                self.min_actions.to_string(),
                &format!(
                    "at least steps_per_sequence + 1 = {} (the window's last frame comes before the final STOP)",
                    self.steps_per_sequence + 1
                ),
            );
        }
        if self.max_actions < self.min_actions {
            return bad(
                "max_actions",
                self.max_actions.to_string(),
                &format!("at least min_actions = {}", self.min_actions),
            );
        }
        if self.windows_per_episode == 0 {
            return bad("windows_per_episode", "0".into(), "at least 1");
        }
        if self.render_size == 0 || self.image_size == 0 {
            return bad(
                "render_size / image_size",
                format!("{} / {}", self.render_size, self.image_size),
                "positive pixel counts",
            );
        }
        if self.image_mode == ImageMode::Downsample
            && !self.render_size.is_multiple_of(self.image_size)
        {
            return bad(
                "image_size",
                self.image_size.to_string(),
                &format!(
                    "a divisor of render_size = {} for area downsampling (or image_mode = render)",
                    self.render_size
                ),
            );
        }
        if self.crop_size == 0 {
            return bad("crop_size", "0".into(), "at least 1 cell");
        }
        if self.map.cell != CELL_SIZE {
            return bad(
                "map.cell",
                self.map.cell.to_string(),
                &format!("the crop cell size {CELL_SIZE} m"),
            );
        }
        if self.projection.validate().is_err() {
            return bad(
                "projection",
                format!("{:?}", self.projection),
                "finite, ordered thresholds",
            );
        }
        if self.random_pairs.attempts == 0 {
            return bad("random_pairs.attempts", "0".into(), "at least 1");
        }
        if let Err(e) = self.noise.validate() {
            return bad("noise", e.to_string(), "valid noise settings");
        }
        Ok(())
    }

    /// The camera of the occupancy render (`render_size` square, the
    /// reference 90-degree field of view, at the agent's camera height).
    pub fn render_camera(&self) -> CameraIntrinsics {
        self.agent
            .camera()
            .with_size(self.render_size, self.render_size)
    }

    /// The camera of the stored images (`image_size` square, same field of
    /// view): the camera to unproject the stored depth with.
    pub fn image_camera(&self) -> CameraIntrinsics {
        self.agent
            .camera()
            .with_size(self.image_size, self.image_size)
    }

    /// The geometry of the stored crops.
    pub fn crop_grid(&self) -> EgoGrid {
        EgoGrid::new(self.crop_size, CELL_SIZE)
    }

    /// The parameters as JSON, stored in the dataset metadata (merging
    /// shards requires them to be equal).
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::json!({
            "source": self.source.name(),
            "steps_per_sequence": self.steps_per_sequence,
            "min_actions": self.min_actions,
            "max_actions": self.max_actions,
            "sequences_per_scene": self.sequences_per_scene,
            "windows_per_episode": self.windows_per_episode,
            "render_size": self.render_size,
            "image_size": self.image_size,
            "image_mode": self.image_mode.name(),
            "crop_size": self.crop_size,
            "cell": CELL_SIZE,
            "agent": {
                "radius": self.agent.radius,
                "forward_step": self.agent.forward_step,
                "turn_degrees": self.agent.turn_angle.to_degrees(),
                "camera_height": self.agent.camera_height,
            },
            "projection": format!("{:?}", self.projection),
            "map": format!("{:?}", self.map),
            "topdown": format!("{:?}", self.topdown),
            "gt_forward_offset_cells": self.gt.forward_offset_cells,
            "random_pairs": {
                "min_geodesic": self.random_pairs.min_geodesic,
                "attempts": self.random_pairs.attempts,
            },
        });
        // Noiseless datasets keep the metadata they always had.
        if !self.noise.is_off()
            && let (Some(m), Ok(n)) = (v.as_object_mut(), serde_json::to_value(self.noise))
        {
            m.insert("noise".into(), n);
        }
        v
    }
}
