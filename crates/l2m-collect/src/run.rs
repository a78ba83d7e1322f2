//! A whole collection run: plan, shard, collect in parallel, write in id
//! order.

use std::path::Path;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use l2m_record::{DatasetInfo, DatasetMeta, DatasetWriter, Shard};
use l2m_world::Scene;
use l2m_world::env::SimEnv;
use l2m_world::episodes::EpisodeSet;

use crate::config::CollectConfig;
use crate::error::{CollectError, Result};
use crate::plan::{Plan, SkipCounts, plan};
use crate::sequence::{CollectedSequence, SceneData, collect_sequence_in};

/// How a run is executed (none of it changes the file, except `seed`,
/// `preset` and `shard`, which are recorded in it).
#[derive(Clone, Debug, PartialEq)]
pub struct RunOptions {
    /// The collection seed; sequence `k` draws from `Rng::derive(seed, k)`.
    pub seed: u64,
    /// Which shard of the plan to collect.
    pub shard: Shard,
    /// Worker threads (0: one per available core).
    pub threads: usize,
    /// Preset name recorded in the file (`paper`, `small`, ...).
    pub preset: String,
    /// Extra run description merged into the stored parameters (for example
    /// the split); must be identical across the shards of one run.
    pub extra: serde_json::Value,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            shard: Shard::FULL,
            threads: 0,
            preset: "default".into(),
            extra: serde_json::Value::Null,
        }
    }
}

/// Progress of a run, reported after every sequence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Sequences of this shard finished (written or given up).
    pub done: usize,
    /// Sequences of this shard in total.
    pub total: usize,
    /// Sequences written.
    pub written: usize,
    /// Time since the collection started.
    pub elapsed: Duration,
}

impl Progress {
    /// Sequences per second so far.
    pub fn rate(&self) -> f64 {
        self.done as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }

    /// Estimated time left at the current rate (`None` before the first
    /// sequence).
    pub fn eta(&self) -> Option<Duration> {
        (self.done > 0).then(|| {
            Duration::from_secs_f64((self.total - self.done) as f64 / self.rate().max(1e-9))
        })
    }
}

/// What a finished run did.
#[derive(Clone, Debug, PartialEq)]
pub struct CollectSummary {
    /// The file's metadata as written.
    pub info: DatasetInfo,
    /// Sequences of the whole plan (all shards).
    pub planned: usize,
    /// Sequences of this shard.
    pub shard_sequences: usize,
    /// What was taken over from an interrupted run of the same settings.
    pub resumed: l2m_record::Resumed,
    /// Random-pair sequences given up (no qualifying pair).
    pub given_up: usize,
    /// Blocked forward moves over all replayed trajectories (0 when the
    /// episodes were made for this agent).
    pub replay_collisions: usize,
    /// Episodes the plan left out.
    pub skipped: SkipCounts,
    /// Wall time of the collection.
    pub elapsed: Duration,
}

/// A stable 64-bit FNV-1a hash of the episodes' ids, scenes, starts and
/// paths, recorded so that shards made from different episode files do not
/// merge.
pub fn episodes_fingerprint(set: &EpisodeSet) -> u64 {
    let mut h = l2m_core::hash::Fnv1a::new();
    let mut eat = |bytes: &[u8]| {
        h.update(bytes);
        // A separator byte, so that ("ab", "c") and ("a", "bc") differ.
        h.update(&[0xff]);
    };
    for e in &set.episodes {
        eat(e.episode_id.as_bytes());
        eat(e.scene_id.as_bytes());
        for v in e.start_position.iter().chain(&e.start_rotation) {
            eat(&v.to_le_bytes());
        }
        if let Some(p) = crate::plan::episode_path(e) {
            eat(p);
        }
    }
    h.finish()
}

/// The parameters stored in the file: the config, the scene names, the
/// episodes' fingerprint and `opts.extra`.
pub fn dataset_params(
    scenes: &[Scene],
    episodes: Option<&EpisodeSet>,
    cfg: &CollectConfig,
    opts: &RunOptions,
) -> serde_json::Value {
    let names: Vec<&str> = scenes.iter().map(|s| s.name.as_str()).collect();
    serde_json::json!({
        "collect": cfg.to_json(),
        "scenes": names,
        "episodes": episodes.map(|e| serde_json::json!({
            "count": e.episodes.len(),
            "fingerprint": format!("{:016x}", episodes_fingerprint(e)),
        })),
        "run": opts.extra,
    })
}

