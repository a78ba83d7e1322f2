//! The reference Python `mcap` reader opens our files.
//!
//! Runs `tests/read_with_python.py` with `python3` when the `mcap` module is
//! importable (`python3 -m pip install mcap`); otherwise prints why it was
//! skipped. Set `L2M_REQUIRE_PYTHON_MCAP=1` (as CI does) to fail instead of
//! skipping.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;

use std::path::Path;
use std::process::Command;

use common::{SMALL, meta, record_episode, scratch, sequence};
use l2m_record::episode::MapGeometry;
use l2m_record::{DatasetWriter, EpisodeMeta, Shard};

/// Whether `python3` runs `code` (an import check); otherwise the test is
/// skipped with `install` as the advice, or fails when the environment
/// variable `require` is `1` (as `cargo xtask test` sets when it installed
/// the packages).
fn python_ready(test: &str, code: &str, require: &str, install: &str) -> bool {
    let why = match Command::new("python3").args(["-c", code]).output() {
        Ok(o) if o.status.success() => return true,
        Ok(o) => String::from_utf8_lossy(&o.stderr)
            .lines()
            .last()
            .unwrap_or("")
            .trim()
            .to_string(),
        Err(e) => format!("cannot run python3: {e}"),
    };
    if std::env::var(require).is_ok_and(|v| v == "1") {
        panic!("{require}=1 but python3 fails `{code}` ({why})");
    }
    eprintln!("SKIPPED {test}: python3 fails `{code}` ({why}); {install}");
    false
}

