//! Bad input gets a clear error naming what is wrong, and no silent
//! fallback (issue 23): each case is one that was once accepted.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-cli-bad-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `l2m ARGS`; returns (success, stderr).
fn l2m(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_l2m"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn fails_with(args: &[&str], needles: &[&str]) {
    let (ok, err) = l2m(args);
    assert!(!ok, "`l2m {}` succeeded", args.join(" "));
    for n in needles {
        assert!(
            err.contains(n),
            "`l2m {}`: {n:?} not in\n{err}",
            args.join(" ")
        );
    }
}

/// `l2m eval --policy random --limit 11 --scenes DIR` into `DIR/run` must
/// fail with `needles` in its error.
fn eval_random_over(dir: &Path, needles: &[&str]) {
    let o = dir.join("run");
    fails_with(
        &[
            "eval",
            "--policy",
            "random",
            "--limit",
            "11",
            "--scenes",
            dir.to_str().unwrap(),
            "--out",
            o.to_str().unwrap(),
        ],
        needles,
    );
}

fn datasets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets")
}

#[test]
fn a_scene_folder_that_does_not_exist_is_an_error() {
    let out = scratch("noscenes");
    let o = out.join("run");
    fails_with(
        &[
            "eval",
            "--policy",
            "random",
            "--limit",
            "1",
            "--scenes",
            "/nonexistent/l2m",
            "--out",
            o.to_str().unwrap(),
        ],
        &["/nonexistent/l2m", "no such folder"],
    );
    fails_with(
        &[
            "world-stats",
            "--split",
            "val",
            "--scenes",
            "/nonexistent/l2m",
        ],
        &["/nonexistent/l2m", "no such folder"],
    );
}

#[test]
fn a_scene_missing_from_the_named_folder_is_an_error() {
    let d = scratch("missing");
    // val_000 only: the first episodes name other houses too.
    let src = datasets().join("scenes/val/val_000.json.gz");
    std::fs::copy(&src, d.join("val_000.json.gz")).unwrap();
    eval_random_over(&d, &["names scene `val_", "has no val_"]);
}

#[test]
fn a_scene_file_with_another_name_is_an_error() {
    let d = scratch("renamed");
    let houses = std::fs::read_dir(datasets().join("scenes/val"))
        .unwrap()
        .count();
    for i in 0..houses {
        let name = format!("val_{i:03}.json.gz");
        let from = if i == 0 {
            "val_001.json.gz".to_string()
        } else {
            name.clone()
        };
        std::fs::copy(datasets().join("scenes/val").join(from), d.join(&name)).unwrap();
    }
    eval_random_over(&d, &["names scene `val_000`", "named `val_001`"]);
}

#[test]
fn arguments_that_make_a_run_empty_or_huge_are_refused() {
    let d = scratch("empty");
    let o = d.join("run");
    fails_with(
        &[
            "eval",
            "--policy",
            "random",
            "--limit",
            "0",
            "--out",
            o.to_str().unwrap(),
        ],
        &["--limit 0"],
    );
    fails_with(
        &["map-eval", "--limit", "0", "--out", o.to_str().unwrap()],
        &["--limit 0"],
    );
    fails_with(
        &[
            "render",
            "--width",
            "100000",
            "--height",
            "100000",
            "--out",
            o.to_str().unwrap(),
        ],
        &["--width and --height", "8192"],
    );
    fails_with(
        &[
            "eval",
            "--policy",
            "random",
            "--limit",
            "1",
            "--depth-noise",
            "5",
            "--out",
            o.to_str().unwrap(),
        ],
        &["depth.sigma"],
    );
}

#[test]
fn a_failed_episode_is_an_error_record_and_the_summary_says_so() {
    let d = scratch("failed");
    let mut set = l2m_world::EpisodeSet::load(datasets().join("episodes/val.json.gz")).unwrap();
    set.episodes.truncate(2);
    // Off the floor of every house: reset refuses it.
    set.episodes[1].start_position = [500.0, 0.0, 500.0];
    let bad_id = set.episodes[1].episode_id.clone();
    let file = d.join("two.json");
    set.save(&file).unwrap();
    let out = d.join("run");
    let (ok, err) = l2m(&[
        "eval",
        "--policy",
        "random",
        "--max-steps",
        "20",
        "--episodes",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok, "{err}");
    assert!(err.contains("1 of 2 episodes failed"), "{err}");
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.contains("Incomplete run: 1 of 2 episodes failed"),
        "{md}"
    );
    assert!(md.contains(&bad_id), "{md}");
    let errors = std::fs::read_to_string(out.join("errors.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = errors
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 1);
    assert_eq!(lines[0]["id"], bad_id.as_str());
    // The good episode's record is kept for a resume.
    let partial = std::fs::read_to_string(out.join("episodes.partial.jsonl")).unwrap();
    assert_eq!(partial.lines().count(), 1);
}

/// Issue 23: an output path that is a folder was found only after every
/// episode had run. Each command now names it before any work.
#[test]
fn an_output_file_that_is_a_folder_is_named_before_any_work() {
    let d = scratch("outdir");
    for (name, args) in [
        (
            "summary.md",
            vec!["eval", "--policy", "random", "--limit", "1"],
        ),
        (
            "episodes.jsonl",
            vec!["eval", "--policy", "random", "--limit", "1"],
        ),
        (
            "map_metrics.json",
            vec!["map-eval", "--baselines-only", "--limit", "1"],
        ),
    ] {
        let out = d.join(format!("{}-{name}", args[0]));
        std::fs::create_dir_all(out.join(name)).unwrap();
        let mut a = args.clone();
        let o = out.to_str().unwrap().to_string();
        a.extend(["--out", &o]);
        let t = std::time::Instant::now();
        fails_with(&a, &[name, "a folder is there"]);
        assert!(
            t.elapsed().as_secs() < 20,
            "{name}: found only after the work"
        );
        assert!(!out.join("episodes.partial.jsonl").exists());
    }
    let data = d.join("data.mcap");
    std::fs::create_dir_all(&data).unwrap();
    fails_with(
        &[
            "collect",
            "--split",
            "val",
            "--max-scenes",
            "1",
            "--out",
            data.to_str().unwrap(),
        ],
        &["data.mcap", "a folder is there"],
    );
    let md = d.join("results.md");
    std::fs::create_dir_all(&md).unwrap();
    fails_with(
        &[
            "tables",
            "--runs",
            "random",
            "--limit",
            "1",
            "--no-map",
            "--work",
            d.join("w").to_str().unwrap(),
            "--out",
            md.to_str().unwrap(),
        ],
        &["results.md", "a folder is there"],
    );
    assert!(!d.join("w/random").exists(), "tables ran before the check");
}
