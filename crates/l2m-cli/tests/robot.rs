//! `l2m map` on recorded runs: a live episode of our world (`eval --record`,
//! learned map) is mapped again from its recording (Foxglove schemas) and
//! from ROS 2 bags that the Python ROS 2 MCAP writer (`mcap-ros2-support`)
//! makes of its frames (`tests/ros2_bag.py`: rgb8 + 32FC1 + /tf; bgr8 +
//! 16UC1 millimetres + /odom with jittered stamps; a camera of half the
//! resolution); each map must equal the live episode's within the
//! tolerances stated below (and in docs/robot.md). Bad bags must fail
//! with errors that name what is wrong.
//!
//! The Python bag checks are skipped with a message when `mcap_ros2` is
//! missing, and required under `L2M_REQUIRE_PYTHON_MCAP=1` (as
//! `cargo xtask test` sets it).

#![allow(clippy::unwrap_used)] // test code may unwrap

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use l2m_record::{Array, EpisodeReader};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-cli-robot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn l2m(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_l2m"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("run l2m")
}

fn ok(o: &Output, what: &str) -> String {
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{what} failed:\n{err}");
    err
}

fn failed(o: &Output, what: &str) -> String {
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success(), "{what} should have failed:\n{err}");
    assert!(!err.contains("panicked"), "{what} panicked:\n{err}");
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The live episode: 30 steps of the L2M agent, recorded with its final maps.
fn live() -> &'static PathBuf {
    static LIVE: OnceLock<PathBuf> = OnceLock::new();
    LIVE.get_or_init(|| {
        let dir = scratch("live");
        let rec = dir.join("rec");
        let o = l2m(&[
            "eval",
            "--policy",
            "upper-bound",
            "--limit",
            "1",
            "--max-steps",
            "30",
            "--threads",
            "1",
            "--out",
            s(&dir.join("eval")),
            "--record",
            s(&rec),
            "--snapshot-interval",
            "0",
        ]);
        ok(&o, "l2m eval --record");
        let files: Vec<PathBuf> = std::fs::read_dir(&rec)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        assert_eq!(files.len(), 1, "{files:?}");
        files[0].clone()
    })
}

/// The maps of the last snapshot of an episode recording, and the steps.
fn final_maps(file: &Path) -> (BTreeMap<String, Array<f32>>, usize) {
    let mut r = EpisodeReader::open(file).unwrap();
    let mut last = BTreeMap::new();
    let mut steps = 0;
    for step in r.steps().unwrap() {
        let step = step.unwrap();
        steps += 1;
        if !step.maps.is_empty() {
            last = step.maps;
        }
    }
    (last, steps)
}

fn target_of(file: &Path) -> String {
    let r = EpisodeReader::open(file).unwrap();
    r.info().meta.params["target"].as_str().unwrap().to_string()
}

/// Per global layer: the fraction of cells that differ (labels: any
/// difference; probabilities: by more than 1e-3) and the largest difference.
fn differences(
    a: &BTreeMap<String, Array<f32>>,
    b: &BTreeMap<String, Array<f32>>,
) -> BTreeMap<String, (f64, f32)> {
    let mut out = BTreeMap::new();
    for (name, x) in a.iter().filter(|(k, _)| k.starts_with("global/")) {
        let y = b
            .get(name)
            .unwrap_or_else(|| panic!("the map lacks {name}"));
        assert_eq!(x.shape(), y.shape(), "{name}");
        let labels = name.ends_with("semantic") || name.ends_with("occupancy");
        let (mut n, mut top) = (0usize, 0.0f32);
        for (p, q) in x.data().iter().zip(y.data()) {
            let d = (p - q).abs();
            top = top.max(d);
            if d > if labels { 0.0 } else { 1e-3 } {
                n += 1;
            }
        }
        out.insert(name.clone(), (n as f64 / x.data().len() as f64, top));
    }
    out
}

/// The stated tolerance: at most `cells` of the cells of any global layer
/// differ (labels at all, probabilities by more than 1e-3).
fn assert_close(what: &str, d: &BTreeMap<String, (f64, f32)>, cells: f64) {
    eprintln!("{what}: {d:?}");
    for (name, &(frac, _)) in d {
        assert!(
            frac <= cells,
            "{what}: {name}: {:.4} % of the cells differ (tolerance {:.4} %): {d:?}",
            100.0 * frac,
            100.0 * cells
        );
    }
}

