//! Manifests and weights that were once accepted now give a named error
//! (issue 23): members listed twice, files outside the folder, impossible
//! widths and channel counts, a segmenter with two members, NaN weights,
//! one flipped bit in a member's weights.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use l2m_ensemble::{Ensemble, ImageSegmenter};
use l2m_nn::{Device, backend_for};

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/models/small")
}

/// A copy of a bundled model folder.
fn copy(name: &str, tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-manifest-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    for e in std::fs::read_dir(models().join(name)).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, d.join(p.file_name().unwrap())).unwrap();
    }
    d
}

/// A copy whose manifest has no digests (as one written before they
/// existed), so that the checks inside the weight files are reached.
fn copy_without_digests(name: &str, tag: &str) -> PathBuf {
    let d = copy(name, tag);
    let manifest = if name == "segmenter" {
        "segmenter.json"
    } else {
        "ensemble.json"
    };
    edit(&d, manifest, |v| {
        v.as_object_mut().unwrap().remove("digests");
    });
    d
}

fn edit(dir: &Path, file: &str, f: impl FnOnce(&mut serde_json::Value)) {
    let p = dir.join(file);
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&p, v.to_string()).unwrap();
}

fn ensemble_err(dir: &Path) -> String {
    match Ensemble::load(dir, backend_for(Device::Cpu).unwrap()) {
        Ok(_) => panic!("{} accepted", dir.display()),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn the_bundled_models_load_and_carry_digests() {
    let cpu = backend_for(Device::Cpu).unwrap();
    for name in ["offline", "active", "entropy", "bald"] {
        let e = Ensemble::load(&models().join(name), cpu.clone()).unwrap();
        let m = e.manifest().unwrap();
        assert_eq!(m.digests.len(), m.files.len(), "{name}");
    }
    let s = ImageSegmenter::load(&models().join("segmenter"), cpu).unwrap();
    assert_eq!(s.manifest().unwrap().digests.len(), 1);
}

#[test]
fn a_flipped_bit_in_a_member_is_named() {
    let d = copy("offline", "bit");
    let p = d.join("member_3.safetensors");
    let mut b = std::fs::read(&p).unwrap();
    // A low mantissa bit of a weight in the middle: still a finite number,
    // so only the digest can tell.
    let k = b.len() / 2 / 4 * 4;
    b[k] ^= 1;
    std::fs::write(&p, &b).unwrap();
    let e = ensemble_err(&d);
    assert!(
        e.contains("member_3.safetensors") && e.contains("do not match the digest"),
        "{e}"
    );
    let d = copy("segmenter", "bit");
    let p = d.join("segmenter.safetensors");
    let mut b = std::fs::read(&p).unwrap();
    let k = b.len() - 4;
    b[k] ^= 1;
    std::fs::write(&p, &b).unwrap();
    let e = match ImageSegmenter::load(&d, backend_for(Device::Cpu).unwrap()) {
        Ok(_) => panic!("a changed segmenter accepted"),
        Err(e) => format!("{e:#}"),
    };
    assert!(
        e.contains("segmenter.safetensors") && e.contains("digest"),
        "{e}"
    );
    // Digests that do not fit the files are named too.
    let d = copy("offline", "digests");
    edit(&d, "ensemble.json", |v| {
        v["digests"] = serde_json::json!(["0123456789abcdef"])
    });
    let e = ensemble_err(&d);
    assert!(e.contains("`digests`"), "{e}");
    edit(&d, "ensemble.json", |v| {
        v["digests"] = serde_json::json!(vec!["x"; 4])
    });
    let e = ensemble_err(&d);
    assert!(e.contains("`digests[0]`"), "{e}");
}

#[test]
fn bad_manifests_are_named() {
    let d = copy("offline", "same");
    edit(&d, "ensemble.json", |v| {
        v["files"] = serde_json::json!(vec!["member_0.safetensors"; 4]);
    });
    let e = ensemble_err(&d);
    assert!(e.contains("files[1]") && e.contains("again"), "{e}");

    let d = copy("offline", "escape");
    edit(&d, "ensemble.json", |v| {
        v["files"][0] = serde_json::json!("../../../etc/passwd");
    });
    let e = ensemble_err(&d);
    assert!(e.contains("files[0]") && e.contains("relative"), "{e}");

    let d = copy("offline", "width");
    edit(&d, "ensemble.json", |v| {
        v["width"] = serde_json::json!(1e308)
    });
    let e = ensemble_err(&d);
    assert!(e.contains("`width`"), "{e}");

    let d = copy("offline", "segm");
    edit(&d, "ensemble.json", |v| {
        v["segm_channels"] = serde_json::json!(1_000_000_000u64)
    });
    let e = ensemble_err(&d);
    assert!(e.contains("`segm_channels`"), "{e}");

    let d = copy("segmenter", "two");
    edit(&d, "segmenter.json", |v| {
        v["members"] = serde_json::json!(2);
        v["files"] = serde_json::json!(["segmenter.safetensors", "segmenter2.safetensors"]);
    });
    let e = match ImageSegmenter::load(&d, backend_for(Device::Cpu).unwrap()) {
        Ok(_) => panic!("a two-member segmenter accepted"),
        Err(e) => format!("{e:#}"),
    };
    assert!(e.contains("expected 1 for a segmenter"), "{e}");
}

#[test]
fn nan_weights_are_refused_naming_the_file_and_tensor() {
    let d = copy_without_digests("offline", "nan");
    let p = d.join("member_2.safetensors");
    let mut b = std::fs::read(&p).unwrap();
    // The first tensor's first element (the data start after the header).
    let n = u64::from_le_bytes(b[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&b[8..8 + n]).unwrap();
    let (name, off) = header
        .as_object()
        .unwrap()
        .iter()
        .filter(|(k, _)| *k != "__metadata__")
        .map(|(k, v)| (k.clone(), v["data_offsets"][0].as_u64().unwrap() as usize))
        .min_by_key(|(_, o)| *o)
        .unwrap();
    b[8 + n + off..8 + n + off + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&p, &b).unwrap();
    let e = ensemble_err(&d);
    assert!(
        e.contains("member_2.safetensors") && e.contains(&name) && e.contains("non-finite"),
        "{e}"
    );
}

#[test]
fn a_bad_tensor_entry_is_named() {
    let d = copy_without_digests("offline", "entry");
    let p = d.join("member_1.safetensors");
    let b = std::fs::read(&p).unwrap();
    let n = u64::from_le_bytes(b[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&b[8..8 + n]).unwrap();
    let name = header
        .as_object()
        .unwrap()
        .keys()
        .find(|k| *k != "__metadata__")
        .unwrap()
        .clone();
    // A shape that no longer fits the tensor's bytes (same header length).
    let shape = header[&name]["shape"].as_array().unwrap().clone();
    let mut s = shape.clone();
    s[0] = serde_json::json!(s[0].as_u64().unwrap() * 2);
    header[&name]["shape"] = serde_json::Value::Array(s);
    let mut text = serde_json::to_vec(&header).unwrap();
    assert!(text.len() <= n);
    text.resize(n, b' ');
    let mut out = b[..8].to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&b[8 + n..]);
    std::fs::write(&p, &out).unwrap();
    let e = ensemble_err(&d);
    assert!(
        e.contains("member_1.safetensors") && e.contains(&format!("tensor `{name}`")),
        "{e}"
    );
}
