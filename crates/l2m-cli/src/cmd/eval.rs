//! `l2m eval`: run ObjectNav agents over validation episodes: L2M's
//! uncertainty-aware goal policies (UpperBound, LowerBound, Mixed, Mean) on
//! the learned map (segmenter + ensemble, Bayes-fused), and the classical
//! baselines (random walk, frontier exploration) on the learned map
//! (L2M-Offline-FBE with the Offline ensemble) or the semantic-sensor map.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use l2m_agent::{
    ArcOracle, GoalKind, MapAgentConfig, SemanticMode, SemanticSource, SensorMapAgent,
    SensorProjection, SharedOracle,
};
use l2m_core::CameraIntrinsics;
use l2m_policy::{Strategy, UncertaintyGoalConfig};
use l2m_runner::runlog::{RunFolder, RunManifest};
use l2m_runner::{
    EpisodeParts, EpisodeRecord, EpisodeSpec, RunConfig, RunError, run_episodes, summarize,
    summary_markdown,
};
use l2m_world::Scene;
use l2m_world::agent::AgentConfig;
use l2m_world::env::SimEnv;
use l2m_world::episodes::{EpisodeSet, EpisodeTask};
use l2m_world::nav::{NAV_CELL, NavGrid, SceneOracle};
use l2m_world::sets::{Split, generate_scene, parse_scene_name};

use crate::cmd::viz::{EpisodeHooks, VizArgs};
use crate::data;

/// The goal policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Policy {
    /// L2M: argmax of mu + a1 * sigma on the target class (a1 = 0.1).
    UpperBound,
    /// L2M: argmax of mu - a1 * sigma.
    LowerBound,
    /// L2M: argmax of mu + sgn(a2 - mu) * a1 * sigma (a2 = 0.75).
    Mixed,
    /// L2M: argmax of mu.
    Mean,
    /// The random walk: uniformly random FORWARD / LEFT / RIGHT.
    Random,
    /// Frontier exploration with the grid planner (FBE).
    Frontier,
}

impl Policy {
    /// The L2M strategy, for the four uncertainty-aware policies.
    pub fn strategy(self) -> Option<Strategy> {
        match self {
            Policy::UpperBound => Some(Strategy::UpperBound),
            Policy::LowerBound => Some(Strategy::LowerBound),
            Policy::Mixed => Some(Strategy::Mixed),
            Policy::Mean => Some(Strategy::Mean),
            Policy::Random | Policy::Frontier => None,
        }
    }

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Policy::UpperBound => "upper-bound",
            Policy::LowerBound => "lower-bound",
            Policy::Mixed => "mixed",
            Policy::Mean => "mean",
            Policy::Random => "random",
            Policy::Frontier => "frontier",
        }
    }
}

/// The semantic map the agent decides on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MapKind {
    /// L2M: the learned segmenter + ensemble predictions, Bayes-accumulated,
    /// with the accumulated ensemble variance as uncertainty.
    Learned,
    /// Multi-view Sem. Sensor Proj.: the projected semantic sensor, Bayes-accumulated.
    Sensor,
    /// Sem. Sensor Proj.: the current frame's projection only.
    SensorSingle,
}

/// Where the learned models come from.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ModelArgs {
    /// Ensemble directory (`ensemble.json`); default: the bundled Active
    /// ensemble (datasets/models/small/active).
    #[arg(long)]
    pub predictor: Option<PathBuf>,
    /// Segmenter directory (`segmenter.json`); default: the bundled one
    /// (datasets/models/small/segmenter).
    #[arg(long)]
    pub segmenter: Option<PathBuf>,
    /// Name of the ensemble in method labels (`Active` gives
    /// `L2M-Active-UpperBound`); default: from the ensemble's manifest or
    /// folder name.
    #[arg(long)]
    pub label: Option<String>,
}

/// Resolved learned-model locations.
#[derive(Clone, Debug, PartialEq)]
pub struct Models {
    /// Ensemble directory.
    pub predictor: PathBuf,
    /// Segmenter directory.
    pub segmenter: PathBuf,
    /// Ensemble name for labels (`Offline`, `Active`, ...).
    pub label: String,
}

impl ModelArgs {
    /// The directories to load, checked to exist.
    pub fn resolve(&self) -> Result<Models> {
        let predictor = self
            .predictor
            .clone()
            .unwrap_or_else(|| data::bundled_ensemble_dir("active"));
        let segmenter = self
            .segmenter
            .clone()
            .unwrap_or_else(data::default_segmenter_dir);
        data::require_model_dir(&predictor, "ensemble.json", "--predictor")?;
        data::require_model_dir(&segmenter, "segmenter.json", "--segmenter")?;
        let label = match &self.label {
            Some(l) => l.clone(),
            None => ensemble_label(&predictor),
        };
        Ok(Models {
            predictor,
            segmenter,
            label,
        })
    }
}

