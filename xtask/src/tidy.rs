//! Repository invariants, checked from `cargo test` (rust-analyzer's tidy
//! idea): dependency rules between crates, crate docs, and no stubs.

#![cfg(test)]

use std::fs;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// Every crate folder under `crates/`.
fn crates() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = fs::read_dir(root().join("crates"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("Cargo.toml").is_file())
        .collect();
    v.sort();
    v
}

/// The names in a manifest's `[dependencies]` table (not dev-dependencies).
fn normal_deps(manifest: &str) -> Vec<String> {
    let mut deps = Vec::new();
    let mut inside = false;
    for line in manifest.lines() {
        let l = line.trim();
        if l.starts_with('[') {
            inside = l == "[dependencies]";
            continue;
        }
        if inside
            && !l.starts_with('#')
            && let Some((name, _)) = l.split_once('=')
        {
            deps.push(name.trim().trim_end_matches(".workspace").to_string());
        }
    }
    deps
}

fn deps_of(name: &str) -> Vec<String> {
    normal_deps(&fs::read_to_string(root().join("crates").join(name).join("Cargo.toml")).unwrap())
}

#[test]
fn core_depends_only_on_small_crates() {
    for d in deps_of("l2m-core") {
        assert!(
            [
                "glam",
                "serde",
                "thiserror",
                "tempfile",
                "rand_core",
                "rand_xoshiro"
            ]
            .contains(&d.as_str()),
            "l2m-core must not depend on {d}"
        );
    }
}

#[test]
fn heavy_dependencies_stay_in_their_crates() {
    for c in crates() {
        let name = c.file_name().unwrap().to_str().unwrap().to_string();
        let deps = deps_of(&name);
        if deps.iter().any(|d| d == "wgpu") {
            assert_eq!(
                name, "l2m-nn",
                "{name} must not depend on wgpu (only l2m-nn does)"
            );
        }
        for heavy in ["rerun", "re_sdk", "re_sdk_types"] {
            if deps.iter().any(|d| d == heavy) {
                assert_eq!(
                    name, "l2m-viz",
                    "{name} must not depend on {heavy} (only l2m-viz does)"
                );
            }
        }
    }
}

/// The resolved graph of `cargo metadata` (all features on): for each
/// package name, the names of its normal (non-dev, non-build) dependencies.
fn resolved_normal_graph() -> std::collections::BTreeMap<String, Vec<String>> {
    use serde_json::Value;
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .current_dir(root())
        .args(["metadata", "--format-version", "1", "--all-features"])
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata gives JSON");
    let name_of: std::collections::BTreeMap<&str, &str> = meta["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .map(|p| (p["id"].as_str().unwrap(), p["name"].as_str().unwrap()))
        .collect();
    let mut graph = std::collections::BTreeMap::new();
    for node in meta["resolve"]["nodes"].as_array().expect("resolve.nodes") {
        let id = node["id"].as_str().unwrap();
        let deps: Vec<String> = node["deps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|k| k["kind"].is_null())
            })
            .map(|d| name_of[d["pkg"].as_str().unwrap()].to_string())
            .collect();
        graph
            .entry(name_of[id].to_string())
            .or_insert_with(Vec::new)
            .extend(deps);
    }
    graph
}

/// Every package `name` reaches through normal dependencies.
fn reachable(graph: &std::collections::BTreeMap<String, Vec<String>>, name: &str) -> Vec<String> {
    let mut seen = std::collections::BTreeSet::new();
    let mut todo = vec![name.to_string()];
    while let Some(n) = todo.pop() {
        for d in graph.get(&n).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen.into_iter().collect()
}

/// The transitive rules of the design: a robot that uses only the
/// sensor-projection map (`l2m-agent`) builds no neural network, GPU or
/// recording stack; the visualiser builds no neural network or GPU stack;
/// wgpu is reached only through `l2m-nn`, rerun only through `l2m-viz`.
#[test]
fn transitive_dependencies_match_the_roles() {
    let graph = resolved_normal_graph();
    let forbidden = [
        (
            "l2m-agent",
            &[
                "faer",
                "wgpu",
                "mcap",
                "l2m-nn",
                "l2m-ensemble",
                "l2m-record",
                "re_sdk",
            ][..],
        ),
        (
            "l2m-viz",
            &["faer", "wgpu", "l2m-nn", "l2m-ensemble", "l2m-agent"][..],
        ),
        ("l2m-core", &["faer", "wgpu", "mcap", "re_sdk"][..]),
        ("l2m-map", &["faer", "wgpu", "mcap", "re_sdk"][..]),
        ("l2m-policy", &["faer", "wgpu", "mcap", "re_sdk"][..]),
        ("l2m-projection", &["faer", "wgpu", "mcap", "re_sdk"][..]),
        ("l2m-runner", &["faer", "wgpu", "mcap", "re_sdk"][..]),
        ("l2m-ensemble", &["re_sdk", "l2m-world"][..]),
    ];
    for (krate, bad) in forbidden {
        assert!(
            graph.contains_key(krate),
            "{krate} is not in the workspace graph"
        );
        let reach = reachable(&graph, krate);
        for b in bad {
            assert!(
                !reach.iter().any(|r| r == b),
                "{krate} reaches {b} through its normal dependencies (`cargo tree -p {krate} -e normal -i {b}` shows how)"
            );
        }
    }
    // Which of our crates depend on the heavy stacks directly.
    for (heavy, owner) in [
        ("wgpu", "l2m-nn"),
        ("re_sdk", "l2m-viz"),
        ("re_sdk_types", "l2m-viz"),
    ] {
        let direct: Vec<&String> = graph
            .iter()
            .filter(|(n, deps)| n.starts_with("l2m-") && deps.iter().any(|d| d == heavy))
            .map(|(n, _)| n)
            .collect();
        assert_eq!(direct, [owner], "only {owner} may depend on {heavy}");
    }
}

#[test]
fn nn_depends_on_no_other_l2m_crate() {
    let l2m: Vec<String> = deps_of("l2m-nn")
        .into_iter()
        .filter(|d| d.starts_with("l2m-"))
        .collect();
    assert!(l2m.is_empty(), "l2m-nn must not depend on {l2m:?}");
}

#[test]
fn agent_and_learning_crates_do_not_depend_on_the_simulator() {
    for name in [
        "l2m-agent",
        "l2m-ensemble",
        "l2m-map",
        "l2m-policy",
        "l2m-projection",
        "l2m-runner",
    ] {
        if root().join("crates").join(name).is_dir() {
            assert!(
                !deps_of(name).iter().any(|d| d == "l2m-world"),
                "{name} must not depend on l2m-world"
            );
        }
    }
}

#[test]
fn every_crate_opens_with_a_doc_paragraph() {
    for c in crates() {
        let lib = c.join("src/lib.rs");
        let main = c.join("src/main.rs");
        let f = if lib.is_file() { lib } else { main };
        let text = fs::read_to_string(&f).unwrap();
        assert!(
            text.trim_start().starts_with("//!"),
            "{} must open with a `//!` paragraph",
            f.display()
        );
    }
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_stubs_left() {
    let mut files = Vec::new();
    rust_files(&root().join("crates"), &mut files);
    let todo = ["todo", "!("].concat();
    let unimpl = ["unimplemented", "!("].concat();
    for f in files {
        let text = fs::read_to_string(&f).unwrap();
        for (i, line) in text.lines().enumerate() {
            assert!(
                !line.contains(&todo) && !line.contains(&unimpl),
                "{}:{}: stub left: {}",
                f.display(),
                i + 1,
                line.trim()
            );
        }
    }
}
