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
//! [`l2m_core::StepFrame`] (through [`l2m_core::FrameSource`]) into the maps of [`frame::maps`] and feeds
//! the visualiser and an [`l2m_record::EpisodeRecorder`] (the MCAP of
//! `eval --record`). [`replay::replay_to_rerun`] turns such a recording
//! into a rerun recording through the same calls, without any model, and
//! [`strip::write_strip`] draws its figure strip (RGB, egocentric
//! prediction, global prediction, uncertainty).
//!
//! Dependency rule: this is the only crate that depends on rerun
//! (`re_sdk`, `re_sdk_types`, no optional features of theirs: the file
//! sink, the gRPC client and the memory sink are in the base crate), and
//! only with its own `rerun` feature; without it the recorders are always
//! disabled and asking for one is an error that says how to get rerun
//! ([`recorder`]), while the observer, the episode recordings and the
//! figure strips work unchanged. Besides rerun it
//! depends on `l2m-core` (the step frame), `l2m-record`, `png`, `serde`, `serde_json` and `thiserror`; never on the simulator
//! (`l2m-world` is a dev-dependency for the tests and the benchmark).

pub mod canvas;
pub mod capture;
#[cfg(feature = "rerun")]
pub mod dataset;
/// Logging a collected dataset into a rerun recording: in a build without
/// the rerun SDK every recorder is disabled, so there is nothing to log.
#[cfg(not(feature = "rerun"))]
pub mod dataset {
    use std::path::Path;

    use l2m_core::CameraIntrinsics;

    use crate::error::Result;
    use crate::recorder::Recorder;

    /// Logs nothing (returns 0 frames): `rec` is always disabled here.
    pub fn log_dataset(_path: &Path, rec: &Recorder, _camera: &CameraIntrinsics) -> Result<u64> {
        debug_assert!(!rec.is_enabled());
        Ok(0)
    }
}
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
    APPLICATION_ID, DEFAULT_CONNECT_URL, EntityInfo, EpisodeViz, HAS_RERUN, MemoryLog, Recorder,
    STEP_TIMELINE, Sink, VizOptions, episode_prefix, paths, safe_id,
};
pub use replay::{Replayed, replay_to_rerun};
pub use strip::{StripOptions, write_strip};