/// `Offline`, `Active`, ... from an ensemble folder's name (`offline` ->
/// `Offline`; other names are kept as they are).
pub fn ensemble_label(dir: &Path) -> String {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "Ensemble".into());
    match name.as_str() {
        "offline" => "Offline".into(),
        "active" => "Active".into(),
        "entropy" => "Entropy".into(),
        "bald" => "BALD".into(),
        _ => name,
    }
}

/// Run a classical baseline over ObjectNav episodes and write
/// `episodes.jsonl` and `summary.md`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    noise: crate::noise_args::NoiseArgs,
    /// Goal policy: upper-bound, lower-bound, mixed, mean (L2M), random
    /// (random actions) or frontier (frontier exploration + grid planner).
    #[arg(long, value_enum, default_value = "upper-bound")]
    policy: Policy,
    /// Semantic map: learned (L2M; the default for the four L2M policies),
    /// sensor (multi-view; the default for random and frontier) or
    /// sensor-single (single view).
    #[arg(long, value_enum)]
    map: Option<MapKind>,
    #[command(flatten)]
    models: ModelArgs,
    /// Episode file (habitat ObjectNav JSON, .json or .json.gz); default:
    /// the default validation episodes (datasets/episodes/val.json.gz, or
    /// generated from their seed).
    #[arg(long)]
    episodes: Option<PathBuf>,
    /// Folder with the scene files the episodes name (default:
    /// datasets/scenes/<split>, or the seeded default houses).
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// Run only N episodes, evenly spaced over the file (keeps the category
    /// and difficulty mix).
    #[arg(long)]
    limit: Option<usize>,
    /// Stop the agent as soon as it is within the success distance (oracle);
    /// replaces the agent's own stop rule.
    #[arg(long)]
    oracle_stop: bool,
    /// The stop rule's distance (metres): the agent stops when a cell whose
    /// target probability reaches the threshold lies within it. The default
    /// is this benchmark's 1.0 m (`l2m_policy::BENCHMARK_STOP_DISTANCE_M`);
    /// the reference code uses 0.5 m.
    #[arg(long, default_value_t = l2m_policy::BENCHMARK_STOP_DISTANCE_M)]
    stop_distance: f32,
    /// The stop rule's target-probability threshold (reference 0.75).
    #[arg(long, default_value_t = l2m_policy::StopRule::default().threshold)]
    stop_threshold: f32,
    /// Which cells the four L2M policies may choose as goals: `predicted`
    /// (default: cells not yet explored by depth that a prediction has
    /// covered; explored cells excluded), `unexplored` (every cell not
    /// explored by depth), `observed-or-predicted` (the paper's "observed or
    /// hallucinated" regions: the explored cells compete too),
    /// `unexplored-zeroed` (the published code: explored cells score 0) or
    /// `all`.
    #[arg(long, default_value_t = l2m_policy::Candidates::default())]
    candidates: l2m_policy::Candidates,
    /// Frontier policy: head for the nearest reachable cell of target
    /// probability >= 0.75 before any frontier (`true` or `false`). Default:
    /// on for the sensor maps, off for the learned map, where frontiers
    /// alone pick the goals as in the paper's L2M-Offline-FBE (with it on,
    /// the method is named `... + TargetFirst`).
    #[arg(long)]
    frontier_target_first: Option<bool>,
    /// Follow the true shortest path to each chosen goal (oracle).
    #[arg(long)]
    gt_path: bool,
    /// Episodes run in parallel (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Output folder (default: out/eval-<policy>[-<map>][-gt-path][-oracle-stop]).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Base seed of the episodes' randomness.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Actions per episode, STOP included.
    #[arg(long, default_value_t = 500)]
    max_steps: usize,
    #[command(flatten)]
    viz: VizArgs,
    /// Write one episode recording per episode into DIR
    /// (`<index:04>_<episode id>.mcap`, profile `l2m.episode`): observations,
    /// actions, poses, goals, stop decisions, map snapshots and the episode
    /// record (docs/formats.md).
    #[arg(long, value_name = "DIR")]
    record: Option<PathBuf>,
    /// Map snapshots in the recordings every N steps from step 0, and at the
    /// final step (0: only the final step).
    #[arg(long, default_value_t = 10)]
    snapshot_interval: u32,
    /// Run only shard i of n (episode k of the run when k mod n = i); `l2m
    /// merge` joins the n shard folders into the unsharded run's.
    #[arg(long, default_value = "0/1")]
    shard: l2m_record::Shard,
    /// Replace the records of another run found in `--out` instead of
    /// refusing (a run with the same settings resumes instead).
    #[arg(long)]
    fresh: bool,
}

