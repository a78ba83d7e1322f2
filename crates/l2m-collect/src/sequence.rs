//! Collecting one sequence: the trajectory, the window, the simulation from
//! the trajectory's first frame with the accumulated occupancy map, and the
//! stored frames.

use std::sync::OnceLock;

use l2m_core::classes::NUM_SEMANTIC;
use l2m_core::{Action, Observation, Pose2, Rng, wrap_angle};
use l2m_map::{GlobalMap, Layer};
use l2m_projection::{gt_crop, occupancy_crop, resize_nearest};
use l2m_record::{Array, FrameSample};
use l2m_world::env::SimEnv;
use l2m_world::episodes::EpisodeSet;
use l2m_world::nav::{DriveEnd, FollowerParams, NAV_CELL, NavGrid, SUCCESS_DISTANCE};
use l2m_world::topdown::{TopDownMaps, topdown_maps};
use l2m_world::{AgentConfig, Scene};

use crate::config::{CollectConfig, ImageMode};
use crate::error::{CollectError, Result};
use crate::plan::{SequenceSource, SequenceSpec, decode_actions, episode_path};
use crate::replay::Replay;

/// A scene with what collection derives from it once: the ground-truth
/// top-down maps, and (for random pairs, built on first use) the navigable
/// grid and the cells of its largest component.
pub struct SceneData {
    /// The scene.
    pub scene: Scene,
    /// Ground-truth occupancy and semantic maps (north-up).
    pub topdown: TopDownMaps,
    nav: OnceLock<(NavGrid, Vec<(usize, usize)>)>,
    agent: AgentConfig,
}

impl SceneData {
    /// Prepares `scene` for collection with `cfg`'s ground-truth settings.
    pub fn new(scene: Scene, cfg: &CollectConfig) -> Self {
        let topdown = topdown_maps(&scene, &cfg.topdown);
        Self {
            scene,
            topdown,
            nav: OnceLock::new(),
            agent: cfg.agent,
        }
    }

    /// The navigable grid (at [`NAV_CELL`]) and the cells of its largest
    /// component, built on first use.
    pub fn nav(&self) -> &(NavGrid, Vec<(usize, usize)>) {
        self.nav.get_or_init(|| {
            let nav = NavGrid::build(&self.scene, &self.agent, NAV_CELL);
            let big = nav.largest_component();
            let cells = nav
                .navigable_cells()
                .filter(|&c| big.is_some() && nav.component(c) == big)
                .collect();
            (nav, cells)
        })
    }
}

/// A start pose and the actions taken from it (ending with STOP).
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// Start pose, world frame.
    pub start: Pose2,
    /// The actions, STOP last.
    pub actions: Vec<Action>,
}

/// The first frame index of the window: `s` uniform in
/// `[0, len - (T + 1)]` (the reference's `[0, len - 11]`), so the window's
/// frames are `s .. s + T` and its last frame comes before the final STOP.
pub fn window_start(rng: &mut Rng, actions: usize, steps: usize) -> usize {
    assert!(
        actions > steps,
        "a window of {steps} frames needs at least {} actions, the path has {actions}",
        steps + 1
    );
    rng.below(actions - steps)
}

/// A random-pair trajectory: start and goal drawn uniformly among the cells
/// of the largest navigable component (start heading a whole number of
/// turns), the greedy geodesic follower driven from start to goal with the
/// agent's collision model. Pairs closer than `min_geodesic`, followers
/// that collide, fail to arrive, or whose path length breaks the skip rules
/// are rejected; `None` after `attempts` rejections.
pub fn random_pair(scene: &SceneData, cfg: &CollectConfig, rng: &mut Rng) -> Option<Trajectory> {
    let (nav, cells) = scene.nav();
    let world = nav.collision_world()?;
    if cells.is_empty() {
        return None;
    }
    let params = FollowerParams::from_agent(&cfg.agent, SUCCESS_DISTANCE);
    let turns = ((std::f32::consts::TAU / cfg.agent.turn_angle).round() as usize).max(1);
    for _ in 0..cfg.random_pairs.attempts {
        let start_p = nav.cell_center(cells[rng.below(cells.len())]);
        let goal = nav.cell_center(cells[rng.below(cells.len())]);
        let yaw = wrap_angle(rng.below(turns) as f32 * cfg.agent.turn_angle);
        if !world.fits(start_p) {
            continue;
        }
        let field = nav.distance_field(&[goal]);
        match field.distance_to(nav, start_p) {
            Some(d) if d >= cfg.random_pairs.min_geodesic => {}
            _ => continue,
        }
        let start = Pose2::new(start_p.x, start_p.y, yaw);
        let drive = nav.drive(world, &field, start, &params, cfg.max_actions);
        let ok = drive.end == DriveEnd::Stop
            && field
                .distance_to(nav, drive.pose.position())
                .is_some_and(|d| d <= SUCCESS_DISTANCE);
        let actions = drive.actions;
        if ok && actions.len() >= cfg.min_actions {
            return Some(Trajectory {
                start: Pose2::new(start_p.x, start_p.y, yaw),
                actions,
            });
        }
    }
    None
}

