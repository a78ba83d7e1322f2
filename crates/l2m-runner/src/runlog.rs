//! Run folders that resume and merge.
//!
//! An evaluation run writes into its folder:
//!
//! * `run.json` ([`RunManifest`]): what the run is (the method, its settings
//!   text, every episode id of the whole run in order, and the shard
//!   `[i, n]` this folder holds), written before the first episode;
//! * `episodes.partial.jsonl`: each record appended as its episode ends
//!   (one line, synced), so an interrupted run loses at most the episodes
//!   that were running;
//! * `episodes.jsonl`: the complete shard in episode order, written
//!   atomically at the end (the partial file is then removed).
//!
//! Started again with the same manifest, [`RunFolder::open`] hands back the
//! records already written so that only the rest run (their lines are kept
//! as written, byte for byte); records depend only
//! on their episode (each is seeded from its id), so the resumed result
//! equals an uninterrupted one. A folder holding another run is refused
//! unless the caller asks for a fresh start. Shards are round-robin over
//! the run's episodes (episode `k` belongs to shard `k mod n`), and
//! [`merge`] joins the `n` shard folders of one run into the records of
//! the unsharded run, in its order.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::{EpisodeRecord, RunError};

/// The manifest's file name.
pub const RUN_FILE: &str = "run.json";
/// The records of a finished run.
pub const RECORDS_FILE: &str = "episodes.jsonl";
/// The records of a run in progress.
pub const PARTIAL_FILE: &str = "episodes.partial.jsonl";
/// The manifest format.
pub const RUN_FORMAT: &str = "l2m.eval-run/1";

/// What a run folder holds.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunManifest {
    /// [`RUN_FORMAT`].
    pub format: String,
    /// The method, as the tables print it.
    pub method: String,
    /// Everything that decides the records (agent, runner and model
    /// settings, the episodes' definitions), as text.
    pub settings: String,
    /// Every episode id of the whole run, in run order.
    pub episodes: Vec<String>,
    /// `[i, n]`: this folder holds shard `i` of `n` (`[0, 1]`: all).
    pub shard: [u32; 2],
}

impl RunManifest {
    /// A manifest of shard `shard = [i, n]` of a run over `episodes`.
    pub fn new(method: &str, settings: &str, episodes: Vec<String>, shard: [u32; 2]) -> Self {
        Self {
            format: RUN_FORMAT.into(),
            method: method.into(),
            settings: settings.into(),
            episodes,
            shard,
        }
    }

    /// The positions (in [`RunManifest::episodes`]) of this shard's
    /// episodes: `k` with `k mod n = i`.
    pub fn shard_positions(&self) -> Vec<usize> {
        let [i, n] = self.shard;
        (0..self.episodes.len())
            .filter(|k| (*k as u64) % u64::from(n.max(1)) == u64::from(i))
            .collect()
    }

    fn check(&self, path: &Path) -> Result<(), RunError> {
        let err = |detail: String| RunError::Folder {
            path: path.display().to_string(),
            detail,
        };
        if self.format != RUN_FORMAT {
            return Err(err(format!(
                "format is `{}`, expected `{RUN_FORMAT}`",
                self.format
            )));
        }
        let [i, n] = self.shard;
        if n == 0 || i >= n {
            return Err(err(format!(
                "shard is [{i}, {n}], expected [i, n] with 0 <= i < n"
            )));
        }
        let mut seen = BTreeSet::new();
        if let Some(d) = self.episodes.iter().find(|e| !seen.insert(e.as_str())) {
            return Err(err(format!("episode `{d}` is listed twice")));
        }
        Ok(())
    }
}

fn read_manifest(path: &Path) -> Result<RunManifest, RunError> {
    let text = std::fs::read_to_string(path).map_err(|source| RunError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let m: RunManifest = serde_json::from_str(&text).map_err(|e| RunError::Json {
        path: path.display().to_string(),
        line: e.line(),
        message: e.to_string(),
    })?;
    m.check(path)?;
    Ok(m)
}

/// A record with the line it was read from (records are written back as
/// read: parsing and printing a float again need not give the same digits).
type Line = (EpisodeRecord, String);

/// The records of a JSON Lines file with their lines; with `partial`, a
/// last line without its newline (an append cut short) is dropped.
fn read_lines(path: &Path, partial: bool) -> Result<Vec<Line>, RunError> {
    let bytes = std::fs::read(path).map_err(|source| RunError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let end = if partial {
        bytes.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1)
    } else {
        bytes.len()
    };
    let text = std::str::from_utf8(&bytes[..end]).map_err(|e| RunError::Json {
        path: path.display().to_string(),
        line: 0,
        message: format!("not UTF-8 text: {e}"),
    })?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let rec = serde_json::from_str(line).map_err(|e| RunError::Json {
            path: path.display().to_string(),
            line: n + 1,
            message: e.to_string(),
        })?;
        out.push((rec, line.to_string()));
    }
    Ok(out)
}