/// A scene with its navigable grid (built once, cloned per episode).
pub struct SceneData {
    /// The scene.
    pub scene: Scene,
    /// Its navigable grid at the navigation cell size.
    pub nav: NavGrid,
}

/// `n` worker threads, or every available core for 0.
pub fn resolve_threads(n: usize) -> usize {
    if n == 0 {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    } else {
        n
    }
}

/// The episodes of `file` (default: the validation set) as world-frame
/// tasks, `limit` of them evenly spaced over the file when given, and the
/// number of episodes in the file.
pub fn load_tasks(file: Option<&Path>, limit: Option<usize>) -> Result<(Vec<EpisodeTask>, usize)> {
    if limit == Some(0) {
        bail!("--limit 0 would run no episode; give at least 1 (or leave it out for all)");
    }
    let set: EpisodeSet = data::load_episodes(Split::Val, file)?;
    if set.episodes.is_empty() {
        bail!("the episode set is empty");
    }
    let tasks = spaced_indices(set.episodes.len(), limit)
        .into_iter()
        .map(|i| {
            set.task(&set.episodes[i])
                .with_context(|| format!("episode {}", set.episodes[i].episode_id))
        })
        .collect::<Result<_>>()?;
    Ok((tasks, set.episodes.len()))
}

/// `n` items of `len` evenly spaced (all when `n >= len`).
pub fn spaced_indices(len: usize, n: Option<usize>) -> Vec<usize> {
    match n {
        Some(n) if n < len => (0..n).map(|i| i * len / n).collect(),
        _ => (0..len).collect(),
    }
}

/// Loads or generates every scene the tasks name: from `dir` when given,
/// else from the default scene folder of the scene's split, else generated
/// from the default set's seed.
pub fn resolve_scenes(
    tasks: &[EpisodeTask],
    dir: Option<&Path>,
) -> Result<BTreeMap<String, Scene>> {
    let mut out = BTreeMap::new();
    if let Some(d) = dir
        && !d.is_dir()
    {
        bail!("--scenes {}: no such folder", d.display());
    }
    for t in tasks {
        if out.contains_key(&t.scene_id) {
            continue;
        }
        let id = &t.scene_id;
        let parsed = parse_scene_name(id);
        // A folder the user named must hold every scene the episodes name.
        if let Some(d) = dir
            && data::scene_file(d, id).is_none()
        {
            bail!(
                "episode {} names scene `{id}`, but --scenes {} has no {id}.json.gz or {id}.json",
                t.episode_id,
                d.display()
            );
        }
        let file = dir.and_then(|d| data::scene_file(d, id)).or_else(|| {
            parsed.and_then(|(s, _)| data::scene_file(&data::default_scenes_dir(s), id))
        });
        let scene = match (file, parsed) {
            (Some(f), _) => {
                Scene::load(&f).with_context(|| format!("loading scene {}", f.display()))?
            }
            (None, Some((split, index))) => generate_scene(split, index),
            (None, None) => bail!(
                "episode {} names scene `{id}`, which is neither a default scene name nor a file in {}",
                t.episode_id,
                dir.map(|d| d.display().to_string())
                    .unwrap_or_else(|| "the default scene folders (pass --scenes DIR)".into())
            ),
        };
        if scene.name != *id {
            bail!(
                "episode {} names scene `{id}`, but the scene file found for it is named `{}`",
                t.episode_id,
                scene.name
            );
        }
        out.insert(id.clone(), scene);
    }
    Ok(out)
}

/// Builds the navigable grids of all scenes, in parallel.
pub fn scene_data(
    scenes: BTreeMap<String, Scene>,
    body: &AgentConfig,
    threads: usize,
) -> BTreeMap<String, SceneData> {
    use rayon::prelude::*;
    let items: Vec<(String, Scene)> = scenes.into_iter().collect();
    let build = || -> Vec<NavGrid> {
        items
            .par_iter()
            .map(|(_, scene)| NavGrid::build(scene, body, NAV_CELL))
            .collect()
    };
    // A pool of `threads` workers; the grids are the same on any pool.
    let navs = match rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
    {
        Ok(pool) => pool.install(build),
        Err(_) => build(),
    };
    items
        .into_iter()
        .zip(navs)
        .map(|((id, scene), nav)| (id, SceneData { scene, nav }))
        .collect()
}

