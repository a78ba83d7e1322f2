//! Fuzzing the model readers (issue 23): mutants of the bundled manifests
//! and of a member's safetensors weights (`l2m_core::fuzz`); an error is
//! fine, a panic or an abort is a failure. `L2M_FUZZ_SECONDS` sets the
//! budget per target (default 3 s).

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use l2m_core::fuzz;
use l2m_ensemble::Manifest;
use l2m_ensemble::models::predictor_config_with;
use l2m_nn::model::Model;
use l2m_nn::{Device, backend_for};

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/models/small")
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-fuzz-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn fuzz_manifest_reader() {
    let seeds = vec![
        std::fs::read(models().join("offline/ensemble.json")).unwrap(),
        std::fs::read(models().join("segmenter/segmenter.json")).unwrap(),
    ];
    let p = scratch("manifest").join("m.json");
    let r = fuzz::run("manifest", &seeds, true, 100, |b| {
        std::fs::write(&p, b).unwrap();
        Manifest::read(&p, "ensemble").is_ok() || Manifest::read(&p, "segmenter").is_ok()
    });
    eprintln!("manifest: {r:?}");
    assert!(r.accepted >= 2);
}

#[test]
fn fuzz_weights_reader() {
    let m = Manifest::read(&models().join("offline/ensemble.json"), "ensemble").unwrap();
    let seed = std::fs::read(models().join("offline").join(&m.files[0])).unwrap();
    let mut model = Model::new(
        predictor_config_with(m.width, m.segm_channels),
        0,
        backend_for(Device::Cpu).unwrap(),
    )
    .unwrap();
    let p = scratch("weights").join("w.safetensors");
    let r = fuzz::run("safetensors", &[seed], false, 50, |b| {
        std::fs::write(&p, b).unwrap();
        model.load(&p, true).is_ok()
    });
    eprintln!("safetensors: {r:?}");
    assert!(r.accepted >= 1);
}
