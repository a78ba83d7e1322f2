//! Bayes registration, uncertainty accumulation, the explored mask and the
//! re-cut into the ego frame.

use std::f32::consts::FRAC_PI_2;

use l2m_core::{EgoGrid, Pose2, Rng, WindowedCrop};
use l2m_map::*;

const G: usize = 64;
const N: usize = 384;

fn uniform_crop(c: usize) -> Vec<f32> {
    vec![1.0 / c as f32; c * G * G]
}

/// A crop with `dist` at cell (r, c) and uniform elsewhere.
fn one_cell(dist: &[f32], r: usize, c: usize) -> Vec<f32> {
    let mut crop = uniform_crop(dist.len());
    for (k, &v) in dist.iter().enumerate() {
        crop[(k * G + r) * G + c] = v;
    }
    crop
}

/// A random crop of class distributions.
fn random_crop(rng: &mut Rng, c: usize) -> Vec<f32> {
    let mut crop = vec![0f32; c * G * G];
    for i in 0..G * G {
        let v: Vec<f32> = (0..c).map(|_| 0.05 + rng.f32()).collect();
        let s: f32 = v.iter().sum();
        for k in 0..c {
            crop[k * G * G + i] = v[k] / s;
        }
    }
    crop
}

fn ego() -> EgoGrid {
    EgoGrid::default()
}

#[test]
fn fresh_map_has_the_reference_initial_values() {
    let m = GlobalMap::with_defaults(Pose2::new(1.0, 2.0, 0.3));
    assert_eq!(m.size(), 384);
    assert!(m.occupancy().iter().all(|&v| v == 1.0 / 3.0));
    assert!(m.semantic().iter().all(|&v| v == 1.0 / 27.0));
    assert!(m.uncertainty().iter().all(|&v| v == 0.0));
    assert!(m.explored().iter().all(|&e| !e));
    assert_eq!(m.occupancy().len(), 3 * N * N);
    assert_eq!(m.semantic_channel(26).len(), N * N);
    assert_eq!(m.agent_cell(&Pose2::new(1.0, 2.0, 0.3)), Some((191, 191)));
}

#[test]
fn one_observation_on_a_uniform_prior_by_hand() {
    let start = Pose2::new(0.0, 0.0, 0.0);
    let mut m = GlobalMap::with_defaults(start);
    let crop = one_cell(&[0.1, 0.7, 0.2], 10, 20);
    m.register_occupancy(&start, &crop, &ego()).unwrap();
    // Prior 1/3: the posterior is the observation, at global (170, 180).
    let p = m.cell(Layer::Occupancy, 170, 180);
    for (a, b) in p.iter().zip([0.1, 0.7, 0.2]) {
        assert!((a - b).abs() < 1e-6, "{p:?}");
    }
    // Twice: (0.01, 0.49, 0.04) / 0.54.
    m.register_occupancy(&start, &crop, &ego()).unwrap();
    let p = m.cell(Layer::Occupancy, 170, 180);
    for (a, b) in p.iter().zip([0.01 / 0.54, 0.49 / 0.54, 0.04 / 0.54]) {
        assert!((a - b).abs() < 1e-6, "{p:?}");
    }
    assert!(m.is_explored(170, 180));
    assert!(!m.is_explored(170, 181));
    assert_eq!(m.cell(Layer::Occupancy, 170, 181), vec![1.0 / 3.0; 3]);
}

#[test]
fn uniform_observation_leaves_the_prior_unchanged() {
    let mut rng = Rng::new(7);
    let start = Pose2::new(0.0, 0.0, 0.0);
    let mut m = GlobalMap::with_defaults(start);
    let pose = Pose2::new(0.37, -0.21, 0.5);
    m.register_semantic(&pose, &random_crop(&mut rng, 27), &ego())
        .unwrap();
    let before = m.semantic().to_vec();
    m.register_semantic(&pose, &uniform_crop(27), &ego())
        .unwrap();
    // Uniform up to scale too.
    m.register_semantic(&Pose2::new(0.1, 0.2, -1.0), &vec![0.5; 27 * G * G], &ego())
        .unwrap();
    assert_eq!(m.semantic(), &before[..]);
}

