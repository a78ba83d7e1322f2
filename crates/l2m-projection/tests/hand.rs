//! Projection on hand-computed inputs: every expected cell below was worked
//! out by hand (or with exact rational arithmetic) from the reference camera
//! model `X = xn d t`, `Y = yn d t`, `Z = -d`, `xn = -1 + 2u/(W-1)`,
//! `yn = 1 - 2v/(H-1)` and the discretisation `row = 31 + floor(-f/0.1)`,
//! `col = 31 + floor(r/0.1)`.

use l2m_core::image::{DepthImage, LabelImage};
use l2m_core::{CameraIntrinsics, EgoGrid, OccupancyClass};
use l2m_projection::*;

fn camera(size: usize, height: f32) -> CameraIntrinsics {
    CameraIntrinsics {
        width: size,
        height: size,
        hfov: std::f32::consts::FRAC_PI_2,
        camera_height: height,
        max_depth: 10.0,
    }
}

/// Cells of the crop that differ from the empty value `(1/3, 1/3, 1/3)`.
fn hit_cells(crop: &EgoCrop) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for r in 0..crop.size {
        for c in 0..crop.size {
            if (crop.at(0, r, c) - 1.0 / 3.0).abs() > 1e-6 {
                out.push((r, c));
            }
        }
    }
    out
}

#[test]
fn wall_at_2_05_m_fills_row_10_at_predicted_columns() {
    // 9 x 9, hfov 90: xn = yn-reversed = -1, -0.75, ..., 1. At d = 2.05:
    // X/0.1 = -20.5, -15.375, -10.25, -5.125, 0, 5.125, 10.25, 15.375, 20.5
    // -> cols 10, 15, 20, 25, 31, 36, 41, 46, 51; forward 2.05 -> row 10.
    // Y = 2.05, 1.54, 1.025 (rows v = 0..2, removed by Y < 1), 0.51, 0, -0.51
    // (occupied, Y > -1), -1.025, -1.54, -2.05 (free).
    let cam = camera(9, 1.25);
    let depth = DepthImage::new(9, 9, 1, 2.05);
    let counts = occupancy_counts(
        &depth,
        &cam,
        &ProjectionParams::default(),
        &EgoGrid::default(),
    )
    .unwrap();
    let cols = [10usize, 15, 20, 25, 31, 36, 41, 46, 51];
    for r in 0..64 {
        for c in 0..64 {
            let expect = if r == 10 && cols.contains(&c) { 3 } else { 0 };
            assert_eq!(counts.occupied[(r, c)], expect, "occupied at ({r}, {c})");
            assert_eq!(counts.free[(r, c)], expect, "free at ({r}, {c})");
        }
    }
    // Section 3.6: (1/3, 3 + 1e-5, 3 + 1e-5) / sum.
    let crop = counts.probabilities();
    let s = 1.0 / 3.0 + 2.0 * 3.00001;
    let cell = crop.cell(10, 36);
    assert!((cell[0] - (1.0 / 3.0) / s).abs() < 1e-6);
    assert!((cell[1] - 3.00001 / s).abs() < 1e-6);
    assert!((cell[2] - 3.00001 / s).abs() < 1e-6);
    assert_eq!(hit_cells(&crop).len(), 9);
    assert_eq!(crop.cell(40, 40), vec![1.0 / 3.0; 3]);
}

#[test]
fn wall_at_exactly_2_m_lands_in_row_11() {
    // f = 2.0: row = 31 + floor(-20) = 11 (the reference's 190 - floor(f/0.1)
    // rule shifted by 160, with f/0.1 an integer).
    let cam = camera(9, 1.25);
    let crop = occupancy_crop(
        &DepthImage::new(9, 9, 1, 2.0),
        &cam,
        &ProjectionParams::default(),
        &EgoGrid::default(),
    )
    .unwrap();
    let hits = hit_cells(&crop);
    assert_eq!(hits.len(), 9);
    assert!(hits.iter().all(|&(r, _)| r == 11), "{hits:?}");
}

#[test]
fn occupancy_probability_of_five_occupied_points_matches_reference_example() {
    // Section 3.6's example: 5 occupied, 0 free -> (0.059, 0.882, 0.059).
    let mut counts = occupancy_counts(
        &DepthImage::new(1, 1, 1, f32::NAN),
        &camera(1, 1.25),
        &ProjectionParams::default(),
        &EgoGrid::default(),
    )
    .unwrap();
    counts.occupied[(5, 6)] = 5;
    let p = counts.probabilities().cell(5, 6);
    assert!((p[0] - 0.0588).abs() < 1e-3 && (p[2] - 0.0588).abs() < 1e-3);
    assert!((p[1] - 0.8824).abs() < 1e-3);
    assert!((p[1] - 5.00001 / (5.00001 + 2.0 / 3.0)).abs() < 1e-6);
}

