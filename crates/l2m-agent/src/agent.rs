//! The modular agent: one step of reference section 5.6 with a classical
//! goal policy and the grid planner.

use std::cell::RefCell;
use std::rc::Rc;
use std::time::Instant;

use l2m_active::{AccumulationMode, Objective, UncertaintyAccumulator};

use l2m_core::classes::NUM_SEMANTIC;
use l2m_core::grid::GLOBAL_SIZE;
use l2m_core::image::LabelImage;
use l2m_core::{
    Action, CameraIntrinsics, EgoGrid, GoalCategory, Observation, Pose2, Rng, SemanticClass,
    StepOutcome, wrap_angle,
};
use l2m_core::{Agent, EgoLayers, FrameSource, MapLayers, StepFrame};
use l2m_map::{
    GlobalMap, MapConfig, MapFrame, SingleView, ego_to_global, observed_or_swept, sweep_disk,
};
use l2m_policy::{
    Frontier, FrontierConfig, GoalPolicy, GoalScheduler, GridPlanner, LocalPolicy, MapView,
    NavStats, Navigator, PlannerConfig, RandomActions, RandomWalk, StopRule, UncertaintyGoal,
    UncertaintyGoalConfig,
};
use l2m_projection::{ProjectionParams, occupancy_crop_windowed};

use crate::error::AgentError;
use crate::oracle::{ArcOracle, SharedGtPath};
use l2m_core::{SemanticInput, SemanticSource};

use l2m_projection::SensorProjection;

/// Which goal policy picks the long-term goal.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum GoalKind {
    /// Uniformly random reachable-looking cells near the agent ([`RandomWalk`]).
    RandomWalk,
    /// The nearest reachable frontier, or the nearest detected target ([`Frontier`]).
    #[default]
    Frontier,
    /// L2M's uncertainty-aware selection on the target class
    /// ([`UncertaintyGoal`]: UpperBound, LowerBound, Mixed, Mean).
    Uncertainty(UncertaintyGoalConfig),
    /// Active-training destinations: the argmax over unexplored cells of the
    /// accumulated, blurred ensemble disagreement ([`ActiveGoal`]).
    Active(ActiveGoalConfig),
}

/// Settings of the active-training destination choice (reference 8.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActiveGoalConfig {
    /// The disagreement objective.
    pub objective: Objective,
    /// How the blurred crops accumulate into the scalar uncertainty `U`.
    pub accumulation: AccumulationMode,
    /// Radius excluded around a goal the planner could not reach, metres.
    pub reject_radius_m: f32,
}

impl Default for ActiveGoalConfig {
    fn default() -> Self {
        Self {
            objective: Objective::Variance,
            accumulation: AccumulationMode::published(),
            reject_radius_m: 0.3,
        }
    }
}

/// The scalar uncertainty `U` of one episode, shared between the agent
/// (which registers each step's blurred crop) and [`ActiveGoal`].
pub type SharedUncertainty = Rc<RefCell<UncertaintyAccumulator>>;

/// The active-training goal policy: [`l2m_active::destination`] over the
/// episode's accumulated scalar uncertainty `U`.
pub struct ActiveGoal {
    u: SharedUncertainty,
    reject_radius_m: f32,
    rejected: Vec<(usize, usize)>,
}

impl GoalPolicy for ActiveGoal {
    fn reset(&mut self, _seed: u64) {
        self.rejected.clear();
    }

    fn select(
        &mut self,
        map: &MapView,
        _target: SemanticClass,
        _step: usize,
    ) -> Option<(usize, usize)> {
        let u = self.u.borrow();
        if u.size() != map.rows || map.rows != map.cols {
            return None;
        }
        let radius = (self.reject_radius_m / map.cell_size).max(1.0);
        l2m_active::destination(u.values(), map.explored, map.rows, &self.rejected, radius)
            .ok()
            .flatten()
    }

    fn reject(&mut self, goal: (usize, usize)) {
        self.rejected.push(goal);
    }
}

/// Which local policy turns the goal into actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LocalKind {
    /// The SemExp / PONI grid planner on the agent's own occupancy map.
    #[default]
    Planner,
    /// Uniformly random FORWARD / LEFT / RIGHT (the paper's random walk).
    RandomActions,
    /// The true shortest path to the goal (the GtPath ablation; needs an oracle).
    GtPath,
}