fn map_run(
    input: &Path,
    out: &Path,
    extra: &[&str],
) -> (BTreeMap<String, Array<f32>>, serde_json::Value) {
    let target = target_of(live());
    let mut args = vec![
        "map",
        "--input",
        s(input),
        "--out",
        s(out),
        "--target",
        &target,
    ];
    args.extend_from_slice(extra);
    ok(&l2m(&args), "l2m map");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let (maps, _) = final_maps(&out.join("map.mcap"));
    (maps, summary)
}

#[test]
fn our_recording_maps_to_the_live_map() {
    let dir = scratch("fox");
    let (live_maps, steps) = final_maps(live());
    assert!(live_maps.contains_key("global/semantic"));
    let (maps, summary) = map_run(live(), &dir.join("map"), &[]);
    assert_eq!(summary["frames"]["mapped"], steps);
    assert_eq!(summary["frames"]["skipped"], 0);
    assert_eq!(summary["camera"]["identity"], true);
    assert_eq!(summary["fixed_frame"], "map");
    // Same frames, poses rebuilt from the recorded transforms: the maps
    // agree but for cells whose projection a last-bit pose difference moves.
    assert_close("recording", &differences(&live_maps, &maps), 0.002);
    for f in [
        "map.safetensors",
        "occupancy.png",
        "semantic.png",
        "uncertainty.png",
    ] {
        assert!(dir.join("map").join(f).is_file(), "{f}");
    }
    // The safetensors layers, with the grid's placement.
    let bytes = std::fs::read(dir.join("map/map.safetensors")).unwrap();
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    for (name, c) in [
        ("occupancy", 3),
        ("semantic", 27),
        ("uncertainty", 27),
        ("explored", 1),
    ] {
        assert_eq!(st.tensor(name).unwrap().shape(), [c, 384, 384], "{name}");
    }
    let about: serde_json::Value =
        serde_json::from_str(&meta.metadata().as_ref().unwrap()["l2m.map"]).unwrap();
    assert_eq!(about["semantic_classes"][1], "chair");
    let grid = &about["grid"];
    assert_eq!(grid["frame_id"], "map");
    assert_eq!(grid["size"], 384);
}

