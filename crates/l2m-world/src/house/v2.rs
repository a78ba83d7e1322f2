//! World v2 houses: grid floor plans ([`super::plan`]), probabilistic
//! furnishing with clutter, and appearance from a per-house material
//! library under per-room lighting.
//!
//! [`generate_house_v2`] turns `(name, seed, config)` into a scene of
//! format version 2 (`docs/formats.md`):
//!
//! * **Rooms** are unions of grid rectangles up to the wall centre lines
//!   (`rooms[].parts`); walls are two half-thickness `structure` slabs per
//!   wall, one facing each side, each an instance of the room it faces (the
//!   outer face has no room), so each room has its own paint. Rooms that are
//!   open to each other (open-plan living room, kitchen and dining room)
//!   have no wall between them.
//! * **Furniture.** Each rectangle of a room is furnished by the same
//!   placement engine as world v1 (clearance and connectivity checks), with
//!   the stretches open to the rest of the room treated as openings. Only a
//!   room's defining object is guaranteed (bed, toilet, counter with
//!   cabinets, sofa, table with chairs, desk with chair); every other group
//!   is drawn with its own probability and count, and every goal category
//!   also appears, rarely, in rooms of other kinds. Small clutter goes on
//!   tables, counters and cabinets and against walls.
//! * **Appearance.** A house style draws woods, fabrics, leathers, metals,
//!   ceramics, stones, glass, foliage, wall paints and floors; each object
//!   draws its materials from the options of its class (chairs of wood,
//!   fabric, leather, metal or paint; sofas of fabric or leather; ...), so
//!   many classes share each material and colour says little about class.
//!   Lighting is one directional light per house plus an ambient level per
//!   room.

use glam::{Vec2, Vec3};
use l2m_core::{Rng, SemanticClass as C};
use std::f32::consts::{FRAC_PI_2, PI};

use super::plan::{GridPlan, grid_plan};
use super::*;
use crate::scene::{Lighting, Material, MaterialKind, SCENE_FORMAT_VERSION_2};

/// Room counts of world v2 (hallway excluded).
pub const MIN_ROOMS_V2: usize = 3;
/// Most rooms of a world-v2 house (hallway excluded).
pub const MAX_ROOMS_V2: usize = 14;

/// Generates the world-v2 house for `(name, seed, cfg)`; the same arguments
/// always give the same scene. `cfg`'s room counts are ignored (world v2
/// draws 3 to 14 rooms); its wall, door and agent sizes apply.
///
/// # Panics
/// If `cfg` is invalid ([`HouseConfig::validate`]).
pub fn generate_house_v2(name: &str, seed: u64, cfg: &HouseConfig) -> Scene {
    if let Err(e) = cfg.validate() {
        panic!("generate_house_v2: {e}");
    }
    let mut attempt = 0u64;
    loop {
        let mut rng = Rng::derive(seed, 0x5632_0000 + attempt);
        // A plan whose furniture misses a room's defining object is
        // redrawn too.
        if let Some(plan) = grid_plan(&mut rng, MIN_ROOMS_V2, MAX_ROOMS_V2)
            && let Some(scene) = assemble(name, seed, cfg, &plan, &mut rng)
        {
            return scene;
        }
        attempt += 1;
    }
}

// ---------------------------------------------------------------------------
// Style
// ---------------------------------------------------------------------------

/// Material roles: what an object part may be made of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Wood,
    Fabric,
    Leather,
    Metal,
    Ceramic,
    Painted,
    Stone,
    Glass,
    Screen,
    Foliage,
    Art,
}

struct Style {
    materials: Vec<Material>,
    by_role: Vec<(Role, Vec<u32>)>,
    walls: Vec<u32>,
    exterior: u32,
    wood_floors: Vec<u32>,
    tile_floors: Vec<u32>,
    carpets: Vec<u32>,
}

