//! The Python rerun SDK of our rerun version reads our `.rrd` files.
//!
//! Runs `tests/read_rrd.py` with `python3` when `rerun` 0.36.3 is importable
//! (`python3 -m pip install rerun-sdk==0.36.3`, done by `cargo xtask test`);
//! otherwise prints why it was skipped. Set `L2M_REQUIRE_PYTHON_RERUN=1`
//! (as `cargo xtask test` does once the SDK is installed) to fail instead.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;

use std::path::Path;
use std::process::Command;

use common::{observed_episode, scratch};
use l2m_viz::{Recorder, VizOptions};

const RERUN_VERSION: &str = "0.36.3";

fn python_with_rerun() -> Result<(), String> {
    let out = Command::new("python3")
        .args(["-c", "import rerun; print(rerun.__version__)"])
        .output()
        .map_err(|e| format!("cannot run python3: {e}"))?;
    let v = String::from_utf8_lossy(&out.stdout).trim().to_string();
    if out.status.success() && v == RERUN_VERSION {
        Ok(())
    } else if out.status.success() {
        Err(format!(
            "python3 has rerun {v}, not {RERUN_VERSION}; install it with `python3 -m pip install rerun-sdk=={RERUN_VERSION}`"
        ))
    } else {
        Err(format!(
            "python3 cannot import rerun ({}); install it with `python3 -m pip install rerun-sdk=={RERUN_VERSION}`",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
                .trim()
        ))
    }
}

/// Python's summary of `file` (see `read_rrd.py`).
pub fn read_with_python(file: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_rrd.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "the Python rerun reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn python_rerun_sdk_reads_our_recording() {
    if let Err(why) = python_with_rerun() {
        if std::env::var("L2M_REQUIRE_PYTHON_RERUN").is_ok_and(|v| v == "1") {
            panic!("L2M_REQUIRE_PYTHON_RERUN=1 but {why}");
        }
        eprintln!("SKIPPED python_rerun_sdk_reads_our_recording: {why}");
        return;
    }
    let dir = scratch("python");
    let rrd = dir.join("episode.rrd");
    let rec = Recorder::save(&rrd, "l2m-test", VizOptions { ground_truth: true }).unwrap();
    observed_episode(4, rec.episode("val_test"), None, true);
    rec.flush().unwrap();
    drop(rec);
    let v = read_with_python(&rrd);
    eprintln!("{v}");
    assert_eq!(v["version"], RERUN_VERSION);
    assert_eq!(v["recordings"][0]["application_id"], "l2m");
    assert_eq!(v["recordings"][0]["recording_id"], "l2m-test");
    let ents = v["entities"].as_object().unwrap();
    assert!(ents["/"]["static"].as_bool().unwrap());
    assert!(
        ents["/"]["columns"]
            .as_array()
            .unwrap()
            .contains(&"AnnotationContext:context".into())
    );
    for (rel, column) in [
        ("camera/rgb", "Image:buffer"),
        ("camera/depth", "DepthImage:buffer"),
        ("camera/labels", "SegmentationImage:buffer"),
        ("ego/semantic", "SegmentationImage:buffer"),
        ("map/semantic", "SegmentationImage:buffer"),
        ("map/target_probability", "Image:buffer"),
        ("map/explored", "Image:buffer"),
        ("map/agent", "Points2D:positions"),
        ("map/trajectory", "LineStrips2D:strips"),
        ("map/path", "LineStrips2D:strips"),
        ("metrics/distance_to_goal", "Scalars:scalars"),
        ("metrics/map_entropy", "Scalars:scalars"),
    ] {
        let e = &ents[&format!("/episode/val_test/{rel}")];
        assert!(
            e["columns"].as_array().unwrap().contains(&column.into()),
            "{rel}: {e}"
        );
        assert_eq!(e["timelines"], serde_json::json!(["step"]), "{rel}");
        assert_eq!(e["rows"], 4, "{rel}: one row per step");
    }
    for rel in ["gt/semantic", "gt/view_points", "camera"] {
        let e = &ents[&format!("/episode/val_test/{rel}")];
        assert!(e["static"].as_bool().unwrap(), "{rel}: {e}");
    }
}
