//! Navigable grid and geodesic distances.
//!
//! [`NavGrid`] is a fine north-up grid (0.05 m cells by default) over the
//! scene: a cell is navigable iff the agent's disc fits at the cell centre
//! ([`crate::agent::CollisionWorld::fits`]), so the grid is the agent's
//! configuration space sampled at cell centres.
//!
//! Geodesic distances come from [`DistanceField`]: a multi-source Dijkstra on
//! a 32-neighbour stencil (every primitive offset `(dr, dc)` with
//! `max(|dr|, |dc|) <= 3`) with exact Euclidean edge costs. A move is allowed
//! only if every cell its straight segment touches is navigable, so every
//! grid path is a real collision-free polyline and the field never
//! underestimates the path length through cell centres. In open space the
//! stencil overestimates a straight line by at most `1/cos(9.22 deg) - 1 =
//! 1.3 %` (the largest angular gap between stencil directions is 18.43 deg);
//! `docs/geodesic.md` gives the measured errors.
//!
//! Reachability equals 4-connectivity of navigable cells (every allowed move
//! crosses a 4-connected chain of navigable cells), which is what
//! [`NavGrid::component`] labels.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::sync::{Arc, Mutex};

use glam::Vec2;
use l2m_core::{Action, Grid, GridSpec, Oracle, Pose2};

use crate::agent::{AgentConfig, CollisionWorld};
use crate::scene::Scene;

/// Default navigable-grid cell size, metres.
pub const NAV_CELL: f32 = 0.05;

/// Default success distance to a goal view point, metres (reference §9.1).
pub const SUCCESS_DISTANCE: f32 = 0.1;

/// How far (metres) a point off the navigable grid may be snapped to the
/// nearest navigable cell centre before queries give up.
pub const SNAP_RADIUS: f32 = 0.5;

/// Most forward steps the path follower plans ahead when no single step
/// gets closer to the goal.
pub const MAX_PLAN_STEPS: usize = 6;

/// Sentinel component id of non-navigable cells.
const NO_COMPONENT: u32 = u32::MAX;

/// One stencil move: the offset, its Euclidean length in cells, and the
/// offsets of every cell its segment touches (excluding the start cell).
#[derive(Clone, Debug)]
struct Move {
    dr: i32,
    dc: i32,
    len: f32,
    crossed: Vec<(i32, i32)>,
}

fn gcd(a: i32, b: i32) -> i32 {
    if b == 0 { a.abs() } else { gcd(b, a % b) }
}

/// True if the segment `(0,0) -> (a, b)` (cell units, cell centres at
/// integers) meets the closed square of cell `(i, j)` grown by `eps`
/// (Liang-Barsky clipping).
fn segment_meets_cell(a: f64, b: f64, i: f64, j: f64, eps: f64) -> bool {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-a, -(i - 0.5 - eps)),
        (a, i + 0.5 + eps),
        (-b, -(j - 0.5 - eps)),
        (b, j + 0.5 + eps),
    ] {
        // Constraint: p * t <= q.
        if p == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    t0 <= t1
}

fn build_stencil(radius: i32) -> Vec<Move> {
    let mut moves = Vec::new();
    for dr in -radius..=radius {
        for dc in -radius..=radius {
            if (dr, dc) == (0, 0) || gcd(dr, dc) != 1 {
                continue;
            }
            let mut crossed = Vec::new();
            for i in dr.min(0)..=dr.max(0) {
                for j in dc.min(0)..=dc.max(0) {
                    if (i, j) == (0, 0) {
                        continue;
                    }
                    if segment_meets_cell(dr as f64, dc as f64, i as f64, j as f64, 1e-9) {
                        crossed.push((i, j));
                    }
                }
            }
            moves.push(Move {
                dr,
                dc,
                len: ((dr * dr + dc * dc) as f32).sqrt(),
                crossed,
            });
        }
    }
    moves
}

