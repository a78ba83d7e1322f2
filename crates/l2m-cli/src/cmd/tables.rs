//! `l2m tables`: the paper's result tables on our benchmark, regenerated
//! into `docs/results.md` from the bundled ensembles and the validation
//! episodes (reference section 10 layouts), with mean ± standard error over
//! episodes:
//!
//! 1. active-training strategies on navigation (Offline, Entropy, BALD,
//!    Active, all with UpperBound) and on map prediction (`map-eval`);
//! 2. baselines and goal-selection variants;
//! 3. the error analysis on hard episodes (GtPath, OracleStop, both);
//! 4. easy against hard episodes;
//!
//! plus per-category success as a table and a PNG bar chart. Every run's
//! records go to `--work/<run>/episodes.jsonl`; a run whose records exist
//! (for the same episodes) is reused, so an interrupted `tables` resumes.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use l2m_core::GoalCategory;
use l2m_runner::runlog::{RunFolder, RunManifest};
use l2m_runner::{EpisodeRecord, GroupSummary, RunConfig, comparison_table, read_jsonl, summarize};
use l2m_world::agent::AgentConfig;
use l2m_world::episodes::EpisodeTask;

use crate::cmd::eval::{
    EvalPlan, MapKind, ModelArgs, Policy, agent_config, load_source, load_tasks, resolve_scenes,
    resolve_threads, run_appending, run_settings, scene_data,
};
use crate::data;
use crate::draw::{Pixels, text_width};
use l2m_core::fsio::write_atomic;

/// Regenerate the result tables (docs/results.md).
#[derive(clap::Args)]
pub struct Args {
    /// Episodes per run, evenly spaced over the validation file (keeps the
    /// category and difficulty mix); 0 runs all of them. The default, 220,
    /// is EVALUATION.md's least sample for a row (the headline comparisons
    /// want 500 or more: `--limit 0` on a large enough episode set); every
    /// table then takes about ten hours on 2 cores, or a cluster
    /// (`docs/scale.md`). The v1 tables of `docs/results.md` used 22.
    #[arg(long, default_value_t = 220)]
    limit: usize,
    /// Hard episodes in the error analysis (evenly spaced over the hard
    /// ones); 0 runs all of them. Default: EVALUATION.md's 150.
    #[arg(long, default_value_t = 150)]
    hard_limit: usize,
    /// Folder of the committed per-episode records: each finished run is
    /// copied to `DIR/<key>/episodes.jsonl` and listed in `DIR/index.json`
    /// (label, settings, file), and a run whose settings match a committed
    /// one is reused from there.
    #[arg(long, default_value = "docs/results/runs")]
    committed: PathBuf,
    /// Folder of the bundled models (segmenter, offline, entropy, bald, active).
    #[arg(long)]
    models: Option<PathBuf>,
    /// Folder for the per-run records.
    #[arg(long, default_value = "out/tables")]
    work: PathBuf,
    /// The Markdown file written.
    #[arg(long, default_value = "docs/results.md")]
    out: PathBuf,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Episodes used by map-eval for the map-prediction table.
    #[arg(long, default_value_t = 220)]
    map_limit: usize,
    /// Skip the map-prediction table.
    #[arg(long)]
    no_map: bool,
    /// Run only shard i of n of every selected run (episode k of a run when
    /// k mod n = i) and of the map table, into `--work`, and write no
    /// results file: each shard gets its own `--work` folder (one cluster
    /// task each), and `--merge` joins them.
    #[arg(long, default_value = "0/1")]
    shard: l2m_record::Shard,
    /// The `--work` folders of all n `tables --shard i/n` runs: their runs
    /// are merged into `--work` (as `l2m merge` does) before the tables
    /// are made, with the same other arguments as the shards had.
    #[arg(long, num_args = 1.., conflicts_with = "shard")]
    merge: Vec<PathBuf>,
    /// Only these runs (comma-separated keys: offline-ub, entropy-ub,
    /// bald-ub, active-ub, random, offline-fbe, offline-fbe-target,
    /// offline-ub-oop, active-ub-oop, active-mean, active-lb,
    /// active-mixed, hard-l2m, hard-gtpath, hard-oraclestop, hard-both);
    /// tables whose runs were all left out say so. Default: every run.
    #[arg(long, value_delimiter = ',')]
    runs: Vec<String>,
}

/// One navigation run of a table.
#[derive(Clone, Debug)]
struct RunSpec {
    key: String,
    label: String,
    policy: Policy,
    map: MapKind,
    ensemble: Option<&'static str>,
    gt_path: bool,
    oracle_stop: bool,
    hard_only: bool,
    /// Frontier runs: head for a detected target before frontiers.
    target_first: bool,
    /// L2M runs: the goal candidates, when not the default rule.
    candidates: Option<l2m_policy::Candidates>,
}

/// A run without ablations, on every episode (struct update syntax sets
/// the rest: `RunSpec { gt_path: true, ... }`).
fn spec(key: &str, label: &str, policy: Policy, ensemble: Option<&'static str>) -> RunSpec {
    RunSpec {
        key: key.into(),
        label: label.into(),
        policy,
        map: if ensemble.is_some() {
            MapKind::Learned
        } else {
            MapKind::Sensor
        },
        ensemble,
        gt_path: false,
        oracle_stop: false,
        hard_only: false,
        target_first: false,
        candidates: None,
    }
}

impl RunSpec {
    /// The `eval` plan of this run: the policy's agent with the run's
    /// ablations (GtPath, OracleStop), frontier and candidate settings.
    fn plan(&self, models: Option<crate::cmd::eval::Models>, threads: usize) -> EvalPlan {
        let mut agent = agent_config(self.policy, self.map);
        if self.gt_path {
            agent.local = l2m_agent::LocalKind::GtPath;
        }
        if self.oracle_stop {
            agent.stop = None;
        }
        if self.policy == Policy::Frontier {
            agent.frontier.target_first = self.target_first;
        }
        if let (Some(c), l2m_agent::GoalKind::Uncertainty(g)) = (self.candidates, &mut agent.goal) {
            g.candidates = c;
        }
        EvalPlan {
            agent,
            run: RunConfig {
                oracle_stop: self.oracle_stop,
                ..RunConfig::default()
            },
            gt_path: self.gt_path,
            threads,
            models,
            noise: Default::default(),
        }
    }
}

