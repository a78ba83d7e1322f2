//! Ego/global transforms: exact 90-degree turns, whole-cell shifts, round
//! trips and the agent cell, against hand-derived cell formulas.
//!
//! With the 64 crop (agent corner at continuous index 30.5) and the 384 map
//! (corner 190.5), crop cell `(i, j)` seen from a pose that differs from the
//! start only by a turn lands at global cell:
//! * no turn: `(160 + i, 160 + j)`;
//! * left 90 degrees: `(221 - j, 160 + i)`;
//! * right 90 degrees: `(160 + j, 221 - i)`;
//! * 180 degrees: `(221 - i, 221 - j)`.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::f32::consts::{FRAC_PI_2, PI};

use l2m_core::{EgoGrid, Pose2};
use l2m_map::*;

const G: usize = 64;
const N: usize = 384;

fn frame(start: Pose2) -> MapFrame {
    MapFrame::new(start, EgoGrid::new(N, 0.1))
}

/// A crop whose value at (k, i, j) is unique and positive.
fn pattern(channels: usize) -> Vec<f32> {
    (0..channels * G * G)
        .map(|x| 1.0 + (x as f32 * 0.618_034).fract())
        .collect()
}

fn at(data: &[f32], size: usize, k: usize, r: usize, c: usize) -> f32 {
    data[(k * size + r) * size + c]
}

fn check_mapping(start: Pose2, pose: Pose2, cell: impl Fn(usize, usize) -> (usize, usize)) {
    let f = frame(start);
    let crop = pattern(2);
    let patch = ego_to_global(&f, &pose, &crop, 2, &EgoGrid::default()).unwrap();
    let mut covered = 0;
    for i in 0..G {
        for j in 0..G {
            let (r, c) = cell(i, j);
            for k in 0..2 {
                assert_eq!(
                    patch.get(k, r, c),
                    Some(at(&crop, G, k, i, j)),
                    "crop ({i}, {j}) -> global ({r}, {c}), pose {pose:?}"
                );
            }
        }
    }
    // Nothing else is covered.
    for r in 0..N {
        for c in 0..N {
            covered += usize::from(patch.get(0, r, c).is_some());
        }
    }
    assert_eq!(covered, G * G);
}

#[test]
fn identity_places_the_crop_at_rows_and_cols_160_to_223() {
    let start = Pose2::new(2.3, -1.7, 0.4);
    check_mapping(start, start, |i, j| (160 + i, 160 + j));
}

#[test]
fn quarter_turns_are_exact() {
    for yaw0 in [0.0f32, FRAC_PI_2, 0.4, -2.0] {
        let start = Pose2::new(1.5, 0.25, yaw0);
        let turn = |d: f32| Pose2::new(1.5, 0.25, yaw0 + d);
        check_mapping(start, turn(FRAC_PI_2), |i, j| (221 - j, 160 + i));
        check_mapping(start, turn(-FRAC_PI_2), |i, j| (160 + j, 221 - i));
        check_mapping(start, turn(PI), |i, j| (221 - i, 221 - j));
        // Nine 10-degree turns accumulated in f32 are a quarter turn too.
        let mut yaw = yaw0;
        for _ in 0..9 {
            yaw = l2m_core::wrap_angle(yaw + 10f32.to_radians());
        }
        check_mapping(start, Pose2::new(1.5, 0.25, yaw), |i, j| (221 - j, 160 + i));
    }
}

#[test]
fn one_cell_by_hand_for_a_left_turn() {
    // Crop cell (21, 31): 0.95 m ahead, 0.05 m right of the turned agent,
    // i.e. 0.05 m ahead of and 0.95 m left of the start: global row
    // 191 + floor(-0.5) = 190, col 191 + floor(-9.5) = 181.
    let start = Pose2::new(0.0, 0.0, 0.0);
    let pose = Pose2::new(0.0, 0.0, FRAC_PI_2);
    let mut crop = vec![0f32; G * G];
    crop[21 * G + 31] = 1.0;
    let f = frame(start);
    let patch = ego_to_global(&f, &pose, &crop, 1, &EgoGrid::default()).unwrap();
    let mut layer = vec![0f32; N * N];
    patch.paint(&mut layer, N);
    let hot: Vec<usize> = (0..N * N).filter(|&i| layer[i] != 0.0).collect();
    assert_eq!(hot, vec![190 * N + 181]);
    // And back: the global one-hot appears at crop (21, 31).
    let back = global_to_ego(&f, &pose, &layer, 1, &[0], &EgoGrid::default(), 0.0).unwrap();
    let hot: Vec<usize> = (0..G * G).filter(|&i| back[i] != 0.0).collect();
    assert_eq!(hot, vec![21 * G + 31]);
}

#[test]
fn whole_cell_shifts_are_exact() {
    // Start facing north at the origin; the agent moves 0.3 m east and 0.5 m
    // north: 5 cells ahead, 3 to the right -> global (155 + i, 163 + j).
    let start = Pose2::new(0.0, 0.0, FRAC_PI_2);
    check_mapping(start, Pose2::new(0.3, 0.5, FRAC_PI_2), |i, j| {
        (155 + i, 163 + j)
    });
    // Facing east from (1, 1), moved 1.2 m east, 0.4 m south: 12 ahead, 4 right.
    let start = Pose2::new(1.0, 1.0, 0.0);
    check_mapping(start, Pose2::new(2.2, 0.6, 0.0), |i, j| (148 + i, 164 + j));
    // A turn and a shift together: turned left and 0.7 m to the start's left
    // (7 cells) -> (221 - j, 160 + i - 7).
    check_mapping(start, Pose2::new(1.0, 1.7, FRAC_PI_2), |i, j| {
        (221 - j, 153 + i)
    });
}

