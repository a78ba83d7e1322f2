//! The agent's maps against the reference construction and the ground truth.

mod common;

use l2m_agent::{
    AgentError, LocalKind, MapAgentConfig, SemanticInput, SemanticMode, SemanticSource,
    SensorMapAgent, SensorProjection,
};
use l2m_core::classes::NUM_SEMANTIC;
use l2m_core::{Environment, GoalCategory, Pose2, SemanticClass};
use l2m_runner::Agent;
use l2m_world::topdown::{TopDownConfig, topdown_maps};

/// In the bedroom doorway, looking east at the bed.
fn doorway() -> Pose2 {
    Pose2::new(4.6, 2.0, 0.0)
}

#[test]
fn first_frame_lands_cell_for_cell_in_both_semantic_modes() {
    // At the first pose the map frame is the crop frame shifted by whole
    // cells: crop cell (r, c) is global cell (160 + r, 160 + c), and a Bayes
    // update of the uniform prior gives the observation normalised per cell
    // (after the reference's + 1e-12).
    let scene = common::two_rooms();
    let mut env = common::env(scene);
    let obs = env.reset(doorway()).unwrap();
    let camera = env.camera();
    let mut proj = SensorProjection::default();
    let frame = proj
        .frame(&SemanticInput {
            obs: &obs,
            camera: &camera,
            occupancy_input: None,
            step: 0,
        })
        .unwrap();
    let g = frame.grid.size;
    assert_eq!(g, 64);
    for mode in [SemanticMode::MultiView, SemanticMode::SingleView] {
        let cfg = MapAgentConfig {
            semantic_mode: mode,
            ..MapAgentConfig::frontier()
        };
        let mut agent = SensorMapAgent::new(cfg, camera, None).unwrap();
        agent.reset(&obs, GoalCategory::Bed, 3);
        agent.act(&obs);
        let layer = agent.semantic_layer().unwrap();
        let n = agent.map().unwrap().size();
        let (mut checked, mut informative) = (0, 0);
        for r in 0..g {
            for c in 0..g {
                let i = r * g + c;
                let obs_cell: Vec<f32> = (0..NUM_SEMANTIC)
                    .map(|k| frame.mean[k * g * g + i] + 1e-12)
                    .collect();
                let sum: f32 = obs_cell.iter().sum();
                let uniform = obs_cell.iter().all(|&v| v == obs_cell[0]);
                informative += usize::from(!uniform);
                for (k, &o) in obs_cell.iter().enumerate() {
                    let want = if uniform { 1.0 / 27.0 } else { o / sum };
                    let got = layer[k * n * n + (160 + r) * n + 160 + c];
                    assert!(
                        (got - want).abs() < 1e-5,
                        "{mode:?} class {k} cell ({r}, {c}): got {got}, want {want}"
                    );
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 27 * 64 * 64);
        assert!(informative > 200, "the view projects onto many cells");
    }
}

#[test]
fn multi_view_bed_cells_lie_on_the_ground_truth_bed() {
    // The whole chain (render, projection, registration, map frame) against
    // the top-down ground truth: after a sweep of the bedroom, cells the map
    // holds as bed with p >= 0.75 are bed cells of the true map (or touch one).
    let scene = common::two_rooms();
    let truth = topdown_maps(&scene, &TopDownConfig::default());
    let mut env = common::env(scene);
    let start = doorway();
    let obs = env.reset(start).unwrap();
    let cfg = MapAgentConfig {
        stop: None,
        ..MapAgentConfig::frontier()
    };
    let mut agent = SensorMapAgent::new(cfg, env.camera(), None).unwrap();
    agent.reset(&obs, GoalCategory::Bed, 3);
    agent.act(&obs);
    for a in [l2m_core::Action::TurnLeft; 3]
        .into_iter()
        .chain([l2m_core::Action::TurnRight; 6])
    {
        env.step(a).unwrap();
        let o = env.observe().unwrap();
        agent.act(&o);
    }
    let map = agent.map().unwrap();
    let n = map.size();
    let bed = SemanticClass::Bed.index();
    let layer = agent.semantic_layer().unwrap();
    let (mut hits, mut total) = (0, 0);
    for r in 0..n {
        for c in 0..n {
            if layer[bed * n * n + r * n + c] < 0.75 {
                continue;
            }
            total += 1;
            let near_bed = (-1i64..=1).any(|dr| {
                (-1i64..=1).any(|dc| {
                    let p = map.frame().cell_to_world(r as i64 + dr, c as i64 + dc);
                    truth.semantic_at(p) == Some(SemanticClass::Bed)
                })
            });
            hits += usize::from(near_bed);
        }
    }
    assert!(total > 50, "the bed is mapped ({total} cells)");
    assert!(
        hits as f32 >= 0.95 * total as f32,
        "{hits} of {total} bed cells lie on the true bed"
    );
    // And the cell the agent starts in is the map's (191, 191).
    assert_eq!(map.agent_cell(&start), Some((191, 191)));
}

#[test]
fn gt_path_without_an_oracle_is_a_config_error() {
    let cfg = MapAgentConfig {
        local: LocalKind::GtPath,
        ..MapAgentConfig::frontier()
    };
    let err = SensorMapAgent::new(cfg, common::camera(), None)
        .err()
        .expect("GtPath needs an oracle");
    assert!(
        matches!(err, AgentError::Config { field: "local", .. }),
        "{err}"
    );
    let bad = MapAgentConfig {
        replan_interval: 0,
        ..MapAgentConfig::frontier()
    };
    let err = SensorMapAgent::new(bad, common::camera(), None)
        .err()
        .expect("zero interval");
    assert!(err.to_string().contains("replan_interval"), "{err}");
}

#[test]
fn missing_semantic_sensor_is_counted_not_fatal() {
    let scene = common::two_rooms();
    let mut env = common::env(scene).with_semantic(false);
    let obs = env.reset(doorway()).unwrap();
    let mut agent = SensorMapAgent::new(MapAgentConfig::frontier(), env.camera(), None).unwrap();
    agent.reset(&obs, GoalCategory::Bed, 0);
    agent.act(&obs);
    let st = agent.stats();
    assert_eq!(st.errors, 1);
    assert!(
        st.first_error
            .as_deref()
            .unwrap()
            .contains("no semantic image"),
        "{st:?}"
    );
    // Depth was still registered.
    assert!(agent.map().unwrap().explored().iter().any(|&e| e));
}
