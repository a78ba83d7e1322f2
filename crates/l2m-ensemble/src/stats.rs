//! Ensemble statistics per cell (reference §4.6, §8.3): member mean, unbiased
//! per-class variance, entropy of the mean, BALD and the variance objective.

use crate::error::{EnsembleError, Result};

/// Statistics of N members' class probabilities over `cells` cells.
///
/// Layouts are channel-major like the network outputs: value of class `c`
/// at cell `i` is at `c * cells + i`.
#[derive(Clone, Debug, PartialEq)]
pub struct EnsembleStats {
    /// Number of classes C.
    pub classes: usize,
    /// Number of cells.
    pub cells: usize,
    /// Per-member probabilities `[N][C * cells]`.
    pub members: Vec<Vec<f32>>,
    /// p̄ = (1/N) Σ_n p_n, `[C * cells]`.
    pub mean: Vec<f32>,
    /// Var_c = (1/(N-1)) Σ_n (p_{n,c} - p̄_c)², `[C * cells]` (all 0 when N = 1).
    pub variance: Vec<f32>,
    /// H(p̄) = -Σ_c p̄_c ln p̄_c (nats), `[cells]`.
    pub entropy: Vec<f32>,
    /// BALD = H(p̄) - (1/N) Σ_n H(p_n), `[cells]`.
    pub bald: Vec<f32>,
    /// The variance objective u = (1/C) Σ_c Var_c, `[cells]`.
    pub variance_objective: Vec<f32>,
}

fn entropy_term(p: f64) -> f64 {
    if p > 0.0 { -p * p.ln() } else { 0.0 }
}

impl EnsembleStats {
    /// Computes the statistics from per-member probabilities, each of
    /// length `classes * cells`. Accumulates in f64.
    pub fn from_members(members: Vec<Vec<f32>>, classes: usize, cells: usize) -> Result<Self> {
        Self::build(members, classes, cells, true)
    }

    /// Only the member mean and the per-class variance (what the agent's
    /// map registers, reference 5.6 step 5); `entropy`, `bald` and
    /// `variance_objective` are left empty. Skipping the per-member
    /// logarithms makes this several times cheaper than
    /// [`EnsembleStats::from_members`].
    pub fn mean_variance(members: Vec<Vec<f32>>, classes: usize, cells: usize) -> Result<Self> {
        Self::build(members, classes, cells, false)
    }

    fn build(members: Vec<Vec<f32>>, classes: usize, cells: usize, all: bool) -> Result<Self> {
        if members.is_empty() || classes == 0 {
            return Err(EnsembleError::Invalid(format!(
                "ensemble statistics need at least one member and one class (got {} members, {classes} classes)",
                members.len()
            )));
        }
        for (n, m) in members.iter().enumerate() {
            if m.len() != classes * cells {
                return Err(EnsembleError::Shape {
                    what: format!("member {n} probabilities"),
                    expected: vec![classes, cells],
                    got: vec![m.len()],
                });
            }
        }
        let n = members.len();
        let len = classes * cells;
        let (mean, variance) = l2m_core::member_mean_variance(&members, len);
        if !all {
            return Ok(Self {
                classes,
                cells,
                members,
                mean,
                variance,
                entropy: Vec::new(),
                bald: Vec::new(),
                variance_objective: Vec::new(),
            });
        }
        let mut entropy = vec![0.0f32; cells];
        let mut bald = vec![0.0f32; cells];
        let mut variance_objective = vec![0.0f32; cells];
        for i in 0..cells {
            let mut h_mean = 0.0f64;
            let mut h_members = 0.0f64;
            let mut v = 0.0f64;
            for c in 0..classes {
                let j = c * cells + i;
                let mu = members.iter().map(|m| m[j] as f64).sum::<f64>() / n as f64;
                h_mean += entropy_term(mu);
                h_members += members
                    .iter()
                    .map(|m| entropy_term(m[j] as f64))
                    .sum::<f64>();
                v += variance[j] as f64;
            }
            entropy[i] = h_mean as f32;
            bald[i] = (h_mean - h_members / n as f64) as f32;
            variance_objective[i] = (v / classes as f64) as f32;
        }
        Ok(Self {
            classes,
            cells,
            members,
            mean,
            variance,
            entropy,
            bald,
            variance_objective,
        })
    }

    /// Number of members N.
    pub fn n_members(&self) -> usize {
        self.members.len()
    }

    /// The per-cell argmax class of the mean, `[cells]`.
    pub fn argmax(&self) -> Vec<u8> {
        l2m_core::image::channel_argmax(&self.mean, self.classes)
    }
}