/// Runs `python3 ARGS`, which must succeed (`what` names it in the
/// failure), and returns its standard output.
fn python3(args: &[&std::ffi::OsStr], what: &str) -> Vec<u8> {
    let out = Command::new("python3").args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn read_with_python(files: &[&Path]) -> Vec<serde_json::Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_with_python.py");
    let mut args = vec![script.as_os_str()];
    args.extend(files.iter().map(|f| f.as_os_str()));
    String::from_utf8(python3(&args, "the Python mcap reader"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn python_mcap_reader_opens_dataset_and_episode_files() {
    if !python_ready(
        "python_mcap_reader_opens_dataset_and_episode_files",
        "import mcap.reader, mcap_protobuf.decoder, mcap_ros2.decoder",
        "L2M_REQUIRE_PYTHON_MCAP",
        "python3 -m pip install mcap mcap-protobuf-support mcap-ros2-support",
    ) {
        return;
    }
    let dir = scratch("python");
    let data = dir.join("data.mcap");
    let t = 3;
    let mut w = DatasetWriter::create(&data, meta(Shard::new(1, 2).unwrap(), t)).unwrap();
    for id in [1u64, 3, 5, 7] {
        w.write_sequence(&sequence(id, t, SMALL)).unwrap();
    }
    w.finish().unwrap();

    let ep = dir.join("episode.mcap");
    let size = common::sequence(0, 1, SMALL).remove(0).rgb;
    let camera = l2m_core::CameraIntrinsics::default().with_size(size.width, size.height);
    let geometry = MapGeometry {
        start: common::sequence(0, 1, SMALL).remove(0).pose,
        size: 8,
        cell: 0.1,
    };
    record_episode(
        &ep,
        EpisodeMeta::new(4, 2)
            .with_camera(camera)
            .with_map(geometry),
        5,
        &serde_json::json!({"success": false, "spl": 0.0}),
    );

    let reports = read_with_python(&[&data, &ep]);
    assert_eq!(reports.len(), 2);

    let d = &reports[0];
    assert_eq!(d["profile"], "l2m.dataset");
    let frames = 12;
    for topic in [
        "/pose",
        "/rgb",
        "/depth",
        "/labels",
        "/occ_single",
        "/occ_accum",
        "/gt_occ",
        "/gt_sem",
        "/segm_proj",
    ] {
        assert_eq!(d["message_counts"][topic], frames, "{topic}: {d}");
        assert_eq!(d["statistics_counts"][topic], frames, "{topic}");
    }
    let channels = d["channels"].as_array().unwrap();
    assert_eq!(channels.len(), 9);
    for c in channels {
        assert_eq!(c["schema_is_json"], true, "{c}");
        let enc = c["message_encoding"].as_str().unwrap();
        assert!(
            enc == "l2m.tensor" || (enc == "json" && c["schema_encoding"] == "jsonschema"),
            "{c}"
        );
    }
    let m = &d["metadata"]["l2m.dataset"];
    assert_eq!(m["format_version"], "1");
    assert_eq!(m["shard"], "1/2");
    assert_eq!(m["sequence_ids"], "[1,3,5,7]");
    let first = &d["first_messages"];
    assert_eq!(first["/rgb"]["shape"], serde_json::json!([12, 14, 3]));
    assert_eq!(first["/rgb"]["dtype"], "u8");
    assert_eq!(first["/depth"]["shape"], serde_json::json!([12, 14]));
    assert_eq!(first["/depth"]["dtype"], "f32");
    assert_eq!(first["/segm_proj"]["shape"], serde_json::json!([27, 8, 9]));
    assert_eq!(first["/gt_sem"]["shape"], serde_json::json!([1, 8, 9]));
    assert_eq!(
        (
            first["/occ_accum"]["id"].as_u64(),
            first["/occ_accum"]["step"].as_u64()
        ),
        (Some(1), Some(0))
    );
    assert_eq!(
        first["/pose"]["keys"],
        serde_json::json!(["scene_id", "sequence_id", "step", "x", "y", "yaw"])
    );

    let e = &reports[1];
    assert_eq!(e["profile"], "l2m.episode");
    for (topic, n) in [
        ("/step", 5),
        ("/camera/color/image_raw", 5),
        ("/camera/depth/image_raw", 5),
        ("/camera/semantic/image_raw", 5),
        ("/camera/color/camera_info", 5),
        ("/tf", 5),
        ("/markers", 5),
        ("/map/ego_sem", 3),
    ] {
        assert_eq!(e["message_counts"][topic], n, "{topic}: {e}");
    }
    let em = &e["metadata"]["l2m.episode"];
    let record: serde_json::Value = serde_json::from_str(em["record"].as_str().unwrap()).unwrap();
    assert_eq!(record, serde_json::json!({"success": false, "spl": 0.0}));
    assert_eq!(em["snapshot_interval"], "2");
    assert_eq!(em["format_version"], "3");
    assert_eq!(
        e["first_messages"]["/map/ego_sem"]["shape"],
        serde_json::json!([27, 4, 4])
    );
    assert_eq!(e["first_messages"]["/map/ego_sem"]["id"], 4);

    check_foxglove_channels(e, &geometry);
}

/// The Foxglove channels of the episode report `e`, decoded by the
/// protobuf runtime from the descriptors in the file, against what
/// `record_episode` wrote with map grid `geometry`.
fn check_foxglove_channels(e: &serde_json::Value, geometry: &MapGeometry) {
    let channel = |topic: &str| {
        e["channels"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["topic"] == topic)
            .cloned()
            .unwrap()
    };
    // The depth is a ROS 2 image, decoded by mcap_ros2 from the message
    // definition in the file.
    let c = channel("/camera/depth/image_raw");
    assert_eq!(c["schema_name"], "sensor_msgs/msg/Image", "{c}");
    assert_eq!(c["schema_encoding"], "ros2msg", "{c}");
    assert_eq!(c["message_encoding"], "cdr", "{c}");
    assert_eq!(
        e["first_messages"]["/camera/depth/image_raw"]["_type"],
        "sensor_msgs/msg/Image"
    );
    for (topic, schema) in [
        ("/camera/color/image_raw", "foxglove.RawImage"),
        ("/camera/semantic/image_raw", "foxglove.RawImage"),
        ("/camera/color/camera_info", "foxglove.CameraCalibration"),
        ("/tf", "foxglove.FrameTransforms"),
        ("/markers", "foxglove.SceneUpdate"),
    ] {
        let c = channel(topic);
        assert_eq!(c["schema_name"], schema, "{c}");
        assert_eq!(c["schema_encoding"], "protobuf", "{c}");
        assert_eq!(c["message_encoding"], "protobuf", "{c}");
        assert_eq!(e["first_messages"][topic]["_type"], schema);
    }
    let f = common::sequence(0, 1, SMALL).remove(0);
    let (w, h) = (f.rgb.width as u64, f.rgb.height as u64);
    let first = &e["first_messages"];
    let rgb = &first["/camera/color/image_raw"];
    assert_eq!(rgb["encoding"], "rgb8");
    assert_eq!(
        (rgb["width"].as_u64(), rgb["height"].as_u64()),
        (Some(w), Some(h))
    );
    assert_eq!(rgb["step"].as_u64(), Some(3 * w));
    assert_eq!(rgb["data"]["bytes"].as_u64(), Some(3 * w * h));
    assert_eq!(
        rgb["data"]["first"].as_u64(),
        Some(u64::from(f.rgb.data[0]))
    );
    assert_eq!(rgb["frame_id"], "camera");
    let depth = &first["/camera/depth/image_raw"];
    assert_eq!(depth["encoding"], "32FC1");
    assert_eq!(depth["frame_id"], "camera");
    assert_eq!(depth["is_bigendian"], 0);
    assert_eq!(depth["step"].as_u64(), Some(4 * w));
    assert_eq!(depth["data"]["bytes"].as_u64(), Some(4 * w * h));
    assert_eq!(
        depth["data"]["first"].as_f64(),
        Some(f64::from(f.depth.data[0]))
    );
    assert_eq!(first["/camera/semantic/image_raw"]["encoding"], "mono8");
    // K of the camera the recording was given.
    let cam = l2m_core::CameraIntrinsics::default().with_size(w as usize, h as usize);
    let (fx, fy, cx, cy) = cam.pinhole();
    let k: Vec<f64> = first["/camera/color/camera_info"]["K"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let want = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0].map(f64::from);
    assert_eq!(k.len(), 9);
    for (a, b) in k.iter().zip(want) {
        assert!((a - b).abs() < 1e-9, "K {k:?} against {want:?}");
    }
    // map -> base_link is the pose; base_link -> camera the optical frame
    // at the camera height.
    let tfs = first["/tf"]["transforms"].as_array().unwrap();
    assert_eq!(tfs.len(), 2);
    assert_eq!(
        (&tfs[0]["parent_frame_id"], &tfs[0]["child_frame_id"]),
        (&serde_json::json!("map"), &serde_json::json!("base_link"))
    );
    let x = tfs[0]["translation"]["x"].as_f64().unwrap_or(0.0);
    assert!((x - f64::from(f.pose.x)).abs() < 1e-6, "{tfs:?}");
    let qz = tfs[0]["rotation"]["z"].as_f64().unwrap_or(0.0);
    assert!((qz - (0.5 * f64::from(f.pose.yaw)).sin()).abs() < 1e-6);
    assert_eq!(tfs[1]["child_frame_id"], "camera");
    let z = tfs[1]["translation"]["z"].as_f64().unwrap();
    assert!((z - f64::from(cam.camera_height)).abs() < 1e-6);
    // The trajectory so far (one point at step 0) and the goal cell [1, 2]
    // of the map's grid, in the map frame.
    let entities = first["/markers"]["entities"].as_array().unwrap();
    let by_id = |id: &str| entities.iter().find(|e| e["id"] == id).unwrap();
    let line = &by_id("trajectory")["lines"][0];
    assert_eq!(by_id("trajectory")["frame_id"], "map");
    let pts = line["points"].as_array().unwrap();
    assert_eq!(pts.len(), 1);
    assert!((pts[0]["x"].as_f64().unwrap() - f64::from(f.pose.x)).abs() < 1e-6);
    let sphere = &by_id("goal")["spheres"][0]["pose"]["position"];
    let [gx, gy] = geometry.cell_centre([1, 2]);
    let grid = l2m_core::EgoGrid::new(8, 0.1);
    let want = grid.cell_to_world(&f.pose, 1, 2);
    assert!((gx - f64::from(want.x)).abs() < 1e-6 && (gy - f64::from(want.y)).abs() < 1e-6);
    assert!(
        (sphere["x"].as_f64().unwrap() - gx).abs() < 1e-6,
        "{sphere}"
    );
    assert!(
        (sphere["y"].as_f64().unwrap() - gy).abs() < 1e-6,
        "{sphere}"
    );
}

/// `rerun mcap convert` (the rerun SDK's CLI, rerun-sdk 0.36.3) turns an
/// episode file's Foxglove channels into rerun entities: the images into
/// Image (RGB as 8-bit RGB) and DepthImage (one 32-bit float channel: rerun
/// 0.36's importer makes a depth image only of a ROS 2 `sensor_msgs/Image`,
/// which is why the depth channel is one),
/// the calibration into a Pinhole with our K, the transforms into
/// Transform3D between the named frames. Skipped when the SDK is missing,
/// unless `L2M_REQUIRE_PYTHON_RERUN=1` (as `cargo xtask test` sets when it
/// installed it).
#[test]
fn rerun_mcap_convert_finds_image_pinhole_and_transforms() {
    if !python_ready(
        "rerun_mcap_convert_finds_image_pinhole_and_transforms",
        "import rerun; assert rerun.__version__ == '0.36.3'",
        "L2M_REQUIRE_PYTHON_RERUN",
        "python3 -m pip install rerun-sdk==0.36.3",
    ) {
        return;
    }
    let dir = scratch("rerun-convert");
    let ep = dir.join("episode.mcap");
    let f = sequence(0, 1, SMALL).remove(0);
    let camera = l2m_core::CameraIntrinsics::default().with_size(f.rgb.width, f.rgb.height);
    let steps = 4;
    record_episode(
        &ep,
        EpisodeMeta::new(1, 2).with_camera(camera),
        steps,
        &serde_json::json!({"success": true}),
    );
    let rrd = dir.join("episode.rrd");
    let convert = ["-m", "rerun", "mcap", "convert"].map(std::ffi::OsStr::new);
    let mut args = convert.to_vec();
    args.extend([ep.as_os_str(), "-o".as_ref(), rrd.as_os_str()]);
    python3(&args, "rerun mcap convert");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/rrd_components.py");
    let out = python3(&[script.as_os_str(), rrd.as_os_str()], "reading the .rrd");
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    let first = |entity: &str, column: &str| v[entity][column].clone();
    let rows = |entity: &str, column: &str| v[entity][format!("{column}#rows")].as_u64();
    let fmt = first("/camera/color/image_raw", "Image:format");
    assert_eq!(
        (fmt["width"].as_u64(), fmt["height"].as_u64()),
        (Some(f.rgb.width as u64), Some(f.rgb.height as u64)),
        "{v}"
    );
    assert_eq!(fmt["color_model"], 2, "RGB: {v}");
    assert_eq!(
        rows("/camera/color/image_raw", "Image:buffer"),
        Some(u64::from(steps))
    );
    let depth = first("/camera/depth/image_raw", "DepthImage:format");
    assert_eq!(depth["channel_datatype"], 34, "one f32 channel: {v}");
    assert_eq!(
        rows("/camera/depth/image_raw", "DepthImage:buffer"),
        Some(u64::from(steps))
    );
    let (fx, fy, cx, cy) = camera.pinhole();
    // Column-major 3 x 3.
    let k = first("/camera/color/camera_info", "Pinhole:image_from_camera");
    let want = [fx, 0.0, 0.0, 0.0, fy, 0.0, cx, cy, 1.0];
    let got: Vec<f64> = k
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for (a, b) in got.iter().zip(want) {
        assert!((a - f64::from(b)).abs() < 1e-5, "{got:?} against {want:?}");
    }
    assert_eq!(
        first("/camera/color/camera_info", "Pinhole:parent_frame"),
        "camera"
    );
    // Two transforms a step: map -> base_link and base_link -> camera.
    assert_eq!(
        rows("/tf", "Transform3D:translation"),
        Some(2 * u64::from(steps)),
        "{v}"
    );
    let parents = v["/tf"]["Transform3D:parent_frame#values"].clone();
    assert!(
        parents.as_array().unwrap().iter().any(|p| p == "map"),
        "{v}"
    );
    assert!(
        parents.as_array().unwrap().iter().any(|p| p == "base_link"),
        "{v}"
    );
}
