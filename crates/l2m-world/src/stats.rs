//! World statistics: what `world-stats` prints, measured on scenes.
//!
//! Per house: rooms (hallways excluded), interior floor area (a 5 cm raster
//! of the floor not covered by walls, so wall thickness is not counted),
//! objects (instances that are neither `structure` nor `door`). Per (room
//! kind, goal category): the share of that kind's rooms holding at least
//! one instance of the category. A pair is *deterministic* when the share
//! is 100 %; those beyond the objects that define a room kind
//! ([`defining`]) are what WORLD.md's target rules out.

use std::collections::BTreeMap;

use glam::Vec2;
use l2m_core::{GoalCategory, SemanticClass};
use serde::{Deserialize, Serialize};

use crate::agent::Footprint;
use crate::scene::{RoomKind, Scene};

/// The goal categories that define a room kind (WORLD.md): a bed in a
/// bedroom, a toilet in a bathroom, counter and cabinets in a kitchen, a
/// sofa in a living room, table and chairs in a dining room, desk (table)
/// and chair in an office.
pub fn defining(kind: RoomKind) -> &'static [GoalCategory] {
    use GoalCategory as G;
    match kind {
        RoomKind::Bedroom => &[G::Bed],
        RoomKind::Bathroom => &[G::Toilet],
        RoomKind::Kitchen => &[G::Counter, G::Cabinet],
        RoomKind::LivingRoom => &[G::Sofa],
        RoomKind::DiningRoom => &[G::Table, G::Chair],
        RoomKind::Office => &[G::Table, G::Chair],
        RoomKind::Hallway => &[],
    }
}

/// The share of a kind's rooms from which a category counts as usual there.
pub const USUAL: f32 = 0.25;

/// One house's figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HouseStats {
    /// Scene name.
    pub name: String,
    /// Rooms, hallways excluded.
    pub rooms: usize,
    /// Hallways.
    pub hallways: usize,
    /// Interior floor area, m².
    pub area_m2: f32,
    /// Object instances (not walls or door frames).
    pub objects: usize,
    /// Rooms that are not rectangles.
    pub non_rect_rooms: usize,
}

/// A share with its count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Share {
    /// Rooms of the kind holding the category.
    pub rooms_with: usize,
    /// Rooms of the kind.
    pub rooms: usize,
    /// `rooms_with / rooms`.
    pub share: f32,
}

/// Mean, minimum and maximum.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Mean.
    pub mean: f32,
    /// Minimum.
    pub min: f32,
    /// Maximum.
    pub max: f32,
}

impl Summary {
    fn of(v: impl Iterator<Item = f32> + Clone) -> Summary {
        let n = v.clone().count().max(1) as f32;
        Summary {
            mean: v.clone().sum::<f32>() / n,
            min: v.clone().fold(f32::INFINITY, f32::min),
            max: v.fold(f32::NEG_INFINITY, f32::max),
        }
    }
}

/// Statistics of a set of houses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldStats {
    /// Houses.
    pub houses: usize,
    /// Rooms per house, hallways excluded.
    pub rooms: Summary,
    /// Interior floor area per house, m².
    pub area_m2: Summary,
    /// Objects per house.
    pub objects: Summary,
    /// Share of houses with a hallway.
    pub hallway_share: f32,
    /// Share of rooms that are not rectangles.
    pub non_rect_room_share: f32,
    /// Rooms per kind.
    pub rooms_per_kind: BTreeMap<RoomKind, usize>,
    /// `kind -> category -> share of that kind's rooms holding it`.
    pub presence: BTreeMap<RoomKind, BTreeMap<GoalCategory, Share>>,
    /// `(kind, category)` pairs present in every room of the kind, beyond
    /// the defining objects.
    pub deterministic: Vec<(RoomKind, GoalCategory)>,
    /// Per goal category, the rooms holding it outside its usual kinds
    /// (kinds where it is defining or in at least [`USUAL`] of the rooms).
    pub atypical: BTreeMap<GoalCategory, usize>,
    /// Every house.
    pub per_house: Vec<HouseStats>,
}