#[test]
fn floor_only_image_gives_free_cells_at_hand_computed_positions() {
    // 6 x 6, camera 1.25 m: yn = 1, 0.6, 0.2, -0.2, -0.6, -1. The floor is at
    // planar depth d = 1.25 / (-yn): rows v = 0..2 see no floor (NaN, no
    // return), v = 3 is 6.25 m (removed by d < 3), v = 4 is 2.0833 m
    // (forward 20.83 cells -> row 10; X/0.1 = 20.83 xn with xn = -1, -0.6,
    // -0.2, 0.2, 0.6, 1 -> cols 10, 18, 26, 35, 43, 51), v = 5 is 1.25 m
    // (row 18; X/0.1 = 12.5 xn -> cols 18, 23, 28, 33, 38, 43).
    let cam = camera(6, 1.25);
    let mut depth = DepthImage::new(6, 6, 1, f32::NAN);
    for v in 3..6 {
        let yn = 1.0 - 2.0 * v as f32 / 5.0;
        for u in 0..6 {
            depth.data[v * 6 + u] = 1.25 / -yn;
        }
    }
    let counts = occupancy_counts(
        &depth,
        &cam,
        &ProjectionParams::default(),
        &EgoGrid::default(),
    )
    .unwrap();
    let mut expected = Vec::new();
    for c in [10, 18, 26, 35, 43, 51] {
        expected.push((10usize, c));
    }
    for c in [18, 23, 28, 33, 38, 43] {
        expected.push((18usize, c));
    }
    for r in 0..64 {
        for c in 0..64 {
            let n = u32::from(expected.contains(&(r, c)));
            assert_eq!(counts.free[(r, c)], n, "free at ({r}, {c})");
            assert_eq!(counts.occupied[(r, c)], 0, "occupied at ({r}, {c})");
        }
    }
}

#[test]
fn other_camera_height_uses_floor_relative_thresholds() {
    // Camera 1.44 m, 9 x 9: the floor at v = 6, 7, 8 is 2.88, 1.92, 1.44 m
    // away -> rows 2, 11, 16 (exact arithmetic, >= 0.2 cells from any edge).
    let cam = camera(9, 1.44);
    let mut depth = DepthImage::new(9, 9, 1, f32::INFINITY);
    for v in 5..9 {
        let yn = 1.0 - 2.0 * v as f32 / 8.0;
        for u in 0..9 {
            depth.data[v * 9 + u] = 1.44 / -yn;
        }
    }
    let params = ProjectionParams::default();
    let counts = occupancy_counts(&depth, &cam, &params, &EgoGrid::default()).unwrap();
    let rows: [(usize, [usize; 9]); 3] = [
        (2, [2, 9, 16, 23, 31, 38, 45, 52, 59]),
        (11, [11, 16, 21, 26, 31, 35, 40, 45, 50]),
        (16, [16, 20, 23, 27, 31, 34, 38, 41, 45]),
    ];
    let total: u32 = counts.free.data.iter().sum();
    assert_eq!(total, 27);
    assert_eq!(counts.occupied.data.iter().sum::<u32>(), 0);
    for (r, cols) in rows {
        for c in cols {
            assert_eq!(counts.free[(r, c)], 1, "free at ({r}, {c})");
        }
    }
    // A point 0.3 m above the floor is an obstacle for this camera
    // (Y = -1.14 > 0.25 - 1.44) though below the reference's fixed Y > -1.
    assert_eq!(params.label(&cam, -1.14), OccupancyClass::Occupied);
    assert_eq!(params.label(&camera(9, 1.25), -1.14), OccupancyClass::Free);
    // And the reference thresholds are exactly Y < 1 and Y > -1 at 1.25 m.
    let c125 = camera(9, 1.25);
    assert_eq!(params.max_camera_y(&c125), 1.0);
    assert_eq!(params.obstacle_camera_y(&c125), -1.0);
}

