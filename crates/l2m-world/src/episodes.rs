//! ObjectNav episode generation and habitat-format episode files.
//!
//! Files follow habitat's ObjectNav JSON layout (reference section 9.2),
//! gzip-compressed when the name ends in `.gz`: a list of `episodes`, the goals
//! once per scene and category in `goals_by_category` (keyed
//! `"<basename(scene_id)>_<category>"`, the key habitat-lab's
//! `ObjectNavDatasetV1` looks up; files with the older
//! `"<scene_id>.glb_<category>"` keys still load), and the two dataset-level
//! category maps.
//! Positions and rotations are in habitat's y-up axes; [`Episode::start_pose`]
//! and [`EpisodeSet::view_points`] convert to our world frame with
//! [`l2m_core::geometry::habitat`]. The layout, the axes and the difficulty
//! thresholds are documented in `docs/formats.md` (`## Episode files`).
//!
//! Generation ([`generate_episodes`]) is deterministic in its seed: view
//! points are the navigable points of a 0.1 m lattice within 1.0 m of an
//! instance of the category with a wall-free line of sight to it; one
//! distance field per (scene, category) from all its view points gives the
//! geodesic distance of candidate starts, which are classified easy or hard
//! by distance window and geodesic / euclidean ratio, then drawn to match the
//! target mean distances.

use std::collections::BTreeMap;
use std::path::Path;

use glam::{Vec2, Vec3};
use l2m_core::geometry::habitat;
use l2m_core::{GoalCategory, Pose2, Rng, SemanticClass};
use serde::{Deserialize, Serialize};

use crate::agent::{AgentConfig, CollisionWorld, Footprint};
use crate::nav::{DistanceField, NAV_CELL, NavGrid, SUCCESS_DISTANCE, SceneOracle};
use crate::scene::Scene;
use crate::sets::Split;

/// Seed of the default episode sets (`datasets/episodes/<split>.json.gz`).
pub const DEFAULT_EPISODE_SEED: u64 = 2022;

/// Episode difficulty (reference section 9.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Difficulty {
    /// Geodesic / euclidean ratio at most 1.05, mean geodesic near 4.5 m.
    Easy,
    /// Ratio at least 1.1, mean geodesic near 6.5 m.
    Hard,
}

impl Difficulty {
    /// `"easy"` or `"hard"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Easy => "easy",
            Self::Hard => "hard",
        }
    }
}

/// `info` of an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    /// Geodesic distance from the start to the nearest goal view point, m.
    pub geodesic_distance: f32,
    /// Straight-line distance from the start to that view point, m.
    pub euclidean_distance: f32,
    /// Difficulty class.
    pub difficulty: Difficulty,
}

/// An agent state of a view point (habitat axes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    /// Position `[x, y, z]`, habitat y-up, metres.
    pub position: [f32; 3],
    /// Rotation quaternion `[x, y, z, w]` (facing the object).
    pub rotation: [f32; 4],
}

/// A goal view point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewPoint {
    /// Where the agent stands.
    pub agent_state: AgentState,
    /// Fraction of the object's sample points (its nearest point and its
    /// boxes' centres) with a wall-free line of sight from here, in (0, 1].
    pub iou: f32,
}

/// One goal object (habitat `ObjectGoal`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectGoal {
    /// Centre of the object's bounding box, habitat axes.
    pub position: [f32; 3],
    /// Radius of the object's floor-plan bounding circle, metres.
    pub radius: Option<f32>,
    /// Instance id in the scene.
    pub object_id: u32,
    /// `"<category>_<instance id>"`.
    pub object_name: String,
    /// Category name.
    pub object_category: String,
    /// Id of the room the object stands in, as a string.
    pub room_id: Option<String>,
    /// Kind of that room (`"living_room"`, ...).
    pub room_name: Option<String>,
    /// Navigable points within 1.0 m of the object, in sight of it.
    pub view_points: Vec<ViewPoint>,
}

/// One episode (habitat `ObjectGoalNavEpisode`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Unique id within the set.
    pub episode_id: String,
    /// The scene's name ([`Scene::name`]).
    pub scene_id: String,
    /// Start position `[x, y, z]`, habitat y-up, metres.
    pub start_position: [f32; 3],
    /// Start rotation quaternion `[x, y, z, w]` (a yaw about habitat `+Y`).
    pub start_rotation: [f32; 4],
    /// Goal category name.
    pub object_category: String,
    /// Distances and difficulty.
    pub info: EpisodeInfo,
    /// Always empty: goals are stored once per category in
    /// [`EpisodeSet::goals_by_category`], as in habitat.
    #[serde(default)]
    pub goals: Vec<ObjectGoal>,
    /// The room id of the start, if known.
    #[serde(default)]
    pub start_room: Option<String>,
    /// Optional action-id sequences of shortest paths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shortest_paths: Option<Vec<Vec<u8>>>,
}

impl Episode {
    /// The start pose in our world frame.
    pub fn start_pose(&self) -> Pose2 {
        let p = habitat::position_to_world(self.start_position);
        Pose2::new(p.x, p.y, habitat::rotation_to_yaw(self.start_rotation))
    }

