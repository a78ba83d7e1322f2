//! World v2 floor plans: ProcTHOR-style room specs grown on a grid.
//!
//! 1. **Spec.** A room count (3 to 14, hallway excluded, mean about 8) and
//!    its kinds: a living room, a bedroom and a bathroom always; a kitchen
//!    from four rooms; then bedrooms, bathrooms, a dining room, offices and
//!    a second living room by weight. Each room gets a target area; the
//!    largest bedroom of a house with two bathrooms gets an en-suite.
//! 2. **Outline.** A grid of square cells (1.05-1.2 m, drawn per house)
//!    whose area is the sum of the targets; zero to two corners are cut
//!    away, giving L-, T- and Z-shaped plans.
//! 3. **Hallway.** Houses of five rooms or more (and some of four) get a
//!    one-cell corridor along the long axis, with a branch in big houses.
//! 4. **Growth.** Rooms grow from seeds (public rooms towards one end,
//!    private rooms towards the other, an en-suite beside its bedroom), first
//!    as rectangles up to their target, then into L-shapes, then the
//!    remaining cells join a neighbour. A plan is redrawn when a room misses
//!    its area, is not connected, has a one-cell spur or needs more than
//!    four rectangles.
//! 5. **Openings.** Living room, kitchen and dining room that touch are
//!    often open to each other (no wall). Private rooms get one door to the
//!    hallway or a public room; en-suites open only into their bedroom;
//!    then a repair pass joins what is still cut off, and a few extra doors
//!    make loops between public rooms.

use l2m_core::Rng;

use crate::scene::RoomKind;

/// One room of the spec.
#[derive(Clone, Debug)]
pub(crate) struct SpecRoom {
    pub kind: RoomKind,
    /// Target floor area, m².
    pub target: f32,
    /// The bedroom this bathroom is an en-suite of.
    pub ensuite_of: Option<usize>,
}

impl SpecRoom {
    fn public(&self) -> bool {
        matches!(
            self.kind,
            RoomKind::LivingRoom | RoomKind::Kitchen | RoomKind::DiningRoom | RoomKind::Hallway
        )
    }
}

/// A door between two rooms on a grid line.
#[derive(Clone, Debug)]
pub(crate) struct PlanDoor {
    pub rooms: [usize; 2],
    /// The wall runs along `y` (a vertical grid line `x = line`).
    pub vertical: bool,
    /// Grid line index.
    pub line: usize,
    /// Centre along the line, metres.
    pub along: f32,
    /// Clear width, metres.
    pub width: f32,
}

/// A grown floor plan.
#[derive(Clone, Debug)]
pub(crate) struct GridPlan {
    /// Cell side, metres.
    pub cell: f32,
    pub w: usize,
    pub h: usize,
    /// Room index per cell (`y * w + x`), `-1` outside the house.
    pub owner: Vec<i32>,
    pub rooms: Vec<SpecRoom>,
    /// Pairs of rooms with no wall between them.
    pub open: Vec<[usize; 2]>,
    pub doors: Vec<PlanDoor>,
}

impl GridPlan {
    pub fn at(&self, x: i64, y: i64) -> i32 {
        if x < 0 || y < 0 || x >= self.w as i64 || y >= self.h as i64 {
            -1
        } else {
            self.owner[y as usize * self.w + x as usize]
        }
    }

    pub fn is_open(&self, a: usize, b: usize) -> bool {
        self.open.iter().any(|p| *p == [a, b] || *p == [b, a])
    }

    /// Cells of room `r`.
    pub fn cells(&self, r: usize) -> Vec<(usize, usize)> {
        let mut v = Vec::new();
        for y in 0..self.h {
            for x in 0..self.w {
                if self.owner[y * self.w + x] == r as i32 {
                    v.push((x, y));
                }
            }
        }
        v
    }

