//! The grid planner: the SemExp / PONI recipe (reference section 7.2) at
//! 10 cm cells and 10-degree turns.
//!
//! Every call to [`GridPlanner::act`]:
//! 1. builds the traversable map from the agent's own occupancy: a cell is an
//!    obstacle when `P_occupied > occupied_threshold` (unknown counts as
//!    free), obstacles are dilated by a disk of the agent radius, cells marked
//!    by collisions are blocked, visited cells and the agent's 3 x 3 block are
//!    free;
//! 2. computes the exact-cost 8-connected distance field (Dijkstra, steps of
//!    1 and sqrt(2) cells, no corner cutting) from the goal cell dilated by a
//!    disk of `goal_radius_m`;
//! 3. picks a waypoint on the ring of radius `ring_radius_m` around the agent
//!    (the ring cell of least distance, rejecting cells whose decrease per
//!    Euclidean cell is below `-1.5`);
//! 4. turns toward it when `|delta| > turn / 2`, else moves forward.
//!
//! After a forward step that moved less than `collision_threshold_m` it marks
//! the SemExp collision patch ahead of the agent (sample points every
//! `patch_step_m` = 5 cm, so the patch keeps SemExp's metric size at any
//! cell size). After `stuck_after` consecutive collisions, or `stall_after`
//! actions without moving, it escapes with a seeded random sequence of 3 to
//! 18 identical turns followed by one forward step.
//!
//! The distance field is recomputed every call but the search stops a few
//! cells beyond the agent's own distance, so a call costs one pass over the
//! map plus the part of the field between the goal and the agent.

use std::cmp::Reverse;
use std::collections::VecDeque;

use radix_heap::RadixHeapMap;

use l2m_core::{Action, OccupancyClass, Pose2, Rng, StepOutcome, wrap_angle};

use crate::LocalPolicy;
use crate::view::{Cell, MapError, MapView, direction_angle, heading_vector, right_vector};

/// Why the planner could not produce an action.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The map view is inconsistent.
    #[error(transparent)]
    Map(#[from] MapError),
    /// The agent cannot leave its own 3 x 3 block: every cell around it is an
    /// obstacle (after dilation and collision marking).
    #[error("start blocked: agent cell ({row}, {col}) is enclosed by obstacles")]
    StartBlocked {
        /// Agent row.
        row: usize,
        /// Agent column.
        col: usize,
    },
    /// The goal is outside the map, its disk holds no traversable cell, or
    /// it is not connected to the agent.
    #[error("goal ({row}, {col}) unreachable from agent ({agent_row}, {agent_col}): {reason}")]
    GoalUnreachable {
        /// Goal row.
        row: usize,
        /// Goal column.
        col: usize,
        /// Agent row.
        agent_row: usize,
        /// Agent column.
        agent_col: usize,
        /// What failed.
        reason: &'static str,
    },
    /// The agent is connected to the goal but no neighbouring cell lowers
    /// the distance (an inconsistent field; cannot happen with the exact
    /// Dijkstra field, kept for other field solvers).
    #[error("no path: no cell around agent ({row}, {col}) gets closer to the goal")]
    NoPath {
        /// Agent row.
        row: usize,
        /// Agent column.
        col: usize,
    },
    /// The agent already lies within the goal disk; select a new goal.
    #[error("agent ({row}, {col}) is already within the goal disk")]
    AtGoal {
        /// Agent row.
        row: usize,
        /// Agent column.
        col: usize,
    },
}