/// How the per-frame semantic evidence becomes the agent's semantic map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SemanticMode {
    /// Bayes-accumulated over all steps in the global map ("Multi-view Sem.
    /// Sensor Proj.", the reference's registration of section 5.3).
    #[default]
    MultiView,
    /// Only the current frame: each step the semantic layer is reset to
    /// uniform and the frame registered into it ("Sem. Sensor Proj.").
    SingleView,
}

/// Which cells the goal policy treats as explored (known), i.e. what the
/// frontier is the border of.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum ExploredMask {
    /// The map's explored mask, `max_k P_k > 0.5` (reference section 6.2).
    Reference,
    /// The reference mask, plus cells whose occupancy argmax is not void
    /// (depth saw them; a wall-base cell with as many occupied as free
    /// points never passes `0.5`), plus every cell within `swept_radius_m`
    /// of a position the agent has stood at. The camera cannot see the floor
    /// closer than `camera_height / tan(vfov / 2)` (1.25 m for the reference
    /// camera), so without the swept disk the strip the agent walks over and
    /// turns in stays unknown and its border stays a frontier forever (the
    /// agent shuttles between frontier cells it cannot resolve).
    #[default]
    ObservedOrSwept,
}

/// Settings of a [`SensorMapAgent`].
#[derive(Clone, Debug, PartialEq)]
pub struct MapAgentConfig {
    /// Goal policy.
    pub goal: GoalKind,
    /// Local policy.
    pub local: LocalKind,
    /// Semantic accumulation.
    pub semantic_mode: SemanticMode,
    /// The stop decision over the agent's semantic map (`None`: never stop
    /// on its own, e.g. when only OracleStop should end episodes).
    pub stop: Option<StopRule>,
    /// Grid planner settings.
    pub planner: PlannerConfig,
    /// Frontier settings.
    pub frontier: FrontierConfig,
    /// Radius of random-walk goals, metres.
    pub random_walk_radius_m: f32,
    /// Steps between goal selections (20).
    pub replan_interval: usize,
    /// Re-select when the agent is within this of its goal, metres (0.2).
    pub replan_near_m: f32,
    /// The global map.
    pub map: MapConfig,
    /// Depth point filters and obstacle height of the map's occupancy `P`
    /// (the reference's: points below 2.25 m, occupied above 0.25 m). `P`
    /// is what a learned predictor gets as input.
    pub projection: ProjectionParams,
    /// The height band of a second, navigation-only occupancy map that the
    /// planner and the frontier read (`None`: they read `P`). By default
    /// points above the agent's height (1.5 m) are dropped, the SemExp
    /// recipe of obstacles between 0.25 m and the agent's height: with the
    /// reference's 2.25 m band every lintel above a door (2.1 m in our
    /// houses) is an obstacle and closes the door in the map.
    pub navigation: Option<ProjectionParams>,
    /// Grid of the single-frame occupancy projection: the reference's
    /// full-size 384 x 384 grid (only its informative part is registered).
    pub occupancy_grid: EgoGrid,
    /// The explored mask handed to the goal policy.
    pub explored: ExploredMask,
    /// Radius of the disk around each visited position counted as explored
    /// by [`ExploredMask::ObservedOrSwept`], metres (1.25: the floor blind
    /// zone of the reference camera).
    pub swept_radius_m: f32,
}

impl Default for MapAgentConfig {
    fn default() -> Self {
        Self {
            goal: GoalKind::Frontier,
            local: LocalKind::Planner,
            semantic_mode: SemanticMode::MultiView,
            stop: Some(StopRule::default()),
            planner: PlannerConfig::default(),
            frontier: FrontierConfig::default(),
            random_walk_radius_m: 3.0,
            replan_interval: 20,
            replan_near_m: 0.2,
            map: MapConfig::default(),
            projection: ProjectionParams::default(),
            navigation: Some(ProjectionParams {
                max_height: 1.5,
                ..ProjectionParams::default()
            }),
            occupancy_grid: EgoGrid::new(GLOBAL_SIZE, l2m_core::grid::CELL_SIZE),
            explored: ExploredMask::ObservedOrSwept,
            swept_radius_m: 1.25,
        }
    }
}

