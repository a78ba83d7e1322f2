//! The recorder writes the expected entities (memory sink), replay of an
//! episode recording reproduces the live run's entities, the figure strip
//! has its four rows, and bad input is refused with errors naming the file.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;

use std::collections::{BTreeMap, BTreeSet};

use common::{observed_episode, scratch};
use l2m_core::image::Image;
use l2m_core::{Action, CameraIntrinsics, Pose2};
use l2m_record::{Array, EpisodeMeta, EpisodeRecorder, StepRecord};
use l2m_viz::{
    EpisodeHeader, GroundTruth, MapSet, Recorder, StepExtra, StripOptions, VizOptions, VizStep,
    maps, replay_to_rerun, write_strip,
};

const GT: VizOptions = VizOptions { ground_truth: true };

fn header(n: usize) -> EpisodeHeader {
    EpisodeHeader {
        episode_id: "val_7".into(),
        scene: "val_001".into(),
        target: "chair".into(),
        target_index: 3,
        camera: CameraIntrinsics::default().with_size(8, 6),
        start: Pose2::new(1.0, 2.0, 0.3),
        map_size: n,
        map_cell: 0.1,
        method: "test".into(),
        gt_view_points: vec![[2, 3], [4, 4]],
    }
}

/// Every map a learned agent produces, on a 6 x 6 map with 4 x 4 crops.
fn full_maps(n: usize) -> MapSet {
    let g = 4;
    let mut m = MapSet::new();
    let mut put = |name: &str, shape: Vec<usize>| {
        let len = shape.iter().product::<usize>();
        let data = (0..len).map(|i| ((i * 7) % 5) as f32 / 5.0).collect();
        m.insert(name.to_string(), Array::new(shape, data).unwrap());
    };
    put(maps::EGO_OCCUPANCY_INPUT, vec![3, g, g]);
    put(maps::EGO_OCCUPANCY, vec![3, g, g]);
    put(maps::EGO_SEMANTIC, vec![27, g, g]);
    put(maps::GLOBAL_SEMANTIC, vec![1, n, n]);
    put(maps::GLOBAL_OCCUPANCY, vec![1, n, n]);
    put(maps::TARGET_PROBABILITY, vec![1, n, n]);
    put(maps::TARGET_UNCERTAINTY, vec![1, n, n]);
    put(maps::EXPLORED, vec![1, n, n]);
    put(maps::SEGMENTATION, vec![1, 3, 4]);
    m
}

