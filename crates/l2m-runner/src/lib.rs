//! `l2m-runner`: the ObjectNav episode loop, navigation and map-quality
//! metrics, episode records and summary tables.
//!
//! It joins the pieces only through the traits of `l2m-core`
//! ([`l2m_core::Environment`], [`l2m_core::Oracle`], [`l2m_core::Agent`],
//! re-exported here as [`Agent`]), so it depends on `l2m-core` (plus `serde`, `serde_json` and
//! `thiserror`) and on no other l2m crate. The oracle is used for metrics
//! and for the OracleStop option only.
//!
//! * [`run_episode`] runs one episode (step budget and order of events in
//!   [`episode`]); [`run_episodes`] runs many across threads, with results
//!   identical to a serial run.
//! * [`metrics`]: Success, SPL, Soft SPL and DTS as habitat defines them,
//!   [`EpisodeRecord`] and its JSON Lines files.
//! * [`summary`]: means and standard errors overall, per category and per
//!   difficulty, and the paper's Markdown table.
//! * [`paired`]: paired comparisons of two runs (discordant counts and the
//!   exact sign test for Success, cluster-bootstrap intervals over houses
//!   for the mean differences, the verdict).
//! * [`runlog`]: run folders that resume after an interruption and merge
//!   from shards (`run.json`, the records appended as episodes end).
//! * [`mapeval`]: confusion matrices, accuracy, IoU and F1.

pub mod episode;
pub mod mapeval;
pub mod metrics;
pub mod paired;
pub mod runlog;
pub mod summary;

pub use episode::{
    Agent, D0Source, EpisodeParts, EpisodeSpec, RunConfig, RunError, episode_seed, run_episode,
    run_episodes,
};
pub use mapeval::{ClassScores, ConfusionMatrix, MapEvalError, MapScores, argmax_labels};
pub use metrics::{EpisodeRecord, SuccessRule, read_jsonl, soft_spl, spl, write_jsonl};
pub use paired::{BootstrapOptions, Comparison, PairError, Verdict, compare, sign_test};
pub use summary::{
    GroupSummary, Stat, Summary, comparison_table, fmt_metres, fmt_percent, mean_se, summarize,
    summary_markdown,
};
