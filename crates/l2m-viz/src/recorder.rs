//! The rerun side: [`Recorder`] (one recording: a file, a live viewer, or
//! memory for tests) and [`EpisodeViz`] (one episode's entities under
//! `episode/<id>/`). Both have a disabled form that holds nothing and does
//! nothing: no allocation, no image conversion, no SDK call.
//!
//! The rerun SDK is compiled in only with the crate's `rerun` feature
//! (module `live`). Without it the same types exist but every recorder is
//! disabled: opening one fails with [`VizError::NoRerun`], which says how
//! to get a build that has it, so nothing is ever silently not recorded.
//!
//! The entity tree is documented in `docs/formats.md` ("Rerun recordings");
//! the paths are built by [`paths`].

use l2m_record::Array;

use crate::error::{Result, VizError};

#[cfg(feature = "rerun")]
pub(crate) mod live;
#[cfg(feature = "rerun")]
pub use live::{EpisodeViz, MemoryLog, Recorder};
#[cfg(not(feature = "rerun"))]
mod off;
#[cfg(not(feature = "rerun"))]
pub use off::{EpisodeViz, MemoryLog, Recorder};

/// What a recording holds at one entity path.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct EntityInfo {
    /// Component identifiers logged there (`Image:buffer`, ...).
    pub components: std::collections::BTreeSet<String>,
    /// The `step` values it was logged at.
    pub steps: std::collections::BTreeSet<i64>,
    /// True if anything there was logged statically.
    pub is_static: bool,
}

/// True if this build has the rerun SDK (the crate's `rerun` feature).
pub const HAS_RERUN: bool = cfg!(feature = "rerun");

/// The default gRPC address of a local rerun viewer.
pub const DEFAULT_CONNECT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// The rerun application id of every l2m recording.
pub const APPLICATION_ID: &str = "l2m";
/// The timeline every per-step entity is logged on (the episode step).
pub const STEP_TIMELINE: &str = "step";

/// Entity paths (relative to an episode's prefix `episode/<id>`).
pub mod paths {
    /// The camera: `Transform3D` (pose in the world, z up) and `Pinhole`.
    pub const CAMERA: &str = "camera";
    /// RGB under the pinhole.
    pub const RGB: &str = "camera/rgb";
    /// Planar depth in metres under the pinhole (back-projected by the viewer).
    pub const DEPTH: &str = "camera/depth";
    /// Ground-truth image labels under the pinhole (ground truth on).
    pub const LABELS: &str = "camera/labels";
    /// The learned segmenter's labels (its own resolution, so not under the pinhole).
    pub const SEGMENTATION: &str = "segmentation";
    /// Egocentric accumulated occupancy input `p_t` (argmax, 3 classes).
    pub const EGO_OCCUPANCY_INPUT: &str = "ego/occupancy_input";
    /// Egocentric predicted occupancy (argmax, 3 classes).
    pub const EGO_OCCUPANCY: &str = "ego/occupancy";
    /// Egocentric predicted semantics (argmax, 27 classes).
    pub const EGO_SEMANTIC: &str = "ego/semantic";
    /// Global semantic map (argmax, 27 classes), in map cells.
    pub const MAP_SEMANTIC: &str = "map/semantic";
    /// Global occupancy (argmax, 3 classes).
    pub const MAP_OCCUPANCY: &str = "map/occupancy";
    /// Probability of the target class.
    pub const MAP_TARGET_PROBABILITY: &str = "map/target_probability";
    /// Uncertainty of the target class.
    pub const MAP_TARGET_UNCERTAINTY: &str = "map/target_uncertainty";
    /// Explored mask (0 / 255).
    pub const MAP_EXPLORED: &str = "map/explored";
    /// The agent: a point at its cell and an arrow along its heading.
    pub const MAP_AGENT: &str = "map/agent";
    /// The agent's trajectory so far (line strip of cells).
    pub const MAP_TRAJECTORY: &str = "map/trajectory";
    /// The current long-term goal.
    pub const MAP_GOAL: &str = "map/goal";
    /// The local policy's planned path.
    pub const MAP_PATH: &str = "map/path";
    /// Ground-truth goal view points over the predictions (ground truth on, static).
    pub const MAP_VIEW_POINTS: &str = "map/gt_view_points";
    /// Ground-truth top-down semantics in the map frame (ground truth on, static).
    pub const GT_SEMANTIC: &str = "gt/semantic";
    /// Ground-truth goal view points beside it (ground truth on, static).
    pub const GT_VIEW_POINTS: &str = "gt/view_points";
    /// The action taken (text log).
    pub const ACTION: &str = "events/action";
    /// The stop event (text log, at the step the agent stopped).
    pub const STOP: &str = "events/stop";
    /// Geodesic distance to the goal, metres.
    pub const DISTANCE_TO_GOAL: &str = "metrics/distance_to_goal";
    /// Mean entropy of the semantic map over explored cells, nats.
    pub const MAP_ENTROPY: &str = "metrics/map_entropy";
}