/// Writes `lines` (one JSON record each) as a JSON Lines file, atomically.
fn write_lines<'a>(path: &Path, lines: impl Iterator<Item = &'a String>) -> Result<(), RunError> {
    let mut text = String::new();
    for l in lines {
        text.push_str(l);
        text.push('\n');
    }
    Ok(l2m_core::fsio::write_atomic(path, text.as_bytes())?)
}

/// A run folder being written.
pub struct RunFolder {
    dir: PathBuf,
    manifest: RunManifest,
    partial: std::fs::File,
    /// Every record line of this shard so far, by episode id.
    lines: BTreeMap<String, String>,
}

impl std::fmt::Debug for RunFolder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunFolder").field("dir", &self.dir).finish()
    }
}

impl RunFolder {
    /// Opens `dir` (created if needed) for the run `manifest` and returns
    /// the records it already holds for that run (those of this shard that
    /// a finished or interrupted run with the same manifest wrote). A folder
    /// holding another run is an error naming what differs, unless `fresh`,
    /// which removes that run's records first.
    pub fn open(
        dir: &Path,
        manifest: RunManifest,
        fresh: bool,
    ) -> Result<(Self, Vec<EpisodeRecord>), RunError> {
        let io = |path: &Path| {
            let path = path.display().to_string();
            move |source| RunError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        for f in [RUN_FILE, RECORDS_FILE, PARTIAL_FILE] {
            l2m_core::fsio::check_output_file(dir.join(f))?;
        }
        let run_file = dir.join(RUN_FILE);
        let (records_file, partial_file) = (dir.join(RECORDS_FILE), dir.join(PARTIAL_FILE));
        let mut kept = Vec::new();
        if run_file.is_file() {
            let old = read_manifest(&run_file)?;
            if old == manifest {
                if partial_file.is_file() {
                    kept = read_lines(&partial_file, true)?;
                } else if records_file.is_file() {
                    kept = read_lines(&records_file, false)?;
                }
            } else if !fresh {
                let what = if old.method != manifest.method {
                    format!("method `{}`", old.method)
                } else if old.settings != manifest.settings {
                    "other settings".to_string()
                } else if old.episodes != manifest.episodes {
                    "other episodes".to_string()
                } else {
                    format!("shard {}/{}", old.shard[0], old.shard[1])
                };
                return Err(RunError::Folder {
                    path: dir.display().to_string(),
                    detail: format!(
                        "it holds another run ({what}); pass --fresh to replace its records, or choose another --out"
                    ),
                });
            }
        } else if records_file.is_file() && !fresh {
            return Err(RunError::Folder {
                path: dir.display().to_string(),
                detail: format!(
                    "it holds {RECORDS_FILE} but no {RUN_FILE} (a run of an older version?); pass --fresh to replace it, or choose another --out"
                ),
            });
        }
        // Keep only this run's episodes, once each.
        let mine: BTreeSet<&str> = manifest
            .shard_positions()
            .into_iter()
            .map(|k| manifest.episodes[k].as_str())
            .collect();
        let mut seen = BTreeSet::new();
        kept.retain(|(r, _)| mine.contains(r.id.as_str()) && seen.insert(r.id.clone()));
        let text = serde_json::to_string_pretty(&manifest).map_err(|e| RunError::Json {
            path: run_file.display().to_string(),
            line: 0,
            message: e.to_string(),
        })?;
        l2m_core::fsio::write_atomic(&run_file, text.as_bytes())?;
        // The partial file restarts from the kept records.
        write_lines(&partial_file, kept.iter().map(|(_, l)| l))?;
        let _ = std::fs::remove_file(&records_file);
        let partial = std::fs::OpenOptions::new()
            .append(true)
            .open(&partial_file)
            .map_err(io(&partial_file))?;
        let lines = kept
            .iter()
            .map(|(r, l)| (r.id.clone(), l.clone()))
            .collect();
        Ok((
            Self {
                dir: dir.to_path_buf(),
                manifest,
                partial,
                lines,
            },
            kept.into_iter().map(|(r, _)| r).collect(),
        ))
    }

    /// The run's manifest.
    pub fn manifest(&self) -> &RunManifest {
        &self.manifest
    }

    /// Appends one finished episode's record (one line, synced to disk).
    pub fn append(&mut self, record: &EpisodeRecord) -> Result<(), RunError> {
        let path = self.dir.join(PARTIAL_FILE);
        let line = serde_json::to_string(record).map_err(|e| RunError::Json {
            path: path.display().to_string(),
            line: 0,
            message: e.to_string(),
        })?;
        let io = |source| RunError::Io {
            path: path.display().to_string(),
            source,
        };
        self.partial
            .write_all(format!("{line}\n").as_bytes())
            .map_err(io)?;
        self.partial.sync_data().map_err(io)?;
        self.lines.insert(record.id.clone(), line);
        Ok(())
    }

    /// Writes the records of this shard (those kept and those appended) as
    /// the finished `episodes.jsonl` in run order, and removes the partial
    /// file. Returns the number of records written.
    pub fn finish(self) -> Result<usize, RunError> {
        let ordered: Vec<&String> = self
            .manifest
            .episodes
            .iter()
            .filter_map(|id| self.lines.get(id))
            .collect();
        write_lines(&self.dir.join(RECORDS_FILE), ordered.iter().copied())?;
        let _ = std::fs::remove_file(self.dir.join(PARTIAL_FILE));
        Ok(ordered.len())
    }
}

/// A merged run: the manifest of the whole run (shard `[0, 1]`) and its
/// records in run order, each with its line as the shard wrote it.
pub type Merged = (RunManifest, Vec<(EpisodeRecord, String)>);

/// Joins the shard folders `inputs` (each a finished run folder) of one
/// run: the same method, settings and episodes, shards `0..n` each exactly
/// once, every shard complete.
pub fn merge(inputs: &[PathBuf]) -> Result<Merged, RunError> {
    let err = |path: &Path, detail: String| RunError::Folder {
        path: path.display().to_string(),
        detail,
    };
    let Some(first) = inputs.first() else {
        return Err(RunError::Config(
            "merge needs at least one shard folder".into(),
        ));
    };
    let mut base: Option<RunManifest> = None;
    let mut seen: BTreeMap<u32, PathBuf> = BTreeMap::new();
    let mut records = Vec::new();
    for dir in inputs {
        let m = read_manifest(&dir.join(RUN_FILE))?;
        if let Some(b) = &base {
            if (m.method.as_str(), m.settings.as_str(), &m.episodes)
                != (b.method.as_str(), b.settings.as_str(), &b.episodes)
            {
                return Err(err(
                    dir,
                    format!(
                        "it is not a shard of the run in {} (another method, settings or episode list)",
                        first.display()
                    ),
                ));
            }
            if m.shard[1] != b.shard[1] {
                return Err(err(
                    dir,
                    format!(
                        "it is shard {}/{}, the others are shards of {}",
                        m.shard[0], m.shard[1], b.shard[1]
                    ),
                ));
            }
        }
        if let Some(other) = seen.insert(m.shard[0], dir.clone()) {
            return Err(err(
                dir,
                format!("shard {} is also in {}", m.shard[0], other.display()),
            ));
        }
        let file = dir.join(RECORDS_FILE);
        if !file.is_file() {
            return Err(err(
                dir,
                format!(
                    "shard {}/{} is not finished (no {RECORDS_FILE}); run it again to resume it",
                    m.shard[0], m.shard[1]
                ),
            ));
        }
        let recs = read_lines(&file, false)?;
        let want: BTreeSet<&str> = m
            .shard_positions()
            .into_iter()
            .map(|k| m.episodes[k].as_str())
            .collect();
        let got: BTreeSet<&str> = recs.iter().map(|(r, _)| r.id.as_str()).collect();
        if want != got || recs.len() != want.len() {
            return Err(err(
                dir,
                format!(
                    "shard {}/{} holds {} records for its {} episodes (failed episodes are not merged; rerun the shard)",
                    m.shard[0],
                    m.shard[1],
                    recs.len(),
                    want.len()
                ),
            ));
        }
        records.extend(recs);
        base.get_or_insert(m);
    }
    let Some(mut whole) = base else {
        return Err(RunError::Config(
            "merge needs at least one shard folder".into(),
        ));
    };
    let n = whole.shard[1];
    let missing: Vec<String> = (0..n)
        .filter(|i| !seen.contains_key(i))
        .map(|i| format!("{i}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(err(
            first,
            format!("the run has {n} shards; missing {}", missing.join(", ")),
        ));
    }
    whole.shard = [0, 1];
    let pos: BTreeMap<&str, usize> = whole
        .episodes
        .iter()
        .enumerate()
        .map(|(k, e)| (e.as_str(), k))
        .collect();
    records.sort_by_key(|(r, _): &Line| pos.get(r.id.as_str()).copied().unwrap_or(usize::MAX));
    Ok((whole, records))
}