#[test]
fn recorder_writes_every_entity_of_a_step() {
    let n = 6;
    let (rec, log) = Recorder::memory("t", GT).unwrap();
    let mut viz = rec.episode("val_7");
    assert!(viz.is_enabled());
    let gt = GroundTruth {
        semantic: Some(Array::new(vec![1, n, n], vec![5.0; n * n]).unwrap()),
        view_points: vec![[2, 3]],
    };
    viz.begin(&header(n), &gt).unwrap();
    let rgb = Image::new(8, 6, 3, 100u8);
    let depth = Image::new(8, 6, 1, 1.5f32);
    let labels = Image::new(8, 6, 1, 4u8);
    let m = full_maps(n);
    for step in 0..3u32 {
        let record = StepRecord {
            step,
            pose: Pose2::new(1.0 + step as f32 * 0.25, 2.0, 0.3),
            action: Some(if step == 2 {
                Action::Stop
            } else {
                Action::MoveForward
            }),
            goal_cell: Some([1, 1]),
            stop: step == 2,
            extra: serde_json::Value::Null,
        };
        let extra = StepExtra {
            agent_cell: Some([3, 3 + step as usize]),
            path: vec![[3, 3], [2, 2], [1, 1]],
            distance_to_goal: Some(2.0 - step as f32 * 0.25),
            map_entropy: Some(1.5),
        };
        viz.log_step(&VizStep {
            record: &record,
            extra: &extra,
            rgb: &rgb,
            depth: &depth,
            labels: Some(&labels),
            maps: &m,
        })
        .unwrap();
    }
    let ents = log.entities().unwrap();
    let p = |rel: &str| format!("/episode/val_7/{rel}");
    // Per-step entities with what they hold.
    let per_step: &[(&str, &str)] = &[
        ("camera", "Transform3D:translation"),
        ("camera/rgb", "Image:buffer"),
        ("camera/depth", "DepthImage:meter"),
        ("camera/labels", "SegmentationImage:buffer"),
        ("segmentation", "SegmentationImage:buffer"),
        ("ego/occupancy_input", "SegmentationImage:buffer"),
        ("ego/occupancy", "SegmentationImage:buffer"),
        ("ego/semantic", "SegmentationImage:buffer"),
        ("map/semantic", "SegmentationImage:buffer"),
        ("map/occupancy", "SegmentationImage:buffer"),
        ("map/target_probability", "Image:buffer"),
        ("map/target_uncertainty", "Image:buffer"),
        ("map/explored", "Image:buffer"),
        ("map/agent", "Points2D:positions"),
        ("map/agent/heading", "Arrows2D:vectors"),
        ("map/trajectory", "LineStrips2D:strips"),
        ("map/goal", "Points2D:positions"),
        ("map/path", "LineStrips2D:strips"),
        ("events/action", "TextLog:text"),
        ("metrics/distance_to_goal", "Scalars:scalars"),
        ("metrics/map_entropy", "Scalars:scalars"),
    ];
    for (rel, comp) in per_step {
        let e = ents
            .get(&p(rel))
            .unwrap_or_else(|| panic!("no entity {rel}; have {:?}", ents.keys()));
        assert!(e.components.contains(*comp), "{rel}: {:?}", e.components);
        assert_eq!(e.steps, BTreeSet::from([0, 1, 2]), "{rel}");
    }
    // The stop event only at the stop step.
    assert_eq!(ents[&p("events/stop")].steps, BTreeSet::from([2]));
    // Static: the 27-class context at the root, the camera, the occupancy
    // contexts, the ground truth.
    let root = &ents["/"];
    assert!(root.is_static && root.components.contains("AnnotationContext:context"));
    assert!(
        ents[&p("camera")]
            .components
            .contains("Pinhole:image_from_camera")
    );
    assert!(
        ents["/episode/val_7"]
            .components
            .contains("ViewCoordinates:xyz")
    );
    for rel in ["ego/occupancy_input", "ego/occupancy", "map/occupancy"] {
        assert!(
            ents[&p(rel)]
                .components
                .contains("AnnotationContext:context"),
            "{rel}"
        );
    }
    for rel in ["gt/semantic", "gt/view_points", "map/gt_view_points"] {
        let e = &ents[&p(rel)];
        assert!(e.is_static && e.steps.is_empty(), "{rel}: {e:?}");
    }
    // Nothing outside the root, the properties and the episode.
    for k in ents.keys() {
        assert!(
            k == "/" || k.starts_with("/__properties") || k.starts_with("/episode/val_7"),
            "{k}"
        );
    }
}

#[test]
fn ground_truth_is_switchable() {
    let n = 6;
    let (rec, log) = Recorder::memory("t", VizOptions::default()).unwrap();
    let mut viz = rec.episode("e");
    let gt = GroundTruth {
        semantic: Some(Array::new(vec![1, n, n], vec![5.0; n * n]).unwrap()),
        view_points: vec![[2, 3]],
    };
    viz.begin(&header(n), &gt).unwrap();
    let ents = log.entities().unwrap();
    assert!(ents.contains_key("/episode/e/camera"));
    assert!(
        !ents.keys().any(|k| k.contains("gt")),
        "ground truth logged while off: {:?}",
        ents.keys()
    );
}

#[test]
fn disabled_recorder_holds_nothing() {
    let rec = Recorder::disabled();
    assert!(!rec.is_enabled());
    let mut viz = rec.episode("x");
    assert!(!viz.is_enabled());
    viz.begin(&header(4), &GroundTruth::default()).unwrap();
    rec.flush().unwrap();
    assert_eq!(rec.options(), VizOptions::default());
}

fn summary(
    m: &BTreeMap<String, l2m_viz::EntityInfo>,
) -> BTreeMap<String, (BTreeSet<String>, BTreeSet<i64>, bool)> {
    m.iter()
        .map(|(k, v)| {
            (
                k.clone(),
                (v.components.clone(), v.steps.clone(), v.is_static),
            )
        })
        .collect()
}

