//! Goal policies that need no model, the random-action baseline, and the
//! replanning cadence.

use l2m_core::{Action, OccupancyClass, Pose2, Rng, SemanticClass, StepOutcome};

use crate::planner::{PlanError, agent_field, disk_offsets, metres_to_cells, obstacle_mask};
use crate::view::{Cell, MapView, cell_distance};
use crate::{GoalPolicy, LocalPolicy};

/// Re-selects the goal at the first step, every `interval` steps, when the
/// agent is within `near_m` (Euclidean) of the goal, and after
/// [`GoalScheduler::invalidate`] (reference section 6.3 and D12).
#[derive(Clone, Debug, PartialEq)]
pub struct GoalScheduler {
    /// Steps between selections (20).
    pub interval: usize,
    /// Re-select when the agent is closer than this to the goal, metres (0.2).
    pub near_m: f32,
    goal: Option<Cell>,
    last_selection: Option<usize>,
    force: bool,
    selections: usize,
}

impl Default for GoalScheduler {
    fn default() -> Self {
        Self::new(20, 0.2)
    }
}

impl GoalScheduler {
    /// A scheduler with this cadence.
    pub fn new(interval: usize, near_m: f32) -> Self {
        Self {
            interval,
            near_m,
            goal: None,
            last_selection: None,
            force: false,
            selections: 0,
        }
    }

    /// Forgets the goal (new episode).
    pub fn reset(&mut self) {
        self.goal = None;
        self.last_selection = None;
        self.force = false;
        self.selections = 0;
    }

    /// Forces a new selection at the next [`GoalScheduler::update`] (after
    /// the planner reported the goal unreachable or reached).
    pub fn invalidate(&mut self) {
        self.force = true;
    }

    /// The current goal.
    pub fn current(&self) -> Option<Cell> {
        self.goal
    }

    /// How many selections were made this episode.
    pub fn selections(&self) -> usize {
        self.selections
    }

    /// True if a selection is due at `step`.
    pub fn due(&self, map: &MapView, step: usize) -> bool {
        let Some(goal) = self.goal else {
            return true;
        };
        let Some(last) = self.last_selection else {
            return true;
        };
        self.force
            || step >= last + self.interval.max(1)
            || map.distance_m(map.agent_cell, goal) < self.near_m
    }

    /// The goal for this step, selecting a new one from `policy` if due.
    pub fn update(
        &mut self,
        policy: &mut dyn GoalPolicy,
        map: &MapView,
        target: SemanticClass,
        step: usize,
    ) -> Option<Cell> {
        if self.due(map, step) {
            self.goal = policy.select(map, target, step);
            self.last_selection = Some(step);
            self.force = false;
            self.selections += 1;
        }
        self.goal
    }
}

/// Random goal cells: a uniformly drawn cell within `radius_m` of the agent
/// that is not a known obstacle (seeded). Combined with the planner this is
/// a random walk through the house.
#[derive(Clone, Debug)]
pub struct RandomWalk {
    /// Maximum distance of a goal from the agent, metres.
    pub radius_m: f32,
    /// Obstacle threshold on `P_occupied`.
    pub occupied_threshold: f32,
    rng: Rng,
}

impl RandomWalk {
    /// A random-goal policy with its seed.
    pub fn new(radius_m: f32, seed: u64) -> Self {
        Self {
            radius_m,
            occupied_threshold: 0.5,
            rng: Rng::new(seed),
        }
    }
}

impl GoalPolicy for RandomWalk {
    fn reset(&mut self, seed: u64) {
        self.rng = Rng::new(seed);
    }

    fn select(&mut self, map: &MapView, _target: SemanticClass, _step: usize) -> Option<Cell> {
        if map.validate().is_err() {
            return None;
        }
        let r = (self.radius_m / map.cell_size).max(1.0);
        let (ar, ac) = (map.agent_cell.0 as f32, map.agent_cell.1 as f32);
        for _ in 0..256 {
            let dr = self.rng.range_f32(-r, r);
            let dc = self.rng.range_f32(-r, r);
            if dr * dr + dc * dc > r * r {
                continue;
            }
            let (row, col) = ((ar + dr).round() as i64, (ac + dc).round() as i64);
            if !map.contains(row, col) {
                continue;
            }
            let cell = (row as usize, col as usize);
            if cell == map.agent_cell {
                continue;
            }
            if map.occupancy_at(OccupancyClass::Occupied, map.index(cell)) > self.occupied_threshold
            {
                continue;
            }
            return Some(cell);
        }
        None
    }
}

