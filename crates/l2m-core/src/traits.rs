//! The narrow traits that join the crates.
//!
//! A robot implements [`Environment`]; everything else in l2m (projection,
//! mapping, prediction, goal selection, planning) works through it. The
//! [`Oracle`] is only for metrics and the oracle ablations (OracleStop,
//! GtPath); agents never see it. Per step, an [`Agent`] turns observations
//! into actions; inside the modular agent a [`SemanticSource`] turns one
//! observation into egocentric class evidence ([`SemanticFrame`]), which a
//! learned source makes with a [`Segmenter`] and a [`MapPredictor`]. The
//! implementations live in the crates above (`l2m-agent`, `l2m-ensemble`),
//! so a crate can use or provide any of these without the others.

use glam::Vec2;

use crate::camera::CameraIntrinsics;
use crate::classes::{GoalCategory, NUM_SEMANTIC};
use crate::geometry::Pose2;
use crate::grid::EgoGrid;
use crate::image::{LabelImage, RgbImage, channel_argmax};
use crate::obs::{Action, Observation, StepOutcome};

/// Errors an environment reports.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The requested start pose is not navigable.
    #[error("start pose ({x:.2}, {y:.2}) is not navigable: {reason}")]
    InvalidStart {
        /// East, metres.
        x: f32,
        /// North, metres.
        y: f32,
        /// Why.
        reason: String,
    },
    /// `step` or `observe` called before `reset`, or after STOP.
    #[error("environment is not running: {0}")]
    NotRunning(String),
    /// Any other failure of the sensor or simulator.
    #[error("environment failure: {0}")]
    Other(String),
}

/// A world the agent acts in: a simulator or a robot.
pub trait Environment {
    /// The camera the observations come from.
    fn camera(&self) -> CameraIntrinsics;

    /// Places the agent at `start` and returns the first observation.
    fn reset(&mut self, start: Pose2) -> Result<Observation, EnvError>;

    /// Executes one action.
    fn step(&mut self, action: Action) -> Result<StepOutcome, EnvError>;

    /// Senses at the current pose.
    fn observe(&mut self) -> Result<Observation, EnvError>;

    /// The current pose.
    fn pose(&self) -> Pose2;
}

/// An oracle shared across threads (episode workers, observers).
pub type ArcOracle = std::sync::Arc<dyn Oracle + Send + Sync>;

/// Privileged knowledge of the true scene, for metrics and oracle ablations.
pub trait Oracle {
    /// Geodesic distance (metres) from `p` to the nearest goal view point of
    /// the current episode, or `None` if unreachable.
    fn distance_to_goal(&self, p: Vec2) -> Option<f32>;

    /// Geodesic distance between two points on the true navigable grid.
    fn geodesic(&self, from: Vec2, to: Vec2) -> Option<f32>;

    /// The next action along the true shortest path from `pose` toward `goal`
    /// (GtPath), or `None` if unreachable; `Some(Action::Stop)` once there.
    fn shortest_path_action(&self, pose: &Pose2, goal: Vec2) -> Option<Action>;

    /// The success distance (metres) to a goal view point.
    fn success_distance(&self) -> f32;
}

/// An ObjectNav agent: everything between observations and actions.
pub trait Agent {
    /// Starts an episode from the first observation, for `target`; `seed`
    /// is the episode's seed (derive all randomness from it).
    fn reset(&mut self, obs: &Observation, target: GoalCategory, seed: u64);

    /// The next action for the latest observation.
    fn act(&mut self, obs: &Observation) -> Action;

    /// What the last action did.
    fn notify(&mut self, outcome: &StepOutcome) {
        let _ = outcome;
    }
}

/// Any error behind a trait object: the source of [`ModelError`] and
/// [`SourceError`], kept whole so that callers can walk or downcast it.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// The error of a learned model behind [`Segmenter`] or [`MapPredictor`]:
/// the implementation's own error, boxed (its message and source chain
/// pass through unchanged).
#[derive(Debug, thiserror::Error)]
#[error(transparent)]
pub struct ModelError(#[from] pub BoxError);

impl ModelError {
    /// Wraps any error.
    pub fn new(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self(Box::new(e))
    }

    /// The implementation's error, if it is an `E`; otherwise `self` back.
    pub fn downcast<E: std::error::Error + 'static>(self) -> Result<E, Self> {
        self.0.downcast::<E>().map(|b| *b).map_err(Self)
    }
}

/// RGB -> per-pixel class probabilities.
pub trait Segmenter {
    /// Number of classes (27).
    fn classes(&self) -> usize;
    /// Class probabilities of every pixel, channel-major `[C * H * W]`.
    fn segment(&mut self, rgb: &RgbImage) -> Result<Vec<f32>, ModelError>;
    /// The argmax labels of [`Segmenter::segment`] (first maximum on ties).
    fn segment_labels(&mut self, rgb: &RgbImage) -> Result<LabelImage, ModelError> {
        let p = self.segment(rgb)?;
        let labels = channel_argmax(&p, self.classes());
        Ok(LabelImage::from_vec(rgb.width, rgb.height, 1, labels))
    }
}

