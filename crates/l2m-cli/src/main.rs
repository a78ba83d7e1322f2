//! `l2m`: the command line of the l2m workspace, run by `cargo xtask`.
//!
//! One module per subcommand under `cmd/`; each argument struct is the
//! command object. This binary may depend on every l2m crate; libraries never
//! depend on it.

use clap::{Parser, Subcommand};

mod cmd;
mod data;
mod draw;
mod imageio;
mod noise_args;
mod progress;

/// Learning to Map for active semantic goal navigation.
#[derive(Parser)]
#[command(name = "l2m", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The main job on the embedded defaults.
    Demo(cmd::demo::Args),
    /// Write a default scene set (train or val) as scene files.
    Scenes(cmd::scenes::Args),
    /// Generate ObjectNav episodes for a split.
    Episodes(cmd::episodes::Args),
    /// Render an episode's observations and top-down map.
    Render(cmd::render::Args),
    /// Run a PyTorch fixture through our kernels and compare.
    NnConformance(cmd::nn_conformance::Args),
    /// Print the class vocabularies.
    Classes(cmd::classes::Args),
    /// Run a classical ObjectNav baseline (random walk, frontier) over episodes.
    Eval(cmd::eval::Args),
    /// Paired comparison of two eval runs (sign test, cluster-bootstrap intervals).
    Compare(cmd::compare::Args),
    /// Join the shard folders of one eval run (eval --shard i/n) into one.
    Merge(cmd::merge::Args),
    /// Map a recorded robot run (ROS 2 bag or Foxglove MCAP) with the learned models.
    Map(cmd::map::Args),
    /// Map-quality evaluation of the projection baselines (Acc / IoU / F1).
    MapEval(cmd::map_eval::Args),
    /// Collect offline map-predictor training data (MCAP) along shortest paths.
    Collect(cmd::collect::Args),
    /// Train the image segmenter on a collected dataset.
    TrainSegmenter(cmd::train::SegmenterArgs),
    /// Train ensemble members of the map predictor (`--member k` or all).
    Train(cmd::train::Args),
    /// Fine-tune the members of an offline ensemble on active data.
    Finetune(cmd::train::FinetuneArgs),
    /// Collect active-training data with the offline ensemble (variance, entropy, BALD).
    CollectActive(cmd::collect_active::Args),
    /// The small preset's whole learning pipeline (reproduces datasets/models/small).
    Pipeline(cmd::pipeline::Args),
    /// Pixel metrics of an image segmenter on a collected dataset.
    SegEval(cmd::seg_eval::Args),
    /// Regenerate the paper's result tables on our benchmark (docs/results.md).
    Tables(cmd::tables::Args),
    /// Turn an episode recording (eval --record) into a rerun recording or PNG strips.
    Replay(cmd::viz::ReplayArgs),
    /// Statistics of a scene set beside WORLD.md's targets.
    WorldStats(cmd::world_stats::Args),
}

fn main() -> anyhow::Result<()> {
    // glibc's allocator settings for training, set before rayon's pool
    // starts so that its workers share one arena (l2m_nn::cpu::alloc).
    l2m_nn::cpu::alloc::retain_freed_memory();
    match Cli::parse().command {
        Command::Demo(a) => a.run(),
        Command::Scenes(a) => a.run(),
        Command::Episodes(a) => a.run(),
        Command::Render(a) => a.run(),
        Command::NnConformance(a) => a.run(),
        Command::Classes(a) => a.run(),
        Command::Eval(a) => a.run(),
        Command::Compare(a) => a.run(),
        Command::Map(a) => a.run(),
        Command::MapEval(a) => a.run(),
        Command::Merge(a) => a.run(),
        Command::Collect(a) => a.run(),
        Command::TrainSegmenter(a) => a.run(),
        Command::Train(a) => a.run(),
        Command::Finetune(a) => a.run(),
        Command::CollectActive(a) => a.run(),
        Command::Pipeline(a) => a.run(),
        Command::Tables(a) => a.run(),
        Command::SegEval(a) => a.run(),
        Command::Replay(a) => a.run(),
        Command::WorldStats(a) => a.run(),
    }
}