/// The navigable grid of a scene.
#[derive(Clone, Debug)]
pub struct NavGrid {
    spec: GridSpec,
    navigable: Grid<bool>,
    component: Grid<u32>,
    component_sizes: Vec<usize>,
    stencil: Vec<Move>,
    /// The exact collision model, when built from a scene.
    world: Option<Arc<CollisionWorld>>,
}

/// A multi-source geodesic distance field on a [`NavGrid`] (metres;
/// `f32::INFINITY` where unreachable or not navigable).
#[derive(Clone, Debug, PartialEq)]
pub struct DistanceField {
    /// Geometry (the nav grid's).
    pub spec: GridSpec,
    /// Distance per cell, metres.
    pub dist: Grid<f32>,
    /// The source points (for fields built from cells: their centres).
    pub sources: Vec<Vec2>,
}

#[derive(Clone, Copy, PartialEq)]
struct HeapItem {
    d: f32,
    idx: usize,
}
impl Eq for HeapItem {}
impl Ord for HeapItem {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on distance, ties broken by index for determinism.
        other
            .d
            .total_cmp(&self.d)
            .then_with(|| other.idx.cmp(&self.idx))
    }
}
impl PartialOrd for HeapItem {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl NavGrid {
    /// The navigable grid of `scene` for the agent `cfg` at `cell` metres:
    /// covers the scene's bounds, a cell is navigable iff
    /// [`CollisionWorld::fits`] at its centre.
    pub fn build(scene: &Scene, cfg: &AgentConfig, cell: f32) -> Self {
        let world = CollisionWorld::new(scene, cfg);
        let (min, max) = scene.bounds();
        let spec = GridSpec::covering(min, max, cell, 2);
        let mut nav = Self::from_fn(spec, |p| world.fits(p));
        nav.world = Some(Arc::new(world));
        nav
    }

    /// A navigable grid of geometry `spec` where a cell is navigable iff
    /// `fits(cell centre)`.
    pub fn from_fn(spec: GridSpec, fits: impl Fn(Vec2) -> bool) -> Self {
        let mut navigable = spec.grid(false);
        for r in 0..spec.rows {
            for c in 0..spec.cols {
                navigable[(r, c)] = fits(spec.cell_center(r as i64, c as i64));
            }
        }
        Self::from_mask(spec, navigable)
    }

    /// A navigable grid from an explicit mask (`true` = navigable). Panics
    /// if the mask shape differs from `spec`.
    pub fn from_mask(spec: GridSpec, navigable: Grid<bool>) -> Self {
        assert!(
            navigable.rows == spec.rows && navigable.cols == spec.cols,
            "navigable mask is {}x{}, grid spec is {}x{}",
            navigable.rows,
            navigable.cols,
            spec.rows,
            spec.cols
        );
        let (component, component_sizes) = label_components(&navigable);
        Self {
            spec,
            navigable,
            component,
            component_sizes,
            stencil: build_stencil(3),
            world: None,
        }
    }

    /// The grid geometry.
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// The navigable mask.
    pub fn mask(&self) -> &Grid<bool> {
        &self.navigable
    }

    /// Number of navigable cells.
    pub fn num_navigable(&self) -> usize {
        self.navigable.data.iter().filter(|&&b| b).count()
    }

    /// True if the signed cell is inside and navigable.
    pub fn is_navigable_cell(&self, row: i64, col: i64) -> bool {
        self.navigable.get(row, col).copied().unwrap_or(false)
    }

    /// True if the cell containing `p` is navigable.
    pub fn is_navigable(&self, p: Vec2) -> bool {
        let (r, c) = self.spec.world_to_cell(p);
        self.is_navigable_cell(r, c)
    }

    /// The centre of cell `(row, col)`.
    pub fn cell_center(&self, cell: (usize, usize)) -> Vec2 {
        self.spec.cell_center(cell.0 as i64, cell.1 as i64)
    }

