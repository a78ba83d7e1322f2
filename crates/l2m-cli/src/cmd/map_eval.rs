//! `l2m map-eval`: map-quality evaluation of the projection baselines and
//! the learned L2M map predictors on validation crops (reference sections
//! 4.4, 5.6, 9.4 and the appendix table of section 10.5).
//!
//! The scoring (trajectories, rows, confusion matrices, the tables) is
//! `l2m_collect::map_eval`; this command loads the models, runs it on its
//! workers and writes `map_metrics.json` and `summary.md`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use l2m_collect::map_eval::{
    DEFAULT_LABEL, IMAGE_SEGM_PROJ, Layout, Models, Scored, ScoredScene, metrics_json,
    paired_markdown, paired_rows, score_tasks, summary_markdown,
};
use l2m_ensemble::models::ENSEMBLE_MANIFEST;
use l2m_ensemble::{Ensemble, ImageSegmenter, MapPredictor};
use l2m_world::agent::AgentConfig;
use l2m_world::topdown::{TopDownConfig, TopDownMaps, topdown_maps};

use crate::cmd::eval::{load_tasks, resolve_scenes, resolve_threads, scene_data};

/// The metrics file of a run folder.
pub const MAP_METRICS_FILE: &str = "map_metrics.json";

/// Joins the folders of the `n` shards of one map-eval run (`--shard i/n`)
/// into `out`: the per-house matrices summed, then the tables, the paired
/// differences and `map_metrics.json` made from them as the unsharded run
/// makes them (its run time aside). Returns the summary.
pub fn merge_shards(out: &Path, inputs: &[PathBuf]) -> Result<String> {
    let mut base: Option<serde_json::Value> = None;
    let mut seen = BTreeSet::new();
    let mut merged: Option<(Layout, Scored)> = None;
    for dir in inputs {
        let file = dir.join(MAP_METRICS_FILE);
        let doc: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(&file)
                .with_context(|| format!("reading {}", file.display()))?,
        )
        .with_context(|| format!("{}: invalid JSON", file.display()))?;
        let shard = &doc["run"]["shard"];
        let (i, n) = (shard[0].as_u64(), shard[1].as_u64());
        let (Some(i), Some(n)) = (i, n) else {
            bail!(
                "{}: no `run.shard` [i, n] (written by map-eval --shard)",
                file.display()
            );
        };
        let key = |d: &serde_json::Value| {
            (
                d["run"]["episodes"].clone(),
                d["run"]["max_frames"].clone(),
                d["run"]["noise"].clone(),
                d["models"].clone(),
                d["run"]["shard"][1].clone(),
            )
        };
        if let Some(b) = &base
            && key(b) != key(&doc)
        {
            bail!(
                "{} is not a shard of the run in {} (other episodes, models, max frames or shard count)",
                dir.display(),
                inputs[0].display()
            );
        }
        if !seen.insert(i) {
            bail!("{}: shard {i}/{n} is given twice", dir.display());
        }
        let names: Vec<(String, String)> = doc["methods"]
            .as_array()
            .map(|a| {
                a.iter()
                    .map(|m| {
                        (
                            m["name"].as_str().unwrap_or_default().to_string(),
                            m["kind"].as_str().unwrap_or_default().to_string(),
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
        let labels: Vec<String> = doc["models"]["predictors"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|p| p["label"].as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_default();
        let segmenter = names.iter().any(|(name, _)| name == IMAGE_SEGM_PROJ);
        let layout = Layout::new(segmenter, &labels)?;
        let want: Vec<(String, String)> = layout
            .rows
            .iter()
            .map(|r| {
                let kind = serde_json::to_value(r.kind).unwrap_or_default();
                (
                    r.name.clone(),
                    kind.as_str().unwrap_or_default().to_string(),
                )
            })
            .collect();
        if names != want {
            bail!(
                "{}: its rows are not those of a map-eval run with these models",
                file.display()
            );
        }
        let (_, total) = merged.get_or_insert_with(|| {
            let empty = Scored::new(&layout);
            (layout.clone(), empty)
        });
        let houses = doc["houses"]
            .as_object()
            .with_context(|| format!("{}: no per-house matrices", file.display()))?;
        for (h, v) in houses {
            let conf = v["confusion"]
                .as_array()
                .with_context(|| format!("{}: houses.{h}.confusion", file.display()))?;
            let mut m = layout.matrices();
            if conf.len() != m.m.len() {
                bail!(
                    "{}: houses.{h}.confusion has {} rows, expected {}",
                    file.display(),
                    conf.len(),
                    m.m.len()
                );
            }
            for (c, row) in m.m.iter_mut().zip(conf) {
                let counts: Vec<u64> = serde_json::from_value(row.clone())
                    .with_context(|| format!("{}: houses.{h}.confusion", file.display()))?;
                if counts.len() != c.counts.len() {
                    bail!(
                        "{}: houses.{h}: a matrix of {} counts, expected {}",
                        file.display(),
                        counts.len(),
                        c.counts.len()
                    );
                }
                c.counts = counts;
            }
            m.frames = v["frames"].as_u64().unwrap_or(0) as usize;
            let episodes = v["episodes"].as_u64().unwrap_or(0) as usize;
            total.add_house(&layout, h, &m, episodes)?;
        }
        base.get_or_insert(doc);
    }
    let (Some(base), Some((layout, scored))) = (base, merged) else {
        bail!("merge needs at least one map-eval shard folder");
    };
    let n = base["run"]["shard"][1].as_u64().unwrap_or(1);
    let missing: Vec<String> = (0..n)
        .filter(|i| !seen.contains(i))
        .map(|i| format!("{i}/{n}"))
        .collect();
    if !missing.is_empty() {
        bail!(
            "the map-eval run has {n} shards; missing {}",
            missing.join(", ")
        );
    }
    let opts = l2m_runner::BootstrapOptions::default();
    let paired = paired_rows(&layout, &scored, &opts)?;
    let mut doc = metrics_json(
        &layout,
        &scored,
        &paired,
        Some(base["models"].clone()).filter(|m| !m.is_null()),
    );
    doc["run"] = serde_json::json!({
        "episodes": base["run"]["episodes"],
        "shard": [0, 1],
        "max_frames": base["run"]["max_frames"],
    });
    if !base["run"]["noise"].is_null() {
        doc["run"]["noise"] = base["run"]["noise"].clone();
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    l2m_core::fsio::write_atomic(
        out.join(MAP_METRICS_FILE),
        serde_json::to_string_pretty(&doc)?.as_bytes(),
    )?;
    let episodes: usize = scored.episodes.values().sum();
    let mut md = summary_markdown(&layout, &scored.all, episodes);
    md.push_str(&paired_markdown(&paired, scored.houses.len(), &opts));
    md.push_str(&format!("\nMerged from {} shards.\n", inputs.len()));
    l2m_core::fsio::write_atomic(out.join("summary.md"), md.as_bytes())?;
    Ok(md)
}

/// The bundled ensemble, relative to the `datasets/` folder.
pub const DEFAULT_PREDICTOR: &str = "models/small/offline";

/// Evaluate the map quality of the projection baselines and the L2M map
/// predictors; write `map_metrics.json` and `summary.md`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    noise: crate::noise_args::NoiseArgs,
    /// Output folder.
    #[arg(long, default_value = "out/map-eval")]
    out: PathBuf,
    /// Use only N episodes, evenly spaced over the file.
    #[arg(long)]
    limit: Option<usize>,
    /// Episode file (default: the default validation episodes).
    #[arg(long)]
    episodes: Option<PathBuf>,
    /// Folder with the scene files the episodes name.
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// Most frames scored per trajectory.
    #[arg(long, default_value_t = 500)]
    max_frames: usize,
    /// Worker threads (0: one per core). Each worker loads its own copy of
    /// the models.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// A trained ensemble directory (`ensemble.json`), as `DIR` or
    /// `NAME=DIR`; repeat `NAME=DIR` to score several ensembles in one run.
    /// A NAME becomes the row `L2M-NAME` (kept as is when it already starts
    /// with `L2M`). Default: the bundled `datasets/models/small/offline`.
    #[arg(long = "predictor", value_name = "[NAME=]DIR")]
    predictors: Vec<String>,
    /// Row name of a single predictor given as a plain DIR (or of the
    /// default one), e.g. `L2M-Active`.
    #[arg(long)]
    label: Option<String>,
    /// The image segmenter directory (`segmenter.json`). Default: the one
    /// the first ensemble's manifest names (key `segmenter`, relative to the
    /// ensemble directory), else the `segmenter` folder beside it.
    #[arg(long)]
    segmenter: Option<PathBuf>,
    /// Score only the four projection baselines (no models loaded).
    #[arg(long)]
    baselines_only: bool,
    /// cpu, gpu or auto (the backend of the learned models).
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Score only shard i of n (episode k of the run when k mod n = i);
    /// `l2m merge` sums the n shard folders into the unsharded run's.
    #[arg(long, default_value = "0/1")]
    shard: l2m_record::Shard,
}

/// A predictor to score: its row name and directory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PredictorSpec {
    /// Row name (e.g. `L2M-Offline`).
    pub label: String,
    /// The ensemble directory.
    pub dir: PathBuf,
}

/// The row name of `NAME=DIR`: `L2M-NAME`, or NAME itself when it already
/// starts with `L2M`.
pub fn row_label(name: &str) -> String {
    if name.starts_with("L2M") {
        name.to_string()
    } else {
        format!("L2M-{name}")
    }
}

/// Parses the `--predictor` values: none gives `default_dir` named `label`
/// (or [`DEFAULT_LABEL`]); a single plain `DIR` is named `label` (or
/// [`DEFAULT_LABEL`]); `NAME=DIR` values are named by [`row_label`] and
/// exclude `--label`.
pub fn parse_predictors(
    values: &[String],
    label: Option<&str>,
    default_dir: &Path,
) -> Result<Vec<PredictorSpec>> {
    let plain_label = || label.unwrap_or(DEFAULT_LABEL).to_string();
    if values.is_empty() {
        return Ok(vec![PredictorSpec {
            label: plain_label(),
            dir: default_dir.to_path_buf(),
        }]);
    }
    let mut out = Vec::new();
    let mut seen = BTreeSet::new();
    for v in values {
        let named = v
            .split_once('=')
            .filter(|(n, _)| !n.is_empty() && !n.contains(['/', '\\']));
        let spec = match named {
            Some((name, dir)) => {
                if label.is_some() {
                    bail!(
                        "--label names a single plain --predictor DIR; `{v}` already names its row (NAME=DIR)"
                    );
                }
                if dir.is_empty() {
                    bail!("--predictor `{v}`: expected NAME=DIR with a directory after `=`");
                }
                PredictorSpec {
                    label: row_label(name),
                    dir: PathBuf::from(dir),
                }
            }
            None => {
                if values.len() > 1 {
                    bail!(
                        "--predictor `{v}`: with several predictors each must be NAME=DIR so the rows have distinct names"
                    );
                }
                PredictorSpec {
                    label: plain_label(),
                    dir: PathBuf::from(v),
                }
            }
        };
        if !seen.insert(spec.label.clone()) {
            bail!("two predictors are both named `{}`", spec.label);
        }
        out.push(spec);
    }
    Ok(out)
}

/// The segmenter directory: `explicit`, else the `segmenter` key of the
/// first ensemble's manifest (relative to its directory), else a
/// `segmenter` folder beside that ensemble holding `segmenter.json`.
pub fn resolve_segmenter(explicit: Option<&Path>, predictor_dir: &Path) -> Result<PathBuf> {
    if let Some(p) = explicit {
        return Ok(p.to_path_buf());
    }
    let manifest = predictor_dir.join(ENSEMBLE_MANIFEST);
    if let Ok(text) = std::fs::read_to_string(&manifest) {
        let v: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: invalid JSON", manifest.display()))?;
        if let Some(s) = v.get("segmenter").and_then(|s| s.as_str()) {
            return Ok(predictor_dir.join(s));
        }
    }
    let sibling = predictor_dir
        .parent()
        .map(|p| p.join("segmenter"))
        .unwrap_or_else(|| PathBuf::from("segmenter"));
    if sibling
        .join(l2m_ensemble::models::SEGMENTER_MANIFEST)
        .is_file()
    {
        return Ok(sibling);
    }
    bail!(
        "no segmenter for the ensemble {}: its manifest names none and {} holds no {}; pass --segmenter DIR",
        predictor_dir.display(),
        sibling.display(),
        l2m_ensemble::models::SEGMENTER_MANIFEST
    )
}

/// Where the models come from.
#[derive(Clone, Debug)]
pub struct ModelPaths {
    /// The segmenter directory.
    pub segmenter: PathBuf,
    /// The predictors.
    pub predictors: Vec<PredictorSpec>,
}

impl ModelPaths {
    /// Loads one worker's copy of every model on `backend`.
    pub fn load(&self, backend: &std::sync::Arc<dyn l2m_nn::Backend>) -> Result<Models> {
        let seg = ImageSegmenter::load(&self.segmenter, backend.clone())
            .with_context(|| format!("loading the segmenter {}", self.segmenter.display()))?;
        let mut predictors: Vec<Box<dyn MapPredictor + Send>> = Vec::new();
        for p in &self.predictors {
            let e = Ensemble::load(&p.dir, backend.clone()).with_context(|| {
                format!("loading the ensemble {} ({})", p.dir.display(), p.label)
            })?;
            predictors.push(Box::new(e));
        }
        Ok(Models {
            segmenter: Some(Box::new(seg)),
            predictors,
        })
    }
}

impl Args {
    fn model_paths(&self) -> Result<Option<ModelPaths>> {
        if self.baselines_only {
            if !self.predictors.is_empty() || self.segmenter.is_some() || self.label.is_some() {
                bail!("--baselines-only excludes --predictor, --segmenter and --label");
            }
            return Ok(None);
        }
        let default_dir = crate::data::datasets_dir().join(DEFAULT_PREDICTOR);
        let predictors = parse_predictors(&self.predictors, self.label.as_deref(), &default_dir)?;
        for p in &predictors {
            let m = p.dir.join(ENSEMBLE_MANIFEST);
            if !m.is_file() {
                let hint = if self.predictors.is_empty() {
                    format!(
                        "the bundled small ensemble is made by `l2m train-segmenter --data TRAIN.mcap --out {seg}` then `l2m train --data TRAIN.mcap --segmenter {seg} --out {dir}` (see datasets/README.md); or pass --predictor DIR, or --baselines-only",
                        seg = default_dir.with_file_name("segmenter").display(),
                        dir = default_dir.display()
                    )
                } else {
                    "train one with `l2m train --out DIR`".to_string()
                };
                bail!(
                    "no trained ensemble for {}: {} does not exist; {hint}",
                    p.label,
                    m.display()
                );
            }
        }
        let segmenter = resolve_segmenter(self.segmenter.as_deref(), &predictors[0].dir)?;
        Ok(Some(ModelPaths {
            segmenter,
            predictors,
        }))
    }

    /// Runs the command.
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        let threads = resolve_threads(self.threads);
        for f in [MAP_METRICS_FILE, "summary.md"] {
            l2m_core::fsio::check_output_file(self.out.join(f))?;
        }
        let paths = self.model_paths()?;
        let (all_tasks, _) = load_tasks(self.episodes.as_deref(), self.limit)?;
        let run_ids: Vec<String> = all_tasks.iter().map(|t| t.episode_id.clone()).collect();
        let tasks: Vec<_> = all_tasks
            .into_iter()
            .enumerate()
            .filter(|(k, _)| self.shard.contains(*k as u64))
            .map(|(_, t)| t)
            .collect();
        let workers = threads.clamp(1, tasks.len().max(1));
        let (layout, models) = match &paths {
            None => (
                Layout::new(false, &[])?,
                (0..workers).map(|_| Models::default()).collect(),
            ),
            Some(p) => {
                let device: l2m_nn::Device = self.device.parse()?;
                let backend = l2m_nn::backend_for(device)?;
                let models = (0..workers)
                    .map(|_| p.load(&backend))
                    .collect::<Result<Vec<_>>>()?;
                let labels: Vec<String> = p.predictors.iter().map(|s| s.label.clone()).collect();
                (Layout::new(true, &labels)?, models)
            }
        };
        let body = AgentConfig::default();
        let scenes = scene_data(
            resolve_scenes(&tasks, self.scenes.as_deref())?,
            &body,
            threads,
        );
        let tds: BTreeMap<String, TopDownMaps> = scenes
            .iter()
            .map(|(id, sd)| {
                (
                    id.clone(),
                    topdown_maps(&sd.scene, &TopDownConfig::default()),
                )
            })
            .collect();
        eprintln!(
            "[map-eval] {} episodes over {} scenes, {} rows, {workers} workers, ready in {:.1} s",
            tasks.len(),
            scenes.len(),
            layout.rows.len(),
            t0.elapsed().as_secs_f32()
        );

        let t_run = Instant::now();
        let bar = crate::progress::Progress::new("map-eval", tasks.len() as u64, "episodes");
        let noise = self.noise.noise()?;
        let scene = |id: &str| {
            Some(ScoredScene {
                scene: &scenes.get(id)?.scene,
                nav: &scenes.get(id)?.nav,
                topdown: tds.get(id)?,
                noise,
            })
        };
        let scored = score_tasks(
            &tasks,
            scene,
            self.max_frames,
            &layout,
            models,
            |done, _, frames| {
                let secs = t_run.elapsed().as_secs_f64().max(1e-9);
                bar.update(done as u64, format!("{:.1} frames/s", frames as f64 / secs));
            },
        )?;
        let secs = t_run.elapsed().as_secs_f64();

        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating {}", self.out.display()))?;
        let models_doc = paths.as_ref().map(|p| {
            serde_json::json!({
                "segmenter": p.segmenter.display().to_string(),
                "predictors": p.predictors.iter().map(|s| serde_json::json!({
                    "label": s.label,
                    "dir": s.dir.display().to_string(),
                })).collect::<Vec<_>>(),
            })
        });
        let all = &scored.all;
        let opts = l2m_runner::BootstrapOptions::default();
        let paired = paired_rows(&layout, &scored, &opts)?;
        let mut doc = metrics_json(&layout, &scored, &paired, models_doc);
        doc["run"] = serde_json::json!({
            "episodes": run_ids,
            "shard": [self.shard.index(), self.shard.count()],
            "max_frames": self.max_frames,
        });
        if !noise.is_off() {
            doc["run"]["noise"] = serde_json::to_value(noise)?;
        }
        doc["seconds"] = serde_json::json!(secs);
        doc["frames_per_second"] = serde_json::json!(all.frames as f64 / secs.max(1e-9));
        let json_path = self.out.join(MAP_METRICS_FILE);
        l2m_core::fsio::write_atomic(&json_path, serde_json::to_string_pretty(&doc)?.as_bytes())?;
        let mut md = summary_markdown(&layout, all, tasks.len());
        if !noise.is_off() {
            md.push_str(&format!("\nNoise: {}.\n", noise.describe()));
        }
        md.push_str(&paired_markdown(&paired, scored.houses.len(), &opts));
        if let Some(p) = &paths {
            md.push_str(&format!("Segmenter: `{}`.", p.segmenter.display()));
            for s in &p.predictors {
                md.push_str(&format!(" {}: `{}`.", s.label, s.dir.display()));
            }
            md.push('\n');
        }
        md.push_str(&format!(
            "\nRun: `{}` in {:.1} s ({:.1} frames/s, {workers} workers).\n",
            std::env::args().collect::<Vec<_>>().join(" "),
            secs,
            all.frames as f64 / secs.max(1e-9)
        ));
        let md_path = self.out.join("summary.md");
        l2m_core::fsio::write_atomic(&md_path, md.as_bytes())?;
        println!("{md}");
        eprintln!(
            "[map-eval] wrote {} and {}",
            json_path.display(),
            md_path.display()
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::collections::VecDeque;
    use std::sync::{Arc, OnceLock};

    use l2m_core::image::RgbImage;
    use l2m_ensemble::SEGMENTER_IMAGE_SIZE;
    use l2m_ensemble::models::{
        MANIFEST_FORMAT, SEGMENTER_FILE, SEGMENTER_MANIFEST, member_file, predictor_config,
        segmenter_config,
    };
    use l2m_ensemble::{Manifest, MemberProbs, Preset};
    use l2m_nn::model::Model;
    use l2m_projection::{downsample_area, semantic_histogram};

    use l2m_collect::map_eval::{
        IMAGE_SEGM_PROJ, Kind, Matrices, projected_segmentation, score_episode, walk_trajectory,
    };
    use l2m_core::classes::{NUM_OCCUPANCY, NUM_SEMANTIC};
    use l2m_core::{CameraIntrinsics, EgoGrid};
    use l2m_ensemble::Segmenter;
    use l2m_projection::ProjectionParams;
    use l2m_runner::ConfusionMatrix;
    use l2m_world::episodes::EpisodeTask;

    use super::*;
    use crate::cmd::eval::SceneData;

    const CELLS: usize = 64 * 64;
    const FRAMES: usize = 5;

    /// The first default validation episode, its scene and top-down maps
    /// (built once for all tests).
    fn episode() -> &'static (EpisodeTask, SceneData, TopDownMaps) {
        static E: OnceLock<(EpisodeTask, SceneData, TopDownMaps)> = OnceLock::new();
        E.get_or_init(|| {
            let (tasks, _) = load_tasks(None, Some(1)).expect("default episodes");
            let t = tasks.into_iter().next().expect("one episode");
            let scenes = resolve_scenes(std::slice::from_ref(&t), None).expect("scene");
            let mut sd = scene_data(scenes, &AgentConfig::default(), 1);
            let sd = sd.remove(&t.scene_id).expect("scene data");
            let td = topdown_maps(&sd.scene, &TopDownConfig::default());
            (t, sd, td)
        })
    }

    /// A predictor whose members output the one-hot ground truth of the
    /// frames it is given, in trajectory order.
    struct GtPredictor {
        gt: VecDeque<(Vec<u8>, Vec<u8>)>,
        members: usize,
    }

    fn one_hot(labels: &[u8], classes: usize) -> Vec<f32> {
        let n = labels.len();
        let mut p = vec![0.0; classes * n];
        for (i, &l) in labels.iter().enumerate() {
            p[l as usize * n + i] = 1.0;
        }
        p
    }

    impl MapPredictor for GtPredictor {
        fn n_members(&self) -> usize {
            self.members
        }
        fn predict_members(
            &mut self,
            occ: &[f32],
            segm: &[f32],
            size: usize,
        ) -> Result<MemberProbs, l2m_ensemble::ModelError> {
            assert_eq!(occ.len(), 3 * size * size, "occupancy input shape");
            assert_eq!(segm.len(), 27 * size * size, "segmentation input shape");
            let (o, s) = self.gt.pop_front().expect("one GT crop per frame");
            Ok(MemberProbs {
                size,
                occ: vec![one_hot(&o, NUM_OCCUPANCY); self.members],
                sem: vec![one_hot(&s, NUM_SEMANTIC); self.members],
            })
        }
    }

    /// A segmenter that labels every pixel with one class.
    struct ConstSegmenter(u8);

    impl Segmenter for ConstSegmenter {
        fn classes(&self) -> usize {
            NUM_SEMANTIC
        }
        fn segment(&mut self, rgb: &RgbImage) -> Result<Vec<f32>, l2m_ensemble::ModelError> {
            assert_eq!((rgb.width, rgb.height), (128, 128), "segmenter input size");
            let n = rgb.width * rgb.height;
            let mut p = vec![0.0; NUM_SEMANTIC * n];
            p[self.0 as usize * n..(self.0 as usize + 1) * n].fill(1.0);
            Ok(p)
        }
    }

    fn row<'a>(layout: &Layout, all: &'a Matrices, name: &str, kind: Kind) -> &'a ConfusionMatrix {
        let i = layout
            .rows
            .iter()
            .position(|r| r.name == name && r.kind == kind)
            .unwrap_or_else(|| panic!("no {kind:?} row {name}"));
        &all.m[i]
    }

    fn scored(e: &'static (EpisodeTask, SceneData, TopDownMaps)) -> ScoredScene<'static> {
        let (_, sd, td) = e;
        ScoredScene {
            scene: &sd.scene,
            nav: &sd.nav,
            topdown: td,
            noise: Default::default(),
        }
    }

    fn off_diagonal(m: &ConfusionMatrix) -> u64 {
        m.total() - (0..m.classes).map(|k| m.get(k, k)).sum::<u64>()
    }

    #[test]
    fn layout_follows_the_appendix_table() {
        let labels = vec!["L2M-Offline".to_string(), "L2M-Active".to_string()];
        let l = Layout::new(true, &labels).unwrap();
        let got: Vec<(&str, Kind)> = l.rows.iter().map(|r| (r.name.as_str(), r.kind)).collect();
        use Kind::*;
        assert_eq!(
            got,
            vec![
                ("Depth Proj.", Occupancy),
                ("Multi-view Depth Proj.", Occupancy),
                ("L2M-Offline", Occupancy),
                ("L2M-Active", Occupancy),
                ("Image Segm. Proj.", Semantic),
                ("Sem. Sensor Proj.", Semantic),
                ("Multi-view Sem. Sensor Proj.", Semantic),
                ("L2M-Offline", Semantic),
                ("L2M-Offline (multi-view)", Semantic),
                ("L2M-Active", Semantic),
                ("L2M-Active (multi-view)", Semantic),
            ]
        );
        let base = Layout::new(false, &[]).unwrap();
        assert_eq!(base.rows.len(), 4);
        assert!(Layout::new(false, &labels).is_err());
    }

    #[test]
    fn predictor_arguments() {
        let d = Path::new("/models/offline");
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let p = parse_predictors(&[], None, d).unwrap();
        assert_eq!(
            p,
            vec![PredictorSpec {
                label: "L2M-Offline".into(),
                dir: d.into()
            }]
        );
        let p = parse_predictors(&s(&["a/b"]), Some("L2M-Active"), d).unwrap();
        assert_eq!(
            p,
            vec![PredictorSpec {
                label: "L2M-Active".into(),
                dir: "a/b".into()
            }]
        );
        let p =
            parse_predictors(&s(&["Offline=x", "L2M-BALD=y", "Active=./a=b"]), None, d).unwrap();
        let labels: Vec<&str> = p.iter().map(|p| p.label.as_str()).collect();
        assert_eq!(labels, ["L2M-Offline", "L2M-BALD", "L2M-Active"]);
        assert_eq!(p[2].dir, PathBuf::from("./a=b"));
        // A path with `=` in a folder name is a plain directory.
        let p = parse_predictors(&s(&["out/x=1/ens"]), None, d).unwrap();
        assert_eq!(p[0].dir, PathBuf::from("out/x=1/ens"));
        assert!(parse_predictors(&s(&["a", "b"]), None, d).is_err());
        assert!(parse_predictors(&s(&["A=x"]), Some("L2M-Active"), d).is_err());
        assert!(parse_predictors(&s(&["A=x", "L2M-A=y"]), None, d).is_err());
        assert!(parse_predictors(&s(&["A="]), None, d).is_err());
    }

    #[test]
    fn segmenter_input_matches_the_collection() {
        assert_eq!(
            SEGMENTER_IMAGE_SIZE,
            l2m_collect::CollectConfig::default().image_size
        );
        assert_eq!(
            l2m_collect::CollectConfig::default().image_mode,
            l2m_collect::ImageMode::Downsample
        );
    }

    /// The projected segmentation equals the training recipe of
    /// `project_dataset` applied to the collection's stored frame
    /// (area-downsampled RGB, nearest-resized depth, camera at 128).
    #[test]
    fn projected_segmentation_is_the_training_recipe() {
        let e = episode();
        let mut seg = ConstSegmenter(5);
        let mut checked = 0;
        walk_trajectory(&e.0, scored(e), 2, |f| {
            let got = projected_segmentation(&mut seg, f.obs, f.camera, f.grid).unwrap();
            let depth = l2m_projection::resize_nearest(&f.obs.depth, 128, 128);
            let cam = CameraIntrinsics::default().with_size(128, 128);
            let labels = seg
                .segment_labels(&downsample_area(&f.obs.rgb, 128, 128))
                .unwrap();
            let want = semantic_histogram(
                &labels,
                &depth,
                &cam,
                &ProjectionParams::default(),
                &EgoGrid::new(64, l2m_core::grid::CELL_SIZE),
                NUM_SEMANTIC,
            )
            .unwrap();
            assert_eq!(got, want.data);
            checked += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!(checked, 2);
    }

    /// A predictor that returns the ground truth scores 100% on its rows;
    /// every row counts frames x 64 x 64 cells.
    #[test]
    fn ground_truth_predictor_scores_perfectly() {
        let e = episode();
        let task = &e.0;
        let mut gt = VecDeque::new();
        let n = walk_trajectory(task, scored(e), FRAMES, |f| {
            gt.push_back((f.gt_occ.to_vec(), f.gt_sem.to_vec()));
            Ok(())
        })
        .unwrap();
        assert!(n > 1, "the episode has several frames");
        let chair = l2m_core::SemanticClass::Chair.index() as u8;
        let mut models = Models {
            segmenter: Some(Box::new(ConstSegmenter(chair))),
            predictors: vec![Box::new(GtPredictor { gt, members: 2 })],
        };
        let layout = Layout::new(true, &["L2M-Test".to_string()]).unwrap();
        let all = score_episode(task, scored(e), FRAMES, &layout, &mut models).unwrap();
        assert_eq!(all.frames, n);
        for (r, m) in layout.rows.iter().zip(&all.m) {
            assert_eq!(m.total(), (n * CELLS) as u64, "row {}", r.name);
        }
        let occ = row(&layout, &all, "L2M-Test", Kind::Occupancy);
        let sem = row(&layout, &all, "L2M-Test", Kind::Semantic);
        assert_eq!(off_diagonal(occ), 0);
        assert_eq!(off_diagonal(sem), 0);
        assert_eq!(occ.pixel_accuracy(), 1.0);
        for c in occ.occupancy_scores().per_class {
            if occ.row_sum(c.class) > 0 {
                assert!((c.iou - 1.0).abs() < 1e-9 && (c.f1 - 1.0).abs() < 1e-9);
            }
        }
        // The baselines are not perfect on the same frames.
        let depth = row(&layout, &all, "Depth Proj.", Kind::Occupancy);
        assert!(off_diagonal(depth) > 0);
        // Fusing perfect frames is better than fusing the semantic sensor's.
        let mv = row(&layout, &all, "L2M-Test (multi-view)", Kind::Semantic);
        let sensor = row(
            &layout,
            &all,
            "Multi-view Sem. Sensor Proj.",
            Kind::Semantic,
        );
        assert!(mv.pixel_accuracy() > 0.9, "{}", mv.pixel_accuracy());
        assert!(mv.pixel_accuracy() > sensor.pixel_accuracy());
        // The constant segmenter's projection predicts only that class
        // where points land, void elsewhere.
        let img = row(&layout, &all, IMAGE_SEGM_PROJ, Kind::Semantic);
        for p in 0..img.classes {
            if p != 0 && p != chair as usize {
                assert_eq!(img.col_sum(p), 0, "class {p} predicted");
            }
        }
        assert!(img.col_sum(chair as usize) > 0);
        let md = summary_markdown(&layout, &all, 1);
        assert!(md.contains("| L2M-Test | 100.0 |"), "{md}");
        assert!(md.contains("| L2M-Test (multi-view) |"));
    }

    fn temp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("l2m-map-eval-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn manifest(kind: &str, files: Vec<String>) -> Manifest {
        Manifest {
            format: MANIFEST_FORMAT.into(),
            kind: kind.into(),
            preset: Preset::Small,
            width: 0.125,
            segm_channels: 1,
            members: files.len(),
            files,
            training: Vec::new(),
            digests: Vec::new(),
        }
    }

    /// Randomly initialised models written as a segmenter folder and an
    /// ensemble folder side by side: the CLI loader finds the segmenter
    /// beside the ensemble and every row counts every cell.
    #[test]
    fn saved_random_models_load_and_score() {
        let root = temp_dir("models");
        let backend: Arc<dyn l2m_nn::Backend> = l2m_nn::backend_for(l2m_nn::Device::Cpu).unwrap();
        let seg_dir = root.join("segmenter");
        let ens_dir = root.join("offline");
        std::fs::create_dir_all(&seg_dir).unwrap();
        std::fs::create_dir_all(&ens_dir).unwrap();
        Model::new(segmenter_config(0.125), 1, backend.clone())
            .unwrap()
            .save(&seg_dir.join(SEGMENTER_FILE))
            .unwrap();
        manifest("segmenter", vec![SEGMENTER_FILE.into()])
            .write(&seg_dir.join(SEGMENTER_MANIFEST))
            .unwrap();
        for k in 0..2 {
            Model::new(predictor_config(0.125), 10 + k as u64, backend.clone())
                .unwrap()
                .save(&ens_dir.join(member_file(k)))
                .unwrap();
        }
        manifest("ensemble", (0..2).map(member_file).collect())
            .write(&ens_dir.join(ENSEMBLE_MANIFEST))
            .unwrap();

        assert_eq!(resolve_segmenter(None, &ens_dir).unwrap(), seg_dir);
        let paths = ModelPaths {
            segmenter: resolve_segmenter(None, &ens_dir).unwrap(),
            predictors: parse_predictors(&[ens_dir.display().to_string()], None, &ens_dir).unwrap(),
        };
        let mut models = paths.load(&backend).unwrap();
        assert_eq!(models.predictors[0].n_members(), 2);
        let layout = Layout::new(true, &[DEFAULT_LABEL.to_string()]).unwrap();
        let e = episode();
        let all = score_episode(&e.0, scored(e), 2, &layout, &mut models).unwrap();
        assert_eq!(all.frames, 2);
        assert_eq!(all.m.len(), 8);
        for (r, m) in layout.rows.iter().zip(&all.m) {
            assert_eq!(m.total(), (2 * CELLS) as u64, "row {}", r.name);
        }
        let mut scored = Scored::new(&layout);
        scored.add(&layout, &e.0.scene_id, &all).unwrap();
        let paired =
            paired_rows(&layout, &scored, &l2m_runner::BootstrapOptions::default()).unwrap();
        // Every row but the two references is paired with its reference.
        assert_eq!(paired.len(), layout.rows.len() - 2);
        let doc = metrics_json(
            &layout,
            &scored,
            &paired,
            Some(serde_json::json!({"predictors": [{"label": paths.predictors[0].label}]})),
        );
        assert_eq!(doc["episodes"], 1);
        assert_eq!(doc["houses"][&e.0.scene_id]["frames"], 2);
        let names: Vec<&str> = doc["methods"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["name"].as_str().unwrap())
            .collect();
        assert!(names.contains(&"L2M-Offline (multi-view)"));
        assert_eq!(doc["models"]["predictors"][0]["label"], "L2M-Offline");

        // A manifest naming its segmenter wins over the sibling folder.
        let mut v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(ens_dir.join(ENSEMBLE_MANIFEST)).unwrap(),
        )
        .unwrap();
        v["segmenter"] = "../elsewhere".into();
        std::fs::write(ens_dir.join(ENSEMBLE_MANIFEST), v.to_string()).unwrap();
        assert_eq!(
            resolve_segmenter(None, &ens_dir).unwrap(),
            ens_dir.join("../elsewhere")
        );
        assert!(resolve_segmenter(None, &root.join("nowhere/ens")).is_err());
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_missing_predictor_is_named_in_the_error() {
        let args = Args {
            noise: Default::default(),
            out: PathBuf::from("unused"),
            limit: None,
            episodes: None,
            scenes: None,
            max_frames: 1,
            threads: 1,
            predictors: vec!["Active=/nonexistent/ens".into()],
            label: None,
            segmenter: None,
            baselines_only: false,
            device: "cpu".into(),
            shard: l2m_record::Shard::FULL,
        };
        let e = format!("{:#}", args.model_paths().unwrap_err());
        assert!(e.contains("/nonexistent/ens/ensemble.json"), "{e}");
        assert!(e.contains("L2M-Active"), "{e}");
    }
}