#[test]
fn filters_are_strict_at_their_bounds() {
    // One pixel: xn = yn = 0, the point (0, 0, -d), forward d.
    let cam = camera(1, 1.25);
    let params = ProjectionParams::default();
    let grid = EgoGrid::default();
    let count = |d: f32| {
        let c = occupancy_counts(&DepthImage::new(1, 1, 1, d), &cam, &params, &grid).unwrap();
        (
            c.occupied.data.iter().sum::<u32>(),
            c.free.data.iter().sum::<u32>(),
        )
    };
    assert_eq!(count(0.5), (0, 0));
    assert_eq!(count(3.0), (0, 0));
    assert_eq!(count(0.0), (0, 0));
    assert_eq!(count(-1.0), (0, 0));
    assert_eq!(count(f32::NAN), (0, 0));
    assert_eq!(count(f32::INFINITY), (0, 0));
    assert_eq!(count(0.51), (1, 0));
    assert_eq!(count(2.99), (1, 0));
    // 0.51 m ahead: row 31 + floor(-5.1) = 25, col 31 (Y = 0 -> occupied).
    let c = occupancy_counts(&DepthImage::new(1, 1, 1, 0.51), &cam, &params, &grid).unwrap();
    assert_eq!(c.occupied[(25, 31)], 1);
    // The height filter: Y < 1 strictly.
    assert!(params.keeps(&cam, 2.0, 0.999));
    assert!(!params.keeps(&cam, 2.0, 1.0));
}

#[test]
fn out_of_grid_points_clamp_or_drop() {
    // A 3 m-plus range with a small grid: a point 2 m ahead in an 8-cell grid
    // (agent cell 3) falls at row 3 - 20 -> clamped to 0, or dropped.
    let cam = camera(1, 1.25);
    let grid = EgoGrid::new(8, 0.1);
    let depth = DepthImage::new(1, 1, 1, 2.0);
    let clamp = occupancy_counts(&depth, &cam, &ProjectionParams::default(), &grid).unwrap();
    assert_eq!(clamp.occupied[(0, 3)], 1);
    let drop = ProjectionParams {
        out_of_grid: OutOfGrid::Drop,
        ..Default::default()
    };
    let dropped = occupancy_counts(&depth, &cam, &drop, &grid).unwrap();
    assert_eq!(dropped.occupied.data.iter().sum::<u32>(), 0);
}

#[test]
fn full_size_grid_contains_the_64_crop_at_offset_160() {
    let cam = camera(9, 1.25);
    let depth = DepthImage::new(9, 9, 1, 2.05);
    let p = ProjectionParams::default();
    let small = occupancy_crop(&depth, &cam, &p, &EgoGrid::default()).unwrap();
    let big = occupancy_crop(&depth, &cam, &p, &EgoGrid::new(384, 0.1)).unwrap();
    for k in 0..3 {
        for r in 0..64 {
            for c in 0..64 {
                assert_eq!(small.at(k, r, c), big.at(k, r + 160, c + 160));
            }
        }
    }
}

#[test]
fn bad_shapes_are_typed_errors() {
    let cam = camera(9, 1.25);
    let err = occupancy_crop(
        &DepthImage::new(8, 9, 1, 1.0),
        &cam,
        &ProjectionParams::default(),
        &EgoGrid::default(),
    )
    .unwrap_err();
    assert!(matches!(err, ProjectionError::DepthShape { width: 8, .. }));
    assert!(err.to_string().contains("8x9"), "{err}");
    let bad = ProjectionParams {
        max_depth: 0.1,
        ..Default::default()
    };
    assert!(matches!(
        occupancy_crop(
            &DepthImage::new(9, 9, 1, 1.0),
            &cam,
            &bad,
            &EgoGrid::default()
        ),
        Err(ProjectionError::InvalidParameter {
            name: "max_depth",
            ..
        })
    ));
    let labels = LabelImage::new(3, 3, 1, 27);
    assert!(matches!(
        semantic_histogram(
            &labels,
            &DepthImage::new(3, 3, 1, 1.0),
            &camera(3, 1.25),
            &ProjectionParams::default(),
            &EgoGrid::default(),
            27
        ),
        Err(ProjectionError::LabelOutOfRange { label: 27, .. })
    ));
    let probs = vec![0.5f32; 10];
    let err = semantic_probabilities(
        ClassProbabilities {
            classes: 27,
            width: 3,
            height: 3,
            data: &probs,
        },
        &DepthImage::new(3, 3, 1, 1.0),
        &camera(3, 1.25),
        &ProjectionParams::default(),
        &EgoGrid::default(),
    )
    .unwrap_err();
    assert!(matches!(
        err,
        ProjectionError::ProbabilityShape { expected: 243, .. }
    ));
}

/// The 3 x 3 semantic scene: depth 2.05 everywhere, so row v = 0 (Y = 2.05)
/// is filtered and rows v = 1, 2 land at crop row 10, columns
/// 31 + floor(-20.5) = 10, 31 and 31 + 20 = 51.
fn labels_3x3() -> LabelImage {
    LabelImage::from_vec(3, 3, 1, vec![6, 6, 6, 1, 3, 5, 1, 17, 15])
}