/// Writes a merged run (from [`merge`]) into `out`: `run.json` and
/// `episodes.jsonl`, as a finished unsharded run writes them.
pub fn write_merged(out: &Path, (manifest, records): &Merged) -> Result<(), RunError> {
    std::fs::create_dir_all(out).map_err(|source| RunError::Io {
        path: out.display().to_string(),
        source,
    })?;
    let text = serde_json::to_string_pretty(manifest).map_err(|e| RunError::Json {
        path: out.join(RUN_FILE).display().to_string(),
        line: 0,
        message: e.to_string(),
    })?;
    write_lines(&out.join(RECORDS_FILE), records.iter().map(|(_, l)| l))?;
    l2m_core::fsio::write_atomic(out.join(RUN_FILE), text.as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use l2m_core::GoalCategory;

    fn rec(id: &str) -> EpisodeRecord {
        EpisodeRecord::from_episode(
            id,
            GoalCategory::Bed,
            "hard",
            &crate::SuccessRule::default(),
            1.0,
            true,
            0.5,
            5.0,
            6.0,
            10,
            0,
        )
    }

    fn ids(n: usize) -> Vec<String> {
        (0..n).map(|k| format!("e{k}")).collect()
    }

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("l2m-runlog-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn an_interrupted_run_keeps_its_records_and_a_cut_line_is_dropped() {
        let d = scratch("resume");
        let m = RunManifest::new("M", "s", ids(5), [0, 1]);
        let (mut f, kept) = RunFolder::open(&d, m.clone(), false).unwrap();
        assert!(kept.is_empty());
        f.append(&rec("e3")).unwrap();
        f.append(&rec("e0")).unwrap();
        drop(f);
        // A line cut short by a kill.
        let mut p = std::fs::OpenOptions::new()
            .append(true)
            .open(d.join(PARTIAL_FILE))
            .unwrap();
        p.write_all(b"{\"id\":\"e1\",\"categ").unwrap();
        drop(p);
        let (f, kept) = RunFolder::open(&d, m.clone(), false).unwrap();
        let got: Vec<&str> = kept.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(got, ["e3", "e0"]);
        let mut f = f;
        for r in ["e1", "e2", "e4"].map(rec) {
            f.append(&r).unwrap();
        }
        assert_eq!(f.finish().unwrap(), 5);
        let order: Vec<String> = crate::read_jsonl(&d.join(RECORDS_FILE))
            .unwrap()
            .into_iter()
            .map(|r| r.id)
            .collect();
        assert_eq!(order, ["e0", "e1", "e2", "e3", "e4"]);
        assert!(!d.join(PARTIAL_FILE).exists());
        // A finished run opened again hands back everything.
        let (_, kept) = RunFolder::open(&d, m.clone(), false).unwrap();
        assert_eq!(kept.len(), 5);
        // Another run is refused, unless fresh.
        let other = RunManifest::new("M", "other", ids(5), [0, 1]);
        let e = RunFolder::open(&d, other.clone(), false).unwrap_err();
        assert!(e.to_string().contains("other settings"), "{e}");
        let (_, kept) = RunFolder::open(&d, other, true).unwrap();
        assert!(kept.is_empty());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn shards_merge_into_the_run_order_and_gaps_are_named() {
        let root = scratch("merge");
        let all = ids(7);
        let mut dirs = Vec::new();
        for i in 0..3 {
            let m = RunManifest::new("M", "s", all.clone(), [i, 3]);
            assert_eq!(
                m.shard_positions(),
                (0..7).filter(|k| k % 3 == i as usize).collect::<Vec<_>>()
            );
            let dir = root.join(format!("s{i}"));
            let (mut f, _) = RunFolder::open(&dir, m.clone(), false).unwrap();
            for k in m.shard_positions() {
                f.append(&rec(&all[k])).unwrap();
            }
            f.finish().unwrap();
            dirs.push(dir);
        }
        dirs.reverse();
        let (m, recs) = merge(&dirs).unwrap();
        assert_eq!(m.shard, [0, 1]);
        let got: Vec<String> = recs.iter().map(|(r, _)| r.id.clone()).collect();
        assert_eq!(got, all);
        let e = merge(&dirs[..2]).unwrap_err();
        assert!(e.to_string().contains("missing 0/3"), "{e}");
        let twice = vec![dirs[0].clone(), dirs[0].clone()];
        assert!(merge(&twice).unwrap_err().to_string().contains("also in"));
        std::fs::remove_dir_all(&root).unwrap();
    }
}