/// Interior floor area: floor (rooms and door openings) not under a wall,
/// on a 5 cm raster.
pub fn interior_area(scene: &Scene) -> f32 {
    const CELL: f32 = 0.05;
    let (lo, hi) = scene.bounds();
    let walls: Vec<Footprint> = scene
        .solids
        .iter()
        .filter(|s| s.class == SemanticClass::Structure)
        .map(Footprint::of_solid)
        .collect();
    let rects: Vec<(Vec2, Vec2)> = scene.rooms.iter().flat_map(|r| r.rects()).collect();
    let nx = ((hi.x - lo.x) / CELL).ceil() as usize;
    let ny = ((hi.y - lo.y) / CELL).ceil() as usize;
    let mut n = 0usize;
    for j in 0..ny {
        for i in 0..nx {
            let p = lo + Vec2::new((i as f32 + 0.5) * CELL, (j as f32 + 0.5) * CELL);
            let on = rects
                .iter()
                .any(|(a, b)| p.x >= a.x && p.x <= b.x && p.y >= a.y && p.y <= b.y);
            if on && !walls.iter().any(|w| w.contains(p)) {
                n += 1;
            }
        }
    }
    n as f32 * CELL * CELL
}

/// One house's figures.
pub fn house_stats(scene: &Scene) -> HouseStats {
    HouseStats {
        name: scene.name.clone(),
        rooms: scene
            .rooms
            .iter()
            .filter(|r| r.kind != RoomKind::Hallway)
            .count(),
        hallways: scene
            .rooms
            .iter()
            .filter(|r| r.kind == RoomKind::Hallway)
            .count(),
        area_m2: interior_area(scene),
        objects: scene
            .instances
            .iter()
            .filter(|i| !matches!(i.class, SemanticClass::Structure | SemanticClass::Door))
            .count(),
        non_rect_rooms: scene.rooms.iter().filter(|r| r.parts.len() > 1).count(),
    }
}

/// Statistics over `scenes`.
pub fn world_stats(scenes: &[Scene]) -> WorldStats {
    let per_house: Vec<HouseStats> = scenes.iter().map(house_stats).collect();
    let mut rooms_per_kind: BTreeMap<RoomKind, usize> = BTreeMap::new();
    let mut with: BTreeMap<RoomKind, BTreeMap<GoalCategory, usize>> = BTreeMap::new();
    let mut total_rooms = 0usize;
    let mut non_rect = 0usize;
    for s in scenes {
        for r in &s.rooms {
            total_rooms += 1;
            non_rect += usize::from(r.parts.len() > 1);
            *rooms_per_kind.entry(r.kind).or_default() += 1;
            let e = with.entry(r.kind).or_default();
            for c in GoalCategory::ALL {
                let has = s
                    .instances
                    .iter()
                    .any(|i| i.room == Some(r.id) && i.class == c.semantic());
                if has {
                    *e.entry(c).or_default() += 1;
                }
            }
        }
    }
    let mut presence = BTreeMap::new();
    let mut deterministic = Vec::new();
    for (&kind, &n) in &rooms_per_kind {
        let mut m = BTreeMap::new();
        for c in GoalCategory::ALL {
            let k = with
                .get(&kind)
                .and_then(|e| e.get(&c))
                .copied()
                .unwrap_or(0);
            m.insert(
                c,
                Share {
                    rooms_with: k,
                    rooms: n,
                    share: k as f32 / n as f32,
                },
            );
            if k == n && !defining(kind).contains(&c) {
                deterministic.push((kind, c));
            }
        }
        presence.insert(kind, m);
    }
    // A category's usual kinds: where it is defining or held by at least
    // a quarter of the rooms; elsewhere it is atypical.
    let mut atypical = BTreeMap::new();
    for c in GoalCategory::ALL {
        let n: usize = presence
            .iter()
            .filter(|(k, m)| {
                !defining(**k).contains(&c) && m.get(&c).is_some_and(|s| s.share < USUAL)
            })
            .map(|(_, m)| m.get(&c).map(|s| s.rooms_with).unwrap_or(0))
            .sum();
        atypical.insert(c, n);
    }
    let houses = scenes.len();
    WorldStats {
        houses,
        rooms: Summary::of(per_house.iter().map(|h| h.rooms as f32)),
        area_m2: Summary::of(per_house.iter().map(|h| h.area_m2)),
        objects: Summary::of(per_house.iter().map(|h| h.objects as f32)),
        hallway_share: per_house.iter().filter(|h| h.hallways > 0).count() as f32
            / houses.max(1) as f32,
        non_rect_room_share: non_rect as f32 / total_rooms.max(1) as f32,
        rooms_per_kind,
        presence,
        deterministic,
        atypical,
        per_house,
    }
}
