//! Kill -9 anywhere, then resume to the same result (issue 23).
//!
//! `collect`, `train`, `finetune`, `eval` and `tables` each run once
//! uninterrupted; then the same command, in a fresh folder at the same path,
//! is killed by PID (`kill -9`) at seeded random moments several times and
//! started again with the same arguments each time, until one attempt
//! finishes. Every file the finished run leaves must equal the
//! uninterrupted run's byte for byte (training records without their wall
//! time, eval's summary without its timing line), and while a run is
//! interrupted its final output must not exist.

#![allow(clippy::unwrap_used)] // test code may unwrap

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use l2m_core::Rng;

fn scratch() -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-cli-fault-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn segmenter() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../datasets/models/small/segmenter")
        .display()
        .to_string()
}

fn l2m(dir: &Path, args: &[String]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_l2m"));
    c.current_dir(dir)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

/// Runs to the end; panics with its stderr if it fails. Returns its time.
fn run_ok(dir: &Path, args: &[String]) -> Duration {
    let t = Instant::now();
    let out = l2m(dir, args).output().unwrap();
    assert!(
        out.status.success(),
        "`l2m {}` failed:\n{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    t.elapsed()
}

/// Every file under `dir`, by path relative to it, with the bytes that
/// must match: timing fields and lines removed.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, d: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
                continue;
            }
            let rel = p.strip_prefix(root).unwrap().display().to_string();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            let mut bytes = std::fs::read(&p).unwrap();
            if name.ends_with(".json") && !name.starts_with("run") && name != "index.json" {
                // Training records: the wall time is the one field that
                // may differ.
                let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
                strip_seconds(&mut v);
                bytes = serde_json::to_vec(&v).unwrap();
            } else if name.starts_with("checkpoint_") && name.ends_with(".safetensors") {
                bytes = checkpoint_without_seconds(&bytes);
            } else if name == "summary.md" {
                let text = String::from_utf8(bytes).unwrap();
                bytes = text
                    .lines()
                    .filter(|l| !l.starts_with("Run: "))
                    .collect::<Vec<_>>()
                    .join("\n")
                    .into_bytes();
            }
            out.insert(rel, bytes);
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// A checkpoint's bytes with the wall time taken out of its training state
/// (the safetensors header's `__metadata__.state`, itself JSON).
fn checkpoint_without_seconds(bytes: &[u8]) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let state = header["__metadata__"]["state"].as_str().unwrap();
    let mut state: serde_json::Value = serde_json::from_str(state).unwrap();
    strip_seconds(&mut state);
    header["__metadata__"]["state"] = serde_json::Value::String(state.to_string());
    let mut out = serde_json::to_vec(&header).unwrap();
    out.extend_from_slice(&bytes[8 + n..]);
    out
}

fn strip_seconds(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.remove("seconds");
            m.values_mut().for_each(strip_seconds);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_seconds),
        _ => {}
    }
}

struct Job {
    name: &'static str,
    args: Vec<String>,
    /// A file of the finished output that must not exist while a run is
    /// interrupted.
    done: &'static str,
}

/// Runs `job` in `root/<name>` once uninterrupted (the folder is then
/// renamed `<name>.ref`), then again with kills; returns the kills that
/// landed while the command was running.
fn run_job(root: &Path, job: &Job, kills: usize, rng: &mut Rng) -> (usize, Duration) {
    let dir = root.join(job.name);
    let reference = root.join(format!("{}.ref", job.name));
    std::fs::create_dir_all(&dir).unwrap();
    let t_ref = run_ok(&dir, &job.args);
    std::fs::rename(&dir, &reference).unwrap();
    std::fs::create_dir_all(&dir).unwrap();
    let mut landed = 0;
    let mut finished = false;
    while landed < kills {
        let delay = t_ref.mul_f64(0.1 + 0.35 * rng.f64());
        let mut child = l2m(&dir, &job.args).spawn().unwrap();
        let t = Instant::now();
        while t.elapsed() < delay && child.try_wait().unwrap().is_none() {
            std::thread::sleep(Duration::from_millis(5));
        }
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            assert!(status.success(), "{}: {err}", job.name);
            finished = true;
            break;
        }
        let killed = Command::new("kill")
            .args(["-9", &child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success(), "kill -9 {}", child.id());
        if child.wait().unwrap().success() {
            // It finished between the last look and the kill.
            finished = true;
            break;
        }
        landed += 1;
        assert!(
            !dir.join(job.done).exists(),
            "{}: {} exists after a kill",
            job.name,
            job.done
        );
    }
    if !finished {
        run_ok(&dir, &job.args);
    }
    let (want, got) = (snapshot(&reference), snapshot(&dir));
    assert_eq!(
        want.keys().collect::<Vec<_>>(),
        got.keys().collect::<Vec<_>>(),
        "{}: the resumed run left other files",
        job.name
    );
    for (name, bytes) in &want {
        assert!(
            &got[name] == bytes,
            "{}: {name} differs from the uninterrupted run's after {landed} kills",
            job.name
        );
    }
    (landed, t_ref)
}

fn strings(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

#[test]
fn killed_runs_resume_to_the_uninterrupted_outputs() {
    let root = scratch();
    let seg = segmenter();
    let data = "../collect.ref/data.mcap";
    let jobs = [
        Job {
            name: "collect",
            args: strings(&[
                "collect",
                "--split",
                "val",
                "--max-scenes",
                "2",
                "--sequences-per-scene",
                "5",
                "--source",
                "random-pairs",
                "--out",
                "data.mcap",
            ]),
            done: "data.mcap",
        },
        Job {
            name: "train",
            args: strings(&[
                "train",
                "--data",
                data,
                "--val",
                data,
                "--out",
                "m",
                "--preset",
                "small",
                "--epochs",
                "3",
                "--member",
                "all",
                "--members",
                "1",
                "--max-sequences",
                "4",
                "--checkpoint-every",
                "1",
                "--resume",
                "--segmenter",
                &seg,
            ]),
            done: "m/ensemble.json",
        },
        Job {
            name: "finetune",
            args: strings(&[
                "finetune",
                "--from",
                "../train.ref/m",
                "--data",
                data,
                "--val",
                data,
                "--segmenter",
                &seg,
                "--out",
                "f",
                "--epochs",
                "3",
                "--max-sequences",
                "4",
                "--checkpoint-every",
                "1",
                "--resume",
            ]),
            done: "f/ensemble.json",
        },
        Job {
            name: "eval",
            args: strings(&[
                "eval",
                "--policy",
                "random",
                "--limit",
                "4",
                "--max-steps",
                "150",
                "--out",
                "e",
            ]),
            done: "e/episodes.jsonl",
        },
        Job {
            name: "tables",
            args: strings(&[
                "tables",
                "--runs",
                "random",
                "--limit",
                "1",
                "--hard-limit",
                "1",
                "--no-map",
                "--work",
                "w",
                "--committed",
                "c",
                "--out",
                "results.md",
            ]),
            done: "results.md",
        },
    ];
    let mut rng = Rng::new(23);
    let mut total = 0;
    for job in &jobs {
        let (landed, t_ref) = run_job(&root, job, 5, &mut rng);
        eprintln!(
            "{}: {landed} kills (uninterrupted run {:.1} s), resumed to the same files",
            job.name,
            t_ref.as_secs_f64()
        );
        assert!(landed >= 2, "{}: only {landed} kills landed", job.name);
        total += landed;
    }
    assert!(total >= 20, "only {total} kills landed in all");
    std::fs::remove_dir_all(&root).unwrap();
}
