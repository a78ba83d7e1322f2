//! `l2m-world`: the simulator l2m owns, standing in for Habitat-Sim and
//! Matterport3D.
//!
//! It generates procedural multi-room houses whose furniture follows
//! room-conditional spatial priors ([`house`]), stores them as JSON scene
//! files of oriented boxes ([`scene`]), renders RGB, planar depth and
//! semantic labels by ray casting ([`render`]), moves a cylindrical agent
//! with collisions ([`agent`], [`env`]), builds the navigable grid and
//! geodesic distances ([`nav`]), cuts ground-truth top-down maps
//! ([`topdown`]), and generates ObjectNav episodes in habitat's JSON layout
//! ([`episodes`]). The default scene sets are in [`sets`].
//!
//! Dependency rule: depends on `l2m-core` and small format crates only (no
//! nn, map, policy or visualisation crate).

pub mod agent;
pub mod env;
pub mod episodes;
pub mod house;
pub mod nav;
pub mod noise;
pub mod render;
pub mod scene;
pub mod sets;
pub mod stats;
pub mod textio;
pub mod topdown;

pub use agent::{AgentConfig, CollisionWorld};
pub use env::SimEnv;
pub use episodes::{Episode, EpisodeConfig, EpisodeSet, EpisodeTask, generate_episodes};
pub use house::{HouseConfig, generate_house};
pub use nav::{NavGrid, SceneOracle};
pub use render::{RenderOptions, Renderer};
pub use scene::{Door, Instance, Room, RoomKind, Scene, SceneBuilder, SceneError, Solid};
pub use sets::Split;
pub use topdown::{TopDownConfig, TopDownMaps, topdown_maps};