/// Planner settings (metres and radians; converted to cells with the map's
/// cell size).
#[derive(Clone, Debug, PartialEq)]
pub struct PlannerConfig {
    /// A cell is an obstacle when `P_occupied` exceeds this.
    pub occupied_threshold: f32,
    /// Obstacle dilation radius (the agent radius), metres: 0.18 m gives a
    /// 2-cell disk at 0.1 m cells.
    pub agent_radius_m: f32,
    /// If planning fails with the full dilation (start boxed in, goal disk
    /// blocked or disconnected), retry once with the dilation one cell
    /// smaller (narrow doors closed by noise); the error reported is the
    /// relaxed attempt's.
    pub relax_dilation: bool,
    /// Goal disk radius, metres.
    pub goal_radius_m: f32,
    /// Waypoint ring radius, metres (the forward step, 0.25 m).
    pub ring_radius_m: f32,
    /// Turn angle of one TURN action, radians (10 degrees).
    pub turn_angle: f32,
    /// A forward step that moved less than this (metres) is a collision.
    pub collision_threshold_m: f32,
    /// Spacing of the collision-patch sample points, metres (SemExp: 0.05).
    pub patch_step_m: f32,
    /// Consecutive collisions that trigger the stuck escape.
    pub stuck_after: usize,
    /// Consecutive actions without moving (turning on the spot included)
    /// that trigger the stuck escape.
    pub stall_after: usize,
    /// Seed of the escape's random turns.
    pub seed: u64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            occupied_threshold: 0.5,
            agent_radius_m: 0.18,
            relax_dilation: true,
            goal_radius_m: 0.3,
            ring_radius_m: 0.25,
            turn_angle: 10f32.to_radians(),
            collision_threshold_m: 0.20,
            patch_step_m: 0.05,
            stuck_after: 5,
            stall_after: 40,
            seed: 0,
        }
    }
}

/// Offsets `(dr, dc)` of the disk `dr^2 + dc^2 <= radius^2`.
pub fn disk_offsets(radius: usize) -> Vec<(i64, i64)> {
    let r = radius as i64;
    let mut out = Vec::new();
    for dr in -r..=r {
        for dc in -r..=r {
            if dr * dr + dc * dc <= r * r {
                out.push((dr, dc));
            }
        }
    }
    out
}

/// Converts metres to a whole number of cells (rounded).
pub fn metres_to_cells(m: f32, cell_size: f32) -> usize {
    (m / cell_size).round().max(0.0) as usize
}

/// The raw obstacle mask: `P_occupied > threshold` (unknown cells are free).
pub fn obstacle_mask(map: &MapView, threshold: f32) -> Vec<bool> {
    let hw = map.rows * map.cols;
    let occ = &map.occupancy[OccupancyClass::Occupied.index() * hw..][..hw];
    occ.iter().map(|&p| p > threshold).collect()
}

/// The traversable map: NOT(obstacles dilated by a disk of `radius` cells),
/// then `blocked` cells (collisions) off, then `free` cells (visited) on.
/// The agent's 3 x 3 block is not cleared here (see [`clear_block`]).
pub fn traversable_map(
    map: &MapView,
    threshold: f32,
    radius: usize,
    blocked: Option<&[bool]>,
    free: Option<&[bool]>,
) -> Vec<bool> {
    let (rows, cols) = (map.rows, map.cols);
    let obstacles = obstacle_mask(map, threshold);
    let mut trav = vec![true; rows * cols];
    let disk = disk_offsets(radius);
    for (i, _) in obstacles.iter().enumerate().filter(|(_, o)| **o) {
        let (r, c) = ((i / cols) as i64, (i % cols) as i64);
        for &(dr, dc) in &disk {
            let (rr, cc) = (r + dr, c + dc);
            if map.contains(rr, cc) {
                trav[rr as usize * cols + cc as usize] = false;
            }
        }
    }
    if let Some(b) = blocked {
        for (t, &b) in trav.iter_mut().zip(b) {
            if b {
                *t = false;
            }
        }
    }
    if let Some(f) = free {
        for (t, &f) in trav.iter_mut().zip(f) {
            if f {
                *t = true;
            }
        }
    }
    trav
}

/// Marks the `(2h+1) x (2h+1)` block around `cell` traversable.
pub fn clear_block(trav: &mut [bool], rows: usize, cols: usize, cell: Cell, h: usize) {
    let (r, c) = (cell.0 as i64, cell.1 as i64);
    let h = h as i64;
    for rr in (r - h)..=(r + h) {
        for cc in (c - h)..=(c + h) {
            if rr >= 0 && cc >= 0 && (rr as usize) < rows && (cc as usize) < cols {
                trav[rr as usize * cols + cc as usize] = true;
            }
        }
    }
}

