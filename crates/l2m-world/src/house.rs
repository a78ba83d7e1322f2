//! Procedural house generation.
//!
//! [`generate_house`] turns a name, a seed and a [`HouseConfig`] into a
//! single-floor [`Scene`]:
//!
//! 1. **Floor plan.** Houses with at least [`HouseConfig::hallway_min_rooms`]
//!    rooms get a straight hallway with a row of rooms on each side; smaller
//!    houses are a binary space partition of a rectangle. Plans are laid out
//!    on a 5 cm lattice of wall centre lines; every room interior is
//!    [`HouseConfig::min_room_size`] to [`HouseConfig::max_room_size`] on a
//!    side (hallways are [`HouseConfig::hallway_width`] wide). A plan is
//!    retried until its rooms can all be joined by doors, with a grid of
//!    4 m rooms as the last resort.
//! 2. **Rooms and doors.** The living room takes the largest room, bathrooms
//!    the smallest; doors are a random spanning tree of the rooms that share
//!    enough wall (bathrooms preferably leaves, the hallway preferably the
//!    hub) plus a few extra doors. Walls are `structure` boxes
//!    ([`crate::scene::wall_boxes`]) with gaps at doors; each door gets a
//!    `door` frame (two jambs and a lintel above [`HouseConfig::door_height`]).
//!    Every house has a living room, a bedroom and a bathroom; houses with
//!    four or more non-hallway rooms also get a kitchen, and in smaller ones
//!    the living room gets a kitchenette (a counter run). Extra rooms are
//!    bedrooms, offices, a dining room or a second bathroom.
//! 3. **Furniture.** Each room kind has a recipe of spatially structured
//!    groups placed against walls, in corners or in the middle: chairs around
//!    tables, a bed with pillows and nightstands, a sofa with cushions facing
//!    a TV on a stand, a toilet beside a sink, a bathtub or shower, kitchen
//!    counter runs with cabinets and appliances, plants in corners, a
//!    fireplace on a living-room wall, pictures and towels on walls. Objects
//!    are several boxes (tops, legs, seats, backs), so depth sees under
//!    tables and chairs. A group is kept only if it stays clear of door
//!    approaches (1 m deep) and other objects and, on a 5 cm grid, every
//!    door of the room stays connected through passages at least
//!    [`HouseConfig::clearance`] wide, no pocket larger than 0.3 m² of floor
//!    reachable by the agent's disc is cut off, and at least 40 % of the
//!    room's agent-reachable floor remains. Door approaches stay clear, so
//!    the rooms remain mutually reachable through their doors. Essential
//!    objects have fallbacks (a loveseat, a single bed, a breakfast table
//!    against a wall, a smaller fireplace) so that small rooms still get
//!    them.
//!
//! Everything is drawn from [`l2m_core::Rng`] streams derived from the seed
//! (one for the plan, one per room), so `(name, seed, config)` always gives
//! the same scene.

use glam::{Vec2, Vec3};
use l2m_core::{Rng, SemanticClass as C};
use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use crate::scene::{
    Door, Instance, Room, RoomKind, SCENE_FORMAT_VERSION, Scene, Solid, wall_boxes,
};

mod plan;
pub mod v2;

/// Parameters of the house generator. The defaults give houses of 3 to 10
/// rooms that fit in about 25 m x 25 m.
#[derive(Clone, Debug, PartialEq)]
pub struct HouseConfig {
    /// Fewest rooms (hallway included), at least 3.
    pub min_rooms: usize,
    /// Most rooms, at most 10.
    pub max_rooms: usize,
    /// Wall thickness, metres.
    pub wall_thickness: f32,
    /// Ceiling (and wall) height, metres.
    pub ceiling_height: f32,
    /// Clear width range of door openings `[min, max]`, metres.
    pub door_width: [f32; 2],
    /// Height of door openings (bottom of the lintel), metres.
    pub door_height: f32,
    /// Width of each door-frame jamb along the wall, metres.
    pub door_frame: f32,
    /// Smallest room interior side, metres.
    pub min_room_size: f32,
    /// Largest room interior side, metres.
    pub max_room_size: f32,
    /// Hallway interior width range `[min, max]`, metres.
    pub hallway_width: [f32; 2],
    /// Houses with at least this many rooms get a hallway.
    pub hallway_min_rooms: usize,
    /// Radius of the agent's cylinder, metres.
    pub agent_radius: f32,
    /// Height of the agent; solids starting below it are obstacles, metres.
    pub agent_height: f32,
    /// Narrowest passage furniture may leave between doors, metres.
    pub clearance: f32,
}

impl Default for HouseConfig {
    fn default() -> Self {
        Self {
            min_rooms: 3,
            max_rooms: 10,
            wall_thickness: 0.12,
            ceiling_height: 2.6,
            door_width: [0.9, 1.0],
            door_height: 2.1,
            door_frame: 0.05,
            min_room_size: 2.5,
            max_room_size: 6.0,
            hallway_width: [1.2, 1.6],
            hallway_min_rooms: 5,
            agent_radius: 0.18,
            agent_height: 1.5,
            clearance: 0.6,
        }
    }
}

/// An impossible [`HouseConfig`].
#[derive(Debug, thiserror::Error)]
#[error("house config: field `{field}`: {message}")]
pub struct HouseConfigError {
    /// The field.
    pub field: &'static str,
    /// What was expected.
    pub message: String,
}

impl HouseConfig {
    /// Checks that the values can produce a house.
    pub fn validate(&self) -> Result<(), HouseConfigError> {
        let bad = |field, message: String| Err(HouseConfigError { field, message });
        if !(3..=10).contains(&self.min_rooms)
            || self.max_rooms > 10
            || self.min_rooms > self.max_rooms
        {
            return bad(
                "min_rooms",
                format!(
                    "need 3 <= min_rooms <= max_rooms <= 10, got {}..={}",
                    self.min_rooms, self.max_rooms
                ),
            );
        }
        let pos = [
            ("wall_thickness", self.wall_thickness),
            ("ceiling_height", self.ceiling_height),
            ("door_height", self.door_height),
            ("door_frame", self.door_frame),
            ("agent_radius", self.agent_radius),
            ("agent_height", self.agent_height),
            ("clearance", self.clearance),
        ];
        for (f, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, format!("must be finite and positive, got {v}"));
            }
        }
        if self.wall_thickness > 0.5 {
            return bad(
                "wall_thickness",
                format!("must be at most 0.5 m, got {}", self.wall_thickness),
            );
        }
        if self.door_height >= self.ceiling_height {
            return bad(
                "door_height",
                format!(
                    "must be below ceiling_height {}, got {}",
                    self.ceiling_height, self.door_height
                ),
            );
        }
        let [dw0, dw1] = self.door_width;
        if !(dw0.is_finite()
            && dw1.is_finite()
            && dw0 >= 2.0 * self.agent_radius + 0.1
            && dw0 <= dw1
            && dw1 <= 1.6)
        {
            return bad(
                "door_width",
                format!(
                    "need {} <= min <= max <= 1.6 m, got [{dw0}, {dw1}]",
                    2.0 * self.agent_radius + 0.1
                ),
            );
        }
        if !(self.min_room_size >= 2.5 && self.min_room_size <= self.max_room_size / 2.0 + 0.5) {
            return bad(
                "min_room_size",
                format!(
                    "need 2.5 <= min_room_size <= max_room_size / 2 + 0.5, got {} and {}",
                    self.min_room_size, self.max_room_size
                ),
            );
        }
        if !(self.max_room_size.is_finite() && self.max_room_size <= 12.0) {
            return bad(
                "max_room_size",
                format!("must be at most 12 m, got {}", self.max_room_size),
            );
        }
        let [hw0, hw1] = self.hallway_width;
        if !(hw0.is_finite()
            && hw1.is_finite()
            && hw0 >= self.clearance + 0.3
            && hw0 <= hw1
            && hw1 < self.min_room_size)
        {
            return bad(
                "hallway_width",
                format!("need clearance + 0.3 <= min <= max < min_room_size, got [{hw0}, {hw1}]"),
            );
        }
        if self.clearance < 2.0 * self.agent_radius {
            return bad(
                "clearance",
                format!(
                    "must be at least the agent's diameter {}, got {}",
                    2.0 * self.agent_radius,
                    self.clearance
                ),
            );
        }
        Ok(())
    }
}

/// Generates a house, or says why the configuration is impossible.
pub fn try_generate_house(
    name: &str,
    seed: u64,
    cfg: &HouseConfig,
) -> Result<Scene, HouseConfigError> {
    cfg.validate()?;
    Ok(build_house(name, seed, cfg))
}

/// Generates the house for `(name, seed, cfg)`; the same arguments always
/// give the same scene.
///
/// # Panics
/// If `cfg` is invalid ([`HouseConfig::validate`]); see
/// [`try_generate_house`] for an error instead.
pub fn generate_house(name: &str, seed: u64, cfg: &HouseConfig) -> Scene {
    match try_generate_house(name, seed, cfg) {
        Ok(s) => s,
        Err(e) => panic!("generate_house: {e}"),
    }
}

// ---------------------------------------------------------------------------
// Floor plan
// ---------------------------------------------------------------------------

/// Lattice step of wall centre lines, metres.
const U: f32 = 0.05;

/// A room's rectangle in lattice units, on wall centre lines.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Piece {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl Piece {
    fn w(&self) -> i32 {
        self.x1 - self.x0
    }
    fn h(&self) -> i32 {
        self.y1 - self.y0
    }
    fn area(&self) -> i64 {
        self.w() as i64 * self.h() as i64
    }
}

struct Plan {
    pieces: Vec<Piece>,
    hallway: Option<usize>,
}

fn units(m: f32) -> i32 {
    (m / U).round() as i32
}

struct Limits {
    min_c: i32,
    max_c: i32,
}

fn limits(cfg: &HouseConfig) -> Limits {
    let t = cfg.wall_thickness;
    Limits {
        min_c: ((cfg.min_room_size + t) / U - 1e-3).ceil() as i32,
        max_c: ((cfg.max_room_size + t) / U + 1e-3).floor() as i32,
    }
}

