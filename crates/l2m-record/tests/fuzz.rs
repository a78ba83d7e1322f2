//! Fuzzing the MCAP readers (issue 23): mutants of a small dataset and of
//! an episode recording (`l2m_core::fuzz`), read whole from memory; an
//! error is fine, a panic or an abort is a failure. `L2M_FUZZ_SECONDS` sets
//! the budget per target (default 3 s; a campaign runs for hours).

#![allow(clippy::unwrap_used)]

mod common;

use std::io::Cursor;

use common::{SMALL, meta, scratch, sequence};
use l2m_core::fuzz;
use l2m_record::tensor::Array;
use l2m_record::{
    DatasetReader, DatasetWriter, EpisodeMeta, EpisodeReader, EpisodeRecorder, Shard, StepRecord,
};

fn dataset_seed() -> Vec<u8> {
    let p = scratch("fuzz-data").join("data.mcap");
    let mut w = DatasetWriter::create(&p, meta(Shard::new(0, 1).unwrap(), 2)).unwrap();
    for id in [1u64, 2] {
        w.write_sequence(&sequence(id, 2, SMALL)).unwrap();
    }
    w.finish().unwrap();
    std::fs::read(&p).unwrap()
}

fn episode_seed() -> Vec<u8> {
    let p = scratch("fuzz-episode").join("episode.mcap");
    let mut rec = EpisodeRecorder::create(&p, EpisodeMeta::new(2, 2)).unwrap();
    let f = sequence(0, 1, SMALL).remove(0);
    for s in 0..3u32 {
        let r = StepRecord {
            step: s,
            pose: f.pose,
            action: l2m_core::Action::from_id((s % 4) as u8),
            goal_cell: Some([1, 2]),
            stop: false,
            extra: serde_json::Value::Null,
        };
        rec.record_step(&r, &f.rgb, &f.depth, Some(&f.labels))
            .unwrap();
        if rec.snapshot_due(s) {
            rec.record_maps(s, &[("ego_sem", &Array::filled(vec![27, 4, 4], 0.5))])
                .unwrap();
        }
    }
    rec.finish(&serde_json::json!({"success": false})).unwrap();
    std::fs::read(&p).unwrap()
}

#[test]
fn fuzz_dataset_reader() {
    let r = fuzz::run("mcap-dataset", &[dataset_seed()], false, 200, |b| {
        let Ok(mut r) = DatasetReader::from_reader(Cursor::new(b), "fuzz.mcap") else {
            return false;
        };
        let Ok(it) = r.sequences() else { return false };
        let mut ok = true;
        for s in it {
            ok &= s.is_ok();
        }
        ok
    });
    eprintln!("mcap-dataset: {r:?}");
    assert!(r.accepted >= 1);
}

#[test]
fn fuzz_episode_reader() {
    let r = fuzz::run("mcap-episode", &[episode_seed()], false, 200, |b| {
        let Ok(mut r) = EpisodeReader::from_reader(Cursor::new(b), "fuzz.mcap") else {
            return false;
        };
        let Ok(it) = r.steps() else { return false };
        let mut ok = true;
        for s in it {
            ok &= s.is_ok();
        }
        ok
    });
    eprintln!("mcap-episode: {r:?}");
    assert!(r.accepted >= 1);
}
