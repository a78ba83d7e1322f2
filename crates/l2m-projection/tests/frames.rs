//! Frame agreement with the simulator: the semantic sensor of rendered views,
//! ground-projected, lands on the ground-truth crop cut from the top-down
//! map, with no constant offset (quirk Q2 fixed by construction).

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::f32::consts::FRAC_PI_2;

use glam::Vec2;

use l2m_core::{CameraIntrinsics, EgoGrid, Grid, GridSpec, OccupancyClass, Pose2, SemanticClass};
use l2m_projection::*;
use l2m_world::house::{HouseConfig, generate_house};
use l2m_world::render::{RenderOptions, Renderer};
use l2m_world::topdown::{TopDownConfig, topdown_maps, topdown_maps_in};

/// Agreement between a projected label grid and the ground truth over the
/// cells that received points (a void ground-truth cell counts as a miss), the
/// prediction at `(r, c)` being compared with the ground truth at
/// `(r + dr, c + dc)`: a positive `dr` compares with cells nearer the agent.
#[derive(Default, Clone, Copy)]
struct Score {
    same: usize,
    total: usize,
}

impl Score {
    fn add(&mut self, pred: &Grid<u8>, hit: &[bool], gt: &Grid<u8>, dr: i64, dc: i64) {
        let g = pred.rows as i64;
        for r in 0..g {
            for c in 0..g {
                let i = (r * g + c) as usize;
                let (gr, gc) = (r + dr, c + dc);
                if !hit[i] || gr < 0 || gc < 0 || gr >= g || gc >= g {
                    continue;
                }
                let truth = gt[(gr as usize, gc as usize)];
                self.total += 1;
                self.same += usize::from(pred.data[i] == truth);
            }
        }
    }

    fn rate(&self) -> f64 {
        self.same as f64 / self.total.max(1) as f64
    }
}

/// Fine cells per coarse cell side for [`surface_gt`].
const FINE: usize = 5;

/// The ground truth under the sensor's surface convention: `gt_crop` of a
/// map `FINE` times finer, pooled per crop cell. A crop cell takes the most
/// frequent class other than `free` and void among its fine cells (ties to
/// the lower index), else `free` if any fine cell is free, else void. A
/// projected surface puts its points in the cell its face crosses, which
/// this pooling labels with the surface's class, whereas the plain crop
/// labels a cell by its centre.
fn surface_gt(
    world: &Grid<u8>,
    spec: &GridSpec,
    pose: &Pose2,
    coarse: &EgoGrid,
    free: u8,
) -> Grid<u8> {
    // Same agent corner, FINE times smaller cells: the fine grid's cell
    // boundaries include all the coarse ones.
    let fine = EgoGrid::new(FINE * coarse.size, coarse.cell / FINE as f32);
    let g = gt_crop(world, spec, pose, &fine, 0u8, GtCropOptions::default()).unwrap();
    let n = coarse.size;
    let mut counts = vec![[0u32; 27]; n * n];
    for r in 0..fine.size {
        for c in 0..fine.size {
            let (f, rt) = fine.cell_center(r as i64, c as i64);
            let (cr, cc) = coarse.cell_of(f, rt);
            if coarse.contains(cr, cc) {
                counts[cr as usize * n + cc as usize][g[(r, c)] as usize] += 1;
            }
        }
    }
    let mut out = Grid::new(n, n, 0u8);
    for (i, h) in counts.iter().enumerate() {
        let best = (1..27)
            .filter(|&k| k != free as usize)
            .max_by_key(|&k| (h[k], std::cmp::Reverse(k)))
            .filter(|&k| h[k] > 0);
        out.data[i] = match best {
            Some(k) => k as u8,
            None if h[free as usize] > 0 => free,
            None => 0,
        };
    }
    out
}

const SHIFTS: [(i64, i64); 9] = [
    (0, 0),
    (-1, 0),
    (1, 0),
    (-2, 0),
    (2, 0),
    (0, -1),
    (0, 1),
    (0, -2),
    (0, 2),
];