impl MapAgentConfig {
    /// Frontier exploration with the grid planner and the reference stop rule.
    pub fn frontier() -> Self {
        Self::default()
    }

    /// The random-walk baseline: random actions (random-walk goals are still
    /// drawn so the cadence is the same), with the same stop rule over the
    /// same semantic map.
    pub fn random_walk() -> Self {
        Self {
            goal: GoalKind::RandomWalk,
            local: LocalKind::RandomActions,
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<(), AgentError> {
        if self.replan_interval == 0 {
            return Err(AgentError::Config {
                field: "replan_interval",
                message: "must be at least 1 step".into(),
            });
        }
        if !(self.random_walk_radius_m.is_finite() && self.random_walk_radius_m > 0.0) {
            return Err(AgentError::Config {
                field: "random_walk_radius_m",
                message: format!(
                    "must be a positive radius, got {}",
                    self.random_walk_radius_m
                ),
            });
        }
        if !(self.swept_radius_m.is_finite() && self.swept_radius_m >= 0.0) {
            return Err(AgentError::Config {
                field: "swept_radius_m",
                message: format!("must be a radius >= 0, got {}", self.swept_radius_m),
            });
        }
        if self.occupancy_grid.cell != self.map.cell {
            return Err(AgentError::Config {
                field: "occupancy_grid.cell",
                message: format!(
                    "must equal the map cell {} m, got {} m",
                    self.map.cell, self.occupancy_grid.cell
                ),
            });
        }
        if self.map.semantic_classes != NUM_SEMANTIC {
            return Err(AgentError::Config {
                field: "map.semantic_classes",
                message: format!("must be {NUM_SEMANTIC}, got {}", self.map.semantic_classes),
            });
        }
        self.projection
            .validate()
            .map_err(|source| AgentError::Config {
                field: "projection",
                message: source.to_string(),
            })?;
        if let Some(nav) = &self.navigation {
            nav.validate().map_err(|source| AgentError::Config {
                field: "navigation",
                message: source.to_string(),
            })?;
        }
        GlobalMap::new(self.map, Pose2::default()).map_err(|source| AgentError::Config {
            field: "map",
            message: source.to_string(),
        })?;
        Ok(())
    }
}

/// Wall-clock seconds spent in each part of the agent's step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTimings {
    /// Depth and semantic projection (the semantic source).
    pub project_s: f64,
    /// Registration into the global map.
    pub register_s: f64,
    /// Goal selection, stop test and local policy.
    pub plan_s: f64,
}

/// Counters of the current episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AgentStats {
    /// Observations processed.
    pub steps: usize,
    /// Steps on which a pipeline stage failed (the stage was skipped).
    pub errors: usize,
    /// The first error of the episode, as text.
    pub first_error: Option<String>,
    /// True if the stop rule ended the episode.
    pub stopped_by_rule: bool,
    /// The navigator's counters.
    pub nav: NavStats,
    /// Time per stage, summed over the episode.
    pub timings: StepTimings,
}

struct EpisodeState {
    map: GlobalMap,
    /// The navigation occupancy (occupancy layer only), if configured.
    nav_map: Option<GlobalMap>,
    /// The explored mask handed to the goal policy.
    known: Vec<bool>,
    /// Cells within the swept radius of a visited position.
    swept: Vec<bool>,
    navigator: Navigator<'static>,
    single: Option<SingleView>,
    target: SemanticClass,
    start: Pose2,
    step: usize,
    has_variance: bool,
    rng: Rng,
    /// Agent cell and heading (map frame) of the last step.
    last: Option<((usize, usize), f32)>,
    /// The scalar uncertainty `U` (active goals only).
    active_u: Option<SharedUncertainty>,
    /// What the semantic source produced at the last step.
    outputs: Option<FrameOutputs>,
    /// True once the stop rule fired.
    stopped: bool,
    /// The pose of the last observation.
    last_pose: Pose2,
}

