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

/// A small ROS 2 bag (CDR): three 8 x 6 frames (rgb8, 16UC1), a
/// calibration, odom -> base_link on /tf and base_link -> camera on
/// /tf_static.
fn ros2_seed() -> Vec<u8> {
    use l2m_record::bag::cdr::CdrWriter;
    use std::collections::BTreeMap;
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let channel = |w: &mut mcap::Writer<Cursor<Vec<u8>>>, topic: &str, schema: &str| {
        let s = w.add_schema(schema, "ros2msg", b"").unwrap();
        w.add_channel(s, topic, "cdr", &BTreeMap::new()).unwrap()
    };
    let rgb = channel(&mut w, "/camera/color/image_raw", "sensor_msgs/msg/Image");
    let depth = channel(&mut w, "/camera/depth/image_raw", "sensor_msgs/msg/Image");
    let info = channel(
        &mut w,
        "/camera/color/camera_info",
        "sensor_msgs/msg/CameraInfo",
    );
    let tf = channel(&mut w, "/tf", "tf2_msgs/msg/TFMessage");
    let tf_static = channel(&mut w, "/tf_static", "tf2_msgs/msg/TFMessage");
    let header = |c: &mut CdrWriter, t: u64, frame: &str| {
        c.i32((t / 1_000_000_000) as i32)
            .u32((t % 1_000_000_000) as u32)
            .string(frame);
    };
    let transform =
        |c: &mut CdrWriter, t: u64, parent: &str, child: &str, xyz: [f64; 3], q: [f64; 4]| {
            header(c, t, parent);
            c.string(child);
            for v in xyz.into_iter().chain(q) {
                c.f64(v);
            }
        };
    let put = |w: &mut mcap::Writer<Cursor<Vec<u8>>>, ch: u16, t: u64, data: &[u8]| {
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 0,
                log_time: t,
                publish_time: t,
            },
            data,
        )
        .unwrap();
    };
    let mut c = CdrWriter::new();
    c.u32(1);
    transform(
        &mut c,
        1,
        "base_link",
        "cam",
        [0.0, 0.0, 0.9],
        [-0.5, 0.5, -0.5, 0.5],
    );
    put(&mut w, tf_static, 1, &c.0);
    for k in 0..3u64 {
        let t = 1_000_000_000 + k * 100_000_000;
        let mut c = CdrWriter::new();
        header(&mut c, t, "cam");
        c.u32(6).u32(8).string("plumb_bob").u32(0);
        for v in [6.0, 0.0, 3.5, 0.0, 6.0, 2.5, 0.0, 0.0, 1.0] {
            c.f64(v);
        }
        put(&mut w, info, t, &c.0);
        let mut c = CdrWriter::new();
        header(&mut c, t, "cam");
        c.u32(6)
            .u32(8)
            .string("rgb8")
            .u8(0)
            .u32(24)
            .bytes(&[90u8; 144]);
        put(&mut w, rgb, t, &c.0);
        let mut c = CdrWriter::new();
        header(&mut c, t, "cam");
        let mm: Vec<u8> = (0..48u16)
            .flat_map(|i| (1000 + 20 * i).to_le_bytes())
            .collect();
        c.u32(6).u32(8).string("16UC1").u8(0).u32(16).bytes(&mm);
        put(&mut w, depth, t, &c.0);
        let mut c = CdrWriter::new();
        c.u32(1);
        transform(
            &mut c,
            t,
            "odom",
            "base_link",
            [0.1 * k as f64, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        );
        put(&mut w, tf, t, &c.0);
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// The recorded-run reader (`l2m_record::bag`): mutants of a ROS 2 bag and
/// of an episode recording (Foxglove schemas), opened, indexed, planned and
/// read frame by frame.
#[test]
fn fuzz_robot_run_reader() {
    use l2m_record::bag::{PlanOptions, RobotRun, Topics};
    let seed = ros2_seed();
    // The seed itself maps: three frames.
    let read = |b: &[u8]| -> Result<usize, l2m_record::Error> {
        let mut run = RobotRun::from_reader(Cursor::new(b), "fuzz.mcap", Topics::default())?;
        let plan = run.index()?.plan(&PlanOptions::default())?;
        let mut n = 0;
        run.read_frames(&plan, |_, rgb, depth| {
            assert_eq!((rgb.width, depth.height), (8, 6));
            n += 1;
            std::ops::ControlFlow::Continue(())
        })?;
        Ok(n)
    };
    assert_eq!(read(&seed).unwrap(), 3);
    let r = fuzz::run("robot-run", &[seed], false, 200, |b| read(b).is_ok());
    eprintln!("robot-run: {r:?}");
    assert!(r.accepted >= 1);
}