fn bsp_plan(rng: &mut Rng, n: usize, lim: &Limits) -> Option<Plan> {
    let area = n as f32 * rng.range_f32(11.0, 19.0);
    let aspect = rng.range_f32(1.0, 1.6);
    let w = (area * aspect).sqrt();
    let h = area / w;
    let mut pieces = vec![Piece {
        x0: 0,
        y0: 0,
        x1: units(w).max(lim.min_c),
        y1: units(h).max(lim.min_c),
    }];
    while pieces.len() < n {
        let mut best: Option<usize> = None;
        for (i, p) in pieces.iter().enumerate() {
            if p.w().max(p.h()) >= 2 * lim.min_c && best.is_none_or(|b| p.area() > pieces[b].area())
            {
                best = Some(i);
            }
        }
        let i = best?;
        let p = pieces[i];
        let along_x = if p.w() >= 2 * lim.min_c && p.h() >= 2 * lim.min_c {
            p.w() >= p.h()
        } else {
            p.w() >= 2 * lim.min_c
        };
        let (lo, hi) = if along_x { (p.x0, p.x1) } else { (p.y0, p.y1) };
        let len = hi - lo;
        let cut = (lo + (len as f32 * rng.range_f32(0.38, 0.62)).round() as i32)
            .clamp(lo + lim.min_c, hi - lim.min_c);
        let (a, b) = if along_x {
            (Piece { x1: cut, ..p }, Piece { x0: cut, ..p })
        } else {
            (Piece { y1: cut, ..p }, Piece { y0: cut, ..p })
        };
        pieces[i] = a;
        pieces.push(b);
    }
    Some(Plan {
        pieces,
        hallway: None,
    })
}

fn row_of_pieces(rng: &mut Rng, k: usize, len: i32, y0: i32, y1: i32) -> Vec<Piece> {
    let weights: Vec<f32> = (0..k).map(|_| rng.range_f32(0.8, 1.25)).collect();
    let total: f32 = weights.iter().sum();
    let mut acc = 0.0;
    let mut x = 0;
    let mut out = Vec::with_capacity(k);
    for (i, w) in weights.iter().enumerate() {
        acc += w;
        let x1 = if i + 1 == k {
            len
        } else {
            (len as f32 * acc / total).round() as i32
        };
        out.push(Piece { x0: x, y0, x1, y1 });
        x = x1;
    }
    out
}

fn hallway_plan(rng: &mut Rng, n: usize, cfg: &HouseConfig, lim: &Limits) -> Option<Plan> {
    let t = cfg.wall_thickness;
    let m = n - 1;
    let k1 = m.div_ceil(2);
    let k2 = m / 2;
    let hw = units(rng.range_f32(cfg.hallway_width[0], cfg.hallway_width[1]) + t);
    let depth = |rng: &mut Rng| {
        units(
            rng.range_f32(3.0, 5.0)
                .clamp(cfg.min_room_size, cfg.max_room_size)
                + t,
        )
        .clamp(lim.min_c, lim.max_c)
    };
    let d1 = depth(rng);
    let d2 = depth(rng);
    let len = units(k1 as f32 * rng.range_f32(3.0, 4.4) + t);
    let mut pieces = vec![Piece {
        x0: 0,
        y0: d2,
        x1: len,
        y1: d2 + hw,
    }];
    pieces.extend(row_of_pieces(rng, k2, len, 0, d2));
    pieces.extend(row_of_pieces(rng, k1, len, d2 + hw, d2 + hw + d1));
    if rng.chance(0.5) {
        for p in &mut pieces {
            *p = Piece {
                x0: p.y0,
                y0: p.x0,
                x1: p.y1,
                y1: p.x1,
            };
        }
    }
    Some(Plan {
        pieces,
        hallway: Some(0),
    })
}

fn grid_plan(n: usize, lim: &Limits) -> Plan {
    let side = units(4.0).clamp(lim.min_c, lim.max_c);
    let cols = (n as f32).sqrt().ceil() as usize;
    let pieces = (0..n)
        .map(|i| {
            let (r, c) = ((i / cols) as i32, (i % cols) as i32);
            Piece {
                x0: c * side,
                y0: r * side,
                x1: (c + 1) * side,
                y1: (r + 1) * side,
            }
        })
        .collect();
    Plan {
        pieces,
        hallway: None,
    }
}

fn plan_ok(plan: &Plan, lim: &Limits) -> bool {
    plan.pieces.iter().enumerate().all(|(i, p)| {
        let (a, b) = (p.w().min(p.h()), p.w().max(p.h()));
        if Some(i) == plan.hallway {
            a >= 1 && b >= lim.min_c
        } else {
            a >= lim.min_c && b <= lim.max_c
        }
    })
}

/// A possible door between two pieces: the shared wall line and the overlap.
#[derive(Clone, Copy, Debug)]
struct Slot {
    a: usize,
    b: usize,
    /// The shared line is vertical (`x = line`).
    vertical: bool,
    line: f32,
    lo: f32,
    hi: f32,
}

fn slots(pieces: &[Piece], need: f32) -> Vec<Slot> {
    let mut out = Vec::new();
    for a in 0..pieces.len() {
        for b in a + 1..pieces.len() {
            let (p, q) = (pieces[a], pieces[b]);
            let mut push = |vertical: bool, line: i32, lo: i32, hi: i32| {
                if (hi - lo) as f32 * U >= need {
                    out.push(Slot {
                        a,
                        b,
                        vertical,
                        line: line as f32 * U,
                        lo: lo as f32 * U,
                        hi: hi as f32 * U,
                    });
                }
            };
            if p.x1 == q.x0 || q.x1 == p.x0 {
                let line = if p.x1 == q.x0 { p.x1 } else { p.x0 };
                push(true, line, p.y0.max(q.y0), p.y1.min(q.y1));
            }
            if p.y1 == q.y0 || q.y1 == p.y0 {
                let line = if p.y1 == q.y0 { p.y1 } else { p.y0 };
                push(false, line, p.x0.max(q.x0), p.x1.min(q.x1));
            }
        }
    }
    out
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

fn assign_kinds(rng: &mut Rng, plan: &Plan) -> (Vec<RoomKind>, bool) {
    let n = plan.pieces.len();
    let others: Vec<usize> = (0..n).filter(|&i| Some(i) != plan.hallway).collect();
    let m = others.len();
    let mut kinds = if m <= 3 {
        vec![RoomKind::LivingRoom, RoomKind::Bedroom, RoomKind::Bathroom]
    } else {
        vec![
            RoomKind::LivingRoom,
            RoomKind::Kitchen,
            RoomKind::Bedroom,
            RoomKind::Bathroom,
        ]
    };
    kinds.truncate(m.max(1));
    while kinds.len() < m {
        let count = |k: RoomKind, ks: &[RoomKind]| ks.iter().filter(|&&x| x == k).count();
        let options = [
            (RoomKind::Bedroom, 3.0, 3),
            (RoomKind::Office, 2.0, 2),
            (RoomKind::DiningRoom, 2.0, 1),
            (RoomKind::Bathroom, 1.5, 2),
        ];
        let avail: Vec<(RoomKind, f32)> = options
            .iter()
            .filter(|(k, _, cap)| count(*k, &kinds) < *cap)
            .map(|&(k, w, _)| (k, w))
            .collect();
        let total: f32 = avail.iter().map(|a| a.1).sum();
        let mut x = rng.f32() * total;
        let mut pick = avail.last().map_or(RoomKind::Bedroom, |a| a.0);
        for &(k, w) in &avail {
            if x < w {
                pick = k;
                break;
            }
            x -= w;
        }
        kinds.push(pick);
    }
    // Largest piece: living room; smallest: bathrooms; the rest shuffled.
    let mut by_area = others.clone();
    by_area.sort_by_key(|&i| std::cmp::Reverse(plan.pieces[i].area()));
    let mut out = vec![RoomKind::Hallway; n];
    let baths = kinds.iter().filter(|&&k| k == RoomKind::Bathroom).count();
    let mut rest: Vec<RoomKind> = kinds
        .iter()
        .copied()
        .filter(|&k| k != RoomKind::Bathroom && k != RoomKind::LivingRoom)
        .collect();
    rng.shuffle(&mut rest);
    out[by_area[0]] = RoomKind::LivingRoom;
    for j in 0..baths {
        out[by_area[m - 1 - j]] = RoomKind::Bathroom;
    }
    for (j, k) in rest.into_iter().enumerate() {
        out[by_area[1 + j]] = k;
    }
    (out, m <= 3)
}

struct Layout {
    pieces: Vec<Piece>,
    kinds: Vec<RoomKind>,
    kitchenette: bool,
    doors: Vec<(Slot, f32, f32)>,
}

fn make_layout(rng: &mut Rng, n: usize, cfg: &HouseConfig) -> Layout {
    let lim = limits(cfg);
    let t = cfg.wall_thickness;
    let margin = t / 2.0 + 0.15;
    let need = cfg.door_width[1] + 2.0 * cfg.door_frame + 2.0 * margin;
    for attempt in 0..=200 {
        let plan = if attempt == 200 {
            grid_plan(n, &lim)
        } else if n >= cfg.hallway_min_rooms {
            match hallway_plan(rng, n, cfg, &lim) {
                Some(p) => p,
                None => continue,
            }
        } else {
            match bsp_plan(rng, n, &lim) {
                Some(p) => p,
                None => continue,
            }
        };
        if attempt < 200 && !plan_ok(&plan, &lim) {
            continue;
        }
        let (kinds, kitchenette) = assign_kinds(rng, &plan);
        let cand = slots(&plan.pieces, need);
        let bath = |i: usize| kinds[i] == RoomKind::Bathroom;
        let hall = |i: usize| kinds[i] == RoomKind::Hallway;
        let mut weighted: Vec<(f32, usize)> = cand
            .iter()
            .enumerate()
            .map(|(e, s)| {
                let mut w = rng.f32();
                if bath(s.a) || bath(s.b) {
                    w += 2.0;
                }
                if hall(s.a) || hall(s.b) {
                    w -= 1.0;
                }
                (w, e)
            })
            .collect();
        weighted.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let mut parent: Vec<usize> = (0..n).collect();
        let mut chosen = vec![false; cand.len()];
        let mut joined = 0;
        for &(_, e) in &weighted {
            let (ra, rb) = (find(&mut parent, cand[e].a), find(&mut parent, cand[e].b));
            if ra != rb {
                parent[ra] = rb;
                chosen[e] = true;
                joined += 1;
            }
        }
        if joined + 1 != n {
            continue;
        }
        for (e, s) in cand.iter().enumerate() {
            if !chosen[e] && !bath(s.a) && !bath(s.b) && rng.chance(0.2) {
                chosen[e] = true;
            }
        }
        let mut doors = Vec::new();
        for (e, s) in cand.iter().enumerate() {
            if !chosen[e] {
                continue;
            }
            let w = rng.range_f32(cfg.door_width[0], cfg.door_width[1]);
            let half = w / 2.0 + cfg.door_frame + margin;
            let c = rng.range_f32(s.lo + half, (s.hi - half).max(s.lo + half + 1e-4));
            doors.push((*s, c, w));
        }
        return Layout {
            pieces: plan.pieces,
            kinds,
            kitchenette,
            doors,
        };
    }
    unreachable!("the grid plan always joins its rooms")
}

// ---------------------------------------------------------------------------
// Object templates (local frame: +y is the front, the back is at -y, z up)
// ---------------------------------------------------------------------------

#[derive(Clone, Copy, Debug)]
struct LBox {
    c: Vec3,
    h: Vec3,
    yaw: f32,
}

/// A box from its centre `(x, y)`, half sizes `(hx, hy)` and z range.
fn lb(x: f32, y: f32, hx: f32, hy: f32, z0: f32, z1: f32) -> LBox {
    LBox {
        c: Vec3::new(x, y, (z0 + z1) / 2.0),
        h: Vec3::new(hx, hy, (z1 - z0) / 2.0),
        yaw: 0.0,
    }
}

/// One object instance: boxes of one class.
#[derive(Clone, Debug)]
struct Part {
    class: C,
    boxes: Vec<LBox>,
}

/// Objects placed as a unit, plus keep-out boxes that only reserve space.
#[derive(Clone, Debug, Default)]
struct Group {
    parts: Vec<Part>,
    keep: Vec<LBox>,
}

fn rot(v: Vec2, yaw: f32) -> Vec2 {
    let (s, c) = yaw.sin_cos();
    Vec2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

fn xform(b: &LBox, off: Vec2, yaw: f32) -> LBox {
    let p = rot(b.c.truncate(), yaw) + off;
    LBox {
        c: Vec3::new(p.x, p.y, b.c.z),
        h: b.h,
        yaw: b.yaw + yaw,
    }
}

impl Group {
    fn one(class: C, boxes: Vec<LBox>) -> Self {
        Self {
            parts: vec![Part { class, boxes }],
            keep: Vec::new(),
        }
    }
    fn add(mut self, other: Group, off: Vec2, yaw: f32) -> Self {
        for p in other.parts {
            self.parts.push(Part {
                class: p.class,
                boxes: p.boxes.iter().map(|b| xform(b, off, yaw)).collect(),
            });
        }
        self.keep
            .extend(other.keep.iter().map(|b| xform(b, off, yaw)));
        self
    }
    fn keep(mut self, b: LBox) -> Self {
        self.keep.push(b);
        self
    }
    /// Footprint bounds of the solid boxes in the local frame.
    fn bounds(&self) -> (Vec2, Vec2) {
        let mut lo = Vec2::splat(f32::INFINITY);
        let mut hi = Vec2::splat(f32::NEG_INFINITY);
        for p in &self.parts {
            for b in &p.boxes {
                for c in corners(b.c.truncate(), b.h.truncate(), b.yaw) {
                    lo = lo.min(c);
                    hi = hi.max(c);
                }
            }
        }
        (lo, hi)
    }
}

fn corners(c: Vec2, h: Vec2, yaw: f32) -> [Vec2; 4] {
    let ax = rot(Vec2::X, yaw) * h.x;
    let ay = rot(Vec2::Y, yaw) * h.y;
    [c - ax - ay, c + ax - ay, c + ax + ay, c - ax + ay]
}

fn legs4(hx: f32, hy: f32, inset: f32, leg: f32, z1: f32) -> Vec<LBox> {
    let mut v = Vec::new();
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            v.push(lb(sx * (hx - inset), sy * (hy - inset), leg, leg, 0.0, z1));
        }
    }
    v
}

