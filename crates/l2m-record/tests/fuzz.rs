//! Fuzzing the MCAP readers (issue 23): mutants of a small dataset and of
//! an episode recording (`l2m_core::fuzz`), read whole from memory; an
//! error is fine, a panic or an abort is a failure. `L2M_FUZZ_SECONDS` sets
//! the budget per target (default 3 s; a campaign runs for hours).

#![allow(clippy::unwrap_used)]

mod common;

use std::io::Cursor;

use common::{SMALL, meta, record_episode, scratch, sequence};
use l2m_core::fuzz;
use l2m_record::{DatasetReader, DatasetWriter, EpisodeMeta, EpisodeReader, Shard};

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
    record_episode(
        &p,
        EpisodeMeta::new(2, 2),
        3,
        &serde_json::json!({"success": false}),
    );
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

/// A killed writer's temporary file, as `DatasetWriter::resume` finds it:
/// frames big enough that the first MCAP chunk is on disk, the last one not.
fn unfinished_seed(path: &std::path::Path) -> Vec<u8> {
    let sizes = common::Sizes {
        image: 48,
        crop: 24,
        segm: true,
    };
    let (mut w, _) = DatasetWriter::resume(path, meta(Shard::FULL, 2)).unwrap();
    for id in 1u64..=6 {
        w.write_sequence(&sequence(id, 2, sizes)).unwrap();
    }
    let tmp = w.temp_path().to_path_buf();
    drop(w);
    std::fs::read(tmp).unwrap()
}

/// The reader of unfinished files (`DatasetWriter::resume`): mutants of a
/// killed writer's temporary file, with a matching marker beside it. Every
/// mutant must resume or fail cleanly, and a resumed file must finish into
/// a file the dataset reader opens.
#[test]
fn fuzz_resume_of_unfinished_files() {
    let dir = scratch("fuzz-resume");
    let path = dir.join("data.mcap");
    let seed = unfinished_seed(&path);
    let tmp = l2m_record::temp_path(&path);
    let marker = l2m_record::resume_marker(&path);
    let stamp = std::fs::read(&marker).unwrap();
    let r = fuzz::run("mcap-unfinished", &[seed], false, 200, |b| {
        std::fs::write(&tmp, b).unwrap();
        std::fs::write(&marker, &stamp).unwrap();
        let Ok((w, found)) = DatasetWriter::resume(&path, meta(Shard::FULL, 2)) else {
            return false;
        };
        let info = w.finish().unwrap();
        assert_eq!(info.sequences, found.sequences);
        assert_eq!(
            DatasetReader::open(&path).unwrap().len() as u64,
            found.sequences
        );
        found.sequences > 0
    });
    eprintln!("mcap-unfinished: {r:?}");
    assert!(r.accepted >= 1);
}
