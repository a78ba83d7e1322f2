//! Subcommands.

pub mod classes;