fn python_bag(variant: &str, out: &Path) -> bool {
    let have = Command::new("python3")
        .args(["-c", "import mcap, mcap_protobuf, mcap_ros2"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !have {
        if std::env::var("L2M_REQUIRE_PYTHON_MCAP").is_ok_and(|v| v == "1") {
            panic!("L2M_REQUIRE_PYTHON_MCAP=1 but python3 lacks mcap, mcap_protobuf or mcap_ros2");
        }
        eprintln!("SKIPPED the ROS 2 bag check: python3 lacks mcap-ros2-support");
        return false;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ros2_bag.py");
    let o = Command::new("python3")
        .arg(&script)
        .arg(live())
        .arg(out)
        .arg(variant)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "ros2_bag.py {variant} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    true
}

#[test]
fn ros2_bags_from_the_python_writer_reproduce_the_live_map() {
    let dir = scratch("ros2");
    let (live_maps, steps) = final_maps(live());
    // rgb8, 32FC1 metres, /tf under a static map -> odom.
    let bag = dir.join("a.mcap");
    if !python_bag("a", &bag) {
        return;
    }
    let (maps, summary) = map_run(&bag, &dir.join("a"), &[]);
    assert_eq!(summary["frames"]["mapped"], steps);
    assert_eq!(summary["camera_frame"], "camera_color_optical_frame");
    assert_close("rgb8 + 32FC1 + /tf", &differences(&live_maps, &maps), 0.002);

    // bgr8 4 ms after 16UC1 millimetres, poses from /odom: millimetre depth
    // moves points by up to 0.5 mm, so a few more cells change.
    let bag = dir.join("b.mcap");
    assert!(python_bag("b", &bag));
    let (maps, summary) = map_run(&bag, &dir.join("b"), &["--odom-topic", "/odom"]);
    assert_eq!(summary["frames"]["mapped"], steps);
    assert_close(
        "bgr8 + 16UC1 + /odom",
        &differences(&live_maps, &maps),
        0.01,
    );

    // A camera of half the resolution (K halved): resampled to the models'
    // camera by nearest pixel, so the images are the live ones at half
    // the detail; the maps agree on most cells (a wrong K would move every
    // projected point and agree on few).
    let half = dir.join("half.mcap");
    assert!(python_bag("half", &half));
    let (maps, summary) = map_run(&half, &dir.join("half"), &[]);
    assert_eq!(summary["camera"]["identity"], false);
    assert_eq!(summary["camera"]["source"]["width"], 128);
    assert!(summary["camera"]["coverage"].as_f64().unwrap() > 0.99);
    assert_close("half resolution", &differences(&live_maps, &maps), 0.01);

    // A tolerance tighter than the 4 ms skips every frame, with the reason.
    let o = l2m(&[
        "map",
        "--input",
        s(&bag),
        "--out",
        s(&dir.join("c")),
        "--odom-topic",
        "/odom",
        "--sync-tolerance-ms",
        "1",
    ]);
    let err = failed(&o, "map with a 1 ms tolerance");
    assert!(
        err.contains("no frame can be mapped") && err.contains("unpaired"),
        "{err}"
    );
    // Every second frame.
    let (_, summary) = map_run(
        &bag,
        &dir.join("d"),
        &["--odom-topic", "/odom", "--stride", "2"],
    );
    assert_eq!(summary["frames"]["mapped"], steps.div_ceil(2));
}

#[test]
fn bad_bags_get_named_errors() {
    let dir = scratch("bad");
    let rec = live();
    let out = dir.join("out");
    let run = |extra: &[&str], input: &Path, what: &str| {
        let mut args = vec!["map", "--input", s(input), "--out", s(&out)];
        args.extend_from_slice(extra);
        failed(&l2m(&args), what)
    };
    // A missing topic lists those present.
    let e = run(&["--rgb-topic", "/nope"], rec, "missing topic");
    assert!(
        e.contains("no `/nope` topic") && e.contains("/camera/color/image_raw (foxglove.RawImage"),
        "{e}"
    );
    // A topic of the wrong kind.
    let e = run(&["--camera-info-topic", "/markers"], rec, "unknown schema");
    assert!(
        e.contains("topic `/markers`")
            && e.contains("`foxglove.SceneUpdate` in `protobuf` is not one this build reads"),
        "{e}"
    );
    let e = run(
        &[
            "--camera-info-topic",
            "/camera/depth/image_raw",
            "--depth-topic",
            "/camera/color/image_raw",
            "--rgb-topic",
            "/x",
        ],
        rec,
        "wrong schema",
    );
    assert!(e.contains("carries image, not camera info"), "{e}");
    // Ground truth is the simulator's, not a recording's.
    let e = run(&["--ground-truth"], rec, "ground truth");
    assert!(e.contains("no ground truth"), "{e}");
    // One topic for two streams.
    let e = run(
        &["--depth-topic", "/camera/color/image_raw"],
        rec,
        "same topic twice",
    );
    assert!(e.contains("both the RGB topic and the depth topic"), "{e}");
    // No transform to the world frame asked for.
    let e = run(&["--fixed-frame", "world"], rec, "no transform");
    assert!(
        e.contains("no transform from `world`") && e.contains("frames: base_link, camera, map"),
        "{e}"
    );
    let e = run(&["--camera-frame", "lidar"], rec, "unknown camera frame");
    assert!(e.contains("`lidar` is in no transform"), "{e}");
    // A truncated file.
    let bytes = std::fs::read(rec).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = run(&[], &cut, "truncated");
    assert!(e.contains("cut.mcap") && e.contains("truncated"), "{e}");
    // Not an MCAP file at all.
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"not a bag").unwrap();
    let e = run(&[], &junk, "not mcap");
    assert!(e.contains("junk.mcap"), "{e}");
    // Bags of the Python writer: an unknown colour encoding, mismatched sizes.
    let bag = dir.join("enc.mcap");
    if !python_bag("bad_encoding", &bag) {
        return;
    }
    let e = run(&[], &bag, "yuv422");
    assert!(
        e.contains("/camera/color/image_raw") && e.contains("unknown colour encoding `yuv422`"),
        "{e}"
    );
    let bag = dir.join("size.mcap");
    assert!(python_bag("bad_size", &bag));
    let e = run(&[], &bag, "mismatched sizes");
    assert!(
        e.contains("mismatched sizes") && e.contains("257x256"),
        "{e}"
    );
    // A camera pitched down by 10 degrees is refused frame by frame.
    let bag = dir.join("tilted.mcap");
    assert!(python_bag("tilted", &bag));
    let e = run(&[], &bag, "tilted");
    assert!(
        e.contains("skipped as tilted") && e.contains("tilted by 10.0 degrees"),
        "{e}"
    );
    // Odometry on a topic not named: the hint says where to look.
    let bag = dir.join("b.mcap");
    assert!(python_bag("b", &bag));
    let e = run(&[], &bag, "odometry not named");
    assert!(
        e.contains("--odom-topic") && e.contains("reach up to `base_link`"),
        "{e}"
    );
}