/// An UpperBound run under the paper's goal candidates (reference D6).
fn observed_or_predicted(key: &str, label: &str, ensemble: &'static str) -> RunSpec {
    RunSpec {
        candidates: Some(l2m_policy::Candidates::ObservedOrPredicted),
        ..spec(
            key,
            &format!("{label}, observed-or-predicted candidates"),
            Policy::UpperBound,
            Some(ensemble),
        )
    }
}

fn runs() -> Vec<RunSpec> {
    use Policy::*;
    vec![
        spec(
            "offline-ub",
            "L2M-Offline-UpperBound",
            UpperBound,
            Some("offline"),
        ),
        spec(
            "entropy-ub",
            "L2M-Entropy-UpperBound",
            UpperBound,
            Some("entropy"),
        ),
        spec("bald-ub", "L2M-BALD-UpperBound", UpperBound, Some("bald")),
        spec(
            "active-ub",
            "L2M-Active-UpperBound",
            UpperBound,
            Some("active"),
        ),
        spec("random", "Random Walk", Random, None),
        spec("offline-fbe", "L2M-Offline-FBE", Frontier, Some("offline")),
        RunSpec {
            target_first: true,
            ..spec(
                "offline-fbe-target",
                "L2M-Offline-FBE + TargetFirst",
                Frontier,
                Some("offline"),
            )
        },
        observed_or_predicted("offline-ub-oop", "L2M-Offline-UpperBound", "offline"),
        observed_or_predicted("active-ub-oop", "L2M-Active-UpperBound", "active"),
        spec("active-mean", "L2M-Active-Mean", Mean, Some("active")),
        spec(
            "active-lb",
            "L2M-Active-LowerBound",
            LowerBound,
            Some("active"),
        ),
        spec("active-mixed", "L2M-Active-Mixed", Mixed, Some("active")),
        RunSpec {
            hard_only: true,
            ..spec("hard-l2m", "L2M", UpperBound, Some("active"))
        },
        RunSpec {
            gt_path: true,
            hard_only: true,
            ..spec("hard-gtpath", "L2M + GtPath", UpperBound, Some("active"))
        },
        RunSpec {
            oracle_stop: true,
            hard_only: true,
            ..spec(
                "hard-oraclestop",
                "L2M + OracleStop",
                UpperBound,
                Some("active"),
            )
        },
        RunSpec {
            gt_path: true,
            oracle_stop: true,
            hard_only: true,
            ..spec(
                "hard-both",
                "L2M + GtPath + OracleStop",
                UpperBound,
                Some("active"),
            )
        },
    ]
}