fn table(w: f32, d: f32, h: f32) -> Group {
    let mut b = vec![lb(0.0, 0.0, w / 2.0, d / 2.0, h - 0.04, h)];
    b.extend(legs4(w / 2.0, d / 2.0, 0.06, 0.025, h - 0.04));
    Group::one(C::Table, b)
}

fn chair() -> Group {
    let mut b = vec![lb(0.0, 0.0, 0.22, 0.22, 0.41, 0.46)];
    b.extend(legs4(0.22, 0.22, 0.03, 0.02, 0.41));
    b.push(lb(0.0, -0.2, 0.22, 0.02, 0.46, 0.92));
    Group::one(C::Chair, b)
}

fn office_chair() -> Group {
    Group::one(
        C::Chair,
        vec![
            lb(0.0, 0.0, 0.3, 0.3, 0.0, 0.06),
            lb(0.0, 0.0, 0.03, 0.03, 0.06, 0.44),
            lb(0.0, 0.0, 0.24, 0.24, 0.44, 0.5),
            lb(0.0, -0.22, 0.22, 0.025, 0.55, 1.05),
        ],
    )
}

fn stool() -> Group {
    let mut b = vec![lb(0.0, 0.0, 0.18, 0.18, 0.62, 0.66)];
    b.extend(legs4(0.18, 0.18, 0.02, 0.018, 0.62));
    Group::one(C::Stool, b)
}

fn armchair() -> Group {
    Group::one(
        C::Chair,
        vec![
            lb(0.0, 0.05, 0.3, 0.33, 0.08, 0.42),
            lb(0.0, -0.32, 0.4, 0.08, 0.08, 0.85),
            lb(-0.35, 0.0, 0.05, 0.4, 0.08, 0.62),
            lb(0.35, 0.0, 0.05, 0.4, 0.08, 0.62),
            lb(-0.33, -0.33, 0.04, 0.04, 0.0, 0.08),
            lb(0.33, -0.33, 0.04, 0.04, 0.0, 0.08),
            lb(-0.33, 0.33, 0.04, 0.04, 0.0, 0.08),
            lb(0.33, 0.33, 0.04, 0.04, 0.0, 0.08),
        ],
    )
}

fn cushion_upright(x: f32, y: f32, z0: f32) -> Group {
    Group::one(C::Cushion, vec![lb(x, y, 0.2, 0.07, z0, z0 + 0.38)])
}

fn sofa(rng: &mut Rng) -> Group {
    let w = rng.range_f32(1.8, 2.3);
    sofa_with(w)
}

/// A sofa `w` wide with cushions leaning on its back.
fn sofa_with(w: f32) -> Group {
    let d = 0.9;
    let (hw, hd) = (w / 2.0, d / 2.0);
    let mut b = vec![
        lb(0.0, 0.1, hw - 0.2, hd - 0.1, 0.1, 0.42),
        lb(0.0, -hd + 0.1, hw, 0.1, 0.1, 0.88),
        lb(-hw + 0.1, 0.1, 0.1, hd - 0.1, 0.1, 0.62),
        lb(hw - 0.1, 0.1, 0.1, hd - 0.1, 0.1, 0.62),
    ];
    b.extend(legs4(hw, hd, 0.06, 0.03, 0.1));
    let mut g = Group::one(C::Sofa, b);
    let seat = w - 0.4;
    let n = if seat > 1.7 { 3 } else { 2 };
    for i in 0..n {
        let x = -seat / 2.0 + seat * (i as f32 + 0.5) / n as f32;
        g = g.add(cushion_upright(x, -hd + 0.28, 0.42), Vec2::ZERO, 0.0);
    }
    g
}

fn bed(rng: &mut Rng) -> (Group, f32) {
    let w = if rng.chance(0.65) {
        rng.range_f32(1.4, 1.8)
    } else {
        rng.range_f32(0.9, 1.0)
    };
    (bed_with(rng, w), w)
}

/// A bed `w` wide with pillows (and sometimes clothes) on it.
fn bed_with(rng: &mut Rng, w: f32) -> Group {
    let l = 2.05;
    let (hw, hl) = (w / 2.0, l / 2.0);
    let mut b = vec![
        lb(0.0, 0.02, hw, hl - 0.02, 0.08, 0.32),
        lb(0.0, 0.03, hw - 0.02, hl - 0.06, 0.32, 0.55),
        lb(0.0, -hl + 0.03, hw + 0.03, 0.03, 0.0, 1.05),
    ];
    b.extend(legs4(hw, hl, 0.06, 0.04, 0.08));
    let mut g = Group::one(C::Bed, b);
    let pillows = if w > 1.2 { 2 } else { 1 };
    for i in 0..pillows {
        let x = if pillows == 1 {
            0.0
        } else {
            (i as f32 - 0.5) * (w / 2.0)
        };
        g = g.add(
            Group::one(C::Cushion, vec![lb(x, -hl + 0.3, 0.25, 0.16, 0.55, 0.67)]),
            Vec2::ZERO,
            0.0,
        );
    }
    if rng.chance(0.35) {
        g = g.add(
            Group::one(C::Clothes, vec![lb(0.1, hl - 0.35, 0.22, 0.16, 0.55, 0.62)]),
            Vec2::ZERO,
            0.0,
        );
    }
    g
}

fn box_furniture(class: C, w: f32, d: f32, h: f32, plinth: f32) -> Group {
    let mut b = vec![lb(0.0, 0.0, w / 2.0, d / 2.0, plinth, h)];
    if plinth > 0.0 {
        b.push(lb(0.0, 0.02, w / 2.0 - 0.03, d / 2.0 - 0.03, 0.0, plinth));
    }
    Group::one(class, b)
}

fn lamp(h: f32, z0: f32) -> Group {
    Group::one(
        C::Other,
        vec![
            lb(0.0, 0.0, 0.08, 0.08, z0, z0 + 0.03),
            lb(0.0, 0.0, 0.015, 0.015, z0 + 0.03, z0 + h - 0.25),
            lb(0.0, 0.0, 0.15, 0.15, z0 + h - 0.25, z0 + h),
        ],
    )
}

fn nightstand(rng: &mut Rng) -> Group {
    let class = if rng.chance(0.5) {
        C::ChestOfDrawers
    } else {
        C::Cabinet
    };
    let g = box_furniture(class, 0.45, 0.4, 0.55, 0.06);
    if rng.chance(0.6) {
        g.add(lamp(0.4, 0.55), Vec2::new(0.0, 0.02), 0.0)
    } else {
        g
    }
}

fn plant(rng: &mut Rng) -> Group {
    let h = rng.range_f32(0.8, 1.5);
    let r = rng.range_f32(0.2, 0.3);
    Group::one(
        C::Plant,
        vec![
            lb(0.0, 0.0, 0.15, 0.15, 0.0, 0.32),
            LBox {
                yaw: FRAC_PI_4,
                ..lb(0.0, 0.0, r, r, 0.32, h)
            },
            lb(0.0, 0.0, r * 0.8, r * 0.8, 0.5, h - 0.15),
        ],
    )
}

fn picture(rng: &mut Rng) -> Group {
    let w = rng.range_f32(0.4, 1.2);
    let h = rng.range_f32(0.3, 0.65);
    let z0 = rng.range_f32(1.2, 1.9 - h);
    Group::one(C::Picture, vec![lb(0.0, 0.0, w / 2.0, 0.015, z0, z0 + h)]).keep(lb(
        0.0,
        0.2,
        w / 2.0,
        0.2,
        z0,
        z0 + h,
    ))
}

fn towel(rng: &mut Rng) -> Group {
    let w = rng.range_f32(0.3, 0.55);
    let z1 = rng.range_f32(1.35, 1.6);
    Group::one(C::Towel, vec![lb(0.0, 0.0, w / 2.0, 0.025, z1 - 0.6, z1)]).keep(lb(
        0.0,
        0.2,
        w / 2.0,
        0.2,
        z1 - 0.6,
        z1,
    ))
}

