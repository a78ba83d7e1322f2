//! The default train and validation scene sets.
//!
//! Each [`World`] has two disjoint sets of procedural houses: world v1 the
//! Matterport3D split sizes (56 training houses `train_000` ... `train_055`
//! and 11 validation houses `val_000` ... `val_010`), world v2 200 and 40.
//! The default sets are those of [`DEFAULT_WORLD`], world v2. House `i` of a split is
//! its world's generator ([`generate_house`] or
//! [`crate::house::v2::generate_house_v2`]) at `(name, seed,
//! &HouseConfig::default())` with
//! `seed = Rng::derive(master, i).next_u64()`, where `master` is
//! [`TRAIN_MASTER_SEED`] or [`VAL_MASTER_SEED`]; so every house can be
//! reproduced from its split and index alone, and the two splits draw from
//! unrelated seed streams (a test checks that no seed is shared).

use l2m_core::Rng;
use serde::{Deserialize, Serialize};

use crate::house::{HouseConfig, generate_house};
use crate::scene::Scene;

/// Master seed of the training split (ASCII `"L2M_TRAI"`).
pub const TRAIN_MASTER_SEED: u64 = 0x4C32_4D5F_5452_4149;
/// Master seed of the validation split (ASCII `"L2M_VAL_"`).
pub const VAL_MASTER_SEED: u64 = 0x4C32_4D5F_5641_4C5F;
/// Number of training houses (MP3D: 56).
pub const TRAIN_SCENES: usize = 56;
/// Number of validation houses (MP3D: 11).
pub const VAL_SCENES: usize = 11;

/// A dataset split.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Training houses.
    Train,
    /// Validation houses.
    Val,
}

impl Split {
    /// Both splits.
    pub const ALL: [Split; 2] = [Split::Train, Split::Val];

    /// `"train"` or `"val"` (the scene-name prefix).
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
        }
    }

    /// The split with this name (`"train"` or `"val"`).
    pub fn from_name(name: &str) -> Option<Split> {
        Split::ALL.into_iter().find(|s| s.name() == name)
    }

    /// Number of houses in the default set (of [`DEFAULT_WORLD`]).
    pub fn count(self) -> usize {
        DEFAULT_WORLD.count(self)
    }

    /// The split's master seed.
    pub fn master_seed(self) -> u64 {
        match self {
            Split::Train => TRAIN_MASTER_SEED,
            Split::Val => VAL_MASTER_SEED,
        }
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Split::from_name(s).ok_or_else(|| format!("unknown split `{s}`, expected `train` or `val`"))
    }
}

/// A version of the procedural world (`docs/world.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum World {
    /// The first world: rectangular rooms, fixed recipes, colour per class
    /// (56 training and 11 validation houses).
    V1,
    /// World v2: grid floor plans, probabilistic furnishing, a material
    /// library and lighting (200 training and 40 validation houses).
    V2,
}

/// The world the default sets and bundled models come from.
pub const DEFAULT_WORLD: World = World::V2;

impl World {
    /// Both worlds.
    pub const ALL: [World; 2] = [World::V1, World::V2];

    /// `"v1"` or `"v2"`.
    pub fn name(self) -> &'static str {
        match self {
            World::V1 => "v1",
            World::V2 => "v2",
        }
    }

    /// Houses in the set of `split`.
    pub fn count(self, split: Split) -> usize {
        match (self, split) {
            (World::V1, Split::Train) => TRAIN_SCENES,
            (World::V1, Split::Val) => VAL_SCENES,
            (World::V2, Split::Train) => 200,
            (World::V2, Split::Val) => 40,
        }
    }
}

impl std::fmt::Display for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for World {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        World::ALL
            .into_iter()
            .find(|w| w.name() == s)
            .ok_or_else(|| format!("unknown world `{s}`, expected `v1` or `v2`"))
    }
}

