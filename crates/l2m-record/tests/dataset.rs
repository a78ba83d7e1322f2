//! Dataset files: round trip, atomicity, truncation, versions, sharding,
//! merging and streaming.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;

use std::cell::Cell;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::rc::Rc;

use common::{SMALL, Sizes, meta, scratch, sequence};
use l2m_record::{DatasetReader, DatasetWriter, Error, Shard, merge_shards, temp_path};

#[test]
fn round_trip_returns_identical_samples() {
    let dir = scratch("round_trip");
    let path = dir.join("data.mcap");
    let t = 4;
    let ids = [0u64, 3, 4, 9, 1000];
    let mut w = DatasetWriter::create(&path, meta(Shard::FULL, t)).unwrap();
    let written: Vec<_> = ids.iter().map(|&id| sequence(id, t, SMALL)).collect();
    for s in &written {
        w.write_sequence(s).unwrap();
    }
    assert!(!path.exists(), "nothing at the final path before finish");
    assert!(temp_path(&path).exists());
    let info = w.finish().unwrap();
    assert!(path.exists() && !temp_path(&path).exists());
    assert_eq!(info.sequence_ids, ids);
    assert_eq!(
        (info.sequences, info.frames, info.has_segm_proj),
        (5, 20, true)
    );

    let mut r = DatasetReader::open(&path).unwrap();
    assert_eq!(r.info(), &info);
    assert_eq!(r.len(), 5);
    let read: Vec<_> = r.sequences().unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(read, written);
    // Random access by position and by id.
    assert_eq!(r.read_sequence(3).unwrap(), written[3]);
    assert_eq!(r.read_sequence(0).unwrap(), written[0]);
    assert_eq!(r.read_sequence_by_id(1000).unwrap().unwrap(), written[4]);
    assert!(r.read_sequence_by_id(5).unwrap().is_none());
    assert!(
        r.read_sequence(5)
            .unwrap_err()
            .to_string()
            .contains("out of range")
    );
}

#[test]
fn round_trip_at_reference_sizes_without_segmentation() {
    let dir = scratch("reference_sizes");
    let path = dir.join("data.mcap");
    let sizes = Sizes {
        image: 128,
        crop: 64,
        segm: false,
    };
    let mut w = DatasetWriter::create(&path, meta(Shard::FULL, 10)).unwrap();
    let s = sequence(7, 10, sizes);
    assert_eq!(s[0].rgb.data.len(), 128 * 130 * 3);
    w.write_sequence(&s).unwrap();
    let info = w.finish().unwrap();
    assert!(!info.has_segm_proj);
    let mut r = DatasetReader::open(&path).unwrap();
    let back = r.read_sequence(0).unwrap();
    assert_eq!(back, s);
    assert_eq!(back[9].occ_accum.shape(), &[3, 64, 65]);
    assert!(back.iter().all(|f| f.segm_proj.is_none()));
}

#[test]
fn writer_rejects_bad_sequences_and_stays_usable() {
    let dir = scratch("bad_sequences");
    let path = dir.join("data.mcap");
    let t = 3;
    let mut w = DatasetWriter::create(&path, meta(Shard::FULL, t)).unwrap();
    w.write_sequence(&sequence(5, t, SMALL)).unwrap();

    let e = w
        .write_sequence(&sequence(5, t, SMALL))
        .unwrap_err()
        .to_string();
    assert!(e.contains("strictly increasing"), "{e}");
    let e = w
        .write_sequence(&sequence(6, 2, SMALL))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("2 frames given") && e.contains("3 per sequence"),
        "{e}"
    );

    let mut s = sequence(6, t, SMALL);
    s[1].occ_accum = l2m_record::Array::filled(vec![3, 8, 8], 0.0);
    let e = w.write_sequence(&s).unwrap_err();
    assert!(
        matches!(&e, Error::Shape { field, .. } if field == "occ_accum"),
        "{e}"
    );
    assert!(e.to_string().contains("[3, 8, 9]"), "{e}");

    let mut s = sequence(6, t, SMALL);
    s[2].segm_proj = None;
    assert!(
        w.write_sequence(&s)
            .unwrap_err()
            .to_string()
            .contains("segm_proj")
    );

    let mut s = sequence(6, t, SMALL);
    s[0].depth.channels = 3;
    assert!(
        w.write_sequence(&s)
            .unwrap_err()
            .to_string()
            .contains("depth")
    );

    let mut s = sequence(6, t, SMALL);
    s[1].step = 2;
    assert!(
        w.write_sequence(&s)
            .unwrap_err()
            .to_string()
            .contains("frame 1")
    );

    let mut s = sequence(6, t, SMALL);
    s[0].pose.x = f32::NAN;
    assert!(
        w.write_sequence(&s)
            .unwrap_err()
            .to_string()
            .contains("non-finite")
    );

    // A different crop size than the first sequence's is refused.
    let other = Sizes { crop: 6, ..SMALL };
    assert!(matches!(
        w.write_sequence(&sequence(6, t, other)),
        Err(Error::Shape { .. })
    ));

    // Nothing of the rejected sequences was written.
    w.write_sequence(&sequence(6, t, SMALL)).unwrap();
    w.finish().unwrap();
    let mut r = DatasetReader::open(&path).unwrap();
    assert_eq!(r.info().sequence_ids, vec![5, 6]);
    let all: Vec<_> = r.sequences().unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(all, vec![sequence(5, t, SMALL), sequence(6, t, SMALL)]);
}

