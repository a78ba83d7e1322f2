//! An `l2m` built without the `rerun` feature refuses `--rrd` and
//! `--connect` up front, saying how to get rerun, and writes no recording;
//! without them it runs as usual. (With the feature, `tests/viz.rs` covers
//! the recordings.)

#![cfg(not(feature = "rerun"))]

use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-cli-no-rerun-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn rrd_and_connect_are_refused_with_the_way_to_rerun() {
    let dir = scratch("eval");
    let rrd = dir.join("ep.rrd");
    for extra in [
        vec!["--rrd".to_string(), rrd.display().to_string()],
        vec!["--connect".to_string()],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_l2m"))
            .current_dir(repo())
            .args([
                "eval", "--policy", "random", "--map", "sensor", "--limit", "1",
            ])
            .arg("--out")
            .arg(dir.join("out"))
            .args(&extra)
            .output()
            .expect("run l2m");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{extra:?} must fail without rerun");
        assert!(
            err.contains("built without rerun") && err.contains("--features rerun"),
            "{extra:?}: {err}"
        );
        assert!(!rrd.exists(), "no recording is written");
        assert!(
            !dir.join("out").join("episodes.jsonl").exists(),
            "the refusal comes before any episode runs"
        );
    }
}
