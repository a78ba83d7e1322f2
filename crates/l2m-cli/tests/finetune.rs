//! `l2m finetune` end to end on a tiny synthetic active dataset: it writes
//! a new ensemble (every member fine-tuned from the offline one, recorded
//! in `ensemble.json`), `--resume` on a finished run reproduces the same
//! weights, and a `--from` directory with a missing member makes it exit
//! non-zero naming the file.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::path::{Path, PathBuf};
use std::process::Command;

use l2m_core::Rng;
use l2m_core::geometry::Pose2;
use l2m_core::image::Image;
use l2m_ensemble::models::{ENSEMBLE_MANIFEST, member_file, predictor_config_with};
use l2m_ensemble::{
    Manifest, ModelKind, Preset, TrainOptions, train_model, write_ensemble_manifest,
};
use l2m_nn::model::Model;
use l2m_nn::{Device, backend_for};
use l2m_record::shard::Shard;
use l2m_record::tensor::Array;
use l2m_record::{DatasetMeta, DatasetWriter, FrameSample};

const G: usize = 16;
const T: u32 = 2;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-cli-finetune-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Predictor frames with `segm_proj` (targets = argmax of the inputs).
fn write_dataset(path: &Path, sequences: u64, seed: u64) {
    let meta = DatasetMeta {
        preset: "test".into(),
        seed,
        shard: Shard::new(0, 1).unwrap(),
        steps_per_sequence: T,
        params: serde_json::json!({ "objective": "bald" }),
    };
    let mut w = DatasetWriter::create(path, meta).unwrap();
    let mut rng = Rng::new(seed);
    let cells = G * G;
    for s in 0..sequences {
        let frames: Vec<FrameSample> = (0..T)
            .map(|step| {
                let mut occ = vec![0.15f32; 3 * cells];
                let mut gt_occ = vec![0u8; cells];
                let mut segm = vec![0.4 / 26.0; 27 * cells];
                let mut gt_sem = vec![0u8; cells];
                for i in 0..cells {
                    let o = rng.below(3);
                    occ[o * cells + i] = 0.7;
                    gt_occ[i] = o as u8;
                    let k = [0usize, 3, 7][rng.below(3)];
                    segm[k * cells + i] = 0.6;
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
                    rgb: Image::from_vec(8, 8, 3, vec![90; 8 * 8 * 3]),
                    depth: Image::from_vec(8, 8, 1, vec![1.5; 8 * 8]),
                    labels: Image::from_vec(8, 8, 1, vec![0; 8 * 8]),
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

/// A 2-member small-preset ensemble trained for one epoch.
fn offline(dir: &Path, data: &Path) {
    let cpu = backend_for(Device::Cpu).unwrap();
    for k in 0..2 {
        let kind = ModelKind::Member(k);
        let mut o = TrainOptions::from_preset(Preset::Small, kind, 1);
        o.epochs = 1;
        o.progress = l2m_ensemble::train::TrainProgress::Off;
        train_model(kind, data, None, dir, &o, cpu.clone()).unwrap();
    }
    let p = Preset::Small.config();
    write_ensemble_manifest(dir, Preset::Small, p.width, p.segm_channels, 2).unwrap();
}

fn finetune(from: &Path, data: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_l2m"))
        .arg("finetune")
        .arg("--from")
        .arg(from)
        .arg("--data")
        .arg(data)
        .arg("--out")
        .arg(out)
        .args(["--epochs", "1"])
        .args(extra)
        .output()
        .expect("run l2m")
}

/// Every parameter and buffer of a member file, as bits.
fn bits(path: &Path) -> Vec<(String, Vec<u32>)> {
    let cpu = backend_for(Device::Cpu).unwrap();
    let p = Preset::Small.config();
    let m =
        Model::from_checkpoint(predictor_config_with(p.width, p.segm_channels), path, cpu).unwrap();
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

#[test]
fn finetune_writes_a_recorded_ensemble_and_rejects_a_bad_from_dir() {
    let dir = tmpdir("e2e");
    let data = dir.join("active.mcap");
    write_dataset(&data, 3, 9);
    let off = dir.join("offline");
    offline(&off, &data);

    let out = dir.join("active");
    let r = finetune(&off, &data, &out, &[]);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "l2m finetune failed:\n{stderr}");
    assert!(stderr.contains("fine-tuning from"), "{stderr}");
    let m = Manifest::read(&out.join(ENSEMBLE_MANIFEST), "ensemble").unwrap();
    assert_eq!(m.members, 2);
    assert_eq!(m.preset, Preset::Small);
    for (k, t) in m.training.iter().enumerate() {
        let ft = t.finetune.as_ref().expect("fine-tuning record");
        assert!(ft.from.ends_with(&member_file(k)), "{}", ft.from);
        assert_eq!(ft.loss_scale, 0.2);
        assert_eq!(ft.objective.as_deref(), Some("bald"));
        // 3 sequences in batches of 2: 2 steps in the one epoch.
        assert_eq!(t.steps, 2);
        assert_ne!(
            bits(&out.join(member_file(k))),
            bits(&off.join(member_file(k)))
        );
    }

    // Resuming a finished run changes nothing.
    let before = bits(&out.join(member_file(1)));
    let r = finetune(&off, &data, &out, &["--member", "1", "--resume"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(bits(&out.join(member_file(1))), before);

    // A member index outside the ensemble.
    let r = finetune(&off, &data, &dir.join("x"), &["--member", "2"]);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("2 members"));

    // A --from directory with a missing member.
    std::fs::remove_file(off.join(member_file(1))).unwrap();
    let r = finetune(&off, &data, &dir.join("y"), &[]);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(stderr.contains("member_1.safetensors"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}
