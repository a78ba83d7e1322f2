//! Navigation metrics exactly as habitat defines them (reference section 9.1)
//! and the per-episode record.

use std::io::{BufRead, BufReader};
use std::path::Path;

use l2m_core::GoalCategory;
use serde::{Deserialize, Serialize};

use crate::RunError;

/// How Success is decided (reference D9, Q6, Q7).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SuccessRule {
    /// `d_T <= success distance` (the published code, Q6) instead of
    /// habitat's strict `d_T < success distance` (default `false`).
    pub inclusive: bool,
    /// Require STOP to have been called (habitat, default `true`); `false`
    /// scores timeouts within the success distance as successes, as the
    /// published code does (Q7).
    pub require_stop: bool,
}

impl Default for SuccessRule {
    fn default() -> Self {
        Self::HABITAT
    }
}

impl SuccessRule {
    /// Habitat: STOP called and `d_T < success distance`.
    pub const HABITAT: SuccessRule = SuccessRule {
        inclusive: false,
        require_stop: true,
    };
    /// The published L2M code: `d_T <= success distance` at episode end,
    /// however the episode ended.
    pub const PUBLISHED: SuccessRule = SuccessRule {
        inclusive: true,
        require_stop: false,
    };

    /// The success indicator.
    pub fn success(&self, stop_called: bool, dts: f64, success_distance: f64) -> bool {
        if self.require_stop && !stop_called {
            return false;
        }
        if self.inclusive {
            dts <= success_distance
        } else {
            dts < success_distance
        }
    }
}

/// `d0 / max(d0, L)`, the path-efficiency factor shared by SPL and Soft
/// SPL; `1` when both are zero (an episode that starts at the goal and
/// does not move).
pub fn efficiency(d0: f64, path_length: f64) -> f64 {
    let denom = d0.max(path_length);
    if denom > 0.0 { d0 / denom } else { 1.0 }
}

/// SPL = `S * d0 / max(d0, L)`.
pub fn spl(success: bool, d0: f64, path_length: f64) -> f64 {
    if success {
        efficiency(d0, path_length)
    } else {
        0.0
    }
}

/// Soft SPL = `max(0, 1 - d_T / d0) * d0 / max(d0, L)`; with `d0 = 0` the
/// progress term is 1 if `d_T = 0`, else 0.
pub fn soft_spl(dts: f64, d0: f64, path_length: f64) -> f64 {
    let progress = if d0 > 0.0 {
        (1.0 - dts / d0).max(0.0)
    } else if dts <= 0.0 {
        1.0
    } else {
        0.0
    };
    progress * efficiency(d0, path_length)
}

/// One episode's result, one JSON line in `episodes.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Episode id.
    pub id: String,
    /// The scene (house) id: episodes of one house are resampled together
    /// by the paired statistics ([`crate::paired`]). Empty in records
    /// written before it was recorded.
    #[serde(default)]
    pub scene: String,
    /// Target category.
    pub category: GoalCategory,
    /// Difficulty split (for example `easy`, `hard`).
    pub difficulty: String,
    /// Success indicator.
    pub success: bool,
    /// SPL in `[0, 1]`.
    pub spl: f64,
    /// Soft SPL in `[0, 1]`.
    pub soft_spl: f64,
    /// Distance to success `d_T`: geodesic metres from the final position to
    /// the nearest goal view point.
    pub dts: f64,
    /// `d0`, the geodesic distance used in SPL (metres).
    pub d0: f64,
    /// Path length `L`: sum of the straight-line steps actually moved (metres).
    pub path_length: f64,
    /// Actions executed, STOP included.
    pub steps: usize,
    /// Forward steps that were blocked.
    pub collisions: usize,
    /// True if the episode ended by STOP (agent or OracleStop).
    pub stop_called: bool,
    /// Warnings (for example a reset distance disagreeing with the stored
    /// one, Q9); omitted when empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

impl EpisodeRecord {
    /// Builds a record from the raw episode quantities with `rule`.
    #[allow(clippy::too_many_arguments)]
    pub fn from_episode(
        id: impl Into<String>,
        category: GoalCategory,
        difficulty: impl Into<String>,
        rule: &SuccessRule,
        success_distance: f64,
        stop_called: bool,
        dts: f64,
        d0: f64,
        path_length: f64,
        steps: usize,
        collisions: usize,
    ) -> Self {
        let success = rule.success(stop_called, dts, success_distance);
        Self {
            id: id.into(),
            scene: String::new(),
            category,
            difficulty: difficulty.into(),
            success,
            spl: spl(success, d0, path_length),
            soft_spl: soft_spl(dts, d0, path_length),
            dts,
            d0,
            path_length,
            steps,
            collisions,
            stop_called,
            warnings: Vec::new(),
        }
    }
}

/// Writes records as JSON Lines, atomically (`l2m_core::fsio`).
pub fn write_jsonl(path: &Path, records: &[EpisodeRecord]) -> Result<(), RunError> {
    let mut text = Vec::new();
    for r in records {
        serde_json::to_writer(&mut text, r).map_err(|e| RunError::Json {
            path: path.display().to_string(),
            line: 0,
            message: e.to_string(),
        })?;
        text.push(b'\n');
    }
    Ok(l2m_core::fsio::write_atomic(path, &text)?)
}

/// Reads a JSON Lines file of records (blank lines are skipped).
pub fn read_jsonl(path: &Path) -> Result<Vec<EpisodeRecord>, RunError> {
    let io = |e: std::io::Error| RunError::Io {
        path: path.display().to_string(),
        source: e,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut out = Vec::new();
    for (n, line) in BufReader::new(file).lines().enumerate() {
        let line = line.map_err(io)?;
        if line.trim().is_empty() {
            continue;
        }
        out.push(serde_json::from_str(&line).map_err(|e| RunError::Json {
            path: path.display().to_string(),
            line: n + 1,
            message: e.to_string(),
        })?);
    }
    Ok(out)
}
