//! The episode loop and parallel execution of many episodes.
//!
//! # Step budget
//!
//! [`RunConfig::max_steps`] bounds the number of **actions** executed in an
//! episode, STOP included (habitat's `max_episode_steps`, the paper's "500
//! steps"). The published code ends the episode at the 500th observation, so
//! it executes at most 499 actions; set `max_steps = 499`
//! ([`RunConfig::REFERENCE_MAX_STEPS`]) for that parity.
//!
//! # One episode
//!
//! `reset` gives observation 0. Each step: if OracleStop is on and the true
//! distance to the goal is within the success distance, STOP is called;
//! otherwise the agent chooses an action from the latest observation. STOP
//! is sent to the environment and ends the episode; any other action is
//! executed, its straight-line displacement is added to the path length,
//! the agent is told the outcome, and the next observation is taken (not
//! after the last allowed action). Metrics are computed once at the end.

use l2m_core::{Action, EnvError, Environment, GoalCategory, Oracle, Pose2, Rng};
use serde::{Deserialize, Serialize};

use crate::metrics::{EpisodeRecord, SuccessRule};

/// Errors of the runner.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Writing an output file failed.
    #[error(transparent)]
    Write(#[from] l2m_core::fsio::WriteError),
    /// The environment failed.
    #[error("episode {id}: environment error: {source}")]
    Env {
        /// Episode id.
        id: String,
        /// The environment's error.
        #[source]
        source: EnvError,
    },
    /// The oracle has no geodesic distance to the goal from a position.
    #[error("episode {id}: no geodesic path to the goal from ({x:.2}, {y:.2}) at {when}")]
    NoDistance {
        /// Episode id.
        id: String,
        /// East, metres.
        x: f32,
        /// North, metres.
        y: f32,
        /// `reset` or `end`.
        when: &'static str,
    },
    /// The episode could not be set up (the factory's error).
    #[error("episode {id}: setup failed: {message}")]
    Setup {
        /// Episode id.
        id: String,
        /// What failed.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A JSON line could not be parsed or written.
    #[error("{path}:{line}: invalid episode record: {message}")]
    Json {
        /// The file.
        path: String,
        /// 1-based line (0 when writing).
        line: usize,
        /// The parser's message.
        message: String,
    },
    /// An invalid configuration value.
    #[error("invalid run config: {0}")]
    Config(String),
    /// A run folder cannot be resumed or merged.
    #[error("run folder {path}: {detail}")]
    Folder {
        /// The folder (or its file).
        path: String,
        /// What is wrong and what to do.
        detail: String,
    },
}

/// One ObjectNav episode to run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSpec {
    /// Unique episode id (also seeds the episode's randomness).
    pub id: String,
    /// Scene id.
    pub scene: String,
    /// Target category.
    pub category: GoalCategory,
    /// Difficulty split (`easy`, `hard`, ...).
    pub difficulty: String,
    /// Start pose.
    pub start: Pose2,
    /// The episode file's stored geodesic distance (`info.geodesic_distance`).
    pub geodesic_distance: f32,
}

/// Where SPL's `d0` comes from (Q9).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum D0Source {
    /// The oracle's geodesic distance at reset (habitat).
    #[default]
    Reset,
    /// The episode's stored distance (the published code).
    Stored,
}

/// Runner settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Maximum actions per episode, STOP included (500).
    pub max_steps: usize,
    /// Success distance to a goal view point, metres; `None` takes the
    /// oracle's [`Oracle::success_distance`] (0.1 m by default).
    pub success_distance: Option<f32>,
    /// Success rule (habitat by default; the published rule as an option).
    pub success_rule: SuccessRule,
    /// Stop the agent once the true distance is within the success distance.
    pub oracle_stop: bool,
    /// Source of `d0`.
    pub d0_source: D0Source,
    /// Warn when the reset distance and the stored one differ by more (m).
    pub d0_tolerance: f32,
    /// Base seed; each episode's seed is derived from it and the episode id.
    pub seed: u64,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            max_steps: 500,
            success_distance: None,
            success_rule: SuccessRule::default(),
            oracle_stop: false,
            d0_source: D0Source::Reset,
            d0_tolerance: 0.01,
            seed: 0,
        }
    }
}

impl RunConfig {
    /// The published code's budget: 499 actions (it ends at the 500th observation).
    pub const REFERENCE_MAX_STEPS: usize = 499;

    /// Checks the settings.
    pub fn validate(&self) -> Result<(), RunError> {
        if self.max_steps == 0 {
            return Err(RunError::Config(
                "max_steps must be at least 1, got 0".into(),
            ));
        }
        if let Some(d) = self.success_distance
            && !(d.is_finite() && d > 0.0)
        {
            return Err(RunError::Config(format!(
                "success_distance must be a positive number of metres, got {d}"
            )));
        }
        if !(self.d0_tolerance.is_finite() && self.d0_tolerance >= 0.0) {
            return Err(RunError::Config(format!(
                "d0_tolerance must be a non-negative number of metres, got {}",
                self.d0_tolerance
            )));
        }
        Ok(())
    }
}

pub use l2m_core::Agent;