#[test]
fn bayes_updates_commute_and_stay_normalised() {
    let mut rng = Rng::new(11);
    let start = Pose2::new(0.0, 0.0, 0.0);
    let a = (Pose2::new(0.2, 0.1, 0.3), random_crop(&mut rng, 3));
    let b = (Pose2::new(-0.33, 0.45, 1.9), random_crop(&mut rng, 3));
    for mode in [BayesMode::Exact, BayesMode::Floor { floor: 1e-6 }] {
        let config = MapConfig {
            bayes: mode,
            ..Default::default()
        };
        let mut ab = GlobalMap::new(config, start).unwrap();
        let mut ba = GlobalMap::new(config, start).unwrap();
        for (p, c) in [&a, &b] {
            ab.register_occupancy(p, c, &ego()).unwrap();
        }
        for (p, c) in [&b, &a] {
            ba.register_occupancy(p, c, &ego()).unwrap();
        }
        let n = N * N;
        for i in 0..n {
            let s: f32 = (0..3).map(|k| ab.occupancy()[k * n + i]).sum();
            assert!((s - 1.0).abs() < 1e-5, "cell {i} sums to {s}");
            for k in 0..3 {
                let (x, y) = (ab.occupancy()[k * n + i], ba.occupancy()[k * n + i]);
                assert!(
                    (x - y).abs() < 1e-5,
                    "{mode:?} cell {i} class {k}: {x} vs {y}"
                );
            }
        }
    }
}

#[test]
fn updates_touch_only_the_crop_window() {
    let mut rng = Rng::new(3);
    let start = Pose2::new(0.0, 0.0, 0.0);
    let mut m = GlobalMap::with_defaults(start);
    for _ in 0..3 {
        let pose = Pose2::new(
            rng.f32() * 4.0 - 2.0,
            rng.f32() * 4.0 - 2.0,
            rng.f32() * 6.0,
        );
        let occ = m.occupancy().to_vec();
        let sem = m.semantic().to_vec();
        let w = m
            .register_occupancy(&pose, &random_crop(&mut rng, 3), &ego())
            .unwrap();
        let w2 = m
            .register_semantic(&pose, &random_crop(&mut rng, 27), &ego())
            .unwrap();
        assert_eq!(w, w2);
        assert_eq!(w, m.window(&pose, &ego()));
        assert!(w.area() <= 96 * 96, "{w:?}");
        let mut changed = 0;
        for r in 0..N {
            for c in 0..N {
                let i = r * N + c;
                let differs = (0..3).any(|k| occ[k * N * N + i] != m.occupancy()[k * N * N + i])
                    || (0..27).any(|k| sem[k * N * N + i] != m.semantic()[k * N * N + i]);
                if differs {
                    changed += 1;
                    assert!(w.contains(r, c), "({r}, {c}) changed outside {w:?}");
                }
            }
        }
        // About a crop's worth of cells changed.
        assert!((G * G - 200..=G * G + 200).contains(&changed), "{changed}");
    }
}

#[test]
fn saturation_is_safe_in_both_modes_and_the_floor_recovers() {
    let start = Pose2::new(0.0, 0.0, 0.0);
    let occupied = one_cell(&[0.0, 1.0, 0.0], 20, 20);
    let free = one_cell(&[0.0, 0.0, 1.0], 20, 20);
    let (r, c) = (180, 180);
    for (mode, recovers) in [
        (BayesMode::Exact, false),
        (BayesMode::Floor { floor: 1e-6 }, true),
    ] {
        let mut m = GlobalMap::new(
            MapConfig {
                bayes: mode,
                ..Default::default()
            },
            start,
        )
        .unwrap();
        for _ in 0..300 {
            m.register_occupancy(&start, &occupied, &ego()).unwrap();
        }
        let p = m.cell(Layer::Occupancy, r, c);
        assert!(p.iter().all(|v| v.is_finite()), "{mode:?}: {p:?}");
        assert!((p[1] - 1.0).abs() < 1e-5);
        if let BayesMode::Floor { floor } = mode {
            assert!(p.iter().all(|&v| v >= floor / (1.0 + 3.0 * floor)), "{p:?}");
        }
        for _ in 0..3 {
            m.register_occupancy(&start, &free, &ego()).unwrap();
        }
        let p = m.cell(Layer::Occupancy, r, c);
        assert!(p.iter().all(|v| v.is_finite()), "{mode:?}: {p:?}");
        assert!(((p.iter().sum::<f32>()) - 1.0).abs() < 1e-5);
        // Exact: the free class underflowed to 0 and can never come back
        // (the published behaviour). Floor: three free observations win.
        assert_eq!(p[2] > 0.5, recovers, "{mode:?}: {p:?}");
    }
    assert!(
        GlobalMap::new(
            MapConfig {
                bayes: BayesMode::Floor { floor: 0.5 },
                ..Default::default()
            },
            start
        )
        .is_err()
    );
}