fn hsv(h: f32, s: f32, v: f32) -> [f32; 3] {
    let h = h.rem_euclid(1.0) * 6.0;
    let i = h.floor() as i32;
    let f = h - i as f32;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match i {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

impl Style {
    fn draw(rng: &mut Rng) -> Style {
        let mut st = Style {
            materials: Vec::new(),
            by_role: Vec::new(),
            walls: Vec::new(),
            exterior: 0,
            wood_floors: Vec::new(),
            tile_floors: Vec::new(),
            carpets: Vec::new(),
        };
        let add =
            |st: &mut Style, kind: MaterialKind, colour: [f32; 3], freq: f32, contrast: f32| {
                st.materials.push(Material {
                    kind,
                    colour: colour.map(|c| c.clamp(0.02, 0.98)),
                    frequency: freq,
                    contrast,
                });
                (st.materials.len() - 1) as u32
            };
        let wood_tone = |rng: &mut Rng| {
            hsv(
                rng.range_f32(0.05, 0.11),
                rng.range_f32(0.3, 0.65),
                rng.range_f32(0.25, 0.85),
            )
        };
        let any_colour = |rng: &mut Rng, s: (f32, f32), v: (f32, f32)| {
            hsv(rng.f32(), rng.range_f32(s.0, s.1), rng.range_f32(v.0, v.1))
        };
        let role = |st: &mut Style, r: Role, ids: Vec<u32>| st.by_role.push((r, ids));
        let woods = (0..3)
            .map(|_| {
                let c = wood_tone(rng);
                let f = rng.range_f32(4.0, 9.0);
                add(&mut st, MaterialKind::Wood, c, f, rng.range_f32(0.12, 0.25))
            })
            .collect();
        role(&mut st, Role::Wood, woods);
        let fabrics = (0..4)
            .map(|_| {
                let c = any_colour(rng, (0.1, 0.65), (0.25, 0.85));
                let f = rng.range_f32(18.0, 32.0);
                add(
                    &mut st,
                    MaterialKind::Fabric,
                    c,
                    f,
                    rng.range_f32(0.08, 0.16),
                )
            })
            .collect();
        role(&mut st, Role::Fabric, fabrics);
        let leathers = (0..2)
            .map(|_| {
                let c = if rng.chance(0.3) {
                    hsv(0.0, 0.0, rng.range_f32(0.08, 0.2))
                } else {
                    hsv(
                        rng.range_f32(0.03, 0.1),
                        rng.range_f32(0.4, 0.7),
                        rng.range_f32(0.2, 0.6),
                    )
                };
                add(
                    &mut st,
                    MaterialKind::Leather,
                    c,
                    rng.range_f32(3.0, 6.0),
                    0.12,
                )
            })
            .collect();
        role(&mut st, Role::Leather, leathers);
        let metals = (0..2)
            .map(|_| {
                let c = match rng.below(3) {
                    0 => [0.72, 0.72, 0.74],
                    1 => [0.22, 0.22, 0.24],
                    _ => [0.70, 0.58, 0.33],
                };
                add(&mut st, MaterialKind::Metal, c, 2.0, 0.05)
            })
            .collect();
        role(&mut st, Role::Metal, metals);
        let ceramics = (0..2)
            .map(|k| {
                let c = if k == 0 || rng.chance(0.7) {
                    hsv(
                        rng.f32(),
                        rng.range_f32(0.0, 0.06),
                        rng.range_f32(0.85, 0.97),
                    )
                } else {
                    any_colour(rng, (0.1, 0.3), (0.6, 0.9))
                };
                add(&mut st, MaterialKind::Ceramic, c, 3.0, 0.03)
            })
            .collect();
        role(&mut st, Role::Ceramic, ceramics);
        let paints: Vec<u32> = (0..4)
            .map(|_| {
                let c = if rng.chance(0.75) {
                    hsv(
                        rng.f32(),
                        rng.range_f32(0.0, 0.12),
                        rng.range_f32(0.75, 0.95),
                    )
                } else {
                    any_colour(rng, (0.15, 0.5), (0.35, 0.8))
                };
                add(&mut st, MaterialKind::Painted, c, 1.5, 0.05)
            })
            .collect();
        role(&mut st, Role::Painted, paints);
        let stones = (0..2)
            .map(|_| {
                let c = hsv(
                    rng.range_f32(0.0, 0.15),
                    rng.range_f32(0.0, 0.2),
                    rng.range_f32(0.3, 0.9),
                );
                add(
                    &mut st,
                    MaterialKind::Stone,
                    c,
                    rng.range_f32(5.0, 12.0),
                    rng.range_f32(0.15, 0.3),
                )
            })
            .collect();
        role(&mut st, Role::Stone, stones);
        let glass = add(&mut st, MaterialKind::Glass, [0.55, 0.65, 0.7], 1.0, 0.02);
        role(&mut st, Role::Glass, vec![glass]);
        let screen = add(&mut st, MaterialKind::Glass, [0.06, 0.07, 0.08], 1.0, 0.03);
        role(&mut st, Role::Screen, vec![screen]);
        let leaves = (0..2)
            .map(|_| {
                let c = hsv(
                    rng.range_f32(0.22, 0.4),
                    rng.range_f32(0.35, 0.75),
                    rng.range_f32(0.2, 0.6),
                );
                add(&mut st, MaterialKind::Foliage, c, 14.0, 0.4)
            })
            .collect();
        role(&mut st, Role::Foliage, leaves);
        let art = (0..4)
            .map(|_| {
                let c = any_colour(rng, (0.2, 0.9), (0.2, 0.9));
                add(&mut st, MaterialKind::Painted, c, 12.0, 0.45)
            })
            .collect();
        role(&mut st, Role::Art, art);
        st.walls = (0..5)
            .map(|_| {
                let c = if rng.chance(0.7) {
                    hsv(
                        rng.f32(),
                        rng.range_f32(0.0, 0.15),
                        rng.range_f32(0.72, 0.95),
                    )
                } else {
                    any_colour(rng, (0.15, 0.55), (0.4, 0.85))
                };
                add(&mut st, MaterialKind::Painted, c, 1.6, 0.06)
            })
            .collect();
        st.exterior = add(&mut st, MaterialKind::Painted, [0.8, 0.8, 0.78], 1.6, 0.06);
        st.wood_floors = (0..2)
            .map(|_| {
                let c = wood_tone(rng);
                add(&mut st, MaterialKind::Wood, c, rng.range_f32(2.5, 5.0), 0.2)
            })
            .collect();
        st.tile_floors = (0..2)
            .map(|_| {
                let c = hsv(rng.f32(), rng.range_f32(0.0, 0.2), rng.range_f32(0.35, 0.9));
                let kind = if rng.chance(0.5) {
                    MaterialKind::Stone
                } else {
                    MaterialKind::Ceramic
                };
                add(&mut st, kind, c, rng.range_f32(3.0, 7.0), 0.15)
            })
            .collect();
        st.carpets = (0..2)
            .map(|_| {
                let c = any_colour(rng, (0.05, 0.45), (0.3, 0.8));
                add(&mut st, MaterialKind::Fabric, c, 20.0, 0.12)
            })
            .collect();
        st
    }

    fn pick(&self, rng: &mut Rng, roles: &[Role]) -> u32 {
        let role = roles[rng.below(roles.len())];
        let ids = self
            .by_role
            .iter()
            .find(|(r, _)| *r == role)
            .map(|(_, v)| v.as_slice())
            .unwrap_or(&[]);
        ids.get(rng.below(ids.len().max(1))).copied().unwrap_or(0)
    }

    /// Material options of a class: `(main, frame)` (frames are the thin
    /// boxes: legs, rails).
    fn roles(class: C) -> (&'static [Role], &'static [Role]) {
        use Role::*;
        match class {
            C::Chair => (
                &[Wood, Fabric, Leather, Painted, Metal],
                &[Wood, Metal, Painted],
            ),
            C::Table => (
                &[Wood, Wood, Stone, Glass, Painted],
                &[Wood, Metal, Painted],
            ),
            C::Cushion | C::Clothes | C::Towel => (&[Fabric], &[Fabric]),
            C::Sofa | C::Seating => (&[Fabric, Fabric, Leather], &[Wood, Metal]),
            C::Bed => (&[Fabric, Wood], &[Wood, Metal]),
            C::Counter => (&[Stone, Wood, Painted], &[Wood, Painted]),
            C::Cabinet | C::ChestOfDrawers => (&[Wood, Painted, Wood], &[Wood, Metal]),
            C::Toilet | C::Sink | C::Bathtub => (&[Ceramic], &[Metal, Ceramic]),
            C::Shower => (&[Glass, Ceramic], &[Metal]),
            C::Plant => (&[Foliage], &[Ceramic, Stone, Painted]),
            C::TvMonitor => (&[Screen], &[Metal, Painted]),
            C::Appliances => (&[Metal, Painted], &[Metal]),
            C::Picture => (&[Art], &[Wood, Metal]),
            C::Fireplace => (&[Stone, Painted, Stone], &[Stone, Metal]),
            C::Door => (&[Wood, Painted], &[Wood, Painted]),
            C::Stool => (&[Wood, Metal, Leather], &[Metal, Wood]),
            C::GymEquipment => (&[Metal, Painted], &[Metal]),
            _ => (
                &[Wood, Painted, Metal, Fabric, Ceramic, Stone],
                &[Wood, Metal],
            ),
        }
    }

    /// Materials for the boxes of one instance.
    fn dress(&self, rng: &mut Rng, class: C, solids: &mut [Solid]) {
        let (main, frame) = Self::roles(class);
        let m = self.pick(rng, main);
        let f = self.pick(rng, frame);
        // Beds: the first box is the frame, the second the bedding.
        let bedding = self.pick(rng, &[Role::Fabric]);
        for (k, s) in solids.iter_mut().enumerate() {
            let h = s.half_extents;
            let thin = h[0].min(h[1]) < 0.05 && h[2] > 2.0 * h[0].min(h[1]);
            let mut mat = if thin { f } else { m };
            if class == C::Bed && k == 1 {
                mat = bedding;
            }
            if class == C::Plant && k == 0 {
                mat = f;
            }
            if class == C::TvMonitor && h[0].max(h[1]) < 0.2 {
                mat = f;
            }
            s.material = Some(mat);
        }
    }
}

// ---------------------------------------------------------------------------
// Assembly
// ---------------------------------------------------------------------------

struct Out {
    instances: Vec<Instance>,
    solids: Vec<Solid>,
}

impl Out {
    fn push(&mut self, class: C, room: Option<u32>, boxes: Vec<Solid>) {
        let id = self.instances.len() as u32;
        self.instances.push(Instance { id, class, room });
        for mut b in boxes {
            b.instance = id;
            b.class = class;
            self.solids.push(b);
        }
    }
}

fn slab(x0: f32, y0: f32, x1: f32, y1: f32, h: f32, material: u32) -> Solid {
    Solid {
        center: [(x0 + x1) / 2.0, (y0 + y1) / 2.0, h / 2.0],
        half_extents: [(x1 - x0) / 2.0, (y1 - y0) / 2.0, h / 2.0],
        yaw: 0.0,
        class: C::Structure,
        instance: 0,
        material: Some(material),
    }
}

/// Interval `lo..hi` minus `cuts`.
fn minus(lo: f32, hi: f32, cuts: &[(f32, f32)]) -> Vec<(f32, f32)> {
    let mut v = vec![(lo, hi)];
    for &(a, b) in cuts {
        let mut out = Vec::new();
        for (x, y) in v {
            if b <= x || a >= y {
                out.push((x, y));
                continue;
            }
            if a > x {
                out.push((x, a));
            }
            if b < y {
                out.push((b, y));
            }
        }
        v = out;
    }
    v.retain(|(a, b)| b - a > 1e-3);
    v
}

fn assemble(
    name: &str,
    seed: u64,
    cfg: &HouseConfig,
    plan: &GridPlan,
    rng: &mut Rng,
) -> Option<Scene> {
    // Streams for this attempt: style, doors, one per room.
    let hs = rng.next_u64();
    let c = plan.cell;
    let t = cfg.wall_thickness;
    let h = cfg.ceiling_height;
    let mut srng = Rng::derive(hs, 0x5354_594C);
    let style = Style::draw(&mut srng);
    let n = plan.rooms.len();
    // Rooms.
    let mut wall_paint = Vec::with_capacity(n);
    let mut rooms = Vec::with_capacity(n);
    for (i, r) in plan.rooms.iter().enumerate() {
        let parts: Vec<[f32; 4]> = plan
            .rects(i)
            .iter()
            .map(|&(x0, y0, x1, y1)| [x0 as f32 * c, y0 as f32 * c, x1 as f32 * c, y1 as f32 * c])
            .collect();
        let mut lo = Vec2::splat(f32::INFINITY);
        let mut hi = Vec2::splat(f32::NEG_INFINITY);
        for p in &parts {
            lo = lo.min(Vec2::new(p[0], p[1]));
            hi = hi.max(Vec2::new(p[2], p[3]));
        }
        let floors = match r.kind {
            RoomKind::Bathroom => &style.tile_floors,
            RoomKind::Kitchen => {
                if srng.chance(0.7) {
                    &style.tile_floors
                } else {
                    &style.wood_floors
                }
            }
            RoomKind::Bedroom | RoomKind::Office => {
                if srng.chance(0.4) {
                    &style.carpets
                } else {
                    &style.wood_floors
                }
            }
            _ => {
                if srng.chance(0.8) {
                    &style.wood_floors
                } else {
                    &style.tile_floors
                }
            }
        };
        let floor = floors[srng.below(floors.len())];
        wall_paint.push(match r.kind {
            RoomKind::Bathroom | RoomKind::Kitchen if srng.chance(0.5) => style.tile_floors[0],
            _ => style.walls[srng.below(style.walls.len())],
        });
        rooms.push(Room {
            id: i as u32,
            kind: r.kind,
            min: lo.to_array(),
            max: hi.to_array(),
            parts,
            floor_material: Some(floor),
            ambient: Some(srng.range_f32(0.25, 0.48)),
        });
    }
    let doors: Vec<Door> = plan
        .doors
        .iter()
        .enumerate()
        .map(|(i, d)| Door {
            id: i as u32,
            rooms: [d.rooms[0] as u32, d.rooms[1] as u32],
            center: if d.vertical {
                [d.line as f32 * c, d.along]
            } else {
                [d.along, d.line as f32 * c]
            },
            width: d.width,
            depth: t,
            yaw: if d.vertical { FRAC_PI_2 } else { 0.0 },
        })
        .collect();
    let mut out = Out {
        instances: Vec::new(),
        solids: Vec::new(),
    };
    walls(plan, &doors, cfg, &style, &wall_paint, &mut out);
    // Door frames.
    let mut drng = Rng::derive(hs, 0x444F_4F52);
    for d in &doors {
        let mut frame = door_frame(d, cfg);
        style.dress(&mut drng, C::Door, &mut frame);
        out.push(C::Door, Some(d.rooms[0]), frame);
    }
    // Furniture, one rectangle at a time.
    for i in 0..n {
        let mut frng = Rng::derive(hs, 2000 + i as u64);
        let mut parts: Vec<(f32, Vec2, Vec2, [Vec<(f32, f32)>; 4])> = plan
            .rects(i)
            .iter()
            .map(|&rc| {
                let (lo, hi, gaps) = interior(plan, i, rc, &doors, t);
                ((hi.x - lo.x) * (hi.y - lo.y), lo, hi, gaps)
            })
            .collect();
        parts.sort_by(|a, b| b.0.total_cmp(&a.0));
        let kind = plan.rooms[i].kind;
        let ctx = RoomCtx {
            kind,
            has_kitchen: plan.rooms.iter().any(|r| r.kind == RoomKind::Kitchen),
        };
        let mut defined = false;
        let mut objects: Vec<(C, Vec<Solid>)> = Vec::new();
        for (k, (_, lo, hi, gaps)) in parts.iter().enumerate() {
            let mut f = Furnisher::with_rect(cfg, *lo, *hi, gaps.clone());
            if !defined {
                defined = f.defining(&mut frng, &ctx);
            }
            f.extras(&mut frng, &ctx, k == 0);
            f.clutter(&mut frng);
            objects.append(&mut f.objects);
        }
        if !defined {
            return None;
        }
        for (class, mut boxes) in objects {
            style.dress(&mut frng, class, &mut boxes);
            out.push(class, Some(i as u32), boxes);
        }
    }
    let el = srng.range_f32(0.6, 1.2);
    let az = srng.range_f32(-PI, PI);
    let dir = Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()).normalize();
    Some(Scene {
        format_version: SCENE_FORMAT_VERSION_2,
        name: name.to_string(),
        seed,
        ceiling_height: h,
        rooms,
        doors,
        instances: out.instances,
        solids: out.solids,
        materials: style.materials,
        lighting: Some(Lighting {
            direction: dir.to_array(),
            intensity: srng.range_f32(0.45, 0.65),
            ambient: 0.35,
        }),
    })
}

/// Walls: every grid edge between cells that are neither the same room nor
/// open to each other; half a wall on each side, cut at doors.
fn walls(
    plan: &GridPlan,
    doors: &[Door],
    cfg: &HouseConfig,
    style: &Style,
    wall_paint: &[u32],
    out: &mut Out,
) {
    let (c, t, h) = (plan.cell, cfg.wall_thickness, cfg.ceiling_height);
    // Walls: every grid edge between cells that are neither the same room
    // nor open to each other; half a wall on each side.
    let is_wall =
        |a: i32, b: i32| a != b && !(a >= 0 && b >= 0 && plan.is_open(a as usize, b as usize));
    for vertical in [true, false] {
        let (lines, len) = if vertical {
            (plan.w + 1, plan.h)
        } else {
            (plan.h + 1, plan.w)
        };
        for line in 0..lines {
            let pair = |k: usize| -> (i32, i32) {
                if vertical {
                    (
                        plan.at(line as i64 - 1, k as i64),
                        plan.at(line as i64, k as i64),
                    )
                } else {
                    (
                        plan.at(k as i64, line as i64 - 1),
                        plan.at(k as i64, line as i64),
                    )
                }
            };
            let mut k = 0;
            while k < len {
                let (a, b) = pair(k);
                if !is_wall(a, b) {
                    k += 1;
                    continue;
                }
                let mut e = k + 1;
                while e < len && pair(e) == (a, b) {
                    e += 1;
                }
                let x = line as f32 * c;
                let gaps: Vec<(f32, f32)> = doors
                    .iter()
                    .filter(|d| (d.yaw != 0.0) == vertical)
                    .filter(|d| {
                        let across = if vertical { d.center[0] } else { d.center[1] };
                        (across - x).abs() < 1e-3
                    })
                    .map(|d| {
                        let al = if vertical { d.center[1] } else { d.center[0] };
                        (
                            al - d.width / 2.0 - cfg.door_frame,
                            al + d.width / 2.0 + cfg.door_frame,
                        )
                    })
                    .collect();
                let (s0, s1) = (k as f32 * c - t / 2.0, e as f32 * c + t / 2.0);
                for (side, room) in [(-1.0f32, a), (1.0, b)] {
                    let material = if room >= 0 {
                        wall_paint[room as usize]
                    } else {
                        style.exterior
                    };
                    let (q0, q1) = if side < 0.0 {
                        (x - t / 2.0, x)
                    } else {
                        (x, x + t / 2.0)
                    };
                    for (u0, u1) in minus(s0, s1, &gaps) {
                        let s = if vertical {
                            slab(q0, u0, q1, u1, h, material)
                        } else {
                            slab(u0, q0, u1, q1, h, material)
                        };
                        out.push(C::Structure, (room >= 0).then_some(room as u32), vec![s]);
                    }
                }
                k = e;
            }
        }
    }
}

/// The furnishable interior of grid rectangle `rc` of room `r` (inset by
/// half a wall where the side has a wall) and its openings per side, in
/// the side coordinates of [`sides`].
fn interior(
    plan: &GridPlan,
    r: usize,
    rc: (usize, usize, usize, usize),
    doors: &[Door],
    t: f32,
) -> (Vec2, Vec2, [Vec<(f32, f32)>; 4]) {
    let c = plan.cell;
    let (x0, y0, x1, y1) = (rc.0 as i64, rc.1 as i64, rc.2 as i64, rc.3 as i64);
    let me = r as i32;
    let open = |o: i32| o == me || (o >= 0 && plan.is_open(o as usize, r));
    // Per side: (neighbour cell of each edge, world along-coordinate range).
    let edges = |s: usize| -> Vec<(i32, f32, f32)> {
        match s {
            0 => (x0..x1)
                .map(|x| (plan.at(x, y0 - 1), x as f32 * c, (x + 1) as f32 * c))
                .collect(),
            1 => (y0..y1)
                .map(|y| (plan.at(x1, y), y as f32 * c, (y + 1) as f32 * c))
                .collect(),
            2 => (x0..x1)
                .map(|x| (plan.at(x, y1), x as f32 * c, (x + 1) as f32 * c))
                .collect(),
            _ => (y0..y1)
                .map(|y| (plan.at(x0 - 1, y), y as f32 * c, (y + 1) as f32 * c))
                .collect(),
        }
    };
    let inset: Vec<f32> = (0..4)
        .map(|s| {
            if edges(s).iter().any(|e| !open(e.0)) {
                t / 2.0
            } else {
                0.0
            }
        })
        .collect();
    let lo = Vec2::new(x0 as f32 * c + inset[3], y0 as f32 * c + inset[0]);
    let hi = Vec2::new(x1 as f32 * c - inset[1], y1 as f32 * c - inset[2]);
    let sd = sides(lo, hi);
    let mut gaps: [Vec<(f32, f32)>; 4] = Default::default();
    for s in 0..4 {
        // World along-coordinate -> side u.
        let to_u = |a: f32| match s {
            0 => a - lo.x,
            1 => a - lo.y,
            2 => hi.x - a,
            _ => hi.y - a,
        };
        let len = sd[s].len;
        let mut iv: Vec<(f32, f32)> = Vec::new();
        for (o, a0, a1) in edges(s) {
            if open(o) {
                let (u0, u1) = (to_u(a0), to_u(a1));
                iv.push((u0.min(u1).max(0.0), u0.max(u1).min(len)));
            }
        }
        let line_pos = match s {
            0 => y0 as f32 * c,
            1 => x1 as f32 * c,
            2 => y1 as f32 * c,
            _ => x0 as f32 * c,
        };
        let side_vertical = s % 2 == 1;
        for d in doors {
            if !d.rooms.contains(&(r as u32)) || (d.yaw != 0.0) != side_vertical {
                continue;
            }
            let (across, along) = if side_vertical {
                (d.center[0], d.center[1])
            } else {
                (d.center[1], d.center[0])
            };
            if (across - line_pos).abs() > 1e-3 {
                continue;
            }
            let u = to_u(along);
            if u > 0.0 && u < len {
                iv.push((u - d.width / 2.0, u + d.width / 2.0));
            }
        }
        iv.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut merged: Vec<(f32, f32)> = Vec::new();
        for (a, b) in iv {
            match merged.last_mut() {
                Some(l) if a <= l.1 + 1e-3 => l.1 = l.1.max(b),
                _ => merged.push((a, b)),
            }
        }
        gaps[s] = merged;
    }
    (lo, hi, gaps)
}

// ---------------------------------------------------------------------------
// Furnishing
// ---------------------------------------------------------------------------

struct RoomCtx {
    kind: RoomKind,
    has_kitchen: bool,
}

/// A sofa `w` wide with `cushions` cushions on it, sometimes a sectional.
fn sofa_v2(rng: &mut Rng, w: f32, cushions: usize) -> Group {
    let d = rng.range_f32(0.82, 0.98);
    let (hw, hd) = (w / 2.0, d / 2.0);
    let back = rng.range_f32(0.75, 0.95);
    let arm = rng.range_f32(0.55, 0.68);
    let mut b = vec![
        lb(0.0, 0.1, hw - 0.2, hd - 0.1, 0.1, 0.42),
        lb(0.0, -hd + 0.1, hw, 0.1, 0.1, back),
        lb(-hw + 0.1, 0.1, 0.1, hd - 0.1, 0.1, arm),
        lb(hw - 0.1, 0.1, 0.1, hd - 0.1, 0.1, arm),
    ];
    if rng.chance(0.25) {
        // A chaise on one end: a sectional.
        let s = if rng.chance(0.5) { 1.0 } else { -1.0 };
        b.push(lb(s * (hw - 0.45), hd + 0.4, 0.35, 0.4, 0.1, 0.42));
    }
    b.extend(legs4(hw, hd, 0.06, 0.03, 0.1));
    let mut g = Group::one(C::Sofa, b);
    let seat = w - 0.4;
    // At most one 0.4 m cushion per half metre of seat, clear of the arms.
    let cushions = cushions.min((seat / 0.5).floor() as usize);
    for i in 0..cushions {
        let x = -seat / 2.0 + seat * (i as f32 + 0.5) / cushions as f32;
        g = g.add(cushion_upright(x, -hd + 0.28, 0.42), Vec2::ZERO, 0.0);
    }
    g
}

/// A bed `w` wide, with pillows only sometimes.
fn bed_v2(rng: &mut Rng, w: f32) -> Group {
    let l = rng.range_f32(1.95, 2.15);
    let (hw, hl) = (w / 2.0, l / 2.0);
    let head = rng.range_f32(0.8, 1.3);
    let mut b = vec![
        lb(0.0, 0.02, hw, hl - 0.02, 0.08, 0.32),
        lb(
            0.0,
            0.03,
            hw - 0.02,
            hl - 0.06,
            0.32,
            rng.range_f32(0.5, 0.6),
        ),
        lb(0.0, -hl + 0.03, hw + 0.03, 0.03, 0.0, head),
    ];
    b.extend(legs4(hw, hl, 0.06, 0.04, 0.08));
    let mut g = Group::one(C::Bed, b);
    if rng.chance(0.6) {
        let pillows = if w > 1.2 { 2 } else { 1 };
        for i in 0..pillows {
            let x = if pillows == 1 {
                0.0
            } else {
                (i as f32 - 0.5) * (w / 2.0)
            };
            g = g.add(
                Group::one(C::Cushion, vec![lb(x, -hl + 0.3, 0.25, 0.16, 0.6, 0.72)]),
                Vec2::ZERO,
                0.0,
            );
        }
    }
    if rng.chance(0.3) {
        g = g.add(
            Group::one(C::Clothes, vec![lb(0.1, hl - 0.35, 0.22, 0.16, 0.6, 0.67)]),
            Vec2::ZERO,
            0.0,
        );
    }
    g
}

/// A table in one of several shapes: four legs, a pedestal, or trestles.
fn table_v2(rng: &mut Rng, w: f32, d: f32, h: f32) -> Group {
    match rng.below(3) {
        0 => table(w, d, h),
        1 => Group::one(
            C::Table,
            vec![
                lb(0.0, 0.0, w / 2.0, d / 2.0, h - 0.04, h),
                lb(0.0, 0.0, 0.06, 0.06, 0.04, h - 0.04),
                lb(0.0, 0.0, w.min(d) * 0.3, w.min(d) * 0.3, 0.0, 0.04),
            ],
        ),
        _ => Group::one(
            C::Table,
            vec![
                lb(0.0, 0.0, w / 2.0, d / 2.0, h - 0.05, h),
                lb(-w / 2.0 + 0.12, 0.0, 0.04, d / 2.0 - 0.06, 0.0, h - 0.05),
                lb(w / 2.0 - 0.12, 0.0, 0.04, d / 2.0 - 0.06, 0.0, h - 0.05),
            ],
        ),
    }
}

/// A chair in one of several shapes.
fn chair_v2(rng: &mut Rng) -> Group {
    match rng.below(4) {
        0 => chair(),
        1 => office_chair(),
        2 => {
            let s = rng.range_f32(0.2, 0.25);
            let back = rng.range_f32(0.8, 1.05);
            let mut b = vec![lb(0.0, 0.0, s, s, 0.42, 0.47)];
            b.extend(legs4(s, s, 0.03, 0.02, 0.42));
            b.push(lb(0.0, -s + 0.02, s, 0.02, 0.47, back));
            b.push(lb(-s, 0.0, 0.02, s, 0.47, 0.66));
            b.push(lb(s, 0.0, 0.02, s, 0.47, 0.66));
            Group::one(C::Chair, b)
        }
        _ => armchair(),
    }
}

/// A dining set: a table of some shape with chairs around it.
fn dining_v2(rng: &mut Rng, w: f32, d: f32, per_side: usize, ends: bool) -> Group {
    let mut g = table_v2(rng, w, d, 0.76);
    // Side chairs only: armchairs and office chairs would reach into the
    // table's legs.
    let ch = chair();
    for i in 0..per_side {
        let x = -w / 2.0 + w * (i as f32 + 0.5) / per_side as f32;
        g = g.add(ch.clone(), Vec2::new(x, -d / 2.0 - 0.2), 0.0);
        g = g.add(ch.clone(), Vec2::new(x, d / 2.0 + 0.2), PI);
    }
    if ends {
        g = g.add(ch.clone(), Vec2::new(-w / 2.0 - 0.2, 0.0), -FRAC_PI_2);
        g = g.add(ch, Vec2::new(w / 2.0 + 0.2, 0.0), FRAC_PI_2);
    }
    g
}

fn tv_wall(rng: &mut Rng) -> Group {
    let tw = rng.range_f32(0.8, 1.4);
    let z0 = rng.range_f32(1.0, 1.3);
    Group::one(
        C::TvMonitor,
        vec![lb(0.0, 0.0, tw / 2.0, 0.03, z0, z0 + tw * 0.58)],
    )
    .keep(lb(0.0, 0.3, tw / 2.0, 0.3, z0, z0 + tw * 0.58))
}

fn floor_cushion(rng: &mut Rng) -> Group {
    let s = rng.range_f32(0.25, 0.35);
    Group::one(
        C::Cushion,
        vec![lb(0.0, 0.0, s, s, 0.0, rng.range_f32(0.12, 0.2))],
    )
}

/// A potted plant standing at `z0`, at most `max_half` wide on each side.
fn small_plant(rng: &mut Rng, z0: f32, max_half: f32) -> Group {
    let r = rng.range_f32(0.07, 0.12).min(max_half / 1.3);
    let h = rng.range_f32(0.2, 0.45);
    Group::one(
        C::Plant,
        vec![
            lb(0.0, 0.0, r * 0.8, r * 0.8, z0, z0 + 0.12),
            lb(0.0, 0.0, r * 1.3, r * 1.3, z0 + 0.12, z0 + h),
        ],
    )
}

/// A shelf board on a wall with a few things on it.
fn wall_shelf(rng: &mut Rng) -> Group {
    let w = rng.range_f32(0.6, 1.2);
    let z = rng.range_f32(1.1, 1.7);
    let d = 0.22;
    let mut g = Group::one(C::Other, vec![lb(0.0, 0.0, w / 2.0, d / 2.0, z, z + 0.025)]);
    let n = rng.range_usize(1, 3);
    for i in 0..n {
        let slot = w / n as f32;
        let sx = rng.range_f32(0.04, (slot / 2.0 - 0.03).max(0.05));
        let x = -w / 2.0 + slot * (i as f32 + 0.5);
        let hh = rng.range_f32(0.08, 0.3);
        let item = if rng.chance(0.15) {
            small_plant(rng, z + 0.025, slot / 2.0 - 0.02)
        } else {
            Group::one(
                C::Other,
                vec![lb(0.0, 0.0, sx, 0.07, z + 0.025, z + 0.025 + hh)],
            )
        };
        g = g.add(item, Vec2::new(x, 0.0), 0.0);
    }
    g.keep(lb(0.0, d / 2.0 + 0.15, w / 2.0, 0.15, z - 0.3, z + 0.35))
}

fn floor_clutter(rng: &mut Rng) -> Group {
    let w = rng.range_f32(0.2, 0.5);
    let d = rng.range_f32(0.2, 0.4);
    let hh = rng.range_f32(0.12, 0.45);
    Group::one(C::Other, vec![lb(0.0, 0.0, w / 2.0, d / 2.0, 0.0, hh)])
}

impl Furnisher<'_> {
    fn area(&self) -> f32 {
        (self.max.x - self.min.x) * (self.max.y - self.min.y)
    }

    /// Tries `g` against the walls (and corners), then in the middle.
    fn anywhere(&mut self, rng: &mut Rng, g: &Group, gap: f32) -> bool {
        let o = self.shuffled_sides(rng);
        self.try_wall(rng, g, &o, 4, gap, true).is_some()
    }

    /// Places the room's defining object; false if it did not fit here.
    fn defining(&mut self, rng: &mut Rng, ctx: &RoomCtx) -> bool {
        let order = self.long_sides(rng);
        match ctx.kind {
            RoomKind::Bedroom => {
                for w in [rng.range_f32(1.4, 1.9), 1.2, 0.9] {
                    let mut g = bed_v2(rng, w);
                    if rng.chance(0.75) {
                        let ns = nightstand(rng);
                        g = g.add(
                            ns.clone(),
                            Vec2::new(w / 2.0 + 0.06 + 0.225, -1.025 + 0.2 + 0.01),
                            0.0,
                        );
                        if w > 1.2 && rng.chance(0.7) {
                            g = g.add(
                                ns,
                                Vec2::new(-(w / 2.0 + 0.06 + 0.225), -1.025 + 0.2 + 0.01),
                                0.0,
                            );
                        }
                    }
                    if self.try_wall(rng, &g, &order, 8, 0.03, true).is_some() {
                        return true;
                    }
                    let b = bed_v2(rng, w);
                    if self.try_wall(rng, &b, &order, 8, 0.03, true).is_some() {
                        return true;
                    }
                    let side = Group::default().add(b, Vec2::ZERO, FRAC_PI_2);
                    if self.try_wall(rng, &side, &order, 8, 0.03, true).is_some() {
                        return true;
                    }
                }
                false
            }
            RoomKind::Bathroom => {
                if rng.chance(0.9) {
                    let sk = sink_unit(rng);
                    let (slo, shi) = sk.bounds();
                    let dx = 0.2 + rng.range_f32(0.15, 0.3) + (shi.x - slo.x) / 2.0;
                    let sign = if rng.chance(0.5) { 1.0 } else { -1.0 };
                    let pair = Group::default()
                        .add(toilet(), Vec2::new(0.0, 0.35), 0.0)
                        .add(sk, Vec2::new(sign * dx, -slo.y), 0.0)
                        .keep(lb(0.0, 0.59 + 0.3, 0.4, 0.3, 0.0, 1.0));
                    if self.try_wall(rng, &pair, &order, 6, 0.02, true).is_some() {
                        return true;
                    }
                }
                self.try_wall(rng, &toilet(), &order, 10, 0.02, true)
                    .is_some()
            }
            RoomKind::Kitchen => {
                for n in (2..=8).rev() {
                    let (fridge, up) = (n >= 3 && rng.chance(0.8), rng.chance(0.7));
                    let run = counter_run(rng, n, fridge, up);
                    if let Some((s, _)) = self.try_wall(rng, &run, &order, 3, 0.01, true) {
                        if rng.chance(0.6) {
                            let nb = [(s + 1) % 4, (s + 3) % 4];
                            for m in (2..=5).rev() {
                                let up = rng.chance(0.5);
                                let run = counter_run(rng, m, false, up);
                                if self.try_wall(rng, &run, &nb, 2, 0.01, true).is_some() {
                                    break;
                                }
                            }
                        }
                        return true;
                    }
                }
                let g = island(rng);
                self.try_center(rng, &g, 8, 1.0)
            }
            RoomKind::LivingRoom => {
                let cushions = if rng.chance(0.55) {
                    rng.range_usize(1, 3)
                } else {
                    0
                };
                let w = rng.range_f32(1.6, 2.4);
                if rng.chance(0.7) {
                    let mut used = Vec::new();
                    for w in [w, 1.5] {
                        let sf = sofa_v2(rng, w, cushions);
                        if self.sofa_facing_tv(rng, sf, &order, &mut used) {
                            return true;
                        }
                    }
                }
                for w in [w, 1.4] {
                    let sf = sofa_v2(rng, w, cushions);
                    if self.try_wall(rng, &sf, &order, 8, 0.05, true).is_some() {
                        return true;
                    }
                    if self.try_center(rng, &sf, 6, 1.0) {
                        return true;
                    }
                }
                false
            }
            RoomKind::DiningRoom => {
                for k in 0..3 {
                    let w = rng.range_f32(1.2, 2.0) - 0.2 * k as f32;
                    let per = ((w - 0.2) / 0.6).floor().clamp(1.0, 3.0) as usize;
                    let (d, ends) = (rng.range_f32(0.8, 1.0), k == 0 && rng.chance(0.5));
                    let g = dining_v2(rng, w, d, per, ends);
                    if self.try_center(rng, &g, 8, 0.6) {
                        return true;
                    }
                }
                let g = dining_v2(rng, 0.8, 0.7, 1, false);
                self.try_center(rng, &g, 8, 1.0)
                    || self
                        .try_wall(rng, &dining_set(0.8, 0.6, 0, true), &order, 6, 0.02, false)
                        .is_some()
                    || {
                        let g = table(0.7, 0.7, 0.74).add(chair(), Vec2::new(0.0, 0.55), PI);
                        self.try_wall(rng, &g, &order, 10, 0.02, true).is_some()
                    }
            }
            RoomKind::Office => {
                let g = desk_set(rng);
                self.try_wall(rng, &g, &order, 6, 0.02, false).is_some() || {
                    let g = table(1.0, 0.6, 0.75).add(chair(), Vec2::new(0.0, 0.42), PI);
                    self.try_wall(rng, &g, &order, 6, 0.02, true).is_some()
                }
            }
            RoomKind::Hallway => true,
        }
    }

    /// Everything else, each with its own probability; `main` is the room's
    /// largest rectangle.
    fn extras(&mut self, rng: &mut Rng, ctx: &RoomCtx, main: bool) {
        let small = self.area() < 3.0;
        let scale = if main { 1.0 } else { 0.5 };
        use RoomKind::*;
        match ctx.kind {
            LivingRoom => {
                if !ctx.has_kitchen && main {
                    for n in (2..=5).rev() {
                        let up = rng.chance(0.6);
                        let run = counter_run(rng, n, true, up);
                        let o = self.shuffled_sides(rng);
                        if self.try_wall(rng, &run, &o, 4, 0.01, true).is_some() {
                            break;
                        }
                    }
                }
                self.maybe(rng, scale * 0.3, &|r: &mut Rng| tv_on_stand(r), 0.04);
                self.maybe(rng, scale * 0.35, &|_| armchair(), 0.1);
                self.maybe(
                    rng,
                    scale * 0.3,
                    &|r: &mut Rng| table_v2(r, 0.5, 0.5, 0.55),
                    0.05,
                );
                self.maybe(rng, scale * 0.3, &|r: &mut Rng| fireplace(r), 0.01);
                self.maybe(rng, scale * 0.45, &|r: &mut Rng| bookshelf(r), 0.02);
                self.maybe(
                    rng,
                    scale * 0.4,
                    &|r: &mut Rng| lamp(r.range_f32(1.4, 1.7), 0.0),
                    0.1,
                );
                self.maybe(
                    rng,
                    scale * 0.35,
                    &|r: &mut Rng| {
                        box_furniture(
                            C::Cabinet,
                            r.range_f32(0.8, 1.6),
                            0.42,
                            r.range_f32(0.5, 0.9),
                            0.06,
                        )
                    },
                    0.02,
                );
                self.maybe(rng, scale * 0.15, &|_| ottoman(), 0.1);
                self.maybe(rng, scale * 0.12, &|r: &mut Rng| floor_cushion(r), 0.2);
                self.maybe(
                    rng,
                    scale * 0.1,
                    &|r: &mut Rng| dining_v2(r, 0.9, 0.8, 1, false),
                    0.2,
                );
                self.maybe(rng, scale * 0.04, &|r: &mut Rng| island(r), 0.3);
                self.maybe(rng, scale * 0.02, &|r: &mut Rng| bed_v2(r, 0.9), 0.05);
                self.maybe(rng, scale * 0.05, &|r: &mut Rng| gym(r), 0.1);
            }
            Kitchen => {
                if main && self.area() > 14.0 && rng.chance(0.35) {
                    let g = island(rng);
                    self.try_center(rng, &g, 8, 0.8);
                }
                if rng.chance(0.45 * scale) {
                    let w = rng.range_f32(0.8, 1.2);
                    let g = dining_v2(rng, w, 0.75, if w > 1.0 { 2 } else { 1 }, false);
                    self.try_center(rng, &g, 8, 1.0);
                }
                self.maybe(rng, scale * 0.3, &|_| stool(), 0.1);
                self.maybe(
                    rng,
                    scale * 0.25,
                    &|r: &mut Rng| {
                        box_furniture(
                            C::Cabinet,
                            r.range_f32(0.5, 1.0),
                            0.5,
                            r.range_f32(0.85, 2.0),
                            0.05,
                        )
                    },
                    0.02,
                );
                self.maybe(rng, scale * 0.06, &|r: &mut Rng| tv_wall(r), 0.006);
                self.maybe(rng, scale * 0.03, &|r: &mut Rng| sofa_v2(r, 1.5, 0), 0.05);
                self.maybe(rng, scale * 0.05, &|_| armchair(), 0.1);
            }
            Bathroom | Bedroom => self.extras_private(rng, ctx, main, scale),
            DiningRoom => {
                self.maybe(
                    rng,
                    scale * 0.55,
                    &|r: &mut Rng| {
                        box_furniture(C::Cabinet, r.range_f32(1.2, 1.8), 0.45, 0.85, 0.08)
                    },
                    0.02,
                );
                self.maybe(rng, scale * 0.25, &|r: &mut Rng| dresser(r), 0.02);
                self.maybe(rng, scale * 0.12, &|r: &mut Rng| fireplace(r), 0.01);
                self.maybe(rng, scale * 0.06, &|r: &mut Rng| tv_wall(r), 0.006);
                self.maybe(
                    rng,
                    scale * 0.08,
                    &|r: &mut Rng| counter_run(r, 2, false, false),
                    0.01,
                );
                self.maybe(rng, scale * 0.05, &|r: &mut Rng| sofa_v2(r, 1.6, 1), 0.05);
                self.maybe(rng, scale * 0.06, &|_| armchair(), 0.1);
            }
            Office => {
                if rng.chance(0.75 * scale) {
                    for _ in 0..rng.range_usize(1, 2) {
                        let g = bookshelf(rng);
                        self.anywhere(rng, &g, 0.02);
                    }
                }
                self.maybe(
                    rng,
                    scale * 0.45,
                    &|_| box_furniture(C::Cabinet, 0.45, 0.55, 0.72, 0.04),
                    0.02,
                );
                self.maybe(rng, scale * 0.3, &|_| armchair(), 0.1);
                self.maybe(rng, scale * 0.1, &|r: &mut Rng| sofa_v2(r, 1.6, 1), 0.05);
                self.maybe(rng, scale * 0.08, &|r: &mut Rng| bed_v2(r, 0.9), 0.03);
                self.maybe(rng, scale * 0.12, &|r: &mut Rng| tv_wall(r), 0.006);
                self.maybe(rng, scale * 0.2, &|r: &mut Rng| gym(r), 0.1);
                self.maybe(rng, scale * 0.1, &|r: &mut Rng| floor_cushion(r), 0.1);
                self.maybe(rng, scale * 0.05, &|r: &mut Rng| fireplace(r), 0.01);
            }
            Hallway => {
                let order = self.long_sides(rng);
                let order = &order[..2];
                if rng.chance(0.45) {
                    let g = coat_rack(rng);
                    self.try_wall(rng, &g, order, 6, 0.006, false);
                }
                if rng.chance(0.35) {
                    let g = if rng.chance(0.5) {
                        bench()
                    } else {
                        box_furniture(C::Cabinet, 0.8, 0.34, 0.5, 0.05)
                    };
                    self.try_wall(rng, &g, order, 6, 0.02, false);
                }
                if rng.chance(0.2) {
                    let g = table(0.9, 0.32, 0.8);
                    self.try_wall(rng, &g, order, 6, 0.02, false);
                }
                if rng.chance(0.06) {
                    self.try_wall(rng, &chair(), order, 4, 0.05, false);
                }
            }
        }
        if !small && ctx.kind != Hallway && rng.chance(0.6 * scale) {
            let g = wall_shelf(rng);
            let o = self.shuffled_sides(rng);
            self.try_wall(rng, &g, &o, 4, 0.005, false);
        }
        if !small {
            if rng.chance(0.5 * scale + 0.1) {
                let k = rng.range_usize(1, 2);
                self.plants(rng, k);
            }
            let k = if main {
                rng.range_usize(1, 3)
            } else {
                rng.range_usize(0, 1)
            };
            self.wall_items(rng, k, picture);
        }
    }

    /// With probability `p`, `g` against a wall or in a corner.
    fn maybe(&mut self, rng: &mut Rng, p: f32, g: &dyn Fn(&mut Rng) -> Group, gap: f32) {
        if rng.chance(p) {
            let g = g(rng);
            self.anywhere(rng, &g, gap);
        }
    }

    /// [`Furnisher::extras`] of bathrooms and bedrooms.
    fn extras_private(&mut self, rng: &mut Rng, ctx: &RoomCtx, main: bool, scale: f32) {
        use RoomKind::*;
        match ctx.kind {
            Bathroom => {
                let tub_first = rng.chance(0.55);
                if main && rng.chance(0.85) {
                    for k in 0..2 {
                        let g = if (k == 0) == tub_first {
                            bathtub(rng)
                        } else {
                            shower()
                        };
                        let o = self.long_sides(rng);
                        if self.try_wall(rng, &g, &o, 2, 0.01, true).is_some() {
                            break;
                        }
                    }
                }
                if !self.has(C::Sink) && main && rng.chance(0.7) {
                    let sk = sink_unit(rng);
                    self.anywhere(rng, &sk, 0.02);
                }
                if rng.chance(0.75 * scale) {
                    let k = rng.range_usize(1, 2);
                    self.wall_items(rng, k, towel);
                }
                self.maybe(rng, scale * 0.25, &|_| hamper(), 0.05);
                self.maybe(
                    rng,
                    scale * 0.25,
                    &|_| box_furniture(C::Cabinet, 0.5, 0.35, 1.8, 0.05),
                    0.02,
                );
                self.maybe(rng, scale * 0.06, &|_| stool(), 0.05);
                self.maybe(rng, scale * 0.04, &|_| chair(), 0.05);
                self.maybe(rng, scale * 0.04, &|r: &mut Rng| floor_cushion(r), 0.1);
            }
            Bedroom => {
                self.maybe(rng, scale * 0.65, &|r: &mut Rng| wardrobe(r), 0.02);
                self.maybe(rng, scale * 0.45, &|r: &mut Rng| dresser(r), 0.02);
                self.maybe(rng, scale * 0.2, &|r: &mut Rng| desk_set(r), 0.02);
                self.maybe(rng, scale * 0.15, &|r: &mut Rng| tv_wall(r), 0.006);
                self.maybe(rng, scale * 0.15, &|r: &mut Rng| chair_v2(r), 0.1);
                self.maybe(rng, scale * 0.15, &|_| bench(), 0.05);
                self.maybe(rng, scale * 0.15, &|r: &mut Rng| floor_cushion(r), 0.1);
                self.maybe(
                    rng,
                    scale * 0.2,
                    &|r: &mut Rng| {
                        box_furniture(
                            C::Cabinet,
                            r.range_f32(0.5, 1.0),
                            0.45,
                            r.range_f32(0.6, 1.2),
                            0.05,
                        )
                    },
                    0.02,
                );
                self.maybe(rng, scale * 0.15, &|r: &mut Rng| clothes_rack(r), 0.05);
                self.maybe(rng, scale * 0.15, &|_| hamper(), 0.05);
                self.maybe(rng, scale * 0.05, &|r: &mut Rng| sofa_v2(r, 1.5, 0), 0.05);
                self.maybe(rng, scale * 0.04, &|r: &mut Rng| fireplace(r), 0.01);
                self.maybe(rng, scale * 0.06, &|r: &mut Rng| gym(r), 0.1);
                self.maybe(rng, scale * 0.02, &|_| toilet(), 0.02);
                self.maybe(
                    rng,
                    scale * 0.02,
                    &|r: &mut Rng| counter_run(r, 1, false, false),
                    0.01,
                );
            }
            _ => {}
        }
    }

    /// Small objects on surfaces and against walls.
    fn clutter(&mut self, rng: &mut Rng) {
        let tops: Vec<(Vec2, Vec2, f32, f32)> = self
            .objects
            .iter()
            .filter(|(c, _)| matches!(c, C::Table | C::Counter | C::Cabinet | C::ChestOfDrawers))
            .filter_map(|(_, boxes)| {
                let top = boxes.iter().max_by(|a, b| {
                    (a.center[2] + a.half_extents[2]).total_cmp(&(b.center[2] + b.half_extents[2]))
                })?;
                let z1 = top.center[2] + top.half_extents[2];
                let he = Vec2::new(top.half_extents[0], top.half_extents[1]);
                (z1 < 1.6 && he.x * he.y > 0.03).then_some((
                    Vec2::new(top.center[0], top.center[1]),
                    he,
                    top.yaw,
                    z1,
                ))
            })
            .collect();
        // Books and boxes on the shelves of bookshelves.
        let shelves: Vec<(Vec2, Vec2, f32, f32)> = self
            .objects
            .iter()
            .filter(|(c, b)| *c == C::Other && b.len() >= 6)
            .flat_map(|(_, boxes)| {
                let top = boxes
                    .iter()
                    .map(|b| b.center[2] + b.half_extents[2])
                    .fold(0.0f32, f32::max);
                boxes
                    .iter()
                    .filter(move |b| {
                        b.half_extents[2] < 0.02
                            && b.half_extents[0] > 0.2
                            && b.center[2] + b.half_extents[2] < top - 0.1
                    })
                    .map(|b| {
                        (
                            Vec2::new(b.center[0], b.center[1]),
                            Vec2::new(b.half_extents[0], b.half_extents[1]),
                            b.yaw,
                            b.center[2] + b.half_extents[2],
                        )
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        for (c, he, yaw, z1) in shelves {
            if rng.chance(0.75) {
                let sx = rng.range_f32(0.1, 0.3).min(he.x * 0.9);
                let x = rng.range_f32(-he.x + sx, he.x - sx);
                let g = Group::one(
                    C::Other,
                    vec![lb(
                        0.0,
                        0.0,
                        sx,
                        he.y * 0.7,
                        z1,
                        z1 + rng.range_f32(0.15, 0.27),
                    )],
                );
                self.try_at(&g, c + rot(Vec2::new(x, 0.0), yaw), yaw);
            }
        }
        for (c, he, yaw, z1) in tops {
            let n = if he.x * he.y > 0.075 {
                rng.range_usize(1, 5)
            } else {
                rng.range_usize(0, 2)
            };
            for _ in 0..n {
                let sx = rng.range_f32(0.04, 0.15).min(he.x * 0.8);
                let sy = rng.range_f32(0.04, 0.12).min(he.y * 0.8);
                let local = Vec2::new(
                    rng.range_f32(-he.x + sx, he.x - sx),
                    rng.range_f32(-he.y + sy, he.y - sy),
                );
                let p = c + rot(local, yaw);
                let g = if rng.chance(0.12) {
                    small_plant(rng, z1, sx.max(sy))
                } else {
                    Group::one(
                        C::Other,
                        vec![lb(0.0, 0.0, sx, sy, z1, z1 + rng.range_f32(0.03, 0.3))],
                    )
                };
                self.try_at(&g, p, yaw + rng.range_f32(-0.3, 0.3));
            }
        }
        if self.area() > 4.0 {
            let most = if self.area() > 8.0 { 3 } else { 1 };
            for _ in 0..rng.range_usize(most / 2, most) {
                let g = floor_clutter(rng);
                self.anywhere(rng, &g, 0.02);
            }
        }
    }
}
