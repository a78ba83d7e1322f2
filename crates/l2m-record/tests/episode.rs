//! Episode recordings: round trip, atomicity and argument checks.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;

use std::collections::BTreeMap;

use common::scratch;
use l2m_core::image::Image;
use l2m_core::{Action, Pose2, Rng};
use l2m_record::{
    Array, EpisodeMeta, EpisodeReader, EpisodeRecorder, Error, RecordedStep, StepRecord,
};

fn step(s: u32, with_semantic: bool) -> RecordedStep {
    let mut rng = Rng::derive(99, u64::from(s));
    let (h, w) = (6, 9);
    let rgb = Image::from_vec(
        w,
        h,
        3,
        (0..h * w * 3)
            .map(|_| (rng.next_u64() % 256) as u8)
            .collect(),
    );
    let depth = Image::from_vec(w, h, 1, (0..h * w).map(|_| rng.f32() * 5.0).collect());
    let semantic = with_semantic.then(|| {
        Image::from_vec(
            w,
            h,
            1,
            (0..h * w).map(|_| (rng.next_u64() % 27) as u8).collect(),
        )
    });
    let action = Action::from_id((s % 4) as u8);
    RecordedStep {
        record: StepRecord {
            step: s,
            pose: Pose2::new(0.25 * s as f32, -1.0, 0.1 * s as f32),
            action,
            goal_cell: (s > 1).then_some([100 + s as usize, 7]),
            stop: action == Some(Action::Stop),
            extra: serde_json::json!({"distance_to_goal": 3.5 - s as f64 * 0.25}),
        },
        rgb,
        depth,
        semantic,
        maps: BTreeMap::new(),
    }
}

fn map(s: u32, c: usize) -> Array<f32> {
    let n = c * 5 * 4;
    Array::new(
        vec![c, 5, 4],
        (0..n).map(|i| i as f32 + 1000.0 * s as f32).collect(),
    )
    .unwrap()
}

#[test]
fn episode_recording_round_trip() {
    let dir = scratch("episode_round_trip");
    let path = dir.join("ep-0003.mcap");
    let mut meta = EpisodeMeta::new(3, 3);
    meta.params = serde_json::json!({"scene": "val-house-2", "goal": "chair"});
    let mut rec = EpisodeRecorder::create(&path, meta.clone()).unwrap();
    let n = 8u32;
    let mut expected = Vec::new();
    for s in 0..n {
        let mut st = step(s, s % 2 == 0);
        rec.record_step(&st.record, &st.rgb, &st.depth, st.semantic.as_ref())
            .unwrap();
        let last = s == n - 1;
        assert_eq!(rec.snapshot_due(s), s % 3 == 0);
        if rec.snapshot_due(s) || last {
            let ego = map(s, 27);
            let unc = map(s, 1);
            rec.record_maps(s, &[("ego/semantic", &ego), ("global/uncertainty", &unc)])
                .unwrap();
            st.maps.insert("ego/semantic".into(), ego);
            st.maps.insert("global/uncertainty".into(), unc);
        }
        expected.push(st);
    }
    assert!(!path.exists());
    let record = serde_json::json!({"success": true, "spl": 0.72, "steps": n, "path": [[0.0, 1.0], [0.5, 1.0]]});
    let info = rec.finish(&record).unwrap();
    assert_eq!((info.steps, info.snapshots), (8, 8)); // 4 snapshot steps x 2 maps
    assert_eq!(info.map_names, vec!["ego/semantic", "global/uncertainty"]);

    let mut r = EpisodeReader::open(&path).unwrap();
    assert_eq!(r.info(), &info);
    assert_eq!(r.record(), &record);
    assert_eq!(r.info().meta, meta);
    let back: Vec<RecordedStep> = r.steps().unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(back.len(), expected.len());
    for (b, e) in back.iter().zip(&expected) {
        assert_eq!(b, e, "step {}", e.record.step);
    }
    let snap_steps: Vec<u32> = back
        .iter()
        .filter(|s| !s.maps.is_empty())
        .map(|s| s.record.step)
        .collect();
    assert_eq!(snap_steps, vec![0, 3, 6, 7]);
    assert_eq!(back[6].maps["ego/semantic"].shape(), &[27, 5, 4]);
}

