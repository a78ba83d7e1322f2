//! `l2m collect-active` end to end with the bundled segmenter and offline
//! ensemble: it writes an MCAP dataset that the dataset reader accepts, with
//! the objective, split and sequence length it was given; the same seed
//! gives the same frames; the two halves of a sharded run are the whole
//! run's sequences; and a predictor folder without `ensemble.json` makes it
//! exit non-zero naming the file.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use l2m_record::{DatasetReader, FrameSample};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "l2m-cli-collect-active-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn collect(predictor: &Path, out: &Path, extra: &[&str]) -> Output {
    let models = repo().join("datasets/models/small");
    Command::new(env!("CARGO_BIN_EXE_l2m"))
        .current_dir(repo())
        .arg("collect-active")
        .args(["--objective", "bald", "--split", "train"])
        .arg("--predictor")
        .arg(predictor)
        .arg("--segmenter")
        .arg(models.join("segmenter"))
        .args(["--max-sequences", "2", "--steps", "3", "--seed", "5"])
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("run l2m")
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "collect-active failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn frames(path: &Path) -> (l2m_record::DatasetInfo, Vec<Vec<FrameSample>>) {
    let mut r = DatasetReader::open(path).unwrap();
    let info = r.info().clone();
    let seqs = (0..r.len()).map(|i| r.read_sequence(i).unwrap()).collect();
    (info, seqs)
}

#[test]
fn collect_active_writes_a_seeded_dataset_and_names_a_missing_manifest() {
    let dir = tmpdir("e2e");
    let offline = repo().join("datasets/models/small/offline");
    let a = dir.join("a.mcap");
    let b = dir.join("b.mcap");
    ok(&collect(&offline, &a, &[]));
    ok(&collect(&offline, &b, &[]));

    let (info, seqs) = frames(&a);
    assert_eq!(info.sequences, 2);
    assert_eq!(info.frames, 6);
    assert_eq!(info.meta.steps_per_sequence, 3);
    assert_eq!(info.meta.seed, 5);
    assert_eq!(info.meta.params["kind"], "active");
    assert_eq!(info.meta.params["objective"], "bald");
    assert_eq!(info.meta.params["split"], "train");
    assert_eq!(info.meta.params["planned_sequences"], 2);
    assert_eq!(info.sequence_ids, vec![0, 1]);
    for (k, seq) in seqs.iter().enumerate() {
        assert_eq!(seq.len(), 3);
        for (t, f) in seq.iter().enumerate() {
            assert_eq!(f.sequence_id, k as u64);
            assert_eq!(f.step, t as u32);
            assert_eq!(f.gt_sem.shape(), f.gt_occ.shape());
            // Ground truth holds class ids: 3 occupancy classes, 27 semantic.
            assert!(f.gt_occ.data().iter().all(|&c| c < 3));
            assert!(f.gt_sem.data().iter().all(|&c| c < 27));
            assert!(f.depth.data.iter().all(|d| d.is_finite() && *d >= 0.0));
        }
    }
    // Same seed, same frames.
    let (_, again) = frames(&b);
    assert_eq!(seqs, again, "two runs with seed 5 differ");

    // Shards 0/2 and 1/2 hold sequences 0 and 1 of the whole run.
    for (i, want) in [(0usize, 0usize), (1, 1)] {
        let s = dir.join(format!("shard{i}.mcap"));
        ok(&collect(&offline, &s, &["--shard", &format!("{i}/2")]));
        let (info, got) = frames(&s);
        assert_eq!(info.sequence_ids, vec![want as u64]);
        assert_eq!(got[0], seqs[want], "shard {i}/2 differs from the whole run");
    }

    // A predictor folder without its manifest: a clear error, no output.
    let empty = dir.join("no-ensemble");
    std::fs::create_dir_all(&empty).unwrap();
    let bad = dir.join("bad.mcap");
    let o = collect(&empty, &bad, &[]);
    assert!(
        !o.status.success(),
        "a folder without ensemble.json was accepted"
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("ensemble.json") && err.contains("no-ensemble"),
        "the error does not name the missing manifest: {err}"
    );
    assert!(!bad.exists(), "a failed run left {}", bad.display());
    let _ = std::fs::remove_dir_all(&dir);
}
