//! Fine-tuning (§8.5): the loss scale multiplies the loss and every
//! gradient; a fine-tuning run starts from the offline member's weights
//! (step-0 predictions identical), resumes bit for bit, records where it
//! came from, refuses mismatched resumes; a bad offline directory is an
//! error naming the missing file.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::path::{Path, PathBuf};

use l2m_core::Rng;
use l2m_core::geometry::Pose2;
use l2m_core::image::Image;
use l2m_ensemble::finetune::finetune_member_of;
use l2m_ensemble::models::{ENSEMBLE_MANIFEST, member_file, member_info_file, predictor_config};
use l2m_ensemble::train::{
    checkpoint_path, file_digest, forward_backward_scaled, load_checkpoint, make_batch,
};
use l2m_ensemble::{
    Ensemble, Manifest, ModelKind, OfflineEnsemble, Preset, TrainOptions, TrainingInfo,
    finetune_member, train_model, write_ensemble_manifest,
};
use l2m_nn::backend::CeOptions;
use l2m_nn::model::Model;
use l2m_nn::{Device, Tensor, backend_for};
use l2m_record::shard::Shard;
use l2m_record::tensor::Array;
use l2m_record::{DatasetMeta, DatasetReader, DatasetWriter, FrameSample};

const IMG: usize = 8;
const G: usize = 16;
const T: u32 = 2;
const WIDTH: f64 = 0.0625;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-finetune-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A learnable synthetic predictor dataset with `segm_proj`: the occupancy
/// target is the argmax of the occupancy input, the semantic target the
/// argmax of the projected segmentation. `bias` shifts the class
/// frequencies so that "active" data differs from "offline" data.
fn write_dataset(path: &Path, sequences: u64, seed: u64, bias: usize, objective: Option<&str>) {
    let params = match objective {
        Some(o) => serde_json::json!({ "objective": o }),
        None => serde_json::json!({}),
    };
    let meta = DatasetMeta {
        preset: "test".into(),
        seed,
        shard: Shard::new(0, 1).unwrap(),
        steps_per_sequence: T,
        params,
    };
    let mut w = DatasetWriter::create(path, meta).unwrap();
    let mut rng = Rng::new(seed);
    let cells = G * G;
    for s in 0..sequences {
        let frames: Vec<FrameSample> = (0..T)
            .map(|step| {
                let mut occ = vec![0.0f32; 3 * cells];
                let mut gt_occ = vec![0u8; cells];
                let mut segm = vec![0.0f32; 27 * cells];
                let mut gt_sem = vec![0u8; cells];
                for i in 0..cells {
                    let o = (rng.below(3) + bias * rng.below(2)) % 3;
                    for c in 0..3 {
                        occ[c * cells + i] = if c == o { 0.7 } else { 0.15 };
                    }
                    gt_occ[i] = o as u8;
                    let k = [0usize, 3, 7, 11][(rng.below(3) + bias) % 4];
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
                    rgb: Image::from_vec(IMG, IMG, 3, vec![100; IMG * IMG * 3]),
                    depth: Image::from_vec(IMG, IMG, 1, vec![2.0; IMG * IMG]),
                    labels: Image::from_vec(IMG, IMG, 1, vec![0; IMG * IMG]),
                    occ_single: Array::new(vec![3, G, G], occ.clone()).unwrap(),
                    occ_accum: Array::new(vec![3, G, G], occ).unwrap(),
                    gt_occ: Array::new(vec![1, G, G], gt_occ).unwrap(),
                    gt_sem: Array::new(vec![1, G, G], gt_sem).unwrap(),
                    segm_proj: Some(Array::new(vec![27, G, G], segm).unwrap()),
                }
            })
            .collect();
        w.write_sequence(&frames).unwrap();
    }
    w.finish().unwrap();
}

