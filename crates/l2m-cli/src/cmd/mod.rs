//! Subcommands.

pub mod classes;
pub mod collect;
pub mod collect_active;
pub mod compare;
pub mod demo;
pub mod episodes;
pub mod eval;
pub mod map;
pub mod map_eval;
pub mod merge;
pub mod nn_conformance;
pub mod pipeline;
pub mod render;
pub mod scenes;
pub mod seg_eval;
pub mod tables;
pub mod train;
pub mod viz;
pub mod world_stats;