/// The geodesic field (cells) from the agent's cell over the traversable
/// map of `map` (obstacles at `P_occupied > occupied_threshold` dilated by
/// `agent_radius_m`, unknown cells free, the agent's 3 x 3 block cleared):
/// what the frontier and the confidence-bound goals use to tell which goals
/// the planner can reach.
pub fn agent_field(map: &MapView, occupied_threshold: f32, agent_radius_m: f32) -> Vec<f32> {
    let radius = metres_to_cells(agent_radius_m, map.cell_size);
    let mut trav = traversable_map(map, occupied_threshold, radius, None, None);
    clear_block(&mut trav, map.rows, map.cols, map.agent_cell, 1);
    distance_field(
        &trav,
        map.rows,
        map.cols,
        &[map.index(map.agent_cell)],
        None,
    )
}

/// The cells whose goal disk (radius `goal_radius` cells) holds a cell of
/// finite `field`: the goals the planner can reach, `rows x cols`.
pub fn reachable_goals(field: &[f32], rows: usize, cols: usize, goal_radius: usize) -> Vec<bool> {
    let mut out: Vec<bool> = field.iter().map(|d| d.is_finite()).collect();
    let disk = disk_offsets(goal_radius);
    let inside = |r: i64, c: i64| r >= 0 && c >= 0 && (r as usize) < rows && (c as usize) < cols;
    for i in 0..rows * cols {
        if !field[i].is_finite() {
            continue;
        }
        let (r, c) = ((i / cols) as i64, (i % cols) as i64);
        // Only the rim of the reached region widens it.
        let rim = [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
            .iter()
            .any(|&(dr, dc)| {
                inside(r + dr, c + dc)
                    && !field[(r + dr) as usize * cols + (c + dc) as usize].is_finite()
            });
        if !rim {
            continue;
        }
        for &(dr, dc) in &disk {
            if inside(r + dr, c + dc) {
                out[(r + dr) as usize * cols + (c + dc) as usize] = true;
            }
        }
    }
    out
}

/// Unreached cells of a [`distance_field`].
pub const UNREACHED: f32 = f32::INFINITY;

/// Exact-cost 8-connected geodesic distances (in cells) from `sources` over
/// traversable cells: orthogonal steps cost 1, diagonal steps `sqrt(2)` and
/// are allowed only when both orthogonal neighbours are traversable (no
/// corner cutting). Non-traversable sources are ignored. Unreached cells are
/// [`UNREACHED`].
///
/// With `stop_after = Some((target, margin))` the search ends once it has
/// settled every cell within `margin` of the target's distance (the rest
/// stays [`UNREACHED`]); a target that is never reached gives a full search.
pub fn distance_field(
    trav: &[bool],
    rows: usize,
    cols: usize,
    sources: &[usize],
    stop_after: Option<(usize, f32)>,
) -> Vec<f32> {
    let mut dist = vec![UNREACHED; rows * cols];
    // Cells settle in the order of their distance (a distance's bits order
    // like the distance, all being >= 0). Every push is for a larger
    // distance than the last pop (steps are >= 1), which is what a radix
    // heap needs. The order among equal distances does not matter: a
    // settled distance is final (f32 addition is monotone and steps are
    // positive), each cell's value is the minimum over its settled
    // neighbours, and the early stop settles every cell up to the limit,
    // so the field is the same for any such order, bit for bit.
    let key = |d: f32| Reverse(d.to_bits());
    let mut heap: RadixHeapMap<Reverse<u32>, usize> = RadixHeapMap::new();
    for &s in sources {
        if s < trav.len() && trav[s] && dist[s] > 0.0 {
            dist[s] = 0.0;
            heap.push(key(0.0), s);
        }
    }
    let mut limit = f32::INFINITY;
    const DIAG: f32 = std::f32::consts::SQRT_2;
    while let Some((Reverse(bits), i)) = heap.pop() {
        let d = f32::from_bits(bits);
        if d > dist[i] {
            continue;
        }
        if d > limit {
            break;
        }
        if let Some((target, margin)) = stop_after
            && i == target
        {
            limit = d + margin;
        }
        let (r, c) = ((i / cols) as i64, (i % cols) as i64);
        let ok = |rr: i64, cc: i64| {
            rr >= 0
                && cc >= 0
                && (rr as usize) < rows
                && (cc as usize) < cols
                && trav[rr as usize * cols + cc as usize]
        };
        for (dr, dc) in [
            (-1i64, 0i64),
            (1, 0),
            (0, -1),
            (0, 1),
            (-1, -1),
            (-1, 1),
            (1, -1),
            (1, 1),
        ] {
            let (rr, cc) = (r + dr, c + dc);
            if !ok(rr, cc) {
                continue;
            }
            let step = if dr != 0 && dc != 0 {
                if !ok(r + dr, c) || !ok(r, c + dc) {
                    continue;
                }
                DIAG
            } else {
                1.0
            };
            let j = rr as usize * cols + cc as usize;
            let nd = d + step;
            if nd < dist[j] {
                dist[j] = nd;
                heap.push(key(nd), j);
            }
        }
    }
    dist
}

/// Flat indices of the goal disk's traversable cells.
fn goal_sources(trav: &[bool], rows: usize, cols: usize, goal: Cell, radius: usize) -> Vec<usize> {
    disk_offsets(radius)
        .into_iter()
        .filter_map(|(dr, dc)| {
            let (r, c) = (goal.0 as i64 + dr, goal.1 as i64 + dc);
            (r >= 0 && c >= 0 && (r as usize) < rows && (c as usize) < cols)
                .then(|| r as usize * cols + c as usize)
        })
        .filter(|&i| trav[i])
        .collect()
}

/// The turn-or-forward rule: `delta = wrap(direction - heading)` (positive:
/// the waypoint is to the left); TURN_LEFT if `delta > turn/2`, TURN_RIGHT if
/// `delta < -turn/2`, else MOVE_FORWARD.
pub fn turn_or_forward(heading: f32, direction: f32, turn_angle: f32) -> Action {
    let delta = wrap_angle(direction - heading);
    if delta > 0.5 * turn_angle {
        Action::TurnLeft
    } else if delta < -0.5 * turn_angle {
        Action::TurnRight
    } else {
        Action::MoveForward
    }
}

/// The pose at which a forward step was issued, in map terms.
#[derive(Clone, Copy, Debug)]
struct ForwardPose {
    cell: Cell,
    yaw_map: f32,
    rows: usize,
    cols: usize,
    cell_size: f32,
}

/// The SemExp / PONI grid planner as a [`LocalPolicy`].
#[derive(Clone, Debug)]
pub struct GridPlanner {
    cfg: PlannerConfig,
    rng: Rng,
    dims: (usize, usize),
    collision: Vec<bool>,
    visited: Vec<bool>,
    last_pose: Option<Pose2>,
    last_forward: Option<ForwardPose>,
    col_width: usize,
    consecutive_collisions: usize,
    stalled: usize,
    escape: VecDeque<Action>,
    escapes: usize,
    last_field: Vec<f32>,
    last_waypoint: Option<Cell>,
}

impl GridPlanner {
    /// A planner with these settings.
    pub fn new(cfg: PlannerConfig) -> Self {
        let rng = Rng::new(cfg.seed);
        Self {
            cfg,
            rng,
            dims: (0, 0),
            collision: Vec::new(),
            visited: Vec::new(),
            last_pose: None,
            last_forward: None,
            col_width: 1,
            consecutive_collisions: 0,
            stalled: 0,
            escape: VecDeque::new(),
            escapes: 0,
            last_field: Vec::new(),
            last_waypoint: None,
        }
    }

    /// The settings.
    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    /// Reseeds the escape generator (for example per episode).
    pub fn reseed(&mut self, seed: u64) {
        self.cfg.seed = seed;
        self.rng = Rng::new(seed);
    }

    /// Cells marked blocked by collisions (`H x W`, empty before the first act).
    pub fn collision_map(&self) -> &[bool] {
        &self.collision
    }

    /// Cells the agent has stood in (`H x W`, empty before the first act).
    pub fn visited_map(&self) -> &[bool] {
        &self.visited
    }

    /// How many stuck escapes were started.
    pub fn escapes(&self) -> usize {
        self.escapes
    }

    /// The waypoint chosen by the last planned action.
    pub fn last_waypoint(&self) -> Option<Cell> {
        self.last_waypoint
    }

    /// The distance field (cells) of the last planned action, `H x W`;
    /// only cells up to a little beyond the agent's distance are settled.
    pub fn last_distance_field(&self) -> &[f32] {
        &self.last_field
    }

    /// The path from `from` down the last distance field to the goal disk
    /// (steepest descent over 8 neighbours), `from` first; empty when `from`
    /// was not reached.
    pub fn path_from(&self, from: Cell) -> Vec<Cell> {
        let (rows, cols) = self.dims;
        if self.last_field.len() != rows * cols || from.0 >= rows || from.1 >= cols {
            return Vec::new();
        }
        let mut cur = from.0 * cols + from.1;
        if !self.last_field[cur].is_finite() {
            return Vec::new();
        }
        let mut path = vec![from];
        while self.last_field[cur] > 0.0 && path.len() <= rows * cols {
            let Some(next) = best_neighbour(&self.last_field, rows, cols, cur) else {
                break;
            };
            if self.last_field[next] >= self.last_field[cur] {
                break;
            }
            cur = next;
            path.push((cur / cols, cur % cols));
        }
        path
    }

    fn ensure_dims(&mut self, rows: usize, cols: usize) {
        if self.dims != (rows, cols) {
            self.dims = (rows, cols);
            self.collision = vec![false; rows * cols];
            self.visited = vec![false; rows * cols];
        }
    }

    /// Marks the SemExp collision patch ahead of `fp`: sample points
    /// `(i + buf) * step` ahead and `(j - width/2) * step` to the side.
    fn mark_patch(&mut self, fp: &ForwardPose, length: usize, buf: usize, width: usize) {
        if self.dims != (fp.rows, fp.cols) {
            return;
        }
        let (fr, fc) = heading_vector(fp.yaw_map);
        let (rr, rc) = right_vector(fp.yaw_map);
        let step = self.cfg.patch_step_m / fp.cell_size;
        let centre = (fp.cell.0 as f32 + 0.5, fp.cell.1 as f32 + 0.5);
        for i in 0..length {
            for j in 0..width {
                let ahead = (i + buf) as f32 * step;
                let side = (j as f32 - (width / 2) as f32) * step;
                let r = (centre.0 + ahead * fr + side * rr).floor() as i64;
                let c = (centre.1 + ahead * fc + side * rc).floor() as i64;
                if r >= 0 && c >= 0 && (r as usize) < fp.rows && (c as usize) < fp.cols {
                    let cell = (r as usize, c as usize);
                    // Never block the cell the agent stands in.
                    if cell != fp.cell {
                        self.collision[cell.0 * fp.cols + cell.1] = true;
                    }
                }
            }
        }
    }

    fn plan(&mut self, map: &MapView, goal: Cell) -> Result<Action, PlanError> {
        let (rows, cols) = (map.rows, map.cols);
        let agent = map.agent_cell;
        let agent_i = map.index(agent);
        if goal.0 >= rows || goal.1 >= cols {
            return Err(PlanError::GoalUnreachable {
                row: goal.0,
                col: goal.1,
                agent_row: agent.0,
                agent_col: agent.1,
                reason: "the goal lies outside the map",
            });
        }
        let goal_r = metres_to_cells(self.cfg.goal_radius_m, map.cell_size);
        if crate::view::cell_distance(agent, goal) <= goal_r as f32 {
            return Err(PlanError::AtGoal {
                row: agent.0,
                col: agent.1,
            });
        }
        let radius = metres_to_cells(self.cfg.agent_radius_m, map.cell_size);
        let ring = self.cfg.ring_radius_m / map.cell_size;
        let mut radii = vec![radius];
        if self.cfg.relax_dilation && radius > 0 {
            radii.push(radius - 1);
        }
        let mut last_err = None;
        for &rad in &radii {
            let mut trav = traversable_map(
                map,
                self.cfg.occupied_threshold,
                rad,
                Some(&self.collision),
                Some(&self.visited),
            );
            clear_block(&mut trav, rows, cols, agent, 1);
            if boxed_in(&trav, rows, cols, agent) {
                last_err = Some(PlanError::StartBlocked {
                    row: agent.0,
                    col: agent.1,
                });
                continue;
            }
            let sources = goal_sources(&trav, rows, cols, goal, goal_r);
            if sources.is_empty() {
                last_err = Some(PlanError::GoalUnreachable {
                    row: goal.0,
                    col: goal.1,
                    agent_row: agent.0,
                    agent_col: agent.1,
                    reason: "no traversable cell within the goal disk",
                });
                continue;
            }
            let margin = 2.0 * (ring + 0.5) + 2.0;
            let field = distance_field(&trav, rows, cols, &sources, Some((agent_i, margin)));
            if !field[agent_i].is_finite() {
                last_err = Some(PlanError::GoalUnreachable {
                    row: goal.0,
                    col: goal.1,
                    agent_row: agent.0,
                    agent_col: agent.1,
                    reason: "the goal is not connected to the agent",
                });
                continue;
            }
            self.last_field = field;
            let wp = self.waypoint(rows, cols, agent, ring)?;
            self.last_waypoint = Some(wp);
            let dir = direction_angle(wp.0 as f32 - agent.0 as f32, wp.1 as f32 - agent.1 as f32);
            return Ok(turn_or_forward(
                map.agent_yaw_in_map,
                dir,
                self.cfg.turn_angle,
            ));
        }
        // Every attempt failed: report why the most permissive map failed.
        Err(last_err.expect("at least one planning attempt"))
    }

    /// The ring waypoint (or the steepest neighbour if the ring gives no progress).
    fn waypoint(
        &self,
        rows: usize,
        cols: usize,
        agent: Cell,
        ring: f32,
    ) -> Result<Cell, PlanError> {
        let field = &self.last_field;
        let da = field[agent.0 * cols + agent.1];
        let (lo, hi) = ((ring - 0.5).max(1.0), ring + 0.5);
        let s = hi.ceil() as i64;
        let mut best: Option<(f32, Cell)> = None;
        for dr in -s..=s {
            for dc in -s..=s {
                let e = ((dr * dr + dc * dc) as f32).sqrt();
                if e < lo || e > hi {
                    continue;
                }
                let (r, c) = (agent.0 as i64 + dr, agent.1 as i64 + dc);
                if r < 0 || c < 0 || r as usize >= rows || c as usize >= cols {
                    continue;
                }
                let d = field[r as usize * cols + c as usize];
                if !d.is_finite() || (d - da) / e < -1.5 {
                    continue;
                }
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, (r as usize, c as usize)));
                }
            }
        }
        if let Some((d, cell)) = best
            && d - da < -1e-4
        {
            return Ok(cell);
        }
        let ai = agent.0 * cols + agent.1;
        match best_neighbour(field, rows, cols, ai) {
            Some(n) if field[n] < da => Ok((n / cols, n % cols)),
            _ => Err(PlanError::NoPath {
                row: agent.0,
                col: agent.1,
            }),
        }
    }

    fn start_escape(&mut self) {
        let turn = if self.rng.chance(0.5) {
            Action::TurnLeft
        } else {
            Action::TurnRight
        };
        // 30 to 180 degrees at 10-degree turns, then one step forward.
        let n = self.rng.range_usize(3, 18);
        self.escape.extend(std::iter::repeat_n(turn, n));
        self.escape.push_back(Action::MoveForward);
        self.escapes += 1;
        self.consecutive_collisions = 0;
        self.stalled = 0;
    }
}