#[test]
fn running_mean_and_published_halving_by_hand() {
    let start = Pose2::new(0.0, 0.0, 0.0);
    let var = |v: f32| one_cell(&[v; 27], 5, 6);
    let (r, c) = (165, 166);
    let mut mean = GlobalMap::with_defaults(start);
    let mut half = GlobalMap::new(
        MapConfig {
            uncertainty: UncertaintyMode::published(),
            ..Default::default()
        },
        start,
    )
    .unwrap();
    let seq = [0.4f32, 0.2, 0.9];
    let mean_expect = [0.4f32, 0.3, 0.5];
    // (0 + 0.4)/2, (0.2 + 0.2)/2, (0.2 + 0.9)/2: the first value halved (Q1).
    let half_expect = [0.2f32, 0.2, 0.55];
    for i in 0..3 {
        mean.register_uncertainty(&start, &var(seq[i]), &ego())
            .unwrap();
        half.register_uncertainty(&start, &var(seq[i]), &ego())
            .unwrap();
        for k in [0, 13, 26] {
            let a = mean.uncertainty_channel(k)[r * N + c];
            let b = half.uncertainty_channel(k)[r * N + c];
            assert!((a - mean_expect[i]).abs() < 1e-6, "mean step {i}: {a}");
            assert!((b - half_expect[i]).abs() < 1e-6, "halving step {i}: {b}");
        }
    }
    assert_eq!(mean.uncertainty_counts()[r * N + c], 3);
    // A zero variance lowers the mean; the halving ignores v <= 1e-7.
    mean.register_uncertainty(&start, &var(0.0), &ego())
        .unwrap();
    half.register_uncertainty(&start, &var(1e-8), &ego())
        .unwrap();
    assert!((mean.uncertainty_channel(0)[r * N + c] - 1.5 / 4.0).abs() < 1e-6);
    assert!((half.uncertainty_channel(0)[r * N + c] - 0.55).abs() < 1e-6);
    // Elsewhere in the crop the value was 1/27 each time: the mean is 1/27,
    // the halving approaches it from below, 1/27 * (1 - 2^-4).
    let other = mean.uncertainty_channel(0)[170 * N + 170];
    assert!((other - 1.0 / 27.0).abs() < 1e-6, "{other}");
    let other = half.uncertainty_channel(0)[170 * N + 170];
    assert!((other - 1.0 / 27.0 * 15.0 / 16.0).abs() < 1e-6, "{other}");
    // Outside the crop: untouched.
    assert_eq!(mean.uncertainty_channel(0)[10 * N + 10], 0.0);
}

#[test]
fn explored_mask_uses_the_largest_probability() {
    let start = Pose2::new(0.0, 0.0, 0.0);
    let mut m = GlobalMap::with_defaults(start);
    let mut crop = uniform_crop(3);
    let set = |crop: &mut Vec<f32>, r: usize, c: usize, p: [f32; 3]| {
        for (k, v) in p.into_iter().enumerate() {
            crop[(k * G + r) * G + c] = v;
        }
    };
    set(&mut crop, 1, 1, [0.1, 0.2, 0.7]);
    set(&mut crop, 2, 2, [0.3, 0.4, 0.3]);
    m.register_occupancy(&start, &crop, &ego()).unwrap();
    assert!(m.is_explored(161, 161));
    assert!(!m.is_explored(162, 162));
    assert_eq!(m.explored().iter().filter(|&&e| e).count(), 1);
}

#[test]
fn recut_returns_the_accumulated_map_in_the_current_frame() {
    let mut rng = Rng::new(5);
    let start = Pose2::new(2.0, 1.0, 0.0);
    let mut m = GlobalMap::with_defaults(start);
    let crop = random_crop(&mut rng, 3);
    m.register_occupancy(&start, &crop, &ego()).unwrap();
    // At the start pose: p_t is the registered crop (prior was uniform).
    let p = m.occupancy_input(&start);
    assert_eq!(p.len(), 3 * G * G);
    for (a, b) in p.iter().zip(&crop) {
        assert!((a - b).abs() < 1e-6);
    }
    // Turned left: crop cell (i, j) shows global (221 - j, 160 + i).
    let turned = Pose2::new(2.0, 1.0, FRAC_PI_2);
    let p = m.occupancy_input(&turned);
    for i in 0..G {
        for j in 0..G {
            for k in 0..3 {
                let want = m.occupancy_channel(k)[(221 - j) * N + 160 + i];
                assert_eq!(p[(k * G + i) * G + j], want);
            }
        }
    }
    // Channel subsets, and outside the map the initial value.
    let sub = m
        .ego_crop_channels(Layer::Occupancy, &[2], &start, &ego())
        .unwrap();
    assert_eq!(&sub[..], &p_channel(&m.occupancy_input(&start), 2)[..]);
    let far = m.occupancy_input(&Pose2::new(100.0, 100.0, 0.0));
    assert!(far.iter().all(|&v| v == 1.0 / 3.0));
    let unc = m.ego_crop(Layer::Uncertainty, &Pose2::new(100.0, 100.0, 0.0), &ego());
    assert!(unc.iter().all(|&v| v == 0.0));
    assert!(matches!(
        m.ego_crop_channels(Layer::Occupancy, &[3], &start, &ego()),
        Err(MapError::ChannelOutOfRange { channel: 3, .. })
    ));
}

