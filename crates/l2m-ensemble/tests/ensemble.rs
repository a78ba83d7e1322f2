//! Ensemble statistics against hand-computed values, training on a tiny
//! synthetic MCAP dataset (loss decreases), resume equals an uninterrupted
//! run bit for bit, save/load gives identical predictions, bad files are
//! rejected with errors naming them.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::path::{Path, PathBuf};

use l2m_core::Rng;
use l2m_core::geometry::Pose2;
use l2m_core::image::Image;
use l2m_ensemble::models::{member_file, predictor_config, predictor_config_with};
use l2m_ensemble::train::{checkpoint_path, load_checkpoint};
use l2m_ensemble::{
    Ensemble, EnsembleStats, ImageSegmenter, LrSchedule, ModelKind, PredictStats, Preset,
    Segmenter, TrainOptions, project_dataset, train_model, write_ensemble_manifest,
};
use l2m_nn::model::Model;
use l2m_nn::{Device, backend_for};
use l2m_record::shard::Shard;
use l2m_record::tensor::Array;
use l2m_record::{DatasetMeta, DatasetWriter, FrameSample};

const IMG: usize = 32;
const G: usize = 16;
const T: u32 = 2;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-ensemble-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A learnable synthetic dataset: image labels are the colour of a few
/// blocks, the occupancy target is the argmax of the occupancy input, the
/// semantic target the argmax of the projected segmentation.
fn write_dataset(path: &Path, sequences: u64, seed: u64, with_segm: bool) {
    let meta = DatasetMeta {
        preset: "test".into(),
        seed,
        shard: Shard::new(0, 1).unwrap(),
        steps_per_sequence: T,
        params: serde_json::json!({}),
    };
    let mut w = DatasetWriter::create(path, meta).unwrap();
    let mut rng = Rng::new(seed);
    for s in 0..sequences {
        let frames: Vec<FrameSample> = (0..T)
            .map(|step| {
                let mut labels = vec![0u8; IMG * IMG];
                let mut rgb = vec![0u8; IMG * IMG * 3];
                for _ in 0..3 {
                    let cls = 1 + rng.below(2) as u8;
                    let (r0, c0) = (rng.below(IMG - 8), rng.below(IMG - 8));
                    for r in r0..r0 + 8 {
                        for c in c0..c0 + 8 {
                            labels[r * IMG + c] = cls;
                        }
                    }
                }
                for i in 0..IMG * IMG {
                    let l = labels[i] as usize;
                    for c in 0..3 {
                        let base = (rng.f32() * 100.0) as u8;
                        rgb[i * 3 + c] = if l > 0 && c == l - 1 {
                            base + 150
                        } else {
                            base
                        };
                    }
                }
                let cells = G * G;
                let mut occ = vec![0.0f32; 3 * cells];
                let mut gt_occ = vec![0u8; cells];
                let mut segm = vec![0.0f32; 27 * cells];
                let mut gt_sem = vec![0u8; cells];
                for i in 0..cells {
                    let o = rng.below(3);
                    for c in 0..3 {
                        occ[c * cells + i] = if c == o { 0.7 } else { 0.15 };
                    }
                    gt_occ[i] = o as u8;
                    let k = [0usize, 3, 7][rng.below(3)];
                    for c in 0..27 {
                        segm[c * cells + i] = if c == k { 0.6 } else { 0.4 / 26.0 };
                    }
                    gt_sem[i] = k as u8;
                }
                FrameSample {
                    sequence_id: s,
                    step,
                    scene_id: "synthetic".into(),
                    pose: Pose2 {
                        x: 0.0,
                        y: 0.0,
                        yaw: 0.0,
                    },
                    rgb: Image::from_vec(IMG, IMG, 3, rgb),
                    depth: Image::from_vec(IMG, IMG, 1, vec![2.0; IMG * IMG]),
                    labels: Image::from_vec(IMG, IMG, 1, labels),
                    occ_single: Array::new(vec![3, G, G], occ.clone()).unwrap(),
                    occ_accum: Array::new(vec![3, G, G], occ).unwrap(),
                    gt_occ: Array::new(vec![1, G, G], gt_occ).unwrap(),
                    gt_sem: Array::new(vec![1, G, G], gt_sem).unwrap(),
                    segm_proj: with_segm.then(|| Array::new(vec![27, G, G], segm).unwrap()),
                }
            })
            .collect();
        w.write_sequence(&frames).unwrap();
    }
    w.finish().unwrap();
}

fn tiny_opts(kind: ModelKind, epochs: usize) -> TrainOptions {
    let mut o = TrainOptions::from_preset(Preset::Small, kind, 7);
    o.preset.width = 0.0625;
    // The published one-channel squeeze (the wide one has its own test).
    o.preset.segm_channels = 1;
    o.preset.adam.lr = 2e-3;
    o.epochs = epochs;
    o.batch_sequences = 2;
    o.max_sequences = None;
    o.checkpoint_every = 2;
    o.progress = l2m_ensemble::train::TrainProgress::Off;
    o
}