    /// The nearest navigable cell (by distance from `p` to its centre)
    /// within `max_dist` metres, or `None`.
    pub fn snap(&self, p: Vec2, max_dist: f32) -> Option<(usize, usize)> {
        let (r0, c0) = self.spec.world_to_cell(p);
        if self.is_navigable_cell(r0, c0) {
            return Some((r0 as usize, c0 as usize));
        }
        let reach = (max_dist / self.spec.cell).ceil() as i64 + 1;
        let mut best: Option<((usize, usize), f32)> = None;
        for r in (r0 - reach)..=(r0 + reach) {
            for c in (c0 - reach)..=(c0 + reach) {
                if !self.is_navigable_cell(r, c) {
                    continue;
                }
                let d = self.spec.cell_center(r, c).distance(p);
                if d <= max_dist && best.is_none_or(|(_, bd)| d < bd) {
                    best = Some(((r as usize, c as usize), d));
                }
            }
        }
        best.map(|(cell, _)| cell)
    }

    /// The connected component of a cell (`None` if not navigable).
    pub fn component(&self, cell: (usize, usize)) -> Option<u32> {
        let id = self.component[cell];
        (id != NO_COMPONENT).then_some(id)
    }

    /// The component of the navigable cell nearest `p` (within
    /// [`SNAP_RADIUS`]).
    pub fn component_at(&self, p: Vec2) -> Option<u32> {
        self.snap(p, SNAP_RADIUS).and_then(|c| self.component(c))
    }

    /// Number of cells of each component, indexed by component id.
    pub fn component_sizes(&self) -> &[usize] {
        &self.component_sizes
    }