impl Args {
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        let models = self.models.clone().unwrap_or_else(data::models_dir);
        let threads = resolve_threads(self.threads);
        let limit = (self.limit > 0).then_some(self.limit);
        let (tasks, total) = load_tasks(None, limit)?;
        let (all_tasks, _) = load_tasks(None, None)?;
        let hard: Vec<EpisodeTask> = all_tasks
            .into_iter()
            .filter(|t| t.difficulty.name() == "hard")
            .collect();
        let hard = {
            let idx = crate::cmd::eval::spaced_indices(
                hard.len(),
                (self.hard_limit > 0).then_some(self.hard_limit),
            );
            idx.into_iter().map(|i| hard[i].clone()).collect::<Vec<_>>()
        };
        if hard.is_empty() {
            bail!("the validation episodes have no hard episodes");
        }
        let body = AgentConfig::default();
        let mut needed: Vec<EpisodeTask> = tasks.clone();
        needed.extend(hard.iter().cloned());
        let scenes = scene_data(resolve_scenes(&needed, None)?, &body, threads);
        std::fs::create_dir_all(&self.work)
            .with_context(|| format!("creating {}", self.work.display()))?;
        eprintln!(
            "[tables] {} of {total} episodes per run, {} hard episodes, {threads} threads, models {}",
            tasks.len(),
            hard.len(),
            models.display()
        );
        let selected = select_runs(&self.runs)?;
        if self.shard.is_full() {
            for f in [
                self.out.clone(),
                self.out.with_file_name("results-per-category.png"),
            ] {
                l2m_core::fsio::check_output_file(f)?;
            }
        }
        // With --merge, the map table is the merged map-eval shards'.
        let merged_map = if self.merge.is_empty() {
            None
        } else {
            self.merge_shards(&selected)?
        };
        let mut results: BTreeMap<String, (RunSpec, Vec<EpisodeRecord>)> = BTreeMap::new();
        for r in selected {
            let set = if r.hard_only { &hard } else { &tasks };
            let records = self.run_one(&r, set, &scenes, &models, threads)?;
            results.insert(r.key.clone(), (r, records));
        }
        let map_md = match merged_map {
            _ if self.no_map => None,
            Some(md) => Some(md),
            None => Some(self.map_table(&models)?),
        };
        if !self.shard.is_full() {
            eprintln!(
                "[tables] shard {} of the runs written into {} in {:.1} min; when every shard is done, `tables --merge DIR...` (the same other arguments) makes the tables",
                self.shard,
                self.work.display(),
                t0.elapsed().as_secs_f64() / 60.0
            );
            return Ok(());
        }
        let md = render(&results, map_md.as_deref(), &tasks, &hard, &self, &models);
        if let Some(dir) = self.out.parent() {
            std::fs::create_dir_all(dir).ok();
        }
        let png = self.out.with_file_name("results-per-category.png");
        per_category_png(&png, &results)?;
        let previous = match std::fs::read_to_string(&self.out) {
            Ok(text) => Some(text),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(e).with_context(|| format!("reading {}", self.out.display())),
        };
        let text = splice_generated(previous.as_deref(), &md);
        write_atomic(&self.out, text.as_bytes())?;
        eprintln!(
            "[tables] wrote {} and {} in {:.1} min",
            self.out.display(),
            png.display(),
            t0.elapsed().as_secs_f64() / 60.0
        );
        Ok(())
    }

    fn run_one(
        &self,
        r: &RunSpec,
        tasks: &[EpisodeTask],
        scenes: &BTreeMap<String, crate::cmd::eval::SceneData>,
        models: &Path,
        threads: usize,
    ) -> Result<Vec<EpisodeRecord>> {
        let dir = self.work.join(&r.key);
        let file = dir.join("episodes.jsonl");
        let stamp_file = dir.join("run-settings.txt");
        let ids: Vec<&str> = tasks.iter().map(|t| t.episode_id.as_str()).collect();
        let models = match r.ensemble {
            Some(name) => Some(
                ModelArgs {
                    predictor: Some(models.join(name)),
                    segmenter: Some(models.join("segmenter")),
                    label: None,
                }
                .resolve()?,
            ),
            None => None,
        };
        let plan = r.plan(models, threads);
        let stamp = run_settings(&plan)?;
        if self.shard.is_full()
            && let Some(recs) = self.committed_run(r, &stamp, &ids)?
        {
            eprintln!(
                "[tables] {}: reusing the committed records in {}",
                r.label,
                self.committed.join(&r.key).display()
            );
            return Ok(recs);
        }
        // The run's folder is an eval run folder: each episode's record is
        // appended as it ends, so a killed `tables` goes on where it
        // stopped; a folder of other settings or episodes is started afresh.
        let manifest = RunManifest::new(
            &r.label,
            &stamp,
            ids.iter().map(|s| s.to_string()).collect(),
            [self.shard.index(), self.shard.count()],
        );
        let positions = manifest.shard_positions();
        let (folder, kept) = RunFolder::open(&dir, manifest, true)?;
        let done: std::collections::BTreeSet<&str> = kept.iter().map(|r| r.id.as_str()).collect();
        let todo: Vec<EpisodeTask> = positions
            .iter()
            .map(|&k| &tasks[k])
            .filter(|t| !done.contains(t.episode_id.as_str()))
            .cloned()
            .collect();
        if todo.is_empty() {
            eprintln!("[tables] {}: reusing {}", r.label, file.display());
        } else if !kept.is_empty() {
            eprintln!(
                "[tables] {}: resuming with {} of {} episodes done",
                r.label,
                kept.len(),
                tasks.len()
            );
        }
        if !todo.is_empty()
            && let Some(m) = &plan.models
        {
            load_source(m)?;
        }
        let t = Instant::now();
        let label = r.label.clone();
        let hooks = crate::cmd::viz::EpisodeHooks::none();
        let (folder, results) =
            run_appending(&todo, scenes, &plan, &hooks, folder, |done, total, _| {
                if done % 10 == 0 || done == total {
                    eprintln!(
                        "[tables] {label}: {done}/{total} episodes ({:.0} s)",
                        t.elapsed().as_secs_f64()
                    );
                }
            });
        let results = results.with_context(|| format!("saving the records of run {}", r.label))?;
        let mut fresh = Vec::with_capacity(results.len());
        for res in results {
            fresh.push(res.with_context(|| format!("run {}", r.label))?);
        }
        folder.finish()?;
        // In the run's episode order.
        let mut by_id: BTreeMap<String, EpisodeRecord> = kept
            .into_iter()
            .chain(fresh)
            .map(|r| (r.id.clone(), r))
            .collect();
        let records: Vec<EpisodeRecord> = ids.iter().filter_map(|id| by_id.remove(*id)).collect();
        if !self.shard.is_full() {
            return Ok(records);
        }
        write_atomic(&stamp_file, stamp.as_bytes())?;
        self.commit_run(r, &stamp, &ids, &file)?;
        Ok(records)
    }

    /// The committed index (`DIR/index.json`), empty when there is none.
    fn committed_index(&self) -> Result<serde_json::Map<String, serde_json::Value>> {
        let path = self.committed.join("index.json");
        match std::fs::read_to_string(&path) {
            Ok(text) => {
                let v: serde_json::Value = serde_json::from_str(&text)
                    .with_context(|| format!("{}: invalid JSON", path.display()))?;
                match v {
                    serde_json::Value::Object(m) => Ok(m),
                    _ => bail!("{}: expected an object keyed by run", path.display()),
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(serde_json::Map::new()),
            Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
        }
    }

    /// The settings object of a committed run.
    fn committed_settings(stamp: &str, ids: &[&str]) -> serde_json::Value {
        serde_json::json!({
            "stamp": stamp,
            "episodes": ids.len(),
            "episode_ids_fnv1a": format!("{:016x}", l2m_core::hash::fnv1a(ids.join("\n").as_bytes())),
        })
    }

    /// The committed records of `r` when their settings and episodes match.
    fn committed_run(
        &self,
        r: &RunSpec,
        stamp: &str,
        ids: &[&str],
    ) -> Result<Option<Vec<EpisodeRecord>>> {
        let index = self.committed_index()?;
        let Some(entry) = index.get(&r.key) else {
            return Ok(None);
        };
        if entry["settings"] != Self::committed_settings(stamp, ids) {
            return Ok(None);
        }
        let Some(file) = entry["episodes"].as_str() else {
            return Ok(None);
        };
        let recs = read_jsonl(&self.committed.join(file))?;
        Ok(recs
            .iter()
            .map(|x| x.id.as_str())
            .eq(ids.iter().copied())
            .then_some(recs))
    }

    /// Copies the finished run's records into the committed folder and
    /// lists them in its index.
    fn commit_run(&self, r: &RunSpec, stamp: &str, ids: &[&str], file: &Path) -> Result<()> {
        let rel = format!("{}/episodes.jsonl", r.key);
        let dest = self.committed.join(&rel);
        let bytes = std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
        if let Some(dir) = dest.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        write_atomic(&dest, &bytes)?;
        let mut index = self.committed_index()?;
        index.insert(
            r.key.clone(),
            serde_json::json!({
                "label": r.label,
                "settings": Self::committed_settings(stamp, ids),
                "episodes": rel,
            }),
        );
        let text = serde_json::to_string_pretty(&serde_json::Value::Object(index))?;
        write_atomic(self.committed.join("index.json"), text.as_bytes())?;
        Ok(())
    }

    /// Merges the shard work folders of `--merge` into `--work`: each
    /// selected run's `<key>` folders (every shard must be there and
    /// finished) and, unless `--no-map`, the map-eval shards, whose merged
    /// summary it returns.
    fn merge_shards(&self, selected: &[RunSpec]) -> Result<Option<String>> {
        for r in selected {
            let inputs: Vec<PathBuf> = self.merge.iter().map(|d| d.join(&r.key)).collect();
            let merged = l2m_runner::runlog::merge(&inputs)
                .with_context(|| format!("merging the shards of run {}", r.key))?;
            let out = self.work.join(&r.key);
            l2m_runner::runlog::write_merged(&out, &merged)?;
            eprintln!(
                "[tables] {}: merged {} shards into {}",
                r.label,
                inputs.len(),
                out.display()
            );
        }
        if self.no_map {
            return Ok(None);
        }
        let inputs: Vec<PathBuf> = self.merge.iter().map(|d| d.join("map-eval")).collect();
        crate::cmd::map_eval::merge_shards(&self.work.join("map-eval"), &inputs)
            .context("merging the map-eval shards")
            .map(Some)
    }

    fn map_table(&self, models: &Path) -> Result<String> {
        let out = self.work.join("map-eval");
        let summary = out.join("summary.md");
        let mut args: Vec<String> = vec![
            "map-eval".into(),
            "--out".into(),
            out.display().to_string(),
            "--segmenter".into(),
            models.join("segmenter").display().to_string(),
            "--limit".into(),
            self.map_limit.to_string(),
            "--shard".into(),
            self.shard.to_string(),
        ];
        for (label, name) in [
            ("L2M-Offline", "offline"),
            ("L2M-Entropy", "entropy"),
            ("L2M-BALD", "bald"),
            ("L2M-Active", "active"),
        ] {
            args.push("--predictor".into());
            args.push(format!("{label}={}", models.join(name).display()));
        }
        eprintln!("[tables] map prediction: l2m {}", args.join(" "));
        let status = Command::new(std::env::current_exe()?)
            .args(&args)
            .status()
            .context("running map-eval")?;
        if !status.success() {
            bail!("map-eval failed ({status})");
        }
        std::fs::read_to_string(&summary).with_context(|| format!("reading {}", summary.display()))
    }
}

/// Marks the start of the part of the results file that `tables` owns.
pub const BEGIN_MARK: &str =
    "<!-- l2m tables: generated section begins; `cargo xtask tables` rewrites it -->";
/// Marks its end.
pub const END_MARK: &str = "<!-- l2m tables: generated section ends -->";

/// The results file with the generated section replaced by `generated`:
/// text before [`BEGIN_MARK`] and after [`END_MARK`] (hand-written analysis,
/// other issues' tables) is kept; a file without the marks gets the section
/// appended; no file gives just the section.
pub fn splice_generated(previous: Option<&str>, generated: &str) -> String {
    let section = format!("{BEGIN_MARK}\n{}\n{END_MARK}\n", generated.trim_end());
    let Some(prev) = previous else {
        return section;
    };
    match (prev.find(BEGIN_MARK), prev.find(END_MARK)) {
        (Some(b), Some(e)) if e > b => {
            let after = &prev[e + END_MARK.len()..];
            let after = after.strip_prefix('\n').unwrap_or(after);
            format!("{}{section}{after}", &prev[..b])
        }
        _ => {
            let sep = if prev.ends_with('\n') { "\n" } else { "\n\n" };
            format!("{prev}{sep}{section}")
        }
    }
}

fn group<'a>(
    results: &'a BTreeMap<String, (RunSpec, Vec<EpisodeRecord>)>,
    key: &str,
) -> Option<(&'a str, GroupSummary)> {
    results
        .get(key)
        .map(|(r, recs)| (r.label.as_str(), summarize(recs).overall))
}

