//! Runs `conformance::run_fixture` on every shared PyTorch fixture and
//! checks every expected key against the README's tolerances.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;
use common::fixtures_dir;
use std::path::PathBuf;

use l2m_nn::Device;
use l2m_nn::conformance::{Fixture, run_fixture};

fn fixtures(prefix: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(fixtures_dir())
        .expect("read fixture folder")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| {
            p.extension().is_some_and(|e| e == "safetensors")
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(prefix))
        })
        .collect();
    v.sort();
    v
}

fn run_all(prefix: &str) {
    let files = fixtures(prefix);
    assert!(
        !files.is_empty(),
        "no `{prefix}*.safetensors` fixtures in {}",
        fixtures_dir().display()
    );
    let tmp = std::env::temp_dir().join(format!(
        "l2m-nn-conformance-{}-{prefix}",
        std::process::id()
    ));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut failed = Vec::new();
    for f in &files {
        let out = tmp.join(f.file_name().unwrap());
        let t0 = std::time::Instant::now();
        let report =
            run_fixture(f, &out, Device::Cpu).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        println!("{} [{:.1}s]", report.summary(), t0.elapsed().as_secs_f64());
        // The written file holds exactly the fixture's expected keys.
        let written = Fixture::load(&out).unwrap();
        let expected = Fixture::load(f).unwrap().expected_keys();
        assert_eq!(
            written.tensors.keys().cloned().collect::<Vec<_>>(),
            expected,
            "{}",
            f.display()
        );
        if !report.passed() {
            failed.push(report.summary());
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    assert!(
        failed.is_empty(),
        "fixtures failing:\n{}",
        failed.join("\n")
    );
}

#[test]
fn op_fixtures_pass() {
    run_all("op_");
}

#[test]
fn model_resnet_unet_block_fixtures_pass() {
    run_all("model_resnet_unet_block");
}

#[test]
fn model_resnet_unet_fixture_passes() {
    run_all("model_resnet_unet_w");
}

#[test]
fn model_hierarchical_fixture_passes() {
    run_all("model_hierarchical");
}

/// Every fixture again with Winograd forced on every 3×3 stride-1
/// convolution (the default uses it only on wide layers, which the w = 0.25
/// fixtures do not have), so its forward, input and weight gradients are
/// checked against PyTorch too.
#[test]
fn fixtures_pass_with_winograd_on_every_3x3_convolution() {
    use std::sync::Arc;

    use l2m_nn::conformance::{compare, compute};
    use l2m_nn::cpu::{ConvAlgo, CpuBackend};

    let mut failed = Vec::new();
    let mut checked = 0;
    for f in fixtures("") {
        let fx = Fixture::load(&f).unwrap();
        let be = Arc::new(CpuBackend::with_conv_algo(ConvAlgo::Winograd));
        let out = compute(&fx, be).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let report = compare(&fx, &out).unwrap();
        println!("winograd: {}", report.summary());
        checked += 1;
        if !report.passed() {
            failed.push(report.summary());
        }
    }
    assert!(checked > 0, "no fixtures in {}", fixtures_dir().display());
    assert!(
        failed.is_empty(),
        "fixtures failing with Winograd:\n{}",
        failed.join("\n")
    );
}
