//! The shared PyTorch fixtures through `conformance::run_fixture` on the
//! wgpu backend (`Device::Gpu`, the `Backend` trait over the WGSL kernels),
//! with the README's tolerances: every op fixture and the w = 0.25 block
//! model. The other model fixtures run in `fixtures_gpu_models.rs`.
//!
//! Without an adapter the tests print `SKIPPED: no GPU adapter` and pass,
//! and FAIL when `L2M_REQUIRE_GPU_ADAPTER=1` (as the kernel tests do).

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;
use common::{adapter, fixtures_dir};

use l2m_nn::Device;
use l2m_nn::conformance::run_fixture;

fn run(names: &[String]) {
    let tmp = std::env::temp_dir().join(format!(
        "l2m-nn-gpu-conf-{}-{}",
        std::process::id(),
        names.len()
    ));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut failed = Vec::new();
    for n in names {
        let f = fixtures_dir().join(n);
        let t0 = std::time::Instant::now();
        let r = run_fixture(&f, &tmp.join(n), Device::Gpu).unwrap_or_else(|e| panic!("{n}: {e}"));
        println!("{} [{:.1}s]", r.summary(), t0.elapsed().as_secs_f64());
        if !r.passed() {
            failed.push(r.summary());
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    assert!(
        failed.is_empty(),
        "fixtures failing on the GPU backend:\n{}",
        failed.join("\n")
    );
}

#[test]
fn gpu_backend_op_fixtures_pass() {
    if !adapter() {
        return;
    }
    let mut names: Vec<String> = std::fs::read_dir(fixtures_dir())
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.starts_with("op_") && n.ends_with(".safetensors"))
        .collect();
    names.sort();
    assert!(!names.is_empty(), "no op fixtures");
    run(&names);
}

#[test]
fn gpu_backend_model_fixture_passes() {
    if !adapter() {
        return;
    }
    run(&["model_resnet_unet_block_w0.25_in3_out3_b2_64x64.safetensors".to_string()]);
}
