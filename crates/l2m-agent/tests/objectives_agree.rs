//! The active-training objectives (`l2m_active::objective_map`) and the
//! ensemble statistics the agent registers (`l2m_ensemble::EnsembleStats`)
//! are written separately (one per crate, so that neither depends on the
//! other); on the same member probabilities they must give the same
//! variance objective, entropy and BALD.

use l2m_active::{Objective, objective_map};
use l2m_core::Rng;
use l2m_ensemble::EnsembleStats;

/// `n` members of random softmax-like probabilities over `classes`, `cells`
/// (channel-major), some of them peaked so that BALD is not near zero.
fn members(n: usize, classes: usize, cells: usize, seed: u64) -> Vec<Vec<f32>> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let mut p = vec![0.0f32; classes * cells];
            for i in 0..cells {
                let peak = (rng.f32() * classes as f32) as usize % classes;
                let raw: Vec<f32> = (0..classes)
                    .map(|c| rng.f32() + if c == peak { 4.0 * rng.f32() } else { 0.0 })
                    .collect();
                let z: f32 = raw.iter().sum();
                for c in 0..classes {
                    p[c * cells + i] = raw[c] / z;
                }
            }
            p
        })
        .collect()
}

#[test]
fn active_objectives_equal_the_ensemble_statistics() {
    for (n, classes, cells, seed) in [(2, 3, 5, 1), (4, 27, 64, 2), (3, 9, 17, 3)] {
        let m = members(n, classes, cells, seed);
        let refs: Vec<&[f32]> = m.iter().map(|v| v.as_slice()).collect();
        let stats = EnsembleStats::from_members(m.clone(), classes, cells).unwrap();
        for (objective, expected) in [
            (Objective::Variance, &stats.variance_objective),
            (Objective::Entropy, &stats.entropy),
            (Objective::Bald, &stats.bald),
        ] {
            let u = objective_map(objective, &refs, classes, cells).unwrap();
            assert_eq!(u.len(), cells);
            for (i, (a, b)) in u.iter().zip(expected.iter()).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                    "{objective:?}, N={n}, C={classes}, cell {i}: {a} against {b}"
                );
            }
            if objective == Objective::Bald {
                assert!(u.iter().any(|&v| v > 1e-3), "BALD all near zero");
            }
        }
    }
}