    /// The id of the largest component, if any cell is navigable.
    pub fn largest_component(&self) -> Option<u32> {
        self.component_sizes
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0)))
            .map(|(i, _)| i as u32)
    }

    /// The middle cell (in row-major order) of the largest component: a
    /// deterministic start pose for benchmarks and demos, well inside the
    /// house's main floor. `None` without navigable cells.
    pub fn middle_cell_of_largest_component(&self) -> Option<(usize, usize)> {
        let comp = self.largest_component()?;
        self.navigable_cells()
            .filter(|&c| self.component(c) == Some(comp))
            .nth(self.component_sizes[comp as usize] / 2)
    }

    /// All navigable cells, row-major.
    pub fn navigable_cells(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let cols = self.spec.cols;
        self.navigable
            .data
            .iter()
            .enumerate()
            .filter(|(_, b)| **b)
            .map(move |(i, _)| (i / cols, i % cols))
    }

    fn move_allowed(&self, r: usize, c: usize, m: &Move) -> Option<usize> {
        let (r, c) = (r as i64, c as i64);
        let (tr, tc) = (r + m.dr as i64, c + m.dc as i64);
        if !self.is_navigable_cell(tr, tc) {
            return None;
        }
        for &(i, j) in &m.crossed {
            if !self.is_navigable_cell(r + i as i64, c + j as i64) {
                return None;
            }
        }
        Some(tr as usize * self.spec.cols + tc as usize)
    }

    /// A distance field from source cells, each with an initial distance
    /// (metres). Non-navigable sources are ignored.
    pub fn distance_field_from_cells(&self, sources: &[((usize, usize), f32)]) -> DistanceField {
        let cols = self.spec.cols;
        let mut dist = self.spec.grid(f32::INFINITY);
        let mut heap = BinaryHeap::new();
        for &((r, c), d0) in sources {
            if r < self.spec.rows && c < cols && self.navigable[(r, c)] {
                let i = r * cols + c;
                if d0 < dist.data[i] {
                    dist.data[i] = d0;
                    heap.push(HeapItem { d: d0, idx: i });
                }
            }
        }
        let s = self.spec.cell;
        while let Some(HeapItem { d, idx }) = heap.pop() {
            if d > dist.data[idx] {
                continue;
            }
            let (r, c) = (idx / cols, idx % cols);
            for m in &self.stencil {
                if let Some(j) = self.move_allowed(r, c, m) {
                    let nd = d + m.len * s;
                    if nd < dist.data[j] {
                        dist.data[j] = nd;
                        heap.push(HeapItem { d: nd, idx: j });
                    }
                }
            }
        }
        DistanceField {
            spec: self.spec,
            dist,
            sources: sources
                .iter()
                .map(|&((r, c), _)| self.cell_center((r, c)))
                .collect(),
        }
    }

    /// A distance field from world points. Each point seeds the navigable
    /// cells of the 3x3 block around its cell with the straight distance
    /// from the point to their centres; a point whose block has no
    /// navigable cell is snapped to the nearest navigable cell within
    /// [`SNAP_RADIUS`], or ignored.
    pub fn distance_field(&self, sources: &[Vec2]) -> DistanceField {
        let mut cells = Vec::new();
        for &p in sources {
            let n0 = cells.len();
            let (r0, c0) = self.spec.world_to_cell(p);
            for r in r0 - 1..=r0 + 1 {
                for c in c0 - 1..=c0 + 1 {
                    if self.is_navigable_cell(r, c) {
                        let cell = (r as usize, c as usize);
                        cells.push((cell, self.cell_center(cell).distance(p)));
                    }
                }
            }
            if cells.len() == n0
                && let Some(cell) = self.snap(p, SNAP_RADIUS)
            {
                cells.push((cell, self.cell_center(cell).distance(p)));
            }
        }
        let mut field = self.distance_field_from_cells(&cells);
        field.sources = sources.to_vec();
        field
    }

    /// Geodesic distance (metres) between two points: the length of the
    /// string-pulled descent path of the distance field from `to` (see
    /// [`DistanceField::geodesic_from`]), or `None` if either point is off
    /// the grid or they are not connected.
    pub fn geodesic(&self, from: Vec2, to: Vec2) -> Option<f32> {
        let a = self.snap(from, SNAP_RADIUS)?;
        let b = self.snap(to, SNAP_RADIUS)?;
        if self.component(a) != self.component(b) {
            return None;
        }
        self.distance_field(&[to]).geodesic_from(self, from)
    }

    /// The shortest path from `from` to `to` as world points (starting at
    /// `from`, ending at `to`, string-pulled), or `None` if unreachable.
    pub fn shortest_path(&self, from: Vec2, to: Vec2) -> Option<Vec<Vec2>> {
        let a = self.snap(from, SNAP_RADIUS)?;
        let b = self.snap(to, SNAP_RADIUS)?;
        if self.component(a) != self.component(b) {
            return None;
        }
        let field = self.distance_field(&[to]);
        let mut path = field.path_from(self, from)?;
        path.push(to);
        Some(smooth_path(self, &path))
    }

    /// The next action of a path follower from `pose` toward `goal`:
    /// computes a distance field from `goal` and calls
    /// [`NavGrid::next_action_in_field`].
    pub fn next_action(
        &self,
        pose: &Pose2,
        goal: Vec2,
        cfg: &AgentConfig,
        stop_distance: f32,
    ) -> Option<Action> {
        let field = self.distance_field(&[goal]);
        self.next_action_in_field(
            &field,
            pose,
            &FollowerParams::from_agent(cfg, stop_distance),
        )
    }

    /// True if the straight segment `a -> b` stays in navigable cells
    /// (sampled every quarter cell, both ends included); with `margin`, the
    /// four cells around each sample's quarter-cell neighbourhood must be
    /// navigable too (a clearance of about half a cell).
    pub fn segment_clear(&self, a: Vec2, b: Vec2, margin: bool) -> bool {
        let step = 0.25 * self.spec.cell;
        let n = ((a.distance(b) / step).ceil() as usize).max(1);
        let h = 0.5 * self.spec.cell;
        (0..=n).all(|i| {
            let p = a.lerp(b, i as f32 / n as f32);
            if !self.is_navigable(p) {
                return false;
            }
            !margin
                || [(-h, -h), (h, -h), (-h, h), (h, h)]
                    .iter()
                    .all(|&(dx, dy)| self.is_navigable(p + Vec2::new(dx, dy)))
        })
    }

    /// The exact collision model of the scene, for grids made by
    /// [`NavGrid::build`].
    pub fn collision_world(&self) -> Option<&CollisionWorld> {
        self.world.as_deref()
    }

    /// Drives the greedy geodesic follower ([`NavGrid::next_action_in_field`])
    /// from `start` on `field`, moving with `world`'s collision model, for at
    /// most `max_actions` actions. The one follower loop of the crate:
    /// episode generation, collection's random pairs and map evaluation all
    /// make their shortest paths with it.
    pub fn drive(
        &self,
        world: &CollisionWorld,
        field: &DistanceField,
        start: Pose2,
        params: &FollowerParams,
        max_actions: usize,
    ) -> Drive {
        let mut pose = start;
        let mut actions = Vec::new();
        let end = loop {
            if actions.len() >= max_actions {
                break DriveEnd::Limit;
            }
            let Some(a) = self.next_action_in_field(field, &pose, params) else {
                break DriveEnd::Stuck;
            };
            actions.push(a);
            if a == Action::Stop {
                break DriveEnd::Stop;
            }
            let (next, collided) = world.step(pose, a);
            pose = next;
            if collided {
                break DriveEnd::Collided;
            }
        };
        Drive { actions, end, pose }
    }

    /// True if the agent can move straight from `a` to `b`: the exact
    /// [`CollisionWorld::segment_free`] test when the grid was built from a
    /// scene, the grid test [`NavGrid::segment_clear`] otherwise; with
    /// `margin`, the grid clearance test must pass too.
    pub fn move_clear(&self, a: Vec2, b: Vec2, margin: bool) -> bool {
        match &self.world {
            Some(w) => w.segment_free(a, b) && (!margin || self.segment_clear(a, b, true)),
            None => self.segment_clear(a, b, margin),
        }
    }

    /// The next action of a greedy geodesic follower on `field`.
    ///
    /// Among the headings reachable by whole turns (`yaw + k * turn`), it
    /// picks the one whose forward step is clear ([`NavGrid::move_clear`],
    /// preferring half a cell of clearance from the grid's edge) and
    /// lands closest to the sources; it moves forward if that heading is the
    /// current one and turns toward it otherwise. When no single step gets
    /// closer it searches breadth-first for the fewest forward steps (up to
    /// [`MAX_PLAN_STEPS`], any headings) that end closer and takes the first.
    /// It returns [`Action::Stop`] once the distance is at most
    /// `params.stop_distance`, or when no such sequence exists.
    /// `None` if unreachable.
    pub fn next_action_in_field(
        &self,
        field: &DistanceField,
        pose: &Pose2,
        params: &FollowerParams,
    ) -> Option<Action> {
        let p = pose.position();
        let d = field.distance_to(self, p)?;
        if d <= params.stop_distance {
            return Some(Action::Stop);
        }
        let turn = params.turn_angle.max(1e-3);
        let half = (std::f32::consts::PI / turn).floor() as i32;
        let step_to =
            |from: Vec2, yaw: f32| from + Vec2::new(yaw.cos(), yaw.sin()) * params.forward_step;
        let act = |k: i32| match k.cmp(&0) {
            Ordering::Equal => Action::MoveForward,
            Ordering::Greater => Action::TurnLeft,
            Ordering::Less => Action::TurnRight,
        };
        // Prefer the lower distance, then fewer turns.
        let better = |cand: (i32, f32), best: Option<(i32, f32)>| match best {
            None => true,
            Some((bk, bd)) => {
                cand.1 < bd - 1e-4 || (cand.1 <= bd + 1e-4 && cand.0.abs() < bk.abs())
            }
        };
        // One step, with clearance first, then without.
        for margin in [true, false] {
            let mut best: Option<(i32, f32)> = None;
            for k in -half..=half {
                let q = step_to(p, pose.yaw + k as f32 * turn);
                if !self.move_clear(p, q, margin) {
                    continue;
                }
                if let Some(dq) = field.distance_to(self, q)
                    && dq < d - 1e-3
                    && better((k, dq), best)
                {
                    best = Some((k, dq));
                }
            }
            if let Some((k, _)) = best {
                return Some(act(k));
            }
        }
        // Several steps (near a goal point, or to leave a tight spot): a
        // breadth-first search over forward steps in any of the turn
        // headings, positions merged on a fifth-of-a-step lattice, for the
        // fewest steps that end closer; its first step decides the action.
        let quant = 0.2 * params.forward_step;
        let key = |q: Vec2| ((q.x / quant).round() as i64, (q.y / quant).round() as i64);
        let mut seen = std::collections::HashSet::new();
        seen.insert(key(p));
        let mut frontier: Vec<(Vec2, i32)> = vec![(p, 0)];
        for depth in 1..=MAX_PLAN_STEPS {
            let mut next = Vec::new();
            let mut best: Option<(i32, f32)> = None;
            for &(from, first) in &frontier {
                for k in -half..=half {
                    let q = step_to(from, pose.yaw + k as f32 * turn);
                    if !seen.insert(key(q)) || !self.move_clear(from, q, false) {
                        continue;
                    }
                    let first = if depth == 1 { k } else { first };
                    if let Some(dq) = field.distance_to(self, q) {
                        if dq < d - 1e-3 && better((first, dq), best) {
                            best = Some((first, dq));
                        }
                        next.push((q, first));
                    }
                }
            }
            if let Some((k, _)) = best {
                return Some(act(k));
            }
            if next.is_empty() {
                break;
            }
            frontier = next;
        }
        // No short sequence of steps gets closer: as close as steps get.
        Some(Action::Stop)
    }
}