#[test]
fn projected_semantic_sensor_matches_ground_truth_crops() {
    let scene = generate_house("frames-test", 7, &HouseConfig::default());
    let maps = topdown_maps(&scene, &TopDownConfig::default());
    let (lo, hi) = scene.bounds();
    let fine_spec = GridSpec::covering(lo, hi, maps.spec.cell / FINE as f32, 10);
    let fine_maps = topdown_maps_in(&scene, fine_spec, &TopDownConfig::default());
    let free_sem = SemanticClass::FreeSpace as u8;
    let free_occ = OccupancyClass::Free as u8;
    let renderer = Renderer::new(&scene);
    let cam = CameraIntrinsics::default().with_size(128, 128);
    let opts = RenderOptions {
        semantic: true,
        threads: 1,
        clamp_far: false,
    };
    let grid = EgoGrid::default();
    let params = ProjectionParams::default();
    let mut sem = [Score::default(); SHIFTS.len()];
    let mut occ = [Score::default(); SHIFTS.len()];
    let mut sem_surface = [Score::default(); SHIFTS.len()];
    let mut occ_surface = [Score::default(); SHIFTS.len()];
    let mut views = 0;

    for room in &scene.rooms {
        // A free standing point near the room's centre: its cell and the
        // cells 0.2 m around it are free in the ground truth.
        let centre = 0.5 * (room.min() + room.max());
        let free = |p: Vec2| {
            [(0.0, 0.0), (0.2, 0.0), (-0.2, 0.0), (0.0, 0.2), (0.0, -0.2)]
                .iter()
                .all(|&(dx, dy)| {
                    maps.occupancy_at(p + Vec2::new(dx, dy)) == Some(OccupancyClass::Free as u8)
                })
        };
        let mut candidates: Vec<Vec2> = (-8..=8)
            .flat_map(|i| (-8..=8).map(move |j| Vec2::new(i as f32, j as f32) * 0.25))
            .map(|d| centre + d)
            .filter(|p| p.cmpge(room.min()).all() && p.cmple(room.max()).all())
            .collect();
        candidates.sort_by(|a, b| a.distance(centre).total_cmp(&b.distance(centre)));
        let Some(centre) = candidates.into_iter().find(|&p| free(p)) else {
            continue;
        };
        for yaw in [0.0, FRAC_PI_2, -2.0 * FRAC_PI_2, 0.7, -2.3] {
            let pose = Pose2::new(centre.x, centre.y, yaw);
            let obs = renderer.render(&pose, &cam, &opts);
            let labels = obs
                .semantic
                .as_ref()
                .expect("semantic rendering was requested");
            let hist = semantic_histogram(labels, &obs.depth, &cam, &params, &grid, 27).unwrap();
            let hit: Vec<bool> = (0..grid.size * grid.size)
                .map(|i| (hist.data[i] - 1.0 / 27.0).abs() > 1e-6)
                .collect();
            let pred = hist.argmax();
            let occ_crop = occupancy_crop(&obs.depth, &cam, &params, &grid).unwrap();
            let occ_hit: Vec<bool> = (0..grid.size * grid.size)
                .map(|i| (occ_crop.data[i] - 1.0 / 3.0).abs() > 1e-6)
                .collect();
            let occ_pred = occ_crop.argmax();
            let gt_sem = gt_crop(
                &maps.semantic,
                &maps.spec,
                &pose,
                &grid,
                0u8,
                GtCropOptions::default(),
            )
            .unwrap();
            let gt_occ = gt_crop(
                &maps.occupancy,
                &maps.spec,
                &pose,
                &grid,
                0u8,
                GtCropOptions::default(),
            )
            .unwrap();
            let surf_sem = surface_gt(&fine_maps.semantic, &fine_spec, &pose, &grid, free_sem);
            let surf_occ = surface_gt(&fine_maps.occupancy, &fine_spec, &pose, &grid, free_occ);
            for (s, &(dr, dc)) in SHIFTS.iter().enumerate() {
                sem[s].add(&pred, &hit, &gt_sem, dr, dc);
                occ[s].add(&occ_pred, &occ_hit, &gt_occ, dr, dc);
                sem_surface[s].add(&pred, &hit, &surf_sem, dr, dc);
                occ_surface[s].add(&occ_pred, &occ_hit, &surf_occ, dr, dc);
            }
            views += 1;
        }
    }
    assert!(views >= 10, "only {views} views");
    let rates = |s: &[Score]| s.iter().map(Score::rate).collect::<Vec<_>>();
    let (sr, or) = (rates(&sem), rates(&occ));
    eprintln!("semantic agreement by shift {SHIFTS:?}: {sr:.3?}");
    eprintln!("occupancy agreement by shift: {or:.3?}");
    let (ssr, sor) = (rates(&sem_surface), rates(&occ_surface));
    eprintln!("surface-convention semantic agreement: {ssr:.3?}");
    eprintln!("surface-convention occupancy agreement: {sor:.3?}");
    assert!(
        sem[0].total > 1000,
        "too few compared cells: {}",
        sem[0].total
    );
    // The decisive check: against ground truth in the sensor's surface
    // convention, no shift of the crops by one or two cells, forward or
    // sideways, agrees as well as none.
    for r in [&ssr, &sor] {
        assert!(
            r[0] > 0.85,
            "surface-convention agreement at offset 0: {r:.3?}"
        );
        for s in 1..SHIFTS.len() {
            assert!(r[s] < r[0] - 0.02, "shift {:?}: {r:.3?}", SHIFTS[s]);
        }
    }
    // The plain crops (each cell labelled by its centre) agree too, with the
    // expected sub-cell lean: a surface facing the agent puts its points in
    // the cell its face crosses, whose centre lies in front of the surface
    // half of the time, so against centre labels the best row shift lies
    // between 0 and one cell away from the agent; two cells either way (the
    // size of the published offset, Q2) and one toward the agent are worse,
    // and sideways the peak is at 0.
    assert!(sr[0] > 0.75, "semantic agreement at offset 0: {sr:.3?}");
    assert!(or[0] > 0.8, "occupancy agreement at offset 0: {or:.3?}");
    for r in [&sr, &or] {
        for s in 5..9 {
            assert!(r[s] < r[0], "column shift {:?}: {r:.3?}", SHIFTS[s]);
        }
        assert!(r[3] < r[0] - 0.03 && r[4] < r[0] - 0.03, "{r:.3?}");
        assert!(r[2] < r[0], "{r:.3?}");
        assert!(r[1] < r[0] + 0.05, "{r:.3?}");
    }
}