    /// Room `r` as disjoint grid rectangles `(x0, y0, x1, y1)` (end
    /// exclusive), largest first (greedy maximal rectangles).
    pub fn rects(&self, r: usize) -> Vec<(usize, usize, usize, usize)> {
        let mut left: Vec<bool> = self.owner.iter().map(|&o| o == r as i32).collect();
        let mut out = Vec::new();
        loop {
            let mut best: Option<(usize, (usize, usize, usize, usize))> = None;
            for y0 in 0..self.h {
                for x0 in 0..self.w {
                    if !left[y0 * self.w + x0] {
                        continue;
                    }
                    // Widest run from x0, then grow down rows.
                    let mut xmax = self.w;
                    for y1 in y0..self.h {
                        let mut x = x0;
                        while x < xmax && left[y1 * self.w + x] {
                            x += 1;
                        }
                        xmax = x;
                        if xmax == x0 {
                            break;
                        }
                        let area = (xmax - x0) * (y1 + 1 - y0);
                        if best.is_none_or(|b| area > b.0) {
                            best = Some((area, (x0, y0, xmax, y1 + 1)));
                        }
                    }
                }
            }
            let Some((_, rc)) = best else { break };
            for y in rc.1..rc.3 {
                for x in rc.0..rc.2 {
                    left[y * self.w + x] = false;
                }
            }
            out.push(rc);
        }
        out
    }

    /// Shared boundary runs of rooms `a` and `b`: `(vertical, line, from,
    /// to)` in grid units, `to` exclusive.
    pub fn runs(&self, a: usize, b: usize) -> Vec<(bool, usize, usize, usize)> {
        let (a, b) = (a as i32, b as i32);
        let mut out = Vec::new();
        // Vertical grid lines `x = line` (cells left and right of it), then
        // horizontal ones `y = line` (cells below and above).
        for vertical in [true, false] {
            let (lines, len) = if vertical {
                (self.w, self.h)
            } else {
                (self.h, self.w)
            };
            for line in 1..lines {
                let mut start = None;
                for k in 0..=len {
                    let hit = k < len && {
                        let (l, r) = if vertical {
                            (
                                self.at(line as i64 - 1, k as i64),
                                self.at(line as i64, k as i64),
                            )
                        } else {
                            (
                                self.at(k as i64, line as i64 - 1),
                                self.at(k as i64, line as i64),
                            )
                        };
                        (l == a && r == b) || (l == b && r == a)
                    };
                    match (hit, start) {
                        (true, None) => start = Some(k),
                        (false, Some(s)) => {
                            out.push((vertical, line, s, k));
                            start = None;
                        }
                        _ => {}
                    }
                }
            }
        }
        out
    }
}

