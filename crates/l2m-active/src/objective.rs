//! The per-cell information objectives (reference section 8.3).

use std::fmt;
use std::str::FromStr;

use crate::ActiveError;

/// Which disagreement measure scores a cell.
///
/// With `p_n` member `n`'s class distribution at a cell, `N` members, `C`
/// classes and `pbar = (1/N) sum_n p_n`:
///
/// * [`Objective::Variance`] (the paper's choice, the default):
///   `u = (1/C) sum_c [ 1/(N-1) sum_n (p_nc - pbar_c)^2 ]`, the mean over
///   classes of the unbiased member variance; needs `N >= 2`.
/// * [`Objective::Entropy`]: `u = H(pbar) = -sum_c pbar_c ln pbar_c`
///   (nats, `0 ln 0 = 0`).
/// * [`Objective::Bald`]: `u = H(pbar) - (1/N) sum_n H(p_n)`, the mutual
///   information between the class and the member.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Objective {
    /// Mean unbiased per-class ensemble variance.
    #[default]
    Variance,
    /// Entropy of the ensemble mean.
    Entropy,
    /// Bayesian active learning by disagreement (mutual information).
    Bald,
}

impl Objective {
    /// Every objective, in the order of the reference.
    pub const ALL: [Objective; 3] = [Objective::Variance, Objective::Entropy, Objective::Bald];

    /// The command-line name: `variance`, `entropy` or `bald`.
    pub fn name(self) -> &'static str {
        match self {
            Objective::Variance => "variance",
            Objective::Entropy => "entropy",
            Objective::Bald => "bald",
        }
    }

    /// The fewest members the objective is defined for.
    pub fn min_members(self) -> usize {
        match self {
            Objective::Variance => 2,
            Objective::Entropy | Objective::Bald => 1,
        }
    }
}

impl fmt::Display for Objective {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Objective {
    type Err = ActiveError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Objective::ALL
            .into_iter()
            .find(|o| o.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| ActiveError::UnknownObjective {
                name: s.to_string(),
            })
    }
}

/// Scores every cell of a crop from the ensemble members' class
/// probabilities: the narrow interface the active-collection loop needs.
pub trait DestinationScorer {
    /// Per-cell scores (`cells` values) from `members`, each a channel-major
    /// `classes x cells` probability buffer.
    fn score(
        &self,
        members: &[&[f32]],
        classes: usize,
        cells: usize,
    ) -> Result<Vec<f32>, ActiveError>;
}

impl DestinationScorer for Objective {
    fn score(
        &self,
        members: &[&[f32]],
        classes: usize,
        cells: usize,
    ) -> Result<Vec<f32>, ActiveError> {
        objective_map(*self, members, classes, cells)
    }
}

/// The uncertainty crop `u_t` the active-collection loop registers: the
/// members' per-cell score (`scorer`, usually an [`Objective`]) over a
/// `size x size` crop, blurred with the reference Gaussian ([`crate::blur`],
/// D10). Each member is `classes x size x size`, channel-major.
pub fn blurred_score(
    scorer: &dyn DestinationScorer,
    members: &[&[f32]],
    classes: usize,
    size: usize,
) -> Result<Vec<f32>, ActiveError> {
    let u = scorer.score(members, classes, size * size)?;
    crate::blur(&u, size)
}

/// `-p ln p` with `0 ln 0 = 0`.
fn entropy_term(p: f64) -> f64 {
    if p > 0.0 { -p * p.ln() } else { 0.0 }
}

fn validate(
    objective: Objective,
    members: &[&[f32]],
    classes: usize,
    cells: usize,
) -> Result<(), ActiveError> {
    let name = objective.name();
    if members.is_empty() {
        return Err(ActiveError::NoMembers {
            objective: name,
            needed: objective.min_members(),
        });
    }
    if members.len() < objective.min_members() {
        return Err(ActiveError::TooFewMembers {
            objective: name,
            got: members.len(),
            needed: objective.min_members(),
        });
    }
    if classes == 0 {
        return Err(ActiveError::NoClasses { objective: name });
    }
    let expected = classes * cells;
    for (n, m) in members.iter().enumerate() {
        if m.len() != expected {
            return Err(ActiveError::MemberShape {
                member: n,
                got: m.len(),
                classes,
                cells,
                expected,
            });
        }
        if let Some(j) = m.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(ActiveError::InvalidProbability {
                member: n,
                class: j / cells,
                cell: j % cells,
                value: m[j],
            });
        }
    }
    Ok(())
}