#[test]
fn semantic_histogram_by_hand() {
    let crop = semantic_histogram(
        &labels_3x3(),
        &DepthImage::new(3, 3, 1, 2.05),
        &camera(3, 1.25),
        &ProjectionParams::default(),
        &EgoGrid::default(),
        27,
    )
    .unwrap();
    assert_eq!((crop.channels, crop.size), (27, 64));
    // Cell (10, 10): two chairs -> chair (2 + 1e-5)/2, every other 1e-5/2.
    let a = crop.cell(10, 10);
    assert!((a[1] - 2.00001 / 2.0).abs() < 1e-7);
    for (k, v) in a.iter().enumerate() {
        if k != 1 {
            assert!((v - 0.5e-5).abs() < 1e-9, "class {k}: {v}");
        }
    }
    // Cell (10, 31): a table and free-space -> (1 + 1e-5)/2 each; the cell
    // sums to 1 + 27e-5/2, not renormalised (Q12).
    let b = crop.cell(10, 31);
    assert!((b[3] - 1.00001 / 2.0).abs() < 1e-7);
    assert!((b[17] - 1.00001 / 2.0).abs() < 1e-7);
    assert!((b.iter().sum::<f32>() - (1.0 + 27.0e-5 / 2.0)).abs() < 1e-6);
    // Cell (10, 51): a sofa and a wall; the bed row (v = 0) is filtered.
    let c = crop.cell(10, 51);
    assert!((c[5] - 1.00001 / 2.0).abs() < 1e-7 && (c[15] - 1.00001 / 2.0).abs() < 1e-7);
    assert!(c[6] < 1e-4);
    // Empty cells: 1/27.
    assert_eq!(crop.cell(0, 0), vec![1.0 / 27.0; 27]);
    assert_eq!(crop.argmax()[(10, 10)], 1);
}

#[test]
fn semantic_depth_is_resized_by_nearest_neighbour() {
    // Depth at 6 x 6, labels at 3 x 3: label pixel u takes depth pixel 2u.
    // Only those pixels carry 2.05; the rest are NaN, so any other sampling
    // would lose points.
    let mut depth = DepthImage::new(6, 6, 1, f32::NAN);
    for v in [0, 2, 4] {
        for u in [0, 2, 4] {
            depth.data[v * 6 + u] = 2.05;
        }
    }
    let params = ProjectionParams::default();
    let direct = semantic_histogram(
        &labels_3x3(),
        &DepthImage::new(3, 3, 1, 2.05),
        &camera(3, 1.25),
        &params,
        &EgoGrid::default(),
        27,
    )
    .unwrap();
    let resized = semantic_histogram(
        &labels_3x3(),
        &depth,
        &camera(6, 1.25),
        &params,
        &EgoGrid::default(),
        27,
    )
    .unwrap();
    assert_eq!(direct, resized);
    let r = resize_nearest(&depth, 3, 3);
    assert!(r.data.iter().all(|&d| d == 2.05));
}

#[test]
fn soft_probabilities_average_per_cell() {
    // Two classes, the 3 x 3 scene: cell (10, 31) averages pixels (1, 1) and
    // (1, 2).
    let mut data = vec![0.5f32; 2 * 9];
    data[4] = 0.9; // class 0 at (u=1, v=1)
    data[9 + 4] = 0.1;
    data[7] = 0.3; // class 0 at (u=1, v=2)
    data[9 + 7] = 0.7;
    let crop = semantic_probabilities(
        ClassProbabilities {
            classes: 2,
            width: 3,
            height: 3,
            data: &data,
        },
        &DepthImage::new(3, 3, 1, 2.05),
        &camera(3, 1.25),
        &ProjectionParams::default(),
        &EgoGrid::default(),
    )
    .unwrap();
    let c = crop.cell(10, 31);
    assert!((c[0] - 0.6).abs() < 1e-6 && (c[1] - 0.4).abs() < 1e-6);
    assert_eq!(crop.cell(10, 10), vec![0.5, 0.5]);
    assert_eq!(crop.cell(20, 20), vec![0.5, 0.5]);
    // Hard labels as one-hot probabilities give the histogram without the
    // 1e-5 terms.
    let labels = labels_3x3();
    let mut onehot = vec![0f32; 27 * 9];
    for (i, &l) in labels.data.iter().enumerate() {
        onehot[l as usize * 9 + i] = 1.0;
    }
    let soft = semantic_probabilities(
        ClassProbabilities {
            classes: 27,
            width: 3,
            height: 3,
            data: &onehot,
        },
        &DepthImage::new(3, 3, 1, 2.05),
        &camera(3, 1.25),
        &ProjectionParams::default(),
        &EgoGrid::default(),
    )
    .unwrap();
    assert!((soft.at(3, 10, 31) - 0.5).abs() < 1e-7);
    assert!((soft.at(1, 10, 10) - 1.0).abs() < 1e-7);
}