/// Draws a room spec.
fn draw_spec(rng: &mut Rng, min_rooms: usize, max_rooms: usize) -> (Vec<SpecRoom>, bool) {
    // Room count, hallway excluded: weights peak at 8.
    const W: [(usize, f32); 12] = [
        (3, 2.0),
        (4, 4.0),
        (5, 7.0),
        (6, 10.0),
        (7, 13.0),
        (8, 14.0),
        (9, 13.0),
        (10, 11.0),
        (11, 8.0),
        (12, 6.0),
        (13, 4.0),
        (14, 3.0),
    ];
    let choices: Vec<(usize, f32)> = W
        .iter()
        .copied()
        .filter(|(n, _)| *n >= min_rooms && *n <= max_rooms)
        .collect();
    let n = weighted(rng, &choices).unwrap_or(min_rooms.max(3));
    let mut kinds = vec![RoomKind::LivingRoom, RoomKind::Bedroom, RoomKind::Bathroom];
    if n >= 4 {
        kinds.push(RoomKind::Kitchen);
    }
    let (mut bed, mut bath, mut dining, mut office, mut living2) = (1, 1, 0, 0, 0);
    while kinds.len() < n {
        let mut opts = vec![(RoomKind::Bedroom, 4.0)];
        if bath < bed + 1 {
            opts.push((
                RoomKind::Bathroom,
                if bath * 2 < bed + 1 { 3.0 } else { 1.2 },
            ));
        }
        if dining == 0 && n >= 5 {
            opts.push((RoomKind::DiningRoom, 2.0));
        }
        if office < 2 {
            opts.push((RoomKind::Office, 1.2));
        }
        if living2 == 0 && n >= 9 {
            opts.push((RoomKind::LivingRoom, 0.6));
        }
        let k = weighted(rng, &opts).unwrap_or(RoomKind::Bedroom);
        match k {
            RoomKind::Bedroom => bed += 1,
            RoomKind::Bathroom => bath += 1,
            RoomKind::DiningRoom => dining += 1,
            RoomKind::Office => office += 1,
            _ => living2 += 1,
        }
        kinds.push(k);
    }
    let mut rooms: Vec<SpecRoom> = kinds
        .iter()
        .map(|&kind| {
            let target = match kind {
                RoomKind::LivingRoom => rng.range_f32(22.0, 40.0),
                RoomKind::Kitchen => rng.range_f32(11.0, 20.0),
                RoomKind::DiningRoom => rng.range_f32(12.0, 20.0),
                RoomKind::Bedroom => rng.range_f32(11.0, 18.0),
                RoomKind::Bathroom => rng.range_f32(4.5, 8.5),
                RoomKind::Office => rng.range_f32(9.0, 13.0),
                RoomKind::Hallway => 6.0,
            };
            SpecRoom {
                kind,
                target,
                ensuite_of: None,
            }
        })
        .collect();
    // The first bedroom is the main one: bigger, and with an en-suite when
    // there is a second bathroom.
    rooms[1].target += rng.range_f32(3.0, 7.0);
    if bath >= 2
        && let Some(b) = rooms.iter().rposition(|r| r.kind == RoomKind::Bathroom)
        && rng.chance(0.8)
    {
        rooms[b].ensuite_of = Some(1);
        rooms[b].target = rooms[b].target.min(6.0);
    }
    let hallway = n >= 5 && rng.chance(0.85) || n == 4 && rng.chance(0.3);
    (rooms, hallway)
}

fn weighted<T: Copy>(rng: &mut Rng, opts: &[(T, f32)]) -> Option<T> {
    let total: f32 = opts.iter().map(|o| o.1).sum();
    if opts.is_empty() || total <= 0.0 {
        return None;
    }
    let mut x = rng.f32() * total;
    for o in opts {
        if x < o.1 {
            return Some(o.0);
        }
        x -= o.1;
    }
    opts.last().map(|o| o.0)
}

const DIRS: [(i64, i64); 4] = [(1, 0), (-1, 0), (0, 1), (0, -1)];

struct Grower<'a> {
    rng: &'a mut Rng,
    w: usize,
    h: usize,
    /// -2 outside, -1 free, else room.
    g: Vec<i32>,
}

impl Grower<'_> {
    fn get(&self, x: i64, y: i64) -> i32 {
        if x < 0 || y < 0 || x >= self.w as i64 || y >= self.h as i64 {
            -2
        } else {
            self.g[y as usize * self.w + x as usize]
        }
    }
    fn set(&mut self, x: usize, y: usize, v: i32) {
        self.g[y * self.w + x] = v;
    }
    fn count(&self, r: i32) -> usize {
        self.g.iter().filter(|&&v| v == r).count()
    }
}