fn p_channel(crop: &[f32], k: usize) -> Vec<f32> {
    crop[k * G * G..(k + 1) * G * G].to_vec()
}

#[test]
fn bad_crops_are_rejected_without_changing_the_map() {
    let start = Pose2::default();
    let mut m = GlobalMap::with_defaults(start);
    let mut crop = uniform_crop(3);
    crop[7] = -0.1;
    let err = m.register_occupancy(&start, &crop, &ego()).unwrap_err();
    assert!(err.to_string().contains("occupancy crop"), "{err}");
    assert!(matches!(
        m.register_semantic(&start, &uniform_crop(3), &ego()),
        Err(MapError::Shape { channels: 27, .. })
    ));
    assert!(m.occupancy().iter().all(|&v| v == 1.0 / 3.0));
}

#[test]
fn a_full_384_frame_registers_like_its_64_centre() {
    // The reference registers a 384 single-frame grid that is uniform
    // outside the 3 m projection range; its 64 centre (rows and cols
    // 160..224) carries all the evidence.
    let mut rng = Rng::new(9);
    let start = Pose2::new(0.5, 0.5, 0.0);
    let mut small = random_crop(&mut rng, 3);
    // Like a real projection (3 m range), the crop's border ring is empty.
    for k in 0..3 {
        for r in 0..G {
            for c in 0..G {
                if r == 0 || c == 0 || r == G - 1 || c == G - 1 {
                    small[(k * G + r) * G + c] = 1.0 / 3.0;
                }
            }
        }
    }
    let mut big = vec![1.0f32 / 3.0; 3 * N * N];
    for k in 0..3 {
        for r in 0..G {
            for c in 0..G {
                big[(k * N + 160 + r) * N + 160 + c] = small[(k * G + r) * G + c];
            }
        }
    }
    let pose = Pose2::new(1.1, -0.4, 2.2);
    let mut a = GlobalMap::with_defaults(start);
    let mut b = GlobalMap::with_defaults(start);
    let wa = a.register_occupancy(&pose, &small, &ego()).unwrap();
    let wb = b
        .register_occupancy(&pose, &big, &EgoGrid::new(N, 0.1))
        .unwrap();
    assert!(wb.area() <= wa.area() + 4 * 100, "{wa:?} vs {wb:?}");
    for (x, y) in a.occupancy().iter().zip(b.occupancy()) {
        assert!((x - y).abs() < 1e-6);
    }
    assert_eq!(a.explored(), b.explored());
    // A uniform crop changes nothing and touches no window.
    let w = a
        .register_occupancy(&pose, &uniform_crop(3), &ego())
        .unwrap();
    assert!(w.is_empty());
    // Reset: a fresh map at a new start.
    let new_start = Pose2::new(-4.0, 3.0, 1.0);
    a.register_uncertainty(&pose, &vec![0.2; 27 * G * G], &ego())
        .unwrap();
    a.reset(new_start);
    let fresh = GlobalMap::with_defaults(new_start);
    assert_eq!(a.occupancy(), fresh.occupancy());
    assert_eq!(a.uncertainty(), fresh.uncertainty());
    assert_eq!(a.uncertainty_counts(), fresh.uncertainty_counts());
    assert_eq!(a.explored(), fresh.explored());
    assert_eq!(a.agent_cell(&new_start), Some((191, 191)));
}