    /// The goal category (`None` if the name is unknown).
    pub fn category(&self) -> Option<GoalCategory> {
        GoalCategory::from_name(&self.object_category)
    }

    /// The key of this episode's goals in [`EpisodeSet::goals_by_category`].
    pub fn goals_key(&self) -> String {
        goals_key(&self.scene_id, &self.object_category)
    }
}

/// The `goals_by_category` key of a scene and category, habitat-lab's
/// rule: `"<basename(scene_id)>_<category>"` (`val_006_chair`; for an MP3D
/// `scene_id` of `mp3d/X/X.glb`, `X.glb_chair`).
pub fn goals_key(scene_id: &str, category: &str) -> String {
    let base = scene_id.rsplit('/').next().unwrap_or(scene_id);
    format!("{base}_{category}")
}

/// The key files written before habitat-lab compatibility used:
/// `"<scene_id>.glb_<category>"`.
fn legacy_goals_key(scene_id: &str, category: &str) -> String {
    format!("{scene_id}.glb_{category}")
}

/// A habitat ObjectNav dataset file.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeSet {
    /// The episodes.
    pub episodes: Vec<Episode>,
    /// Goals per [`goals_key`] (`"<basename(scene_id)>_<category>"`).
    pub goals_by_category: BTreeMap<String, Vec<ObjectGoal>>,
    /// Category name to task id (its index in [`GoalCategory::ALL`]).
    pub category_to_task_category_id: BTreeMap<String, u32>,
    /// Category name to mpcat40 index.
    pub category_to_mp3d_category_id: BTreeMap<String, u32>,
}

/// An episode resolved into our world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeTask {
    /// Episode id.
    pub episode_id: String,
    /// Scene name.
    pub scene_id: String,
    /// Goal category.
    pub category: GoalCategory,
    /// Start pose, world frame.
    pub start: Pose2,
    /// Every view point of every goal instance, world frame.
    pub view_points: Vec<Vec2>,
    /// Stored geodesic distance, metres.
    pub geodesic_distance: f32,
    /// Difficulty.
    pub difficulty: Difficulty,
}

impl EpisodeTask {
    /// The oracle of this episode on the scene's navigable grid: geodesic
    /// distance to the nearest goal view point, success distance 0.1 m.
    pub fn oracle(&self, nav: NavGrid, agent: &AgentConfig) -> SceneOracle {
        SceneOracle::new(nav, self.view_points.clone(), agent)
    }
}

/// Errors reading, writing, validating or generating episodes.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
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
    /// The JSON is malformed or a field is missing or has the wrong type.
    #[error("{path}: invalid episode JSON at `{field}`: {message}")]
    Parse {
        /// File.
        path: String,
        /// JSON path of the offending field (`episodes[3].info`).
        field: String,
        /// serde's message.
        message: String,
    },
    /// A field has an impossible value.
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        /// File (or `<memory>`).
        path: String,
        /// JSON path of the field.
        field: String,
        /// What was expected.
        message: String,
    },
    /// Generation could not meet the configuration.
    #[error("episode generation: {0}")]
    Generation(String),
}

/// mpcat40 index of a goal category (habitat's `category_to_mp3d_category_id`).
pub fn mp3d_category_id(c: GoalCategory) -> u32 {
    match c {
        GoalCategory::Chair => 3,
        GoalCategory::Table => 5,
        GoalCategory::Cushion => 8,
        GoalCategory::Sofa => 10,
        GoalCategory::Bed => 11,
        GoalCategory::Counter => 26,
        GoalCategory::Plant => 14,
        GoalCategory::Toilet => 18,
        GoalCategory::TvMonitor => 22,
        GoalCategory::Cabinet => 7,
        GoalCategory::Fireplace => 27,
    }
}

impl EpisodeSet {
    /// An empty set with the dataset-level category maps filled in.
    pub fn new() -> Self {
        Self {
            category_to_task_category_id: GoalCategory::ALL
                .iter()
                .map(|c| (c.name().to_string(), c.task_id() as u32))
                .collect(),
            category_to_mp3d_category_id: GoalCategory::ALL
                .iter()
                .map(|c| (c.name().to_string(), mp3d_category_id(*c)))
                .collect(),
            ..Self::default()
        }
    }