/// True when no traversable cell touches the agent's 3 x 3 block from outside.
fn boxed_in(trav: &[bool], rows: usize, cols: usize, agent: Cell) -> bool {
    let (r, c) = (agent.0 as i64, agent.1 as i64);
    for rr in (r - 2)..=(r + 2) {
        for cc in (c - 2)..=(c + 2) {
            let border = (rr - r).abs() == 2 || (cc - c).abs() == 2;
            if border
                && rr >= 0
                && cc >= 0
                && (rr as usize) < rows
                && (cc as usize) < cols
                && trav[rr as usize * cols + cc as usize]
            {
                return false;
            }
        }
    }
    true
}

/// The 8-neighbour of `i` with the least finite field value.
fn best_neighbour(field: &[f32], rows: usize, cols: usize, i: usize) -> Option<usize> {
    let (r, c) = ((i / cols) as i64, (i % cols) as i64);
    let mut best: Option<usize> = None;
    for dr in -1i64..=1 {
        for dc in -1i64..=1 {
            if dr == 0 && dc == 0 {
                continue;
            }
            let (rr, cc) = (r + dr, c + dc);
            if rr < 0 || cc < 0 || rr as usize >= rows || cc as usize >= cols {
                continue;
            }
            let j = rr as usize * cols + cc as usize;
            if field[j].is_finite() && best.is_none_or(|b| field[j] < field[b]) {
                best = Some(j);
            }
        }
    }
    best
}