/// Shortens a polyline by greedy string pulling: from each anchor, jump to
/// the farthest later vertex found in straight line of sight on `nav`.
pub fn smooth_path(nav: &NavGrid, path: &[Vec2]) -> Vec<Vec2> {
    if path.len() <= 2 {
        return path.to_vec();
    }
    let mut out = vec![path[0]];
    let mut anchor = 0;
    while anchor + 1 < path.len() {
        // Gallop then bisect for the farthest vertex in sight (visibility
        // along a descent path is nearly monotone; every jump is checked).
        let last = path.len() - 1;
        let (mut ok, mut step) = (anchor + 1, 1);
        let mut bad = None;
        while ok < last {
            let j = (ok + step).min(last);
            if nav.segment_clear(path[anchor], path[j], false) {
                ok = j;
                step *= 2;
            } else {
                bad = Some(j);
                break;
            }
        }
        if let Some(mut hi) = bad {
            while hi - ok > 1 {
                let mid = (ok + hi) / 2;
                if nav.segment_clear(path[anchor], path[mid], false) {
                    ok = mid;
                } else {
                    hi = mid;
                }
            }
        }
        let next = ok;
        out.push(path[next]);
        anchor = next;
    }
    out
}

/// Why a [`NavGrid::drive`] ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriveEnd {
    /// The follower chose STOP (the last action).
    Stop,
    /// The field has no distance at the pose (off the grid's component).
    Stuck,
    /// The last action, a forward move, was blocked.
    Collided,
    /// `max_actions` actions were taken without STOP.
    Limit,
}