/// The per-cell objective `u` (`cells` values) from the members' class
/// probabilities (each `classes x cells`, channel-major). Sums run in `f64`.
///
/// Errors: no member, fewer than two for [`Objective::Variance`], zero
/// classes, a member of the wrong length (the error names its index), or a
/// value that is not a finite probability `>= 0`. The members need not be
/// exactly normalised. BALD is non-negative by the concavity of the
/// entropy; rounding below zero is clamped to 0.
pub fn objective_map(
    objective: Objective,
    members: &[&[f32]],
    classes: usize,
    cells: usize,
) -> Result<Vec<f32>, ActiveError> {
    validate(objective, members, classes, cells)?;
    let n = members.len();
    let inv_n = 1.0 / n as f64;
    let mut out = vec![0.0f32; cells];
    for (i, u) in out.iter_mut().enumerate() {
        let mut acc = 0.0f64;
        let mut member_entropy = 0.0f64;
        for c in 0..classes {
            let j = c * cells + i;
            let mean = members.iter().map(|m| m[j] as f64).sum::<f64>() * inv_n;
            match objective {
                Objective::Variance => {
                    let ss: f64 = members.iter().map(|m| (m[j] as f64 - mean).powi(2)).sum();
                    acc += ss / (n - 1) as f64;
                }
                Objective::Entropy => acc += entropy_term(mean),
                Objective::Bald => {
                    acc += entropy_term(mean);
                    member_entropy += members
                        .iter()
                        .map(|m| entropy_term(m[j] as f64))
                        .sum::<f64>();
                }
            }
        }
        *u = match objective {
            Objective::Variance => (acc / classes as f64) as f32,
            Objective::Entropy => acc as f32,
            Objective::Bald => (acc - member_entropy * inv_n).max(0.0) as f32,
        };
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f64, tol: f64) -> bool {
        (a as f64 - b).abs() <= tol
    }

    /// Two members, three classes, two cells (channel-major `3 x 2`).
    ///
    /// Cell 0: A = (0.5, 0.3, 0.2), B = (0.1, 0.7, 0.2).
    /// Cell 1: A = B = (1/3, 1/3, 1/3).
    fn two_members() -> (Vec<f32>, Vec<f32>) {
        let t = 1.0f32 / 3.0;
        (vec![0.5, t, 0.3, t, 0.2, t], vec![0.1, t, 0.7, t, 0.2, t])
    }

    #[test]
    fn variance_two_members_by_hand() {
        let (a, b) = two_members();
        let u = objective_map(Objective::Variance, &[&a, &b], 3, 2).unwrap();
        // Cell 0: pbar = (0.3, 0.5, 0.2). With N - 1 = 1:
        //   class 0: (0.5-0.3)^2 + (0.1-0.3)^2 = 0.04 + 0.04 = 0.08
        //   class 1: (0.3-0.5)^2 + (0.7-0.5)^2 = 0.08
        //   class 2: 0
        //   u = (0.08 + 0.08 + 0) / 3 = 0.053333...
        assert!(close(u[0], 0.16 / 3.0, 1e-7), "{}", u[0]);
        // Cell 1: identical members, no disagreement.
        assert!(close(u[1], 0.0, 1e-9), "{}", u[1]);
    }

    #[test]
    fn entropy_two_members_by_hand() {
        let (a, b) = two_members();
        let u = objective_map(Objective::Entropy, &[&a, &b], 3, 2).unwrap();
        // Cell 0: H(0.3, 0.5, 0.2) = 0.3*1.2039728 + 0.5*0.6931472 + 0.2*1.6094379
        //        = 0.3611918 + 0.3465736 + 0.3218876 = 1.0296530
        assert!(close(u[0], 1.029_653_0, 1e-6), "{}", u[0]);
        // Cell 1: the uniform distribution over 3 classes has entropy ln 3.
        assert!(close(u[1], 3f64.ln(), 1e-6), "{}", u[1]);
    }

    #[test]
    fn bald_two_members_by_hand() {
        let (a, b) = two_members();
        let u = objective_map(Objective::Bald, &[&a, &b], 3, 2).unwrap();
        // Cell 0: H(pbar) = 1.0296530 (above);
        //   H(A) = H(0.5, 0.3, 0.2) = 1.0296530 (same values permuted);
        //   H(B) = H(0.1, 0.7, 0.2) = 0.1*2.3025851 + 0.7*0.3566749 + 0.2*1.6094379
        //        = 0.2302585 + 0.2496725 + 0.3218876 = 0.8018186;
        //   BALD = 1.0296530 - (1.0296530 + 0.8018186) / 2 = 0.1139172.
        assert!(close(u[0], 0.113_917_2, 1e-6), "{}", u[0]);
        // Cell 1: identical members: H(pbar) = mean member entropy.
        assert!(close(u[1], 0.0, 1e-6), "{}", u[1]);
    }

    /// Three members, three classes, two cells.
    ///
    /// Cell 0: one-hot on three different classes (total disagreement).
    /// Cell 1: A = B = (1, 0, 0), C = (0, 1, 0).
    fn three_members() -> [Vec<f32>; 3] {
        [
            vec![1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            vec![0.0, 1.0, 1.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0, 1.0, 1.0, 0.0],
        ]
    }

    #[test]
    fn three_members_by_hand() {
        let m = three_members();
        let refs: Vec<&[f32]> = m.iter().map(Vec::as_slice).collect();
        let var = objective_map(Objective::Variance, &refs, 3, 2).unwrap();
        let ent = objective_map(Objective::Entropy, &refs, 3, 2).unwrap();
        let bald = objective_map(Objective::Bald, &refs, 3, 2).unwrap();
        // Cell 0: pbar = (1/3, 1/3, 1/3). Per class the values are one 1 and
        //   two 0: ss = (2/3)^2 + 2 (1/3)^2 = 6/9, / (N-1 = 2) = 1/3; mean
        //   over classes 1/3. H(pbar) = ln 3; each member is one-hot, H = 0,
        //   so BALD = ln 3.
        assert!(close(var[0], 1.0 / 3.0, 1e-7), "{}", var[0]);
        assert!(close(ent[0], 3f64.ln(), 1e-6), "{}", ent[0]);
        assert!(close(bald[0], 3f64.ln(), 1e-6), "{}", bald[0]);
        // Cell 1: pbar = (2/3, 1/3, 0). Class 0 values (1, 1, 0): ss = 2/9 +
        //   4/9 = 6/9, var 1/3; class 1 values (0, 0, 1): var 1/3; class 2: 0.
        //   u = (2/3) / 3 = 2/9. H(pbar) = -(2/3 ln 2/3 + 1/3 ln 1/3)
        //   = 0.2703101 + 0.3662041 = 0.6365142; members one-hot, BALD = H.
        assert!(close(var[1], 2.0 / 9.0, 1e-7), "{}", var[1]);
        assert!(close(ent[1], 0.636_514_2, 1e-6), "{}", ent[1]);
        assert!(close(bald[1], 0.636_514_2, 1e-6), "{}", bald[1]);
    }

    #[test]
    fn identical_members_have_no_disagreement_but_full_entropy() {
        let c = 27;
        let uniform = vec![1.0 / c as f32; c * 4];
        let refs = [uniform.as_slice(); 4];
        let var = objective_map(Objective::Variance, &refs, c, 4).unwrap();
        let ent = objective_map(Objective::Entropy, &refs, c, 4).unwrap();
        let bald = objective_map(Objective::Bald, &refs, c, 4).unwrap();
        for i in 0..4 {
            assert_eq!(var[i], 0.0);
            assert!(close(ent[i], (c as f64).ln(), 1e-5), "{}", ent[i]);
            assert!(bald[i].abs() < 1e-6, "{}", bald[i]);
        }
    }

    #[test]
    fn the_trait_scores_like_the_function() {
        let (a, b) = two_members();
        for o in Objective::ALL {
            let via_trait = o.score(&[&a, &b], 3, 2).unwrap();
            assert_eq!(via_trait, objective_map(o, &[&a, &b], 3, 2).unwrap());
        }
    }

    #[test]
    fn errors_name_the_member_and_the_shape() {
        let (a, b) = two_members();
        let short = vec![0.5f32; 5];
        let err = objective_map(Objective::Entropy, &[&a, &short], 3, 2).unwrap_err();
        assert_eq!(
            err,
            ActiveError::MemberShape {
                member: 1,
                got: 5,
                classes: 3,
                cells: 2,
                expected: 6
            }
        );
        assert!(err.to_string().contains("member 1"), "{err}");
        assert!(err.to_string().contains("3 x 2 = 6"), "{err}");

        let err = objective_map(Objective::Variance, &[&a], 3, 2).unwrap_err();
        assert!(matches!(
            err,
            ActiveError::TooFewMembers {
                got: 1,
                needed: 2,
                ..
            }
        ));
        // Entropy and BALD are defined for one member.
        assert!(objective_map(Objective::Entropy, &[&a], 3, 2).is_ok());
        assert!(matches!(
            objective_map(Objective::Bald, &[], 3, 2),
            Err(ActiveError::NoMembers { .. })
        ));
        assert!(matches!(
            objective_map(Objective::Bald, &[&a, &b], 0, 2),
            Err(ActiveError::NoClasses { .. })
        ));

        let mut bad = b.clone();
        bad[3] = f32::NAN; // class 1, cell 1
        let err = objective_map(Objective::Bald, &[&a, &bad], 3, 2).unwrap_err();
        assert!(matches!(
            err,
            ActiveError::InvalidProbability {
                member: 1,
                class: 1,
                cell: 1,
                ..
            }
        ));
    }

    #[test]
    fn blurred_score_spreads_one_disagreeing_cell_with_the_reference_kernel() {
        // 2 classes on a 11 x 11 crop; the members agree everywhere except
        // the centre cell (5, 5), where A = (1, 0) and B = (0, 1): variance
        // per class 0.5 (ss = 0.25 + 0.25, N - 1 = 1), u = 0.5. Blurred, the
        // corner (0, 0) gets 0.5 * tap[0] * tap[0] and the centre
        // 0.5 * tap[5]^2 (taps 0.0849 and 0.0951 in the reference list).
        let size = 11;
        let cells = size * size;
        let mut a = vec![0.5f32; 2 * cells];
        let mut b = a.clone();
        let centre = 5 * size + 5;
        a[centre] = 1.0;
        a[cells + centre] = 0.0;
        b[centre] = 0.0;
        b[cells + centre] = 1.0;
        let u = blurred_score(&Objective::Variance, &[&a, &b], 2, size).unwrap();
        assert!(
            (u[0] as f64 - 0.5 * 0.0849 * 0.0849).abs() < 1e-5,
            "{}",
            u[0]
        );
        assert!(
            (u[centre] as f64 - 0.5 * 0.0951 * 0.0951).abs() < 1e-5,
            "{}",
            u[centre]
        );
        assert!(matches!(
            blurred_score(&Objective::Variance, &[&a, &b], 2, 10),
            Err(ActiveError::MemberShape { member: 0, .. })
        ));
    }

    #[test]
    fn names_round_trip() {
        for o in Objective::ALL {
            assert_eq!(o.name().parse::<Objective>().unwrap(), o);
            assert_eq!(o.to_string(), o.name());
        }
        assert_eq!("BALD".parse::<Objective>().unwrap(), Objective::Bald);
        let err = "var".parse::<Objective>().unwrap_err();
        assert!(err.to_string().contains("unknown objective `var`"), "{err}");
    }
}