/// The runs named by `--runs` (all of them when empty), in table order.
fn select_runs(keys: &[String]) -> Result<Vec<RunSpec>> {
    let all = runs();
    for k in keys {
        if !all.iter().any(|r| &r.key == k) {
            let known: Vec<&str> = all.iter().map(|r| r.key.as_str()).collect();
            bail!(
                "--runs: unknown run `{k}`; expected one of {}",
                known.join(", ")
            );
        }
    }
    Ok(all
        .into_iter()
        .filter(|r| keys.is_empty() || keys.contains(&r.key))
        .collect())
}

/// A table of `keys` and, when `reference` ran, every other row paired
/// against it ([`paired_rows`]).
fn table_against(
    results: &BTreeMap<String, (RunSpec, Vec<EpisodeRecord>)>,
    reference: Option<&str>,
    keys: &[&str],
) -> String {
    let rows: Vec<(&str, GroupSummary)> = keys.iter().filter_map(|k| group(results, k)).collect();
    if rows.is_empty() {
        return format!(
            "_Not in this generation: none of its runs ({}) was selected with `--runs`._\n",
            keys.join(", ")
        );
    }
    let refs: Vec<(&str, &GroupSummary)> = rows.iter().map(|(l, g)| (*l, g)).collect();
    let mut out = comparison_table(&refs);
    if let Some(r) = reference {
        out.push_str(&paired_rows(results, r, keys));
    }
    out
}