fn write_small(path: &std::path::Path, ids: impl IntoIterator<Item = u64>) {
    let mut w = DatasetWriter::create(path, meta(Shard::FULL, 3)).unwrap();
    for id in ids {
        w.write_sequence(&sequence(id, 3, SMALL)).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn truncated_files_are_rejected_with_a_clear_error() {
    let dir = scratch("truncated");
    let path = dir.join("data.mcap");
    write_small(&path, 0..4);
    let full = std::fs::read(&path).unwrap();
    for cut in [1usize, 7, 8, 100, full.len() / 2, full.len() - 9] {
        let p = dir.join(format!("cut-{cut}.mcap"));
        std::fs::write(&p, &full[..full.len() - cut]).unwrap();
        let e = DatasetReader::open(&p)
            .err()
            .expect("truncated file must not open");
        assert!(matches!(e, Error::Truncated { .. }), "cut {cut}: {e:?}");
        let msg = e.to_string();
        assert!(msg.contains(&format!("cut-{cut}.mcap")), "{msg}");
        assert!(msg.contains("truncated or incomplete"), "{msg}");
    }
    // A few bytes only, and an empty file.
    for (name, bytes) in [("tiny.mcap", &full[..5]), ("empty.mcap", &full[..0])] {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        let e = DatasetReader::open(&p).err().unwrap();
        assert!(matches!(e, Error::Truncated { .. }), "{name}: {e}");
    }
    // Not an MCAP file at all.
    let p = dir.join("text.mcap");
    std::fs::write(
        &p,
        "hello, this is not an mcap file at all, it is just text",
    )
    .unwrap();
    let e = DatasetReader::open(&p).err().unwrap();
    assert!(matches!(e, Error::NotMcap { .. }), "{e}");
}

#[test]
fn an_unfinished_writer_leaves_only_an_incomplete_temp_file() {
    let dir = scratch("unfinished");
    let path = dir.join("data.mcap");
    let tmp;
    {
        let mut w = DatasetWriter::create(&path, meta(Shard::FULL, 3)).unwrap();
        for id in 0..6 {
            w.write_sequence(&sequence(id, 3, SMALL)).unwrap();
        }
        tmp = w.temp_path().to_path_buf();
        // Dropped without finish: a crash or an error path.
    }
    assert!(
        !path.exists(),
        "an unfinished file must never be at the final path"
    );
    assert!(tmp.exists());
    assert!(
        std::fs::metadata(&tmp).unwrap().len() > 1000,
        "data was written to the temp file"
    );
    let e = DatasetReader::open(&tmp)
        .err()
        .expect("an unfinished file must not open");
    assert!(matches!(e, Error::Truncated { .. }), "{e:?}");
    assert!(e.to_string().contains("data.mcap.tmp"), "{e}");
    // Finishing a new writer replaces the stale temp file.
    write_small(&path, 0..2);
    assert!(!tmp.exists());
    assert_eq!(DatasetReader::open(&path).unwrap().len(), 2);
}

/// Rewrites the `format_version` value in the metadata record in place: the
/// same length, so every offset and the summary stay valid. The metadata
/// record sits outside the chunks and is covered only by the data-section
/// CRC, which opening does not check (it would mean reading the whole file).
#[test]
fn wrong_format_version_is_rejected() {
    let dir = scratch("version");
    let path = dir.join("data.mcap");
    write_small(&path, 0..2);
    let mut bytes = std::fs::read(&path).unwrap();
    let key = b"format_version";
    let pos = bytes
        .windows(key.len())
        .position(|w| w == key)
        .expect("metadata key present");
    // The string map stores len-prefixed key then len-prefixed value "1".
    let value_at = pos + key.len() + 4;
    assert_eq!(&bytes[value_at - 4..value_at + 1], &[1, 0, 0, 0, b'1']);
    bytes[value_at] = b'9';
    let p = dir.join("v9.mcap");
    std::fs::write(&p, &bytes).unwrap();
    let e = DatasetReader::open(&p).err().unwrap();
    match &e {
        Error::UnsupportedVersion {
            found, expected, ..
        } => assert_eq!((found.as_str(), *expected), ("9", 1)),
        other => panic!("{other:?}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains("v9.mcap") && msg.contains("version 9") && msg.contains("reads version 1"),
        "{msg}"
    );
}

#[test]
fn an_mcap_without_dataset_metadata_is_not_a_dataset() {
    let dir = scratch("not_dataset");
    let path = dir.join("episode.mcap");
    let rec = l2m_record::episode::EpisodeRecorder::create(
        &path,
        l2m_record::episode::EpisodeMeta::new(0, 5),
    )
    .unwrap();
    rec.finish(&serde_json::json!({})).unwrap();
    let e = DatasetReader::open(&path).err().unwrap();
    assert!(matches!(e, Error::WrongKind { .. }), "{e}");
    assert!(e.to_string().contains("l2m.dataset"), "{e}");
}

#[test]
fn sharded_then_merged_equals_unsharded_byte_for_byte() {
    let dir = scratch("shards");
    let t = 3;
    // The work items of a run; item 5 is "skipped" (as the collector's skip
    // rules would), so ids have a gap.
    let items: Vec<u64> = (0..11).filter(|&i| i != 5).collect();
    let run = |shard: Shard, path: &std::path::Path| {
        let mut w = DatasetWriter::create(path, meta(shard, t)).unwrap();
        for &i in items.iter().filter(|&&i| shard.contains(i)) {
            w.write_sequence(&sequence(i, t, SMALL)).unwrap();
        }
        w.finish().unwrap()
    };
    let whole = dir.join("whole.mcap");
    run(Shard::FULL, &whole);
    let n = 3;
    let mut parts: Vec<_> = (0..n)
        .map(|i| {
            let p = dir.join(format!("part-{i}.mcap"));
            let info = run(Shard::new(i, n).unwrap(), &p);
            assert!(info.sequence_ids.iter().all(|id| id % 3 == u64::from(i)));
            p
        })
        .collect();
    parts.reverse(); // order of the inputs does not matter
    let merged = dir.join("merged.mcap");
    let info = merge_shards(&parts, &merged).unwrap();
    assert_eq!(info.meta.shard, Shard::FULL);
    assert_eq!(info.sequence_ids, items);
    assert_eq!(
        std::fs::read(&merged).unwrap(),
        std::fs::read(&whole).unwrap()
    );
    let mut r = DatasetReader::open(&merged).unwrap();
    let ids: Vec<u64> = r
        .sequences()
        .unwrap()
        .map(|s| s.unwrap()[0].sequence_id)
        .collect();
    assert_eq!(ids, items);

    // Missing, duplicated or foreign shards are refused.
    let e = merge_shards(&parts[..2], dir.join("x.mcap"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("3-way split") && e.contains("2 files"), "{e}");
    let dup = [parts[0].clone(), parts[0].clone(), parts[1].clone()];
    assert!(
        merge_shards(&dup, dir.join("x.mcap"))
            .unwrap_err()
            .to_string()
            .contains("are both shard")
    );
    let other = dir.join("other-seed.mcap");
    let mut m = meta(Shard::new(0, 3).unwrap(), t);
    m.seed = 1;
    DatasetWriter::create(&other, m).unwrap().finish().unwrap();
    let mixed = [other, parts[0].clone(), parts[1].clone()];
    let e = merge_shards(&mixed, dir.join("x.mcap"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("seed") || e.contains("both shard"), "{e}");
    assert!(!dir.join("x.mcap").exists());
}

#[test]
fn merge_rejects_overlapping_sequence_ids() {
    let dir = scratch("overlap");
    let a = dir.join("a.mcap");
    let b = dir.join("b.mcap");
    for (p, i, ids) in [(&a, 0, [1u64, 2]), (&b, 1, [2, 3])] {
        let mut w = DatasetWriter::create(p, meta(Shard::new(i, 2).unwrap(), 3)).unwrap();
        for id in ids {
            w.write_sequence(&sequence(id, 3, SMALL)).unwrap();
        }
        w.finish().unwrap();
    }
    let e = merge_shards(&[a, b], dir.join("m.mcap"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("sequence id 2 is in both"), "{e}");
    assert!(!dir.join("m.mcap").exists());
}

/// Counts the bytes read through it.
struct Counting<R> {
    inner: R,
    read: Rc<Cell<u64>>,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read.set(self.read.get() + n as u64);
        Ok(n)
    }
}

impl<R: Seek> Seek for Counting<R> {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

#[test]
fn streaming_reads_one_sequence_at_a_time() {
    let dir = scratch("streaming");
    let path = dir.join("data.mcap");
    // 24 sequences of ~95 KB of incompressible data each.
    let sizes = Sizes {
        image: 32,
        crop: 16,
        segm: true,
    };
    let t = 3;
    let n = 24u64;
    let mut w = DatasetWriter::create(&path, meta(Shard::FULL, t)).unwrap();
    for id in 0..n {
        w.write_sequence(&sequence(id, t, sizes)).unwrap();
    }
    w.finish().unwrap();
    let size = std::fs::metadata(&path).unwrap().len();
    assert!(size > 2_000_000, "{size}");

    let read = Rc::new(Cell::new(0u64));
    let file = Counting {
        inner: BufReader::with_capacity(8192, File::open(&path).unwrap()),
        read: read.clone(),
    };
    let mut r = DatasetReader::from_reader(file, &path).unwrap();
    let after_open = read.get();
    assert!(
        after_open < size / 20,
        "opening read {after_open} of {size} bytes"
    );
    let mut it = r.sequences().unwrap();
    let first = it.next().unwrap().unwrap();
    assert_eq!(first, sequence(0, t, sizes));
    let after_first = read.get();
    // One sequence is 1/24 of the file; chunks are about 1 MiB.
    assert!(
        after_first < size / 3,
        "the first sequence read {after_first} of {size} bytes"
    );
    let mut count = 1;
    let mut max_step = 0u64;
    let mut last = after_first;
    for s in it {
        let s = s.unwrap();
        assert_eq!(s[0].sequence_id, count);
        max_step = max_step.max(read.get() - last);
        last = read.get();
        count += 1;
    }
    assert_eq!(count, n);
    eprintln!(
        "file {size} B; open read {after_open} B; first sequence {after_first} B; largest step {max_step} B"
    );
    assert!(
        max_step < size / 3,
        "one sequence step read {max_step} of {size} bytes"
    );
    assert!(
        read.get() >= size * 9 / 10,
        "the whole pass reads the file once: {} of {size}",
        read.get()
    );

    // Random access to one sequence reads about one chunk, not the file.
    let before = read.get();
    assert_eq!(r.read_sequence(20).unwrap(), sequence(20, t, sizes));
    assert!(
        read.get() - before < size / 3,
        "random access read {} of {size}",
        read.get() - before
    );
}

#[test]
fn an_empty_dataset_round_trips() {
    let dir = scratch("empty");
    let path = dir.join("data.mcap");
    let info = DatasetWriter::create(&path, meta(Shard::new(2, 4).unwrap(), 10))
        .unwrap()
        .finish()
        .unwrap();
    assert_eq!((info.sequences, info.frames), (0, 0));
    let mut r = DatasetReader::open(&path).unwrap();
    assert!(r.is_empty());
    assert_eq!(r.info().meta.shard.to_string(), "2/4");
    assert_eq!(r.sequences().unwrap().count(), 0);
}

/// Frames big enough that a few sequences fill several MCAP chunks.
const BIG: Sizes = Sizes {
    image: 96,
    crop: 48,
    segm: true,
};

/// Writes `ids` through a resumed writer and drops it unfinished, as a
/// killed process would; returns the temporary file's bytes.
fn write_and_drop(path: &std::path::Path, ids: std::ops::Range<u64>, seed: u64) -> Vec<u8> {
    let mut m = meta(Shard::FULL, 3);
    m.seed = seed;
    let (mut w, _) = DatasetWriter::resume(path, m).unwrap();
    for id in ids {
        w.write_sequence(&sequence(id, 3, BIG)).unwrap();
    }
    let tmp = w.temp_path().to_path_buf();
    drop(w);
    std::fs::read(tmp).unwrap()
}

/// Resumes, writes the ids after the last recovered one, finishes; returns
/// what was recovered and the finished file's bytes.
fn resume_and_finish(path: &std::path::Path, n: u64) -> (l2m_record::Resumed, Vec<u8>) {
    let (mut w, r) = DatasetWriter::resume(path, meta(Shard::FULL, 3)).unwrap();
    let next = r.last_id.map_or(0, |l| l + 1);
    for id in next..n {
        w.write_sequence(&sequence(id, 3, BIG)).unwrap();
    }
    w.finish().unwrap();
    (r, std::fs::read(path).unwrap())
}

#[test]
fn a_killed_writer_resumes_to_the_uninterrupted_file() {
    let dir = scratch("resume");
    let path = dir.join("data.mcap");
    let n = 6;
    let mut w = DatasetWriter::create(&path, meta(Shard::FULL, 3)).unwrap();
    for id in 0..n {
        w.write_sequence(&sequence(id, 3, BIG)).unwrap();
    }
    w.finish().unwrap();
    let want = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    let tmp = temp_path(&path);
    let marker = l2m_record::resume_marker(&path);
    let mut recovered = Vec::new();
    for cut in [0.2f64, 0.55, 0.8, 1.0] {
        let bytes = write_and_drop(&path, 0..n, 42);
        assert!(marker.is_file() && !path.exists());
        std::fs::write(&tmp, &bytes[..(bytes.len() as f64 * cut) as usize]).unwrap();
        let (r, got) = resume_and_finish(&path, n);
        assert!(got == want, "cut at {cut}: the finished file differs");
        assert_eq!(r.last_id.map_or(0, |l| l + 1), r.sequences, "cut {cut}");
        assert!(r.note.is_none());
        recovered.push(r.sequences);
        assert!(!tmp.exists() && !marker.exists(), "cut {cut}: leftovers");
        std::fs::remove_file(&path).unwrap();
    }
    // Later cuts recover more, the earliest less than everything.
    assert!(recovered.windows(2).all(|w| w[0] <= w[1]), "{recovered:?}");
    assert!(recovered[0] < n && recovered[3] >= 1, "{recovered:?}");

    // A flipped byte in the middle: the sequences before it are kept, the
    // rest written again, and the file is still the uninterrupted one.
    let mut bytes = write_and_drop(&path, 0..n, 42);
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(&tmp, &bytes).unwrap();
    let (r, got) = resume_and_finish(&path, n);
    assert!(
        got == want,
        "after a flipped byte the finished file differs"
    );
    assert!(r.sequences < recovered[3], "{r:?}");
    std::fs::remove_file(&path).unwrap();

    // Another run's temporary file (other seed) is not taken over.
    write_and_drop(&path, 0..3, 7);
    let (r, got) = resume_and_finish(&path, n);
    assert_eq!(r.sequences, 0);
    assert!(
        r.note.as_deref().unwrap().contains("other settings"),
        "{r:?}"
    );
    assert!(got == want);
    std::fs::remove_file(&path).unwrap();

    // A temporary file without a marker (a plain `create`) is not either.
    {
        let mut w = DatasetWriter::create(&path, meta(Shard::FULL, 3)).unwrap();
        w.write_sequence(&sequence(0, 3, BIG)).unwrap();
    }
    let (r, got) = resume_and_finish(&path, n);
    assert_eq!(r.sequences, 0);
    assert!(r.note.as_deref().unwrap().contains("no marker"), "{r:?}");
    assert!(got == want);
}