    /// The episodes of one scene, in file order.
    pub fn episodes_for_scene<'a>(
        &'a self,
        scene_id: &'a str,
    ) -> impl Iterator<Item = &'a Episode> + 'a {
        self.episodes.iter().filter(move |e| e.scene_id == scene_id)
    }

    /// The goals of an episode's scene and category (empty if none).
    pub fn goals_of(&self, episode: &Episode) -> &[ObjectGoal] {
        self.goals_by_category
            .get(&episode.goals_key())
            .map(Vec::as_slice)
            .unwrap_or(&[])
    }

    /// Every view point of an episode's goals, in our world frame.
    pub fn view_points(&self, episode: &Episode) -> Vec<Vec2> {
        self.goals_of(episode)
            .iter()
            .flat_map(|g| g.view_points.iter())
            .map(|v| habitat::position_to_world(v.agent_state.position).truncate())
            .collect()
    }

    /// An episode in our world frame.
    pub fn task(&self, episode: &Episode) -> Result<EpisodeTask, EpisodeError> {
        let category = episode.category().ok_or_else(|| EpisodeError::Invalid {
            path: "<memory>".into(),
            field: format!("episode {}: object_category", episode.episode_id),
            message: format!("unknown category {:?}", episode.object_category),
        })?;
        let view_points = self.view_points(episode);
        if view_points.is_empty() {
            return Err(EpisodeError::Invalid {
                path: "<memory>".into(),
                field: format!("goals_by_category[{:?}]", episode.goals_key()),
                message: format!("episode {} has no goal view points", episode.episode_id),
            });
        }
        Ok(EpisodeTask {
            episode_id: episode.episode_id.clone(),
            scene_id: episode.scene_id.clone(),
            category,
            start: episode.start_pose(),
            view_points,
            geodesic_distance: episode.info.geodesic_distance,
            difficulty: episode.info.difficulty,
        })
    }

    /// Renames goals stored under the older `"<scene_id>.glb_<category>"`
    /// keys to [`goals_key`], for every episode whose key is missing.
    fn upgrade_legacy_keys(&mut self) {
        for e in &self.episodes {
            let key = e.goals_key();
            if self.goals_by_category.contains_key(&key) {
                continue;
            }
            let old = legacy_goals_key(&e.scene_id, &e.object_category);
            if let Some(g) = self.goals_by_category.remove(&old) {
                self.goals_by_category.insert(key, g);
            }
        }
    }

    /// Number of episodes of each difficulty `(easy, hard)`.
    pub fn difficulty_counts(&self) -> (usize, usize) {
        let easy = self
            .episodes
            .iter()
            .filter(|e| e.info.difficulty == Difficulty::Easy)
            .count();
        (easy, self.episodes.len() - easy)
    }

    /// The set restricted to one scene (its episodes and goals), for
    /// habitat's one-file-per-scene layout.
    pub fn for_scene(&self, scene_id: &str) -> EpisodeSet {
        let keys: std::collections::BTreeSet<String> = self
            .episodes_for_scene(scene_id)
            .map(Episode::goals_key)
            .collect();
        EpisodeSet {
            episodes: self.episodes_for_scene(scene_id).cloned().collect(),
            goals_by_category: self
                .goals_by_category
                .iter()
                .filter(|(k, _)| keys.contains(*k))
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
            category_to_task_category_id: self.category_to_task_category_id.clone(),
            category_to_mp3d_category_id: self.category_to_mp3d_category_id.clone(),
        }
    }

    /// Parses JSON text; `path` names the source in errors.
    pub fn from_json_str(text: &str, path: &str) -> Result<Self, EpisodeError> {
        let mut set: EpisodeSet =
            crate::textio::parse_json(text).map_err(|e| EpisodeError::Parse {
                path: path.to_string(),
                field: e.field,
                message: e.message,
            })?;
        set.upgrade_legacy_keys();
        set.validate_at(path)?;
        Ok(set)
    }

    /// Compact JSON text.
    pub fn to_json_string(&self) -> String {
        serde_json::to_string(self).expect("episode sets serialise")
    }

    /// Reads a file, gzip-compressed (detected by its magic bytes) or plain
    /// JSON (`crate::textio::read_text`), and validates it.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, EpisodeError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let io = |source| EpisodeError::Io {
            path: name.clone(),
            source,
        };
        let text = crate::textio::read_text(path).map_err(io)?;
        Self::from_json_str(&text, &name)
    }

    /// Writes the set atomically (`crate::textio::write_text`):
    /// gzip-compressed if the name ends in `.gz`, plain JSON otherwise.
    /// Parent directories are created.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), EpisodeError> {
        Ok(crate::textio::write_text(
            path.as_ref(),
            &self.to_json_string(),
        )?)
    }

    /// Checks values serde cannot: known categories, finite coordinates,
    /// unit quaternions, non-negative distances, and that every episode's
    /// goals exist.
    pub fn validate_at(&self, path: &str) -> Result<(), EpisodeError> {
        let bad = |field: String, message: String| EpisodeError::Invalid {
            path: path.to_string(),
            field,
            message,
        };
        let check_pos = |field: String, p: &[f32; 3]| {
            if p.iter().all(|v| v.is_finite()) {
                Ok(())
            } else {
                Err(bad(
                    field,
                    format!("expected finite coordinates, got {p:?}"),
                ))
            }
        };
        let check_rot = |field: String, q: &[f32; 4]| {
            let n = q.iter().map(|v| v * v).sum::<f32>().sqrt();
            if n.is_finite() && (n - 1.0).abs() < 1e-3 {
                Ok(())
            } else {
                Err(bad(
                    field,
                    format!("expected a unit quaternion [x, y, z, w], got {q:?}"),
                ))
            }
        };
        for (key, goals) in &self.goals_by_category {
            for (i, g) in goals.iter().enumerate() {
                let f = format!("goals_by_category[{key:?}][{i}]");
                if GoalCategory::from_name(&g.object_category).is_none() {
                    return Err(bad(
                        format!("{f}.object_category"),
                        format!("unknown category {:?}", g.object_category),
                    ));
                }
                check_pos(format!("{f}.position"), &g.position)?;
                for (j, v) in g.view_points.iter().enumerate() {
                    let fv = format!("{f}.view_points[{j}].agent_state");
                    check_pos(format!("{fv}.position"), &v.agent_state.position)?;
                    check_rot(format!("{fv}.rotation"), &v.agent_state.rotation)?;
                }
            }
        }
        let mut ids: std::collections::HashMap<&str, usize> = std::collections::HashMap::new();
        for (i, e) in self.episodes.iter().enumerate() {
            let f = format!("episodes[{i}]");
            if let Some(j) = ids.insert(e.episode_id.as_str(), i) {
                return Err(bad(
                    format!("{f}.episode_id"),
                    format!(
                        "duplicate episode id {:?} (also episodes[{j}]); ids must be unique",
                        e.episode_id
                    ),
                ));
            }
            if e.category().is_none() {
                return Err(bad(
                    format!("{f}.object_category"),
                    format!(
                        "unknown category {:?}, expected one of the 11 goal categories",
                        e.object_category
                    ),
                ));
            }
            check_pos(format!("{f}.start_position"), &e.start_position)?;
            check_rot(format!("{f}.start_rotation"), &e.start_rotation)?;
            for (name, v) in [
                ("geodesic_distance", e.info.geodesic_distance),
                ("euclidean_distance", e.info.euclidean_distance),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(bad(
                        format!("{f}.info.{name}"),
                        format!("expected a non-negative distance, got {v}"),
                    ));
                }
            }
            match self.goals_by_category.get(&e.goals_key()) {
                None => {
                    return Err(bad(
                        format!("{f}.object_category"),
                        format!("no goals_by_category entry {:?}", e.goals_key()),
                    ));
                }
                Some(goals) if goals.iter().all(|g| g.view_points.is_empty()) => {
                    return Err(bad(
                        format!("goals_by_category[{:?}]", e.goals_key()),
                        format!(
                            "episode {} ({f}) has no goal view point: an episode needs one to be scored",
                            e.episode_id
                        ),
                    ));
                }
                Some(_) => {}
            }
        }
        Ok(())
    }
}