/// The trajectory of `spec`: the episode's stored path, or a random pair
/// drawn with `rng`. `None` if no random pair qualified.
pub fn trajectory(
    spec: &SequenceSpec,
    scene: &SceneData,
    episodes: Option<&EpisodeSet>,
    cfg: &CollectConfig,
    rng: &mut Rng,
) -> Result<Option<Trajectory>> {
    match spec.source {
        SequenceSource::Episode { episode, .. } => {
            let e = episodes
                .and_then(|s| s.episodes.get(episode))
                .ok_or_else(|| CollectError::Config {
                    field: "episodes",
                    found: format!("no episode at index {episode}"),
                    expected: "the episode set the plan was made from".into(),
                })?;
            let ids = episode_path(e).ok_or_else(|| CollectError::Episode {
                episode: e.episode_id.clone(),
                scene: e.scene_id.clone(),
                detail: "no shortest_paths to replay".into(),
            })?;
            Ok(Some(Trajectory {
                start: e.start_pose(),
                actions: decode_actions(e, ids)?,
            }))
        }
        SequenceSource::RandomPair { .. } => Ok(random_pair(scene, cfg, rng)),
    }
}

/// One collected sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct CollectedSequence {
    /// The `T` stored frames.
    pub frames: Vec<FrameSample>,
    /// The window start `s`: the stored frames are trajectory frames
    /// `s .. s + T`.
    pub window_start: usize,
    /// Actions of the trajectory (STOP included).
    pub trajectory_actions: usize,
    /// Forward moves blocked during the replay (0 for a path made with the
    /// same agent and collision model; more means the episodes do not fit
    /// the agent configuration).
    pub collisions: usize,
}

pub use l2m_projection::downsample_area;

/// Collects the sequence `spec` in a fresh simulator over `scene`.
/// `render_threads` is passed to [`SimEnv::set_render_threads`]. Returns
/// `None` when the spec is a random pair and no pair qualified.
pub fn collect_sequence(
    spec: &SequenceSpec,
    scene: &SceneData,
    episodes: Option<&EpisodeSet>,
    cfg: &CollectConfig,
    seed: u64,
    render_threads: usize,
) -> Result<Option<CollectedSequence>> {
    let mut env =
        SimEnv::new(scene.scene.clone(), cfg.render_camera(), cfg.agent).with_noise(cfg.noise);
    env.set_render_threads(render_threads);
    collect_sequence_in(&mut env, spec, scene, episodes, cfg, seed)
}

/// [`collect_sequence`] in an existing simulator of the same scene (it is
/// reset to the trajectory's start; its camera must be
/// [`CollectConfig::render_camera`]).
///
/// The sequence's randomness (the random pair, the window start) comes
/// only from `Rng::derive(seed, sequence_id)`. The map is a fresh
/// [`GlobalMap`] in the frame of the trajectory's first pose; frames
/// `0 ..= s + T - 1` are simulated and each frame's 256 depth is projected
/// into a crop and Bayes-registered, so the stored accumulated crops carry
/// the history from before the window (quirk Q11); only frames
/// `s .. s + T` are returned.
pub fn collect_sequence_in(
    env: &mut SimEnv,
    spec: &SequenceSpec,
    scene: &SceneData,
    episodes: Option<&EpisodeSet>,
    cfg: &CollectConfig,
    seed: u64,
) -> Result<Option<CollectedSequence>> {
    let id = spec.sequence_id;
    let name = scene.scene.name.clone();
    let mut rng = Rng::derive(seed, id);
    let Some(traj) = trajectory(spec, scene, episodes, cfg, &mut rng)? else {
        return Ok(None);
    };
    let t = cfg.steps_per_sequence;
    if traj.actions.len() <= t {
        return Err(CollectError::Observation {
            sequence_id: id,
            scene: name,
            detail: format!(
                "the trajectory has {} actions, a window of {t} frames needs at least {}",
                traj.actions.len(),
                t + 1
            ),
        });
    }
    let s = window_start(&mut rng, traj.actions.len(), t);
    let last = s + t - 1;
    let camera = cfg.render_camera();
    let grid = cfg.crop_grid();
    let env_err = |source| CollectError::Env {
        sequence_id: id,
        scene: scene.scene.name.clone(),
        source,
    };
    let mut map = GlobalMap::new(cfg.map, traj.start).map_err(|source| CollectError::Map {
        sequence_id: id,
        source,
    })?;
    let (mut replay, mut obs) = Replay::start(env, &traj, s == 0).map_err(env_err)?;
    let mut frames = Vec::with_capacity(t);
    for i in 0..=last {
        if i > 0 {
            obs = replay.advance(i >= s).map_err(env_err)?.ok_or_else(|| {
                CollectError::Observation {
                    sequence_id: id,
                    scene: name.clone(),
                    detail: format!("the trajectory ends before frame {i}"),
                }
            })?;
        }
        let single =
            occupancy_crop(&obs.depth, &camera, &cfg.projection, &grid).map_err(|source| {
                CollectError::Projection {
                    sequence_id: id,
                    scene: name.clone(),
                    source,
                }
            })?;
        map.register_occupancy(&obs.pose, &single.data, &grid)
            .map_err(|source| CollectError::Map {
                sequence_id: id,
                source,
            })?;
        if i >= s {
            let accum = map.ego_crop(Layer::Occupancy, &obs.pose, &grid);
            frames.push(frame_sample(
                replay.env(),
                &obs,
                scene,
                cfg,
                id,
                (i - s) as u32,
                single.data,
                accum,
            )?);
        }
    }
    let collisions = replay.collisions();
    Ok(Some(CollectedSequence {
        frames,
        window_start: s,
        trajectory_actions: traj.actions.len(),
        collisions,
    }))
}

