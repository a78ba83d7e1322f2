//! Ground-truth top-down maps.
//!
//! The reference builds its ground-truth crops from the scene's labelled
//! point cloud, keeping points from 0.2 m below to 2.0 m above the agent's
//! base (section 3.8). Our scenes are exact boxes, so each map cell is
//! labelled from its **centre**: among the solids whose floor-plan footprint
//! contains the cell centre and whose height range overlaps the band
//! `[base - 0.2, base + 2.0]`, the one reaching highest inside the band (its
//! top clipped to the band's top) gives the semantic class; ties go to the
//! solid listed first in the scene. A cell no solid covers is free-space
//! (17) if its centre is on the house floor (inside a room or a door
//! opening) and void (0) otherwise. Walls are solids of class structure
//! (15). The occupancy map is derived cell by cell with
//! [`SemanticClass::occupancy`]: void stays void (0), free-space is free
//! (2), every other class is occupied (1).

use glam::Vec2;
use l2m_core::{Grid, GridSpec, SemanticClass};

use crate::agent::Footprint;
use crate::scene::Scene;

/// Default map cell size, metres.
pub const MAP_CELL: f32 = l2m_core::grid::CELL_SIZE;

/// Parameters of the ground-truth maps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TopDownConfig {
    /// Cell side, metres (0.1).
    pub cell: f32,
    /// Height of the agent's base, metres (0: the floor).
    pub base: f32,
    /// Band start below the base, metres (0.2).
    pub below: f32,
    /// Band end above the base, metres (2.0).
    pub above: f32,
    /// Void cells added around the scene bounds by [`topdown_maps`].
    pub margin: usize,
}

impl Default for TopDownConfig {
    fn default() -> Self {
        Self {
            cell: MAP_CELL,
            base: 0.0,
            below: 0.2,
            above: 2.0,
            margin: 2,
        }
    }
}

/// Ground-truth occupancy (3 classes) and semantics (27 classes) over a
/// north-up grid.
#[derive(Clone, Debug, PartialEq)]
pub struct TopDownMaps {
    /// Geometry.
    pub spec: GridSpec,
    /// Occupancy class index per cell (0 void, 1 occupied, 2 free).
    pub occupancy: Grid<u8>,
    /// Semantic class index per cell (0..27).
    pub semantic: Grid<u8>,
}

impl TopDownMaps {
    /// The semantic class of the cell containing `p`, `None` outside.
    pub fn semantic_at(&self, p: Vec2) -> Option<SemanticClass> {
        let (r, c) = self.spec.world_to_cell(p);
        self.semantic
            .get(r, c)
            .and_then(|&v| SemanticClass::from_index(v as usize))
    }

    /// The occupancy class index of the cell containing `p`, `None` outside.
    pub fn occupancy_at(&self, p: Vec2) -> Option<u8> {
        let (r, c) = self.spec.world_to_cell(p);
        self.occupancy.get(r, c).copied()
    }
}

/// The maps over the scene's bounds plus `cfg.margin` cells.
pub fn topdown_maps(scene: &Scene, cfg: &TopDownConfig) -> TopDownMaps {
    let (min, max) = scene.bounds();
    let spec = GridSpec::covering(min, max, cfg.cell, cfg.margin);
    topdown_maps_in(scene, spec, cfg)
}

/// The maps over an arbitrary grid `spec` (for example a global map placed
/// around an episode start); `spec.cell` is used, `cfg.cell` ignored.
pub fn topdown_maps_in(scene: &Scene, spec: GridSpec, cfg: &TopDownConfig) -> TopDownMaps {
    let z_lo = cfg.base - cfg.below;
    let z_hi = cfg.base + cfg.above;
    let void = SemanticClass::Void as u8;
    let free = SemanticClass::FreeSpace as u8;
    let mut semantic = spec.grid(void);

    // Floor: rooms and door openings.
    let doors: Vec<Footprint> = scene.doors.iter().map(Footprint::of_door).collect();
    let mut mark_floor = |lo: Vec2, hi: Vec2, inside: &dyn Fn(Vec2) -> bool| {
        for_cells_in(&spec, lo, hi, |r, c, p| {
            if inside(p) {
                semantic[(r, c)] = free;
            }
        });
    };
    for (lo, hi) in scene.rooms.iter().flat_map(|r| r.rects()) {
        mark_floor(lo, hi, &|p: Vec2| {
            p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y
        });
    }
    for d in &doors {
        let (lo, hi) = d.aabb();
        mark_floor(lo, hi, &|p: Vec2| d.contains(p));
    }

    // Solids: the top-most within the band wins.
    let mut top = spec.grid(f32::NEG_INFINITY);
    for solid in &scene.solids {
        let (z0, z1) = solid.z_range();
        if z1 < z_lo || z0 > z_hi {
            continue;
        }
        let height = z1.min(z_hi);
        let fp = Footprint::of_solid(solid);
        let (lo, hi) = fp.aabb();
        let class = solid.class as u8;
        for_cells_in(&spec, lo, hi, |r, c, p| {
            if fp.contains(p) && height > top[(r, c)] {
                top[(r, c)] = height;
                semantic[(r, c)] = class;
            }
        });
    }

    let occupancy = Grid::from_vec(
        spec.rows,
        spec.cols,
        semantic
            .data
            .iter()
            .map(|&v| {
                SemanticClass::from_index(v as usize)
                    .map(|s| s.occupancy() as u8)
                    .unwrap_or(0)
            })
            .collect(),
    );
    TopDownMaps {
        spec,
        occupancy,
        semantic,
    }
}