fn bookshelf(rng: &mut Rng) -> Group {
    let w = rng.range_f32(0.7, 1.0);
    let h = rng.range_f32(1.6, 2.0);
    let d = 0.34;
    let mut b = vec![
        lb(-w / 2.0 + 0.02, 0.0, 0.02, d / 2.0, 0.0, h),
        lb(w / 2.0 - 0.02, 0.0, 0.02, d / 2.0, 0.0, h),
        lb(0.0, -d / 2.0 + 0.01, w / 2.0 - 0.04, 0.01, 0.0, h),
    ];
    let shelves = 5;
    for i in 0..shelves {
        let z = i as f32 * (h - 0.02) / (shelves - 1) as f32;
        b.push(lb(0.0, 0.0, w / 2.0 - 0.04, d / 2.0, z, z + 0.02));
    }
    Group::one(C::Other, b).keep(lb(0.0, d / 2.0 + 0.25, w / 2.0, 0.25, 0.0, h))
}

fn tv_on_stand(rng: &mut Rng) -> Group {
    let sw = rng.range_f32(1.2, 1.7);
    let st = box_furniture(C::Cabinet, sw, 0.42, 0.5, 0.06);
    let tw = rng.range_f32(0.9, 1.25).min(sw - 0.1);
    let th = tw * 0.58;
    let tv = Group::one(
        C::TvMonitor,
        vec![
            lb(0.0, 0.0, 0.16, 0.1, 0.5, 0.53),
            lb(0.0, -0.02, 0.03, 0.02, 0.53, 0.62),
            lb(0.0, -0.04, tw / 2.0, 0.03, 0.62, 0.62 + th),
        ],
    );
    st.add(tv, Vec2::ZERO, 0.0)
}

fn fireplace(rng: &mut Rng) -> Group {
    let w = rng.range_f32(1.3, 1.7);
    fireplace_sized(w, 0.45)
}

fn fireplace_sized(w: f32, keep: f32) -> Group {
    let d = 0.42;
    let (hw, hd) = (w / 2.0, d / 2.0);
    Group::one(
        C::Fireplace,
        vec![
            lb(0.0, 0.07, hw + 0.05, hd + 0.07, 0.0, 0.08),
            lb(0.0, -hd + 0.05, hw, 0.05, 0.08, 1.0),
            lb(-hw + 0.15, 0.0, 0.15, hd, 0.08, 1.0),
            lb(hw - 0.15, 0.0, 0.15, hd, 0.08, 1.0),
            lb(0.0, 0.0, hw - 0.3, hd, 0.7, 1.0),
            lb(0.0, 0.02, hw + 0.05, hd + 0.02, 1.0, 1.06),
        ],
    )
    .keep(lb(0.0, hd + 0.14 + keep, hw, keep, 0.0, 1.0))
}

fn wardrobe(rng: &mut Rng) -> Group {
    let w = rng.range_f32(1.0, 1.6);
    box_furniture(C::Cabinet, w, 0.6, 2.0, 0.08).keep(lb(0.0, 0.3 + 0.35, w / 2.0, 0.35, 0.0, 2.0))
}

fn dresser(rng: &mut Rng) -> Group {
    let w = rng.range_f32(0.8, 1.2);
    let mut b = vec![lb(0.0, 0.0, w / 2.0, 0.25, 0.1, 0.85)];
    b.extend(legs4(w / 2.0, 0.25, 0.04, 0.025, 0.1));
    Group::one(C::ChestOfDrawers, b).keep(lb(0.0, 0.25 + 0.3, w / 2.0, 0.3, 0.0, 0.85))
}

fn gym(rng: &mut Rng) -> Group {
    if rng.chance(0.5) {
        // Treadmill.
        Group::one(
            C::GymEquipment,
            vec![
                lb(0.0, 0.0, 0.38, 0.85, 0.0, 0.2),
                lb(-0.33, -0.7, 0.03, 0.05, 0.2, 1.25),
                lb(0.33, -0.7, 0.03, 0.05, 0.2, 1.25),
                lb(0.0, -0.72, 0.36, 0.1, 1.15, 1.3),
            ],
        )
    } else {
        // Exercise bike.
        Group::one(
            C::GymEquipment,
            vec![
                lb(0.0, 0.0, 0.25, 0.5, 0.0, 0.08),
                lb(0.0, -0.3, 0.05, 0.2, 0.08, 0.5),
                lb(0.0, 0.25, 0.03, 0.03, 0.08, 0.8),
                lb(0.0, 0.22, 0.13, 0.1, 0.8, 0.86),
                lb(0.0, -0.4, 0.03, 0.03, 0.08, 1.05),
                lb(0.0, -0.4, 0.25, 0.04, 1.05, 1.1),
            ],
        )
    }
}

fn bench() -> Group {
    Group::one(
        C::Seating,
        vec![
            lb(0.0, 0.0, 0.5, 0.2, 0.4, 0.46),
            lb(-0.44, 0.0, 0.03, 0.18, 0.0, 0.4),
            lb(0.44, 0.0, 0.03, 0.18, 0.0, 0.4),
        ],
    )
}

fn ottoman() -> Group {
    Group::one(C::Seating, vec![lb(0.0, 0.0, 0.25, 0.25, 0.0, 0.42)])
}

fn desk_set(rng: &mut Rng) -> Group {
    let w = rng.range_f32(1.1, 1.6);
    let d = rng.range_f32(0.6, 0.7);
    let mut g = table(w, d, 0.75);
    if rng.chance(0.7) {
        g = g.add(
            Group::one(
                C::TvMonitor,
                vec![
                    lb(0.0, 0.0, 0.12, 0.09, 0.75, 0.77),
                    lb(0.0, -0.03, 0.025, 0.02, 0.77, 0.9),
                    lb(0.0, -0.05, 0.28, 0.02, 0.88, 1.2),
                ],
            ),
            Vec2::new(0.0, -d / 2.0 + 0.15),
            0.0,
        );
        g = g.add(
            Group::one(C::Other, vec![lb(0.0, 0.0, 0.22, 0.07, 0.75, 0.77)]),
            Vec2::new(0.0, 0.05),
            0.0,
        );
    }
    let ch = if rng.chance(0.6) {
        office_chair()
    } else {
        chair()
    };
    g.add(ch, Vec2::new(0.0, d / 2.0 + 0.12), PI).keep(lb(
        0.0,
        d / 2.0 + 0.4,
        w / 2.0,
        0.4,
        0.0,
        1.0,
    ))
}

/// A table with chairs on its long sides (and ends, when `ends`).
fn dining_set(w: f32, d: f32, per_side: usize, ends: bool) -> Group {
    let mut g = table(w, d, 0.76);
    for i in 0..per_side {
        let x = -w / 2.0 + w * (i as f32 + 0.5) / per_side as f32;
        g = g.add(chair(), Vec2::new(x, -d / 2.0 - 0.2), 0.0);
        g = g.add(chair(), Vec2::new(x, d / 2.0 + 0.2), PI);
    }
    if ends {
        g = g.add(chair(), Vec2::new(-w / 2.0 - 0.2, 0.0), -FRAC_PI_2);
        g = g.add(chair(), Vec2::new(w / 2.0 + 0.2, 0.0), FRAC_PI_2);
    }
    g
}

fn toilet() -> Group {
    Group::one(
        C::Toilet,
        vec![
            lb(0.0, -0.26, 0.2, 0.09, 0.38, 0.8),
            lb(0.0, 0.0, 0.17, 0.24, 0.0, 0.38),
            lb(0.0, 0.02, 0.19, 0.23, 0.38, 0.42),
        ],
    )
}

fn sink_unit(rng: &mut Rng) -> Group {
    if rng.chance(0.6) {
        let w = rng.range_f32(0.6, 0.9);
        box_furniture(C::Cabinet, w, 0.46, 0.82, 0.08)
            .add(
                Group::one(
                    C::Sink,
                    vec![
                        lb(0.0, 0.02, 0.24, 0.18, 0.82, 0.9),
                        lb(0.0, -0.19, 0.02, 0.02, 0.9, 1.1),
                    ],
                ),
                Vec2::ZERO,
                0.0,
            )
            .add(
                Group::one(
                    C::Other,
                    vec![lb(0.0, 0.0, w / 2.0 - 0.05, 0.015, 1.15, 1.85)],
                ),
                Vec2::new(0.0, -0.23 + 0.015),
                0.0,
            )
    } else {
        Group::one(
            C::Sink,
            vec![
                lb(0.0, -0.12, 0.08, 0.08, 0.0, 0.7),
                lb(0.0, 0.0, 0.27, 0.21, 0.7, 0.88),
                lb(0.0, -0.18, 0.02, 0.02, 0.88, 1.08),
            ],
        )
    }
}

fn bathtub(rng: &mut Rng) -> Group {
    let l = rng.range_f32(1.5, 1.7);
    let (hl, hw) = (l / 2.0, 0.37);
    Group::one(
        C::Bathtub,
        vec![
            lb(0.0, 0.0, hl, hw, 0.0, 0.12),
            lb(0.0, -hw + 0.04, hl, 0.04, 0.12, 0.56),
            lb(0.0, hw - 0.04, hl, 0.04, 0.12, 0.56),
            lb(-hl + 0.04, 0.0, 0.04, hw - 0.08, 0.12, 0.56),
            lb(hl - 0.04, 0.0, 0.04, hw - 0.08, 0.12, 0.56),
        ],
    )
}

fn shower() -> Group {
    Group::one(
        C::Shower,
        vec![
            lb(0.0, 0.0, 0.45, 0.45, 0.0, 0.08),
            lb(-0.1, 0.44, 0.35, 0.01, 0.08, 2.0),
            lb(0.44, 0.0, 0.01, 0.44, 0.08, 2.0),
            lb(-0.2, -0.42, 0.06, 0.03, 1.8, 1.95),
            lb(-0.2, -0.44, 0.01, 0.01, 0.9, 1.8),
        ],
    )
}