fn tiny_offline_opts(kind: ModelKind) -> TrainOptions {
    let mut o = TrainOptions::from_preset(Preset::Small, kind, 3);
    o.preset.width = WIDTH;
    // The published one-channel squeeze (the wide one has its own test).
    o.preset.segm_channels = 1;
    o.preset.adam.lr = 2e-3;
    o.epochs = 1;
    o.batch_sequences = 2;
    o.max_sequences = None;
    o.checkpoint_every = 0;
    o.progress = l2m_ensemble::train::TrainProgress::Off;
    o
}

fn tiny_finetune_opts(k: usize, epochs: usize) -> TrainOptions {
    let mut o = TrainOptions::finetune_from_preset(Preset::Small, k, 11);
    o.preset.width = WIDTH;
    // The published one-channel squeeze (the wide one has its own test).
    o.preset.segm_channels = 1;
    o.epochs = epochs;
    o.checkpoint_every = 2;
    o.progress = l2m_ensemble::train::TrainProgress::Off;
    o
}

/// Trains an `n`-member offline ensemble into `dir` and writes its manifest.
fn offline_ensemble(dir: &Path, data: &Path, n: usize) {
    let cpu = backend_for(Device::Cpu).unwrap();
    for k in 0..n {
        let kind = ModelKind::Member(k);
        train_model(kind, data, None, dir, &tiny_offline_opts(kind), cpu.clone()).unwrap();
    }
    write_ensemble_manifest(dir, Preset::Small, WIDTH, 1, n).unwrap();
}