/// A windowed crop of `grid` with a random window (sometimes touching the
/// crop's edges), random class distributions inside it, some of its cells
/// uniform, and `1/c` outside.
fn random_windowed(rng: &mut Rng, c: usize, grid: EgoGrid) -> WindowedCrop {
    let g = grid.size;
    let pick = |rng: &mut Rng, n: usize| rng.below(n);
    let (ra, rb) = (pick(rng, g), pick(rng, g));
    let (ca, cb) = (pick(rng, g), pick(rng, g));
    let (row0, col0) = (ra.min(rb), ca.min(cb));
    let (rows, cols) = (ra.max(rb) - row0 + 1, ca.max(cb) - col0 + 1);
    let area = rows * cols;
    let fill = 1.0 / c as f32;
    let mut data = vec![fill; c * area];
    for i in 0..area {
        if rng.f32() < 0.3 {
            continue;
        }
        let v: Vec<f32> = (0..c).map(|_| 0.05 + rng.f32()).collect();
        let s: f32 = v.iter().sum();
        for k in 0..c {
            data[k * area + i] = v[k] / s;
        }
    }
    WindowedCrop {
        channels: c,
        grid,
        fill,
        row0,
        col0,
        rows,
        cols,
        data,
    }
}

/// Registering a windowed crop is registering its dense crop, bit for bit:
/// the occupancy, the explored mask and the returned window, over a
/// sequence of poses (turns of any angle, so taps straddle the window's
/// edges), on the 64 and the 384 grids.
#[test]
fn windowed_registration_is_the_dense_registration_bit_for_bit() {
    let mut rng = Rng::new(17);
    for grid in [EgoGrid::default(), EgoGrid::new(384, 0.1)] {
        let start = Pose2::new(0.3, -0.2, 0.1);
        let mut dense = GlobalMap::with_defaults(start);
        let mut windowed = GlobalMap::with_defaults(start);
        for step in 0..12 {
            let pose = Pose2::new(
                0.3 + 0.7 * rng.f32(),
                -0.2 + 0.7 * rng.f32(),
                6.0 * rng.f32() - 3.0,
            );
            let crop = if step == 5 {
                WindowedCrop::uniform(3, grid, 1.0 / 3.0)
            } else {
                random_windowed(&mut rng, 3, grid)
            };
            let wd = dense
                .register_occupancy(&pose, &crop.to_dense(), &grid)
                .unwrap();
            let ww = windowed.register_occupancy_windowed(&pose, &crop).unwrap();
            assert_eq!(wd, ww, "window, step {step}, grid {}", grid.size);
            assert!(
                dense
                    .occupancy()
                    .iter()
                    .zip(windowed.occupancy())
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "occupancy, step {step}, grid {}",
                grid.size
            );
            assert_eq!(
                dense.explored(),
                windowed.explored(),
                "explored, step {step}"
            );
        }
        assert!(dense.explored().iter().any(|&e| e));
    }
}

/// Bad windowed crops are refused with the field that is wrong and the map
/// left as it was.
#[test]
fn bad_windowed_crops_are_named_errors() {
    let start = Pose2::new(0.0, 0.0, 0.0);
    let mut m = GlobalMap::with_defaults(start);
    let before = m.occupancy().to_vec();
    let mut rng = Rng::new(3);
    let good = random_windowed(&mut rng, 3, ego());
    let mut outside = good.clone();
    outside.row0 = G - outside.rows + 1;
    let e = m.register_occupancy_windowed(&start, &outside).unwrap_err();
    assert!(matches!(e, MapError::Window { .. }), "{e}");
    assert!(e.to_string().contains("occupancy crop"), "{e}");
    let mut short = good.clone();
    short.data.pop();
    assert!(matches!(
        m.register_occupancy_windowed(&start, &short),
        Err(MapError::Window { .. })
    ));
    let mut wrong = good.clone();
    wrong.channels = 27;
    assert!(matches!(
        m.register_occupancy_windowed(&start, &wrong),
        Err(MapError::Window { .. })
    ));
    let mut nan = good.clone();
    let last = nan.data.len() - 1;
    nan.data[last] = f32::NAN;
    match m.register_occupancy_windowed(&start, &nan).unwrap_err() {
        MapError::InvalidValue {
            channel, row, col, ..
        } => {
            assert_eq!(channel, 2);
            assert_eq!(
                (row, col),
                (good.row0 + good.rows - 1, good.col0 + good.cols - 1)
            );
        }
        e => panic!("{e}"),
    }
    let mut fill = good;
    fill.fill = -1.0;
    assert!(matches!(
        m.register_occupancy_windowed(&start, &fill),
        Err(MapError::InvalidValue { .. })
    ));
    assert_eq!(m.occupancy(), &before[..]);
}