/// A kitchen counter run of `units` 0.6 m modules (optionally with a fridge
/// at its west end); returns the group and whether it has a fridge.
fn counter_run(rng: &mut Rng, units_n: usize, fridge: bool, uppers: bool) -> Group {
    let uw = 0.6;
    let fw = if fridge { 0.72 } else { 0.0 };
    let total = fw + units_n as f32 * uw;
    let x0 = -total / 2.0;
    let mut g = Group::default();
    if fridge {
        g = g.add(
            Group::one(
                C::Appliances,
                vec![lb(x0 + fw / 2.0, 0.02, 0.35, 0.34, 0.0, 1.85)],
            ),
            Vec2::ZERO,
            0.0,
        );
    }
    let stove = if units_n >= 2 {
        Some(rng.below(units_n))
    } else {
        None
    };
    let sink = if units_n >= 3 {
        let mut s = rng.below(units_n);
        while Some(s) == stove {
            s = (s + 1) % units_n;
        }
        Some(s)
    } else {
        None
    };
    let mut counter = Vec::new();
    for i in 0..units_n {
        let cx = x0 + fw + uw * (i as f32 + 0.5);
        if Some(i) == stove {
            g = g.add(
                Group::one(
                    C::Appliances,
                    vec![
                        lb(cx, 0.0, 0.3, 0.3, 0.0, 0.9),
                        lb(cx, -0.25, 0.3, 0.05, 0.9, 1.0),
                    ],
                ),
                Vec2::ZERO,
                0.0,
            );
            if rng.chance(0.5) {
                g = g.add(
                    Group::one(C::Towel, vec![lb(cx + 0.12, 0.315, 0.1, 0.01, 0.55, 0.85)]),
                    Vec2::ZERO,
                    0.0,
                );
            }
            if uppers {
                g = g.add(
                    Group::one(C::Appliances, vec![lb(cx, -0.08, 0.3, 0.22, 1.55, 1.85)]),
                    Vec2::ZERO,
                    0.0,
                );
            }
            continue;
        }
        if i > 0 && Some(i) != sink && rng.chance(0.15) {
            // Dishwasher under the counter.
            g = g.add(
                Group::one(C::Appliances, vec![lb(cx, 0.0, 0.295, 0.29, 0.02, 0.86)]),
                Vec2::ZERO,
                0.0,
            );
        } else {
            g = g.add(
                Group::one(
                    C::Cabinet,
                    vec![
                        lb(cx, 0.0, 0.295, 0.29, 0.1, 0.86),
                        lb(cx, -0.02, 0.28, 0.27, 0.0, 0.1),
                    ],
                ),
                Vec2::ZERO,
                0.0,
            );
        }
        counter.push(lb(cx, 0.01, 0.3, 0.31, 0.86, 0.9));
        if Some(i) == sink {
            g = g.add(
                Group::one(
                    C::Sink,
                    vec![
                        lb(cx, 0.03, 0.24, 0.2, 0.9, 0.92),
                        lb(cx, -0.24, 0.02, 0.02, 0.92, 1.15),
                    ],
                ),
                Vec2::ZERO,
                0.0,
            );
        }
        if uppers {
            g = g.add(
                Group::one(C::Cabinet, vec![lb(cx, -0.12, 0.295, 0.175, 1.45, 2.15)]),
                Vec2::ZERO,
                0.0,
            );
        }
    }
    if !counter.is_empty() {
        g = g.add(Group::one(C::Counter, counter), Vec2::ZERO, 0.0);
    }
    if units_n >= 2 && Some(units_n - 1) != stove && Some(units_n - 1) != sink && rng.chance(0.5) {
        let cx = x0 + fw + uw * (units_n as f32 - 0.5);
        g = g.add(
            Group::one(C::Appliances, vec![lb(cx, -0.1, 0.24, 0.17, 0.9, 1.18)]),
            Vec2::ZERO,
            0.0,
        );
    }
    g.keep(lb(0.0, 0.31 + 0.4, total / 2.0, 0.4, 0.0, 1.0))
}

fn island(rng: &mut Rng) -> Group {
    let w = rng.range_f32(1.2, 1.6);
    let d = 0.8;
    let mut g = box_furniture(C::Cabinet, w - 0.1, d - 0.25, 0.86, 0.1).add(
        Group::one(C::Counter, vec![lb(0.0, 0.0, w / 2.0, d / 2.0, 0.86, 0.9)]),
        Vec2::ZERO,
        0.0,
    );
    let n = if w > 1.4 { 3 } else { 2 };
    for i in 0..n {
        let x = -w / 2.0 + w * (i as f32 + 0.5) / n as f32;
        g = g.add(stool(), Vec2::new(x, d / 2.0 + 0.12), 0.0);
    }
    g
}

fn coat_rack(rng: &mut Rng) -> Group {
    let n = rng.range_usize(2, 3);
    let w = n as f32 * 0.32 + 0.1;
    let mut g = Group::one(C::Other, vec![lb(0.0, 0.0, w / 2.0, 0.02, 1.62, 1.75)]);
    for i in 0..n {
        let x = -w / 2.0 + 0.05 + 0.32 * (i as f32 + 0.5);
        g = g.add(
            Group::one(C::Clothes, vec![lb(x, 0.12, 0.14, 0.1, 0.9, 1.62)]),
            Vec2::ZERO,
            0.0,
        );
    }
    g
}

fn hamper() -> Group {
    Group::one(
        C::Clothes,
        vec![
            lb(0.0, 0.0, 0.2, 0.17, 0.0, 0.45),
            lb(0.02, 0.0, 0.16, 0.13, 0.45, 0.52),
        ],
    )
}

fn clothes_rack(rng: &mut Rng) -> Group {
    let w = rng.range_f32(0.8, 1.2);
    Group::one(
        C::Other,
        vec![
            lb(-w / 2.0, 0.0, 0.02, 0.2, 0.0, 0.03),
            lb(w / 2.0, 0.0, 0.02, 0.2, 0.0, 0.03),
            lb(-w / 2.0, 0.0, 0.015, 0.015, 0.03, 1.6),
            lb(w / 2.0, 0.0, 0.015, 0.015, 0.03, 1.6),
            lb(0.0, 0.0, w / 2.0, 0.015, 1.58, 1.61),
        ],
    )
    .add(
        Group::one(
            C::Clothes,
            vec![lb(0.0, 0.0, w / 2.0 - 0.08, 0.2, 0.85, 1.55)],
        ),
        Vec2::ZERO,
        0.0,
    )
}

// ---------------------------------------------------------------------------
// Placement with clearance checks
// ---------------------------------------------------------------------------

#[derive(Clone, Copy, Debug)]
struct Placed {
    c: Vec2,
    h: Vec2,
    yaw: f32,
    z0: f32,
    z1: f32,
    keep: bool,
}

fn sat_separated(a: &Placed, b: &Placed, margin: f32) -> bool {
    let axes_a = [rot(Vec2::X, a.yaw), rot(Vec2::Y, a.yaw)];
    let axes_b = [rot(Vec2::X, b.yaw), rot(Vec2::Y, b.yaw)];
    let d = b.c - a.c;
    for u in axes_a.iter().chain(axes_b.iter()) {
        let ra = a.h.x * u.dot(axes_a[0]).abs() + a.h.y * u.dot(axes_a[1]).abs();
        let rb = b.h.x * u.dot(axes_b[0]).abs() + b.h.y * u.dot(axes_b[1]).abs();
        if d.dot(*u).abs() - ra - rb >= margin {
            return true;
        }
    }
    false
}

fn conflicts(a: &Placed, b: &Placed) -> bool {
    if a.keep && b.keep {
        return false;
    }
    if !(a.z0 < b.z1 - 1e-4 && b.z0 < a.z1 - 1e-4) {
        return false;
    }
    let margin = if a.keep || b.keep { 0.0 } else { 0.02 };
    !sat_separated(a, b, margin)
}

/// One wall of a room: `point(u) = start + a * u`, inward normal `n`.
#[derive(Clone, Copy, Debug)]
struct Side {
    start: Vec2,
    a: Vec2,
    n: Vec2,
    len: f32,
    yaw: f32,
}

fn sides(min: Vec2, max: Vec2) -> [Side; 4] {
    let (w, h) = (max.x - min.x, max.y - min.y);
    [
        Side {
            start: min,
            a: Vec2::X,
            n: Vec2::Y,
            len: w,
            yaw: 0.0,
        },
        Side {
            start: Vec2::new(max.x, min.y),
            a: Vec2::Y,
            n: -Vec2::X,
            len: h,
            yaw: FRAC_PI_2,
        },
        Side {
            start: max,
            a: -Vec2::X,
            n: -Vec2::Y,
            len: w,
            yaw: PI,
        },
        Side {
            start: Vec2::new(min.x, max.y),
            a: -Vec2::Y,
            n: Vec2::X,
            len: h,
            yaw: -FRAC_PI_2,
        },
    ]
}

const CELL: f32 = 0.05;

struct Furnisher<'a> {
    cfg: &'a HouseConfig,
    min: Vec2,
    max: Vec2,
    sides: [Side; 4],
    /// Clear door openings per side, in `u`.
    gaps: [Vec<(f32, f32)>; 4],
    placed: Vec<Placed>,
    objects: Vec<(C, Vec<Solid>)>,
    nx: usize,
    ny: usize,
    wall_d: Vec<f32>,
    obst_d: Vec<f32>,
    seeds: Vec<usize>,
    base_reach: usize,
    stack: Vec<usize>,
    mark: Vec<u32>,
    epoch: u32,
}

impl<'a> Furnisher<'a> {
    fn new(cfg: &'a HouseConfig, room: &Room, gaps: [Vec<(f32, f32)>; 4]) -> Self {
        Self::with_rect(cfg, room.min(), room.max(), gaps)
    }