/// Everything an evaluation run needs, shared by `eval` and the tests of the
/// command.
pub struct EvalPlan {
    /// The agent.
    pub agent: MapAgentConfig,
    /// The runner.
    pub run: RunConfig,
    /// GtPath on.
    pub gt_path: bool,
    /// Worker threads.
    pub threads: usize,
    /// The learned models, when the map is learned.
    pub models: Option<Models>,
    /// Sensor and motion noise (off by default).
    pub noise: l2m_world::noise::Noise,
}

/// The switches of a run that change its method label (and what it runs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Ablations {
    /// The ground-truth shortest path as the local policy (GtPath).
    pub gt_path: bool,
    /// The oracle stop (OracleStop).
    pub oracle_stop: bool,
    /// Frontier runs head for a detected target first (TargetFirst).
    pub target_first: bool,
}

/// The method label of a run, in the paper's naming (`L2M-Active-UpperBound`,
/// `L2M-Offline-FBE`, `Random Walk + Multi-view Sem. Sensor Proj.`, ...);
/// `label` is the ensemble's name for learned maps.
pub fn method_name(policy: Policy, map: MapKind, label: Option<&str>, ab: Ablations) -> String {
    let Ablations {
        gt_path,
        oracle_stop,
        target_first,
    } = ab;
    let l2m = |tail: &str| format!("L2M-{}-{tail}", label.unwrap_or("Ensemble"));
    let mut s = match (policy, map) {
        (Policy::UpperBound, MapKind::Learned) => l2m("UpperBound"),
        (Policy::LowerBound, MapKind::Learned) => l2m("LowerBound"),
        (Policy::Mixed, MapKind::Learned) => l2m("Mixed"),
        (Policy::Mean, MapKind::Learned) => l2m("Mean"),
        (Policy::Frontier, MapKind::Learned) if target_first => l2m("FBE + TargetFirst"),
        (Policy::Frontier, MapKind::Learned) => l2m("FBE"),
        (Policy::Random, MapKind::Learned) => format!("Random Walk + {}", l2m("map")),
        (Policy::Random, _) => "Random Walk".to_string(),
        (Policy::Frontier, _) => "Frontier".to_string(),
        (p, _) => format!("{} ", p.strategy().map_or("?", |st| st.name())),
    };
    s.push_str(match map {
        MapKind::Learned => "",
        MapKind::Sensor => " + Multi-view Sem. Sensor Proj.",
        MapKind::SensorSingle => " + Sem. Sensor Proj.",
    });
    if gt_path {
        s.push_str(" + GtPath");
    }
    if oracle_stop {
        s.push_str(" + OracleStop");
    }
    s
}

/// Runs `tasks` and returns the records in task order (failed episodes as
/// errors), with the episodes' steps going to `hooks` (rerun
/// recording, episode recordings).
pub fn run_tasks_with(
    tasks: &[EpisodeTask],
    scenes: &BTreeMap<String, SceneData>,
    plan: &EvalPlan,
    hooks: &EpisodeHooks,
    progress: impl Fn(usize, usize, &Result<EpisodeRecord, RunError>) + Sync,
) -> Vec<Result<EpisodeRecord, RunError>> {
    let body = AgentConfig::default();
    let camera: CameraIntrinsics = body.camera();
    let specs: Vec<EpisodeSpec> = tasks
        .iter()
        .map(|t| EpisodeSpec {
            id: t.episode_id.clone(),
            scene: t.scene_id.clone(),
            category: t.category,
            difficulty: t.difficulty.name().to_string(),
            start: t.start,
            geodesic_distance: t.geodesic_distance,
        })
        .collect();
    let by_id: HashMap<&str, (usize, &EpisodeTask)> = tasks
        .iter()
        .enumerate()
        .map(|(i, t)| (t.episode_id.as_str(), (i, t)))
        .collect();
    let render_threads = if plan.threads > 1 { 1 } else { 0 };
    let build = |spec: &EpisodeSpec| -> Result<EpisodeParts<'static>, RunError> {
        let setup = |message: String| RunError::Setup {
            id: spec.id.clone(),
            message,
        };
        let &(index, task) = by_id
            .get(spec.id.as_str())
            .ok_or_else(|| setup("no such task".into()))?;
        let sd = scenes
            .get(&task.scene_id)
            .ok_or_else(|| setup(format!("scene `{}` was not loaded", task.scene_id)))?;
        let oracle = Arc::new(SceneOracle::new(
            sd.nav.clone(),
            task.view_points.clone(),
            &body,
        ));
        // The semantic sensor feeds the sensor maps, and the ground-truth
        // image labels of the visualisation (learned agents ignore it).
        let mut env = SimEnv::new(sd.scene.clone(), camera, body)
            .with_semantic(plan.models.is_none() || (hooks.ground_truth() && hooks.records(index)))
            .with_noise(plan.noise);
        env.set_render_threads(render_threads);
        let agent_oracle: Option<ArcOracle> = plan.gt_path.then(|| oracle.clone() as ArcOracle);
        let source: Box<dyn SemanticSource> = match &plan.models {
            Some(m) => Box::new(
                load_source(m)
                    .map_err(|e| setup(format!("loading the learned models: {e:#}")))?
                    // One episode per worker keeps the cores busy, so
                    // each runs its networks on its own thread.
                    .with_sequential(plan.threads > 1),
            ),
            None => Box::new(SensorProjection::default()),
        };
        let agent = SensorMapAgent::with_source(plan.agent.clone(), camera, agent_oracle, source)
            .map_err(|e| setup(e.to_string()))?;
        let agent: Box<dyn l2m_runner::Agent> = if hooks.records(index) {
            Box::new(hooks.wrap(
                index,
                &task.episode_id,
                &sd.scene,
                &task.view_points,
                oracle.clone(),
                agent,
                camera,
            ))
        } else {
            Box::new(agent)
        };
        Ok(EpisodeParts {
            env: Box::new(env),
            oracle: Box::new(SharedOracle(oracle)),
            agent,
        })
    };
    run_episodes(&specs, &plan.run, plan.threads, build, |done, total, r| {
        hooks.finish(r);
        progress(done, total, r);
    })
}