/// The actions of a [`NavGrid::drive`], why it ended and the final pose.
#[derive(Clone, Debug, PartialEq)]
pub struct Drive {
    /// The actions taken, in order (STOP last when `end` is [`DriveEnd::Stop`]).
    pub actions: Vec<Action>,
    /// Why the drive ended.
    pub end: DriveEnd,
    /// The pose after the last action.
    pub pose: Pose2,
}

/// Parameters of the path follower of [`NavGrid::next_action_in_field`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FollowerParams {
    /// Forward step, metres.
    pub forward_step: f32,
    /// Turn angle, radians.
    pub turn_angle: f32,
    /// Stop once the geodesic distance to the goal is at most this, metres.
    pub stop_distance: f32,
}

impl FollowerParams {
    /// The follower for an agent: its step and turn, and the given stop
    /// distance.
    pub fn from_agent(cfg: &AgentConfig, stop_distance: f32) -> Self {
        Self {
            forward_step: cfg.forward_step,
            turn_angle: cfg.turn_angle,
            stop_distance,
        }
    }
}

impl DistanceField {
    /// The distance of a cell, `None` if unreachable or outside.
    pub fn at_cell(&self, row: i64, col: i64) -> Option<f32> {
        self.dist.get(row, col).copied().filter(|d| d.is_finite())
    }