/// Calls `f(row, col, centre)` for every cell of `spec` whose centre may lie
/// in the world rectangle `[lo, hi]`.
fn for_cells_in(spec: &GridSpec, lo: Vec2, hi: Vec2, mut f: impl FnMut(usize, usize, Vec2)) {
    let (r_top, c_left) = spec.world_to_cell(Vec2::new(lo.x, hi.y));
    let (r_bot, c_right) = spec.world_to_cell(Vec2::new(hi.x, lo.y));
    let r0 = r_top.max(0);
    let c0 = c_left.max(0);
    let r1 = r_bot.min(spec.rows as i64 - 1);
    let c1 = c_right.min(spec.cols as i64 - 1);
    for r in r0..=r1 {
        for c in c0..=c1 {
            f(r as usize, c as usize, spec.cell_center(r, c));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RoomKind;
    use crate::scene::SceneBuilder;
    use l2m_core::OccupancyClass;

    fn class_at(m: &TopDownMaps, x: f32, y: f32) -> SemanticClass {
        m.semantic_at(Vec2::new(x, y)).expect("inside the map")
    }

    #[test]
    fn table_floor_walls_and_void() {
        let scene = SceneBuilder::new("t")
            .room(RoomKind::DiningRoom, [0.0, 0.0], [4.0, 3.0])
            .walls(0.2)
            .solid(
                SemanticClass::Table,
                [2.0, 1.5, 0.375],
                [0.5, 0.3, 0.375],
                0.0,
            )
            .build();
        let m = topdown_maps(&scene, &TopDownConfig::default());
        assert_eq!(m.spec.cell, 0.1);
        // Table footprint x in [1.5, 2.5], y in [1.2, 1.8].
        assert_eq!(class_at(&m, 2.05, 1.55), SemanticClass::Table);
        assert_eq!(class_at(&m, 1.55, 1.25), SemanticClass::Table);
        assert_eq!(class_at(&m, 1.45, 1.55), SemanticClass::FreeSpace);
        assert_eq!(class_at(&m, 2.55, 1.55), SemanticClass::FreeSpace);
        assert_eq!(class_at(&m, 0.35, 2.65), SemanticClass::FreeSpace);
        // Walls: 0.2 m outside the interior.
        assert_eq!(class_at(&m, -0.05, 1.55), SemanticClass::Structure);
        assert_eq!(class_at(&m, 2.05, 3.15), SemanticClass::Structure);
        // Outside the house.
        let outside = m.spec.cell_center(0, 0);
        assert_eq!(m.semantic_at(outside), Some(SemanticClass::Void));
        // Occupancy follows the semantic class.
        assert_eq!(
            m.occupancy_at(Vec2::new(2.05, 1.55)),
            Some(OccupancyClass::Occupied as u8)
        );
        assert_eq!(
            m.occupancy_at(Vec2::new(0.35, 0.35)),
            Some(OccupancyClass::Free as u8)
        );
        assert_eq!(m.occupancy_at(outside), Some(OccupancyClass::Void as u8));
        for (s, o) in m.semantic.data.iter().zip(&m.occupancy.data) {
            let s = SemanticClass::from_index(*s as usize).unwrap();
            assert_eq!(s.occupancy() as u8, *o);
        }
        // Exact cell count of the table: 10 x 6 cells of 0.1 m.
        let n = m
            .semantic
            .data
            .iter()
            .filter(|&&v| v == SemanticClass::Table as u8)
            .count();
        assert_eq!(n, 60);
    }

    #[test]
    fn top_most_solid_in_band_wins() {
        let scene = SceneBuilder::new("t")
            .room(RoomKind::LivingRoom, [0.0, 0.0], [4.0, 4.0])
            .walls(0.1)
            // Sofa seat 0.45 m high with a cushion on it.
            .solid(
                SemanticClass::Sofa,
                [2.0, 2.0, 0.225],
                [0.9, 0.4, 0.225],
                0.0,
            )
            .solid(
                SemanticClass::Cushion,
                [1.55, 2.05, 0.5],
                [0.2, 0.2, 0.05],
                0.0,
            )
            // A lamp hanging from 2.1 m: above the band, not mapped.
            .solid(SemanticClass::Other, [3.0, 3.0, 2.3], [0.2, 0.2, 0.2], 0.0)
            .build();
        let m = topdown_maps(&scene, &TopDownConfig::default());
        assert_eq!(class_at(&m, 1.55, 2.05), SemanticClass::Cushion);
        assert_eq!(class_at(&m, 2.45, 2.05), SemanticClass::Sofa);
        assert_eq!(class_at(&m, 3.05, 3.05), SemanticClass::FreeSpace);
        // Raising the agent's base by 0.4 m lifts the band to [0.2, 2.4]:
        // the lamp is mapped now.
        let cfg = TopDownConfig {
            base: 0.4,
            ..TopDownConfig::default()
        };
        let m = topdown_maps(&scene, &cfg);
        assert_eq!(class_at(&m, 3.05, 3.05), SemanticClass::Other);
    }

    #[test]
    fn rotated_solid_uses_its_oriented_footprint() {
        let scene = SceneBuilder::new("t")
            .room(RoomKind::Bedroom, [0.0, 0.0], [4.0, 4.0])
            .solid(
                SemanticClass::Bed,
                [2.0, 2.0, 0.3],
                [1.0, 0.1, 0.3],
                std::f32::consts::FRAC_PI_2,
            )
            .build();
        let m = topdown_maps(&scene, &TopDownConfig::default());
        // Rotated by 90 degrees: long along y.
        assert_eq!(class_at(&m, 2.05, 2.85), SemanticClass::Bed);
        assert_eq!(class_at(&m, 2.85, 2.05), SemanticClass::FreeSpace);
    }
}