/// The semantic source's outputs of the last step, kept for inspection and
/// visualisation (the [`StepFrame`] of [`FrameSource::step_frame`]).
#[derive(Clone, Debug, PartialEq)]
pub struct FrameOutputs {
    /// The crop geometry.
    pub grid: EgoGrid,
    /// The accumulated occupancy crop `p_t` the source got (`3 x G x G`),
    /// if it asked for it.
    pub occupancy_input: Option<Vec<f32>>,
    /// Predicted occupancy probabilities (`3 x G x G`), learned sources only.
    pub predicted_occupancy: Option<Vec<f32>>,
    /// The semantic distribution (`27 x G x G`): the ensemble mean or the
    /// projected sensor histogram.
    pub semantic_mean: Vec<f32>,
    /// Per-class ensemble variance (`27 x G x G`), if any.
    pub semantic_variance: Option<Vec<f32>>,
    /// The image segmentation the frame came from (learned segmenter), if any.
    pub segmentation: Option<LabelImage>,
    /// The blurred active-training uncertainty crop `u_t` (`G x G`), active goals only.
    pub active_uncertainty: Option<Vec<f32>>,
}

impl EpisodeState {
    fn view(&self, agent_cell: (usize, usize), yaw_in_map: f32) -> MapView<'_> {
        episode_view(
            &self.map,
            self.nav_map.as_ref(),
            self.single.as_ref(),
            &self.known,
            self.has_variance,
            agent_cell,
            yaw_in_map,
        )
    }
}

/// The view the goal policy, stop rule and planner read: occupancy from the
/// planner's map (`nav_map`, else `map`), the semantic layer the agent
/// decides on (the single view, else `M`), and `V` with its coverage counts
/// when the agent holds ensemble variance. A free function so that
/// [`SensorMapAgent::act`] can build it while it borrows the navigator.
fn episode_view<'a>(
    map: &'a GlobalMap,
    nav_map: Option<&'a GlobalMap>,
    single: Option<&'a SingleView>,
    known: &'a [bool],
    has_variance: bool,
    agent_cell: (usize, usize),
    yaw_in_map: f32,
) -> MapView<'a> {
    MapView {
        rows: map.size(),
        cols: map.size(),
        cell_size: map.config().cell,
        occupancy: nav_map.unwrap_or(map).occupancy(),
        semantic: Some(single.map_or_else(|| map.semantic(), |sv| sv.layer.as_slice())),
        uncertainty: has_variance.then(|| map.uncertainty()),
        explored: known,
        coverage: has_variance.then(|| map.uncertainty_counts()),
        agent_cell,
        agent_yaw_in_map: yaw_in_map,
    }
}

/// The modular ObjectNav agent of reference section 5.6 with a classical
/// goal policy: depth → single-frame occupancy → Bayes registration into the
/// global map; the semantic source's frame (by default the projected
/// semantic sensor) → the semantic map (multi-view Bayes or single view);
/// the map view → [`Navigator`] (goal selection every 20 steps, the stop
/// rule, one local-policy action).
///
/// Every episode gets a fresh map and navigator seeded from the episode
/// seed, so results depend only on the seed and the observations. A stage
/// that fails (for example an observation without semantic labels) is
/// skipped for that step and counted in [`AgentStats::errors`].
pub struct SensorMapAgent<'s> {
    cfg: MapAgentConfig,
    camera: CameraIntrinsics,
    source: Box<dyn SemanticSource + 's>,
    oracle: Option<ArcOracle>,
    state: Option<EpisodeState>,
    stats: AgentStats,
}

impl SensorMapAgent<'static> {
    /// The semantic-sensor agent ([`SensorProjection`]) for observations
    /// from `camera`. `oracle` is the episode's oracle, required by
    /// [`LocalKind::GtPath`] and unused otherwise.
    pub fn new(
        cfg: MapAgentConfig,
        camera: CameraIntrinsics,
        oracle: Option<ArcOracle>,
    ) -> Result<Self, AgentError> {
        Self::with_source(cfg, camera, oracle, Box::new(SensorProjection::default()))
    }
}