    /// A furnisher for the rectangle `min..max` with clear openings `gaps`
    /// (door openings, or stretches open to the rest of the room) per side.
    fn with_rect(cfg: &'a HouseConfig, min: Vec2, max: Vec2, gaps: [Vec<(f32, f32)>; 4]) -> Self {
        let sd = sides(min, max);
        let nx = ((max.x - min.x) / CELL).ceil() as usize;
        let ny = ((max.y - min.y) / CELL).ceil() as usize;
        let mut wall_d = vec![0.0; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let p = min + Vec2::new((i as f32 + 0.5) * CELL, (j as f32 + 0.5) * CELL);
                let mut d = f32::INFINITY;
                for (s, side) in sd.iter().enumerate() {
                    let q = p - side.start;
                    let (u, v) = (q.dot(side.a), q.dot(side.n));
                    let gap = gaps[s].iter().find(|g| u > g.0 && u < g.1);
                    let ds = match gap {
                        Some(&(u0, u1)) => {
                            let p0 = side.start + side.a * u0;
                            let p1 = side.start + side.a * u1;
                            p.distance(p0).min(p.distance(p1))
                        }
                        None => v,
                    };
                    d = d.min(ds);
                }
                wall_d[j * nx + i] = d;
            }
        }
        let mut f = Self {
            cfg,
            min,
            max,
            sides: sd,
            gaps,
            placed: Vec::new(),
            objects: Vec::new(),
            nx,
            ny,
            wall_d,
            obst_d: vec![f32::INFINITY; nx * ny],
            seeds: Vec::new(),
            base_reach: 0,
            stack: Vec::new(),
            mark: vec![0; nx * ny],
            epoch: 0,
        };
        let door_h = cfg.door_height;
        for s in 0..4 {
            let side = f.sides[s];
            for &(u0, u1) in &f.gaps[s].clone() {
                let uc = (u0 + u1) / 2.0;
                let seed = side.start + side.a * uc + side.n * (cfg.clearance / 2.0 + 0.08);
                if let Some(c) = f.cell_of(seed) {
                    f.seeds.push(c);
                }
                // Door approach: keep clear 1 m deep, 0.15 m beyond the frame.
                let half_u = (u1 - u0) / 2.0 + cfg.door_frame + 0.15;
                let c = side.start + side.a * uc + side.n * 0.5;
                f.placed.push(Placed {
                    c,
                    h: Vec2::new(half_u, 0.5),
                    yaw: side.yaw,
                    z0: 0.0,
                    z1: door_h,
                    keep: true,
                });
            }
        }
        f.base_reach = f.reach(cfg.agent_radius + 0.02).0;
        f
    }

    fn cell_of(&self, p: Vec2) -> Option<usize> {
        let q = (p - self.min) / CELL;
        if q.x < 0.0 || q.y < 0.0 {
            return None;
        }
        let (i, j) = (q.x as usize, q.y as usize);
        (i < self.nx && j < self.ny).then_some(j * self.nx + i)
    }

    fn free(&self, c: usize, r: f32) -> bool {
        self.wall_d[c] > r && self.obst_d[c] > r
    }

    /// Flood fill at radius `r` from the first seed: (cells reached, all
    /// seeds reached, largest other component in cells).
    fn reach(&mut self, r: f32) -> (usize, bool, usize) {
        let Some(&s0) = self.seeds.first() else {
            return (0, false, 0);
        };
        self.epoch += 2;
        let main = self.epoch;
        let other = self.epoch + 1;
        let n0 = self.fill(s0, r, main);
        let all = self.seeds.iter().all(|&s| self.mark[s] == main);
        let mut worst = 0;
        for c in 0..self.mark.len() {
            if self.mark[c] != main && self.mark[c] != other && self.free(c, r) {
                worst = worst.max(self.fill(c, r, other));
            }
        }
        (n0, all, worst)
    }

    fn fill(&mut self, start: usize, r: f32, tag: u32) -> usize {
        if !self.free(start, r) || self.mark[start] == tag {
            return 0;
        }
        self.stack.clear();
        self.stack.push(start);
        self.mark[start] = tag;
        let mut n = 0;
        while let Some(c) = self.stack.pop() {
            n += 1;
            let (i, j) = (c % self.nx, c / self.nx);
            let visit = |k: usize, me: &mut Self| {
                if me.mark[k] != tag && me.free(k, r) {
                    me.mark[k] = tag;
                    me.stack.push(k);
                }
            };
            if i > 0 {
                visit(c - 1, self);
            }
            if i + 1 < self.nx {
                visit(c + 1, self);
            }
            if j > 0 {
                visit(c - self.nx, self);
            }
            if j + 1 < self.ny {
                visit(c + self.nx, self);
            }
        }
        n
    }

    fn stamp(&mut self, p: &Placed) {
        let rmax = self.cfg.clearance / 2.0 + 0.05;
        let cs = corners(p.c, p.h, p.yaw);
        let lo = cs.iter().fold(Vec2::splat(f32::INFINITY), |a, c| a.min(*c)) - rmax - self.min;
        let hi = cs
            .iter()
            .fold(Vec2::splat(f32::NEG_INFINITY), |a, c| a.max(*c))
            + rmax
            - self.min;
        let i0 = (lo.x / CELL).floor().max(0.0) as usize;
        let j0 = (lo.y / CELL).floor().max(0.0) as usize;
        let i1 = ((hi.x / CELL).ceil().max(0.0) as usize).min(self.nx);
        let j1 = ((hi.y / CELL).ceil().max(0.0) as usize).min(self.ny);
        for j in j0..j1 {
            for i in i0..i1 {
                let q = self.min + Vec2::new((i as f32 + 0.5) * CELL, (j as f32 + 0.5) * CELL);
                let l = rot(q - p.c, -p.yaw);
                let dx = (l.x.abs() - p.h.x).max(0.0);
                let dy = (l.y.abs() - p.h.y).max(0.0);
                let d = (dx * dx + dy * dy).sqrt();
                let k = j * self.nx + i;
                if d < self.obst_d[k] {
                    self.obst_d[k] = d;
                }
            }
        }
    }

    /// Tries the group at `origin`, rotated by `yaw`; keeps it if it fits.
    fn try_at(&mut self, g: &Group, origin: Vec2, yaw: f32) -> bool {
        let mut solids: Vec<(C, Vec<Solid>)> = Vec::new();
        let mut new_placed = Vec::new();
        let eps = 0.004;
        for part in &g.parts {
            let mut ss = Vec::new();
            for b in &part.boxes {
                let w = xform(b, origin, yaw);
                let p = Placed {
                    c: w.c.truncate(),
                    h: w.h.truncate(),
                    yaw: w.yaw,
                    z0: w.c.z - w.h.z,
                    z1: w.c.z + w.h.z,
                    keep: false,
                };
                for c in corners(p.c, p.h, p.yaw) {
                    if c.x < self.min.x + eps
                        || c.y < self.min.y + eps
                        || c.x > self.max.x - eps
                        || c.y > self.max.y - eps
                    {
                        return false;
                    }
                }
                if p.z1 > self.cfg.ceiling_height - 0.02 {
                    return false;
                }
                new_placed.push(p);
                ss.push(Solid {
                    center: w.c.to_array(),
                    half_extents: w.h.to_array(),
                    yaw: l2m_core::wrap_angle(w.yaw),
                    class: part.class,
                    instance: 0,
                    material: None,
                });
            }
            solids.push((part.class, ss));
        }
        for b in &g.keep {
            let w = xform(b, origin, yaw);
            new_placed.push(Placed {
                c: w.c.truncate(),
                h: w.h.truncate(),
                yaw: w.yaw,
                z0: w.c.z - w.h.z,
                z1: w.c.z + w.h.z,
                keep: true,
            });
        }
        for p in &new_placed {
            if self.placed.iter().any(|q| conflicts(p, q)) {
                return false;
            }
        }
        let saved = self.obst_d.clone();
        let band = self.cfg.agent_height;
        for p in &new_placed {
            if !p.keep && p.z0 < band && p.z1 > 0.02 {
                self.stamp(p);
            }
        }
        let r_pass = self.cfg.clearance / 2.0;
        let r_agent = self.cfg.agent_radius + 0.02;
        let (_, all_pass, _) = self.reach(r_pass);
        let ok = all_pass && {
            let (n, all, worst) = self.reach(r_agent);
            let pocket = (0.3 / (CELL * CELL)) as usize;
            all && worst <= pocket && n * 10 >= self.base_reach * 4
        };
        if !ok {
            self.obst_d = saved;
            return false;
        }
        self.placed.extend(new_placed);
        self.objects.extend(solids);
        true
    }

    /// Origin and yaw that put the group's back against side `s`, its middle
    /// at `u`, `gap` metres off the wall.
    fn wall_pose(&self, g: &Group, s: usize, u: f32, gap: f32) -> (Vec2, f32) {
        let (lo, hi) = g.bounds();
        let side = self.sides[s];
        let origin = side.start + side.a * (u - (lo.x + hi.x) / 2.0) + side.n * (gap - lo.y);
        (origin, side.yaw)
    }

    /// The `u` range on side `s` for a group of this width.
    fn u_range(&self, g: &Group, s: usize) -> Option<(f32, f32)> {
        let (lo, hi) = g.bounds();
        let half = (hi.x - lo.x) / 2.0 + 0.01;
        let len = self.sides[s].len;
        (len - half > half).then_some((half, len - half))
    }

    /// Tries the group against the walls in `order`, at random positions
    /// (and in the corners when `corners`); returns the side and `u` used.
    fn try_wall(
        &mut self,
        rng: &mut Rng,
        g: &Group,
        order: &[usize],
        samples: usize,
        gap: f32,
        corners_too: bool,
    ) -> Option<(usize, f32)> {
        for &s in order {
            let Some((u0, u1)) = self.u_range(g, s) else {
                continue;
            };
            let mut us: Vec<f32> = Vec::new();
            if corners_too {
                us.push(u0);
                us.push(u1);
            }
            for _ in 0..samples {
                us.push(rng.range_f32(u0, u1));
            }
            for u in us {
                let (o, y) = self.wall_pose(g, s, u, gap);
                if self.try_at(g, o, y) {
                    return Some((s, u));
                }
            }
        }
        None
    }

    fn shuffled_sides(&self, rng: &mut Rng) -> Vec<usize> {
        let mut v = vec![0, 1, 2, 3];
        rng.shuffle(&mut v);
        v
    }

    /// Sides by decreasing length (ties in random order).
    fn long_sides(&self, rng: &mut Rng) -> Vec<usize> {
        let mut v = self.shuffled_sides(rng);
        v.sort_by(|a, b| self.sides[*b].len.total_cmp(&self.sides[*a].len));
        v
    }

    fn try_center(&mut self, rng: &mut Rng, g: &Group, tries: usize, jitter: f32) -> bool {
        let c = (self.min + self.max) / 2.0;
        let w = self.max.x - self.min.x;
        let h = self.max.y - self.min.y;
        let base = if w >= h { 0.0 } else { FRAC_PI_2 };
        for k in 0..tries {
            let off = if k == 0 {
                Vec2::ZERO
            } else {
                Vec2::new(
                    rng.range_f32(-jitter, jitter),
                    rng.range_f32(-jitter, jitter),
                )
            };
            let yaw = if k % 2 == 0 { base } else { base + FRAC_PI_2 };
            if self.try_at(g, c + off, yaw) {
                return true;
            }
        }
        false
    }

    fn plants(&mut self, rng: &mut Rng, n: usize) {
        for _ in 0..n {
            let g = plant(rng);
            let order = self.shuffled_sides(rng);
            if self.try_wall(rng, &g, &order, 0, 0.05, true).is_none() {
                self.try_wall(rng, &g, &order, 2, 0.05, false);
            }
        }
    }

    fn wall_items(&mut self, rng: &mut Rng, n: usize, make: fn(&mut Rng) -> Group) {
        for _ in 0..n {
            let g = make(rng);
            let order = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &order, 4, 0.006, false);
        }
    }

    fn furnish(&mut self, rng: &mut Rng, kind: RoomKind, kitchenette: bool) {
        match kind {
            RoomKind::LivingRoom => self.living(rng, kitchenette),
            RoomKind::Kitchen => self.kitchen(rng),
            RoomKind::Bathroom => self.bathroom(rng),
            RoomKind::Bedroom => self.bedroom(rng),
            RoomKind::DiningRoom => self.dining(rng),
            RoomKind::Office => self.office(rng),
            RoomKind::Hallway => self.hallway(rng),
        }
    }

    fn living(&mut self, rng: &mut Rng, kitchenette: bool) {
        let order = self.long_sides(rng);
        let mut used = Vec::new();
        let big = sofa(rng);
        if !self.sofa_facing_tv(rng, big, &order, &mut used)
            && !self.sofa_facing_tv(rng, sofa_with(1.4), &order, &mut used)
        {
            // No room for the pair: a loveseat and a TV wherever they fit.
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &sofa_with(1.4), &o, 8, 0.05, true);
            let tv = tv_on_stand(rng);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &tv, &o, 8, 0.04, true);
        }
        self.living_rest(rng, kitchenette, &order, &used);
    }

    /// A sofa against a wall facing a TV on the opposite wall (or standing
    /// free), a coffee table between them and armchairs beside it.
    fn sofa_facing_tv(
        &mut self,
        rng: &mut Rng,
        sf: Group,
        order: &[usize],
        used: &mut Vec<usize>,
    ) -> bool {
        for &s in order {
            let Some((u0, u1)) = self.u_range(&sf, s) else {
                continue;
            };
            for k in 0..6 {
                let u = if k == 0 {
                    (u0 + u1) / 2.0
                } else {
                    rng.range_f32(u0, u1)
                };
                let cp = self.checkpoint();
                let (o, y) = self.wall_pose(&sf, s, u, 0.05);
                if !self.try_at(&sf, o, y) {
                    continue;
                }
                let opp = (s + 2) % 4;
                let tv = tv_on_stand(rng);
                let side = self.sides[s];
                let u_opp = self.sides[opp].len - u;
                let depth = self.sides[(s + 1) % 4].len;
                // The TV on the opposite wall, or standing free facing the sofa.
                let mut tv_ok = false;
                for du in [0.0, 0.3, -0.3] {
                    let (o2, y2) = self.wall_pose(&tv, opp, u_opp + du, 0.04);
                    if self.try_at(&tv, o2, y2) {
                        tv_ok = true;
                        break;
                    }
                }
                if !tv_ok {
                    for dist in [2.2, 1.9, 2.6] {
                        if 0.95 + dist + 0.42 > depth - 0.7 {
                            continue;
                        }
                        let c = side.start + side.a * u + side.n * (0.95 + dist + 0.21);
                        if self.try_at(&tv, c, side.yaw + PI) {
                            tv_ok = true;
                            break;
                        }
                    }
                }
                if tv_ok {
                    used.push(s);
                    used.push(opp);
                    let depth = (depth - 0.9 - 0.42 - 0.09).max(0.0);
                    let cw = rng.range_f32(0.9, 1.2);
                    let cd = rng.range_f32(0.5, 0.6);
                    let ct = table(cw, cd, 0.45);
                    let p_sofa = side.start + side.a * u;
                    let mid = p_sofa + side.n * (0.05 + 0.9 + 0.45 + cd / 2.0);
                    let side_table = table(0.5, 0.5, 0.55);
                    let beside = side.start
                        + side.a
                            * (u + if rng.chance(0.5) { 1.0 } else { -1.0 }
                                * (sf.bounds().1.x + 0.32))
                        + side.n * 0.3;
                    let placed_table = (depth > 0.45 + cd + 0.7 && self.try_at(&ct, mid, side.yaw))
                        || self.try_at(&side_table, beside, side.yaw);
                    if placed_table {
                        let n_arm = rng.range_usize(1, 2);
                        for sgn in [1.0f32, -1.0].into_iter().take(n_arm) {
                            let mut a = armchair();
                            if rng.chance(0.4) {
                                a = a.add(cushion_upright(0.0, -0.17, 0.42), Vec2::ZERO, 0.0);
                            }
                            let pos = mid + side.a * sgn * (cw / 2.0 + 0.75);
                            self.try_at(&a, pos, side.yaw + sgn * FRAC_PI_2);
                        }
                    }
                    return true;
                }
                self.rollback(cp);
            }
        }
        false
    }

    fn living_rest(&mut self, rng: &mut Rng, kitchenette: bool, order: &[usize], used: &[usize]) {
        let order = order.to_vec();
        let rest: Vec<usize> = order
            .iter()
            .copied()
            .filter(|s| !used.contains(s))
            .collect();
        if kitchenette {
            let mut placed = false;
            for n in (3..=6).rev() {
                let up = rng.chance(0.6);
                let run = counter_run(rng, n, true, up);
                if self.try_wall(rng, &run, &order, 4, 0.01, true).is_some() {
                    placed = true;
                    break;
                }
            }
            if !placed {
                let run = counter_run(rng, 2, false, false);
                if self.try_wall(rng, &run, &order, 6, 0.01, true).is_none() {
                    let unit = counter_run(rng, 1, false, false);
                    self.try_wall(rng, &unit, &order, 10, 0.01, true);
                }
            }
        }
        let fp = fireplace(rng);
        if self.try_wall(rng, &fp, &rest, 6, 0.01, false).is_none()
            && self.try_wall(rng, &fp, &order, 6, 0.01, false).is_none()
        {
            let small = fireplace_sized(1.1, 0.3);
            self.try_wall(rng, &small, &order, 8, 0.01, true);
        }
        if !self.has(C::Chair) {
            let g = armchair();
            if self.try_wall(rng, &g, &order, 4, 0.1, true).is_none() {
                self.try_wall(rng, &chair(), &order, 6, 0.05, true);
            }
        }
        self.plants(rng, 1);
        if !self.has(C::Table) {
            let g = table(0.5, 0.5, 0.55);
            self.try_wall(rng, &g, &order, 4, 0.05, true);
        }
        if rng.chance(0.6) {
            let g = bookshelf(rng);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 4, 0.02, true);
        }
        if rng.chance(0.5) {
            let g = lamp(rng.range_f32(1.4, 1.7), 0.0);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 0, 0.1, true);
        }
        if rng.chance(0.3) {
            let g = ottoman();
            self.try_center(rng, &g, 6, 1.5);
        }
        if rng.chance(0.1) {
            let g = gym(rng);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 3, 0.1, false);
        }
        let n = rng.range_usize(0, 1);
        self.plants(rng, n);
        let n = rng.range_usize(1, 3);
        self.wall_items(rng, n, picture);
    }

    fn kitchen(&mut self, rng: &mut Rng) {
        let order = self.long_sides(rng);
        let mut first = None;
        for n in (3..=8).rev() {
            let up = rng.chance(0.7);
            let run = counter_run(rng, n, true, up);
            if let Some(p) = self.try_wall(rng, &run, &order, 3, 0.01, true) {
                first = Some(p);
                break;
            }
        }
        if first.is_none() {
            let run = counter_run(rng, 2, false, false);
            first = self.try_wall(rng, &run, &order, 8, 0.01, true);
        }
        if let Some((s, _)) = first {
            // An L: a second run on a neighbouring wall.
            let nb = [(s + 1) % 4, (s + 3) % 4];
            for n in (2..=5).rev() {
                let up = rng.chance(0.5);
                let run = counter_run(rng, n, false, up);
                if self.try_wall(rng, &run, &nb, 2, 0.01, true).is_some() {
                    break;
                }
            }
        }
        let area = (self.max.x - self.min.x) * (self.max.y - self.min.y);
        let mut middle = false;
        if area > 16.0 && rng.chance(0.5) {
            let g = island(rng);
            middle = self.try_center(rng, &g, 8, 0.8);
        }
        if !middle {
            let w = rng.range_f32(0.8, 1.2);
            let g = dining_set(w, 0.75, if w > 1.0 { 2 } else { 1 }, false);
            middle = self.try_center(rng, &g, 8, 1.0);
            if !middle {
                let g = dining_set(0.8, 0.7, 1, false);
                middle = self.try_center(rng, &g, 8, 1.0);
            }
        }
        if !middle {
            // A breakfast table against a wall, chairs at its ends.
            let g = dining_set(0.8, 0.6, 0, true);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 6, 0.02, false);
        }
        if rng.chance(0.5) {
            let g = stool();
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 3, 0.1, false);
        }
        let n = rng.range_usize(0, 1);
        self.plants(rng, n);
        let n = rng.range_usize(0, 2);
        self.wall_items(rng, n, picture);
    }

    fn bathroom(&mut self, rng: &mut Rng) {
        let order = self.long_sides(rng);
        // Toilet beside the sink, on one wall.
        let sk = sink_unit(rng);
        let (slo, shi) = sk.bounds();
        let sw = shi.x - slo.x;
        let gap = rng.range_f32(0.15, 0.3);
        let dx = 0.2 + gap + sw / 2.0;
        let sign = if rng.chance(0.5) { 1.0 } else { -1.0 };
        // Both backs on the wall line y = 0 of the pair's frame.
        let pair = Group::default()
            .add(toilet(), Vec2::new(0.0, 0.35), 0.0)
            .add(sk.clone(), Vec2::new(sign * dx, -slo.y), 0.0)
            .keep(lb(0.0, 0.59 + 0.3, 0.4, 0.3, 0.0, 1.0));
        if self.try_wall(rng, &pair, &order, 6, 0.02, true).is_none() {
            self.try_wall(rng, &toilet(), &order, 6, 0.02, true);
            self.try_wall(rng, &sk, &order, 6, 0.02, true);
        }
        let tub_first = rng.chance(0.55);
        for k in 0..2 {
            let done = if (k == 0) == tub_first {
                let g = bathtub(rng);
                self.try_wall(rng, &g, &order, 2, 0.01, true).is_some()
            } else {
                let g = shower();
                self.try_wall(rng, &g, &order, 0, 0.01, true).is_some()
            };
            if done {
                break;
            }
        }
        let n = rng.range_usize(1, 2);
        self.wall_items(rng, n, towel);
        if rng.chance(0.3) {
            let g = hamper();
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 0, 0.05, true);
        }
        if rng.chance(0.3) {
            let g = box_furniture(C::Cabinet, 0.5, 0.35, 1.8, 0.05);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 3, 0.02, true);
        }
        if rng.chance(0.3) {
            self.plants(rng, 1);
        }
        if rng.chance(0.4) {
            self.wall_items(rng, 1, picture);
        }
    }

    fn bedroom(&mut self, rng: &mut Rng) {
        let order = self.long_sides(rng);
        let (b, w) = bed(rng);
        let mut g = b;
        let both = w > 1.2 || rng.chance(0.3);
        let ns = nightstand(rng);
        g = g.add(
            ns.clone(),
            Vec2::new(w / 2.0 + 0.06 + 0.225, -1.025 + 0.2 + 0.01),
            0.0,
        );
        if both {
            g = g.add(
                ns,
                Vec2::new(-(w / 2.0 + 0.06 + 0.225), -1.025 + 0.2 + 0.01),
                0.0,
            );
        }
        if rng.chance(0.3) {
            g = g.add(bench(), Vec2::new(0.0, 1.025 + 0.25), 0.0);
        }
        let placed_bed = self.try_wall(rng, &g, &order, 6, 0.03, false).is_some()
            || {
                let (b, _) = bed(rng);
                self.try_wall(rng, &b, &order, 8, 0.03, true).is_some()
            }
            || {
                // A single bed, head or long side against a wall.
                let b = bed_with(rng, 0.9);
                let sideways = Group::default().add(b.clone(), Vec2::ZERO, FRAC_PI_2);
                self.try_wall(rng, &b, &order, 12, 0.03, true).is_some()
                    || self
                        .try_wall(rng, &sideways, &order, 12, 0.03, true)
                        .is_some()
            };
        if placed_bed && rng.chance(0.7) {
            self.wall_items(rng, 1, picture);
        }
        let g = wardrobe(rng);
        let o = self.shuffled_sides(rng);
        self.try_wall(rng, &g, &o, 4, 0.02, true);
        if rng.chance(0.7) {
            let mut g = dresser(rng);
            if rng.chance(0.3) {
                let tv = Group::one(
                    C::TvMonitor,
                    vec![
                        lb(0.0, 0.0, 0.12, 0.08, 0.85, 0.87),
                        lb(0.0, -0.05, 0.35, 0.025, 0.87, 1.3),
                    ],
                );
                g = g.add(tv, Vec2::new(0.0, -0.05), 0.0);
            }
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 4, 0.02, true);
        }
        if rng.chance(0.3) {
            let g = desk_set(rng);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 4, 0.02, false);
        }
        if rng.chance(0.25) {
            let g = if rng.chance(0.5) {
                clothes_rack(rng)
            } else {
                hamper()
            };
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 3, 0.05, true);
        }
        if rng.chance(0.15) {
            let g = gym(rng);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 3, 0.1, false);
        }
        if rng.chance(0.5) {
            self.plants(rng, 1);
        }
        let n = rng.range_usize(0, 2);
        self.wall_items(rng, n, picture);
    }

    fn dining(&mut self, rng: &mut Rng) {
        let mut ok = false;
        for k in 0..3 {
            let w = rng.range_f32(1.4, 2.0) - 0.2 * k as f32;
            let per = ((w - 0.2) / 0.6).floor().clamp(1.0, 3.0) as usize;
            let g = dining_set(w, rng.range_f32(0.85, 1.0), per, k == 0 && rng.chance(0.6));
            if self.try_center(rng, &g, 8, 0.6) {
                ok = true;
                break;
            }
        }
        if !ok {
            let g = dining_set(0.9, 0.8, 1, false);
            self.try_center(rng, &g, 8, 1.0);
        }
        let o = self.long_sides(rng);
        let w = rng.range_f32(1.2, 1.8);
        let mut sb = box_furniture(C::Cabinet, w, 0.45, 0.85, 0.08);
        if rng.chance(0.5) {
            sb = sb.add(
                Group::one(C::Other, vec![lb(0.0, 0.0, 0.08, 0.08, 0.85, 1.15)]),
                Vec2::new(w / 4.0, 0.0),
                0.0,
            );
        }
        self.try_wall(rng, &sb, &o, 4, 0.02, false);
        if rng.chance(0.4) {
            let g = dresser(rng);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 3, 0.02, true);
        }
        if rng.chance(0.25) {
            let g = fireplace(rng);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 4, 0.01, false);
        }
        let n = rng.range_usize(1, 2);
        self.plants(rng, n);
        let n = rng.range_usize(1, 3);
        self.wall_items(rng, n, picture);
    }

    fn office(&mut self, rng: &mut Rng) {
        let order = self.long_sides(rng);
        let g = desk_set(rng);
        if self.try_wall(rng, &g, &order, 6, 0.02, false).is_none() {
            let g = table(1.0, 0.6, 0.75).add(chair(), Vec2::new(0.0, 0.42), PI);
            self.try_wall(rng, &g, &order, 6, 0.02, true);
        }
        let n = rng.range_usize(1, 2);
        for _ in 0..n {
            let g = bookshelf(rng);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 4, 0.02, true);
        }
        if rng.chance(0.6) {
            let g = box_furniture(C::Cabinet, 0.45, 0.55, 0.72, 0.04);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 3, 0.02, true);
        }
        if rng.chance(0.4) {
            let g = gym(rng);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 4, 0.1, false);
        }
        if rng.chance(0.4) {
            let g = armchair();
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 3, 0.1, true);
        }
        if rng.chance(0.3) {
            let g = ottoman();
            self.try_center(rng, &g, 4, 1.0);
        }
        let n = rng.range_usize(0, 1);
        self.plants(rng, n);
        let n = rng.range_usize(1, 2);
        self.wall_items(rng, n, picture);
    }

    fn hallway(&mut self, rng: &mut Rng) {
        let order = self.long_sides(rng);
        let order = &order[..2];
        if rng.chance(0.7) {
            let g = coat_rack(rng);
            self.try_wall(rng, &g, order, 6, 0.006, false);
        }
        if rng.chance(0.5) {
            let g = if rng.chance(0.5) {
                bench()
            } else {
                box_furniture(C::Cabinet, 0.8, 0.34, 0.5, 0.05)
            };
            self.try_wall(rng, &g, order, 6, 0.02, false);
        }
        if rng.chance(0.3) {
            let g = table(0.9, 0.32, 0.8);
            self.try_wall(rng, &g, order, 6, 0.02, false);
        }
        let n = rng.range_usize(1, 2);
        self.plants(rng, n);
        let n = rng.range_usize(1, 3);
        self.wall_items(rng, n, picture);
    }

    fn has(&self, class: C) -> bool {
        self.objects.iter().any(|o| o.0 == class)
    }

    fn checkpoint(&self) -> (usize, usize, Vec<f32>) {
        (self.placed.len(), self.objects.len(), self.obst_d.clone())
    }

    fn rollback(&mut self, cp: (usize, usize, Vec<f32>)) {
        self.placed.truncate(cp.0);
        self.objects.truncate(cp.1);
        self.obst_d = cp.2;
    }
}