/// A window of geodesic distances, metres (inclusive).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistanceWindow {
    /// Lower bound.
    pub min: f32,
    /// Upper bound.
    pub max: f32,
}

impl DistanceWindow {
    /// True if `d` is inside.
    pub fn contains(&self, d: f32) -> bool {
        d >= self.min && d <= self.max
    }
    /// Midpoint: the mean of the uniform target distances drawn in it.
    pub fn mean(&self) -> f32 {
        0.5 * (self.min + self.max)
    }
}

/// Episode generation parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeConfig {
    /// Goal categories, in output order.
    pub categories: Vec<GoalCategory>,
    /// Easy episodes in total, spread evenly over the categories.
    pub easy_total: usize,
    /// Hard episodes in total, spread evenly over the categories.
    pub hard_total: usize,
    /// Easy: geodesic / euclidean ratio at most this (1.05).
    pub easy_max_ratio: f32,
    /// Hard: ratio at least this (1.1).
    pub hard_min_ratio: f32,
    /// Easy geodesic window, metres ([2.5, 6.5], mean 4.5).
    pub easy_window: DistanceWindow,
    /// Hard geodesic window, metres ([4.0, 9.0], mean 6.5).
    pub hard_window: DistanceWindow,
    /// Minimum geodesic distance of any episode, metres (1.0).
    pub min_geodesic: f32,
    /// View points lie within this distance of the object, metres (1.0).
    pub view_point_radius: f32,
    /// Spacing of the view-point lattice, metres (0.1; a multiple of the
    /// navigation cell).
    pub view_point_spacing: f32,
    /// Success distance the start must be away from, metres (0.1).
    pub success_distance: f32,
    /// Navigable-grid cell, metres (0.05).
    pub nav_cell: f32,
    /// The agent.
    pub agent: AgentConfig,
    /// Qualifying candidate starts gathered per difficulty before drawing,
    /// per episode needed from a (scene, category).
    pub candidates_per_episode: usize,
    /// At most this many starts are tried per episode needed from a
    /// (scene, category) (at least 200).
    pub max_tries_per_episode: usize,
    /// Record `shortest_paths`: the action ids of the oracle follower from
    /// the start to within the success distance of a view point (true).
    pub shortest_paths: bool,
}

impl Default for EpisodeConfig {
    /// The default validation set: 11 categories x 20 episodes (14 easy and
    /// 6 hard each, the paper's easy share of 68 %).
    fn default() -> Self {
        Self {
            categories: GoalCategory::ALL.to_vec(),
            easy_total: 154,
            hard_total: 66,
            easy_max_ratio: 1.05,
            hard_min_ratio: 1.1,
            easy_window: DistanceWindow { min: 2.5, max: 6.5 },
            hard_window: DistanceWindow { min: 4.0, max: 9.0 },
            min_geodesic: 1.0,
            view_point_radius: 1.0,
            view_point_spacing: 0.1,
            success_distance: SUCCESS_DISTANCE,
            nav_cell: NAV_CELL,
            agent: AgentConfig::default(),
            candidates_per_episode: 3,
            max_tries_per_episode: 400,
            shortest_paths: true,
        }
    }
}