/// Every row of `keys` but `reference` against the reference run, episode
/// by episode (`l2m_runner::paired`, the protocol of EVALUATION.md): the
/// Success difference with its discordant episodes and exact sign test,
/// the SPL difference with its 95 % cluster-bootstrap interval over houses,
/// and the words "better", "worse" or "not distinguishable" for each.
fn paired_rows(
    results: &BTreeMap<String, (RunSpec, Vec<EpisodeRecord>)>,
    reference: &str,
    keys: &[&str],
) -> String {
    let Some((rspec, rrecs)) = results.get(reference) else {
        return String::new();
    };
    let opts = l2m_runner::BootstrapOptions::default();
    let mut out = format!(
        "\nPaired against {} (B − A with A = the reference, the same episodes; 95 % intervals from a cluster bootstrap over houses, {} resamples):\n\n\
         | Method | episodes (houses) | Success B − A (pts) | A only / B only, sign test p | Success | SPL B − A (pts) | SPL |\n|---|---|---|---|---|---|---|\n",
        rspec.label, opts.resamples
    );
    for k in keys.iter().filter(|k| **k != reference) {
        let Some((spec, recs)) = results.get(*k) else {
            continue;
        };
        match l2m_runner::compare(rrecs, recs, &opts) {
            Ok(c) => {
                let v = c.verdicts();
                let pts = |x: f64| format!("{:+.1}", 100.0 * x);
                let _ = writeln!(
                    out,
                    "| {} | {} ({}) | {} [{}, {}] | {} / {}, p = {:.3} | {} | {} [{}, {}] | {} |",
                    spec.label,
                    c.n,
                    c.houses,
                    pts(c.success.diff),
                    pts(c.success.ci[0]),
                    pts(c.success.ci[1]),
                    c.success.a_only,
                    c.success.b_only,
                    c.success.p,
                    v[0].words(),
                    pts(c.spl.diff),
                    pts(c.spl.ci[0]),
                    pts(c.spl.ci[1]),
                    v[1].words()
                );
            }
            Err(e) => {
                let _ = writeln!(out, "| {} | not paired: {e} | | | | | |", spec.label);
            }
        }
    }
    out
}

/// The models folder as the results file names it: `datasets/models/small`
/// for the bundled one, whatever the checkout's path; other folders as
/// given.
fn shown_models(models: &Path) -> String {
    let bundled = data::models_dir();
    match (models.canonicalize(), bundled.canonicalize()) {
        (Ok(a), Ok(b)) if a == b => "datasets/models/small".into(),
        _ => models.display().to_string(),
    }
}

fn render(
    results: &BTreeMap<String, (RunSpec, Vec<EpisodeRecord>)>,
    map_md: Option<&str>,
    tasks: &[EpisodeTask],
    hard: &[EpisodeTask],
    args: &Args,
    models: &Path,
) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Results on our benchmark\n");
    let mut cmd = format!(
        "cargo xtask tables --limit {} --hard-limit {}",
        args.limit, args.hard_limit
    );
    if args.no_map {
        cmd.push_str(" --no-map");
    } else {
        let _ = write!(cmd, " --map-limit {}", args.map_limit);
    }
    if !args.runs.is_empty() {
        let _ = write!(cmd, " --runs {}", args.runs.join(","));
    }
    let houses: std::collections::BTreeSet<&str> =
        tasks.iter().map(|t| t.scene_id.as_str()).collect();
    let categories: std::collections::BTreeSet<GoalCategory> =
        tasks.iter().map(|t| t.category).collect();
    let easy = tasks
        .iter()
        .filter(|t| t.difficulty.name() == "easy")
        .count();
    let _ = writeln!(
        md,
        "Generated by `{cmd}` from the \
         bundled small-preset models in `{}` and the default validation episodes \
         (`datasets/episodes/val.json.gz`, in houses never seen in training). Each navigation \
         run uses the same {} episodes, evenly spaced over the file ({} houses, {} of the {} \
         categories, {easy} easy and {} hard); the error analysis uses {} hard episodes. Values \
         are mean ± standard error over episodes (reference section 9.1); the per-episode \
         records are in `{}`.\n",
        shown_models(models),
        tasks.len(),
        houses.len(),
        categories.len(),
        GoalCategory::ALL.len(),
        tasks.len() - easy,
        hard.len(),
        args.work.display()
    );
    let _ = writeln!(
        md,
        "## 1. Active-training strategies (navigation, all with UpperBound)\n\n{}",
        table_against(
            results,
            Some("offline-ub"),
            &["entropy-ub", "offline-ub", "bald-ub", "active-ub"]
        )
    );
    if let Some(m) = map_md {
        let _ = writeln!(
            md,
            "## 1b. Map prediction (map-eval; occupancy and the 9 semantic classes)\n\n{}\n",
            m.trim()
        );
    }
    let _ = writeln!(
        md,
        "## 2. Baselines and goal-selection variants (a1 = 0.1, a2 = 0.75)\n\n{}",
        table_against(
            results,
            Some("offline-fbe"),
            &[
                "random",
                "offline-fbe",
                "offline-fbe-target",
                "offline-ub",
                "active-mean",
                "active-lb",
                "active-mixed",
                "active-ub",
                "offline-ub-oop",
                "active-ub-oop"
            ]
        )
    );
    let _ = writeln!(
        md,
        "Goal candidates: every L2M row of every table uses the default rule, cells not yet \
         observed by depth (explored cells excluded) less the cells no prediction has covered \
         (issue 6 and the reference code; `eval --candidates predicted`), except the two rows \
         marked observed-or-predicted, which use the paper's description (explored cells and \
         the predicted unexplored ones compete; reference D6; `eval --candidates \
         observed-or-predicted`).\n"
    );
    let _ = writeln!(
        md,
        "## 3. Error analysis on hard episodes (L2M = L2M-Active-UpperBound)\n\n{}",
        table_against(
            results,
            Some("hard-l2m"),
            &["hard-l2m", "hard-gtpath", "hard-oraclestop", "hard-both"]
        )
    );
    let mut easy_hard = String::from(
        "| Method | Split (episodes) | SPL (%) | Soft SPL (%) | Success (%) | DTS (m) |\n|---|---|---|---|---|---|\n",
    );
    for key in [
        "offline-fbe",
        "offline-fbe-target",
        "offline-ub",
        "active-ub",
    ] {
        if let Some((r, recs)) = results.get(key) {
            for (d, g) in summarize(recs).by_difficulty {
                let _ = writeln!(
                    easy_hard,
                    "| {} | {d} ({}) | {} | {} | {} | {} |",
                    r.label,
                    g.episodes,
                    l2m_runner::fmt_percent(&g.spl),
                    l2m_runner::fmt_percent(&g.soft_spl),
                    l2m_runner::fmt_percent(&g.success),
                    l2m_runner::fmt_metres(&g.dts)
                );
            }
        }
    }
    let _ = writeln!(md, "## 4. Easy against hard episodes\n\n{easy_hard}");
    let _ = writeln!(
        md,
        "## Per category (Success %, mean ± SE)\n\n![per-category success](results-per-category.png)\n\n\
         Bars, left to right in each category group: {}.\n",
        CHART_RUNS
            .iter()
            .map(|(k, c)| format!(
                "{} ({})",
                results
                    .get(*k)
                    .map_or(format!("{k} (not run)"), |(r, _)| r.label.clone()),
                c.0
            ))
            .collect::<Vec<_>>()
            .join(", ")
    );
    // The table has a column for each run that was made.
    let shown: Vec<&str> = CHART_RUNS
        .iter()
        .map(|(k, _)| *k)
        .filter(|k| results.contains_key(*k))
        .collect();
    let mut head = String::from("| Category |");
    let mut sep = String::from("|---|");
    for k in &shown {
        let _ = write!(head, " {} |", results[*k].0.label);
        sep.push_str("---|");
    }
    let _ = writeln!(md, "{head}\n{sep}");
    for cat in GoalCategory::ALL {
        let mut row = format!("| {} |", cat.name());
        for k in &shown {
            let cell = results
                .get(*k)
                .and_then(|(_, recs)| summarize(recs).by_category.get(cat.name()).copied())
                .map_or("–".to_string(), |g| {
                    format!("{} ({})", l2m_runner::fmt_percent(&g.success), g.episodes)
                });
            let _ = write!(row, " {cell} |");
        }
        let _ = writeln!(md, "{row}");
    }
    md
}

