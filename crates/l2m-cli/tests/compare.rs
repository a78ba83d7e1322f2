//! `l2m compare A B --json FILE` against an independent recomputation from
//! the two record files: the pairing, the house count, the means, the
//! discordant counts and the exact sign test (binomial coefficients in
//! integers), and intervals that hold the difference.

#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::process::Command;

fn scratch() -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-cli-compare-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A record line; the measures follow from `(i, run)` by simple rules.
fn line(i: usize, run: u8) -> String {
    let success = match run {
        0 => !i.is_multiple_of(3),
        _ => i % 4 != 1,
    };
    let spl = if success {
        0.3 + 0.01 * ((i * 7 + run as usize * 5) % 40) as f64
    } else {
        0.0
    };
    format!(
        "{{\"id\":\"val_{i}\",\"scene\":\"val_{:03}\",\"category\":\"chair\",\"difficulty\":\"easy\",\"success\":{success},\"spl\":{spl},\"soft_spl\":{},\"dts\":{},\"d0\":5.0,\"path_length\":7.0,\"steps\":90,\"collisions\":0,\"stop_called\":true}}",
        i % 7,
        spl + 0.05,
        if success { 0.4 } else { 2.0 + 0.1 * i as f64 }
    )
}

fn choose(n: u64, k: u64) -> u128 {
    (0..k).fold(1u128, |c, i| c * u128::from(n - i) / u128::from(i + 1))
}

#[test]
fn compare_json_agrees_with_an_independent_recomputation() {
    let d = scratch();
    let (a, b) = (d.join("a.jsonl"), d.join("b"));
    std::fs::create_dir_all(&b).unwrap();
    // A holds episodes 0..60, B (a folder) 5..64 in another order: 55 pairs.
    let a_lines: Vec<String> = (0..60).map(|i| line(i, 0)).collect();
    let b_lines: Vec<String> = (5..64).rev().map(|i| line(i, 1)).collect();
    std::fs::write(&a, a_lines.join("\n") + "\n").unwrap();
    std::fs::write(b.join("episodes.jsonl"), b_lines.join("\n") + "\n").unwrap();
    let json = d.join("cmp.json");
    let o = Command::new(env!("CARGO_BIN_EXE_l2m"))
        .args(["compare"])
        .arg(&a)
        .arg(&b)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("| Success (%) |"), "{out}");
    let got: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();

    let parse = |l: &String| serde_json::from_str::<serde_json::Value>(l).unwrap();
    let ra: BTreeMap<String, serde_json::Value> = a_lines
        .iter()
        .map(parse)
        .map(|v| (v["id"].as_str().unwrap().to_string(), v))
        .collect();
    let rb: BTreeMap<String, serde_json::Value> = b_lines
        .iter()
        .map(parse)
        .map(|v| (v["id"].as_str().unwrap().to_string(), v))
        .collect();
    let ids: Vec<&String> = ra.keys().filter(|k| rb.contains_key(*k)).collect();
    let n = ids.len();
    assert_eq!(got["n"], n as u64);
    let houses: BTreeSet<&str> = ids
        .iter()
        .map(|k| ra[*k]["scene"].as_str().unwrap())
        .collect();
    assert_eq!(got["houses"], houses.len() as u64);
    let succ = |v: &serde_json::Value| v["success"].as_bool().unwrap();
    let a_only = ids
        .iter()
        .filter(|k| succ(&ra[**k]) && !succ(&rb[**k]))
        .count() as u64;
    let b_only = ids
        .iter()
        .filter(|k| !succ(&ra[**k]) && succ(&rb[**k]))
        .count() as u64;
    assert_eq!(got["success"]["a_only"], a_only);
    assert_eq!(got["success"]["b_only"], b_only);
    let (m, k) = (a_only + b_only, a_only.min(b_only));
    let tail: u128 = (0..=k).map(|i| choose(m, i)).sum();
    let p = (2.0 * tail as f64 / 2f64.powi(m as i32)).min(1.0);
    assert!((got["success"]["p"].as_f64().unwrap() - p).abs() < 1e-12);
    for (key, f) in [
        (
            "success",
            &(|v: &serde_json::Value| f64::from(u8::from(succ(v))))
                as &dyn Fn(&serde_json::Value) -> f64,
        ),
        ("spl", &|v: &serde_json::Value| v["spl"].as_f64().unwrap()),
        ("soft_spl", &|v: &serde_json::Value| {
            v["soft_spl"].as_f64().unwrap()
        }),
        ("dts", &|v: &serde_json::Value| v["dts"].as_f64().unwrap()),
    ] {
        let ma = ids.iter().map(|k| f(&ra[*k])).sum::<f64>() / n as f64;
        let mb = ids.iter().map(|k| f(&rb[*k])).sum::<f64>() / n as f64;
        let g = &got[key];
        assert!((g["a"].as_f64().unwrap() - ma).abs() < 1e-12, "{key}");
        assert!((g["b"].as_f64().unwrap() - mb).abs() < 1e-12, "{key}");
        assert!(
            (g["diff"].as_f64().unwrap() - (mb - ma)).abs() < 1e-12,
            "{key}"
        );
        let ci = [g["ci"][0].as_f64().unwrap(), g["ci"][1].as_f64().unwrap()];
        assert!(ci[0] <= mb - ma && mb - ma <= ci[1], "{key}: {ci:?}");
    }
    let unpaired: Vec<&str> = got["unpaired"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(unpaired.len(), 5 + 4);
    assert!(unpaired.contains(&"A: val_0") && unpaired.contains(&"B: val_63"));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_missing_run_is_named() {
    let o = Command::new(env!("CARGO_BIN_EXE_l2m"))
        .args(["compare", "/nonexistent/a", "/nonexistent/b"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("/nonexistent/a"), "{err}");
}
