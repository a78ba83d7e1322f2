//! Options that would train nothing, or diverge at once, are refused before
//! any data is read (issue 23: `--lr NaN`, `--lr inf`, `--epochs 0`,
//! `--batch-sequences 0` used to exit 0 with a useless member).

#![allow(clippy::unwrap_used)]

use std::path::Path;

use l2m_ensemble::{ModelKind, Preset, TrainOptions, train_model};
use l2m_nn::{Device, backend_for};

fn err(mut f: impl FnMut(&mut TrainOptions)) -> String {
    let mut o = TrainOptions::from_preset(Preset::Small, ModelKind::Member(0), 1);
    f(&mut o);
    let out = std::env::temp_dir().join(format!("l2m-train-checks-{}", std::process::id()));
    match train_model(
        ModelKind::Member(0),
        Path::new("/nonexistent/data.mcap"),
        None,
        &out,
        &o,
        backend_for(Device::Cpu).unwrap(),
    ) {
        Ok(_) => panic!("trained"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_training_options_are_refused() {
    assert!(err(|o| o.preset.adam.lr = f32::NAN).contains("learning rate NaN"));
    assert!(err(|o| o.preset.adam.lr = f32::INFINITY).contains("learning rate inf"));
    assert!(err(|o| o.preset.adam.lr = -1.0).contains("learning rate -1"));
    assert!(err(|o| o.epochs = 0).contains("epochs is 0"));
    assert!(err(|o| o.batch_sequences = 0).contains("batch_sequences is 0"));
    // Good options get as far as the (missing) data.
    assert!(err(|_| {}).contains("/nonexistent/data.mcap"));
}

#[test]
fn an_output_path_that_is_a_file_is_named() {
    let f = std::env::temp_dir().join(format!("l2m-train-out-file-{}", std::process::id()));
    std::fs::write(&f, b"x").unwrap();
    let o = TrainOptions::from_preset(Preset::Small, ModelKind::Member(0), 1);
    let e = train_model(
        ModelKind::Member(0),
        Path::new("/nonexistent/data.mcap"),
        None,
        &f,
        &o,
        backend_for(Device::Cpu).unwrap(),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(
        e.contains(&f.display().to_string()) && e.contains("not a folder"),
        "{e}"
    );
}