impl EpisodeConfig {
    /// The default set of `world`: [`EpisodeConfig::default`] for world v1,
    /// [`EpisodeConfig::world_v2`] for world v2.
    pub fn for_world(world: crate::sets::World) -> Self {
        match world {
            crate::sets::World::V1 => Self::default(),
            crate::sets::World::V2 => Self::world_v2(),
        }
    }

    /// The validation set of world v2: 1,100 episodes (100 per category, 70
    /// easy and 30 hard).
    pub fn world_v2() -> Self {
        Self {
            easy_total: 770,
            hard_total: 330,
            easy_window: DistanceWindow {
                min: 6.0,
                max: 11.0,
            },
            hard_window: DistanceWindow {
                min: 9.0,
                max: 15.0,
            },
            ..Self::default()
        }
    }

    /// The paper-sized test set: 2,480 episodes, 1,685 easy and 795 hard.
    pub fn paper() -> Self {
        Self {
            easy_total: 1685,
            hard_total: 795,
            ..Self::default()
        }
    }

    fn window(&self, d: Difficulty) -> DistanceWindow {
        match d {
            Difficulty::Easy => self.easy_window,
            Difficulty::Hard => self.hard_window,
        }
    }

    /// The difficulty of a start with geodesic `g` and euclidean `e`
    /// distance, if it qualifies for either.
    pub fn classify(&self, g: f32, e: f32) -> Option<Difficulty> {
        if g < self.min_geodesic || g <= self.success_distance || e <= 0.0 {
            return None;
        }
        let ratio = g / e;
        if ratio <= self.easy_max_ratio && self.easy_window.contains(g) {
            Some(Difficulty::Easy)
        } else if ratio >= self.hard_min_ratio && self.hard_window.contains(g) {
            Some(Difficulty::Hard)
        } else {
            None
        }
    }

    /// Episodes of difficulty `d` for the category at position `i` of
    /// [`EpisodeConfig::categories`] (the remainder goes to the first ones).
    pub fn quota(&self, i: usize, d: Difficulty) -> usize {
        let total = match d {
            Difficulty::Easy => self.easy_total,
            Difficulty::Hard => self.hard_total,
        };
        let n = self.categories.len().max(1);
        total / n + usize::from(i < total % n)
    }
}

fn round_mm(v: f32) -> f32 {
    (v * 1000.0).round() / 1000.0
}

fn to_habitat(p: Vec2) -> [f32; 3] {
    habitat::position_from_world(Vec3::new(p.x, p.y, 0.0)).map(round_mm)
}

/// The nearest point of a footprint to `p`.
fn nearest_on(fp: &Footprint, p: Vec2) -> Vec2 {
    let l = fp.to_local(p).clamp(-fp.half, fp.half);
    fp.center + fp.axis * l.x + fp.axis.perp() * l.y
}

/// Per-scene data shared by every category.
struct SceneData<'a> {
    scene: &'a Scene,
    nav: NavGrid,
    world: CollisionWorld,
    /// Wall (structure) mask on the nav grid.
    walls: Vec<bool>,
}

impl SceneData<'_> {
    fn wall_at(&self, p: Vec2) -> bool {
        let spec = self.nav.spec();
        let (r, c) = spec.world_to_cell(p);
        spec.contains(r, c) && self.walls[r as usize * spec.cols + c as usize]
    }

    /// True if the floor-plan segment crosses no wall cell (ends excluded
    /// within half a cell, so that a wall-mounted object is in sight).
    fn sight(&self, a: Vec2, b: Vec2) -> bool {
        let step = 0.5 * self.nav.spec().cell;
        let len = a.distance(b);
        let n = (len / step).ceil() as usize;
        (1..n).all(|i| {
            let t = i as f32 / n as f32;
            len * (1.0 - t) < step || !self.wall_at(a.lerp(b, t))
        })
    }
}

fn wall_mask(scene: &Scene, nav: &NavGrid) -> Vec<bool> {
    let spec = *nav.spec();
    let mut mask = vec![false; spec.rows * spec.cols];
    for s in &scene.solids {
        let (z0, z1) = s.z_range();
        if s.class != SemanticClass::Structure || z1 < 0.3 || z0 > 2.0 {
            continue;
        }
        let fp = Footprint::of_solid(s);
        let (lo, hi) = fp.aabb();
        let (r0, c0) = spec.world_to_cell(Vec2::new(lo.x, hi.y));
        let (r1, c1) = spec.world_to_cell(Vec2::new(hi.x, lo.y));
        for r in r0.max(0)..=r1.min(spec.rows as i64 - 1) {
            for c in c0.max(0)..=c1.min(spec.cols as i64 - 1) {
                if fp.contains(spec.cell_center(r, c)) {
                    mask[r as usize * spec.cols + c as usize] = true;
                }
            }
        }
    }
    mask
}