    /// Geodesic distance from world point `p`: the minimum over reachable
    /// cells of the 3x3 block around `p`'s cell of `field + |p - centre|`;
    /// if none is reachable, `p` is snapped to the nearest navigable cell
    /// within [`SNAP_RADIUS`]. `None` if unreachable.
    pub fn distance_to(&self, nav: &NavGrid, p: Vec2) -> Option<f32> {
        let (r0, c0) = self.spec.world_to_cell(p);
        let mut best = f32::INFINITY;
        if nav.is_navigable_cell(r0, c0) {
            for r in r0 - 1..=r0 + 1 {
                for c in c0 - 1..=c0 + 1 {
                    if let Some(d) = self.at_cell(r, c) {
                        best = best.min(d + self.spec.cell_center(r, c).distance(p));
                    }
                }
            }
        }
        if best.is_finite() {
            return Some(best);
        }
        let (r, c) = nav.snap(p, SNAP_RADIUS)?;
        self.at_cell(r as i64, c as i64)
            .map(|d| d + nav.cell_center((r, c)).distance(p))
    }

    /// Geodesic distance from `p` to the nearest source, refined: the
    /// length of the string-pulled descent path from `p`, never more than
    /// [`DistanceField::distance_to`]. `None` if unreachable.
    pub fn geodesic_from(&self, nav: &NavGrid, p: Vec2) -> Option<f32> {
        let raw = self.distance_to(nav, p)?;
        let path = self.shortest_path_from(nav, p)?;
        Some(path_length(&path).min(raw))
    }

    /// The shortest path from `p` to the nearest source point: the descent
    /// path ([`DistanceField::path_from`]) finished at the source point
    /// nearest its last cell, then string-pulled ([`smooth_path`]).
    pub fn shortest_path_from(&self, nav: &NavGrid, p: Vec2) -> Option<Vec<Vec2>> {
        let mut path = self.path_from(nav, p)?;
        let end = *path.last().expect("non-empty path");
        if let Some(&s) = self
            .sources
            .iter()
            .min_by(|a, b| a.distance_squared(end).total_cmp(&b.distance_squared(end)))
        {
            path.push(s);
        }
        Some(smooth_path(nav, &path))
    }

    /// The descent path from `p` to the nearest source: `p`, then cell
    /// centres along steepest descent (the neighbour minimising field +
    /// move length), ending at a source cell. `None` if unreachable.
    pub fn path_from(&self, nav: &NavGrid, p: Vec2) -> Option<Vec<Vec2>> {
        let (mut r, mut c) = nav.snap(p, SNAP_RADIUS)?;
        let cols = self.spec.cols;
        let mut cur = self.dist[(r, c)];
        if !cur.is_finite() {
            return None;
        }
        let mut path = vec![p];
        path.push(nav.cell_center((r, c)));
        let s = self.spec.cell;
        loop {
            let mut best: Option<(usize, f32)> = None;
            for m in &nav.stencil {
                if let Some(j) = nav.move_allowed(r, c, m) {
                    let dj = self.dist.data[j];
                    if dj < cur {
                        let score = dj + m.len * s;
                        if best.is_none_or(|(_, b)| score < b) {
                            best = Some((j, score));
                        }
                    }
                }
            }
            match best {
                Some((j, _)) => {
                    r = j / cols;
                    c = j % cols;
                    cur = self.dist.data[j];
                    path.push(nav.cell_center((r, c)));
                }
                None => break,
            }
        }
        Some(path)
    }
}