/// The seed of episode `id` under base seed `seed`: a stream of
/// [`Rng::derive`] keyed by the FNV-1a hash of the id, so it depends only
/// on `(seed, id)`, not on the order or thread of execution.
pub fn episode_seed(seed: u64, id: &str) -> u64 {
    Rng::derive(seed, l2m_core::hash::fnv1a(id.as_bytes())).next_u64()
}

/// Runs one episode to the end and scores it.
pub fn run_episode(
    env: &mut dyn Environment,
    oracle: &dyn Oracle,
    agent: &mut dyn Agent,
    spec: &EpisodeSpec,
    cfg: &RunConfig,
) -> Result<EpisodeRecord, RunError> {
    cfg.validate()?;
    let env_err = |source| RunError::Env {
        id: spec.id.clone(),
        source,
    };
    let mut obs = env.reset(spec.start).map_err(env_err)?;
    let start = env.pose();
    let d0_reset =
        oracle
            .distance_to_goal(start.position())
            .ok_or_else(|| RunError::NoDistance {
                id: spec.id.clone(),
                x: start.x,
                y: start.y,
                when: "reset",
            })?;
    let mut warnings = Vec::new();
    if (d0_reset - spec.geodesic_distance).abs() > cfg.d0_tolerance {
        warnings.push(format!(
            "geodesic distance at reset {d0_reset:.3} m differs from the stored {:.3} m by more than {:.3} m",
            spec.geodesic_distance, cfg.d0_tolerance
        ));
    }
    let d0 = match cfg.d0_source {
        D0Source::Reset => d0_reset,
        D0Source::Stored => spec.geodesic_distance,
    };
    let success_distance = cfg
        .success_distance
        .unwrap_or_else(|| oracle.success_distance());
    agent.reset(&obs, spec.category, episode_seed(cfg.seed, &spec.id));

    let mut pose = start;
    let mut path_length = 0.0f64;
    let (mut steps, mut collisions, mut stop_called) = (0usize, 0usize, false);
    while steps < cfg.max_steps {
        let oracle_says_stop = cfg.oracle_stop
            && oracle
                .distance_to_goal(pose.position())
                .is_some_and(|d| d <= success_distance);
        let action = if oracle_says_stop {
            Action::Stop
        } else {
            agent.act(&obs)
        };
        steps += 1;
        let outcome = env.step(action).map_err(env_err)?;
        if action == Action::Stop || outcome.stopped {
            stop_called = true;
            break;
        }
        path_length += pose.position().distance(outcome.pose.position()) as f64;
        collisions += outcome.collided as usize;
        pose = outcome.pose;
        agent.notify(&outcome);
        if steps < cfg.max_steps {
            obs = env.observe().map_err(env_err)?;
        }
    }
    let dts = oracle
        .distance_to_goal(pose.position())
        .ok_or_else(|| RunError::NoDistance {
            id: spec.id.clone(),
            x: pose.x,
            y: pose.y,
            when: "end",
        })?;
    let mut record = EpisodeRecord::from_episode(
        spec.id.clone(),
        spec.category,
        spec.difficulty.clone(),
        &cfg.success_rule,
        success_distance as f64,
        stop_called,
        dts as f64,
        d0 as f64,
        path_length,
        steps,
        collisions,
    );
    record.scene = spec.scene.clone();
    record.warnings = warnings;
    Ok(record)
}

/// What one episode runs with, built per episode by the caller's factory.
pub struct EpisodeParts<'a> {
    /// The environment.
    pub env: Box<dyn Environment + 'a>,
    /// The oracle for metrics (and OracleStop).
    pub oracle: Box<dyn Oracle + 'a>,
    /// The agent.
    pub agent: Box<dyn Agent + 'a>,
}

/// Runs `specs` on up to `threads` worker threads
/// ([`l2m_core::pool::run_ordered`]) and returns the results in episode
/// order. Each episode is built by `build`
/// on the worker that runs it and seeded from `(cfg.seed, id)` only, so the
/// results are identical to a serial run (`threads = 1`) whatever the
/// thread count. `progress(done, total, result)` is called for each
/// episode in episode order, on the calling thread.
pub fn run_episodes<'a, F, P>(
    specs: &[EpisodeSpec],
    cfg: &RunConfig,
    threads: usize,
    build: F,
    progress: P,
) -> Vec<Result<EpisodeRecord, RunError>>
where
    F: Fn(&EpisodeSpec) -> Result<EpisodeParts<'a>, RunError> + Sync,
    P: Fn(usize, usize, &Result<EpisodeRecord, RunError>) + Sync,
{
    let total = specs.len();
    let mut out = Vec::with_capacity(total);
    let workers = vec![(); threads.clamp(1, total.max(1))];
    let run = |_: &mut (), i: usize| {
        let spec = &specs[i];
        build(spec).and_then(|mut parts| {
            run_episode(
                parts.env.as_mut(),
                parts.oracle.as_ref(),
                parts.agent.as_mut(),
                spec,
                cfg,
            )
        })
    };
    let delivered = l2m_core::pool::run_ordered(total, workers, run, |i, result| {
        progress(i + 1, total, &result);
        out.push(result);
        Ok::<_, std::convert::Infallible>(())
    });
    match delivered {
        Ok(_) => out,
        Err(never) => match never {},
    }
}