/// Settings of a recording.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VizOptions {
    /// Log ground truth (top-down semantics, goal view points, image labels)
    /// beside the predictions.
    pub ground_truth: bool,
}

/// Where a recording goes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Sink {
    /// An `.rrd` file.
    File(std::path::PathBuf),
    /// A running viewer; `None` is the default address
    /// (`rerun+http://127.0.0.1:9876/proxy`).
    Connect(Option<String>),
}

impl Sink {
    /// The gRPC URL for `--connect ADDR`: `host:port` becomes
    /// `rerun+http://host:port/proxy`; a full `rerun+http://...` URL is kept.
    pub fn connect_url(addr: Option<&str>) -> String {
        match addr {
            None => DEFAULT_CONNECT_URL.to_string(),
            Some(a) if a.contains("://") => a.to_string(),
            Some(a) => format!("rerun+http://{a}/proxy"),
        }
    }
}

/// `id` with every character other than ASCII letters, digits, `_` and `-`
/// replaced by `_`: safe in an entity path and in a file name.
pub fn safe_id(id: &str) -> String {
    id.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// `episode/<id>` with the id made safe for an entity path ([`safe_id`]).
pub fn episode_prefix(id: &str) -> String {
    format!("episode/{}", safe_id(id))
}

/// Per-cell argmax of a `[C, H, W]` array (or the rounded values of a
/// `[1, H, W]` index map), as u8 labels with `(width, height)`.
pub fn labels_of(a: &Array<f32>) -> Result<(Vec<u8>, usize, usize)> {
    let s = a.shape();
    if s.len() != 3 || s[0] == 0 {
        return Err(VizError::Shape {
            what: "map".into(),
            expected: "[C, H, W] with C >= 1".into(),
            found: format!("{s:?}"),
        });
    }
    let (c, h, w) = (s[0], s[1], s[2]);
    let plane = h * w;
    let d = a.data();
    let out = if c == 1 {
        d.iter()
            .map(|&v| v.round().clamp(0.0, 255.0) as u8)
            .collect()
    } else {
        (0..plane)
            .map(|i| {
                let mut best = 0usize;
                let mut bv = d[i];
                for k in 1..c {
                    let v = d[k * plane + i];
                    if v > bv {
                        bv = v;
                        best = k;
                    }
                }
                best as u8
            })
            .collect()
    };
    Ok((out, w, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A build without rerun never records silently: every way of opening
    /// a recording fails and says how to get rerun, and no file appears.
    #[cfg(not(feature = "rerun"))]
    #[test]
    fn without_rerun_opening_a_recording_is_a_clear_error() {
        let dir = std::env::temp_dir().join(format!("l2m-viz-no-rerun-{}", std::process::id()));
        let file = dir.join("x.rrd");
        let opts = VizOptions::default();
        for e in [
            Recorder::save(&file, "t", opts).err(),
            Recorder::open(&Sink::Connect(None), "t", opts).err(),
            Recorder::memory("t", opts).err(),
        ] {
            let e = e.expect("refused").to_string();
            assert!(
                e.contains("built without rerun") && e.contains("--features rerun"),
                "{e}"
            );
        }
        assert!(!file.exists());
        let r = Recorder::disabled();
        assert!(!r.is_enabled() && !r.episode("a").is_enabled());
    }

    #[test]
    fn argmax_and_index_maps() {
        let a = Array::new(vec![3, 1, 2], vec![0.1, 0.9, 0.8, 0.05, 0.1, 0.05]).unwrap();
        assert_eq!(labels_of(&a).unwrap(), (vec![1, 0], 2, 1));
        let b = Array::new(vec![1, 1, 3], vec![4.0, 26.0, 0.2]).unwrap();
        assert_eq!(labels_of(&b).unwrap().0, vec![4, 26, 0]);
        assert!(labels_of(&Array::new(vec![4], vec![0.0; 4]).unwrap()).is_err());
    }

    #[test]
    fn prefixes_and_urls() {
        assert_eq!(episode_prefix("val_3"), "episode/val_3");
        assert_eq!(episode_prefix("a b/c"), "episode/a_b_c");
        assert_eq!(
            Sink::connect_url(Some("10.0.0.2:9000")),
            "rerun+http://10.0.0.2:9000/proxy"
        );
        assert_eq!(Sink::connect_url(None), "rerun+http://127.0.0.1:9876/proxy");
    }
}
