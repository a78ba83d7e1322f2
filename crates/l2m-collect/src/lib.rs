//! `l2m-collect`: offline data collection along trajectories into
//! `l2m-record` datasets (reference section 8.1, code variant D8).
//!
//! A run replays the stored shortest-path action list (`shortest_paths[0]`)
//! of every training episode from its start pose in its house (or, as the
//! paper describes, follows shortest paths between random pairs of
//! navigable points), skips paths with fewer than `T + 1 = 11` or more than
//! `max_actions` actions, draws a window start `s` uniformly in
//! `[0, len - 11]`, simulates frames `0 ..= s + 9` while Bayes-registering
//! every frame's depth projection in a [`l2m_map::GlobalMap`] started at the
//! trajectory's first pose, and stores the last `T = 10` frames (so the
//! stored accumulated crops carry history from before the window, quirk
//! Q11). Per frame: pose, RGB, depth in metres (quirk Q5 fixed) and
//! ground-truth labels at the segmenter size, the single-view and
//! accumulated occupancy crops, and the ground-truth occupancy and semantic
//! crops cut at the frame's pose in the frame of the inputs.
//!
//! * [`config`]: [`CollectConfig`] (sizes, skip rules, sources).
//! * [`plan`]: the sequence ids and trajectories, fixed before any work is
//!   distributed ([`plan()`](plan::plan), [`Plan::shard`]).
//! * [`sequence`]: one sequence ([`collect_sequence`]).
//! * [`replay`]: the one shortest-path replay ([`Replay`]) of a
//!   [`Trajectory`] in the simulator, used by collection and map evaluation.
//! * [`map_eval`]: map-quality evaluation along shortest paths (the
//!   projection baselines and any `l2m_core::MapPredictor`, scored per frame
//!   against the ground-truth crops), behind `l2m map-eval`.
//! * [`run`]: a whole run on several threads into one MCAP file
//!   ([`collect`]), deterministic whatever the thread count; `--shard i/n`
//!   runs merge ([`l2m_record::merge_shards`]) into the unsharded file.
//!
//! Dependency rule: depends on `l2m-core`, `l2m-world` (simulator, episodes,
//! ground-truth maps), `l2m-projection`, `l2m-map`, `l2m-record`,
//! `l2m-runner` (the confusion matrices), `thiserror`, `serde` and
//! `serde_json`; no model, policy or command-line crate (learned models
//! come in through `l2m-core`'s contracts).

pub mod config;
pub mod error;
pub mod map_eval;
pub mod plan;
pub mod replay;
pub mod run;
pub mod sequence;

pub use config::{CollectConfig, ImageMode, RandomPairConfig, TrajectorySource};
pub use error::{CollectError, Result};
pub use plan::{Plan, SequenceSource, SequenceSpec, SkipCounts, SkipReason, skip_reason};
pub use replay::Replay;
pub use run::{
    CollectSummary, Progress, RunOptions, collect, dataset_params, episodes_fingerprint,
};
pub use sequence::{
    CollectedSequence, SceneData, Trajectory, collect_sequence, collect_sequence_in, window_start,
};
