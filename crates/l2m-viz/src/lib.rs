//! `l2m-viz`: rerun visualisation of l2m episodes and maps, the per-step
//! observer that feeds it and the episode recordings, replay of recordings
//! and the paper-style figure strips.
//!
//! [`Recorder`] is one rerun recording (an `.rrd` file, a running viewer
//! over gRPC, or memory for tests) or nothing: [`Recorder::disabled`], the
//! default, holds no stream, and every call on it and on its
//! [`EpisodeViz`] returns at the first branch, so by default nothing is
//! logged and nothing is paid (no allocation, no image conversion).
//! Entities are logged per episode under `episode/<id>/` on the `step`
//! timeline, with the 27-class annotation context (the reference class
//! names, our palette) logged once, statically, at the root; the tree is
//! in [`recorder::paths`] and `docs/formats.md`. [`StepObserver`] is what
//! an agent loop calls after each step: it captures the agent's
//! [`l2m_agent::StepSnapshot`] into the maps of [`frame::maps`] and feeds
//! the visualiser and an [`l2m_record::EpisodeRecorder`] (the MCAP of
//! `eval --record`). [`replay::replay_to_rerun`] turns such a recording
//! into a rerun recording through the same calls, without any model, and
//! [`strip::write_strip`] draws its figure strip (RGB, egocentric
//! prediction, global prediction, uncertainty).
//!
//! Dependency rule: this is the only crate that depends on rerun
//! (`re_sdk`, `re_sdk_types`, no optional features: the file sink, the
//! gRPC client and the memory sink are in the base crate). Besides rerun it
//! depends on `l2m-core`, `l2m-record`, `l2m-agent` (the step snapshot),
//! `png`, `serde`, `serde_json` and `thiserror`; never on the simulator
//! (`l2m-world` is a dev-dependency for the tests and the benchmark).

pub mod capture;
pub mod dataset;
pub mod error;
pub mod frame;
pub mod observer;
pub mod recorder;
pub mod replay;
pub mod strip;

pub use error::{Result, VizError};
pub use frame::{EpisodeHeader, GroundTruth, MapSet, StepExtra, VizStep, maps};
pub use observer::StepObserver;
pub use recorder::{
    APPLICATION_ID, EntityInfo, EpisodeViz, MemoryLog, Recorder, STEP_TIMELINE, Sink, VizOptions,
    episode_prefix, paths, safe_id,
};
pub use replay::{Replayed, replay_to_rerun};
pub use strip::{StripOptions, write_strip};
