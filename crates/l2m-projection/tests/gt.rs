//! Ground-truth crops at known poses, and the frame agreement between
//! projected labels and ground truth on an analytically rendered scene.

use std::f32::consts::{FRAC_PI_2, PI};

use glam::Vec2;
use l2m_core::image::{DepthImage, LabelImage};
use l2m_core::{CameraIntrinsics, EgoGrid, Grid, GridSpec, Pose2};
use l2m_projection::*;

/// A 2 m x 2 m world at 0.1 m (x in [0, 2), y in (0, 2]), free (2) everywhere
/// except world cell (5, 12) = 7, whose centre is (1.25, 1.45).
fn small_world() -> (Grid<u8>, GridSpec) {
    let spec = GridSpec {
        x_min: 0.0,
        y_max: 2.0,
        cell: 0.1,
        rows: 20,
        cols: 20,
    };
    let mut g = spec.grid(2u8);
    g[(5, 12)] = 7;
    (g, spec)
}

fn find(crop: &Grid<u8>, value: u8) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for r in 0..crop.rows {
        for c in 0..crop.cols {
            if crop[(r, c)] == value {
                out.push((r, c));
            }
        }
    }
    out
}

#[test]
fn gt_crop_at_known_poses() {
    let (world, spec) = small_world();
    let grid = EgoGrid::default();
    let opts = GtCropOptions::default();
    // The marked cell is 0.45 m north and 0.25 m east of (1.0, 1.0).
    // Facing north: forward 0.45, right 0.25 -> row 31 + floor(-4.5) = 26,
    // col 31 + 2 = 33.
    let cases = [
        (Pose2::new(1.0, 1.0, FRAC_PI_2), (26, 33)),
        // Facing east: forward 0.25, right -0.45 -> (28, 26).
        (Pose2::new(1.0, 1.0, 0.0), (28, 26)),
        // Facing west: forward -0.25, right 0.45 -> (33, 35).
        (Pose2::new(1.0, 1.0, PI), (33, 35)),
        // Facing south: forward -0.45, right -0.25 -> (35, 28).
        (Pose2::new(1.0, 1.0, -FRAC_PI_2), (35, 28)),
        // Shifted by whole cells (+2 east, -1 north), facing north:
        // forward 0.55, right 0.05 -> (25, 31).
        (Pose2::new(1.2, 0.9, FRAC_PI_2), (25, 31)),
    ];
    for (pose, cell) in cases {
        let crop = gt_crop(&world, &spec, &pose, &grid, 0u8, opts).unwrap();
        assert_eq!(find(&crop, 7), vec![cell], "pose {pose:?}");
    }
}

#[test]
fn gt_crop_outside_the_world_is_void() {
    let (world, spec) = small_world();
    let crop = gt_crop(
        &world,
        &spec,
        &Pose2::new(1.0, 1.0, FRAC_PI_2),
        &EgoGrid::default(),
        0u8,
        GtCropOptions::default(),
    )
    .unwrap();
    // The world spans 1 m on each side of the agent: crop rows and cols
    // 21..=40 (centres at +-0.95 m) are inside, everything else is void.
    for r in 0..64 {
        for c in 0..64 {
            let inside = (21..=40).contains(&r) && (21..=40).contains(&c);
            assert_eq!(crop[(r, c)] != 0, inside, "({r}, {c})");
        }
    }
    let wide = gt_crop_i64(
        &world,
        &spec,
        &Pose2::new(1.0, 1.0, FRAC_PI_2),
        &EgoGrid::default(),
        GtCropOptions::default(),
    )
    .unwrap();
    assert_eq!(wide[(26, 33)], 7i64);
    assert_eq!(wide[(0, 0)], 0i64);
}

#[test]
fn forward_offset_reproduces_the_published_two_cell_shift() {
    let (world, spec) = small_world();
    let crop = gt_crop(
        &world,
        &spec,
        &Pose2::new(1.0, 1.0, FRAC_PI_2),
        &EgoGrid::default(),
        0u8,
        GtCropOptions {
            forward_offset_cells: 2,
        },
    )
    .unwrap();
    // Q2: labels two cells closer to the agent (higher row).
    assert_eq!(find(&crop, 7), vec![(28, 33)]);
}

#[test]
fn gt_crop_rejects_a_map_that_disagrees_with_its_spec() {
    let (_, spec) = small_world();
    let world = Grid::new(19, 20, 0u8);
    let err = gt_crop(
        &world,
        &spec,
        &Pose2::default(),
        &EgoGrid::default(),
        0u8,
        GtCropOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(err, ProjectionError::WorldShape { rows: 19, .. }));
}

const WALL: u8 = 15;
const FLOOR: u8 = 17;

/// A scene: floor everywhere, a wall filling the half-plane `n . p >= c`.
struct HalfPlaneScene {
    n: Vec2,
    c: f32,
}

