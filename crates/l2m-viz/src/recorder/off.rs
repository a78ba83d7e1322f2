//! [`Recorder`] and [`EpisodeViz`] in a build without the rerun SDK: every
//! recorder is disabled, and asking for an enabled one fails with
//! [`VizError::NoRerun`]. The episode recordings (MCAP) and the figure
//! strips do not need rerun and work the same in either build.

use std::collections::BTreeMap;
use std::path::Path;

use crate::error::{Result, VizError};
use crate::frame::{EpisodeHeader, GroundTruth, VizStep};

use super::{EntityInfo, Sink, VizOptions};

/// A rerun recording; in this build always disabled.
#[derive(Clone, Default)]
pub struct Recorder {
    _private: (),
}

/// The messages a memory recorder collected (never made in this build).
pub struct MemoryLog {
    _private: (),
}

impl MemoryLog {
    /// Nothing was collected.
    pub fn entities(&self) -> Result<BTreeMap<String, EntityInfo>> {
        Ok(BTreeMap::new())
    }
}

fn no_rerun(target: String) -> VizError {
    VizError::NoRerun { target }
}

impl Recorder {
    /// Logs nothing and costs nothing.
    pub fn disabled() -> Self {
        Self::default()
    }

    /// Fails: this build has no rerun SDK.
    pub fn open(sink: &Sink, _recording_id: &str, _opts: VizOptions) -> Result<Self> {
        Err(no_rerun(match sink {
            Sink::File(p) => p.display().to_string(),
            Sink::Connect(a) => Sink::connect_url(a.as_deref()),
        }))
    }

    /// Fails: this build has no rerun SDK.
    pub fn save(path: impl AsRef<Path>, _recording_id: &str, _opts: VizOptions) -> Result<Self> {
        Err(no_rerun(path.as_ref().display().to_string()))
    }

    /// Fails: this build has no rerun SDK.
    pub fn memory(_recording_id: &str, _opts: VizOptions) -> Result<(Self, MemoryLog)> {
        Err(no_rerun("memory".into()))
    }

    /// Always false in this build.
    pub fn is_enabled(&self) -> bool {
        false
    }

    /// The default settings.
    pub fn options(&self) -> VizOptions {
        VizOptions::default()
    }

    /// A disabled episode visualiser.
    pub fn episode(&self, _id: &str) -> EpisodeViz {
        EpisodeViz::disabled()
    }

    /// Nothing to flush.
    pub fn flush(&self) -> Result<()> {
        Ok(())
    }
}

/// One episode's visualiser; in this build always disabled.
#[derive(Default)]
pub struct EpisodeViz {
    _private: (),
}

impl EpisodeViz {
    /// A visualiser that logs nothing.
    pub fn disabled() -> Self {
        Self::default()
    }

    /// Always false in this build.
    pub fn is_enabled(&self) -> bool {
        false
    }

    /// Does nothing.
    pub fn begin(&mut self, _header: &EpisodeHeader, _gt: &GroundTruth) -> Result<()> {
        Ok(())
    }

    /// Does nothing.
    pub fn log_step(&mut self, _s: &VizStep<'_>) -> Result<()> {
        Ok(())
    }
}