/// Builds the stored frame from a `render_size` observation: the images at
/// the segmenter size (by `cfg.image_mode`), the given single-view and
/// accumulated occupancy crops, and the ground-truth crops cut at the
/// observation's pose. Active collection stores its frames with this too,
/// so both datasets have one format.
pub fn frame_sample(
    env: &SimEnv,
    obs: &Observation,
    scene: &SceneData,
    cfg: &CollectConfig,
    id: u64,
    step: u32,
    single: Vec<f32>,
    accum: Vec<f32>,
) -> Result<FrameSample> {
    let name = &scene.scene.name;
    let n = cfg.image_size;
    let g = cfg.crop_size;
    let obs_err = |detail: String| CollectError::Observation {
        sequence_id: id,
        scene: name.clone(),
        detail,
    };
    let semantic = obs
        .semantic
        .as_ref()
        .ok_or_else(|| obs_err("the semantic sensor returned no labels".into()))?;
    if obs.depth.width != cfg.render_size || obs.depth.height != cfg.render_size {
        return Err(obs_err(format!(
            "depth is {}x{}, expected {r}x{r}",
            obs.depth.width,
            obs.depth.height,
            r = cfg.render_size
        )));
    }
    if let Some(&bad) = semantic.data.iter().find(|&&l| l as usize >= NUM_SEMANTIC) {
        return Err(obs_err(format!("label {bad} is not a 27-class index")));
    }
    let (rgb, labels) = match cfg.image_mode {
        ImageMode::Downsample => (
            downsample_area(&obs.rgb, n, n),
            resize_nearest(semantic, n, n),
        ),
        ImageMode::Render => {
            let small = env.renderer().render(
                &obs.pose,
                &cfg.image_camera(),
                &l2m_world::RenderOptions {
                    semantic: true,
                    threads: 1,
                    clamp_far: false,
                },
            );
            let labels = small
                .semantic
                .ok_or_else(|| obs_err("the small render returned no labels".into()))?;
            (small.rgb, labels)
        }
    };
    let depth = resize_nearest(&obs.depth, n, n);
    let grid = cfg.crop_grid();
    let crop_u8 = |world: &l2m_core::Grid<u8>| {
        gt_crop(world, &scene.topdown.spec, &obs.pose, &grid, 0u8, cfg.gt).map_err(|source| {
            CollectError::Projection {
                sequence_id: id,
                scene: name.clone(),
                source,
            }
        })
    };
    let gt_occ = crop_u8(&scene.topdown.occupancy)?;
    let gt_sem = crop_u8(&scene.topdown.semantic)?;
    let arr_f = |data: Vec<f32>, c: usize| {
        Array::new(vec![c, g, g], data).ok_or_else(|| obs_err(format!("crop is not {c}x{g}x{g}")))
    };
    let arr_u = |data: Vec<u8>| {
        Array::new(vec![1, g, g], data).ok_or_else(|| obs_err(format!("GT crop is not 1x{g}x{g}")))
    };
    Ok(FrameSample {
        sequence_id: id,
        step,
        scene_id: name.clone(),
        pose: obs.pose,
        rgb,
        depth,
        labels,
        occ_single: arr_f(single, 3)?,
        occ_accum: arr_f(accum, 3)?,
        gt_occ: arr_u(gt_occ.data)?,
        gt_sem: arr_u(gt_sem.data)?,
        segm_proj: None,
    })
}