impl HalfPlaneScene {
    /// Analytic planar depth and labels for a level camera at `pose`.
    fn render(&self, pose: &Pose2, cam: &CameraIntrinsics) -> (DepthImage, LabelImage) {
        let mut depth = DepthImage::new(cam.width, cam.height, 1, f32::NAN);
        let mut labels = LabelImage::new(cam.width, cam.height, 1, 0);
        let (tx, ty) = (cam.tan_x(), cam.tan_y());
        for v in 0..cam.height {
            for u in 0..cam.width {
                let (xn, yn) = cam.normalised(u as f32, v as f32);
                // Horizontal direction per metre of planar depth.
                let dir = pose.forward() + pose.right() * (xn * tx);
                let denom = self.n.dot(dir);
                let wall = if denom > 1e-6 {
                    Some((self.c - self.n.dot(pose.position())) / denom)
                } else {
                    None
                };
                let floor = if yn < 0.0 {
                    Some(cam.camera_height / (-yn * ty))
                } else {
                    None
                };
                let hit = match (wall, floor) {
                    (Some(w), Some(f)) if f < w => Some((f, FLOOR)),
                    (Some(w), _) if w > 0.0 => Some((w, WALL)),
                    (None, Some(f)) => Some((f, FLOOR)),
                    _ => None,
                };
                if let Some((d, l)) = hit {
                    depth.data[v * cam.width + u] = d;
                    labels.data[v * cam.width + u] = l;
                }
            }
        }
        (depth, labels)
    }

    fn topdown(&self, spec: &GridSpec) -> Grid<u8> {
        let mut g = spec.grid(FLOOR);
        for r in 0..spec.rows {
            for col in 0..spec.cols {
                // A cell is wall if any part of it is: the sensor sees the
                // wall's face in the cell the face crosses.
                let p = spec.cell_center(r as i64, col as i64);
                let h = 0.5 * spec.cell;
                let reach = self.n.x.abs() * h + self.n.y.abs() * h;
                if self.n.dot(p) + reach > self.c {
                    g[(r, col)] = WALL;
                }
            }
        }
        g
    }
}

/// (agreement over cells hit by points, wall IoU) between the projected
/// labels and the GT crop cut with `offset`.
fn agreement(pred: &Grid<u8>, hit: &[bool], gt: &Grid<u8>) -> (f32, f32) {
    let (mut same, mut n, mut inter, mut union) = (0, 0, 0, 0);
    for i in 0..pred.data.len() {
        if !hit[i] {
            continue;
        }
        n += 1;
        same += usize::from(pred.data[i] == gt.data[i]);
        let (a, b) = (pred.data[i] == WALL, gt.data[i] == WALL);
        inter += usize::from(a && b);
        union += usize::from(a || b);
    }
    (same as f32 / n as f32, inter as f32 / union.max(1) as f32)
}

#[test]
fn projected_labels_land_on_the_ground_truth_without_offset() {
    let spec = GridSpec {
        x_min: -10.0,
        y_max: 10.0,
        cell: 0.1,
        rows: 200,
        cols: 200,
    };
    let cam = CameraIntrinsics::default().with_size(128, 128);
    let grid = EgoGrid::default();
    let params = ProjectionParams::default();
    // Walls ahead at non-grid-aligned distances. Axis-aligned headings from
    // grid-aligned positions must agree exactly; oblique walls differ only in
    // cells the wall line barely clips.
    let cases = [
        (
            Pose2::new(0.0, 0.0, FRAC_PI_2),
            Vec2::new(0.0, 1.0),
            2.03,
            1.0,
            1.0,
        ),
        (
            Pose2::new(0.3, -0.2, 0.0),
            Vec2::new(1.0, 0.0),
            1.77,
            1.0,
            1.0,
        ),
        (
            Pose2::new(0.0, 0.0, PI),
            Vec2::new(-1.0, 0.0),
            2.46,
            1.0,
            1.0,
        ),
        (
            Pose2::new(0.12, 0.07, 0.6),
            Vec2::new(0.8, 0.6),
            2.2,
            0.93,
            0.7,
        ),
        (
            Pose2::new(-0.4, 0.5, -2.3),
            Vec2::new(-0.6, -0.8),
            1.5,
            0.93,
            0.7,
        ),
    ];
    for (pose, n, dist, min_acc, min_iou) in cases {
        let scene = HalfPlaneScene {
            n,
            c: n.dot(pose.position()) + dist,
        };
        let (depth, labels) = scene.render(&pose, &cam);
        let hist = semantic_histogram(&labels, &depth, &cam, &params, &grid, 27).unwrap();
        let pred = hist.argmax();
        let hit: Vec<bool> = (0..grid.size * grid.size)
            .map(|i| (hist.data[i] - 1.0 / 27.0).abs() > 1e-6)
            .collect();
        let nhit = hit.iter().filter(|&&h| h).count();
        assert!(nhit > 100, "pose {pose:?}: only {nhit} cells hit");
        let world = scene.topdown(&spec);
        let score = |k: i32| {
            let gt = gt_crop(
                &world,
                &spec,
                &pose,
                &grid,
                0u8,
                GtCropOptions {
                    forward_offset_cells: k,
                },
            )
            .unwrap();
            agreement(&pred, &hit, &gt)
        };
        let (acc0, iou0) = score(0);
        assert!(acc0 >= min_acc, "pose {pose:?}: agreement {acc0}");
        assert!(iou0 >= min_iou, "pose {pose:?}: wall IoU {iou0}");
        for k in [-2, -1, 1, 2] {
            let (acc, iou) = score(k);
            assert!(
                acc < acc0,
                "pose {pose:?}: offset {k} agrees {acc} >= {acc0}"
            );
            assert!(iou < iou0, "pose {pose:?}: offset {k} IoU {iou} >= {iou0}");
        }
    }
}