/// The windowed occupancy crop the agent registers is the dense crop, bit
/// for bit, on rendered views of a house: at the predictor's 64 grid and the
/// reference's 384 one, with both point filters the agent uses and with
/// out-of-grid points clamped or dropped; outside its window every cell is
/// the uniform 1/3 and the window is exactly the cells that got points.
#[test]
fn windowed_occupancy_crop_is_the_dense_crop_bit_for_bit() {
    let scene = generate_house("windowed-test", 3, &HouseConfig::default());
    let renderer = Renderer::new(&scene);
    let cam = CameraIntrinsics::default().with_size(96, 96);
    let opts = RenderOptions {
        semantic: false,
        threads: 1,
        clamp_far: false,
    };
    let mut checked = 0;
    for (i, room) in scene.rooms.iter().enumerate() {
        let c = 0.5 * (room.min() + room.max());
        let pose = Pose2::new(c.x, c.y, 0.9 * i as f32);
        let obs = renderer.render(&pose, &cam, &opts);
        for grid in [
            EgoGrid::default(),
            EgoGrid::new(384, 0.1),
            EgoGrid::new(20, 0.1),
        ] {
            for params in [
                ProjectionParams::default(),
                ProjectionParams {
                    max_height: 1.5,
                    ..ProjectionParams::default()
                },
                ProjectionParams {
                    out_of_grid: OutOfGrid::Drop,
                    ..ProjectionParams::default()
                },
            ] {
                let dense = occupancy_crop(&obs.depth, &cam, &params, &grid).unwrap();
                let w = occupancy_crop_windowed(&obs.depth, &cam, &params, &grid).unwrap();
                assert!(w.is_consistent());
                let got = w.to_dense();
                assert_eq!(got.len(), dense.data.len());
                assert!(
                    got.iter()
                        .zip(&dense.data)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "room {i}, grid {}, {params:?}",
                    grid.size
                );
                // The window is the bounding box of the cells with points.
                let counts = occupancy_counts(&obs.depth, &cam, &params, &grid).unwrap();
                let g = grid.size;
                let hit: Vec<(usize, usize)> = (0..g * g)
                    .filter(|&k| counts.occupied.data[k] + counts.free.data[k] > 0)
                    .map(|k| (k / g, k % g))
                    .collect();
                if hit.is_empty() {
                    assert_eq!(w.rows * w.cols, 0);
                } else {
                    assert_eq!(w.row0, hit.iter().map(|h| h.0).min().unwrap());
                    assert_eq!(w.col0, hit.iter().map(|h| h.1).min().unwrap());
                    assert_eq!(w.row0 + w.rows - 1, hit.iter().map(|h| h.0).max().unwrap());
                    assert_eq!(w.col0 + w.cols - 1, hit.iter().map(|h| h.1).max().unwrap());
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 10, "only {checked} views had points");
    // Bad inputs give the dense crop's errors.
    let obs = renderer.render(&Pose2::new(0.0, 0.0, 0.0), &cam, &opts);
    let other = cam.with_size(64, 64);
    let grid = EgoGrid::default();
    let params = ProjectionParams::default();
    let dense = occupancy_crop(&obs.depth, &other, &params, &grid).unwrap_err();
    let windowed = occupancy_crop_windowed(&obs.depth, &other, &params, &grid).unwrap_err();
    assert_eq!(dense.to_string(), windowed.to_string());
    let bad = ProjectionParams {
        min_depth: 4.0,
        ..params
    };
    let dense = occupancy_crop(&obs.depth, &cam, &bad, &grid).unwrap_err();
    let windowed = occupancy_crop_windowed(&obs.depth, &cam, &bad, &grid).unwrap_err();
    assert_eq!(dense.to_string(), windowed.to_string());
}