#[test]
fn recorder_rejects_bad_calls() {
    let dir = scratch("episode_bad");
    let path = dir.join("ep.mcap");
    let mut rec = EpisodeRecorder::create(&path, EpisodeMeta::new(0, 2)).unwrap();
    let s0 = step(0, false);
    let m = map(0, 2);
    let e = rec.record_maps(0, &[("m", &m)]).unwrap_err().to_string();
    assert!(e.contains("not the step recorded last"), "{e}");
    rec.record_step(&s0.record, &s0.rgb, &s0.depth, None)
        .unwrap();
    let e = rec
        .record_step(&s0.record, &s0.rgb, &s0.depth, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("step 0 is not after the previous step 0"), "{e}");
    let flat = Array::new(vec![5, 4], vec![0.0; 20]).unwrap();
    let e = rec.record_maps(0, &[("m", &flat)]).unwrap_err();
    assert!(
        matches!(&e, Error::Shape { field, .. } if field == "map `m`"),
        "{e}"
    );
    assert!(
        rec.record_maps(0, &[("bad name", &m)])
            .unwrap_err()
            .to_string()
            .contains("bad name")
    );
    assert!(
        rec.record_maps(0, &[("m", &m), ("m", &m)])
            .unwrap_err()
            .to_string()
            .contains("twice")
    );
    rec.record_maps(0, &[("m", &m)]).unwrap();
    assert!(
        rec.record_maps(0, &[("m", &m)])
            .unwrap_err()
            .to_string()
            .contains("already")
    );
    let mut s1 = step(1, false);
    s1.depth = Image::from_vec(3, 2, 1, vec![0.0; 6]);
    let e = rec
        .record_step(&s1.record, &s1.rgb, &s1.depth, None)
        .unwrap_err();
    assert!(
        matches!(&e, Error::Shape { field, .. } if field == "depth"),
        "{e}"
    );
    let s1 = step(1, false);
    rec.record_step(&s1.record, &s1.rgb, &s1.depth, None)
        .unwrap();
    rec.finish(&serde_json::Value::Null).unwrap();
    let mut r = EpisodeReader::open(&path).unwrap();
    let steps: Vec<_> = r.steps().unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(steps.len(), 2);
    assert_eq!(steps[0].maps.len(), 1);
}

#[test]
fn unfinished_and_truncated_recordings_are_rejected() {
    let dir = scratch("episode_truncated");
    let path = dir.join("ep.mcap");
    let tmp = {
        let mut rec = EpisodeRecorder::create(&path, EpisodeMeta::new(0, 1)).unwrap();
        let s = step(0, true);
        rec.record_step(&s.record, &s.rgb, &s.depth, s.semantic.as_ref())
            .unwrap();
        rec.temp_path().to_path_buf()
    };
    assert!(!path.exists() && tmp.exists());
    let e = EpisodeReader::open(&tmp).err().unwrap();
    assert!(matches!(e, Error::Truncated { .. }), "{e}");

    let mut rec = EpisodeRecorder::create(&path, EpisodeMeta::new(0, 1)).unwrap();
    let s = step(0, true);
    rec.record_step(&s.record, &s.rgb, &s.depth, s.semantic.as_ref())
        .unwrap();
    rec.finish(&serde_json::json!({"ok": 1})).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() - 3]).unwrap();
    let e = EpisodeReader::open(&cut).err().unwrap();
    assert!(
        matches!(e, Error::Truncated { .. }) && e.to_string().contains("cut.mcap"),
        "{e}"
    );
    // A dataset reader refuses an episode file and vice versa.
    assert!(matches!(
        l2m_record::DatasetReader::open(&path).err().unwrap(),
        Error::WrongKind { .. }
    ));
}
