//! `l2m nn-conformance` end to end: the built binary runs one shared op
//! fixture on the CPU backend (and on the wgpu backend when an adapter
//! exists), must exit 0, and must write a safetensors file holding exactly
//! the fixture's expected keys (`out.*`, `out_eval.*`, `grad.*`,
//! `buffer_after.*`, `adam1.*`) with the fixture's shapes. A broken fixture
//! path must make it exit non-zero and name the file.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::path::{Path, PathBuf};
use std::process::Command;

use safetensors::SafeTensors;

const FIXTURE: &str = "op_conv2d_k3_s1_p1_bias.safetensors";

fn fixture_path() -> PathBuf {
    let dir = std::env::var_os("L2M_FIXTURES_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../datasets/fixtures"
            ))
        });
    let f = dir.join(FIXTURE);
    assert!(
        f.is_file(),
        "fixture {} not found (set L2M_FIXTURES_DIR)",
        f.display()
    );
    f
}

/// Is `key` one the command must compute (rather than an input, a
/// parameter, a target or a later Adam step)?
fn is_expected(key: &str) -> bool {
    ["out.", "out_eval.", "grad.", "buffer_after.", "adam1."]
        .iter()
        .any(|p| key.starts_with(p))
}

/// (name, shape) of the keys of `bytes` that satisfy `keep`, sorted.
fn keys(bytes: &[u8], keep: impl Fn(&str) -> bool) -> Vec<(String, Vec<usize>)> {
    let st = SafeTensors::deserialize(bytes).expect("parse safetensors");
    let mut v: Vec<(String, Vec<usize>)> = st
        .tensors()
        .into_iter()
        .filter(|(n, _)| keep(n))
        .map(|(n, t)| (n, t.shape().to_vec()))
        .collect();
    v.sort();
    v
}

fn run_on(device: &str, out: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_l2m"))
        .args(["nn-conformance", "--fixture"])
        .arg(fixture_path())
        .arg("--out")
        .arg(out)
        .args(["--device", device])
        .output()
        .expect("run the l2m binary")
}

fn check_device(device: &str) {
    let tmp = std::env::temp_dir().join(format!(
        "l2m-cli-nn-conformance-{}-{device}",
        std::process::id()
    ));
    std::fs::create_dir_all(&tmp).unwrap();
    let out = tmp.join("out.safetensors");
    let o = run_on(device, &out);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "l2m nn-conformance --device {device} failed ({}):\nstdout: {stdout}\nstderr: {stderr}",
        o.status
    );
    assert!(
        stdout.contains("keys pass"),
        "summary line missing from stdout: {stdout}"
    );
    let expected = keys(&std::fs::read(fixture_path()).unwrap(), is_expected);
    assert!(
        expected.iter().any(|(k, _)| k.starts_with("grad."))
            && expected.iter().any(|(k, _)| k.starts_with("adam1.")),
        "{FIXTURE} lacks grad./adam1. keys: {expected:?}"
    );
    let written = keys(&std::fs::read(&out).unwrap(), |_| true);
    let _ = std::fs::remove_dir_all(&tmp);
    assert_eq!(
        written, expected,
        "--device {device}: written keys/shapes differ from the fixture's expected ones"
    );
}

#[test]
fn nn_conformance_cpu_writes_the_fixture_keys() {
    check_device("cpu");
}

#[test]
fn nn_conformance_gpu_writes_the_fixture_keys() {
    if let Err(e) = l2m_nn::gpu_backend::GpuBackend::new() {
        l2m_nn::gpu_backend::skip_without_adapter(&e);
        return;
    }
    check_device("gpu");
}

#[test]
fn nn_conformance_missing_fixture_fails() {
    let missing = std::env::temp_dir().join(format!(
        "l2m-cli-no-such-fixture-{}.safetensors",
        std::process::id()
    ));
    let o = Command::new(env!("CARGO_BIN_EXE_l2m"))
        .args(["nn-conformance", "--fixture"])
        .arg(&missing)
        .arg("--out")
        .arg(std::env::temp_dir().join("l2m-cli-unused-out.safetensors"))
        .output()
        .expect("run the l2m binary");
    assert!(!o.status.success(), "a missing fixture must fail");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("l2m-cli-no-such-fixture"),
        "the error must name the file: {stderr}"
    );
}