/// Per-member class probabilities of one crop.
#[derive(Clone, Debug, PartialEq)]
pub struct MemberProbs {
    /// Crop side G.
    pub size: usize,
    /// Occupancy probabilities per member, `[N][3 * G * G]`.
    pub occ: Vec<Vec<f32>>,
    /// Semantic probabilities per member, `[N][27 * G * G]`.
    pub sem: Vec<Vec<f32>>,
}

crate::avx2_dispatch!(
    /// The per-element mean over `members` and the unbiased variance (zero
    /// for a single member), both summed in `f64`; every member must hold at
    /// least `len` values. The one implementation of the ensemble's first two
    /// moments (`l2m-ensemble`'s statistics and map evaluation use it).
    pub fn member_mean_variance(members: &[Vec<f32>], len: usize) -> (Vec<f32>, Vec<f32>)
        => member_mean_variance_any
);

#[inline(always)]
fn member_mean_variance_any(members: &[Vec<f32>], len: usize) -> (Vec<f32>, Vec<f32>) {
    let n = members.len();
    let mut mean = vec![0.0f32; len];
    let mut variance = vec![0.0f32; len];
    if n == 0 {
        return (mean, variance);
    }
    // Member by member over whole planes, so that the loops vectorise;
    // each cell's sums run in member order, from the first member's value
    // (the mean) and from +0 (the squares, never -0), so the results are
    // those of summing each cell's members with `Iterator::sum`.
    let mut mu: Vec<f64> = members[0][..len].iter().map(|&p| f64::from(p)).collect();
    for m in &members[1..] {
        for (s, &p) in mu.iter_mut().zip(&m[..len]) {
            *s += f64::from(p);
        }
    }
    let nf = n as f64;
    for (s, out) in mu.iter_mut().zip(mean.iter_mut()) {
        *s /= nf;
        *out = *s as f32;
    }
    if n > 1 {
        let mut ss = vec![0.0f64; len];
        for m in members {
            for ((acc, &p), &u) in ss.iter_mut().zip(&m[..len]).zip(&mu) {
                let d = f64::from(p) - u;
                *acc += d * d;
            }
        }
        let dof = (n - 1) as f64;
        for (v, s) in variance.iter_mut().zip(&ss) {
            *v = (s / dof) as f32;
        }
    }
    (mean, variance)
}

/// A map predictor: per-member class probabilities for an egocentric crop.
/// The ensemble statistics over the members (mean, variance, entropy, BALD)
/// are `l2m-ensemble`'s `PredictStats`, provided for every implementation.
pub trait MapPredictor {
    /// Number of members N.
    fn n_members(&self) -> usize;
    /// Runs every member on one crop: `occ` is the accumulated occupancy
    /// `3 * G * G`, `segm` the projected segmentation `27 * G * G`, both
    /// channel-major.
    fn predict_members(
        &mut self,
        occ: &[f32],
        segm: &[f32],
        size: usize,
    ) -> Result<MemberProbs, ModelError>;
}

/// Why a [`SemanticSource`] could not give a frame.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The observation lacks the semantic sensor image the sensor projection needs.
    #[error(
        "step {step}: the observation has no semantic image; the semantic-sensor projection needs the simulator's semantic sensor turned on"
    )]
    MissingSemantic {
        /// The agent step.
        step: usize,
    },
    /// A semantic source returned a frame of the wrong shape.
    #[error(
        "semantic source `{source_name}` returned {field} with {got} values at step {step}; expected {expected} ({classes} x {size} x {size})"
    )]
    FrameShape {
        /// The source's name.
        source_name: String,
        /// `mean` or `variance`.
        field: &'static str,
        /// Its length.
        got: usize,
        /// The expected length.
        expected: usize,
        /// Classes expected.
        classes: usize,
        /// Crop side expected.
        size: usize,
        /// The agent step.
        step: usize,
    },
    /// Projecting the observation (or its segmentation) to the ground failed.
    #[error("projection of the {what} at step {step}: {source}")]
    Projection {
        /// Which projection (`semantic sensor`, `segmentation`).
        what: &'static str,
        /// The agent step.
        step: usize,
        /// The projection's error.
        #[source]
        source: BoxError,
    },
    /// Running a learned model failed, or its input was not what it takes.
    #[error("{what} at step {step}: {source}")]
    Model {
        /// Which model (`segmenter`, `map predictor`).
        what: &'static str,
        /// The agent step.
        step: usize,
        /// The model's error.
        #[source]
        source: BoxError,
    },
}

/// What a [`SemanticSource`] sees at one step.
#[derive(Clone, Copy, Debug)]
pub struct SemanticInput<'a> {
    /// The observation (RGB, depth in metres, semantic labels if the sensor is on, pose).
    pub obs: &'a Observation,
    /// The camera of the depth image.
    pub camera: &'a CameraIntrinsics,
    /// The accumulated occupancy re-cut into the current ego frame
    /// (`3 x 64 x 64`, reference section 5.6 step 3), when the source asked
    /// for it.
    pub occupancy_input: Option<&'a [f32]>,
    /// The agent step (0 at the first observation).
    pub step: usize,
}