impl<'s> SensorMapAgent<'s> {
    /// An agent whose semantic evidence comes from `source` (a learned map
    /// predictor instead of the sensor projection).
    pub fn with_source(
        cfg: MapAgentConfig,
        camera: CameraIntrinsics,
        oracle: Option<ArcOracle>,
        source: Box<dyn SemanticSource + 's>,
    ) -> Result<Self, AgentError> {
        cfg.validate()?;
        if cfg.local == LocalKind::GtPath && oracle.is_none() {
            return Err(AgentError::Config {
                field: "local",
                message: "GtPath follows the true shortest path and needs the episode's oracle"
                    .into(),
            });
        }
        Ok(Self {
            cfg,
            camera,
            source,
            oracle,
            state: None,
            stats: AgentStats::default(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &MapAgentConfig {
        &self.cfg
    }

    /// The semantic source's name.
    pub fn source_name(&self) -> &str {
        self.source.name()
    }

    /// This episode's counters.
    pub fn stats(&self) -> AgentStats {
        let mut s = self.stats.clone();
        if let Some(st) = &self.state {
            s.nav = st.navigator.stats();
        }
        s
    }

    /// The navigation occupancy map of the current episode, if configured
    /// ([`MapAgentConfig::navigation`]; its semantic layers are unused).
    pub fn navigation_map(&self) -> Option<&GlobalMap> {
        self.state.as_ref().and_then(|s| s.nav_map.as_ref())
    }

    /// The global map of the current episode (after `reset`).
    pub fn map(&self) -> Option<&GlobalMap> {
        self.state.as_ref().map(|s| &s.map)
    }

    /// The semantic layer the agent decides on (`27 x N x N`): the global
    /// map's `M` (multi-view) or the latest frame's layer (single view).
    pub fn semantic_layer(&self) -> Option<&[f32]> {
        self.state.as_ref().map(|s| match &s.single {
            Some(sv) => sv.layer.as_slice(),
            None => s.map.semantic(),
        })
    }

    /// The map view the navigator saw at the last step (for inspection and
    /// visualisation); `None` before the first step.
    pub fn view(&self) -> Option<MapView<'_>> {
        let st = self.state.as_ref()?;
        let (cell, yaw) = st.last?;
        Some(st.view(cell, yaw))
    }

    /// The navigator's current goal cell.
    pub fn goal(&self) -> Option<(usize, usize)> {
        self.state.as_ref().and_then(|s| s.navigator.goal())
    }

    fn record(&mut self, e: AgentError) {
        self.stats.errors += 1;
        if self.stats.first_error.is_none() {
            self.stats.first_error = Some(e.to_string());
        }
    }

    fn build_navigator(
        &self,
        frame: MapFrame,
        seed: u64,
        active_u: Option<&SharedUncertainty>,
    ) -> Navigator<'static> {
        let goal: Box<dyn GoalPolicy> = match (self.cfg.goal, active_u) {
            (GoalKind::RandomWalk, _) => Box::new(RandomWalk::new(
                self.cfg.random_walk_radius_m,
                Rng::derive(seed, 3).next_u64(),
            )),
            (GoalKind::Frontier, _) => Box::new(Frontier::new(self.cfg.frontier.clone())),
            (GoalKind::Uncertainty(cfg), _) => Box::new(UncertaintyGoal::new(cfg)),
            (GoalKind::Active(cfg), Some(u)) => Box::new(ActiveGoal {
                u: u.clone(),
                reject_radius_m: cfg.reject_radius_m,
                rejected: Vec::new(),
            }),
            (GoalKind::Active(_), None) => {
                unreachable!("reset creates U for active goals before building the navigator")
            }
        };
        let local: Box<dyn LocalPolicy> = match self.cfg.local {
            LocalKind::Planner => {
                let mut p = GridPlanner::new(self.cfg.planner.clone());
                p.reseed(Rng::derive(seed, 4).next_u64());
                Box::new(p)
            }
            LocalKind::RandomActions => {
                Box::new(RandomActions::new(Rng::derive(seed, 5).next_u64()))
            }
            LocalKind::GtPath => {
                let oracle = self
                    .oracle
                    .clone()
                    .expect("GtPath agents are built with an oracle (checked in with_source)");
                Box::new(SharedGtPath::new(oracle, frame))
            }
        };
        let mut nav = Navigator::new(goal, local, self.cfg.stop);
        nav.scheduler = GoalScheduler::new(self.cfg.replan_interval, self.cfg.replan_near_m);
        nav
    }

    /// Integrates `obs` into the maps without choosing an action: the
    /// mapping of a recorded run, whose poses come from the recording.
    /// The maps, [`FrameSource::step_frame`] and the counters are what
    /// [`Agent::act`] leaves; the navigator is not consulted.
    ///
    /// # Panics
    /// Before [`Agent::reset`].
    pub fn observe(&mut self, obs: &Observation) {
        assert!(
            self.state.is_some(),
            "SensorMapAgent::observe called before reset"
        );
        self.integrate(obs);
        self.advance(obs);
    }

    /// Counts the step and places the agent in the map after [`integrate`]:
    /// `(step, agent cell, yaw in the map)`, or `None` (an error recorded)
    /// if the pose is outside the map.
    fn advance(&mut self, obs: &Observation) -> Option<(usize, (usize, usize), f32)> {
        let st = self.state.as_mut()?;
        let step = st.step;
        st.step += 1;
        self.stats.steps += 1;
        let pose = obs.pose;
        let Some(agent_cell) = st.map.agent_cell(&pose) else {
            let size = st.map.size();
            self.record(AgentError::OutsideMap {
                x: pose.x,
                y: pose.y,
                size,
                step,
            });
            return None;
        };
        update_known(st, &self.cfg, agent_cell);
        let yaw_in_map = wrap_angle(pose.yaw - st.start.yaw);
        st.last = Some((agent_cell, yaw_in_map));
        st.last_pose = pose;
        Some((step, agent_cell, yaw_in_map))
    }

    /// Integrates one observation into the maps (steps 1 to 5 of section 5.6).
    fn integrate(&mut self, obs: &Observation) {
        let Some(st) = self.state.as_mut() else {
            return;
        };
        let step = st.step;
        let pose = obs.pose;
        let mut errors = Vec::new();

        let t0 = Instant::now();
        let occ = occupancy_crop_windowed(
            &obs.depth,
            &self.camera,
            &self.cfg.projection,
            &self.cfg.occupancy_grid,
        );
        let t1 = Instant::now();
        self.stats.timings.project_s += (t1 - t0).as_secs_f64();
        match occ {
            Ok(crop) => {
                if let Err(source) = st.map.register_occupancy_windowed(&pose, &crop) {
                    errors.push(AgentError::Map {
                        what: "occupancy",
                        step,
                        source,
                    });
                }
            }
            Err(source) => errors.push(AgentError::Projection {
                what: "depth",
                step,
                source,
            }),
        }
        if let (Some(params), Some(nav_map)) = (&self.cfg.navigation, st.nav_map.as_mut()) {
            match occupancy_crop_windowed(
                &obs.depth,
                &self.camera,
                params,
                &self.cfg.occupancy_grid,
            ) {
                Ok(crop) => {
                    if let Err(source) = nav_map.register_occupancy_windowed(&pose, &crop) {
                        errors.push(AgentError::Map {
                            what: "navigation occupancy",
                            step,
                            source,
                        });
                    }
                }
                Err(source) => errors.push(AgentError::Projection {
                    what: "depth (navigation band)",
                    step,
                    source,
                }),
            }
        }
        let occupancy_input = self
            .source
            .wants_occupancy_input()
            .then(|| st.map.occupancy_input(&pose));
        let t2 = Instant::now();
        self.stats.timings.register_s += (t2 - t1).as_secs_f64();

        let input = SemanticInput {
            obs,
            camera: &self.camera,
            occupancy_input: occupancy_input.as_deref(),
            step,
        };
        let frame = self
            .source
            .frame(&input)
            .and_then(|f| f.validate(self.source.name(), step).map(|()| f))
            .map_err(AgentError::from);
        let t3 = Instant::now();
        self.stats.timings.project_s += (t3 - t2).as_secs_f64();
        st.outputs = None;
        match frame {
            Ok(frame) => {
                let mut active_crop = None;
                if let (GoalKind::Active(cfg), Some(u)) = (self.cfg.goal, &st.active_u) {
                    match register_active(cfg, u, st.map.frame(), &pose, &frame) {
                        Ok(crop) => active_crop = Some(crop),
                        Err(e) => errors.push(e),
                    }
                }
                if let Some(var) = &frame.variance {
                    st.has_variance = true;
                    if let Err(source) = st.map.register_uncertainty(&pose, var, &frame.grid) {
                        errors.push(AgentError::Map {
                            what: "uncertainty",
                            step,
                            source,
                        });
                    }
                }
                let res = match &mut st.single {
                    Some(sv) => sv.replace(st.map.frame(), &pose, &frame.mean, &frame.grid),
                    None => st
                        .map
                        .register_semantic(&pose, &frame.mean, &frame.grid)
                        .map(|_| ()),
                };
                if let Err(source) = res {
                    errors.push(AgentError::Map {
                        what: "semantic",
                        step,
                        source,
                    });
                }
                st.outputs = Some(FrameOutputs {
                    grid: frame.grid,
                    occupancy_input,
                    predicted_occupancy: frame.occupancy,
                    semantic_mean: frame.mean,
                    semantic_variance: frame.variance,
                    segmentation: frame.segmentation,
                    active_uncertainty: active_crop,
                });
            }
            Err(e) => errors.push(e),
        }
        self.stats.timings.register_s += t3.elapsed().as_secs_f64();
        for e in errors {
            self.record(e);
        }
    }
}

/// Refreshes the explored mask the goal policy sees (see [`ExploredMask`]).
fn update_known(st: &mut EpisodeState, cfg: &MapAgentConfig, agent: (usize, usize)) {
    let EpisodeState {
        map,
        nav_map,
        known,
        swept,
        ..
    } = st;
    let nav = nav_map.as_ref().unwrap_or(map);
    let explored = nav.explored();
    match cfg.explored {
        ExploredMask::Reference => known.copy_from_slice(explored),
        ExploredMask::ObservedOrSwept => {
            let r = (cfg.swept_radius_m / nav.config().cell).round() as i64;
            sweep_disk(swept, nav.size(), agent, r);
            observed_or_swept(known, explored, swept, nav.occupancy());
        }
    }
}

impl FrameSource for SensorMapAgent<'_> {
    /// Everything about the last step a visualiser or recorder shows;
    /// `None` before the first step. Costs a copy of the planned path (and
    /// of `U` for active goals), so call it only when something listens.
    fn step_frame(&self) -> Option<StepFrame<'_>> {
        let st = self.state.as_ref()?;
        let (cell, _) = st.last?;
        let semantic = match &st.single {
            Some(sv) => sv.layer.as_slice(),
            None => st.map.semantic(),
        };
        let ego = st.outputs.as_ref().map(|o| EgoLayers {
            grid: o.grid,
            occupancy_input: o.occupancy_input.as_deref(),
            predicted_occupancy: o.predicted_occupancy.as_deref(),
            semantic_mean: &o.semantic_mean,
            semantic_variance: o.semantic_variance.as_deref(),
            segmentation: o.segmentation.as_ref(),
            active_uncertainty: o.active_uncertainty.as_deref(),
        });
        let with_variance = st
            .outputs
            .as_ref()
            .is_some_and(|o| o.semantic_variance.is_some());
        Some(StepFrame {
            step: st.step.saturating_sub(1),
            pose: st.last_pose,
            start: st.start,
            target: st.target,
            obs: None,
            action: None,
            map: MapLayers {
                size: st.map.size(),
                occupancy: st.map.occupancy(),
                semantic,
                uncertainty: with_variance.then(|| st.map.uncertainty()),
                explored: &st.known,
                active_uncertainty: st.active_u.as_ref().map(|u| u.borrow().values().to_vec()),
            },
            ego,
            agent_cell: Some(cell),
            goal: st.navigator.goal(),
            path: st.navigator.local.planned_path(cell),
            stopped: st.stopped,
        })
    }
}