/// The goals (with view points) of every instance of `category` in a scene.
fn category_goals(
    data: &SceneData,
    category: GoalCategory,
    cfg: &EpisodeConfig,
) -> Vec<ObjectGoal> {
    let scene = data.scene;
    let spec = *data.nav.spec();
    let stride = ((cfg.view_point_spacing / spec.cell).round() as i64).max(1);
    let mut goals = Vec::new();
    for inst in scene.instances_of(category.semantic()) {
        let solids: Vec<_> = scene.solids_of_instance(inst.id).collect();
        if solids.is_empty() {
            continue;
        }
        let fps: Vec<Footprint> = solids.iter().map(|s| Footprint::of_solid(s)).collect();
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for s in &solids {
            lo = lo.min(s.center() - rotated_extent(s));
            hi = hi.max(s.center() + rotated_extent(s));
        }
        let centre = 0.5 * (lo + hi);
        let radius = 0.5 * (hi.truncate() - lo.truncate()).length();
        let samples: Vec<Vec2> = fps.iter().map(|f| f.center).take(8).collect();

        let reach = cfg.view_point_radius;
        let (r0, c0) = spec.world_to_cell(Vec2::new(lo.x - reach, hi.y + reach));
        let (r1, c1) = spec.world_to_cell(Vec2::new(hi.x + reach, lo.y - reach));
        let mut view_points = Vec::new();
        for r in r0.max(0)..=r1.min(spec.rows as i64 - 1) {
            if r % stride != 0 {
                continue;
            }
            for c in c0.max(0)..=c1.min(spec.cols as i64 - 1) {
                if c % stride != 0 || !data.nav.is_navigable_cell(r, c) {
                    continue;
                }
                let p = spec.cell_center(r, c);
                let Some((near, d)) = fps
                    .iter()
                    .map(|f| (nearest_on(f, p), f.distance(p)))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                else {
                    continue;
                };
                if d > reach || !data.sight(p, near) {
                    continue;
                }
                let seen = 1 + samples.iter().filter(|&&s| data.sight(p, s)).count();
                let iou = seen as f32 / (1 + samples.len()) as f32;
                let dir = near - p;
                let yaw = if dir.length() > 1e-6 {
                    dir.y.atan2(dir.x)
                } else {
                    0.0
                };
                let hp = to_habitat(p);
                // Rounding to millimetres must not move the point off the floor.
                if !data.world.fits(habitat::position_to_world(hp).truncate()) {
                    continue;
                }
                view_points.push(ViewPoint {
                    agent_state: AgentState {
                        position: hp,
                        rotation: habitat::rotation_from_yaw(yaw).map(round_mm),
                    },
                    iou: round_mm(iou),
                });
            }
        }
        if view_points.is_empty() {
            continue;
        }
        let room = inst.room.and_then(|id| scene.room(id));
        goals.push(ObjectGoal {
            position: habitat::position_from_world(centre).map(round_mm),
            radius: Some(round_mm(radius)),
            object_id: inst.id,
            object_name: format!("{}_{}", category.name(), inst.id),
            object_category: category.name().to_string(),
            room_id: inst.room.map(|id| id.to_string()),
            room_name: room.map(|r| room_kind_name(r.kind)),
            view_points,
        });
    }
    goals
}

fn rotated_extent(s: &crate::scene::Solid) -> Vec3 {
    let (sin, cos) = s.yaw.sin_cos();
    let h = s.half_extents();
    Vec3::new(
        cos.abs() * h.x + sin.abs() * h.y,
        sin.abs() * h.x + cos.abs() * h.y,
        h.z,
    )
}

fn room_kind_name(kind: crate::scene::RoomKind) -> String {
    serde_json::to_value(kind)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// A qualifying start.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    start: Vec2,
    yaw: f32,
    geodesic: f32,
    euclid: f32,
}

/// Candidate starts of one (scene, category), split by difficulty, drawn in
/// batches from the cells the category's distance field reaches.
struct Pool {
    scene: usize,
    field: DistanceField,
    reachable: Vec<usize>,
    drawn: std::collections::HashSet<usize>,
    rng: Rng,
    tries_left: usize,
    easy: Vec<Candidate>,
    hard: Vec<Candidate>,
}

/// Candidate starts drawn per batch.
const BATCH: usize = 200;

impl Pool {
    fn new(scene: usize, field: DistanceField, rng: Rng, max_tries: usize) -> Self {
        let reachable: Vec<usize> = field
            .dist
            .data
            .iter()
            .enumerate()
            .filter(|(_, d)| d.is_finite())
            .map(|(i, _)| i)
            .collect();
        Self {
            scene,
            field,
            tries_left: if reachable.is_empty() { 0 } else { max_tries },
            reachable,
            drawn: Default::default(),
            rng,
            easy: Vec::new(),
            hard: Vec::new(),
        }
    }

    fn get(&self, d: Difficulty) -> &[Candidate] {
        match d {
            Difficulty::Easy => &self.easy,
            Difficulty::Hard => &self.hard,
        }
    }

    fn take(&mut self, d: Difficulty, i: usize) -> Candidate {
        match d {
            Difficulty::Easy => self.easy.swap_remove(i),
            Difficulty::Hard => self.hard.swap_remove(i),
        }
    }