/// The runs in the per-category chart, with their bar colours.
const CHART_RUNS: &[(&str, (&str, [u8; 3]))] = &[
    ("random", ("grey", [150, 150, 150])),
    ("offline-fbe", ("orange", [230, 140, 30])),
    ("offline-fbe-target", ("purple", [150, 70, 200])),
    ("offline-ub", ("blue", [60, 110, 220])),
    ("active-ub", ("green", [40, 170, 80])),
];

/// A bar chart of per-category success, like the paper's per-category
/// figures: one group of bars per category (in [`GoalCategory::ALL`] order,
/// named below it), one bar per run of [`CHART_RUNS`] with a whisker of one
/// standard error either side of the mean, a y axis labelled 0-100 %, and
/// a legend naming each run's colour.
fn per_category_png(
    path: &Path,
    results: &BTreeMap<String, (RunSpec, Vec<EpisodeRecord>)>,
) -> Result<()> {
    let bars: Vec<(String, [u8; 3], BTreeMap<String, (f64, f64)>)> = CHART_RUNS
        .iter()
        .map(|(key, (_, colour))| {
            let (label, cats) = match results.get(*key) {
                Some((spec, recs)) => (
                    spec.label.clone(),
                    summarize(recs)
                        .by_category
                        .iter()
                        .map(|(c, s)| (c.clone(), (s.success.mean, s.success.se)))
                        .collect(),
                ),
                None => (format!("{key} (not run)"), BTreeMap::new()),
            };
            (label, *colour, cats)
        })
        .collect();
    let names: Vec<&str> = GoalCategory::ALL.iter().map(|c| c.name()).collect();
    let img = bar_chart(
        "Success (%) per category, mean +- standard error",
        &names,
        &bars,
    );
    crate::imageio::write_rgb(path, img.width, img.height, &img.rgb)
}