/// Runs the whole collection: plans over `scenes` (in order) and
/// `episodes`, keeps the sequences of `opts.shard`, collects them on
/// `opts.threads` workers and writes them, in id order, into one dataset
/// file at `out` (atomically: the file appears only when complete).
/// `progress` is called after every finished sequence.
///
/// The output depends only on the scenes, episodes, config, seed, preset,
/// shard and `opts.extra`, not on the thread count; the shards `0/n ..
/// n-1/n` merged with [`l2m_record::merge_shards`] equal the `0/1` run.
pub fn collect(
    scenes: &[Scene],
    episodes: Option<&EpisodeSet>,
    cfg: &CollectConfig,
    opts: &RunOptions,
    out: &Path,
    progress: &mut dyn FnMut(&Progress),
) -> Result<CollectSummary> {
    let plan: Plan = plan(scenes, episodes, cfg)?;
    let all_specs = plan.shard(opts.shard);
    let meta = DatasetMeta {
        preset: opts.preset.clone(),
        seed: opts.seed,
        shard: opts.shard,
        steps_per_sequence: cfg.steps_per_sequence as u32,
        params: dataset_params(scenes, episodes, cfg, opts),
    };
    // An interrupted run of the same settings goes on after its last whole
    // sequence (a sequence depends only on its id and the settings).
    let (mut writer, resumed) = DatasetWriter::resume(out, meta)?;
    let specs: Vec<_> = all_specs
        .iter()
        .filter(|s| resumed.last_id.is_none_or(|last| s.sequence_id > last))
        .copied()
        .collect();
    let before = all_specs.len() - specs.len();
    let threads = if opts.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        opts.threads
    }
    .clamp(1, specs.len().max(1));
    let render_threads = if threads > 1 { 1 } else { 0 };
    let data: Vec<OnceLock<SceneData>> = scenes.iter().map(|_| OnceLock::new()).collect();
    let scene_data = |i: usize| data[i].get_or_init(|| SceneData::new(scenes[i].clone(), cfg));

    let start = Instant::now();
    let mut given_up = 0usize;
    let mut collisions = 0usize;
    let mut written = resumed.sequences as usize;
    // Each worker keeps its simulator while consecutive sequences share a
    // scene.
    let envs: Vec<Option<(usize, SimEnv)>> = (0..threads).map(|_| None).collect();
    let work = |env: &mut Option<(usize, SimEnv)>, k: usize| {
        let spec = &specs[k];
        let sd = scene_data(spec.scene);
        if env.as_ref().is_none_or(|(s, _)| *s != spec.scene) {
            let mut e =
                SimEnv::new(sd.scene.clone(), cfg.render_camera(), cfg.agent).with_noise(cfg.noise);
            e.set_render_threads(render_threads);
            *env = Some((spec.scene, e));
        }
        let Some((_, e)) = env.as_mut() else {
            unreachable!("set above")
        };
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            collect_sequence_in(e, spec, sd, episodes, cfg, opts.seed)
        }))
        .unwrap_or_else(|p| {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            Err(CollectError::Worker(format!(
                "sequence {}: {msg}",
                spec.sequence_id
            )))
        })
    };
    let sink = |k: usize, r: Result<Option<CollectedSequence>>| -> Result<()> {
        match r? {
            Some(seq) => {
                collisions += seq.collisions;
                writer.write_sequence(&seq.frames)?;
                written += 1;
            }
            None => given_up += 1,
        }
        progress(&Progress {
            done: before + k + 1,
            total: all_specs.len(),
            written,
            elapsed: start.elapsed(),
        });
        Ok(())
    };
    let delivered = l2m_core::pool::run_ordered(specs.len(), envs, work, sink)?;
    if delivered != specs.len() {
        return Err(CollectError::Worker(format!(
            "only {delivered} of {} sequences came back from the workers",
            specs.len()
        )));
    }
    let info = writer.finish()?;
    Ok(CollectSummary {
        info,
        planned: plan.sequences.len(),
        shard_sequences: all_specs.len(),
        resumed,
        given_up,
        replay_collisions: collisions,
        skipped: plan.skipped,
        elapsed: start.elapsed(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_rate_and_eta() {
        let p = Progress {
            done: 10,
            total: 40,
            written: 10,
            elapsed: Duration::from_secs(5),
        };
        assert!((p.rate() - 2.0).abs() < 1e-9);
        assert_eq!(p.eta(), Some(Duration::from_secs(15)));
        let p = Progress { done: 0, ..p };
        assert_eq!(p.eta(), None);
    }

    #[test]
    fn fingerprint_changes_with_the_paths() {
        let text = r#"{"episodes": [{"episode_id": "a", "scene_id": "s",
            "start_position": [0, 0, 0], "start_rotation": [0, 0, 0, 1],
            "object_category": "chair",
            "info": {"geodesic_distance": 1, "euclidean_distance": 1, "difficulty": "easy"},
            "shortest_paths": [[1, 1, 0]]}],
            "goals_by_category": {}, "category_to_task_category_id": {},
            "category_to_mp3d_category_id": {}}"#;
        let a: EpisodeSet = serde_json::from_str(text).unwrap();
        let mut b = a.clone();
        assert_eq!(episodes_fingerprint(&a), episodes_fingerprint(&b));
        b.episodes[0].shortest_paths = Some(vec![vec![1, 2, 0]]);
        assert_ne!(episodes_fingerprint(&a), episodes_fingerprint(&b));
        let mut c = a.clone();
        c.episodes[0].episode_id = "b".into();
        assert_ne!(episodes_fingerprint(&a), episodes_fingerprint(&c));
        let params = dataset_params(
            &[],
            Some(&a),
            &CollectConfig::default(),
            &RunOptions::default(),
        );
        assert_eq!(params["episodes"]["count"], 1);
        assert_eq!(params["collect"]["max_actions"], 150);
        assert_eq!(params["collect"]["steps_per_sequence"], 10);
    }
}
