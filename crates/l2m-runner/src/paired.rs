//! Paired comparisons of two runs over the same episodes
//! (`design/EVALUATION.md` in the development tree): every run of a table
//! uses the same episodes with the same seeds, so two runs are compared
//! episode by episode.
//!
//! * **Success:** the discordant counts (A only, B only) and an exact
//!   two-sided sign test on them ([`sign_test`], McNemar's exact test).
//! * **SPL, Soft SPL, DTS** (and Success as a rate): the mean paired
//!   difference B − A with a 95 % interval from a cluster bootstrap
//!   ([`cluster_bootstrap`]): houses are resampled with replacement, each
//!   with all its episodes, 10 000 times from a fixed seed, and the
//!   interval is the 2.5 and 97.5 percentiles of the resampled means.
//! * A difference is decided ([`Verdict`]) only when the interval excludes
//!   0 and, for Success, the sign test gives p < 0.05; otherwise the runs
//!   are "not distinguishable", whatever the point estimates say.
//!
//! Episodes are paired by id; those only one run has are named in
//! [`Comparison::unpaired`] and left out.

use std::collections::BTreeMap;

use l2m_core::Rng;
use serde::{Deserialize, Serialize};

use crate::EpisodeRecord;

/// How the intervals are made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BootstrapOptions {
    /// Resamples (10 000 by default).
    pub resamples: usize,
    /// The generator's seed.
    pub seed: u64,
    /// The interval's coverage (0.95).
    pub level: f64,
}

impl Default for BootstrapOptions {
    fn default() -> Self {
        Self {
            resamples: 10_000,
            seed: 2022,
            level: 0.95,
        }
    }
}

/// A mean over the paired episodes for each run and their difference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanDiff {
    /// Mean of run A.
    pub a: f64,
    /// Mean of run B.
    pub b: f64,
    /// `b - a`.
    pub diff: f64,
    /// The cluster-bootstrap interval of `diff`.
    pub ci: [f64; 2],
}

/// Success of both runs: the rates, their difference with its interval,
/// the discordant counts and the exact sign test.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuccessDiff {
    /// Success rate of run A.
    pub a: f64,
    /// Success rate of run B.
    pub b: f64,
    /// `b - a`.
    pub diff: f64,
    /// The cluster-bootstrap interval of `diff`.
    pub ci: [f64; 2],
    /// Episodes only A succeeds in.
    pub a_only: usize,
    /// Episodes only B succeeds in.
    pub b_only: usize,
    /// Two-sided exact sign test on the discordant episodes.
    pub p: f64,
}

/// What a comparison says of B against A.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// B is better: the interval lies above 0 (and, for Success, p < 0.05).
    Better,
    /// B is worse: the interval lies below 0 (and, for Success, p < 0.05).
    Worse,
    /// The interval holds 0 (or, for Success, p >= 0.05).
    NotDistinguishable,
}

impl Verdict {
    /// The words the tables print.
    pub fn words(self) -> &'static str {
        match self {
            Verdict::Better => "better",
            Verdict::Worse => "worse",
            Verdict::NotDistinguishable => "not distinguishable",
        }
    }

    /// The verdict on a difference whose interval is `ci`, for a measure
    /// where larger is better (`higher_is_better`) or smaller (DTS).
    pub fn of_interval(ci: [f64; 2], higher_is_better: bool) -> Self {
        let above = ci[0] > 0.0;
        let below = ci[1] < 0.0;
        match (above, below, higher_is_better) {
            (true, _, true) | (_, true, false) => Verdict::Better,
            (_, true, true) | (true, _, false) => Verdict::Worse,
            _ => Verdict::NotDistinguishable,
        }
    }

    /// The verdict on Success: the interval must exclude 0 and `p < 0.05`.
    pub fn of_success(s: &SuccessDiff) -> Self {
        if s.p < 0.05 {
            Self::of_interval(s.ci, true)
        } else {
            Verdict::NotDistinguishable
        }
    }
}

/// Two runs compared over their common episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Paired episodes.
    pub n: usize,
    /// Houses the paired episodes come from.
    pub houses: usize,
    /// Success.
    pub success: SuccessDiff,
    /// SPL.
    pub spl: MeanDiff,
    /// Soft SPL.
    pub soft_spl: MeanDiff,
    /// Distance to success (metres; smaller is better).
    pub dts: MeanDiff,
    /// Episode ids only one run has (`A: id` or `B: id`), left out.
    pub unpaired: Vec<String>,
}

