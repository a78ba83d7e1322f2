//! End-to-end episodes of the sensor-map agent in the simulator.

mod common;

use std::sync::Arc;

use l2m_agent::{ArcOracle, MapAgentConfig, SemanticMode, SensorMapAgent, SharedOracle};
use l2m_core::{Environment, Oracle, Pose2};
use l2m_runner::{EpisodeParts, RunConfig, run_episode, run_episodes};

#[test]
fn frontier_agent_with_the_sensor_map_finds_the_bed() {
    let scene = common::two_rooms();
    let oracle = common::oracle(&scene);
    let start = common::start();
    let d0 = oracle
        .distance_to_goal(start.position())
        .expect("reachable");
    assert!(d0 > 3.0, "the bed is well out of reach at the start: {d0}");
    let mut env = common::env(scene);
    let mut agent =
        SensorMapAgent::new(MapAgentConfig::frontier(), env.camera(), None).expect("valid config");
    let spec = common::spec("bed", start, d0);
    let rec = run_episode(
        &mut env,
        oracle.as_ref(),
        &mut agent,
        &spec,
        &RunConfig::default(),
    )
    .expect("episode runs");
    let stats = agent.stats();
    assert_eq!(stats.errors, 0, "{:?}", stats.first_error);
    assert!(rec.stop_called && stats.stopped_by_rule, "{rec:?}");
    assert!(rec.success, "{rec:?} {stats:?}");
    assert!(rec.dts <= 0.1, "{rec:?}");
    // It had to leave the living room through the door: the path is at least
    // the geodesic distance, and SPL is consistent with it.
    assert!(rec.path_length >= d0 as f64 - 0.3, "{rec:?}");
    assert!(rec.spl > 0.0 && rec.spl <= 1.0, "{rec:?}");
    assert!(rec.steps < 500, "{rec:?}");
}

#[test]
fn serial_and_parallel_runs_agree() {
    let scene = common::two_rooms();
    let starts = [
        Pose2::new(1.5, 2.0, std::f32::consts::PI),
        Pose2::new(1.0, 1.0, 0.0),
        Pose2::new(2.5, 3.2, -1.0),
    ];
    let base = common::oracle(&scene);
    let specs: Vec<_> = starts
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let d0 = base.distance_to_goal(s.position()).expect("reachable");
            common::spec(&format!("ep{i}"), *s, d0)
        })
        .collect();
    let cfg = RunConfig {
        max_steps: 40,
        seed: 11,
        ..RunConfig::default()
    };
    let build = |spec: &l2m_runner::EpisodeSpec| {
        let _ = spec;
        let oracle: ArcOracle = base.clone();
        let env = common::env(scene.clone());
        let mut agent_cfg = MapAgentConfig::frontier();
        // Random walk goals exercise the seeded randomness.
        if spec.id == "ep1" {
            agent_cfg = MapAgentConfig::random_walk();
        }
        let agent = SensorMapAgent::new(agent_cfg, env.camera(), None).map_err(|e| {
            l2m_runner::RunError::Setup {
                id: spec.id.clone(),
                message: e.to_string(),
            }
        })?;
        Ok(EpisodeParts {
            env: Box::new(env),
            oracle: Box::new(SharedOracle(oracle)),
            agent: Box::new(agent),
        })
    };
    let serial: Vec<_> = run_episodes(&specs, &cfg, 1, build, |_, _, _| {})
        .into_iter()
        .map(|r| r.expect("episode runs"))
        .collect();
    let parallel: Vec<_> = run_episodes(&specs, &cfg, 3, build, |_, _, _| {})
        .into_iter()
        .map(|r| r.expect("episode runs"))
        .collect();
    assert_eq!(serial, parallel);
    assert_eq!(serial.len(), 3);
    // The episodes moved (not trivially equal).
    assert!(serial.iter().all(|r| r.path_length > 0.0), "{serial:?}");
    let _ = Arc::strong_count(&base);
}

#[test]
fn single_view_forgets_what_left_the_view_and_multi_view_keeps_it() {
    let scene = common::two_rooms();
    // In the bedroom doorway, looking east at the bed.
    let start = Pose2::new(4.6, 2.0, 0.0);
    let bed = l2m_core::SemanticClass::Bed.index();
    let mut max_bed = Vec::new();
    for mode in [SemanticMode::MultiView, SemanticMode::SingleView] {
        let mut env = common::env(scene.clone());
        let cfg = MapAgentConfig {
            semantic_mode: mode,
            stop: None,
            ..MapAgentConfig::frontier()
        };
        let mut agent = SensorMapAgent::new(cfg, env.camera(), None).unwrap();
        let obs = env.reset(start).unwrap();
        l2m_runner::Agent::reset(&mut agent, &obs, l2m_core::GoalCategory::Bed, 1);
        l2m_runner::Agent::act(&mut agent, &obs);
        let n = agent.map().unwrap().plane();
        let seen = agent.semantic_layer().unwrap()[bed * n..(bed + 1) * n]
            .iter()
            .fold(0f32, |a, &b| a.max(b));
        assert!(
            seen > 0.9,
            "{mode:?}: the bed is projected at the first step ({seen})"
        );
        // Turn around (18 x 10 degrees) and integrate the new views.
        for _ in 0..18 {
            env.step(l2m_core::Action::TurnLeft).unwrap();
            let o = env.observe().unwrap();
            // The agent acts (and integrates); its action is ignored here.
            l2m_runner::Agent::act(&mut agent, &o);
        }
        let after = agent.semantic_layer().unwrap()[bed * n..(bed + 1) * n]
            .iter()
            .fold(0f32, |a, &b| a.max(b));
        max_bed.push(after);
    }
    assert!(max_bed[0] > 0.9, "multi-view keeps the bed: {}", max_bed[0]);
    assert!(max_bed[1] < 0.2, "single view forgets it: {}", max_bed[1]);
}