    /// Draws batches until `d` has at least `want` candidates or the tries
    /// run out.
    fn fill(&mut self, d: Difficulty, want: usize, data: &SceneData, cfg: &EpisodeConfig) {
        while self.get(d).len() < want && self.tries_left > 0 {
            let n = BATCH.min(self.tries_left);
            self.tries_left -= n;
            self.draw(n, data, cfg);
        }
    }

    fn draw(&mut self, tries: usize, data: &SceneData, cfg: &EpisodeConfig) {
        let spec = self.field.spec;
        let lo = cfg.easy_window.min.min(cfg.hard_window.min);
        let hi = cfg.easy_window.max.max(cfg.hard_window.max);
        for _ in 0..tries {
            let i = self.reachable[self.rng.below(self.reachable.len())];
            let yaw = self
                .rng
                .range_f32(-std::f32::consts::PI, std::f32::consts::PI);
            if !self.drawn.insert(i) {
                continue;
            }
            let raw = self.field.dist.data[i];
            // The refined geodesic is at most the raw field and at least
            // about raw / 1.013 (the stencil bound): skip hopeless starts.
            if raw < lo || raw > hi * 1.02 + 0.1 {
                continue;
            }
            let (r, c) = (i / spec.cols, i % spec.cols);
            let cell = spec.cell_center(r as i64, c as i64);
            let start = habitat::position_to_world(to_habitat(cell)).truncate();
            if !data.world.fits(start) {
                continue;
            }
            let Some(path) = self.field.shortest_path_from(&data.nav, start) else {
                continue;
            };
            let geodesic = crate::nav::path_length(&path).min(raw);
            let euclid = start.distance(*path.last().expect("non-empty path"));
            let cand = Candidate {
                start,
                yaw,
                geodesic,
                euclid,
            };
            match cfg.classify(geodesic, euclid) {
                Some(Difficulty::Easy) => self.easy.push(cand),
                Some(Difficulty::Hard) => self.hard.push(cand),
                None => {}
            }
        }
    }
}

/// The action ids of the greedy geodesic follower
/// ([`NavGrid::next_action_in_field`]) from a candidate start on the
/// category's field, executed with the agent's collision model, ending with
/// STOP; `None` if it does not get within the success distance in 500 steps.
fn follow(
    data: &SceneData,
    field: &DistanceField,
    cand: &Candidate,
    cfg: &EpisodeConfig,
) -> Option<Vec<u8>> {
    let params = crate::nav::FollowerParams::from_agent(&cfg.agent, cfg.success_distance);
    let start = Pose2::new(cand.start.x, cand.start.y, cand.yaw);
    let drive = data.nav.drive(&data.world, field, start, &params, 500);
    if drive.end != crate::nav::DriveEnd::Stop {
        return None;
    }
    let d = field.geodesic_from(&data.nav, drive.pose.position())?;
    (d <= cfg.success_distance).then(|| drive.actions.iter().map(|a| a.id()).collect())
}