/// Draws and grows one plan; `None` when this draw fails the checks.
fn try_plan(rng: &mut Rng, spec: &(Vec<SpecRoom>, bool)) -> Option<GridPlan> {
    let (mut rooms, hallway) = spec.clone();
    let cell = rng.range_f32(1.05, 1.2);
    let c2 = cell * cell;
    let total: f32 = rooms.iter().map(|r| r.target).sum::<f32>() * if hallway { 1.12 } else { 1.0 };
    let cells_total = (total / c2).round().max(9.0);
    // Outline: a rectangle with up to two corners cut away.
    let cuts = *[0usize, 1, 1, 2, 2].get(rng.below(5)).unwrap_or(&0);
    let mut cut_dims = Vec::new();
    let mut removed = 0.0;
    for _ in 0..cuts {
        let fx = rng.range_f32(0.25, 0.45);
        let fy = rng.range_f32(0.25, 0.45);
        removed += fx * fy;
        cut_dims.push((fx, fy));
    }
    let aspect = rng.range_f32(1.0, 1.6);
    let gross = cells_total / (1.0 - removed);
    let w = ((gross * aspect).sqrt().round() as usize).max(3);
    let h = ((gross / w as f32).round() as usize).max(3);
    let mut g = vec![-1i32; w * h];
    let corners = {
        let mut c = [0usize, 1, 2, 3];
        rng.shuffle(&mut c);
        c
    };
    for (k, (fx, fy)) in cut_dims.iter().enumerate() {
        let cw = ((w as f32 * fx).round() as usize).clamp(1, w - 2);
        let ch = ((h as f32 * fy).round() as usize).clamp(1, h - 2);
        let (xr, yr) = match corners[k] {
            0 => (0..cw, 0..ch),
            1 => (w - cw..w, 0..ch),
            2 => (0..cw, h - ch..h),
            _ => (w - cw..w, h - ch..h),
        };
        for y in yr.clone() {
            for x in xr.clone() {
                g[y * w + x] = -2;
            }
        }
    }
    let mut gr = Grower { rng, w, h, g };
    let long_x = w >= h;
    // Hallway: a one-cell corridor along the long axis.
    if hallway {
        let hall = rooms.len() as i32;
        let (len_axis, cross) = if long_x { (w, h) } else { (h, w) };
        let pos = gr
            .rng
            .range_usize(cross / 3, (2 * cross / 3).max(cross / 3));
        let span = ((len_axis as f32 * gr.rng.range_f32(0.5, 0.8)).round() as usize).max(2);
        let start = gr.rng.range_usize(0, len_axis.saturating_sub(span));
        let mut cells = Vec::new();
        for a in start..(start + span).min(len_axis) {
            let (x, y) = if long_x { (a, pos) } else { (pos, a) };
            if gr.get(x as i64, y as i64) == -1 {
                cells.push((x, y));
            }
        }
        if rooms.len() >= 9 && !cells.is_empty() {
            let (bx, by) = cells[gr.rng.below(cells.len())];
            let dir: i64 = if gr.rng.chance(0.5) { 1 } else { -1 };
            let blen = ((cross as f32 * gr.rng.range_f32(0.3, 0.5)).round() as i64).max(2);
            for k in 1..=blen {
                let (x, y) = if long_x {
                    (bx as i64, by as i64 + dir * k)
                } else {
                    (bx as i64 + dir * k, by as i64)
                };
                if gr.get(x, y) != -1 {
                    break;
                }
                cells.push((x as usize, y as usize));
            }
        }
        if cells.len() < 2 {
            return None;
        }
        for &(x, y) in &cells {
            gr.set(x, y, hall);
        }
        rooms.push(SpecRoom {
            kind: RoomKind::Hallway,
            target: cells.len() as f32 * c2,
            ensuite_of: None,
        });
    }
    let n_grow = if hallway {
        rooms.len() - 1
    } else {
        rooms.len()
    };
    // Seeds: public rooms towards the low end of the long axis, private
    // rooms towards the high end, spread apart.
    let front_low = gr.rng.chance(0.5);
    let mut seeds: Vec<(usize, usize)> = Vec::new();
    for i in 0..n_grow {
        let r = &rooms[i];
        let want = if r.public() { 0.15 } else { 0.8 };
        let want = if front_low { want } else { 1.0 - want };
        let mut best: Option<(f32, (usize, usize))> = None;
        for _ in 0..40 {
            let (x, y) = (gr.rng.below(w), gr.rng.below(h));
            if gr.get(x as i64, y as i64) != -1 || seeds.contains(&(x, y)) {
                continue;
            }
            let a = if long_x {
                x as f32 / w as f32
            } else {
                y as f32 / h as f32
            };
            let spread = seeds
                .iter()
                .map(|&(sx, sy)| (sx as f32 - x as f32).abs() + (sy as f32 - y as f32).abs())
                .fold(f32::INFINITY, f32::min)
                .min(6.0);
            let mut score = spread - 6.0 * (a - want).abs() + gr.rng.range_f32(0.0, 1.5);
            if let Some(b) = r.ensuite_of
                && let Some(&(bx, by)) = seeds.get(b)
            {
                let d = (bx as f32 - x as f32).abs() + (by as f32 - y as f32).abs();
                score = -(d - 2.5).abs() * 3.0;
            }
            if best.is_none_or(|b| score > b.0) {
                best = Some((score, (x, y)));
            }
        }
        let (_, s) = best?;
        seeds.push(s);
        gr.set(s.0, s.1, i as i32);
    }
    grow(&mut gr, &rooms, &seeds, c2)?;
    let nrooms = rooms.len();
    let owner: Vec<i32> = gr.g.iter().map(|&v| if v < 0 { -1 } else { v }).collect();
    let mut plan = GridPlan {
        cell,
        w,
        h,
        owner,
        rooms,
        open: Vec::new(),
        doors: Vec::new(),
    };
    // Checks.
    for i in 0..nrooms {
        let cells = plan.cells(i);
        let r = &plan.rooms[i];
        if cells.is_empty() {
            return None;
        }
        let area = cells.len() as f32 * c2;
        if r.kind != RoomKind::Hallway {
            if area < (0.45 * r.target).max(3.5) || area > 2.2 * r.target + 4.0 {
                return None;
            }
            if cells
                .iter()
                .any(|&(x, y)| spur_plan(&plan, x as i64, y as i64, i as i32))
            {
                return None;
            }
            if plan.rects(i).len() > 4 {
                return None;
            }
        }
        if !connected(&plan, i, &cells) {
            return None;
        }
    }
    place_openings(gr.rng, &mut plan)?;
    Some(plan)
}