impl Agent for SensorMapAgent<'_> {
    fn reset(&mut self, obs: &Observation, target: GoalCategory, seed: u64) {
        self.stats = AgentStats::default();
        let start = obs.pose;
        let map = GlobalMap::new(self.cfg.map, start)
            .expect("the map configuration was validated when the agent was built");
        let frame = *map.frame();
        self.source.reset(Rng::derive(seed, 6).next_u64());
        let active_u = match self.cfg.goal {
            GoalKind::Active(cfg) => Some(Rc::new(RefCell::new(
                UncertaintyAccumulator::new(self.cfg.map.size, cfg.accumulation)
                    .expect("the map size was validated when the agent was built"),
            ))),
            _ => None,
        };
        let mut navigator = self.build_navigator(frame, seed, active_u.as_ref());
        navigator.reset(&start, seed);
        let single = (self.cfg.semantic_mode == SemanticMode::SingleView)
            .then(|| SingleView::new(self.cfg.map.size));
        let plane = map.plane();
        let nav_map = self.cfg.navigation.map(|_| {
            let cfg = MapConfig {
                semantic_classes: 1,
                ..self.cfg.map
            };
            GlobalMap::new(cfg, start)
                .expect("a valid map configuration stays valid with one semantic class")
        });
        self.state = Some(EpisodeState {
            map,
            nav_map,
            known: vec![false; plane],
            swept: vec![false; plane],
            navigator,
            single,
            target: target.semantic(),
            start,
            step: 0,
            has_variance: false,
            rng: Rng::derive(seed, 7),
            last: None,
            active_u,
            outputs: None,
            stopped: false,
            last_pose: start,
        });
    }

    fn act(&mut self, obs: &Observation) -> Action {
        assert!(
            self.state.is_some(),
            "SensorMapAgent::act called before reset"
        );
        self.integrate(obs);
        let t0 = Instant::now();
        let Some((step, agent_cell, yaw_in_map)) = self.advance(obs) else {
            let st = self.state.as_mut().expect("checked above");
            return [Action::MoveForward, Action::TurnLeft, Action::TurnRight][st.rng.below(3)];
        };
        let st = self.state.as_mut().expect("checked above");
        let (target, navigator) = (st.target, &mut st.navigator);
        let view = episode_view(
            &st.map,
            st.nav_map.as_ref(),
            st.single.as_ref(),
            &st.known,
            st.has_variance,
            agent_cell,
            yaw_in_map,
        );
        let action = navigator.step(&view, target, step);
        if action == Action::Stop {
            self.stats.stopped_by_rule = true;
            st.stopped = true;
        }
        self.stats.timings.plan_s += t0.elapsed().as_secs_f64();
        action
    }

    fn notify(&mut self, outcome: &StepOutcome) {
        if let Some(st) = self.state.as_mut() {
            st.navigator.notify(outcome);
        }
    }
}

