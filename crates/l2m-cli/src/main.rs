//! `l2m`: the command line of the l2m workspace, run by `cargo xtask`.
//!
//! One module per subcommand under `cmd/`; each argument struct is the
//! command object. This binary may depend on every l2m crate; libraries never
//! depend on it.

use clap::{Parser, Subcommand};

mod cmd;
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
    /// Print the class vocabularies.
    Classes(cmd::classes::Args),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Classes(a) => a.run(),
    }
}