#[test]
fn replay_reproduces_the_live_entities_and_draws_the_strip() {
    let dir = scratch("replay");
    let mcap = dir.join("ep.mcap");
    let (live, live_log) = Recorder::memory("live", GT).unwrap();
    let steps = 6;
    observed_episode(
        steps,
        live.episode("val_test"),
        Some((mcap.clone(), 1)),
        true,
    );
    let live_ents = live_log.entities().unwrap();
    assert!(live_ents.contains_key("/episode/val_test/map/semantic"));
    assert!(live_ents.contains_key("/episode/val_test/gt/semantic"));
    assert_eq!(
        live_ents["/episode/val_test/camera/rgb"].steps.len(),
        steps,
        "one RGB per step"
    );

    let (replayed, replay_log) = Recorder::memory("replay", GT).unwrap();
    let r = replay_to_rerun(&mcap, &replayed).unwrap();
    assert_eq!(r.steps, steps as u64);
    assert_eq!(r.snapshot_steps, steps as u64);
    assert_eq!(r.header.episode_id, "val_test");
    let replay_ents = replay_log.entities().unwrap();
    assert_eq!(summary(&replay_ents), summary(&live_ents));

    // The strip: 4 rows of tiles, the agent drawn in the map rows.
    let png_dir = dir.join("png");
    let opts = StripOptions {
        columns: 3,
        tile: 64,
    };
    let f = write_strip(&mcap, &png_dir, opts).unwrap();
    assert_eq!(f, png_dir.join("val_test.png"));
    let dec = png::Decoder::new(std::fs::File::open(&f).unwrap());
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let (w, h) = (info.width as usize, info.height as usize);
    assert_eq!((w, h), (4 + 3 * (64 + 4), 4 + 4 * (64 + 4)));
    let row_has = |row: usize, c: [u8; 3]| {
        let y0 = 4 + row * 68;
        (y0..y0 + 64).any(|y| (0..w).any(|x| buf[(y * w + x) * 3..][..3] == c))
    };
    for row in 1..4 {
        assert!(row_has(row, [230, 30, 30]), "no agent drawn in row {row}");
    }
    // The RGB row is the observation, not a blank tile.
    let y = 4 + 32;
    let rgb_row: BTreeSet<[u8; 3]> = (4..68)
        .map(|x| {
            let i = (y * w + x) * 3;
            [buf[i], buf[i + 1], buf[i + 2]]
        })
        .collect();
    assert!(rgb_row.len() > 3, "flat RGB tile");
}

#[test]
fn sparse_snapshots_keep_the_entity_paths() {
    let dir = scratch("sparse");
    let mcap = dir.join("ep.mcap");
    let (live, live_log) = Recorder::memory("live", VizOptions::default()).unwrap();
    observed_episode(5, live.episode("val_test"), Some((mcap.clone(), 3)), false);
    let (replayed, replay_log) = Recorder::memory("replay", VizOptions::default()).unwrap();
    let r = replay_to_rerun(&mcap, &replayed).unwrap();
    // Snapshots at 0 and 3, and the final step 4.
    assert_eq!(r.snapshot_steps, 3);
    let live_ents = live_log.entities().unwrap();
    let replay_ents = replay_log.entities().unwrap();
    let keys = |m: &BTreeMap<String, l2m_viz::EntityInfo>| m.keys().cloned().collect::<Vec<_>>();
    assert_eq!(keys(&replay_ents), keys(&live_ents));
    assert_eq!(
        replay_ents["/episode/val_test/map/semantic"].steps,
        BTreeSet::from([0, 3, 4])
    );
    assert_eq!(replay_ents["/episode/val_test/camera/rgb"].steps.len(), 5);
}