/// Scores the frame's members with the active objective, blurs the crop
/// (reference 8.4), warps it into the global frame and registers it into
/// `U`. Returns the blurred crop.
fn register_active(
    cfg: ActiveGoalConfig,
    u: &SharedUncertainty,
    frame_geo: &MapFrame,
    pose: &Pose2,
    frame: &l2m_core::SemanticFrame,
) -> Result<Vec<f32>, AgentError> {
    let active_err = |message: String| AgentError::Config {
        field: "goal (active)",
        message,
    };
    if frame.members.is_empty() {
        return Err(active_err(
            "active destinations need a semantic source with ensemble members (a learned predictor)"
                .into(),
        ));
    }
    let members: Vec<&[f32]> = frame.members.iter().map(Vec::as_slice).collect();
    let g = frame.grid.size;
    let crop = l2m_active::blurred_score(&cfg.objective, &members, NUM_SEMANTIC, g)
        .map_err(|e| active_err(e.to_string()))?;
    let patch = ego_to_global(frame_geo, pose, &crop, 1, &frame.grid).map_err(|source| {
        AgentError::Map {
            what: "active uncertainty",
            step: 0,
            source,
        }
    })?;
    let w = patch.window;
    u.borrow_mut()
        .register_patch(
            w.row0,
            w.col0,
            w.rows,
            w.cols,
            &patch.data,
            Some(&patch.covered),
        )
        .map_err(|e| active_err(e.to_string()))?;
    Ok(crop)
}