/// Length of a polyline, metres.
pub fn path_length(path: &[Vec2]) -> f32 {
    path.windows(2).map(|w| w[0].distance(w[1])).sum()
}

fn label_components(nav: &Grid<bool>) -> (Grid<u32>, Vec<usize>) {
    let (rows, cols) = (nav.rows, nav.cols);
    let mut comp = Grid::new(rows, cols, NO_COMPONENT);
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for start in 0..rows * cols {
        if !nav.data[start] || comp.data[start] != NO_COMPONENT {
            continue;
        }
        let id = sizes.len() as u32;
        let mut size = 0;
        comp.data[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            size += 1;
            let (r, c) = (i / cols, i % cols);
            let mut visit = |j: usize| {
                if nav.data[j] && comp.data[j] == NO_COMPONENT {
                    comp.data[j] = id;
                    stack.push(j);
                }
            };
            if r > 0 {
                visit(i - cols);
            }
            if r + 1 < rows {
                visit(i + cols);
            }
            if c > 0 {
                visit(i - 1);
            }
            if c + 1 < cols {
                visit(i + 1);
            }
        }
        sizes.push(size);
    }
    (comp, sizes)
}

/// The [`Oracle`] of a scene and episode: the true navigable grid, the
/// episode's goal view points (with their precomputed distance field) and
/// the success distance.
#[derive(Debug)]
pub struct SceneOracle {
    nav: NavGrid,
    goals: Vec<Vec2>,
    goal_field: DistanceField,
    follower: FollowerParams,
    success_distance: f32,
    // Distance field toward the last `shortest_path_action` goal.
    cache: Mutex<Option<(Vec2, DistanceField)>>,
}

impl SceneOracle {
    /// An oracle for `goals` (the episode's view points) on `nav`, with the
    /// agent's motion for the path follower and success distance
    /// [`SUCCESS_DISTANCE`].
    pub fn new(nav: NavGrid, goals: Vec<Vec2>, cfg: &AgentConfig) -> Self {
        Self::with_success_distance(nav, goals, cfg, SUCCESS_DISTANCE)
    }

    /// As [`SceneOracle::new`] with an explicit success distance.
    pub fn with_success_distance(
        nav: NavGrid,
        goals: Vec<Vec2>,
        cfg: &AgentConfig,
        success_distance: f32,
    ) -> Self {
        let goal_field = nav.distance_field(&goals);
        Self {
            follower: FollowerParams::from_agent(cfg, success_distance),
            nav,
            goals,
            goal_field,
            success_distance,
            cache: Mutex::new(None),
        }
    }

    /// The navigable grid.
    pub fn nav(&self) -> &NavGrid {
        &self.nav
    }

    /// The goal view points.
    pub fn goals(&self) -> &[Vec2] {
        &self.goals
    }

    /// The distance field to the goal view points.
    pub fn goal_field(&self) -> &DistanceField {
        &self.goal_field
    }
}

impl Oracle for SceneOracle {
    fn distance_to_goal(&self, p: Vec2) -> Option<f32> {
        self.goal_field.geodesic_from(&self.nav, p)
    }

    fn geodesic(&self, from: Vec2, to: Vec2) -> Option<f32> {
        self.nav.geodesic(from, to)
    }

    fn shortest_path_action(&self, pose: &Pose2, goal: Vec2) -> Option<Action> {
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if cache.as_ref().is_none_or(|(g, _)| *g != goal) {
            *cache = Some((goal, self.nav.distance_field(&[goal])));
        }
        let (_, field) = cache.as_ref().expect("cache filled above");
        self.nav.next_action_in_field(field, pose, &self.follower)
    }

    fn success_distance(&self) -> f32 {
        self.success_distance
    }
}
