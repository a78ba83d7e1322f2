//! Where the default data sets live, and loading them (or reproducing them
//! from their seeds when the files are absent).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use l2m_world::Scene;
use l2m_world::episodes::{EpisodeConfig, EpisodeSet, generate_episodes};
use l2m_world::sets::{DEFAULT_WORLD, Split, World, world_scene_names, world_set};

/// Seed of the default episode sets.
pub const EPISODE_SEED: u64 = l2m_world::episodes::DEFAULT_EPISODE_SEED;

/// The `datasets/` folder: `$L2M_DATASETS`, or the workspace's own.
pub fn datasets_dir() -> PathBuf {
    match std::env::var_os("L2M_DATASETS") {
        Some(p) => PathBuf::from(p),
        None => {
            let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets");
            p.canonicalize().unwrap_or(p)
        }
    }
}

/// `datasets/scenes/<split>`.
pub fn default_scenes_dir(split: Split) -> PathBuf {
    datasets_dir().join("scenes").join(split.name())
}

/// `datasets/episodes/<split>.json.gz`.
pub fn default_episodes_path(split: Split) -> PathBuf {
    datasets_dir()
        .join("episodes")
        .join(format!("{}.json.gz", split.name()))
}

/// Parses `train` or `val`.
pub fn parse_world(s: &str) -> Result<World, String> {
    s.parse()
}

/// Parses `train` / `val`.
pub fn parse_split(s: &str) -> Result<Split, String> {
    Split::from_name(s).ok_or_else(|| format!("unknown split `{s}`: expected `train` or `val`"))
}

/// The scene file of `name` in `dir` (`.json.gz` or `.json`), if present.
pub fn scene_file(dir: &Path, name: &str) -> Option<PathBuf> {
    ["json.gz", "json"]
        .iter()
        .map(|ext| dir.join(format!("{name}.{ext}")))
        .find(|p| p.is_file())
}

/// Loads the default scene set of `split` from `dir` (default:
/// `datasets/scenes/<split>`); when the folder holds none of the set's files
/// the set is generated from its seeds instead. A folder with only some of
/// the files is an error, so a partial copy is never mistaken for the set.
pub fn load_scenes(split: Split, dir: Option<&Path>) -> Result<Vec<Scene>> {
    load_world_scenes(DEFAULT_WORLD, split, dir)
}

/// [`load_scenes`] for the set of `world` (its house count and, when the
/// folder is empty, its generator).
pub fn load_world_scenes(world: World, split: Split, dir: Option<&Path>) -> Result<Vec<Scene>> {
    // The default folders hold the default world; another world without a
    // folder is generated.
    if dir.is_none() && world != DEFAULT_WORLD {
        return Ok(world_set(world, split));
    }
    let explicit = dir.is_some();
    let dir = dir
        .map(Path::to_path_buf)
        .unwrap_or_else(|| default_scenes_dir(split));
    if explicit && !dir.is_dir() {
        bail!("--scenes {}: no such folder", dir.display());
    }
    let names = world_scene_names(world, split);
    let files: Vec<Option<PathBuf>> = names.iter().map(|n| scene_file(&dir, n)).collect();
    let found = files.iter().filter(|f| f.is_some()).count();
    if found == 0 {
        // Only the default folder falls back to the seeded set: a folder the
        // user named must hold the files.
        if explicit {
            bail!(
                "--scenes {}: none of the {} {} scene files ({}.json.gz ... {}.json.gz) is there",
                dir.display(),
                names.len(),
                split.name(),
                names.first().map(String::as_str).unwrap_or(""),
                names.last().map(String::as_str).unwrap_or("")
            );
        }
        return Ok(world_set(world, split));
    }
    if found != names.len() {
        let missing: Vec<&str> = names
            .iter()
            .zip(&files)
            .filter(|(_, f)| f.is_none())
            .map(|(n, _)| n.as_str())
            .collect();
        bail!(
            "{}: incomplete scene set: {} of {} files present; missing {}",
            dir.display(),
            found,
            names.len(),
            missing.join(", ")
        );
    }
    files
        .into_iter()
        .flatten()
        .map(|p| Scene::load(&p).with_context(|| format!("loading scene {}", p.display())))
        .collect()
}

/// The default episode configuration of a split: the validation set of the
/// issue (11 categories x 20), or `paper` for the paper-sized set.
pub fn episode_config(paper: bool) -> EpisodeConfig {
    if paper {
        EpisodeConfig::paper()
    } else {
        EpisodeConfig::for_world(DEFAULT_WORLD)
    }
}

/// Generates the default episodes of `split` over `scenes`.
pub fn generate_default_episodes(
    split: Split,
    scenes: &[Scene],
    paper: bool,
    seed: u64,
) -> Result<EpisodeSet> {
    let cfg = episode_config(paper);
    Ok(generate_episodes(scenes, split, &cfg, seed)?)
}

/// Loads an episode file, or (with `None`) the default episodes of `split`:
/// the committed file if present, otherwise generated from the seed.
pub fn load_episodes(split: Split, file: Option<&Path>) -> Result<EpisodeSet> {
    if let Some(f) = file {
        return EpisodeSet::load(f).with_context(|| format!("loading episodes {}", f.display()));
    }
    let p = default_episodes_path(split);
    if p.is_file() {
        return EpisodeSet::load(&p).with_context(|| format!("loading episodes {}", p.display()));
    }
    let scenes = load_scenes(split, None)?;
    generate_default_episodes(split, &scenes, false, EPISODE_SEED)
}

/// `datasets/models/small`: the bundled small-preset models.
pub fn models_dir() -> PathBuf {
    datasets_dir().join("models").join("small")
}

/// The bundled segmenter, `datasets/models/small/segmenter`.
pub fn default_segmenter_dir() -> PathBuf {
    models_dir().join("segmenter")
}

/// A bundled ensemble by name (`offline`, `active`, `entropy`, `bald`):
/// `datasets/models/small/<name>`.
pub fn bundled_ensemble_dir(name: &str) -> PathBuf {
    models_dir().join(name)
}

/// Checks that `dir` holds a model manifest `file`, with an error that says
/// how the bundled models are made.
pub fn require_model_dir(dir: &Path, file: &str, what: &str) -> Result<()> {
    let m = dir.join(file);
    if !m.is_file() {
        bail!(
            "{what}: {} not found; the bundled small models are made by `cargo xtask pipeline` \
             (see datasets/README.md), or pass a trained directory",
            m.display()
        );
    }
    Ok(())
}