#[test]
fn bad_recordings_are_refused_with_the_file_named() {
    let dir = scratch("bad");
    let (rec, _log) = Recorder::memory("bad", VizOptions::default()).unwrap();
    let missing = dir.join("missing.mcap");
    let e = replay_to_rerun(&missing, &rec).unwrap_err().to_string();
    assert!(e.contains("missing.mcap"), "{e}");

    let not_mcap = dir.join("text.mcap");
    std::fs::write(&not_mcap, b"hello, this is not an MCAP file at all").unwrap();
    let e = replay_to_rerun(&not_mcap, &rec).unwrap_err().to_string();
    assert!(e.contains("text.mcap"), "{e}");

    // An episode file whose params are not an eval header.
    // A finished recording of one 2 x 2 step with no map snapshot.
    let one_step_file = |path: &std::path::Path, meta: EpisodeMeta| {
        let mut r = EpisodeRecorder::create(path, meta).unwrap();
        let step = StepRecord {
            step: 0,
            pose: Pose2::new(0.0, 0.0, 0.0),
            action: None,
            goal_cell: None,
            stop: false,
            extra: serde_json::Value::Null,
        };
        r.record_step(
            &step,
            &Image::new(2, 2, 3, 0),
            &Image::new(2, 2, 1, 1.0),
            None,
        )
        .unwrap();
        r.finish(&serde_json::Value::Null).unwrap();
    };
    let foreign = dir.join("foreign.mcap");
    one_step_file(&foreign, EpisodeMeta::new(0, 1));
    let e = replay_to_rerun(&foreign, &rec).unwrap_err().to_string();
    assert!(e.contains("foreign.mcap") && e.contains("params"), "{e}");
    let e = write_strip(&foreign, &dir, StripOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("foreign.mcap"), "{e}");

    // A recording without snapshots has no strip to draw.
    let bare = dir.join("bare.mcap");
    one_step_file(
        &bare,
        EpisodeMeta {
            episode_index: 0,
            snapshot_interval: 0,
            params: header(4).to_json(),
            camera: None,
            map: None,
        },
    );
    let e = write_strip(&bare, &dir, StripOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("bare.mcap") && e.contains("snapshot"), "{e}");
    assert!(replay_to_rerun(&bare, &rec).is_ok());
}

#[test]
fn collected_datasets_are_logged_per_sequence() {
    use l2m_record::{DatasetMeta, DatasetWriter, FrameSample, Shard};
    let dir = scratch("dataset");
    let path = dir.join("data.mcap");
    let meta = DatasetMeta {
        preset: "test".into(),
        seed: 1,
        shard: Shard::FULL,
        steps_per_sequence: 2,
        params: serde_json::Value::Null,
    };
    let mut w = DatasetWriter::create(&path, meta).unwrap();
    let g = 4;
    let frame = |step: u32| FrameSample {
        sequence_id: 5,
        step,
        scene_id: "train_000".into(),
        pose: Pose2::new(step as f32, 0.0, 0.0),
        rgb: Image::new(6, 6, 3, 50),
        depth: Image::new(6, 6, 1, 2.0),
        labels: Image::new(6, 6, 1, 3),
        occ_single: Array::filled(vec![3, g, g], 0.3),
        occ_accum: Array::filled(vec![3, g, g], 0.3),
        gt_occ: Array::filled(vec![1, g, g], 2),
        gt_sem: Array::filled(vec![1, g, g], 7),
        segm_proj: None,
    };
    w.write_sequence(&[frame(0), frame(1)]).unwrap();
    w.finish().unwrap();
    let (rec, log) = Recorder::memory("data", VizOptions::default()).unwrap();
    let n = l2m_viz::dataset::log_dataset(&path, &rec, &CameraIntrinsics::default()).unwrap();
    assert_eq!(n, 2);
    let ents = log.entities().unwrap();
    for rel in [
        "camera/rgb",
        "camera/depth",
        "camera/labels",
        "ego/occupancy_input",
        "ego/gt_occupancy",
        "ego/gt_semantic",
    ] {
        let e = &ents[&format!("/sequence/5/{rel}")];
        assert_eq!(e.steps, BTreeSet::from([0, 1]), "{rel}");
    }
    assert!(
        ents["/sequence/5/camera"]
            .components
            .contains("Pinhole:image_from_camera")
    );
    // Disabled: nothing read, nothing logged.
    assert_eq!(
        l2m_viz::dataset::log_dataset(
            &dir.join("missing.mcap"),
            &Recorder::disabled(),
            &CameraIntrinsics::default()
        )
        .unwrap(),
        0
    );
}