// ---------------------------------------------------------------------------
// Assembly
// ---------------------------------------------------------------------------

/// The `door` frame of an opening: two jambs of `cfg.door_frame` beside the
/// clear width up to `cfg.door_height`, and a lintel from there to the
/// ceiling, each the wall's depth.
fn door_frame(d: &Door, cfg: &HouseConfig) -> Vec<Solid> {
    let (along, across) = if d.yaw == 0.0 {
        (Vec2::X, Vec2::Y)
    } else {
        (Vec2::Y, Vec2::X)
    };
    let c = Vec2::from(d.center);
    let f = cfg.door_frame;
    let mk = |p: Vec2, ha: f32, z0: f32, z1: f32| {
        let he = along * ha + across * (d.depth / 2.0);
        Solid {
            center: [p.x, p.y, (z0 + z1) / 2.0],
            half_extents: [he.x.abs().max(1e-4), he.y.abs().max(1e-4), (z1 - z0) / 2.0],
            yaw: 0.0,
            class: C::Door,
            instance: 0,
            material: None,
        }
    };
    let off = d.width / 2.0 + f / 2.0;
    vec![
        mk(c - along * off, f / 2.0, 0.0, cfg.door_height),
        mk(c + along * off, f / 2.0, 0.0, cfg.door_height),
        mk(c, d.width / 2.0 + f, cfg.door_height, cfg.ceiling_height),
    ]
}