/// Uniformly random FORWARD / LEFT / RIGHT actions (seeded): the paper's
/// random-walk baseline, ignoring the goal.
#[derive(Clone, Debug)]
pub struct RandomActions {
    rng: Rng,
}

impl RandomActions {
    /// A random-action policy with its seed.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: Rng::new(seed),
        }
    }

    /// Reseeds (for example per episode).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = Rng::new(seed);
    }

    /// The next random action.
    pub fn next_action(&mut self) -> Action {
        [Action::MoveForward, Action::TurnLeft, Action::TurnRight][self.rng.below(3)]
    }
}

impl LocalPolicy for RandomActions {
    fn reset(&mut self, _start: &Pose2) {}

    fn act(&mut self, _map: &MapView, _goal: Cell) -> Result<Action, PlanError> {
        Ok(self.next_action())
    }

    fn notify(&mut self, _outcome: &StepOutcome) {}
}

/// Settings of [`Frontier`].
#[derive(Clone, Debug, PartialEq)]
pub struct FrontierConfig {
    /// Obstacle threshold on `P_occupied`.
    pub occupied_threshold: f32,
    /// Obstacle dilation (agent radius), metres; use the planner's value.
    pub agent_radius_m: f32,
    /// A cell counts as reached from anywhere within this radius (the
    /// planner's goal disk), metres.
    pub goal_radius_m: f32,
    /// Frontiers closer than this (geodesic, metres) are ignored, so the
    /// planner does not start at its goal; with none farther, `select`
    /// returns `None` and the agent should look around.
    pub min_distance_m: f32,
    /// Head for the nearest reachable cell of the target class once the
    /// semantic map holds one with probability >= `target_threshold`.
    pub target_first: bool,
    /// Detection threshold for `target_first`.
    pub target_threshold: f32,
}

impl Default for FrontierConfig {
    fn default() -> Self {
        Self {
            occupied_threshold: 0.5,
            agent_radius_m: 0.18,
            goal_radius_m: 0.3,
            min_distance_m: 0.5,
            target_first: true,
            target_threshold: 0.75,
        }
    }
}

/// Frontier exploration: the geodesically nearest reachable frontier cell
/// (an explored free cell with an unexplored 4-neighbour). Frontiers that
/// cannot be reached from the agent on the traversable map are dropped, and
/// so are frontiers within the goal radius of a goal the local policy
/// rejected ([`GoalPolicy::reject`]) earlier in the episode.
#[derive(Clone, Debug, Default)]
pub struct Frontier {
    /// Settings.
    pub cfg: FrontierConfig,
    rejected: Vec<Cell>,
}

/// A frontier cell and its geodesic distance from the agent (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontierCell {
    /// The cell.
    pub cell: Cell,
    /// Geodesic distance from the agent to the cell's goal disk, metres.
    pub distance_m: f32,
}

impl Frontier {
    /// A frontier policy with these settings.
    pub fn new(cfg: FrontierConfig) -> Self {
        Self {
            cfg,
            rejected: Vec::new(),
        }
    }

    /// Goals rejected this episode.
    pub fn rejected(&self) -> &[Cell] {
        &self.rejected
    }

    fn is_rejected(&self, cell: Cell, cell_size: f32) -> bool {
        let r = metres_to_cells(self.cfg.goal_radius_m, cell_size).max(1) as f32;
        self.rejected.iter().any(|&g| cell_distance(g, cell) <= r)
    }

    /// The geodesic field from the agent (cells) over the traversable map.
    fn agent_field(&self, map: &MapView) -> Vec<f32> {
        agent_field(map, self.cfg.occupied_threshold, self.cfg.agent_radius_m)
    }

