//! The shared PyTorch model fixtures through `conformance::run_fixture` on
//! the wgpu backend (`Device::Gpu`: the `Backend` trait over the WGSL
//! kernels, lavapipe on machines without a GPU), compared with the fixture
//! README's model tolerances. The small w = 0.25 block model is in
//! `fixtures_gpu_backend.rs`; this file holds the other three model fixtures.
//!
//! Without an adapter the tests print `SKIPPED: no GPU adapter` and pass,
//! and FAIL when `L2M_REQUIRE_GPU_ADAPTER=1`.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;
use common::{adapter, fixtures_dir};

use l2m_nn::Device;
use l2m_nn::conformance::{Fixture, run_fixture};

/// Runs one fixture on the GPU backend; checks that the written file holds
/// exactly the fixture's expected keys and that every key is within tolerance.
fn run_one(name: &str) {
    if !adapter() {
        return;
    }
    let f = fixtures_dir().join(name);
    let tmp = std::env::temp_dir().join(format!("l2m-nn-gpu-model-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let out = tmp.join(name);
    let t0 = std::time::Instant::now();
    let r = run_fixture(&f, &out, Device::Gpu).unwrap_or_else(|e| panic!("{name}: {e}"));
    println!("{} [{:.1}s]", r.summary(), t0.elapsed().as_secs_f64());
    let written = Fixture::load(&out).unwrap();
    let expected = Fixture::load(&f).unwrap().expected_keys();
    let _ = std::fs::remove_file(&out);
    assert_eq!(
        written.tensors.keys().cloned().collect::<Vec<_>>(),
        expected,
        "{name}: written keys differ from the fixture's expected keys"
    );
    assert!(
        r.passed(),
        "fixture failing on the GPU backend:\n{}",
        r.summary()
    );
}

const HIERARCHICAL: &str = "model_hierarchical_w0.25_b2_64x64.safetensors";
const RESNET_UNET: &str = "model_resnet_unet_w0.25_in3_out27_b1_128x128.safetensors";
const BLOCK_W1_FWD: &str = "model_resnet_unet_block_w1_in3_out3_b1_64x64_fwd.safetensors";
/// Run by `fixtures_gpu_backend.rs`.
const BLOCK_W025: &str = "model_resnet_unet_block_w0.25_in3_out3_b2_64x64.safetensors";

#[test]
fn gpu_backend_hierarchical_fixture_passes() {
    run_one(HIERARCHICAL);
}

#[test]
fn gpu_backend_resnet_unet_fixture_passes() {
    run_one(RESNET_UNET);
}

#[test]
fn gpu_backend_block_w1_forward_fixture_passes() {
    run_one(BLOCK_W1_FWD);
}

/// A model fixture added to the shared folder must get a GPU test here
/// (this check needs no adapter).
#[test]
fn every_model_fixture_has_a_gpu_backend_test() {
    let covered = [HIERARCHICAL, RESNET_UNET, BLOCK_W1_FWD, BLOCK_W025];
    let mut models: Vec<String> = std::fs::read_dir(fixtures_dir())
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.starts_with("model_") && n.ends_with(".safetensors"))
        .collect();
    models.sort();
    assert!(!models.is_empty(), "no model fixtures");
    let missing: Vec<&String> = models
        .iter()
        .filter(|n| !covered.contains(&n.as_str()))
        .collect();
    assert!(
        missing.is_empty(),
        "model fixtures without a GPU-backend test: {missing:?}"
    );
}
