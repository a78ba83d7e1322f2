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
    /// Print the class vocabularies.
    Classes(cmd::classes::Args),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Demo(a) => a.run(),
        Command::Scenes(a) => a.run(),
        Command::Episodes(a) => a.run(),
        Command::Render(a) => a.run(),
        Command::Classes(a) => a.run(),
    }
}
