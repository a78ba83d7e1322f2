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
use l2m_record::{DatasetWriter, EpisodeMeta, Shard};

fn python_with_mcap() -> Result<(), String> {
    let out = Command::new("python3")
        .args(["-c", "import mcap.reader"])
        .output()
        .map_err(|e| format!("cannot run python3: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "python3 cannot import mcap ({}); install it with `python3 -m pip install mcap`",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
                .trim()
        ))
    }
}

fn read_with_python(files: &[&Path]) -> Vec<serde_json::Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_with_python.py");
    let out = Command::new("python3")
        .arg(script)
        .args(files)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "the Python mcap reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn python_mcap_reader_opens_dataset_and_episode_files() {
    if let Err(why) = python_with_mcap() {
        if std::env::var("L2M_REQUIRE_PYTHON_MCAP").is_ok_and(|v| v == "1") {
            panic!("L2M_REQUIRE_PYTHON_MCAP=1 but {why}");
        }
        eprintln!("SKIPPED python_mcap_reader_opens_dataset_and_episode_files: {why}");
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
    record_episode(
        &ep,
        EpisodeMeta::new(4, 2),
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
        ("/rgb", 5),
        ("/depth", 5),
        ("/semantic", 5),
        ("/map/ego_sem", 3),
    ] {
        assert_eq!(e["message_counts"][topic], n, "{topic}: {e}");
    }
    let em = &e["metadata"]["l2m.episode"];
    let record: serde_json::Value = serde_json::from_str(em["record"].as_str().unwrap()).unwrap();
    assert_eq!(record, serde_json::json!({"success": false, "spl": 0.0}));
    assert_eq!(em["snapshot_interval"], "2");
    assert_eq!(
        e["first_messages"]["/map/ego_sem"]["shape"],
        serde_json::json!([27, 4, 4])
    );
    assert_eq!(e["first_messages"]["/map/ego_sem"]["id"], 4);
}
