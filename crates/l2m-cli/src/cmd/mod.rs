//! Subcommands.

pub mod classes;
pub mod collect;
pub mod demo;
pub mod episodes;
pub mod eval;
pub mod map_eval;
pub mod nn_conformance;
pub mod render;
pub mod scenes;
pub mod train;