fn build_house(name: &str, seed: u64, cfg: &HouseConfig) -> Scene {
    let mut rng = Rng::derive(seed, 0);
    let n = rng.range_usize(cfg.min_rooms, cfg.max_rooms);
    let lay = make_layout(&mut rng, n, cfg);
    let t = cfg.wall_thickness;
    let h = cfg.ceiling_height;
    let rooms: Vec<Room> = lay
        .pieces
        .iter()
        .enumerate()
        .map(|(i, p)| Room {
            id: i as u32,
            kind: lay.kinds[i],
            min: [p.x0 as f32 * U + t / 2.0, p.y0 as f32 * U + t / 2.0],
            max: [p.x1 as f32 * U - t / 2.0, p.y1 as f32 * U - t / 2.0],
            ambient: None,
            floor_material: None,
            parts: Vec::new(),
        })
        .collect();
    let doors: Vec<Door> = lay
        .doors
        .iter()
        .enumerate()
        .map(|(i, (s, c, w))| Door {
            id: i as u32,
            rooms: [s.a as u32, s.b as u32],
            center: if s.vertical {
                [s.line, *c]
            } else {
                [*c, s.line]
            },
            width: *w,
            depth: t,
            yaw: if s.vertical { FRAC_PI_2 } else { 0.0 },
        })
        .collect();
    let mut instances = Vec::new();
    let mut solids = Vec::new();
    let push = |class: C,
                room: Option<u32>,
                boxes: Vec<Solid>,
                instances: &mut Vec<Instance>,
                solids: &mut Vec<Solid>| {
        let id = instances.len() as u32;
        instances.push(Instance { id, class, room });
        for mut b in boxes {
            b.instance = id;
            b.class = class;
            solids.push(b);
        }
    };
    for wb in wall_boxes(&rooms, &doors, t, cfg.door_frame) {
        let c = (wb.min + wb.max) / 2.0;
        let e = (wb.max - wb.min) / 2.0;
        let s = Solid {
            center: [c.x, c.y, h / 2.0],
            half_extents: [e.x, e.y, h / 2.0],
            yaw: 0.0,
            class: C::Structure,
            instance: 0,
            material: None,
        };
        push(C::Structure, None, vec![s], &mut instances, &mut solids);
    }
    for d in &doors {
        push(
            C::Door,
            None,
            door_frame(d, cfg),
            &mut instances,
            &mut solids,
        );
    }
    for (ri, room) in rooms.iter().enumerate() {
        let mut gaps: [Vec<(f32, f32)>; 4] = Default::default();
        let sd = sides(room.min(), room.max());
        for d in &doors {
            if !d.rooms.contains(&room.id) {
                continue;
            }
            let c = Vec2::from(d.center);
            let along = if d.yaw == 0.0 { Vec2::X } else { Vec2::Y };
            let half = d.width / 2.0;
            for (s, side) in sd.iter().enumerate() {
                if side.a.dot(along).abs() < 0.5 {
                    continue;
                }
                let q = c - side.start;
                if q.dot(side.n).abs() > t / 2.0 + 1e-3 {
                    continue;
                }
                let u = q.dot(side.a);
                if u > -half && u < side.len + half {
                    gaps[s].push((u - half, u + half));
                }
            }
        }
        let mut frng = Rng::derive(seed, 1000 + ri as u64);
        let mut f = Furnisher::new(cfg, room, gaps);
        f.furnish(&mut frng, room.kind, lay.kitchenette);
        for (class, boxes) in std::mem::take(&mut f.objects) {
            push(class, Some(room.id), boxes, &mut instances, &mut solids);
        }
    }
    Scene {
        format_version: SCENE_FORMAT_VERSION,
        name: name.to_string(),
        seed,
        ceiling_height: h,
        rooms,
        doors,
        instances,
        solids,
        lighting: None,
        materials: Vec::new(),
    }
}