/// Grouped bars of fractions in [0, 1]: `bars[b]` is (legend label,
/// colour, group name -> (mean, standard error)); a group a bar lacks is
/// left empty.
fn bar_chart(
    title: &str,
    groups: &[&str],
    bars: &[(String, [u8; 3], BTreeMap<String, (f64, f64)>)],
) -> Pixels {
    const INK: [u8; 3] = [40, 40, 40];
    const GRID: [u8; 3] = [215, 215, 215];
    let (bar, plot_h, left, top) = (12usize, 200usize, 48usize, 28usize);
    let label_w = groups.iter().map(|g| text_width(g)).max().unwrap_or(0);
    let gw = (bars.len() * bar + 16).max(label_w + 8);
    let plot_w = groups.len() * gw;
    let legend_rows = bars.len();
    let w = (left + plot_w + 16).max(text_width(title) + 16);
    let legend_top = top + plot_h + 24;
    let h = legend_top + legend_rows * 14 + 8;
    let mut c = Pixels::new(w, h, [255, 255, 255]);
    c.text(left, 8, title, INK);
    let y_of = |v: f64| top + plot_h - (v.clamp(0.0, 1.0) * plot_h as f64).round() as usize;
    for q in 0..=4 {
        let y = top + plot_h - q * plot_h / 4;
        c.rect(left, y, left + plot_w, y + 1, GRID);
        let lab = format!("{}", q * 25);
        c.text(left - 6 - text_width(&lab), y.saturating_sub(4), &lab, INK);
    }
    c.rect(left - 1, top, left, top + plot_h + 1, INK);
    for (g, name) in groups.iter().enumerate() {
        let gx = left + g * gw;
        let x_start = gx + (gw - bars.len() * bar) / 2;
        for (b, (_, colour, vals)) in bars.iter().enumerate() {
            let Some(&(mean, se)) = vals.get(*name) else {
                continue;
            };
            let x0 = x_start + b * bar;
            let ytop = y_of(mean);
            c.rect(x0, ytop, x0 + bar - 2, top + plot_h + 1, *colour);
            if se > 0.0 {
                let (lo, hi) = (y_of(mean - se), y_of(mean + se));
                let xm = x0 + (bar - 2) / 2;
                c.rect(xm, hi, xm + 1, lo + 1, INK);
                c.rect(xm.saturating_sub(2), hi, xm + 3, hi + 1, INK);
                c.rect(xm.saturating_sub(2), lo, xm + 3, lo + 1, INK);
            }
        }
        let lx = gx + (gw - text_width(name)) / 2;
        c.text(lx, top + plot_h + 6, name, INK);
    }
    for (b, (label, colour, _)) in bars.iter().enumerate() {
        let y = legend_top + b * 14;
        c.rect(left, y, left + 10, y + 10, *colour);
        c.text(left + 16, y + 1, label, INK);
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use l2m_runner::write_jsonl;

    #[test]
    fn the_bar_chart_draws_bars_whiskers_labels_and_a_legend() {
        let red = [200, 30, 30];
        let blue = [30, 30, 200];
        let bars = vec![
            (
                "first".to_string(),
                red,
                BTreeMap::from([
                    ("aa".to_string(), (0.5, 0.25)),
                    ("bb".to_string(), (1.0, 0.0)),
                ]),
            ),
            (
                "second".to_string(),
                blue,
                BTreeMap::from([("aa".to_string(), (0.0, 0.0))]),
            ),
        ];
        let c = bar_chart("T", &["aa", "bb"], &bars);
        let px = |x: usize, y: usize| {
            let i = (y * c.width + x) * 3;
            [c.rgb[i], c.rgb[i + 1], c.rgb[i + 2]]
        };
        let count = |col: [u8; 3]| {
            (0..c.height)
                .flat_map(|y| (0..c.width).map(move |x| (x, y)))
                .filter(|&(x, y)| px(x, y) == col)
                .count()
        };
        // Bar areas: (12 - 2) px wide; 50 % of 200 px (+1 row on the axis),
        // 100 %, and the legend swatch (10 x 10); the whisker covers part of
        // the 50 % bar.
        let reds = count(red);
        assert!(
            reds > 10 * 101 + 10 * 201 && reds <= 10 * 101 + 10 * 201 + 100,
            "{reds}"
        );
        // The 0 % bar is one row, plus its swatch.
        assert_eq!(count(blue), 10 + 100);
        // Text and whiskers are drawn in ink.
        assert!(count([40, 40, 40]) > 100);
        // The whisker spans mean +- se = 25 %..75 %: ink at the 75 % height
        // inside the first bar's column.
        let (top, plot_h) = (28, 200);
        let y75 = top + plot_h - 150;
        assert!((0..c.width).any(|x| px(x, y75) == [40, 40, 40]));
    }

    #[test]
    fn splice_keeps_text_around_the_generated_section() {
        let fresh = splice_generated(None, "# T\n\nrow 1\n");
        assert_eq!(fresh, format!("{BEGIN_MARK}\n# T\n\nrow 1\n{END_MARK}\n"));
        let appended = splice_generated(Some("# Old\nkept"), "gen");
        assert_eq!(
            appended,
            format!("# Old\nkept\n\n{BEGIN_MARK}\ngen\n{END_MARK}\n")
        );
        let doc = format!("intro\n{BEGIN_MARK}\nold table\n{END_MARK}\nanalysis\n");
        let replaced = splice_generated(Some(&doc), "new table\n");
        assert_eq!(
            replaced,
            format!("intro\n{BEGIN_MARK}\nnew table\n{END_MARK}\nanalysis\n")
        );
        // Idempotent: regenerating gives the same file.
        assert_eq!(splice_generated(Some(&replaced), "new table\n"), replaced);
    }

    #[test]
    fn run_settings_change_with_the_agent_and_the_model_files() {
        let plan = |candidates| {
            let mut agent = agent_config(Policy::UpperBound, MapKind::Learned);
            match &mut agent.goal {
                l2m_agent::GoalKind::Uncertainty(g) => g.candidates = candidates,
                other => panic!("UpperBound runs an uncertainty goal, not {other:?}"),
            }
            EvalPlan {
                agent,
                run: RunConfig::default(),
                gt_path: false,
                threads: 1,
                models: None,
                noise: Default::default(),
            }
        };
        let default = l2m_policy::Candidates::default();
        let a = run_settings(&plan(default)).unwrap();
        // Deterministic, and the worker count is not part of it.
        let mut b = plan(default);
        b.threads = 4;
        assert_eq!(run_settings(&b).unwrap(), a);
        // A different goal rule is a different run.
        assert_ne!(
            run_settings(&plan(l2m_policy::Candidates::ObservedOrPredicted)).unwrap(),
            a
        );
        // Model files by content, not by path.
        let root = std::env::temp_dir().join(format!("l2m-settings-{}", std::process::id()));
        let (p1, p2, seg) = (root.join("p1"), root.join("p2"), root.join("seg"));
        for d in [&p1, &p2, &seg] {
            std::fs::create_dir_all(d).unwrap();
        }
        std::fs::write(p1.join("member_0.safetensors"), b"weights").unwrap();
        std::fs::write(p2.join("member_0.safetensors"), b"weights").unwrap();
        std::fs::write(seg.join("segmenter.json"), b"{}").unwrap();
        let with = |dir: &Path| {
            let mut p = plan(default);
            p.models = Some(crate::cmd::eval::Models {
                predictor: dir.to_path_buf(),
                segmenter: seg.clone(),
                label: "X".into(),
            });
            run_settings(&p).unwrap()
        };
        let m1 = with(&p1);
        assert!(m1.contains("predictor member_0.safetensors "), "{m1}");
        assert_eq!(with(&p2), m1);
        std::fs::write(p2.join("member_0.safetensors"), b"weightz").unwrap();
        assert_ne!(with(&p2), m1);
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn observed_or_predicted_runs_change_only_the_goal_candidates() {
        let all = runs();
        let get = |k: &str| all.iter().find(|r| r.key == k).unwrap().plan(None, 1);
        for (base, oop) in [
            ("offline-ub", "offline-ub-oop"),
            ("active-ub", "active-ub-oop"),
        ] {
            let (b, o) = (get(base), get(oop));
            let cand = |p: &EvalPlan| match &p.agent.goal {
                l2m_agent::GoalKind::Uncertainty(g) => g.candidates,
                other => panic!("{base}: an uncertainty goal, not {other:?}"),
            };
            assert_eq!(cand(&b), l2m_policy::Candidates::default());
            assert_eq!(cand(&o), l2m_policy::Candidates::ObservedOrPredicted);
            assert_ne!(run_settings(&b).unwrap(), run_settings(&o).unwrap());
            // Everything else is the default run's, so the two rows differ
            // in the candidate rule alone.
            let mut o = o;
            if let l2m_agent::GoalKind::Uncertainty(g) = &mut o.agent.goal {
                g.candidates = l2m_policy::Candidates::default();
            }
            assert_eq!(run_settings(&b).unwrap(), run_settings(&o).unwrap());
        }
        // The default runs keep the default rule (their records stay reusable).
        let ub = get("active-ub");
        assert_eq!(
            run_settings(&ub).unwrap(),
            run_settings(&EvalPlan {
                agent: agent_config(Policy::UpperBound, MapKind::Learned),
                run: RunConfig::default(),
                gt_path: false,
                threads: 1,
                models: None,
                noise: Default::default(),
            })
            .unwrap()
        );
    }

    #[test]
    fn run_selection_keeps_table_order_and_rejects_unknown_keys() {
        let keys = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let picked = select_runs(&keys(&["random", "active-ub"])).unwrap();
        let got: Vec<&str> = picked.iter().map(|r| r.key.as_str()).collect();
        assert_eq!(got, ["active-ub", "random"]);
        assert_eq!(select_runs(&[]).unwrap().len(), runs().len());
        let err = select_runs(&keys(&["active-ubb"])).unwrap_err().to_string();
        assert!(
            err.contains("active-ubb") && err.contains("offline-fbe"),
            "{err}"
        );
        let empty = table_against(&BTreeMap::new(), Some("random"), &["random", "offline-fbe"]);
        assert!(empty.contains("Not in this generation"), "{empty}");
    }

    /// The rows of a table are paired with its reference run: a run that
    /// succeeds on 30 more of 40 episodes over 8 houses is "better", one
    /// that differs in one episode "not distinguishable".
    #[test]
    fn tables_pair_each_row_with_the_reference() {
        let rec = |i: usize, success: bool| {
            let mut r = EpisodeRecord::from_episode(
                format!("val_{i}"),
                GoalCategory::Chair,
                "easy",
                &l2m_runner::SuccessRule::default(),
                1.0,
                true,
                if success { 0.2 } else { 4.0 },
                5.0,
                6.0,
                50,
                0,
            );
            r.scene = format!("val_{:03}", i % 8);
            r
        };
        let spec = |k: &str| runs().into_iter().find(|r| r.key == k).unwrap();
        let mut results = BTreeMap::new();
        results.insert(
            "offline-fbe".to_string(),
            (
                spec("offline-fbe"),
                (0..40).map(|i| rec(i, i < 5)).collect(),
            ),
        );
        results.insert(
            "offline-ub".to_string(),
            (
                spec("offline-ub"),
                (0..40).map(|i| rec(i, i < 35)).collect(),
            ),
        );
        results.insert(
            "active-ub".to_string(),
            (spec("active-ub"), (0..40).map(|i| rec(i, i < 6)).collect()),
        );
        let md = table_against(
            &results,
            Some("offline-fbe"),
            &["offline-fbe", "offline-ub", "active-ub"],
        );
        assert!(md.contains("Paired against L2M-Offline-FBE"), "{md}");
        let line = |label: &str| {
            md.lines()
                .find(|l| {
                    l.starts_with(&format!("| {label} |"))
                        && !l.contains("sign test")
                        && l.contains(" / ")
                })
                .unwrap_or_else(|| panic!("no paired row for {label} in {md}"))
                .to_string()
        };
        let ub = line(&spec("offline-ub").label);
        assert!(
            ub.contains("| 40 (8) | +75.0") && ub.contains("0 / 30") && ub.contains("| better |"),
            "{ub}"
        );
        let active = line(&spec("active-ub").label);
        assert!(
            active.contains("0 / 1, p = 1.000 | not distinguishable"),
            "{active}"
        );
    }

    /// A finished run is committed (records copied, index entry with label
    /// and settings) and reused from there only while its settings and
    /// episodes match.
    #[test]
    fn committed_runs_are_listed_and_reused_only_when_they_match() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            args: Args,
        }
        let root = std::env::temp_dir().join(format!("l2m-tables-commit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let committed = root.join("runs");
        let args = Cli::try_parse_from(["tables", "--committed", committed.to_str().unwrap()])
            .unwrap()
            .args;
        assert_eq!((args.limit, args.hard_limit), (220, 150));
        let spec = runs().into_iter().find(|r| r.key == "offline-fbe").unwrap();
        let recs: Vec<EpisodeRecord> = (0..3)
            .map(|i| {
                EpisodeRecord::from_episode(
                    format!("val_{i}"),
                    GoalCategory::Bed,
                    "easy",
                    &l2m_runner::SuccessRule::default(),
                    1.0,
                    true,
                    0.3,
                    4.0,
                    5.0,
                    40,
                    0,
                )
            })
            .collect();
        std::fs::create_dir_all(&root).unwrap();
        let file = root.join("episodes.jsonl");
        write_jsonl(&file, &recs).unwrap();
        let ids = ["val_0", "val_1", "val_2"];
        args.commit_run(&spec, "stamp A", &ids, &file).unwrap();
        let index: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(committed.join("index.json")).unwrap())
                .unwrap();
        assert_eq!(index["offline-fbe"]["label"], "L2M-Offline-FBE");
        assert_eq!(
            index["offline-fbe"]["episodes"],
            "offline-fbe/episodes.jsonl"
        );
        assert_eq!(
            args.committed_run(&spec, "stamp A", &ids).unwrap(),
            Some(recs.clone())
        );
        assert_eq!(args.committed_run(&spec, "stamp B", &ids).unwrap(), None);
        assert_eq!(
            args.committed_run(&spec, "stamp A", &ids[..2]).unwrap(),
            None
        );
        std::fs::remove_dir_all(&root).unwrap();
    }
}
