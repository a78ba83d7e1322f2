//! Subcommands.

pub mod classes;
pub mod demo;
pub mod episodes;
pub mod render;
pub mod scenes;