/// Generates ObjectNav episodes over `scenes` for one split.
///
/// For every category of `cfg` (in order) it makes `cfg.quota` easy and
/// hard episodes, spread round-robin over the scenes that contain the
/// category (in a seeded order). Each episode draws a target geodesic
/// distance uniformly in its difficulty's window and takes the unused
/// candidate start closest to it, so the mean distance approaches the
/// window's midpoint (4.5 m easy, 6.5 m hard by default). Episode ids are
/// `"<split>_<index>"`. The same inputs and seed give identical output.
pub fn generate_episodes(
    scenes: &[Scene],
    split: Split,
    cfg: &EpisodeConfig,
    seed: u64,
) -> Result<EpisodeSet, EpisodeError> {
    let mut set = EpisodeSet::new();
    let datas: Vec<SceneData> = scenes
        .iter()
        .map(|scene| {
            let nav = NavGrid::build(scene, &cfg.agent, cfg.nav_cell);
            let walls = wall_mask(scene, &nav);
            SceneData {
                scene,
                world: CollisionWorld::new(scene, &cfg.agent),
                nav,
                walls,
            }
        })
        .collect();

    // Goals per (scene, category).
    let mut goals: BTreeMap<(usize, usize), Vec<ObjectGoal>> = BTreeMap::new();
    for (si, data) in datas.iter().enumerate() {
        for (ci, &cat) in cfg.categories.iter().enumerate() {
            let g = category_goals(data, cat, cfg);
            if !g.is_empty() {
                goals.insert((si, ci), g);
            }
        }
    }

    let mut rng = Rng::derive(seed, 0xE915_0DE5);
    // (count, sum of geodesic distances) of the episodes made, per difficulty.
    let mut running = [(0usize, 0f32); 2];
    let mut next_id = 0usize;
    for (ci, &cat) in cfg.categories.iter().enumerate() {
        let mut scene_ids: Vec<usize> = (0..datas.len())
            .filter(|si| goals.contains_key(&(*si, ci)))
            .collect();
        let need_easy = cfg.quota(ci, Difficulty::Easy);
        let need_hard = cfg.quota(ci, Difficulty::Hard);
        if need_easy + need_hard == 0 {
            continue;
        }
        if scene_ids.is_empty() {
            return Err(EpisodeError::Generation(format!(
                "category {}: no scene of split {split} has a reachable instance",
                cat.name()
            )));
        }
        rng.shuffle(&mut scene_ids);
        let per_scene = (need_easy + need_hard).div_ceil(scene_ids.len());
        let mut pools: Vec<Pool> = Vec::new();
        for &si in &scene_ids {
            let data = &datas[si];
            let view_points: Vec<Vec2> = goals[&(si, ci)]
                .iter()
                .flat_map(|g| g.view_points.iter())
                .map(|v| habitat::position_to_world(v.agent_state.position).truncate())
                .collect();
            let field = data.nav.distance_field(&view_points);
            let crng = Rng::derive(seed, ((si as u64) << 8) | ci as u64);
            let max_tries = (cfg.max_tries_per_episode * per_scene).max(BATCH);
            let mut pool = Pool::new(si, field, crng, max_tries);
            let want = cfg.candidates_per_episode * per_scene;
            pool.fill(Difficulty::Easy, want, data, cfg);
            pool.fill(Difficulty::Hard, want, data, cfg);
            pools.push(pool);
        }

        // Round-robin over scenes, alternating difficulties in proportion.
        let mut wanted: Vec<Difficulty> = std::iter::repeat_n(Difficulty::Easy, need_easy)
            .chain(std::iter::repeat_n(Difficulty::Hard, need_hard))
            .collect();
        rng.shuffle(&mut wanted);
        let mut made: Vec<(Difficulty, usize, Candidate, Option<Vec<u8>>)> = Vec::new();
        for (k, &d) in wanted.iter().enumerate() {
            let window = cfg.window(d);
            // A uniform target in the window, corrected by the running
            // deficit of this difficulty's mean over the whole set so far.
            let (n, sum) = &mut running[d as usize];
            let target = (rng.range_f32(window.min, window.max)
                + (window.mean() * *n as f32 - *sum))
                .clamp(window.min, window.max);
            let nearest = |pool: &[Candidate]| {
                (0..pool.len()).min_by(|&a, &b| {
                    (pool[a].geodesic - target)
                        .abs()
                        .total_cmp(&(pool[b].geodesic - target).abs())
                })
            };
            // The round-robin scene if it has a candidate within 0.5 m of the
            // target, else the closest candidate of any scene.
            let (si, cand, actions) = loop {
                let np = pools.len();
                let mut preferred = None;
                for jj in (0..np).map(|j| (k + j) % np) {
                    let si = pools[jj].scene;
                    pools[jj].fill(d, 1, &datas[si], cfg);
                    if !pools[jj].get(d).is_empty() {
                        preferred = Some(jj);
                        break;
                    }
                }
                let Some(mut j) = preferred else {
                    return Err(EpisodeError::Generation(format!(
                        "category {}: only {} of {} {} episodes found in split {split} \
                         (no more starts qualify: geodesic in [{}, {}] m with the ratio bound)",
                        cat.name(),
                        made.iter().filter(|m| m.0 == d).count(),
                        if d == Difficulty::Easy {
                            need_easy
                        } else {
                            need_hard
                        },
                        d.name(),
                        window.min,
                        window.max
                    )));
                };
                let mut best = nearest(pools[j].get(d)).expect("non-empty pool");
                let mut err = (pools[j].get(d)[best].geodesic - target).abs();
                if err > 0.5 {
                    for (jj, pool) in pools.iter().enumerate() {
                        if let Some(b) = nearest(pool.get(d)) {
                            let e = (pool.get(d)[b].geodesic - target).abs();
                            if e < err {
                                (j, best, err) = (jj, b, e);
                            }
                        }
                    }
                }
                let cand = pools[j].take(d, best);
                let si = pools[j].scene;
                let actions = if cfg.shortest_paths {
                    match follow(&datas[si], &pools[j].field, &cand, cfg) {
                        Some(a) => Some(a),
                        // The discrete agent cannot complete it (a sliver of the
                        // grid too narrow for 0.25 m steps): draw another start.
                        None => continue,
                    }
                } else {
                    None
                };
                break (si, cand, actions);
            };
            *n += 1;
            *sum += cand.geodesic;
            made.push((d, si, cand, actions));
        }

        for (d, si, cand, actions) in made {
            let scene = datas[si].scene;
            set.episodes.push(Episode {
                episode_id: format!("{split}_{next_id}"),
                scene_id: scene.name.clone(),
                start_position: to_habitat(cand.start),
                start_rotation: habitat::rotation_from_yaw(cand.yaw),
                object_category: cat.name().to_string(),
                info: EpisodeInfo {
                    geodesic_distance: round_mm(cand.geodesic),
                    euclidean_distance: round_mm(cand.euclid),
                    difficulty: d,
                },
                goals: Vec::new(),
                start_room: scene.room_at(cand.start).map(|r| r.id.to_string()),
                shortest_paths: actions.map(|a| vec![a]),
            });
            next_id += 1;
        }
    }
    for ((si, ci), g) in goals {
        let key = goals_key(&datas[si].scene.name, cfg.categories[ci].name());
        if set.episodes.iter().any(|e| e.goals_key() == key) {
            set.goals_by_category.insert(key, g);
        }
    }
    Ok(set)
}