#[test]
fn statistics_match_hand_computed_values() {
    // 3 members, 2 classes, 2 cells; layout class-major [c * cells + i].
    // Cell 0: (0.5, 0.5), (1, 0), (0, 1). Cell 1: (0.2, 0.8) three times.
    let m = vec![
        vec![0.5, 0.2, 0.5, 0.8],
        vec![1.0, 0.2, 0.0, 0.8],
        vec![0.0, 0.2, 1.0, 0.8],
    ];
    let s = EnsembleStats::from_members(m, 2, 2).unwrap();
    let ln2 = std::f32::consts::LN_2;
    let close = |a: f32, b: f32| assert!((a - b).abs() < 1e-6, "{a} vs {b}");
    close(s.mean[0], 0.5);
    close(s.mean[2], 0.5);
    close(s.mean[1], 0.2);
    // Deviations 0, 0.5, -0.5: sum of squares 0.5, / (N - 1) = 0.25.
    close(s.variance[0], 0.25);
    close(s.variance[2], 0.25);
    close(s.variance[1], 0.0);
    close(s.variance_objective[0], 0.25);
    close(s.variance_objective[1], 0.0);
    close(s.entropy[0], ln2);
    // H(0.2, 0.8) = -(0.2 ln 0.2 + 0.8 ln 0.8) = 0.500402.
    close(s.entropy[1], 0.500_402_4);
    // BALD = ln 2 - (ln 2 + 0 + 0) / 3.
    close(s.bald[0], 2.0 * ln2 / 3.0);
    close(s.bald[1], 0.0);
    assert_eq!(s.argmax(), vec![0, 1]);

    // 2 members on one cell: (0.9, 0.1), (0.5, 0.5): mean (0.7, 0.3),
    // variance 2 * 0.2^2 / 1 = 0.08 per class, u = 0.08.
    let s = EnsembleStats::from_members(vec![vec![0.9, 0.1], vec![0.5, 0.5]], 2, 1).unwrap();
    close(s.mean[0], 0.7);
    close(s.variance[0], 0.08);
    close(s.variance[1], 0.08);
    close(s.variance_objective[0], 0.08);
    let h = |p: f32| -(p * p.ln() + (1.0 - p) * (1.0 - p).ln());
    close(s.entropy[0], h(0.7));
    close(s.bald[0], h(0.7) - 0.5 * (h(0.9) + ln2));

    let err = EnsembleStats::from_members(vec![vec![0.5; 3]], 2, 2).unwrap_err();
    assert!(err.to_string().contains("member 0"), "{err}");
}