/// One frame of semantic evidence in the egocentric crop frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SemanticFrame {
    /// Geometry of the crop (64 x 64 at 0.1 m for the reference).
    pub grid: EgoGrid,
    /// Class distribution, `27 x G x G` channel-major.
    pub mean: Vec<f32>,
    /// Per-class variance, `27 x G x G`, if the source has one (an ensemble).
    pub variance: Option<Vec<f32>>,
    /// The predicted occupancy probabilities `3 x G x G` (a learned
    /// predictor's first stage), if any.
    pub occupancy: Option<Vec<f32>>,
    /// The image segmentation the frame was projected from (learned
    /// segmenter labels), if any.
    pub segmentation: Option<LabelImage>,
    /// The projected segmentation `s_t` (`27 x G x G`) the predictor got, if any.
    pub projected_segmentation: Option<Vec<f32>>,
    /// Every ensemble member's semantic probabilities (`[N][27 x G x G]`),
    /// empty for sources without members.
    pub members: Vec<Vec<f32>>,
}

impl SemanticFrame {
    /// Checks the buffer lengths against `27 x G x G`.
    pub fn validate(&self, source_name: &str, step: usize) -> Result<(), SourceError> {
        let g = self.grid.size;
        let expected = NUM_SEMANTIC * g * g;
        let check = |field: &'static str, got: usize| {
            if got == expected {
                Ok(())
            } else {
                Err(SourceError::FrameShape {
                    source_name: source_name.to_string(),
                    field,
                    got,
                    expected,
                    classes: NUM_SEMANTIC,
                    size: g,
                    step,
                })
            }
        };
        check("mean", self.mean.len())?;
        if let Some(v) = &self.variance {
            check("variance", v.len())?;
        }
        Ok(())
    }
}

/// A per-frame semantic map source: the semantic-sensor projection, or a
/// learned predictor (the L2M segmenter and ensemble, `l2m-ensemble`'s
/// `LearnedSource`).
pub trait SemanticSource {
    /// A short name for messages and tables.
    fn name(&self) -> &str;

    /// Starts an episode; `seed` is the episode's seed (derive any randomness from it).
    fn reset(&mut self, seed: u64) {
        let _ = seed;
    }

    /// True if [`SemanticInput::occupancy_input`] should be filled (it costs
    /// one 3-channel re-cut of the global map per step).
    fn wants_occupancy_input(&self) -> bool {
        false
    }

    /// The semantic evidence of one observation.
    fn frame(&mut self, input: &SemanticInput<'_>) -> Result<SemanticFrame, SourceError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn member_moments_equal_the_per_cell_sums() {
        // The definition, cell by cell: mean and unbiased variance in f64.
        let mut rng = crate::Rng::new(7);
        for n in 1..=5 {
            let len = 97;
            let members: Vec<Vec<f32>> = (0..n)
                .map(|_| (0..len + 3).map(|_| rng.f32()).collect())
                .collect();
            let (mean, var) = member_mean_variance(&members, len);
            for j in 0..len {
                let mu = members.iter().map(|m| m[j] as f64).sum::<f64>() / n as f64;
                assert_eq!(
                    mean[j].to_bits(),
                    (mu as f32).to_bits(),
                    "mean, n {n}, cell {j}"
                );
                let want = if n > 1 {
                    let ss: f64 = members.iter().map(|m| (m[j] as f64 - mu).powi(2)).sum();
                    (ss / (n - 1) as f64) as f32
                } else {
                    0.0
                };
                assert_eq!(
                    var[j].to_bits(),
                    want.to_bits(),
                    "variance, n {n}, cell {j}"
                );
            }
        }
    }

    #[test]
    fn frame_shape_errors_name_the_field() {
        let f = SemanticFrame {
            grid: EgoGrid::new(4, 0.1),
            mean: vec![0.0; NUM_SEMANTIC * 16],
            variance: Some(vec![0.0; 5]),
            occupancy: None,
            segmentation: None,
            projected_segmentation: None,
            members: Vec::new(),
        };
        let e = f.validate("ens", 3).unwrap_err().to_string();
        assert!(e.contains("`ens` returned variance with 5 values"), "{e}");
        assert!(e.contains("expected 432 (27 x 4 x 4)"), "{e}");
    }

    #[derive(Debug, thiserror::Error)]
    #[error("inner failure")]
    struct Inner;

    #[test]
    fn model_errors_keep_and_give_back_their_source() {
        let e = ModelError::new(Inner);
        assert_eq!(e.to_string(), "inner failure");
        assert!(e.downcast::<Inner>().is_ok());
        let e = ModelError::new(std::io::Error::other("disk"));
        assert!(e.downcast::<Inner>().is_err());
    }
}