/// Episode results, or the first failure to save a record.
pub type AppendedResults = Result<Vec<Result<EpisodeRecord, RunError>>, RunError>;

/// [`run_tasks_with`], appending each finished episode's record to
/// `folder` as the episode ends; `progress` sees every result. Hands the
/// folder back with the results, or with the first failure to append (the
/// episodes all run either way).
pub fn run_appending(
    tasks: &[EpisodeTask],
    scenes: &BTreeMap<String, SceneData>,
    plan: &EvalPlan,
    hooks: &EpisodeHooks,
    folder: RunFolder,
    progress: impl Fn(usize, usize, &Result<EpisodeRecord, RunError>) + Sync,
) -> (RunFolder, AppendedResults) {
    let folder = std::sync::Mutex::new(folder);
    let append_error = std::sync::Mutex::new(None);
    let results = run_tasks_with(tasks, scenes, plan, hooks, |done, total, r| {
        if let Ok(rec) = r {
            let mut f = folder.lock().unwrap_or_else(|e| e.into_inner());
            if let Err(e) = f.append(rec) {
                append_error
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .get_or_insert(e);
            }
        }
        progress(done, total, r);
    });
    let folder = folder.into_inner().unwrap_or_else(|e| e.into_inner());
    match append_error.into_inner().unwrap_or_else(|e| e.into_inner()) {
        Some(e) => (folder, Err(e)),
        None => (folder, Ok(results)),
    }
}

/// Loads the segmenter and ensemble of `m` on the CPU backend.
pub fn load_source(m: &Models) -> Result<l2m_ensemble::LearnedSource> {
    let backend = l2m_nn::backend_for(l2m_nn::Device::Cpu)?;
    Ok(l2m_ensemble::LearnedSource::load(
        &m.segmenter,
        &m.predictor,
        backend,
        format!("l2m-{}", m.label.to_lowercase()),
    )?)
}

/// The agent settings of a policy on a map kind (before the oracle options).
pub fn agent_config(policy: Policy, map: MapKind) -> MapAgentConfig {
    let mut agent = match policy {
        Policy::Random => MapAgentConfig::random_walk(),
        Policy::Frontier => MapAgentConfig::frontier(),
        p => MapAgentConfig {
            goal: GoalKind::Uncertainty(UncertaintyGoalConfig::for_strategy(
                p.strategy().expect("the four L2M policies have a strategy"),
            )),
            ..MapAgentConfig::default()
        },
    };
    agent.semantic_mode = match map {
        MapKind::SensorSingle => SemanticMode::SingleView,
        MapKind::Sensor | MapKind::Learned => SemanticMode::MultiView,
    };
    // The paper's L2M-Offline-FBE: frontiers pick every goal and the map
    // predictor only makes the stop decision. The classical frontier agent
    // on the sensor maps also heads for a detected target first.
    agent.frontier.target_first = map != MapKind::Learned;
    if let Some(stop) = agent.stop.as_mut() {
        stop.distance_m = l2m_policy::BENCHMARK_STOP_DISTANCE_M;
    }
    agent
}

