//! The committed default data sets in `datasets/` equal what their seeds
//! reproduce, so a fresh clone's files and `cargo xtask scenes/episodes`
//! agree.

use std::path::PathBuf;

use l2m_world::Scene;
use l2m_world::episodes::{DEFAULT_EPISODE_SEED, EpisodeConfig, EpisodeSet, generate_episodes};
use l2m_world::sets::{Split, default_scene_names, generate_scene};

fn datasets() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../datasets")
}

#[test]
fn committed_scenes_equal_their_seeds() {
    for split in Split::ALL {
        let names = default_scene_names(split);
        assert_eq!(names.len(), split.count());
        for (i, name) in names.iter().enumerate() {
            let path = datasets()
                .join("scenes")
                .join(split.name())
                .join(format!("{name}.json.gz"));
            let loaded = Scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(
                loaded,
                generate_scene(split, i),
                "{} differs from its seed",
                path.display()
            );
        }
    }
}

#[test]
fn committed_val_episodes_equal_their_seed() {
    let path = datasets().join("episodes/val.json.gz");
    let loaded = EpisodeSet::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let scenes: Vec<Scene> = (0..Split::Val.count())
        .map(|i| generate_scene(Split::Val, i))
        .collect();
    let generated = generate_episodes(
        &scenes,
        Split::Val,
        &EpisodeConfig::for_world(l2m_world::sets::DEFAULT_WORLD),
        DEFAULT_EPISODE_SEED,
    )
    .unwrap();
    let want = EpisodeConfig::for_world(l2m_world::sets::DEFAULT_WORLD);
    assert_eq!(loaded.episodes.len(), want.easy_total + want.hard_total);
    assert!(
        loaded == generated,
        "{} differs from `cargo xtask episodes --split val`",
        path.display()
    );
}