/// Grows the seeded rooms: rectangles up to their targets, then strips
/// (L-shapes), then the remaining cells join a neighbour, then spurs move.
fn grow(gr: &mut Grower<'_>, rooms: &[SpecRoom], seeds: &[(usize, usize)], c2: f32) -> Option<()> {
    let (w, h) = (gr.w, gr.h);
    let n_grow = seeds.len();
    // Phase 1: rectangles.
    let mut rect: Vec<(i64, i64, i64, i64)> = seeds
        .iter()
        .map(|&(x, y)| (x as i64, y as i64, x as i64 + 1, y as i64 + 1))
        .collect();
    let mut active: Vec<bool> = vec![true; n_grow];
    loop {
        let opts: Vec<(usize, f32)> = (0..n_grow)
            .filter(|&i| active[i])
            .map(|i| {
                let area = gr.count(i as i32) as f32 * c2;
                (i, ((rooms[i].target - area) / rooms[i].target).max(0.01))
            })
            .collect();
        let Some(i) = weighted(gr.rng, &opts) else {
            break;
        };
        let (x0, y0, x1, y1) = rect[i];
        let mut dirs = DIRS;
        gr.rng.shuffle(&mut dirs);
        let mut grown = false;
        for (dx, dy) in dirs {
            let nr = (
                x0 + dx.min(0),
                y0 + dy.min(0),
                x1 + dx.max(0),
                y1 + dy.max(0),
            );
            let (nw, nh) = ((nr.2 - nr.0) as f32, (nr.3 - nr.1) as f32);
            if nw.max(nh) / nw.min(nh) > 2.0 && nw.min(nh) >= 2.0 {
                continue;
            }
            if nw * nh * c2 > rooms[i].target * 1.15 {
                continue;
            }
            let free = (nr.1..nr.3).all(|y| {
                (nr.0..nr.2).all(|x| {
                    let v = gr.get(x, y);
                    v == i as i32 || v == -1
                })
            });
            if free {
                for y in nr.1..nr.3 {
                    for x in nr.0..nr.2 {
                        gr.set(x as usize, y as usize, i as i32);
                    }
                }
                rect[i] = nr;
                grown = true;
                break;
            }
        }
        if !grown {
            active[i] = false;
        }
    }
    // Phase 2: L-shapes, a strip along one side at a time.
    let mut active: Vec<bool> = vec![true; n_grow];
    loop {
        let opts: Vec<(usize, f32)> = (0..n_grow)
            .filter(|&i| active[i])
            .map(|i| {
                let area = gr.count(i as i32) as f32 * c2;
                (i, ((rooms[i].target - area) / rooms[i].target).max(0.0))
            })
            .filter(|o| o.1 > 0.05)
            .collect();
        let Some(i) = weighted(gr.rng, &opts) else {
            break;
        };
        let me = i as i32;
        let area = gr.count(me) as f32 * c2;
        // Longest run of free cells along a side of the room.
        let mut best: Option<Vec<(usize, usize)>> = None;
        for (dx, dy) in DIRS {
            // Cells (x, y) free with the neighbour (x - dx, y - dy) in the room.
            let mut run: Vec<(usize, usize)> = Vec::new();
            let flush = |run: &mut Vec<(usize, usize)>, best: &mut Option<Vec<(usize, usize)>>| {
                if run.len() >= 2
                    && area + run.len() as f32 * c2 <= rooms[i].target * 1.2
                    && best.as_ref().is_none_or(|b| run.len() > b.len())
                {
                    *best = Some(run.clone());
                }
                run.clear();
            };
            if dx != 0 {
                for x in 0..w {
                    for y in 0..=h {
                        let ok = y < h
                            && gr.get(x as i64, y as i64) == -1
                            && gr.get(x as i64 - dx, y as i64) == me;
                        if ok {
                            run.push((x, y));
                        } else {
                            flush(&mut run, &mut best);
                        }
                    }
                }
            } else {
                for y in 0..h {
                    for x in 0..=w {
                        let ok = x < w
                            && gr.get(x as i64, y as i64) == -1
                            && gr.get(x as i64, y as i64 - dy) == me;
                        if ok {
                            run.push((x, y));
                        } else {
                            flush(&mut run, &mut best);
                        }
                    }
                }
            }
        }
        match best {
            Some(cells) => {
                for (x, y) in cells {
                    gr.set(x, y, me);
                }
            }
            None => active[i] = false,
        }
    }
    // Phase 3: the rest joins its neighbour with the largest deficit.
    loop {
        let mut changed = false;
        let mut any_free = false;
        for y in 0..h {
            for x in 0..w {
                if gr.get(x as i64, y as i64) != -1 {
                    continue;
                }
                any_free = true;
                let mut best: Option<(f32, i32)> = None;
                for (dx, dy) in DIRS {
                    let v = gr.get(x as i64 + dx, y as i64 + dy);
                    if v < 0 {
                        continue;
                    }
                    let r = &rooms[v as usize];
                    let ratio = gr.count(v) as f32 * c2 / r.target;
                    let pen = match r.kind {
                        RoomKind::Hallway => 0.6,
                        RoomKind::Bathroom => 0.8,
                        _ => 0.0,
                    };
                    let score = ratio + pen;
                    if best.is_none_or(|b| score < b.0) {
                        best = Some((score, v));
                    }
                }
                if let Some((_, v)) = best {
                    gr.set(x, y, v);
                    changed = true;
                }
            }
        }
        if !any_free {
            break;
        }
        if !changed {
            return None;
        }
    }
    // Spurs: cells of a non-hallway room in no 2x2 block of that room move
    // to a neighbour.
    let spur = |gr: &Grower, x: i64, y: i64, r: i32| -> bool {
        ![(0, 0), (-1, 0), (0, -1), (-1, -1)]
            .iter()
            .any(|&(ox, oy)| (0..2).all(|a| (0..2).all(|b| gr.get(x + ox + a, y + oy + b) == r)))
    };
    for _ in 0..6 {
        let mut moved = false;
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let r = gr.get(x, y);
                if r < 0 || rooms[r as usize].kind == RoomKind::Hallway || !spur(gr, x, y, r) {
                    continue;
                }
                let mut cands: Vec<i32> = DIRS
                    .iter()
                    .map(|(dx, dy)| gr.get(x + dx, y + dy))
                    .filter(|&v| v >= 0 && v != r)
                    .collect();
                cands.sort_by_key(|&v| {
                    (
                        rooms[v as usize].kind == RoomKind::Bathroom,
                        std::cmp::Reverse(rooms[v as usize].kind == RoomKind::Hallway),
                    )
                });
                if let Some(&v) = cands.first() {
                    gr.set(x as usize, y as usize, v);
                    moved = true;
                }
            }
        }
        if !moved {
            break;
        }
    }
    Some(())
}

