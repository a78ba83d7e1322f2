//! `l2m-core`: the shared vocabulary of the l2m workspace.
//!
//! It owns the class tables (3 occupancy classes, the 27 semantic classes of the
//! reference, the 11 goal categories and the 9 map-metric classes), the one
//! coordinate convention ([`geometry`], [`grid`]), the camera model
//! ([`camera`]), images, observations and actions ([`obs`]), a seeded
//! deterministic random generator ([`rng`]), and the narrow traits
//! ([`traits`]) that join the other crates, with the per-step frame that
//! observers consume ([`frame`]).
//!
//! It also holds the workspace's one way to write a file atomically
//! ([`fsio`]) and its one stable hash ([`hash`]).
//!
//! Dependency rule: this crate depends only on `glam`, `serde`,
//! `thiserror` and `tempfile`. Every other l2m crate may depend on it; it depends on none.
//!
//! # Coordinate convention
//!
//! * **World frame** (scene files, poses, top-down maps): right-handed,
//!   metres, `x` east, `y` north, `z` up, the floor at `z = 0`. This is the
//!   reference's map frame (`x = -habitat_z`, `y = -habitat_x`,
//!   `z = habitat_y`), see [`geometry::habitat`].
//! * **Yaw** is counter-clockwise about `+z` from `+x`, wrapped to
//!   `(-pi, pi]`. At yaw 0 the agent faces `+x` and its left is `+y`;
//!   `TURN_LEFT` increases yaw.
//! * **Top-down grids** ([`grid::GridSpec`]): row 0 is the north edge (largest
//!   `y`), columns grow with `x`; cell `(row, col)` covers
//!   `x in [x0 + col*s, x0 + (col+1)*s)`, `y in (y1 - (row+1)*s, y1 - row*s]`.
//! * **Egocentric crops** ([`grid::EgoGrid`]): the agent sits at cell
//!   `((G-1)/2, (G-1)/2)` (integer division, `(31, 31)` for `G = 64`),
//!   looking toward row 0, its right toward increasing column. A point `f` m
//!   ahead and `r` m to the right falls in row `a + floor(-f/s)` and column
//!   `a + floor(r/s)` (the reference discretisation of §3.4).
//! * **Camera frame**: `X` right, `Y` up, `Z` backwards (the camera looks
//!   along `-Z`); depth is planar (`d = -Z`). See [`camera::CameraIntrinsics`].

pub mod camera;
pub mod classes;
pub mod frame;
pub mod fsio;
pub mod fuzz;
pub mod geometry;
pub mod grid;
pub mod hash;
pub mod image;
pub mod obs;
pub mod pool;
pub mod rng;
pub mod simd;
pub mod traits;

pub use camera::{CameraIntrinsics, Pinhole};
pub use classes::{GoalCategory, OccupancyClass, SemanticClass};
pub use frame::{EgoLayers, FrameSource, MapLayers, StepFrame};
pub use geometry::{Pose2, wrap_angle};
pub use grid::{EgoGrid, Grid, GridSpec, WindowedCrop};
pub use image::Image;
pub use obs::{Action, Observation, StepOutcome};
pub use rng::Rng;
pub use traits::{
    Agent, ArcOracle, BoxError, EnvError, Environment, MapPredictor, MemberProbs, ModelError,
    Oracle, Segmenter, SemanticFrame, SemanticInput, SemanticSource, SourceError,
    member_mean_variance,
};
