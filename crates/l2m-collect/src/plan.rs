//! The work of a run, fixed before anything is distributed: one
//! [`SequenceSpec`] per sequence, with its id, scene and trajectory.
//!
//! Sequence ids are consecutive over the whole plan (scenes in the given
//! order; within a scene, episodes in file order, window 0 of every episode,
//! then window 1, ...), so they do not depend on threads or shards;
//! `--shard i/n` takes the specs whose id is `i` modulo `n`.

use std::collections::HashMap;

use l2m_core::Action;
use l2m_record::Shard;
use l2m_world::Scene;
use l2m_world::episodes::{Episode, EpisodeSet};

use crate::config::{CollectConfig, TrajectorySource};
use crate::error::{CollectError, Result};

/// Where one sequence's trajectory comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SequenceSource {
    /// Episode `episode` (index into the episode set) replayed, window
    /// `window` of it.
    Episode {
        /// Index into [`EpisodeSet::episodes`].
        episode: usize,
        /// Which of the episode's windows.
        window: usize,
    },
    /// The `pair`-th random pair of the scene.
    RandomPair {
        /// Index among the scene's random pairs.
        pair: usize,
    },
}

/// One unit of work: one sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SequenceSpec {
    /// The sequence id (its position in the whole plan).
    pub sequence_id: u64,
    /// Index of the scene in the run's scene list.
    pub scene: usize,
    /// The trajectory.
    pub source: SequenceSource,
}

/// Why an episode was not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SkipReason {
    /// The path has fewer than `min_actions` actions.
    TooShort,
    /// The path has more than `max_actions` actions.
    TooLong,
    /// The episode has no stored shortest path.
    NoPath,
}

/// Episodes left out of a plan, by reason.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct SkipCounts {
    /// Paths shorter than `min_actions`.
    pub too_short: usize,
    /// Paths longer than `max_actions`.
    pub too_long: usize,
    /// Episodes without `shortest_paths`.
    pub no_path: usize,
    /// Episodes of scenes that are not in the run's scene list.
    pub other_scene: usize,
    /// Sequences beyond `sequences_per_scene`.
    pub capped: usize,
}

/// The sequences of a run.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Plan {
    /// Every sequence of the unsharded run, ids `0, 1, ...`.
    pub sequences: Vec<SequenceSpec>,
    /// Episodes passing the skip rules.
    pub eligible_episodes: usize,
    /// What was left out.
    pub skipped: SkipCounts,
}

impl Plan {
    /// The sequences of shard `shard`, in id order.
    pub fn shard(&self, shard: Shard) -> Vec<SequenceSpec> {
        self.sequences
            .iter()
            .filter(|s| shard.contains(s.sequence_id))
            .copied()
            .collect()
    }
}

/// The stored path of `episode` (`shortest_paths[0]`), if any.
pub fn episode_path(episode: &Episode) -> Option<&[u8]> {
    episode
        .shortest_paths
        .as_ref()
        .and_then(|p| p.first())
        .map(Vec::as_slice)
}

/// The skip rule of the reference (section 8.1): paths with fewer than
/// `min_actions` or more than `max_actions` actions (STOP included) are
/// not used.
pub fn skip_reason(actions: Option<usize>, cfg: &CollectConfig) -> Option<SkipReason> {
    match actions {
        None => Some(SkipReason::NoPath),
        Some(n) if n < cfg.min_actions => Some(SkipReason::TooShort),
        Some(n) if n > cfg.max_actions => Some(SkipReason::TooLong),
        Some(_) => None,
    }
}

/// Decodes a stored action list, checking it is replayable: ids 0..4, STOP
/// (if present) only as the last action.
pub fn decode_actions(episode: &Episode, ids: &[u8]) -> Result<Vec<Action>> {
    let err = |detail: String| CollectError::Episode {
        episode: episode.episode_id.clone(),
        scene: episode.scene_id.clone(),
        detail,
    };
    let mut out = Vec::with_capacity(ids.len());
    for (k, &id) in ids.iter().enumerate() {
        let a = Action::from_id(id).ok_or_else(|| {
            err(format!(
                "shortest_paths[0][{k}] is action id {id}, expected 0..=3"
            ))
        })?;
        if a == Action::Stop && k + 1 != ids.len() {
            return Err(err(format!(
                "shortest_paths[0][{k}] is STOP but the path has {} actions; STOP may only end it",
                ids.len()
            )));
        }
        out.push(a);
    }
    Ok(out)
}

/// Plans the sequences of a run over `scenes` (in order). With
/// [`TrajectorySource::Episodes`], `episodes` is required; episodes of
/// scenes not in `scenes` are counted in [`SkipCounts::other_scene`].
pub fn plan(scenes: &[Scene], episodes: Option<&EpisodeSet>, cfg: &CollectConfig) -> Result<Plan> {
    cfg.validate()?;
    let mut out = Plan::default();
    let mut id = 0u64;
    let mut push = |out: &mut Plan, scene: usize, source: SequenceSource| {
        out.sequences.push(SequenceSpec {
            sequence_id: id,
            scene,
            source,
        });
        id += 1;
    };
    match cfg.source {
        TrajectorySource::RandomPairs => {
            for si in 0..scenes.len() {
                for pair in 0..cfg.sequences_per_scene {
                    push(&mut out, si, SequenceSource::RandomPair { pair });
                }
            }
        }
        TrajectorySource::Episodes => {
            let set = episodes.ok_or_else(|| CollectError::Config {
                field: "source",
                found: "episodes".into(),
                expected: "an episode set to replay (none was given)".into(),
            })?;
            let index: HashMap<&str, usize> = scenes
                .iter()
                .enumerate()
                .map(|(i, s)| (s.name.as_str(), i))
                .collect();
            let mut per_scene: Vec<Vec<usize>> = vec![Vec::new(); scenes.len()];
            for (ei, e) in set.episodes.iter().enumerate() {
                let Some(&si) = index.get(e.scene_id.as_str()) else {
                    out.skipped.other_scene += 1;
                    continue;
                };
                let path = episode_path(e);
                match skip_reason(path.map(<[u8]>::len), cfg) {
                    Some(SkipReason::NoPath) => out.skipped.no_path += 1,
                    Some(SkipReason::TooShort) => out.skipped.too_short += 1,
                    Some(SkipReason::TooLong) => out.skipped.too_long += 1,
                    None => {
                        decode_actions(e, path.expect("checked"))?;
                        per_scene[si].push(ei);
                    }
                }
            }
            out.eligible_episodes = per_scene.iter().map(Vec::len).sum();
            for (si, eps) in per_scene.iter().enumerate() {
                let total = eps.len() * cfg.windows_per_episode;
                let take = total.min(cfg.sequences_per_scene);
                out.skipped.capped += total - take;
                for k in 0..take {
                    let (window, j) = (k / eps.len(), k % eps.len());
                    push(
                        &mut out,
                        si,
                        SequenceSource::Episode {
                            episode: eps[j],
                            window,
                        },
                    );
                }
            }
        }
    }
    Ok(out)
}