/// House `index` of `split` in `world`. Both worlds use the same seed per
/// house ([`scene_seed`]) and the same names; the splits of a world differ
/// only in their seeds.
pub fn generate_world_scene(world: World, split: Split, index: usize) -> Scene {
    let (name, seed) = (scene_name(split, index), scene_seed(split, index));
    match world {
        World::V1 => generate_house(&name, seed, &HouseConfig::default()),
        World::V2 => crate::house::v2::generate_house_v2(&name, seed, &HouseConfig::default()),
    }
}

/// The whole set of `split` in `world`, in index order.
pub fn world_set(world: World, split: Split) -> Vec<Scene> {
    (0..world.count(split))
        .map(|i| generate_world_scene(world, split, i))
        .collect()
}

/// The names of the set of `split` in `world`, in index order.
pub fn world_scene_names(world: World, split: Split) -> Vec<String> {
    (0..world.count(split))
        .map(|i| scene_name(split, i))
        .collect()
}

/// The seed of house `index` of `split`.
pub fn scene_seed(split: Split, index: usize) -> u64 {
    Rng::derive(split.master_seed(), index as u64).next_u64()
}

/// The name of house `index` of `split`, e.g. `val_003`.
pub fn scene_name(split: Split, index: usize) -> String {
    format!("{}_{index:03}", split.name())
}

/// Parses a default scene name (`train_017`, `val_003`) into its split and
/// index; `None` for other names or indices outside the default set.
pub fn parse_scene_name(name: &str) -> Option<(Split, usize)> {
    let (prefix, num) = name.rsplit_once('_')?;
    let split = Split::from_name(prefix)?;
    if num.len() != 3 || !num.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let index: usize = num.parse().ok()?;
    (index < split.count()).then_some((split, index))
}

/// The names of the default set of `split`, in index order.
pub fn default_scene_names(split: Split) -> Vec<String> {
    (0..split.count()).map(|i| scene_name(split, i)).collect()
}

/// House `index` of `split` (indices past the default set size give further
/// houses of the same stream, not part of the default set).
pub fn generate_scene(split: Split, index: usize) -> Scene {
    generate_world_scene(DEFAULT_WORLD, split, index)
}

/// The whole default set of `split`, in index order.
pub fn default_set(split: Split) -> Vec<Scene> {
    world_set(DEFAULT_WORLD, split)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn names_and_counts() {
        assert_eq!(world_scene_names(World::V1, Split::Train).len(), 56);
        assert_eq!(world_scene_names(World::V1, Split::Val).len(), 11);
        assert_eq!(world_scene_names(World::V2, Split::Train).len(), 200);
        let val = world_scene_names(World::V2, Split::Val);
        assert_eq!(val.len(), 40);
        assert_eq!(val[0], "val_000");
        assert_eq!(val[39], "val_039");
        assert_eq!(DEFAULT_WORLD, World::V2);
        assert_eq!(default_scene_names(Split::Val), val);
        assert_eq!(default_scene_names(Split::Train)[199], "train_199");
        assert_eq!(parse_scene_name("val_003"), Some((Split::Val, 3)));
        assert_eq!(parse_scene_name("train_199"), Some((Split::Train, 199)));
        assert_eq!(parse_scene_name("val_040"), None);
        assert_eq!(parse_scene_name("train_200"), None);
        assert_eq!(parse_scene_name("val_3"), None);
        assert_eq!(parse_scene_name("test_000"), None);
        assert_eq!("val".parse::<Split>(), Ok(Split::Val));
        assert!("valid".parse::<Split>().is_err());
    }

    #[test]
    fn seeds_are_distinct_within_and_across_splits() {
        let mut seen = HashSet::new();
        for split in Split::ALL {
            for i in 0..split.count() {
                assert!(
                    seen.insert(scene_seed(split, i)),
                    "{split} {i} repeats a seed"
                );
            }
        }
        assert_eq!(seen.len(), 240);
        // The derivation is the documented one.
        assert_eq!(
            scene_seed(Split::Val, 4),
            Rng::derive(0x4C32_4D5F_5641_4C5F, 4).next_u64()
        );
    }
}