impl Comparison {
    /// The verdict of each measure, in the order Success, SPL, Soft SPL,
    /// DTS.
    pub fn verdicts(&self) -> [Verdict; 4] {
        [
            Verdict::of_success(&self.success),
            Verdict::of_interval(self.spl.ci, true),
            Verdict::of_interval(self.soft_spl.ci, true),
            Verdict::of_interval(self.dts.ci, false),
        ]
    }
}

/// Why two runs cannot be compared.
#[derive(Debug, thiserror::Error)]
pub enum PairError {
    /// No episode is in both runs.
    #[error("the two runs share no episode id (A has {a}, B has {b} episodes)")]
    NoCommonEpisodes {
        /// Episodes of A.
        a: usize,
        /// Episodes of B.
        b: usize,
    },
    /// An episode id appears twice in one run.
    #[error("run {run} holds episode `{id}` twice")]
    Duplicate {
        /// `A` or `B`.
        run: &'static str,
        /// The id.
        id: String,
    },
    /// A paired episode is in different houses in the two runs.
    #[error("episode `{id}` is in house `{a}` in run A and `{b}` in run B")]
    SceneMismatch {
        /// The id.
        id: String,
        /// A's house.
        a: String,
        /// B's house.
        b: String,
    },
    /// A measure is not a finite number.
    #[error("episode `{id}` of run {run}: {what} is {value}, expected a finite number")]
    NotFinite {
        /// `A` or `B`.
        run: &'static str,
        /// The id.
        id: String,
        /// The measure.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// The options are out of range.
    #[error("bootstrap options: {0}")]
    Options(String),
}

/// The exact two-sided sign test of `a_only` against `b_only` discordant
/// pairs: `min(1, 2 P(X <= min(a_only, b_only)))` for `X ~ Bin(a_only +
/// b_only, 1/2)`; 1 when there are no discordant pairs.
pub fn sign_test(a_only: usize, b_only: usize) -> f64 {
    let n = a_only + b_only;
    if n == 0 {
        return 1.0;
    }
    let k = a_only.min(b_only);
    // Sum of C(n, i) / 2^n for i <= k, in logs to stay finite for large n.
    let ln_half_n = -(n as f64) * std::f64::consts::LN_2;
    let mut ln_c = 0.0f64; // ln C(n, 0)
    let mut tail = 0.0f64;
    for i in 0..=k {
        if i > 0 {
            ln_c += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        tail += (ln_c + ln_half_n).exp();
    }
    (2.0 * tail).min(1.0)
}

/// The cluster-bootstrap interval of a mean over episodes grouped in
/// clusters: `clusters[h]` holds the values of house `h`'s episodes. Each
/// resample draws as many houses as there are, with replacement, and takes
/// the mean over all episodes of the drawn houses; the interval is the
/// `(1 - level) / 2` and `(1 + level) / 2` quantiles of the resampled means
/// (linear interpolation between order statistics). Returns `[m, m]` for
/// a single house with identical values, and NaNs for no episodes.
pub fn cluster_bootstrap(clusters: &[Vec<f64>], opts: &BootstrapOptions) -> [f64; 2] {
    let sums: Vec<(f64, usize)> = clusters
        .iter()
        .filter(|c| !c.is_empty())
        .map(|c| (c.iter().sum::<f64>(), c.len()))
        .collect();
    if sums.is_empty() || opts.resamples == 0 {
        return [f64::NAN, f64::NAN];
    }
    let h = sums.len();
    let mut rng = Rng::new(opts.seed);
    let mut means = Vec::with_capacity(opts.resamples);
    for _ in 0..opts.resamples {
        let (mut s, mut n) = (0.0, 0usize);
        for _ in 0..h {
            let (cs, cn) = sums[rng.below(h)];
            s += cs;
            n += cn;
        }
        means.push(s / n as f64);
    }
    quantile_interval(means, opts.level)
}

/// The paired IoU differences of two map-prediction rows scored on the same
/// frames: `houses[h] = (a, b)` are the two rows' confusion matrices summed
/// over house `h`'s frames, `classes` the classes scored (the 9 metric
/// classes, or the 3 occupancy classes). Returns the difference B − A of
/// the mean IoU over `classes` and of each class's IoU, with their
/// cluster-bootstrap intervals: each resample draws as many houses as there
/// are, with replacement, sums the drawn houses' counts for each row and
/// scores the sums, so a resample weighs houses by their frames as the
/// whole-run score does. `a` and `b` are the whole run's scores, equal to
/// those of [`crate::ConfusionMatrix::scores_over`].
pub fn map_iou_differences(
    houses: &[(&crate::ConfusionMatrix, &crate::ConfusionMatrix)],
    classes: &[usize],
    opts: &BootstrapOptions,
) -> Result<(MeanDiff, Vec<MeanDiff>), PairError> {
    let nan = || MeanDiff {
        a: f64::NAN,
        b: f64::NAN,
        diff: f64::NAN,
        ci: [f64::NAN, f64::NAN],
    };
    if houses.is_empty() || classes.is_empty() {
        return Ok((nan(), classes.iter().map(|_| nan()).collect()));
    }
    // Per house, per row, per class: (true positives, truth, predicted).
    let mut stats: Vec<[Vec<[f64; 3]>; 2]> = Vec::with_capacity(houses.len());
    for (a, b) in houses {
        let row = |m: &crate::ConfusionMatrix| -> Result<Vec<[f64; 3]>, PairError> {
            classes
                .iter()
                .map(|&k| {
                    if k >= m.classes {
                        return Err(PairError::Options(format!(
                            "class {k} is not in a {}-class confusion matrix",
                            m.classes
                        )));
                    }
                    Ok([m.get(k, k) as f64, m.row_sum(k) as f64, m.col_sum(k) as f64])
                })
                .collect()
        };
        stats.push([row(a)?, row(b)?]);
    }
    let nc = classes.len();
    // Scores (mean IoU, then each class) of both rows for a draw of houses.
    let scores = |pick: &mut dyn FnMut() -> usize| {
        let mut sum = [vec![[0.0f64; 3]; nc], vec![[0.0f64; 3]; nc]];
        for _ in 0..stats.len() {
            let h = pick();
            for (r, acc) in sum.iter_mut().enumerate() {
                for (c, v) in acc.iter_mut().enumerate() {
                    for (x, y) in v.iter_mut().zip(stats[h][r][c]) {
                        *x += y;
                    }
                }
            }
        }
        sum.map(|row| {
            let per: Vec<f64> = row
                .iter()
                .map(|&[tp, t, p]| crate::mapeval::iou(tp, t, p))
                .collect();
            let mean = per.iter().sum::<f64>() / nc as f64;
            (mean, per)
        })
    };
    let mut k = 0;
    let [(ma, pa), (mb, pb)] = scores(&mut || {
        k += 1;
        k - 1
    });
    let mut rng = Rng::new(opts.seed);
    let h = stats.len();
    let mut mean_diffs = Vec::with_capacity(opts.resamples);
    let mut class_diffs = vec![Vec::with_capacity(opts.resamples); nc];
    for _ in 0..opts.resamples {
        let [(ra, rpa), (rb, rpb)] = scores(&mut || rng.below(h));
        mean_diffs.push(rb - ra);
        for c in 0..nc {
            class_diffs[c].push(rpb[c] - rpa[c]);
        }
    }
    let diff = |a: f64, b: f64, d: Vec<f64>| MeanDiff {
        a,
        b,
        diff: b - a,
        ci: quantile_interval(d, opts.level),
    };
    let per_class = class_diffs
        .into_iter()
        .enumerate()
        .map(|(c, d)| diff(pa[c], pb[c], d))
        .collect();
    Ok((diff(ma, mb, mean_diffs), per_class))
}

/// The `(1 - level) / 2` and `(1 + level) / 2` quantiles of `values`
/// (linear interpolation between order statistics); NaNs when empty.
fn quantile_interval(mut values: Vec<f64>, level: f64) -> [f64; 2] {
    if values.is_empty() {
        return [f64::NAN, f64::NAN];
    }
    values.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let x = p * (values.len() - 1) as f64;
        let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
        values[lo] + (x - lo as f64) * (values[hi] - values[lo])
    };
    let tail = (1.0 - level) / 2.0;
    [q(tail), q(1.0 - tail)]
}

/// Compares run B against run A over the episodes both hold (by id).
pub fn compare(
    a: &[EpisodeRecord],
    b: &[EpisodeRecord],
    opts: &BootstrapOptions,
) -> Result<Comparison, PairError> {
    if opts.resamples == 0 || !(opts.level > 0.0 && opts.level < 1.0) {
        return Err(PairError::Options(format!(
            "{} resamples at level {}; expected at least one resample and a level in (0, 1)",
            opts.resamples, opts.level
        )));
    }
    fn index<'r>(
        run: &'static str,
        recs: &'r [EpisodeRecord],
    ) -> Result<BTreeMap<&'r str, usize>, PairError> {
        let mut m: BTreeMap<&str, usize> = BTreeMap::new();
        for (i, r) in recs.iter().enumerate() {
            if m.insert(r.id.as_str(), i).is_some() {
                return Err(PairError::Duplicate {
                    run,
                    id: r.id.clone(),
                });
            }
            for (what, value) in [("spl", r.spl), ("soft_spl", r.soft_spl), ("dts", r.dts)] {
                if !value.is_finite() {
                    return Err(PairError::NotFinite {
                        run,
                        id: r.id.clone(),
                        what,
                        value,
                    });
                }
            }
        }
        Ok(m)
    }
    let (ia, ib) = (index("A", a)?, index("B", b)?);
    let mut unpaired: Vec<String> = a
        .iter()
        .filter(|r| !ib.contains_key(r.id.as_str()))
        .map(|r| format!("A: {}", r.id))
        .collect();
    unpaired.extend(
        b.iter()
            .filter(|r| !ia.contains_key(r.id.as_str()))
            .map(|r| format!("B: {}", r.id)),
    );
    // Pairs in A's order, grouped by house (in first-seen order).
    let mut houses: Vec<(String, Vec<(&EpisodeRecord, &EpisodeRecord)>)> = Vec::new();
    let mut house_of: BTreeMap<String, usize> = BTreeMap::new();
    for ra in a {
        let Some(&j) = ib.get(ra.id.as_str()) else {
            continue;
        };
        let rb = &b[j];
        if !ra.scene.is_empty() && !rb.scene.is_empty() && ra.scene != rb.scene {
            return Err(PairError::SceneMismatch {
                id: ra.id.clone(),
                a: ra.scene.clone(),
                b: rb.scene.clone(),
            });
        }
        // The house from either record (older records have none); an
        // episode without one counts as its own cluster.
        let scene = if ra.scene.is_empty() {
            &rb.scene
        } else {
            &ra.scene
        };
        let key = if scene.is_empty() {
            format!("\u{0}{}", ra.id)
        } else {
            scene.clone()
        };
        let h = *house_of.entry(key.clone()).or_insert_with(|| {
            houses.push((key, Vec::new()));
            houses.len() - 1
        });
        houses[h].1.push((ra, rb));
    }
    let n: usize = houses.iter().map(|(_, p)| p.len()).sum();
    if n == 0 {
        return Err(PairError::NoCommonEpisodes {
            a: a.len(),
            b: b.len(),
        });
    }
    let measure = |f: &dyn Fn(&EpisodeRecord) -> f64| {
        let clusters: Vec<Vec<f64>> = houses
            .iter()
            .map(|(_, p)| p.iter().map(|(x, y)| f(y) - f(x)).collect())
            .collect();
        let mean = |g: &dyn Fn(&(&EpisodeRecord, &EpisodeRecord)) -> f64| {
            houses
                .iter()
                .flat_map(|(_, p)| p.iter())
                .map(g)
                .sum::<f64>()
                / n as f64
        };
        let (ma, mb) = (mean(&|(x, _)| f(x)), mean(&|(_, y)| f(y)));
        MeanDiff {
            a: ma,
            b: mb,
            diff: mb - ma,
            ci: cluster_bootstrap(&clusters, opts),
        }
    };
    let success = measure(&|r| f64::from(u8::from(r.success)));
    let pairs = || houses.iter().flat_map(|(_, p)| p.iter());
    let a_only = pairs().filter(|(x, y)| x.success && !y.success).count();
    let b_only = pairs().filter(|(x, y)| !x.success && y.success).count();
    Ok(Comparison {
        n,
        houses: houses.len(),
        success: SuccessDiff {
            a: success.a,
            b: success.b,
            diff: success.diff,
            ci: success.ci,
            a_only,
            b_only,
            p: sign_test(a_only, b_only),
        },
        spl: measure(&|r| r.spl),
        soft_spl: measure(&|r| r.soft_spl),
        dts: measure(&|r| r.dts),
        unpaired,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use l2m_core::GoalCategory;

    fn rec(id: &str, scene: &str, success: bool, spl: f64) -> EpisodeRecord {
        let mut r = EpisodeRecord::from_episode(
            id,
            GoalCategory::Chair,
            "easy",
            &crate::SuccessRule::default(),
            1.0,
            true,
            if success { 0.5 } else { 3.0 },
            5.0,
            6.0,
            30,
            0,
        );
        r.scene = scene.into();
        r.spl = spl;
        r
    }

    /// Exact two-sided binomial tails, against values computed by hand
    /// (and by scipy's `binomtest`): the 7 against 5 gives 0.774.
    #[test]
    fn sign_test_matches_the_binomial_tail() {
        assert_eq!(sign_test(0, 0), 1.0);
        assert!((sign_test(7, 5) - 0.774_414_062_5).abs() < 1e-12);
        assert!((sign_test(5, 7) - 0.774_414_062_5).abs() < 1e-12);
        // 10 against 0: 2 / 1024.
        assert!((sign_test(10, 0) - 2.0 / 1024.0).abs() < 1e-15);
        // 1 against 0: min(1, 2 * 0.5).
        assert_eq!(sign_test(1, 0), 1.0);
        // 20 against 5: 2 * sum_{i<=5} C(25, i) / 2^25.
        let c = [1.0, 25.0, 300.0, 2300.0, 12650.0, 53130.0];
        let want = 2.0 * c.iter().sum::<f64>() / 2f64.powi(25);
        assert!((sign_test(20, 5) - want).abs() < 1e-12);
        // Large counts stay finite and symmetric.
        let p = sign_test(600, 500);
        assert!(p > 0.0 && p < 0.01, "{p}");
    }

    #[test]
    fn bootstrap_interval_covers_the_mean_and_shrinks_with_houses() {
        let opts = BootstrapOptions::default();
        // One house with equal values: a point.
        assert_eq!(cluster_bootstrap(&[vec![0.25; 4]], &opts), [0.25, 0.25]);
        let few: Vec<Vec<f64>> = (0..5).map(|h| vec![h as f64 / 10.0; 3]).collect();
        let many: Vec<Vec<f64>> = (0..50).map(|h| vec![(h % 5) as f64 / 10.0; 3]).collect();
        let (a, b) = (
            cluster_bootstrap(&few, &opts),
            cluster_bootstrap(&many, &opts),
        );
        assert!(a[0] < 0.2 && 0.2 < a[1], "{a:?}");
        assert!(b[0] < 0.2 && 0.2 < b[1], "{b:?}");
        assert!(b[1] - b[0] < 0.5 * (a[1] - a[0]), "{a:?} {b:?}");
        // Seeded: the same seed gives the same interval, another seed
        // another one.
        let varied: Vec<Vec<f64>> = (0..30)
            .map(|h| vec![((h * 37) % 17) as f64 / 17.0])
            .collect();
        let v = cluster_bootstrap(&varied, &opts);
        assert_eq!(cluster_bootstrap(&varied, &opts), v);
        let other = BootstrapOptions { seed: 7, ..opts };
        assert_ne!(cluster_bootstrap(&varied, &other), v);
    }

    /// Houses are resampled whole: ten episodes of one house that all
    /// agree do not narrow the interval the way ten independent houses do.
    #[test]
    fn clustering_widens_the_interval_of_correlated_episodes() {
        let opts = BootstrapOptions::default();
        let clustered: Vec<Vec<f64>> = (0..4).map(|h| vec![h as f64; 10]).collect();
        let independent: Vec<Vec<f64>> = (0..40).map(|i| vec![(i % 4) as f64]).collect();
        let c = cluster_bootstrap(&clustered, &opts);
        let i = cluster_bootstrap(&independent, &opts);
        assert!(c[1] - c[0] > 2.0 * (i[1] - i[0]), "{c:?} {i:?}");
    }

    #[test]
    fn comparison_pairs_by_id_and_counts_discordant_episodes() {
        let a: Vec<EpisodeRecord> = (0..12)
            .map(|i| rec(&format!("e{i}"), &format!("h{}", i % 3), i < 6, 0.2))
            .collect();
        let mut b: Vec<EpisodeRecord> = (0..12)
            .map(|i| rec(&format!("e{i}"), &format!("h{}", i % 3), i >= 2, 0.3))
            .collect();
        b.push(rec("extra", "h0", true, 1.0));
        b.reverse();
        let c = compare(&a, &b, &BootstrapOptions::default()).unwrap();
        assert_eq!((c.n, c.houses), (12, 3));
        assert_eq!((c.success.a_only, c.success.b_only), (2, 6));
        assert!((c.success.a - 0.5).abs() < 1e-12);
        assert!((c.success.b - 10.0 / 12.0).abs() < 1e-12);
        assert!((c.success.p - sign_test(2, 6)).abs() < 1e-15);
        assert!((c.spl.diff - 0.1).abs() < 1e-12);
        // Every pair differs by exactly 0.1 in SPL: the interval is a point.
        assert!((c.spl.ci[0] - 0.1).abs() < 1e-12 && (c.spl.ci[1] - 0.1).abs() < 1e-12);
        assert_eq!(Verdict::of_interval(c.spl.ci, true), Verdict::Better);
        assert_eq!(c.unpaired, vec!["B: extra".to_string()]);
        // p = 0.29: not decided, whatever the rates say.
        assert_eq!(Verdict::of_success(&c.success), Verdict::NotDistinguishable);
        // Smaller is better for DTS.
        assert_eq!(Verdict::of_interval([-2.0, -1.0], false), Verdict::Better);
        assert_eq!(
            Verdict::of_interval([-2.0, 1.0], false),
            Verdict::NotDistinguishable
        );
    }

    /// Two rows on three houses: B is better on every house, so the
    /// interval lies above 0; the whole-run scores are those of the summed
    /// matrices.
    #[test]
    fn map_differences_resample_houses_and_score_the_sums() {
        let m = |counts: [u64; 4]| crate::ConfusionMatrix {
            classes: 2,
            counts: counts.to_vec(),
        };
        let a = [m([8, 2, 2, 8]), m([5, 5, 5, 5]), m([9, 1, 3, 7])];
        let b = [m([9, 1, 1, 9]), m([7, 3, 3, 7]), m([10, 0, 1, 9])];
        let houses: Vec<_> = a.iter().zip(&b).collect();
        let (d, per) = map_iou_differences(&houses, &[0, 1], &BootstrapOptions::default()).unwrap();
        // Against the whole-run scores of the summed matrices.
        let (mut sa, mut sb) = (
            crate::ConfusionMatrix::new(2),
            crate::ConfusionMatrix::new(2),
        );
        for (x, y) in &houses {
            sa.merge(x).unwrap();
            sb.merge(y).unwrap();
        }
        let (wa, wb) = (sa.scores_over(&[0, 1]), sb.scores_over(&[0, 1]));
        assert_eq!((d.a, d.b), (wa.mean_iou, wb.mean_iou));
        assert_eq!(per[1].a, wa.per_class[1].iou);
        // IoU of class 0 in A: 22 / (22 + 8 + 10) = 0.55.
        assert!((per[0].a - 22.0 / 40.0).abs() < 1e-9, "{}", per[0].a);
        assert!(
            d.ci[0] > 0.0 && d.ci[0] <= d.diff && d.diff <= d.ci[1],
            "{d:?}"
        );
        assert_eq!(Verdict::of_interval(d.ci, true), Verdict::Better);
    }

    #[test]
    fn bad_pairs_are_named() {
        let a = vec![rec("e0", "h0", true, 0.2)];
        let b = vec![rec("e1", "h0", true, 0.2)];
        assert!(matches!(
            compare(&a, &b, &BootstrapOptions::default()),
            Err(PairError::NoCommonEpisodes { .. })
        ));
        let b = vec![rec("e0", "h1", true, 0.2)];
        let e = compare(&a, &b, &BootstrapOptions::default()).unwrap_err();
        assert!(
            e.to_string().contains("house `h0` in run A and `h1`"),
            "{e}"
        );
        let twice = vec![rec("e0", "h0", true, 0.2), rec("e0", "h0", true, 0.2)];
        assert!(matches!(
            compare(&twice, &a, &BootstrapOptions::default()),
            Err(PairError::Duplicate { run: "A", .. })
        ));
        let mut nan = a.clone();
        nan[0].spl = f64::NAN;
        assert!(compare(&nan, &a, &BootstrapOptions::default()).is_err());
    }
}