fn params_bits(m: &Model) -> Vec<(String, Vec<u32>)> {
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

fn load_member(path: &Path) -> Model {
    let cpu = backend_for(Device::Cpu).unwrap();
    Model::from_checkpoint(predictor_config(WIDTH), path, cpu).unwrap()
}

fn probe_inputs() -> Vec<Tensor> {
    let occ: Vec<f32> = (0..3 * G * G).map(|i| (i % 7) as f32 / 7.0).collect();
    let segm: Vec<f32> = (0..27 * G * G).map(|i| (i % 5) as f32 / 20.0).collect();
    vec![
        Tensor::new(&[1, 3, G, G], occ).unwrap(),
        Tensor::new(&[1, 27, G, G], segm).unwrap(),
    ]
}

fn predictions_bits(m: &mut Model) -> Vec<Vec<u32>> {
    m.predict_probs(&probe_inputs())
        .unwrap()
        .iter()
        .map(|t| t.data().iter().map(|v| v.to_bits()).collect())
        .collect()
}

#[test]
fn preset_finetune_settings_follow_the_reference() {
    // §4.5 / §8.5: lr 1e-4, loss scale 0.2, batch 6, checkpoints every 4000.
    let p = TrainOptions::finetune_from_preset(Preset::Paper, 2, 0);
    assert_eq!(p.preset.adam.lr, 1e-4);
    assert_eq!((p.preset.adam.beta1, p.preset.adam.beta2), (0.5, 0.999));
    assert_eq!(p.preset.adam.lr_decay, 0.99);
    assert_eq!(p.loss_scale, 0.2);
    assert_eq!(p.batch_sequences, 6);
    assert_eq!(p.checkpoint_every, 4_000);
    assert_eq!(p.max_sequences, None);
    assert!(p.init.is_none());
    let s = TrainOptions::finetune_from_preset(Preset::Small, 0, 0);
    assert_eq!(s.loss_scale, 0.2);
    assert_eq!(
        s.batch_sequences,
        Preset::Small.config().predictor_batch_sequences
    );
    assert!(s.preset.adam.lr < Preset::Small.config().adam.lr);
    // Offline training is unscaled.
    assert_eq!(
        TrainOptions::from_preset(Preset::Paper, ModelKind::Member(0), 0).loss_scale,
        1.0
    );
}

#[test]
fn loss_scale_multiplies_the_loss_and_every_gradient() {
    let dir = tmpdir("scale");
    let data = dir.join("d.mcap");
    write_dataset(&data, 2, 1, 0, None);
    let mut reader = DatasetReader::open(&data).unwrap();
    let mut frames = reader.read_sequence(0).unwrap();
    frames.extend(reader.read_sequence(1).unwrap());
    let (x, y) = make_batch(ModelKind::Member(0), &frames).unwrap();
    let cpu = backend_for(Device::Cpu).unwrap();
    let ce = CeOptions::default();
    let fresh = || Model::new(predictor_config(WIDTH), 5, cpu.clone()).unwrap();

    let (l1, ce1, g1) =
        forward_backward_scaled(&mut fresh(), &x, &y, std::slice::from_ref(&ce), 1.0).unwrap();
    let (lm, _, gm) = fresh().forward_backward(&x, &y, &ce).unwrap();
    assert_eq!(l1.to_bits(), lm.to_bits());
    assert_eq!(ce1.to_bits(), l1.to_bits());
    assert_eq!(g1, gm, "scale 1 must be the plain training step");
    // Untrained 3- and 27-class heads: the loss is near ln 3 + ln 27.
    assert!(l1 > 1.0 && l1 < 10.0, "{l1}");

    let (l2, ce2, g2) =
        forward_backward_scaled(&mut fresh(), &x, &y, std::slice::from_ref(&ce), 0.2).unwrap();
    assert_eq!(
        ce2.to_bits(),
        ce1.to_bits(),
        "the forward pass is unchanged"
    );
    assert_eq!(l2, 0.2 * l1);
    assert_eq!(g1.keys().collect::<Vec<_>>(), g2.keys().collect::<Vec<_>>());
    // f32 rounding differs between scaling the seed and scaling the result:
    // allow 1e-5 of each tensor's peak, plus 1e-6 of the overall peak for
    // the gradients that are zero in exact arithmetic (conv biases in front
    // of batch norm) and only rounding noise here.
    let peak = |t: &Tensor| t.data().iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let global = g1.values().map(peak).fold(0.0f32, f32::max);
    let mut nonzero = 0usize;
    for (name, a) in &g1 {
        let b = &g2[name];
        let tol = 0.2 * (1e-5 * peak(a) + 1e-6 * global);
        for (&u, &v) in a.data().iter().zip(b.data()) {
            let want = 0.2 * u;
            assert!((v - want).abs() <= tol, "{name}: {v} vs 0.2 x {u}");
            nonzero += (u != 0.0) as usize;
        }
    }
    assert!(nonzero > 100, "gradients should not vanish ({nonzero})");

    // A power-of-two scale commutes exactly with every linear backward step.
    let (_, _, gh) =
        forward_backward_scaled(&mut fresh(), &x, &y, std::slice::from_ref(&ce), 0.5).unwrap();
    for (name, a) in &g1 {
        let halves: Vec<f32> = a.data().iter().map(|v| 0.5 * v).collect();
        assert_eq!(gh[name].data(), halves.as_slice(), "{name}");
    }
    assert!(forward_backward_scaled(&mut fresh(), &x, &y, std::slice::from_ref(&ce), 0.0).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn finetuning_starts_from_the_offline_member_and_resumes_bit_for_bit() {
    let dir = tmpdir("resume");
    let offline_data = dir.join("offline.mcap");
    let active = dir.join("active.mcap");
    let val = dir.join("active_val.mcap");
    write_dataset(&offline_data, 4, 1, 0, None);
    write_dataset(&active, 5, 2, 1, Some("variance"));
    write_dataset(&val, 2, 3, 1, Some("variance"));
    let off = dir.join("offline");
    offline_ensemble(&off, &offline_data, 2);
    let cpu = backend_for(Device::Cpu).unwrap();
    let offline = OfflineEnsemble::open(&off).unwrap();
    assert_eq!(offline.members(), 2);

    // Step 0: a run stopped before its first step checkpoints the offline
    // weights unchanged, so its predictions are the offline member's.
    let opts = tiny_finetune_opts(1, 2);
    let s0 = dir.join("step0");
    let mut stop0 = opts.clone();
    stop0.stop_after_steps = Some(0);
    let r = finetune_member(&off, 1, &active, None, &s0, &stop0, cpu.clone()).unwrap();
    assert!(!r.finished && r.steps == 0);
    let mut m0 = Model::new(predictor_config(WIDTH), 123, cpu.clone()).unwrap();
    load_checkpoint(
        &checkpoint_path(&s0, ModelKind::Member(1)),
        &mut m0,
        opts.preset.adam,
    )
    .unwrap();
    let mut offline_member = load_member(&off.join(member_file(1)));
    assert_eq!(
        predictions_bits(&mut m0),
        predictions_bits(&mut offline_member)
    );
    assert_eq!(params_bits(&m0), params_bits(&offline_member));

    // Uninterrupted: 5 sequences in batches of 2 = 3 steps per epoch.
    let a = dir.join("a");
    let ra = finetune_member(&off, 1, &active, Some(&val), &a, &opts, cpu.clone()).unwrap();
    assert!(ra.finished);
    assert_eq!(ra.steps, 6);
    assert_eq!(ra.val_losses.len(), 2);
    let tuned = load_member(&a.join(member_file(1)));
    assert_ne!(
        params_bits(&tuned),
        params_bits(&offline_member),
        "weights did not move"
    );

    // Interrupted mid-epoch, then resumed: the same weights, bit for bit.
    let b = dir.join("b");
    let mut stop = opts.clone();
    stop.stop_after_steps = Some(4);
    stop.checkpoint_every = 0;
    let rb = finetune_member(&off, 1, &active, Some(&val), &b, &stop, cpu.clone()).unwrap();
    assert!(!rb.finished && rb.steps == 4);
    assert!(!b.join(member_file(1)).exists());
    let mut resume = opts.clone();
    resume.resume = true;
    let rb = finetune_member(&off, 1, &active, Some(&val), &b, &resume, cpu.clone()).unwrap();
    assert!(rb.finished && rb.steps == 6);
    assert_eq!(
        params_bits(&load_member(&b.join(member_file(1)))),
        params_bits(&tuned),
        "resumed fine-tuning differs from the uninterrupted run"
    );
    // The same validation loss at the end too.
    assert_eq!(rb.val_losses.last(), ra.val_losses.last());

    // Fine-tuning from scratch (no init) with the same seed lands elsewhere.
    let c = dir.join("c");
    let mut scratch = opts.clone();
    scratch.init = None;
    train_model(
        ModelKind::Member(1),
        &active,
        None,
        &c,
        &scratch,
        cpu.clone(),
    )
    .unwrap();
    assert_ne!(
        params_bits(&load_member(&c.join(member_file(1)))),
        params_bits(&tuned)
    );

    // Resuming with another loss scale or other starting weights is refused.
    let mut other_scale = resume.clone();
    other_scale.loss_scale = 1.0;
    let err = finetune_member(&off, 1, &active, None, &b, &other_scale, cpu.clone())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("checkpoint_member_1.safetensors") && err.contains("loss scale"),
        "{err}"
    );
    let mut other_init = resume.clone();
    other_init.init = Some(offline.init(0).unwrap());
    let err = train_model(
        ModelKind::Member(1),
        &active,
        None,
        &b,
        &other_init,
        cpu.clone(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("checkpoint_member_1.safetensors") && err.contains("digest"),
        "{err}"
    );

    // The record says where the member came from.
    let text = std::fs::read_to_string(a.join(member_info_file(1))).unwrap();
    let info: TrainingInfo = serde_json::from_str(&text).unwrap();
    let ft = info.finetune.expect("a fine-tuning record");
    assert!(ft.from.ends_with("member_1.safetensors"), "{}", ft.from);
    assert_eq!(
        ft.from_digest,
        file_digest(&off.join(member_file(1))).unwrap()
    );
    assert_eq!(ft.objective.as_deref(), Some("variance"));
    assert_eq!(ft.loss_scale, 0.2);
    assert_eq!(ft.lr, Preset::Small.config().finetune_lr);
    assert_eq!(ft.batch_sequences, 2);
    assert_eq!(ft.base.as_deref(), Some(&offline.manifest.training[1]));
    assert_eq!(info.steps, 6);
    assert!(info.dataset.ends_with("active.mcap"));

    // Fine-tune member 0 too, write the new ensemble's manifest and load it;
    // the offline manifest (no fine-tuning field) still loads.
    let mut o0 = tiny_finetune_opts(0, 1);
    o0.checkpoint_every = 0;
    finetune_member(&off, 0, &active, None, &a, &o0, cpu.clone()).unwrap();
    let m = write_ensemble_manifest(&a, Preset::Small, WIDTH, 1, 2).unwrap();
    assert!(m.training.iter().all(|t| t.finetune.is_some()));
    let ens = Ensemble::load(&a, cpu.clone()).unwrap();
    assert_eq!(ens.members().len(), 2);
    let old = std::fs::read_to_string(off.join(ENSEMBLE_MANIFEST)).unwrap();
    assert!(!old.contains("\"finetune\""), "{old}");
    let old = Manifest::read(&off.join(ENSEMBLE_MANIFEST), "ensemble").unwrap();
    assert!(old.training.iter().all(|t| t.finetune.is_none()));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_bad_offline_directory_is_an_error_naming_the_file() {
    let dir = tmpdir("bad");
    let data = dir.join("d.mcap");
    write_dataset(&data, 2, 4, 0, None);
    let off = dir.join("offline");
    offline_ensemble(&off, &data, 2);
    let cpu = backend_for(Device::Cpu).unwrap();
    let opts = tiny_finetune_opts(0, 1);
    let out = dir.join("out");
    let run = |from: &Path, k: usize, o: &TrainOptions, out: &Path| {
        finetune_member(from, k, &data, None, out, o, cpu.clone())
            .unwrap_err()
            .to_string()
    };

    // Member index beyond the ensemble.
    let err = run(&off, 2, &opts, &out);
    assert!(
        err.contains("ensemble.json") && err.contains("2 members"),
        "{err}"
    );
    // Another width than the ensemble's.
    let mut wide = opts.clone();
    wide.preset.width = 0.125;
    let err = run(&off, 0, &wide, &out);
    assert!(
        err.contains("ensemble.json") && err.contains("width"),
        "{err}"
    );
    // Writing into the offline directory itself.
    let err = run(&off, 0, &opts, &off);
    assert!(err.contains("offline ensemble"), "{err}");
    // A missing member file: named, and nothing is trained.
    std::fs::remove_file(off.join(member_file(1))).unwrap();
    let err = run(&off, 0, &opts, &out);
    assert!(err.contains("member_1.safetensors"), "{err}");
    assert!(!checkpoint_path(&out, ModelKind::Member(0)).exists());
    // No manifest at all.
    let err = run(&dir.join("nowhere"), 0, &opts, &out);
    assert!(err.contains("ensemble.json"), "{err}");
    // Starting weights of another architecture: the file is named.
    let mut bogus = opts.clone();
    bogus.init = Some(l2m_ensemble::InitWeights {
        path: data.clone(),
        base: None,
    });
    let err = train_model(ModelKind::Member(0), &data, None, &out, &bogus, cpu.clone())
        .unwrap_err()
        .to_string();
    assert!(err.contains("d.mcap"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn finetune_member_of_uses_the_opened_ensemble() {
    let dir = tmpdir("of");
    let data = dir.join("d.mcap");
    write_dataset(&data, 2, 6, 0, None);
    let off = dir.join("offline");
    offline_ensemble(&off, &data, 1);
    let cpu = backend_for(Device::Cpu).unwrap();
    let offline = OfflineEnsemble::open(&off).unwrap();
    let mut o = tiny_finetune_opts(0, 1);
    o.checkpoint_every = 0;
    let out = dir.join("out");
    let r = finetune_member_of(&offline, 0, &data, None, &out, &o, cpu.clone()).unwrap();
    assert!(r.finished && r.steps == 1);
    let err = finetune_member_of(&offline, 1, &data, None, &out, &o, cpu)
        .unwrap_err()
        .to_string();
    assert!(err.contains("1 members"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
