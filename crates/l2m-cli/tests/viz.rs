//! End to end: a tiny `l2m eval` (1 validation episode, a few steps) with
//! `--rrd` and `--record`, then `l2m replay` of its episode recording to an
//! `.rrd` and a PNG strip; the files are read back with our readers and,
//! when installed, the Python `mcap` reader and the Python rerun SDK
//! (required under `L2M_REQUIRE_PYTHON_MCAP=1` / `L2M_REQUIRE_PYTHON_RERUN=1`,
//! as `cargo xtask test` sets them).

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use l2m_record::EpisodeReader;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-cli-viz-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn l2m(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_l2m"))
        .args(args)
        .output()
        .expect("run l2m")
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `Ok` if `python3` imports `module` (at `version`, if given).
fn python_has(module: &str, version: Option<&str>) -> Result<(), String> {
    let o = Command::new("python3")
        .args([
            "-c",
            &format!("import {module}; print({module}.__version__)"),
        ])
        .output()
        .map_err(|e| format!("cannot run python3: {e}"))?;
    let v = String::from_utf8_lossy(&o.stdout).trim().to_string();
    match version {
        _ if !o.status.success() => Err(format!("python3 cannot import {module}")),
        Some(want) if v != want => Err(format!("python3 has {module} {v}, not {want}")),
        _ => Ok(()),
    }
}

/// Whether to run a Python check: skipped with a message unless `env` is 1.
fn python_check(module: &str, version: Option<&str>, env: &str) -> bool {
    match python_has(module, version) {
        Ok(()) => true,
        Err(why) if std::env::var(env).is_ok_and(|v| v == "1") => panic!("{env}=1 but {why}"),
        Err(why) => {
            eprintln!("SKIPPED the Python {module} check: {why}");
            false
        }
    }
}

fn python_json(script: &Path, file: &Path) -> serde_json::Value {
    let o = Command::new("python3")
        .arg(script)
        .arg(file)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{} failed on {}: {}",
        script.display(),
        file.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn rrd_entities(file: &Path) -> BTreeSet<String> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../l2m-viz/tests/read_rrd.py");
    let v = python_json(&script, file);
    assert_eq!(v["version"], "0.36.3");
    v["entities"].as_object().unwrap().keys().cloned().collect()
}

#[test]
fn eval_records_and_replays_an_episode() {
    let dir = scratch("eval");
    let out = dir.join("eval");
    let rrd = dir.join("eval.rrd");
    let rec_dir = dir.join("rec");
    let o = l2m(&[
        "eval",
        "--policy",
        "frontier",
        "--map",
        "sensor",
        "--limit",
        "1",
        "--max-steps",
        "7",
        "--threads",
        "1",
        "--out",
        s(&out),
        "--rrd",
        s(&rrd),
        "--ground-truth",
        "--record",
        s(&rec_dir),
        "--snapshot-interval",
        "3",
    ]);
    ok(&o, "l2m eval --rrd --record");
    assert!(out.join("episodes.jsonl").is_file());
    assert!(std::fs::metadata(&rrd).unwrap().len() > 1000);

    // One finished MCAP per episode, no temporary file left.
    let files: Vec<PathBuf> = std::fs::read_dir(&rec_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let mcap = files[0].clone();
    let name = mcap.file_name().unwrap().to_str().unwrap().to_string();
    assert!(
        name.starts_with("0000_") && name.ends_with(".mcap"),
        "{name}"
    );
    let reader = EpisodeReader::open(&mcap).unwrap();
    let info = reader.info();
    assert_eq!(info.meta.snapshot_interval, 3);
    assert!(info.steps >= 1 && info.steps <= 7, "{} steps", info.steps);
    assert!(info.map_names.contains(&"global/semantic".to_string()));
    assert!(info.map_names.contains(&"gt/semantic".to_string()));
    let jsonl = std::fs::read_to_string(out.join("episodes.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(jsonl.lines().next().unwrap()).unwrap();
    assert_eq!(reader.record()["id"], first["id"]);
    assert_eq!(reader.record()["steps"], first["steps"]);
    assert_eq!(info.meta.params["episode_id"], first["id"]);

    // Replay to rerun and to a strip.
    let replay_rrd = dir.join("replay.rrd");
    let png_dir = dir.join("png");
    let o = l2m(&[
        "replay",
        s(&mcap),
        "--rrd",
        s(&replay_rrd),
        "--png",
        s(&png_dir),
        "--ground-truth",
        "--tile",
        "96",
    ]);
    ok(&o, "l2m replay");
    let pngs: Vec<PathBuf> = std::fs::read_dir(&png_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(pngs.len(), 1);
    let dec = png::Decoder::new(std::fs::File::open(&pngs[0]).unwrap());
    let info = dec.read_info().unwrap().info().clone();
    assert_eq!(info.height, 4 + 4 * (96 + 4), "four rows of tiles");

    if python_check("mcap", None, "L2M_REQUIRE_PYTHON_MCAP") {
        let script =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../l2m-record/tests/read_with_python.py");
        let v = python_json(&script, &mcap);
        assert_eq!(v["profile"], "l2m.episode");
        let meta = &v["metadata"]["l2m.episode"];
        assert_eq!(meta["snapshot_interval"], "3");
        let record: serde_json::Value =
            serde_json::from_str(meta["record"].as_str().unwrap()).unwrap();
        assert_eq!(record["id"], first["id"]);
        let steps = v["message_counts"]["/step"].as_u64().unwrap();
        assert!(steps >= 1);
        for topic in [
            "/camera/color/image_raw",
            "/camera/depth/image_raw",
            "/camera/color/camera_info",
            "/tf",
            "/markers",
        ] {
            assert_eq!(v["message_counts"][topic].as_u64(), Some(steps), "{topic}");
            let m = &v["first_messages"][topic];
            if topic == "/camera/depth/image_raw" {
                // A ROS 2 image: its header stamp.
                assert_eq!(m["stamp"], serde_json::json!({"sec": 0, "nanosec": 0}));
                continue;
            }
            let stamped = match topic {
                "/tf" => &m["transforms"][0],
                "/markers" => &m["entities"][0],
                _ => m,
            };
            assert_eq!(
                stamped["timestamp"], "1970-01-01T00:00:00Z",
                "{topic}: step 0"
            );
        }
        assert!(
            v["message_counts"]["/map/global/semantic"]
                .as_u64()
                .unwrap()
                >= 1
        );
        // Map layers are Foxglove grids in the map frame (ego crops in
        // base_link), one float32 field per channel.
        let grid = &v["first_messages"]["/map/global/semantic"];
        assert_eq!(grid["_type"], "foxglove.Grid", "{grid}");
        assert_eq!(
            (grid["frame_id"].as_str(), grid["column_count"].as_u64()),
            (Some("map"), Some(384))
        );
        assert_eq!(grid["data"]["bytes"].as_u64(), Some(4 * 384 * 384));
        let ego = &v["first_messages"]["/map/ego/semantic"];
        assert_eq!(
            (
                ego["frame_id"].as_str(),
                ego["fields"].as_array().map(Vec::len)
            ),
            (Some("base_link"), Some(27))
        );
        let depth = &v["first_messages"]["/camera/depth/image_raw"];
        assert_eq!(
            (depth["encoding"].as_str(), depth["width"].as_u64()),
            (Some("32FC1"), Some(256))
        );
        assert_eq!(
            v["first_messages"]["/step"]["keys"],
            serde_json::json!(["action", "extra", "goal_cell", "pose", "step", "stop"])
        );
    }
    if python_check("rerun", Some("0.36.3"), "L2M_REQUIRE_PYTHON_RERUN") {
        // rerun's own MCAP importer reads the recording as it is.
        let converted = dir.join("converted.rrd");
        let o = Command::new("python3")
            .args(["-m", "rerun", "mcap", "convert"])
            .arg(&mcap)
            .arg("-o")
            .arg(&converted)
            .output()
            .unwrap();
        ok(&o, "rerun mcap convert");
        let script =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../l2m-record/tests/rrd_components.py");
        let c = python_json(&script, &converted);
        for (entity, column) in [
            ("/camera/color/image_raw", "Image:buffer"),
            ("/camera/depth/image_raw", "DepthImage:buffer"),
            ("/camera/color/camera_info", "Pinhole:image_from_camera"),
            ("/tf", "Transform3D:translation"),
            ("/tf", "Transform3D:quaternion"),
        ] {
            assert!(c[entity][column].is_array(), "{entity} {column}: {c}");
        }
        assert_eq!(
            c["/camera/depth/image_raw"]["DepthImage:format"]["channel_datatype"],
            34
        );
        let live = rrd_entities(&rrd);
        let replayed = rrd_entities(&replay_rrd);
        let id = first["id"].as_str().unwrap();
        for rel in [
            "camera",
            "camera/rgb",
            "camera/depth",
            "camera/labels",
            "ego/semantic",
            "map/semantic",
            "map/target_probability",
            "map/explored",
            "map/agent",
            "map/trajectory",
            "map/goal",
            "map/path",
            "gt/semantic",
            "gt/view_points",
            "metrics/distance_to_goal",
            "metrics/map_entropy",
        ] {
            let p = format!("/episode/{id}/{rel}");
            assert!(live.contains(&p), "{p} not in the eval recording: {live:?}");
        }
        assert!(live.contains("/"));
        assert_eq!(replayed, live, "replay gives the entities of the live run");

        check_map_rrd(&dir, &mcap);
    }
}

/// `map --rrd` on an episode recording logs the mapping as an episode,
/// under the recording's name.
fn check_map_rrd(dir: &Path, mcap: &Path) {
    let map_rrd = dir.join("map.rrd");
    let o = l2m(&[
        "map",
        "--input",
        s(mcap),
        "--out",
        s(&dir.join("map")),
        "--rrd",
        s(&map_rrd),
    ]);
    ok(&o, "l2m map --rrd");
    let mapped = rrd_entities(&map_rrd);
    let stem = mcap.file_stem().unwrap().to_str().unwrap();
    for rel in [
        "camera/rgb",
        "camera/depth",
        "ego/semantic",
        "map/semantic",
        "map/target_probability",
        "map/trajectory",
    ] {
        let p = format!("/episode/{}/{rel}", l2m_viz::safe_id(stem));
        assert!(
            mapped.contains(&p),
            "{p} not in the map recording: {mapped:?}"
        );
    }
}

#[test]
fn replay_refuses_bad_input_with_the_file_named() {
    let dir = scratch("bad");
    let missing = dir.join("nope.mcap");
    let o = l2m(&["replay", s(&missing), "--rrd", s(&dir.join("x.rrd"))]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("nope.mcap") && err.contains("eval --record"),
        "{err}"
    );

    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file").unwrap();
    let o = l2m(&["replay", s(&junk), "--png", s(&dir)]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("junk.mcap"), "{err}");

    let o = l2m(&["replay", s(&junk)]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--rrd"));

    let o = l2m(&[
        "eval",
        "--rrd",
        s(&dir.join("a.rrd")),
        "--connect",
        "--limit",
        "1",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not both"));
}

#[test]
/// Issue 23: `replay --rrd OUT` on a bad input used to leave OUT empty.
fn replay_never_truncates_an_existing_rrd() {
    let d = scratch("replay-keep");
    let empty = d.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let keep = d.join("keep.rrd");
    std::fs::write(&keep, b"precious").unwrap();
    let o = l2m(&["replay", s(&empty), "--rrd", s(&keep)]);
    assert!(!o.status.success());
    assert_eq!(std::fs::read(&keep).unwrap(), b"precious");
    let left: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
