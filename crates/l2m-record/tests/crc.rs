//! A flipped byte anywhere in a chunk is an error when the chunk is read
//! (issue 23: chunk CRCs were never checked, so a flipped byte changed a
//! training frame silently; Python's reader with `validate_crcs=True`
//! caught it).

#![allow(clippy::unwrap_used)]

mod common;

use common::{SMALL, meta, scratch, sequence};
use l2m_record::{DatasetReader, DatasetWriter, Shard};

#[test]
fn flipped_bytes_in_chunks_are_caught() {
    let dir = scratch("crc");
    let path = dir.join("data.mcap");
    let mut w = DatasetWriter::create(&path, meta(Shard::new(0, 1).unwrap(), 3)).unwrap();
    for id in 0..4u64 {
        w.write_sequence(&sequence(id, 3, SMALL)).unwrap();
    }
    w.finish().unwrap();
    let good = std::fs::read(&path).unwrap();
    DatasetReader::open(&path).unwrap();
    let summary = mcap::Summary::read(&good).unwrap().unwrap();
    let chunk = &summary.chunk_indexes[0];
    let start = chunk.compressed_data_offset().unwrap() as usize;
    let len = chunk.compressed_size as usize;
    assert!(len > 64);
    let mut caught = 0;
    let tries = 16;
    for k in 0..tries {
        let at = start + (k * 7919 + 13) % len;
        let mut bad = good.clone();
        bad[at] ^= 0x10;
        let p = dir.join(format!("bad_{k}.mcap"));
        std::fs::write(&p, &bad).unwrap();
        // Opening must fail, or else every frame must still read back as
        // written (a flip the format itself absorbs); never a different frame.
        match DatasetReader::open(&p) {
            Err(e) => {
                assert!(e.to_string().contains(&p.display().to_string()), "{e}");
                caught += 1;
            }
            Ok(mut r) => {
                let ok = r.read_sequence(0);
                assert!(ok.is_err(), "byte {at} flipped and nothing noticed");
                caught += 1;
            }
        }
    }
    assert_eq!(caught, tries);
}