/// What a run's records depend on besides the episodes, as text: the agent
/// and runner settings (their `Debug` text) and the content of every model
/// file it loads (`file_digest`, FNV-1a 64, of each file by name; paths are
/// left out so that another checkout of the same models matches). The worker
/// count is not part of it. `tables` reuses a finished run, and `eval`
/// resumes one, only when this text is unchanged, so a changed default or
/// retrained ensemble is never reported from stale records.
pub fn run_settings(plan: &EvalPlan) -> Result<String> {
    use std::fmt::Write as _;
    let mut s = format!(
        "agent: {:?}\nrun: {:?}\ngt_path: {}\n",
        plan.agent, plan.run, plan.gt_path
    );
    // Noiseless runs keep the settings they always had (and stay resumable).
    if !plan.noise.is_off() {
        writeln!(s, "noise: {:?}", plan.noise)?;
    }
    if let Some(m) = &plan.models {
        for (what, dir) in [("predictor", &m.predictor), ("segmenter", &m.segmenter)] {
            let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
                .with_context(|| format!("listing {}", dir.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file())
                .collect();
            files.sort();
            for f in files {
                let name = f
                    .file_name()
                    .map(|n| n.to_string_lossy())
                    .unwrap_or_default();
                writeln!(s, "{what} {name} {}", l2m_ensemble::train::file_digest(&f)?)?;
            }
        }
    }
    Ok(s)
}

/// What [`run_in_folder`] ran: every record of the shard in run order and
/// the episodes that failed.
struct FolderRun {
    records: Vec<EpisodeRecord>,
    failures: Vec<String>,
}

/// The error records of a run folder's failed episodes (JSON lines: `id`,
/// `scene`, `category`, `error`), present only while some episode fails.
pub const ERRORS_FILE: &str = "errors.jsonl";

/// Runs this shard's episodes of `tasks` in the run folder `out`: the
/// records a run with the same settings already wrote there are kept and
/// their episodes skipped; each new record is appended as its episode ends;
/// `episodes.jsonl` is written once every episode has a record.
fn run_in_folder(
    args: &Args,
    (tasks, scenes): (&[EpisodeTask], &BTreeMap<String, SceneData>),
    plan: &EvalPlan,
    hooks: &EpisodeHooks,
    (method, out): (&str, &Path),
) -> Result<FolderRun> {
    let settings = format!(
        "{}episodes: {:016x}\n",
        run_settings(plan)?,
        l2m_core::hash::fnv1a(format!("{tasks:?}").as_bytes())
    );
    let manifest = RunManifest::new(
        method,
        &settings,
        tasks.iter().map(|t| t.episode_id.clone()).collect(),
        [args.shard.index(), args.shard.count()],
    );
    let positions = manifest.shard_positions();
    // Every file the run writes at its end is checked first.
    for f in ["summary.md", ERRORS_FILE] {
        l2m_core::fsio::check_output_file(out.join(f))?;
    }
    let (folder, kept) = RunFolder::open(out, manifest, args.fresh)?;
    let done: std::collections::BTreeSet<String> = kept.iter().map(|r| r.id.clone()).collect();
    let todo: Vec<EpisodeTask> = positions
        .iter()
        .map(|&k| tasks[k].clone())
        .filter(|t| !done.contains(&t.episode_id))
        .collect();
    if !kept.is_empty() {
        eprintln!(
            "[eval] {}: resuming with {} of {} episodes already done",
            out.display(),
            kept.len(),
            positions.len()
        );
    }
    let successes = AtomicUsize::new(kept.iter().filter(|r| r.success).count());
    let bar = crate::progress::Progress::new("eval", todo.len() as u64, "episodes");
    let (folder, results) = run_appending(&todo, scenes, plan, hooks, folder, |done, _, r| {
        if r.as_ref().is_ok_and(|rec| rec.success) {
            successes.fetch_add(1, Ordering::Relaxed);
        }
        bar.update(
            done as u64,
            format!("successes {}", successes.load(Ordering::Relaxed)),
        );
    });
    bar.finish();
    let results = results.context("saving the episode records")?;
    let mut records = kept;
    let mut failures = Vec::new();
    let mut error_lines = String::new();
    for (t, r) in todo.iter().zip(results) {
        match r {
            Ok(rec) => records.push(rec),
            Err(e) => {
                let msg = e.to_string();
                error_lines.push_str(
                    &serde_json::json!({
                        "id": t.episode_id,
                        "scene": t.scene_id,
                        "category": t.category.name(),
                        "error": msg,
                    })
                    .to_string(),
                );
                error_lines.push('\n');
                failures.push(format!("{}: {msg}", t.episode_id));
            }
        }
    }
    // Failed episodes are error records of the run, beside the scored ones
    // (a stale file from an earlier attempt goes once none fails).
    let errors_path = out.join(ERRORS_FILE);
    if failures.is_empty() {
        if errors_path.is_file() {
            std::fs::remove_file(&errors_path)
                .with_context(|| format!("removing {}", errors_path.display()))?;
        }
    } else {
        l2m_core::fsio::write_atomic(&errors_path, error_lines.as_bytes())?;
    }
    // In run order, for the summary.
    let order: BTreeMap<&str, usize> = tasks
        .iter()
        .enumerate()
        .map(|(k, t)| (t.episode_id.as_str(), k))
        .collect();
    records.sort_by_key(|r| order.get(r.id.as_str()).copied().unwrap_or(usize::MAX));
    if failures.is_empty() {
        folder.finish()?;
    }
    // Otherwise the partial file keeps the finished episodes; a rerun
    // resumes.
    Ok(FolderRun { records, failures })
}

impl Args {
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        self.viz.check()?;
        let threads = resolve_threads(self.threads);
        let (tasks, total) = load_tasks(self.episodes.as_deref(), self.limit)?;
        let body = AgentConfig::default();
        let scenes = scene_data(
            resolve_scenes(&tasks, self.scenes.as_deref())?,
            &body,
            threads,
        );
        eprintln!(
            "[eval] {} of {} episodes over {} scenes ready in {:.1} s; running on {threads} threads",
            tasks.len(),
            total,
            scenes.len(),
            t0.elapsed().as_secs_f32()
        );

        let map = self.map.unwrap_or(if self.policy.strategy().is_some() {
            MapKind::Learned
        } else {
            MapKind::Sensor
        });
        if self.policy.strategy().is_some() && map != MapKind::Learned {
            bail!(
                "--policy {} needs the learned map's uncertainty: use --map learned (the default)",
                self.policy.name()
            );
        }
        let models = match map {
            MapKind::Learned => Some(self.models.resolve()?),
            _ => None,
        };
        if let Some(m) = &models {
            // Fail before the run if the models do not load.
            load_source(m)?;
            eprintln!(
                "[eval] learned map: ensemble {} ({}), segmenter {}",
                m.predictor.display(),
                m.label,
                m.segmenter.display()
            );
        }
        let mut agent = agent_config(self.policy, map);
        if self.gt_path {
            agent.local = l2m_agent::LocalKind::GtPath;
        }
        if let GoalKind::Uncertainty(cfg) = &mut agent.goal {
            cfg.candidates = self.candidates;
        }
        if let Some(on) = self.frontier_target_first {
            agent.frontier.target_first = on;
        }
        if !(self.stop_distance.is_finite() && self.stop_distance > 0.0) {
            bail!(
                "--stop-distance {}: expected a positive distance in metres",
                self.stop_distance
            );
        }
        if !(self.stop_threshold > 0.0 && self.stop_threshold <= 1.0) {
            bail!(
                "--stop-threshold {}: expected a probability in (0, 1]",
                self.stop_threshold
            );
        }
        if let Some(stop) = agent.stop.as_mut() {
            stop.distance_m = self.stop_distance;
            stop.threshold = self.stop_threshold;
        }
        if self.oracle_stop {
            // OracleStop replaces the agent's own stop decision (the error
            // analysis of the paper): only the oracle ends an episode early.
            agent.stop = None;
        }
        let plan = EvalPlan {
            agent,
            run: RunConfig {
                max_steps: self.max_steps,
                oracle_stop: self.oracle_stop,
                seed: self.seed,
                ..RunConfig::default()
            },
            gt_path: self.gt_path,
            threads,
            models: models.clone(),
            noise: self.noise.noise()?,
        };
        plan.run.validate()?;
        let label = models.as_ref().map(|m| m.label.clone());
        let target_first = self.policy == Policy::Frontier
            && map == MapKind::Learned
            && plan.agent.frontier.target_first;
        let method = method_name(
            self.policy,
            map,
            label.as_deref(),
            Ablations {
                gt_path: self.gt_path,
                oracle_stop: self.oracle_stop,
                target_first,
            },
        );
        let out = self.out.clone().unwrap_or_else(|| {
            let mut name = format!("out/eval-{}", self.policy.name());
            match (&label, map) {
                (Some(l), _) => name.push_str(&format!("-{}", l.to_lowercase())),
                (None, MapKind::SensorSingle) => name.push_str("-sensor-single"),
                _ => {}
            }
            if target_first {
                name.push_str("-target-first");
            }
            if self.gt_path {
                name.push_str("-gt-path");
            }
            if self.oracle_stop {
                name.push_str("-oracle-stop");
            }
            PathBuf::from(name)
        });
        let recording_id = format!(
            "l2m-eval-{}",
            out.file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default()
        );
        let hooks = EpisodeHooks::new(
            self.viz.recorder(&recording_id)?,
            self.viz.ground_truth,
            self.record.clone(),
            self.snapshot_interval,
            method.clone(),
        )?;

        let t_run_start = Instant::now();
        let FolderRun { records, failures } =
            run_in_folder(&self, (&tasks, &scenes), &plan, &hooks, (&method, &out))?;
        let t_run = t_run_start;
        let steps: usize = records.iter().map(|r| r.steps).sum();
        let jsonl = out.join(l2m_runner::runlog::RECORDS_FILE);
        let summary = summarize(&records);
        let mut md = String::new();
        if !failures.is_empty() {
            md.push_str(&format!(
                "**Incomplete run: {} of {} episodes failed with an error and are not scored below** (their error records are in `{ERRORS_FILE}`; the table covers the other {}):\n\n",
                failures.len(),
                records.len() + failures.len(),
                records.len()
            ));
            for f in &failures {
                md.push_str(&format!("- {f}\n"));
            }
            md.push('\n');
        }
        md.push_str(&summary_markdown(&method, &summary));
        if !plan.noise.is_off() {
            md.push_str(&format!("\nNoise: {}.\n", plan.noise.describe()));
        }
        md.push_str(&format!(
            "\nRun: `{}`; {} episodes, {} agent steps in {:.1} s ({:.1} steps/s on {threads} threads).\n",
            std::env::args().collect::<Vec<_>>().join(" "),
            records.len(),
            steps,
            t_run.elapsed().as_secs_f64(),
            steps as f64 / t_run.elapsed().as_secs_f64().max(1e-9)
        ));
        let md_path = out.join("summary.md");
        l2m_core::fsio::write_atomic(&md_path, md.as_bytes())?;
        println!("{md}");
        eprintln!("[eval] wrote {} and {}", jsonl.display(), md_path.display());
        let recorded = hooks.close()?;
        if let Some(dir) = &self.record {
            eprintln!(
                "[eval] wrote {} episode recordings into {} (map snapshots every {} steps)",
                recorded.len(),
                dir.display(),
                self.snapshot_interval
            );
        }
        if !failures.is_empty() {
            for f in &failures {
                eprintln!("[eval] failed: {f}");
            }
            bail!(
                "{} of {} episodes failed (see above)",
                failures.len(),
                tasks.len()
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spaced_indices_keep_the_mix() {
        assert_eq!(spaced_indices(10, Some(5)), vec![0, 2, 4, 6, 8]);
        assert_eq!(spaced_indices(3, Some(5)), vec![0, 1, 2]);
        assert_eq!(spaced_indices(4, None), vec![0, 1, 2, 3]);
        assert_eq!(spaced_indices(220, Some(11)).len(), 11);
    }

    #[test]
    fn learned_map_frontier_is_the_papers_fbe() {
        // L2M-Offline-FBE: frontiers pick every goal, the predictor stops.
        assert!(
            !agent_config(Policy::Frontier, MapKind::Learned)
                .frontier
                .target_first
        );
        assert!(
            agent_config(Policy::Frontier, MapKind::Sensor)
                .frontier
                .target_first
        );
        assert!(
            agent_config(Policy::Frontier, MapKind::SensorSingle)
                .frontier
                .target_first
        );
    }

    #[test]
    fn method_names_follow_the_paper() {
        assert_eq!(
            method_name(
                Policy::Frontier,
                MapKind::Sensor,
                None,
                Ablations {
                    gt_path: false,
                    oracle_stop: true,
                    target_first: false
                }
            ),
            "Frontier + Multi-view Sem. Sensor Proj. + OracleStop"
        );
        assert_eq!(
            method_name(
                Policy::Random,
                MapKind::SensorSingle,
                None,
                Ablations::default()
            ),
            "Random Walk + Sem. Sensor Proj."
        );
        assert_eq!(
            method_name(
                Policy::UpperBound,
                MapKind::Learned,
                Some("Active"),
                Ablations::default()
            ),
            "L2M-Active-UpperBound"
        );
        assert_eq!(
            method_name(
                Policy::Frontier,
                MapKind::Learned,
                Some("Offline"),
                Ablations::default()
            ),
            "L2M-Offline-FBE"
        );
        assert_eq!(
            method_name(
                Policy::Frontier,
                MapKind::Learned,
                Some("Offline"),
                Ablations {
                    gt_path: false,
                    oracle_stop: false,
                    target_first: true
                }
            ),
            "L2M-Offline-FBE + TargetFirst"
        );
        assert_eq!(
            method_name(
                Policy::UpperBound,
                MapKind::Learned,
                Some("Active"),
                Ablations {
                    gt_path: true,
                    oracle_stop: true,
                    target_first: false
                }
            ),
            "L2M-Active-UpperBound + GtPath + OracleStop"
        );
        assert_eq!(
            ensemble_label(Path::new("datasets/models/small/bald")),
            "BALD"
        );
    }
}