    /// Least field value within the goal disk of `cell`, in cells.
    fn disk_min(field: &[f32], map: &MapView, cell: Cell, disk: &[(i64, i64)]) -> f32 {
        disk.iter()
            .filter_map(|&(dr, dc)| {
                let (r, c) = (cell.0 as i64 + dr, cell.1 as i64 + dc);
                map.contains(r, c)
                    .then(|| field[r as usize * map.cols + c as usize])
            })
            .fold(f32::INFINITY, f32::min)
    }

    /// All reachable frontier cells, nearest first (ties in raster order).
    pub fn frontiers(&self, map: &MapView) -> Vec<FrontierCell> {
        if map.validate().is_err() {
            return Vec::new();
        }
        let field = self.agent_field(map);
        let disk = disk_offsets(metres_to_cells(self.cfg.goal_radius_m, map.cell_size));
        let obstacles = obstacle_mask(map, self.cfg.occupied_threshold);
        let (rows, cols) = (map.rows, map.cols);
        let mut out = Vec::new();
        for i in 0..rows * cols {
            if !map.explored[i] || obstacles[i] {
                continue;
            }
            let free = map.occupancy_at(OccupancyClass::Free, i);
            if free <= map.occupancy_at(OccupancyClass::Occupied, i) {
                continue;
            }
            let (r, c) = ((i / cols) as i64, (i % cols) as i64);
            let borders_unknown =
                [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                    .iter()
                    .any(|&(dr, dc)| {
                        map.contains(r + dr, c + dc)
                            && !map.explored[(r + dr) as usize * cols + (c + dc) as usize]
                    });
            if !borders_unknown {
                continue;
            }
            let d = Self::disk_min(&field, map, (i / cols, i % cols), &disk);
            if d.is_finite() {
                out.push(FrontierCell {
                    cell: (i / cols, i % cols),
                    distance_m: d * map.cell_size,
                });
            }
        }
        out.sort_by(|a, b| {
            a.distance_m
                .total_cmp(&b.distance_m)
                .then(a.cell.cmp(&b.cell))
        });
        out
    }

    /// The nearest reachable cell of `target` with probability at or above
    /// the detection threshold, if the map has a semantic layer.
    pub fn nearest_target(&self, map: &MapView, target: SemanticClass) -> Option<Cell> {
        if map.validate().is_err() {
            return None;
        }
        let channel = map.semantic_channel(target)?;
        let cells: Vec<usize> = (0..channel.len())
            .filter(|&i| channel[i] >= self.cfg.target_threshold)
            .collect();
        if cells.is_empty() {
            return None;
        }
        let field = self.agent_field(map);
        let disk = disk_offsets(metres_to_cells(self.cfg.goal_radius_m, map.cell_size));
        let mut best: Option<(f32, f32, Cell)> = None;
        for i in cells {
            let cell = map.cell_of(i);
            let d = Self::disk_min(&field, map, cell, &disk);
            if !d.is_finite() {
                continue;
            }
            let e = cell_distance(cell, map.agent_cell);
            if best.is_none_or(|(bd, be, _)| d < bd || (d == bd && e < be)) {
                best = Some((d, e, cell));
            }
        }
        best.map(|(_, _, c)| c)
    }
}

impl GoalPolicy for Frontier {
    fn reset(&mut self, _seed: u64) {
        self.rejected.clear();
    }

    fn select(&mut self, map: &MapView, target: SemanticClass, _step: usize) -> Option<Cell> {
        if self.cfg.target_first
            && let Some(cell) = self.nearest_target(map, target)
            && !self.is_rejected(cell, map.cell_size)
        {
            return Some(cell);
        }
        self.frontiers(map)
            .into_iter()
            .find(|f| {
                f.distance_m >= self.cfg.min_distance_m && !self.is_rejected(f.cell, map.cell_size)
            })
            .map(|f| f.cell)
    }

    fn reject(&mut self, goal: Cell) {
        if !self.rejected.contains(&goal) {
            self.rejected.push(goal);
        }
    }
}