fn spur_plan(p: &GridPlan, x: i64, y: i64, r: i32) -> bool {
    ![(0, 0), (-1, 0), (0, -1), (-1, -1)]
        .iter()
        .any(|&(ox, oy)| (0..2).all(|a| (0..2).all(|b| p.at(x + ox + a, y + oy + b) == r)))
}

fn connected(p: &GridPlan, r: usize, cells: &[(usize, usize)]) -> bool {
    let mut seen = vec![false; p.w * p.h];
    let mut stack = vec![cells[0]];
    seen[cells[0].1 * p.w + cells[0].0] = true;
    let mut n = 0;
    while let Some((x, y)) = stack.pop() {
        n += 1;
        for (dx, dy) in DIRS {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if p.at(nx, ny) == r as i32 && !seen[ny as usize * p.w + nx as usize] {
                seen[ny as usize * p.w + nx as usize] = true;
                stack.push((nx as usize, ny as usize));
            }
        }
    }
    n == cells.len()
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// The smallest shared-run length (cells) a door needs.
const DOOR_RUN: usize = 2;

fn place_openings(rng: &mut Rng, plan: &mut GridPlan) -> Option<()> {
    let n = plan.rooms.len();
    let mut runs: Vec<Vec<Vec<(bool, usize, usize, usize)>>> = vec![vec![Vec::new(); n]; n];
    for a in 0..n {
        for b in a + 1..n {
            let r = plan.runs(a, b);
            runs[a][b] = r.clone();
            runs[b][a] = r;
        }
    }
    let longest = |a: usize, b: usize| runs[a][b].iter().map(|r| r.3 - r.2).max().unwrap_or(0);
    let mut parent: Vec<usize> = (0..n).collect();
    // Open plan between living room, kitchen and dining room.
    for a in 0..n {
        for b in a + 1..n {
            use RoomKind::*;
            let (ka, kb) = (plan.rooms[a].kind, plan.rooms[b].kind);
            let p = match (ka.min(kb), ka.max(kb)) {
                (LivingRoom, Kitchen) => 0.55,
                (LivingRoom, DiningRoom) => 0.6,
                (Kitchen, DiningRoom) => 0.6,
                _ => 0.0,
            };
            if p > 0.0 && longest(a, b) >= DOOR_RUN && rng.chance(p) {
                plan.open.push([a, b]);
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                parent[ra] = rb;
            }
        }
    }
    let mut doors: Vec<[usize; 2]> = Vec::new();
    let add = |doors: &mut Vec<[usize; 2]>, parent: &mut Vec<usize>, a: usize, b: usize| {
        doors.push([a, b]);
        let (ra, rb) = (find(parent, a), find(parent, b));
        parent[ra] = rb;
    };
    let hall = plan.rooms.iter().position(|r| r.kind == RoomKind::Hallway);
    // Each room's own door, by preference.
    for i in 0..n {
        let r = plan.rooms[i].clone();
        if r.kind == RoomKind::Hallway {
            continue;
        }
        if let Some(b) = r.ensuite_of
            && longest(i, b) >= DOOR_RUN
        {
            add(&mut doors, &mut parent, i, b);
            continue;
        }
        let rank = |k: RoomKind| -> Option<u32> {
            use RoomKind::*;
            let private = matches!(r.kind, Bedroom | Office | Bathroom);
            match k {
                Hallway => Some(0),
                LivingRoom => Some(if private { 1 } else { 0 }),
                DiningRoom => Some(2),
                Kitchen if r.kind != Bathroom => Some(3),
                Office if !private => Some(4),
                Bedroom if r.kind == Bathroom => Some(5),
                _ if !private => Some(6),
                _ => None,
            }
        };
        if !plan.rooms[i].public() || !plan.open.iter().any(|p| p.contains(&i)) {
            let mut best: Option<(u32, usize, usize)> = None;
            for j in 0..n {
                if j == i || longest(i, j) < DOOR_RUN || plan.rooms[j].ensuite_of.is_some() {
                    continue;
                }
                let Some(k) = rank(plan.rooms[j].kind) else {
                    continue;
                };
                let key = (k, usize::MAX - longest(i, j), j);
                if best.is_none_or(|b| key < b) {
                    best = Some(key);
                }
            }
            if let Some((_, _, j)) = best
                && !doors.contains(&[j, i])
            {
                add(&mut doors, &mut parent, i, j);
            }
        }
    }
    if let Some(hx) = hall {
        // Public rooms next to the hallway open onto it.
        for i in 0..n {
            if i != hx
                && plan.rooms[i].public()
                && longest(i, hx) >= DOOR_RUN
                && !doors.iter().any(|d| d.contains(&i) && d.contains(&hx))
                && (find(&mut parent, i) != find(&mut parent, hx) || rng.chance(0.3))
            {
                add(&mut doors, &mut parent, i, hx);
            }
        }
    }
    // Repair: join the components, bathrooms last.
    loop {
        let root = find(&mut parent, 0);
        if (0..n).all(|i| find(&mut parent, i) == root) {
            break;
        }
        let mut best: Option<(u32, usize, usize)> = None;
        for a in 0..n {
            for b in 0..n {
                if a == b
                    || longest(a, b) < DOOR_RUN
                    || find(&mut parent, a) == find(&mut parent, b)
                {
                    continue;
                }
                let cost = |k: RoomKind| match k {
                    RoomKind::Bathroom => 10,
                    RoomKind::Bedroom | RoomKind::Office => 3,
                    _ => 0,
                };
                let c = cost(plan.rooms[a].kind) + cost(plan.rooms[b].kind);
                if best.is_none_or(|x| c < x.0) {
                    best = Some((c, a, b));
                }
            }
        }
        let (_, a, b) = best?;
        add(&mut doors, &mut parent, a, b);
    }
    // A few loops between public rooms.
    for a in 0..n {
        for b in a + 1..n {
            if plan.rooms[a].public()
                && plan.rooms[b].public()
                && !plan.is_open(a, b)
                && !doors.iter().any(|d| d.contains(&a) && d.contains(&b))
                && longest(a, b) >= DOOR_RUN
                && rng.chance(0.25)
            {
                doors.push([a, b]);
            }
        }
    }
    // Positions: on the pair's longest run, clear of the run's ends.
    for [a, b] in doors {
        let r = runs[a][b]
            .iter()
            .copied()
            .max_by_key(|r| (r.3 - r.2, r.1))?;
        let width = rng.range_f32(0.85, 0.95);
        let margin = width / 2.0 + 0.05 + 0.06 + 0.1;
        let (lo, hi) = (
            r.2 as f32 * plan.cell + margin,
            r.3 as f32 * plan.cell - margin,
        );
        if hi < lo {
            return None;
        }
        plan.doors.push(PlanDoor {
            rooms: [a, b],
            vertical: r.0,
            line: r.1,
            along: rng.range_f32(lo, hi),
            width,
        });
    }
    Some(())
}

/// A floor plan: draws a spec, then grows plans for it until one passes
/// its checks (at most 300 growths, then `None`). The spec is kept across
/// growths so that big houses, which fail more often, are not drawn less
/// often than their weight.
pub(crate) fn grid_plan(rng: &mut Rng, min_rooms: usize, max_rooms: usize) -> Option<GridPlan> {
    let spec = draw_spec(rng, min_rooms, max_rooms);
    for _ in 0..300 {
        if let Some(p) = try_plan(rng, &spec) {
            return Some(p);
        }
    }
    None
}
