//! habitat-lab's own ObjectNav dataset code loads our episode files, and
//! every episode finds its goals and their view points.
//!
//! Runs `tests/load_with_habitat_lab.py` over the committed episode files
//! and a freshly written world-v2 file, with habitat-lab from PyPI installed
//! (`pip install --no-deps --target DIR`, as `cargo xtask test` does) in the
//! folder named by `L2M_HABITAT_LAB_DIR`. Without it the test says why it
//! was skipped; `L2M_REQUIRE_HABITAT_LAB=1` (as CI sets) makes that a
//! failure.

#![allow(clippy::unwrap_used)] // test code may unwrap

use std::path::{Path, PathBuf};
use std::process::Command;

use l2m_world::sets::{Split, World, generate_world_scene};
use l2m_world::{EpisodeConfig, generate_episodes};

fn habitat_dir() -> Result<PathBuf, String> {
    let dir = std::env::var_os("L2M_HABITAT_LAB_DIR")
        .map(PathBuf::from)
        .ok_or(
            "L2M_HABITAT_LAB_DIR is not set (cargo xtask test installs habitat-lab and sets it)",
        )?;
    if !dir
        .join("habitat/datasets/object_nav/object_nav_dataset.py")
        .is_file()
    {
        return Err(format!("{} holds no habitat-lab", dir.display()));
    }
    Ok(dir)
}

#[test]
fn habitat_lab_loads_our_episode_files() {
    let dir = match habitat_dir() {
        Ok(d) => d,
        Err(why) => {
            if std::env::var("L2M_REQUIRE_HABITAT_LAB").is_ok_and(|v| v == "1") {
                panic!("L2M_REQUIRE_HABITAT_LAB=1 but {why}");
            }
            eprintln!("SKIPPED habitat_lab_loads_our_episode_files: {why}");
            return;
        }
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/episodes");
    let scratch = std::env::temp_dir().join(format!("l2m-habitat-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    // A world-v2 file: three houses, every category (world v1's shorter
    // episode windows, which three houses can fill).
    let scenes: Vec<_> = (0..3)
        .map(|i| generate_world_scene(World::V2, Split::Val, i))
        .collect();
    let present: std::collections::BTreeSet<_> =
        scenes.iter().flat_map(|s| s.categories_present()).collect();
    let categories: Vec<_> = l2m_core::GoalCategory::ALL
        .into_iter()
        .filter(|c| present.contains(c))
        .collect();
    let cfg = EpisodeConfig {
        easy_total: 2 * categories.len(),
        hard_total: categories.len(),
        categories,
        ..EpisodeConfig::default()
    };
    let v2 = generate_episodes(&scenes, Split::Val, &cfg, 5).unwrap();
    let v2_path = scratch.join("v2.json.gz");
    v2.save(&v2_path).unwrap();
    let files = [
        root.join("val.json.gz"),
        root.join("train.json.gz"),
        v2_path,
    ];
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/load_with_habitat_lab.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(&dir)
        .args(&files)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "habitat-lab's loader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), files.len());
    for (l, f) in lines.iter().zip(&files) {
        let want = l2m_world::EpisodeSet::load(f).unwrap().episodes.len() as u64;
        assert_eq!(l["episodes"].as_u64(), Some(want), "{l}");
        assert_eq!(l["without_goals"].as_array().map(Vec::len), Some(0), "{l}");
        assert!(l["goals_per_episode"].as_f64().unwrap() >= 1.0, "{l}");
    }
    let _ = std::fs::remove_dir_all(&scratch);
}
