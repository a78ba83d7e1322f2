//! Shared helpers of the integration tests: synthetic samples and scratch dirs.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use l2m_core::image::Image;
use l2m_core::{Pose2, Rng};
use l2m_record::{
    Array, DatasetMeta, EpisodeMeta, EpisodeRecorder, FrameSample, Shard, StepRecord,
};

/// A fresh, empty scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("l2m-record")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Sizes of the synthetic frames.
#[derive(Clone, Copy)]
pub struct Sizes {
    pub image: usize,
    pub crop: usize,
    pub segm: bool,
}

pub const SMALL: Sizes = Sizes {
    image: 12,
    crop: 8,
    segm: true,
};

/// A sequence of `t` frames whose content is a pure function of
/// (`id`, step): random bytes, so compression cannot hide its size.
pub fn sequence(id: u64, t: u32, sizes: Sizes) -> Vec<FrameSample> {
    (0..t).map(|step| frame(id, step, sizes)).collect()
}

pub fn frame(id: u64, step: u32, s: Sizes) -> FrameSample {
    let mut rng = Rng::derive(id, u64::from(step));
    let (h, w) = (s.image, s.image + 2); // non-square catches H/W swaps
    let (ch, cw) = (s.crop, s.crop + 1);
    let mut u8s = |n: usize, max: u64| {
        (0..n)
            .map(|_| (rng.next_u64() % max) as u8)
            .collect::<Vec<_>>()
    };
    let rgb = Image::from_vec(w, h, 3, u8s(h * w * 3, 256));
    let labels = Image::from_vec(w, h, 1, u8s(h * w, 27));
    let gt_occ = Array::new(vec![1, ch, cw], u8s(ch * cw, 3)).unwrap();
    let gt_sem = Array::new(vec![1, ch, cw], u8s(ch * cw, 27)).unwrap();
    let mut f32s = |n: usize, scale: f32| (0..n).map(|_| rng.f32() * scale).collect::<Vec<_>>();
    let depth = Image::from_vec(w, h, 1, f32s(h * w, 10.0));
    let occ_single = Array::new(vec![3, ch, cw], f32s(3 * ch * cw, 1.0)).unwrap();
    let occ_accum = Array::new(vec![3, ch, cw], f32s(3 * ch * cw, 1.0)).unwrap();
    let segm_proj = s
        .segm
        .then(|| Array::new(vec![27, ch, cw], f32s(27 * ch * cw, 1.0)).unwrap());
    let pose = Pose2::new(
        rng.range_f32(-20.0, 20.0),
        rng.range_f32(-20.0, 20.0),
        rng.range_f32(-3.0, 3.0),
    );
    FrameSample {
        sequence_id: id,
        step,
        scene_id: format!("house-{}", id % 3),
        pose,
        rgb,
        depth,
        labels,
        occ_single,
        occ_accum,
        gt_occ,
        gt_sem,
        segm_proj,
    }
}

pub fn meta(shard: Shard, t: u32) -> DatasetMeta {
    DatasetMeta {
        preset: "small".into(),
        seed: 42,
        shard,
        steps_per_sequence: t,
        params: serde_json::json!({"split": "train", "image_size": 12, "crop": 8, "houses": ["a", "b"]}),
    }
}

/// Writes an episode recording of `steps` steps (the frames of
/// [`sequence`], actions cycling through the four, map snapshots when due)
/// finished with `summary`.
pub fn record_episode(path: &Path, meta: EpisodeMeta, steps: u32, summary: &serde_json::Value) {
    let mut rec = EpisodeRecorder::create(path, meta).unwrap();
    let f = sequence(0, 1, SMALL).remove(0);
    for s in 0..steps {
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
    rec.finish(summary).unwrap();
}
