//! Replay of an episode recording (`l2m.episode` MCAP written by
//! `l2m eval --record`) into a rerun recording, without running any model:
//! the same [`EpisodeViz`](crate::EpisodeViz) calls as the live run, fed
//! from the file.

use std::path::Path;

use l2m_record::{EpisodeReader, RecordedStep};

use crate::error::{Result, VizError};
use crate::frame::{EpisodeHeader, GroundTruth, MapSet, StepExtra, VizStep, maps};
use crate::recorder::Recorder;

/// What a replay went through.
#[derive(Clone, Debug, PartialEq)]
pub struct Replayed {
    /// The episode header of the recording.
    pub header: EpisodeHeader,
    /// Steps replayed.
    pub steps: u64,
    /// Steps that had map snapshots.
    pub snapshot_steps: u64,
}

/// The episode header stored in a recording's `params`, with an error
/// naming the file and the fields expected when it is not there.
pub fn header_of(reader: &EpisodeReader, path: &Path) -> Result<EpisodeHeader> {
    let params = &reader.info().meta.params;
    serde_json::from_value(params.clone()).map_err(|e| VizError::Content {
        path: path.to_path_buf(),
        detail: format!(
            "the recording's `params` are not an l2m eval episode header \
             (expected episode_id, scene, target, target_index, camera, start, map_size, map_cell): {e}"
        ),
    })
}

/// The step extras of a recorded step, with an error naming the file.
pub fn extra_of(step: &RecordedStep, path: &Path) -> Result<StepExtra> {
    StepExtra::from_json(&step.record.extra).map_err(|e| VizError::Content {
        path: path.to_path_buf(),
        detail: format!(
            "step {}: `extra` is not l2m step extras (agent_cell, path, distance_to_goal, map_entropy): {e}",
            step.record.step
        ),
    })
}

/// Opens `path` as an episode recording.
pub fn open(path: &Path) -> Result<EpisodeReader> {
    Ok(EpisodeReader::open(path)?)
}

/// Logs the recording at `path` into `rec` (under `episode/<id>/`, on the
/// `step` timeline) and returns what it replayed.
pub fn replay_to_rerun(path: &Path, rec: &Recorder) -> Result<Replayed> {
    let mut reader = open(path)?;
    let header = header_of(&reader, path)?;
    let mut viz = rec.episode(&header.episode_id);
    let mut steps = 0u64;
    let mut snapshot_steps = 0u64;
    let mut begun = false;
    for s in reader.steps()? {
        let mut s = s?;
        let gt_semantic = s.maps.remove(maps::GT_SEMANTIC);
        if !begun {
            let gt = GroundTruth {
                semantic: gt_semantic,
                view_points: header.gt_view_points.clone(),
            };
            viz.begin(&header, &gt)?;
            begun = true;
        }
        let extra = extra_of(&s, path)?;
        let m: &MapSet = &s.maps;
        if !m.is_empty() {
            snapshot_steps += 1;
        }
        viz.log_step(&VizStep {
            record: &s.record,
            extra: &extra,
            rgb: &s.rgb,
            depth: &s.depth,
            labels: s.semantic.as_ref(),
            maps: m,
        })?;
        steps += 1;
    }
    if !begun {
        viz.begin(
            &header,
            &GroundTruth {
                semantic: None,
                view_points: header.gt_view_points.clone(),
            },
        )?;
    }
    Ok(Replayed {
        header,
        steps,
        snapshot_steps,
    })
}
