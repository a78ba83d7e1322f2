//! `eval --shard i/n` and `merge` give the unsharded run record for record,
//! and an eval killed part-way resumes, with the same arguments, to the
//! records of an uninterrupted run.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-cli-shards-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The frontier baseline on 6 episodes, one worker.
fn eval(out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_l2m"));
    c.current_dir(repo())
        .args([
            "eval",
            "--policy",
            "frontier",
            "--map",
            "sensor",
            "--limit",
            "6",
            "--threads",
            "1",
        ])
        .arg("--out")
        .arg(out)
        .args(extra);
    c
}

fn run_ok(mut c: Command) -> String {
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn records(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("episodes.jsonl")).unwrap()
}

#[test]
fn shards_merge_and_a_killed_run_resumes_to_the_unsharded_records() {
    let d = scratch("eval");
    let whole = d.join("whole");
    run_ok(eval(&whole, &[]));
    let want = records(&whole);
    assert_eq!(want.lines().count(), 6);
    assert!(
        want.contains("\"scene\":\"val_"),
        "records name their house"
    );

    // Two shards, merged (in either order).
    let (s0, s1) = (d.join("s0"), d.join("s1"));
    run_ok(eval(&s0, &["--shard", "0/2"]));
    run_ok(eval(&s1, &["--shard", "1/2"]));
    assert_eq!(records(&s0).lines().count(), 3);
    let merged = d.join("merged");
    let mut m = Command::new(env!("CARGO_BIN_EXE_l2m"));
    m.arg("merge").arg(&merged).arg(&s1).arg(&s0);
    run_ok(m);
    assert_eq!(records(&merged), want);
    // A missing shard is named.
    let o = Command::new(env!("CARGO_BIN_EXE_l2m"))
        .arg("merge")
        .arg(d.join("bad"))
        .arg(&s1)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing 0/2"));

    // Kill a run once two episodes are on disk, then run it again.
    let resumed = d.join("resumed");
    let mut child = eval(&resumed, &[])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let partial = resumed.join("episodes.partial.jsonl");
    let t0 = Instant::now();
    loop {
        let lines = std::fs::read_to_string(&partial)
            .map(|s| s.lines().count())
            .unwrap_or(0);
        if lines >= 2 || t0.elapsed() > Duration::from_secs(300) {
            break;
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let killed = child.try_wait().unwrap().is_none();
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(killed, "the run ended before it could be killed part-way");
    assert!(!resumed.join("episodes.jsonl").exists());
    let log = run_ok(eval(&resumed, &[]));
    assert!(log.contains("resuming with"), "{log}");
    assert_eq!(records(&resumed), want);
    assert!(!partial.exists());

    // The same folder with other settings is refused, and --fresh replaces it.
    let o = eval(&resumed, &["--max-steps", "50"]).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--fresh"));
    run_ok(eval(&resumed, &["--max-steps", "50", "--fresh"]));
    assert_ne!(records(&resumed), want);
    std::fs::remove_dir_all(&d).unwrap();
}

fn map_doc(dir: &Path) -> serde_json::Value {
    let mut d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("map_metrics.json")).unwrap())
            .unwrap();
    let o = d.as_object_mut().unwrap();
    o.remove("seconds");
    o.remove("frames_per_second");
    d
}

#[test]
fn map_eval_shards_sum_to_the_unsharded_tables() {
    let d = scratch("map");
    let map_eval = |out: &Path, extra: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_l2m"));
        c.current_dir(repo())
            .args([
                "map-eval",
                "--baselines-only",
                "--limit",
                "4",
                "--max-frames",
                "15",
                "--threads",
                "1",
            ])
            .arg("--out")
            .arg(out)
            .args(extra);
        c
    };
    let whole = d.join("whole");
    run_ok(map_eval(&whole, &[]));
    let want = map_doc(&whole);
    assert_eq!(want["episodes"], 4);
    assert!(want["houses"].as_object().unwrap().len() >= 2);
    assert_eq!(want["paired"].as_array().unwrap().len(), 2);
    let (s0, s1) = (d.join("s0"), d.join("s1"));
    run_ok(map_eval(&s0, &["--shard", "0/2"]));
    run_ok(map_eval(&s1, &["--shard", "1/2"]));
    let merged = d.join("merged");
    let mut m = Command::new(env!("CARGO_BIN_EXE_l2m"));
    m.arg("merge").arg(&merged).arg(&s0).arg(&s1);
    run_ok(m);
    assert_eq!(map_doc(&merged), want);
    std::fs::remove_dir_all(&d).unwrap();
}

/// `tables --shard i/n` runs each shard of its runs into its own work
/// folder, and `tables --merge` joins them into the tables an unsharded
/// `tables` writes (the same results file, records and figure).
#[test]
fn tables_shards_merge_to_the_unsharded_tables() {
    let d = scratch("tables");
    let tables = |work: &Path, extra: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_l2m"));
        c.current_dir(&d)
            .args([
                "tables",
                "--runs",
                "random",
                "--limit",
                "2",
                "--hard-limit",
                "1",
                "--no-map",
                "--threads",
                "1",
                "--committed",
                "committed",
                "--out",
                "results.md",
            ])
            .arg("--work")
            .arg(work)
            .args(extra);
        c
    };
    let work = d.join("work");
    run_ok(tables(&work, &[]));
    let read = |name: &str| std::fs::read(d.join(name)).unwrap();
    let (md, png) = (read("results.md"), read("results-per-category.png"));
    let records = std::fs::read(work.join("random/episodes.jsonl")).unwrap();
    assert_eq!(String::from_utf8_lossy(&records).lines().count(), 2);
    std::fs::rename(&work, d.join("whole")).unwrap();
    std::fs::remove_file(d.join("results.md")).unwrap();
    let (w0, w1) = (d.join("w0"), d.join("w1"));
    let log = run_ok(tables(&w0, &["--shard", "0/2"]));
    assert!(log.contains("--merge"), "{log}");
    assert!(!d.join("results.md").exists(), "a shard wrote the results");
    run_ok(tables(&w1, &["--shard", "1/2"]));
    // A missing shard is refused, naming it.
    let o = tables(&work, &["--merge"]).arg(&w0).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing 1/2"));
    let mut merge = tables(&work, &["--merge"]);
    merge.arg(&w1).arg(&w0);
    run_ok(merge);
    assert_eq!(read("results.md"), md);
    assert_eq!(read("results-per-category.png"), png);
    assert_eq!(
        std::fs::read(work.join("random/episodes.jsonl")).unwrap(),
        records
    );
    std::fs::remove_dir_all(&d).unwrap();
}