#[test]
fn segmenter_and_member_training_reduce_the_loss_and_reload() {
    let dir = tmpdir("e2e");
    let data = dir.join("train.mcap");
    let val = dir.join("val.mcap");
    write_dataset(&data, 6, 1, false);
    write_dataset(&val, 2, 2, false);
    let cpu = backend_for(Device::Cpu).unwrap();

    // Segmenter.
    let seg_dir = dir.join("seg");
    let so = tiny_opts(ModelKind::Segmenter, 4);
    let out = train_model(
        ModelKind::Segmenter,
        &data,
        Some(&val),
        &seg_dir,
        &so,
        cpu.clone(),
    )
    .unwrap();
    assert!(out.finished);
    assert_eq!(out.steps, 12);
    assert!(
        out.epoch_losses[3] < 0.95 * out.epoch_losses[0]
            && out.epoch_losses.windows(2).all(|w| w[1] < w[0]),
        "segmenter loss did not go down: {:?}",
        out.epoch_losses
    );
    assert_eq!(out.val_losses.len(), 4);
    let mut seg = ImageSegmenter::load(&seg_dir, cpu.clone()).unwrap();
    assert_eq!(seg.manifest().unwrap().training[0].steps, 12);

    // Project with the trained segmenter, then train one member on it.
    let proj = dir.join("train_proj.mcap");
    let n = project_dataset(&data, &proj, &mut seg, None).unwrap();
    assert_eq!(n, 12);
    let ens_dir = dir.join("ens");
    let mo = tiny_opts(ModelKind::Member(0), 4);
    let out = train_model(
        ModelKind::Member(0),
        &proj,
        None,
        &ens_dir,
        &mo,
        cpu.clone(),
    )
    .unwrap();
    assert!(
        out.epoch_losses[3] < out.epoch_losses[0],
        "predictor loss did not go down: {:?}",
        out.epoch_losses
    );
    assert!(out.samples_per_second > 0.0);
    write_ensemble_manifest(&ens_dir, Preset::Small, 0.0625, 1, 1).unwrap();
    assert!(
        write_ensemble_manifest(&ens_dir, Preset::Small, 0.0625, 1, 2)
            .unwrap_err()
            .to_string()
            .contains("member_1.safetensors")
    );

    // Loaded ensemble == the checkpoint's weights, bit for bit.
    let mut ens = Ensemble::load(&ens_dir, cpu.clone()).unwrap();
    let mut reloaded = Model::new(predictor_config(0.0625), 99, cpu.clone()).unwrap();
    load_checkpoint(
        &checkpoint_path(&ens_dir, ModelKind::Member(0)),
        &mut reloaded,
        mo.preset.adam,
    )
    .unwrap();
    let occ: Vec<f32> = (0..3 * G * G).map(|i| (i % 7) as f32 / 7.0).collect();
    let segm: Vec<f32> = (0..27 * G * G).map(|i| (i % 5) as f32 / 20.0).collect();
    let p = ens.predict(&occ, &segm, G).unwrap();
    let o = l2m_nn::Tensor::new(&[1, 3, G, G], occ.clone()).unwrap();
    let s = l2m_nn::Tensor::new(&[1, 27, G, G], segm.clone()).unwrap();
    let q = reloaded.predict_probs(&[o, s]).unwrap();
    // The ensemble's softmax (a polynomial exp) agrees with the model's
    // (libm) to float rounding.
    for (a, b) in [
        (&p.semantic.members[0], q[1].data()),
        (&p.occupancy.members[0], q[0].data()),
    ] {
        let worst = max_abs_diff(a, b);
        assert!(worst < 1e-6, "largest difference {worst}");
    }
    // A single member: mean = member, variance 0.
    assert_eq!(p.semantic.mean, p.semantic.members[0]);
    assert!(p.semantic.variance.iter().all(|&v| v == 0.0));
    // Segmenter probabilities sum to one per pixel.
    let rgb = Image::from_vec(IMG, IMG, 3, vec![128u8; IMG * IMG * 3]);
    let sp = seg.segment(&rgb).unwrap();
    let sum: f32 = (0..27).map(|c| sp[c * IMG * IMG]).sum();
    assert!((sum - 1.0).abs() < 1e-5);
    std::fs::remove_dir_all(&dir).ok();
}

/// The largest |a_i - b_i| of two equally long vectors.
fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max)
}

fn all_params(m: &Model) -> Vec<(String, Vec<u32>)> {
    m.params()
        .iter()
        .map(|(n, t, _)| {
            (
                n.to_string(),
                t.data().iter().map(|v| v.to_bits()).collect(),
            )
        })
        .collect()
}

fn final_params(dir: &Path) -> Vec<(String, Vec<u32>)> {
    let cpu = backend_for(Device::Cpu).unwrap();
    let m =
        Model::from_checkpoint(predictor_config(0.0625), &dir.join(member_file(1)), cpu).unwrap();
    all_params(&m)
}

