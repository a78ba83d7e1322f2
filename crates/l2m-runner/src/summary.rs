//! Aggregation of episode records and the paper's result table.
//!
//! Means and standard errors are over episodes (Q8: per-episode means ± SE
//! first), overall, per category and per difficulty, plus the macro mean
//! over categories (the published code's "all"). The standard error is the
//! sample standard deviation (`n - 1`) over `sqrt(n)`; it is 0 for fewer
//! than two episodes.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::metrics::EpisodeRecord;

/// Mean and standard error of one metric.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    /// Mean.
    pub mean: f64,
    /// Standard error of the mean (sample std / sqrt(n)).
    pub se: f64,
    /// Number of values.
    pub n: usize,
}

/// Mean and standard error of `values` (mean 0 for none).
pub fn mean_se(values: &[f64]) -> Stat {
    let n = values.len();
    if n == 0 {
        return Stat {
            mean: 0.0,
            se: 0.0,
            n,
        };
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let se = if n > 1 {
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        (var / n as f64).sqrt()
    } else {
        0.0
    };
    Stat { mean, se, n }
}

/// The four navigation metrics of a group of episodes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroupSummary {
    /// Episodes.
    pub episodes: usize,
    /// Success rate (fraction).
    pub success: Stat,
    /// SPL (fraction).
    pub spl: Stat,
    /// Soft SPL (fraction).
    pub soft_spl: Stat,
    /// Distance to success, metres.
    pub dts: Stat,
}

impl GroupSummary {
    /// Summarises a group of records.
    pub fn of<'r>(records: impl IntoIterator<Item = &'r EpisodeRecord>) -> Self {
        let (mut s, mut p, mut q, mut d) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for r in records {
            s.push(r.success as u8 as f64);
            p.push(r.spl);
            q.push(r.soft_spl);
            d.push(r.dts);
        }
        Self {
            episodes: s.len(),
            success: mean_se(&s),
            spl: mean_se(&p),
            soft_spl: mean_se(&q),
            dts: mean_se(&d),
        }
    }
}

/// Plain means of the per-category means (no standard error).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MacroMeans {
    /// Categories averaged.
    pub categories: usize,
    /// Success rate (fraction).
    pub success: f64,
    /// SPL (fraction).
    pub spl: f64,
    /// Soft SPL (fraction).
    pub soft_spl: f64,
    /// Distance to success, metres.
    pub dts: f64,
}

/// The whole summary of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// All episodes.
    pub overall: GroupSummary,
    /// Per target category (by category name).
    pub by_category: BTreeMap<String, GroupSummary>,
    /// Per difficulty split.
    pub by_difficulty: BTreeMap<String, GroupSummary>,
    /// Macro mean over categories.
    pub macro_over_categories: MacroMeans,
}

/// Summarises a run's records.
pub fn summarize(records: &[EpisodeRecord]) -> Summary {
    let mut cats: BTreeMap<String, Vec<&EpisodeRecord>> = BTreeMap::new();
    let mut diffs: BTreeMap<String, Vec<&EpisodeRecord>> = BTreeMap::new();
    for r in records {
        cats.entry(r.category.name().to_string())
            .or_default()
            .push(r);
        diffs.entry(r.difficulty.clone()).or_default().push(r);
    }
    let by_category: BTreeMap<String, GroupSummary> = cats
        .into_iter()
        .map(|(k, v)| (k, GroupSummary::of(v)))
        .collect();
    let by_difficulty = diffs
        .into_iter()
        .map(|(k, v)| (k, GroupSummary::of(v)))
        .collect();
    let k = by_category.len();
    let avg = |f: fn(&GroupSummary) -> f64| {
        if k == 0 {
            0.0
        } else {
            by_category.values().map(f).sum::<f64>() / k as f64
        }
    };
    let macro_over_categories = MacroMeans {
        categories: k,
        success: avg(|g| g.success.mean),
        spl: avg(|g| g.spl.mean),
        soft_spl: avg(|g| g.soft_spl.mean),
        dts: avg(|g| g.dts.mean),
    };
    Summary {
        overall: GroupSummary::of(records),
        by_category,
        by_difficulty,
        macro_over_categories,
    }
}

/// A percentage cell, `13.3 ± 0.5`.
pub fn fmt_percent(s: &Stat) -> String {
    format!("{:.1} ± {:.1}", 100.0 * s.mean, 100.0 * s.se)
}

/// A metres cell, `3.495 ± 0.077`.
pub fn fmt_metres(s: &Stat) -> String {
    format!("{:.3} ± {:.3}", s.mean, s.se)
}

const HEADER: &str =
    "| Method | SPL (%) | Soft SPL (%) | Success (%) | DTS (m) |\n|---|---|---|---|---|\n";

fn row(out: &mut String, label: &str, g: &GroupSummary) {
    let _ = writeln!(
        out,
        "| {label} | {} | {} | {} | {} |",
        fmt_percent(&g.spl),
        fmt_percent(&g.soft_spl),
        fmt_percent(&g.success),
        fmt_metres(&g.dts)
    );
}

/// The paper's table for several methods: one row per `(method, group)`.
pub fn comparison_table(rows: &[(&str, &GroupSummary)]) -> String {
    let mut out = String::from(HEADER);
    for (label, g) in rows {
        row(&mut out, label, g);
    }
    out
}

/// The full Markdown summary of one method's run: overall, per difficulty,
/// per category, and the macro mean over categories.
pub fn summary_markdown(method: &str, s: &Summary) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "## {method}: {} episodes\n", s.overall.episodes);
    out.push_str(HEADER);
    row(&mut out, method, &s.overall);
    if !s.by_difficulty.is_empty() {
        out.push_str("\n### Per difficulty\n\n");
        out.push_str(&HEADER.replace("| Method |", "| Difficulty (episodes) |"));
        for (k, g) in &s.by_difficulty {
            row(&mut out, &format!("{k} ({})", g.episodes), g);
        }
    }
    if !s.by_category.is_empty() {
        out.push_str("\n### Per category\n\n");
        out.push_str(&HEADER.replace("| Method |", "| Category (episodes) |"));
        for (k, g) in &s.by_category {
            row(&mut out, &format!("{k} ({})", g.episodes), g);
        }
        let m = &s.macro_over_categories;
        let _ = writeln!(
            out,
            "| macro mean over {} categories | {:.1} | {:.1} | {:.1} | {:.3} |",
            m.categories,
            100.0 * m.spl,
            100.0 * m.soft_spl,
            100.0 * m.success,
            m.dts
        );
    }
    out
}