impl LocalPolicy for GridPlanner {
    fn planned_path(&self, from: Cell) -> Vec<Cell> {
        self.path_from(from)
    }

    fn reset(&mut self, start: &Pose2) {
        self.dims = (0, 0);
        self.collision.clear();
        self.visited.clear();
        self.last_pose = Some(*start);
        self.last_forward = None;
        self.col_width = 1;
        self.consecutive_collisions = 0;
        self.stalled = 0;
        self.escape.clear();
        self.escapes = 0;
        self.last_field.clear();
        self.last_waypoint = None;
    }

    fn act(&mut self, map: &MapView, goal: Cell) -> Result<Action, PlanError> {
        map.validate()?;
        self.ensure_dims(map.rows, map.cols);
        let ai = map.index(map.agent_cell);
        self.visited[ai] = true;
        let action = match self.escape.pop_front() {
            Some(a) => a,
            None => self.plan(map, goal)?,
        };
        self.last_forward = (action == Action::MoveForward).then_some(ForwardPose {
            cell: map.agent_cell,
            yaw_map: map.agent_yaw_in_map,
            rows: map.rows,
            cols: map.cols,
            cell_size: map.cell_size,
        });
        Ok(action)
    }

    fn notify(&mut self, outcome: &StepOutcome) {
        let moved_since = self.last_pose.map(|p| {
            let (dx, dy) = (outcome.pose.x - p.x, outcome.pose.y - p.y);
            (dx * dx + dy * dy).sqrt()
        });
        if moved_since.is_some_and(|m| m >= self.cfg.collision_threshold_m) {
            self.stalled = 0;
        } else {
            self.stalled += 1;
        }
        if let Some(fp) = self.last_forward.take() {
            let (dx, dy, moved) = match self.last_pose {
                Some(p) => {
                    let (dx, dy) = (outcome.pose.x - p.x, outcome.pose.y - p.y);
                    (dx, dy, (dx * dx + dy * dy).sqrt())
                }
                None => (0.0, 0.0, if outcome.collided { 0.0 } else { f32::INFINITY }),
            };
            let (mut length, mut buf) = (2, 4);
            if dx.abs() < 0.05 && dy.abs() < 0.05 {
                self.col_width += 2;
                if self.col_width == 7 {
                    length = 4;
                    buf = 3;
                }
                self.col_width = self.col_width.min(5);
            } else {
                self.col_width = 1;
            }
            if outcome.collided || moved < self.cfg.collision_threshold_m {
                let width = self.col_width;
                self.mark_patch(&fp, length, buf, width);
                self.consecutive_collisions += 1;
                if self.consecutive_collisions >= self.cfg.stuck_after.max(1) {
                    self.escape.clear();
                    self.start_escape();
                }
            } else {
                self.consecutive_collisions = 0;
            }
        }
        if self.escape.is_empty() && self.stalled >= self.cfg.stall_after.max(1) {
            self.start_escape();
        }
        self.last_pose = Some(outcome.pose);
    }
}