#[test]
fn round_trip_is_exact_for_quarter_turns_and_whole_cells() {
    let start = Pose2::new(-3.0, 2.0, 1.0);
    let f = frame(start);
    let crop = pattern(3);
    for (d, fwd, left) in [
        (FRAC_PI_2, 0.3, -1.1),
        (PI, -2.0, 0.0),
        (-FRAC_PI_2, 0.0, 0.5),
    ] {
        let local = Pose2::new(fwd, left, d);
        let pose = Pose2::compose(&start, &local);
        let patch = ego_to_global(&f, &pose, &crop, 3, &EgoGrid::default()).unwrap();
        let mut layer = vec![0f32; 3 * N * N];
        patch.paint(&mut layer, N);
        let back =
            global_to_ego(&f, &pose, &layer, 3, &[0, 1, 2], &EgoGrid::default(), 0.0).unwrap();
        assert_eq!(back, crop, "pose {pose:?}");
    }
}

#[test]
fn round_trip_reproduces_a_linear_field_at_any_pose() {
    // Bilinear interpolation is exact for affine functions, so away from the
    // crop border ego -> global -> ego returns the field up to rounding.
    let start = Pose2::new(0.4, -0.3, 0.2);
    let f = frame(start);
    let field = |i: usize, j: usize| 2.0 + 0.013 * i as f32 - 0.007 * j as f32;
    let crop: Vec<f32> = (0..G * G).map(|x| field(x / G, x % G)).collect();
    for pose in [
        Pose2::new(1.37, 0.52, 0.2 + 0.61),
        Pose2::new(-2.05, 3.3, -2.5),
        Pose2::new(0.4, -0.3, 0.2 + 10f32.to_radians()),
    ] {
        let patch = ego_to_global(&f, &pose, &crop, 1, &EgoGrid::default()).unwrap();
        let mut layer = vec![0f32; N * N];
        patch.paint(&mut layer, N);
        let back = global_to_ego(&f, &pose, &layer, 1, &[0], &EgoGrid::default(), 0.0).unwrap();
        for i in 3..G - 3 {
            for j in 3..G - 3 {
                let (a, b) = (back[i * G + j], field(i, j));
                assert!((a - b).abs() < 1e-4, "pose {pose:?} ({i}, {j}): {a} vs {b}");
            }
        }
    }
}

#[test]
fn window_bounds_the_rotated_crop() {
    let start = Pose2::new(0.0, 0.0, 0.0);
    let f = frame(start);
    let ego = EgoGrid::default();
    let w = crop_window(&f, &start, &ego);
    // Identity: rows/cols 160..224 plus one cell of slack each side.
    assert!(w.row0 <= 160 && w.row0 + w.rows >= 224 && w.rows <= 68);
    let rotated = crop_window(&f, &Pose2::new(0.0, 0.0, 0.7), &ego);
    // A crop turned by 40 degrees spans at most 64 (cos + sin) ~ 90 cells.
    assert!(rotated.rows <= 64 * 2 && rotated.rows >= 89, "{rotated:?}");
    // Far outside the map: an empty or tiny window, nothing covered.
    let far = Pose2::new(100.0, 0.0, 0.0);
    let patch = ego_to_global(&f, &far, &vec![1.0; G * G], 1, &ego).unwrap();
    assert!(patch.covered.iter().all(|&c| !c));
}

#[test]
fn agent_cell_follows_the_pose() {
    let start = Pose2::new(5.0, 5.0, FRAC_PI_2);
    let f = frame(start);
    assert_eq!(f.agent_cell(&start), Some((191, 191)));
    // 1.05 m ahead (north) and 0.32 m right (east) of the start:
    // row 191 + floor(-10.5) = 180, col 191 + floor(3.2) = 194.
    assert_eq!(f.agent_cell(&Pose2::new(5.32, 6.05, 0.3)), Some((180, 194)));
    // Outside the 38.4 m map.
    assert_eq!(f.agent_cell(&Pose2::new(5.0, 25.0, 0.0)), None);
    // The map's cell and world conversions agree.
    let p = f.cell_to_world(100, 250);
    assert_eq!(f.world_to_cell(p), (100, 250));
}

#[test]
fn bad_buffers_are_typed_errors() {
    let f = frame(Pose2::default());
    let err = ego_to_global(&f, &Pose2::default(), &[0.5; 10], 3, &EgoGrid::default()).unwrap_err();
    assert!(
        matches!(
            err,
            MapError::Shape {
                expected: 12288,
                ..
            }
        ),
        "{err}"
    );
    let mut crop = vec![0.5f32; G * G];
    crop[5 * G + 7] = f32::NAN;
    let err = ego_to_global(&f, &Pose2::default(), &crop, 1, &EgoGrid::default()).unwrap_err();
    assert!(matches!(err, MapError::InvalidValue { row: 5, col: 7, .. }));
    let err = global_to_ego(
        &f,
        &Pose2::default(),
        &vec![0.0; N * N],
        1,
        &[1],
        &EgoGrid::default(),
        0.0,
    )
    .unwrap_err();
    assert!(matches!(
        err,
        MapError::ChannelOutOfRange { channel: 1, .. }
    ));
}
