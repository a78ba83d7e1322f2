//! A hand-built two-room house with one bed, its oracle and simulator.
#![allow(dead_code)]

use std::f32::consts::{FRAC_PI_2, PI};
use std::sync::Arc;

use glam::Vec2;
use l2m_core::{CameraIntrinsics, GoalCategory, Pose2, SemanticClass};
use l2m_runner::EpisodeSpec;
use l2m_world::agent::{AgentConfig, Footprint};
use l2m_world::env::SimEnv;
use l2m_world::nav::{NavGrid, SceneOracle};
use l2m_world::{RoomKind, Scene, scene::SceneBuilder};

/// Living room `[0, 4] x [0, 4]`, bedroom `[4.1, 8] x [0, 4]`, a 0.9 m door
/// in the wall between them at `y = 2`, a bed against the bedroom's east
/// wall.
pub fn two_rooms() -> Scene {
    let mut b = SceneBuilder::new("two_rooms")
        .room(RoomKind::LivingRoom, [0.0, 0.0], [4.0, 4.0])
        .room(RoomKind::Bedroom, [4.1, 0.0], [8.0, 4.0]);
    b.add_door([0, 1], [4.05, 2.0], 0.9, 0.1, FRAC_PI_2);
    b.walls(0.1)
        .solid(SemanticClass::Bed, [7.1, 2.0, 0.3], [0.9, 0.7, 0.3], 0.0)
        .build()
}

/// The agent starts in the living room facing west, away from the door.
pub fn start() -> Pose2 {
    Pose2::new(1.5, 2.0, PI)
}

/// A smaller camera than the reference (same field of view and height) so
/// the tests render fast.
pub fn camera() -> CameraIntrinsics {
    AgentConfig::default().camera().with_size(128, 128)
}

/// Navigable points within 1 m of the bed (the goal view points).
pub fn view_points(scene: &Scene, nav: &NavGrid) -> Vec<Vec2> {
    let beds: Vec<Footprint> = scene
        .solids
        .iter()
        .filter(|s| s.class == SemanticClass::Bed)
        .map(Footprint::of_solid)
        .collect();
    nav.navigable_cells()
        .map(|c| nav.cell_center(c))
        .filter(|&p| beds.iter().any(|f| f.distance(p) <= 1.0))
        .collect()
}

/// The oracle of the bed episode.
pub fn oracle(scene: &Scene) -> Arc<SceneOracle> {
    let cfg = AgentConfig::default();
    let nav = NavGrid::build(scene, &cfg, 0.05);
    let goals = view_points(scene, &nav);
    assert!(!goals.is_empty(), "the bed has view points");
    Arc::new(SceneOracle::new(nav, goals, &cfg))
}

/// The simulator with the semantic sensor on, one render thread.
pub fn env(scene: Scene) -> SimEnv {
    let mut env = SimEnv::new(scene, camera(), AgentConfig::default()).with_semantic(true);
    env.set_render_threads(1);
    env
}

/// The bed episode from `start`.
pub fn spec(id: &str, start: Pose2, geodesic: f32) -> EpisodeSpec {
    EpisodeSpec {
        id: id.to_string(),
        scene: "two_rooms".into(),
        category: GoalCategory::Bed,
        difficulty: "easy".into(),
        start,
        geodesic_distance: geodesic,
    }
}