#[test]
fn resume_equals_uninterrupted_run() {
    let dir = tmpdir("resume");
    let data = dir.join("train.mcap");
    write_dataset(&data, 5, 3, true);
    let cpu = backend_for(Device::Cpu).unwrap();
    let kind = ModelKind::Member(1);
    // 5 sequences, batches of 2: 3 batches per epoch, 2 epochs = 6 steps.
    let opts = tiny_opts(kind, 2);
    let a = dir.join("a");
    let ra = train_model(kind, &data, None, &a, &opts, cpu.clone()).unwrap();
    assert_eq!(ra.steps, 6);

    let b = dir.join("b");
    let mut stop = opts.clone();
    stop.stop_after_steps = Some(4);
    stop.checkpoint_every = 0;
    let rb = train_model(kind, &data, None, &b, &stop, cpu.clone()).unwrap();
    assert!(!rb.finished && rb.steps == 4);
    assert!(!b.join(member_file(1)).exists());
    let mut resume = opts.clone();
    resume.resume = true;
    let rb = train_model(kind, &data, None, &b, &resume, cpu.clone()).unwrap();
    assert!(rb.finished);
    assert_eq!(rb.steps, 6);
    assert_eq!(final_params(&a), final_params(&b), "resumed weights differ");

    // A different member seed gives different weights.
    let c = dir.join("c");
    let mut other = opts.clone();
    other.seed = 8;
    train_model(kind, &data, None, &c, &other, cpu.clone()).unwrap();
    assert_ne!(final_params(&a), final_params(&c));

    // Resuming with another width is refused, naming the checkpoint.
    let mut wrong = resume.clone();
    wrong.preset.width = 0.125;
    let err = train_model(kind, &data, None, &b, &wrong, cpu.clone()).unwrap_err();
    assert!(
        err.to_string().contains("checkpoint_member_1.safetensors"),
        "{err}"
    );
    // So is resuming on another dataset with the same number of sequences.
    let other_data = dir.join("other.mcap");
    write_dataset(&other_data, 5, 4, true);
    let err = train_model(kind, &other_data, None, &b, &resume, cpu.clone()).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("training data") && msg.contains("other.mcap"),
        "{msg}"
    );

    // The cosine schedule: its rate is a function of the step, so it also
    // resumes to the same weights; it trains other weights than the
    // exponential schedule; and a checkpoint of one schedule does not
    // resume with the other.
    let mut cos = opts.clone();
    cos.lr_schedule = LrSchedule::Cosine;
    let d = dir.join("d");
    train_model(kind, &data, None, &d, &cos, cpu.clone()).unwrap();
    assert_ne!(final_params(&a), final_params(&d));
    let e = dir.join("e");
    let mut stop_cos = cos.clone();
    stop_cos.stop_after_steps = Some(4);
    stop_cos.checkpoint_every = 0;
    train_model(kind, &data, None, &e, &stop_cos, cpu.clone()).unwrap();
    let err = train_model(kind, &data, None, &e, &resume, cpu.clone())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("learning-rate schedule") && err.contains("cosine"),
        "{err}"
    );
    let mut resume_cos = cos.clone();
    resume_cos.resume = true;
    let re = train_model(kind, &data, None, &e, &resume_cos, cpu.clone()).unwrap();
    assert!(re.finished && re.steps == 6);
    assert_eq!(
        final_params(&d),
        final_params(&e),
        "resumed cosine run differs"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_files_are_rejected_with_their_names() {
    let dir = tmpdir("bad");
    let data = dir.join("train.mcap");
    write_dataset(&data, 2, 4, true);
    let cpu = backend_for(Device::Cpu).unwrap();
    let kind = ModelKind::Member(0);
    let opts = tiny_opts(kind, 1);
    train_model(kind, &data, None, &dir, &opts, cpu.clone()).unwrap();

    // Truncated checkpoint.
    let ck = checkpoint_path(&dir, kind);
    let bytes = std::fs::read(&ck).unwrap();
    std::fs::write(&ck, &bytes[..bytes.len() / 2]).unwrap();
    let mut m = Model::new(predictor_config(0.0625), 0, cpu.clone()).unwrap();
    let err = load_checkpoint(&ck, &mut m, opts.preset.adam).unwrap_err();
    assert!(
        err.to_string().contains("checkpoint_member_0.safetensors"),
        "{err}"
    );

    // A checkpoint of another width: the tensor is named.
    std::fs::write(&ck, &bytes).unwrap();
    let mut m = Model::new(predictor_config(0.125), 0, cpu.clone()).unwrap();
    let err = load_checkpoint(&ck, &mut m, opts.preset.adam)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("checkpoint_member_0.safetensors") && err.contains('`'),
        "{err}"
    );

    // Manifest listing a missing member file.
    write_ensemble_manifest(&dir, Preset::Small, 0.0625, 1, 1).unwrap();
    std::fs::remove_file(dir.join(member_file(0))).unwrap();
    let err = Ensemble::load(&dir, cpu.clone()).unwrap_err().to_string();
    assert!(err.contains("member_0.safetensors"), "{err}");
    // Missing manifest.
    let err = Ensemble::load(&dir.join("nowhere"), cpu)
        .unwrap_err()
        .to_string();
    assert!(err.contains("ensemble.json"), "{err}");

    // A member without segm_proj in its data is refused with a hint.
    let raw = dir.join("raw.mcap");
    write_dataset(&raw, 1, 5, false);
    let err = train_model(
        kind,
        &raw,
        None,
        &dir.join("x"),
        &opts,
        backend_for(Device::Cpu).unwrap(),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("segm_proj"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn frame_stride_subsamples_each_sequence_and_is_checked_on_resume() {
    let dir = tmpdir("stride");
    let data = dir.join("train.mcap");
    write_dataset(&data, 6, 4, false);
    let cpu = backend_for(Device::Cpu).unwrap();
    let kind = ModelKind::Segmenter;
    let samples = |out: &Path, opts: &TrainOptions| {
        let mut m = Model::new(
            l2m_ensemble::models::segmenter_config(opts.preset.width),
            1,
            cpu.clone(),
        )
        .unwrap();
        load_checkpoint(&checkpoint_path(out, kind), &mut m, opts.preset.adam)
            .unwrap()
            .1
            .samples
    };
    // 6 sequences of T = 2 frames, 2 epochs: all frames = 24 samples; every
    // 2nd frame = 1 frame per sequence per epoch = 12 samples.
    let mut all = tiny_opts(kind, 2);
    all.frame_stride = 1;
    let a = dir.join("all");
    train_model(kind, &data, None, &a, &all, cpu.clone()).unwrap();
    assert_eq!(samples(&a, &all), 6 * T as u64 * 2);
    let mut strided = all.clone();
    strided.frame_stride = 2;
    let b = dir.join("strided");
    let rb = train_model(kind, &data, None, &b, &strided, cpu.clone()).unwrap();
    assert_eq!(
        rb.steps, 6,
        "the stride changes frames per batch, not batches"
    );
    assert_eq!(samples(&b, &strided), 6 * 2);
    let seg_params = |d: &Path| {
        let m = Model::from_checkpoint(
            l2m_ensemble::models::segmenter_config(all.preset.width),
            &d.join(l2m_ensemble::models::SEGMENTER_FILE),
            cpu.clone(),
        )
        .unwrap();
        all_params(&m)
    };
    assert_ne!(seg_params(&a), seg_params(&b));
    // Resuming with another stride is refused and says so.
    let mut wrong = strided.clone();
    wrong.frame_stride = 1;
    wrong.resume = true;
    wrong.epochs = 3;
    let err = train_model(kind, &data, None, &b, &wrong, cpu.clone()).unwrap_err();
    assert!(err.to_string().contains("frame stride"), "{err}");
    // A zero stride is an error, not a division by zero.
    let mut zero = all.clone();
    zero.frame_stride = 0;
    let err = train_model(kind, &data, None, &dir.join("zero"), &zero, cpu.clone()).unwrap_err();
    assert!(err.to_string().contains("frame stride"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn best_validation_epoch_is_kept_and_recorded() {
    let dir = tmpdir("best");
    let data = dir.join("train.mcap");
    let val = dir.join("val.mcap");
    write_dataset(&data, 4, 5, false);
    write_dataset(&val, 2, 6, false);
    let cpu = backend_for(Device::Cpu).unwrap();
    let kind = ModelKind::Segmenter;
    let mut opts = tiny_opts(kind, 4);
    opts.frame_stride = 1;
    opts.select_best = true;
    let out = dir.join("seg");
    let r = train_model(kind, &data, Some(&val), &out, &opts, cpu.clone()).unwrap();
    assert_eq!(r.val_losses.len(), 4);
    let (best_i, best_v) = r
        .val_losses
        .iter()
        .copied()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    let seg = ImageSegmenter::load(&out, cpu.clone()).unwrap();
    let info = &seg.manifest().unwrap().training[0];
    assert_eq!(info.selected_epoch, Some(best_i + 1));
    assert_eq!(info.val_loss, Some(best_v));
    // The final weights are the best epoch's file, byte for byte.
    assert_eq!(
        std::fs::read(out.join(l2m_ensemble::models::SEGMENTER_FILE)).unwrap(),
        std::fs::read(l2m_ensemble::train::best_path(&out, kind)).unwrap()
    );
    // Without selection the record names no epoch.
    opts.select_best = false;
    let plain = dir.join("plain");
    train_model(kind, &data, Some(&val), &plain, &opts, cpu.clone()).unwrap();
    let seg = ImageSegmenter::load(&plain, cpu).unwrap();
    assert_eq!(seg.manifest().unwrap().training[0].selected_epoch, None);
    std::fs::remove_dir_all(&dir).ok();
}

/// Weighted mean softmax cross-entropy of `[1, C, cells]` logits, by hand.
fn ce_by_hand(logits: &[f32], c: usize, target: &[i64], w: Option<&[f32]>) -> f64 {
    let cells = target.len();
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (i, &t) in target.iter().enumerate() {
        let z: Vec<f64> = (0..c).map(|k| logits[k * cells + i] as f64).collect();
        let lse = z.iter().map(|v| v.exp()).sum::<f64>().ln();
        let wt = w.map_or(1.0, |w| w[t as usize] as f64);
        num += wt * (lse - z[t as usize]);
        den += wt;
    }
    num / den
}

#[test]
fn per_output_loss_options_weight_each_head_on_its_own() {
    use l2m_nn::backend::CeOptions;
    let cpu = backend_for(Device::Cpu).unwrap();
    let model = Model::new(predictor_config(0.0625), 1, cpu.clone()).unwrap();
    let occ: Vec<f32> = vec![0.5, -1.0, 2.0, 0.0, 0.3, 1.0];
    let sem: Vec<f32> = (0..27 * 2)
        .map(|i| ((i * 7) % 11) as f32 / 5.0 - 1.0)
        .collect();
    let (to, ts) = (vec![2i64, 0], vec![5i64, 17]);
    let w3 = vec![1.0f32, 2.0, 0.5];
    let mut w27 = vec![1.0f32; 27];
    w27[5] = 4.0;
    w27[17] = 0.25;
    let opts = [
        CeOptions {
            class_weights: Some(w3.clone()),
            ..CeOptions::default()
        },
        CeOptions {
            class_weights: Some(w27.clone()),
            ..CeOptions::default()
        },
    ];
    let mut g = l2m_nn::autograd::Graph::new(cpu.clone());
    let a = g.input(l2m_nn::Tensor::new(&[1, 3, 1, 2], occ.clone()).unwrap());
    let b = g.input(l2m_nn::Tensor::new(&[1, 27, 1, 2], sem.clone()).unwrap());
    let targets = [
        l2m_nn::Labels::new(&[1, 1, 2], to.clone()).unwrap(),
        l2m_nn::Labels::new(&[1, 1, 2], ts.clone()).unwrap(),
    ];
    let l = model
        .loss_per_output(&mut g, &[a, b], &targets, &opts)
        .unwrap();
    let got = g.value(l).data()[0] as f64;
    let want = ce_by_hand(&occ, 3, &to, Some(&w3)) + ce_by_hand(&sem, 27, &ts, Some(&w27));
    assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    // One entry applies to every output (the old behaviour).
    let l1 = model
        .loss_per_output(&mut g, &[a, b], &targets, &[CeOptions::default()])
        .unwrap();
    let want1 = ce_by_hand(&occ, 3, &to, None) + ce_by_hand(&sem, 27, &ts, None);
    assert!((g.value(l1).data()[0] as f64 - want1).abs() < 1e-5);
    // Two entries for... two outputs is fine; three is an error that says so.
    let three = [
        CeOptions::default(),
        CeOptions::default(),
        CeOptions::default(),
    ];
    let err = model
        .loss_per_output(&mut g, &[a, b], &targets, &three)
        .unwrap_err();
    assert!(
        err.to_string().contains("3 loss options for 2 outputs"),
        "{err}"
    );
}

#[test]
fn balanced_semantic_loss_changes_training_and_is_checked_on_resume() {
    let dir = tmpdir("balsem");
    let data = dir.join("train.mcap");
    write_dataset(&data, 4, 9, true);
    let cpu = backend_for(Device::Cpu).unwrap();
    // The weights follow the crop label counts.
    let mut reader = l2m_record::DatasetReader::open(&data).unwrap();
    let mut counts = vec![0u64; 27];
    for pos in 0..4 {
        for f in reader.read_sequence(pos).unwrap() {
            for &l in f.gt_sem.data() {
                counts[l as usize] += 1;
            }
        }
    }
    let w = l2m_ensemble::train::balanced_semantic_crop_weights(&mut reader, 4, 0.25).unwrap();
    assert_eq!(w, l2m_ensemble::train::weights_from_counts(&counts));
    let w = l2m_ensemble::train::balanced_semantic_crop_weights(&mut reader, 4, 0.05).unwrap();
    assert_eq!(
        w,
        l2m_ensemble::train::weights_from_counts_clipped(&counts, 0.05, 4.0)
    );
    // By hand: frequencies 0.6, 0.2, 0.1, 0.05, 0.05 (median 0.1), so
    // sqrt(0.1 / f) = 0.408, 0.707, 1, 1.414, 1.414; absent classes 1.
    let hand = l2m_ensemble::train::weights_from_counts_clipped(&[60, 20, 10, 5, 5, 0], 0.5, 1.2);
    let want = [0.5, 0.5f32.sqrt(), 1.0, 1.2, 1.2, 1.0];
    for (h, w) in hand.iter().zip(want) {
        assert!((h - w).abs() < 1e-6, "{hand:?}");
    }
    let hand = l2m_ensemble::train::weights_from_counts_clipped(&[60, 20, 10, 5, 5, 0], 0.1, 4.0);
    assert!((hand[0] - (0.1f32 / 0.6).sqrt()).abs() < 1e-6, "{hand:?}");
    let kind = ModelKind::Member(1);
    let mut plain = tiny_opts(kind, 1);
    plain.balanced_semantic_loss = false;
    let mut balanced = plain.clone();
    balanced.balanced_semantic_loss = true;
    let (a, b) = (dir.join("a"), dir.join("b"));
    train_model(kind, &data, None, &a, &plain, cpu.clone()).unwrap();
    train_model(kind, &data, None, &b, &balanced, cpu.clone()).unwrap();
    assert_ne!(final_params(&a), final_params(&b));
    let mut wrong = plain.clone();
    wrong.resume = true;
    wrong.epochs = 2;
    let err = train_model(kind, &data, None, &b, &wrong, cpu.clone()).unwrap_err();
    assert!(err.to_string().contains("balanced semantic loss"), "{err}");
    let mut floor = balanced.clone();
    floor.resume = true;
    floor.epochs = 2;
    floor.semantic_weight_floor = balanced.semantic_weight_floor * 2.0;
    let err = train_model(kind, &data, None, &b, &floor, cpu).unwrap_err();
    assert!(err.to_string().contains("semantic weight floor"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn members_with_a_wider_segmentation_squeeze_train_save_and_load() {
    let dir = tmpdir("segm-channels");
    let data = dir.join("train.mcap");
    write_dataset(&data, 3, 5, true);
    let cpu = backend_for(Device::Cpu).unwrap();
    let kind = ModelKind::Member(0);
    let mut opts = tiny_opts(kind, 1);
    opts.preset.segm_channels = 4;
    let ens_dir = dir.join("ens");
    train_model(kind, &data, None, &ens_dir, &opts, cpu.clone()).unwrap();
    let m = write_ensemble_manifest(&ens_dir, Preset::Small, 0.0625, 4, 1).unwrap();
    assert_eq!(m.segm_channels, 4);
    // The manifest carries the architecture: loading builds 4-channel members.
    let mut ens = Ensemble::load(&ens_dir, cpu.clone()).unwrap();
    assert_eq!(ens.manifest().unwrap().segm_channels, 4);
    let mut direct = Model::from_checkpoint(
        predictor_config_with(0.0625, 4),
        &ens_dir.join(member_file(0)),
        cpu.clone(),
    )
    .unwrap();
    assert_eq!(
        direct
            .params()
            .get("layer_imgSegm_in.0.weight")
            .unwrap()
            .shape(),
        &[4, 27, 1, 1]
    );
    let occ: Vec<f32> = (0..3 * G * G).map(|i| (i % 3) as f32 / 3.0).collect();
    let segm: Vec<f32> = (0..27 * G * G).map(|i| (i % 11) as f32 / 30.0).collect();
    let p = ens.predict(&occ, &segm, G).unwrap();
    let q = direct
        .predict_probs(&[
            l2m_nn::Tensor::new(&[1, 3, G, G], occ.clone()).unwrap(),
            l2m_nn::Tensor::new(&[1, 27, G, G], segm.clone()).unwrap(),
        ])
        .unwrap();
    let worst = p.semantic.members[0]
        .iter()
        .zip(q[1].data())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-6, "largest difference {worst}");
    // A manifest without the field is the published model (1 channel):
    // loading these weights with it names the mismatching parameter.
    let path = ens_dir.join("ensemble.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    json.as_object_mut().unwrap().remove("segm_channels");
    std::fs::write(&path, serde_json::to_string(&json).unwrap()).unwrap();
    let e = Ensemble::load(&ens_dir, cpu).unwrap_err().to_string();
    assert!(e.contains("layer_imgSegm_in"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 5's save/load test on a model that exists only in memory: train a
/// member a few steps (so weights and batch-norm running statistics have
/// moved), predict, save it as the trainer does (`member_k.safetensors`),
/// load it back both as a plain checkpoint and through `Ensemble::load`, and
/// compare the predictions with those taken before saving.
#[test]
fn a_trained_model_predicts_the_same_after_saving_and_loading() {
    use l2m_nn::backend::CeOptions;
    use l2m_nn::optim::{Adam, AdamConfig};
    use l2m_nn::{Labels, Tensor};
    let dir = tmpdir("saveload");
    let cpu = backend_for(Device::Cpu).unwrap();
    let cfg = predictor_config(0.0625);
    let mut model = Model::new(cfg, 17, cpu.clone()).unwrap();
    let mut rng = Rng::new(4);
    let b = 2;
    let mut uniform = |c: usize| {
        let data = (0..b * c * G * G).map(|_| rng.f64() as f32).collect();
        Tensor::new(&[b, c, G, G], data).unwrap()
    };
    let (occ, segm) = (uniform(3), uniform(27));
    let cyclic = |c: usize| {
        let data = (0..b * G * G).map(|i| (i % c) as i64).collect();
        Labels::new(&[b, G, G], data).unwrap()
    };
    let (y_occ, y_sem) = (cyclic(3), cyclic(27));
    let fresh = all_params(&model);
    let mut opt = Adam::new(AdamConfig::default());
    for _ in 0..3 {
        model
            .train_step(
                &[occ.clone(), segm.clone()],
                &[y_occ.clone(), y_sem.clone()],
                &CeOptions::default(),
                &mut opt,
            )
            .unwrap();
    }
    assert_ne!(
        all_params(&model),
        fresh,
        "training did not change the model"
    );
    // A probe unlike the training batch, one sample.
    let po: Vec<f32> = (0..3 * G * G)
        .map(|i| ((i * 7) % 11) as f32 / 11.0)
        .collect();
    let ps: Vec<f32> = (0..27 * G * G)
        .map(|i| ((i * 3) % 13) as f32 / 26.0)
        .collect();
    let probe = [
        Tensor::new(&[1, 3, G, G], po.clone()).unwrap(),
        Tensor::new(&[1, 27, G, G], ps.clone()).unwrap(),
    ];
    let before = model.predict_probs(&probe).unwrap();

    let path = dir.join(member_file(0));
    model.save(&path).unwrap();
    let mut loaded = Model::from_checkpoint(cfg, &path, cpu.clone()).unwrap();
    assert_eq!(all_params(&loaded), all_params(&model));
    let after = loaded.predict_probs(&probe).unwrap();
    for (a, b) in before.iter().zip(&after) {
        let bits = |t: &Tensor| t.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(a), bits(b), "predictions changed across save/load");
    }

    // Through the product's loader: an ensemble of this one member.
    std::fs::write(
        dir.join(l2m_ensemble::models::member_info_file(0)),
        r#"{"seed":17,"epochs":1,"steps":3,"samples":6,"train_loss":1.0,"val_loss":null,"dataset":"in memory","seconds":0.0}"#,
    )
    .unwrap();
    write_ensemble_manifest(&dir, Preset::Small, 0.0625, 1, 1).unwrap();
    let mut ens = Ensemble::load(&dir, cpu).unwrap();
    let p = ens.predict(&po, &ps, G).unwrap();
    // The ensemble's softmax (a polynomial exp) against libm's: float rounding.
    assert!(max_abs_diff(&p.occupancy.members[0], before[0].data()) < 1e-6);
    assert!(max_abs_diff(&p.semantic.members[0], before[1].data()) < 1e-6);
    std::fs::remove_dir_all(&dir).ok();
}

/// Rewrites the `state` metadata of a training checkpoint.
fn edit_checkpoint_state(path: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let b = std::fs::read(path).unwrap();
    let n = u64::from_le_bytes(b[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&b[8..8 + n]).unwrap();
    let mut state: serde_json::Value =
        serde_json::from_str(header["__metadata__"]["state"].as_str().unwrap()).unwrap();
    f(&mut state);
    header["__metadata__"]["state"] = serde_json::Value::String(state.to_string());
    let text = serde_json::to_vec(&header).unwrap();
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&b[8 + n..]);
    std::fs::write(path, out).unwrap();
}

/// Issue 23: a checkpoint whose state says `epoch = 1e9` or `lr = -1`
/// resumed with exit 0 into an untrained or diverged member.
#[test]
fn impossible_checkpoint_progress_is_refused_on_resume() {
    let dir = tmpdir("progress");
    let data = dir.join("train.mcap");
    write_dataset(&data, 4, 9, false);
    let cpu = backend_for(Device::Cpu).unwrap();
    let kind = ModelKind::Segmenter;
    let mut opts = tiny_opts(kind, 2);
    opts.stop_after_steps = Some(1);
    let out = dir.join("run");
    train_model(kind, &data, None, &out, &opts, cpu.clone()).unwrap();
    let ckpt = checkpoint_path(&out, kind);
    let saved = std::fs::read(&ckpt).unwrap();
    let mut resume = tiny_opts(kind, 2);
    resume.resume = true;
    for (what, edit) in [
        ("epoch", serde_json::json!(1_000_000_000u64)),
        ("lr", serde_json::json!(-1.0)),
        ("batch", serde_json::json!(1_000_000u64)),
    ] {
        std::fs::write(&ckpt, &saved).unwrap();
        edit_checkpoint_state(&ckpt, |s| s[what] = edit.clone());
        let err = train_model(kind, &data, None, &out, &resume, cpu.clone())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("checkpoint state") && err.contains(&ckpt.display().to_string()),
            "{what}: {err}"
        );
    }
    // The untouched checkpoint still resumes.
    std::fs::write(&ckpt, &saved).unwrap();
    train_model(kind, &data, None, &out, &resume, cpu).unwrap();
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 23: a NaN in a dataset's `/occ_accum` once trained a member with
/// 1,448 NaN weights and exit 0. Training now stops with an error naming
/// the weight and the step (here the loss stays finite while a bias turns
/// NaN), and writes no member and no checkpoint of the diverged model.
#[test]
fn a_nan_in_the_training_data_stops_training_and_writes_no_member() {
    let dir = tmpdir("nan-data");
    let clean = dir.join("clean.mcap");
    write_dataset(&clean, 4, 3, true);
    let data = dir.join("poisoned.mcap");
    let mut r = l2m_record::DatasetReader::open(&clean).unwrap();
    let meta = r.info().meta.clone();
    let mut w = DatasetWriter::create(&data, meta).unwrap();
    for seq in r.sequences().unwrap() {
        let mut seq = seq.unwrap();
        if seq[0].sequence_id == 1 {
            seq[1].occ_accum.data_mut()[5] = f32::NAN;
        }
        w.write_sequence(&seq).unwrap();
    }
    w.finish().unwrap();
    let out = dir.join("ens");
    let e = train_model(
        ModelKind::Member(0),
        &data,
        None,
        &out,
        &tiny_opts(ModelKind::Member(0), 2),
        backend_for(Device::Cpu).unwrap(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("member_0") && e.contains("became NaN") && e.contains("by step"),
        "{e}"
    );
    assert!(!out.join(member_file(0)).exists(), "a member was written");
    assert!(
        !checkpoint_path(&out, ModelKind::Member(0)).exists(),
        "a diverged checkpoint was written"
    );
}
