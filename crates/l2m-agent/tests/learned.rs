//! The learned pipeline in the agent: segmenter + ensemble as the semantic
//! source, L2M's uncertainty goals and the active-training destinations.
//! The models are randomly initialised (the checks are about the plumbing,
//! shapes and the decisions recomputed from the agent's own maps).

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;

use std::sync::Arc;

use l2m_active::Objective;
use l2m_agent::{ActiveGoalConfig, GoalKind, MapAgentConfig, SensorMapAgent};
use l2m_core::classes::NUM_SEMANTIC;
use l2m_core::{Environment, FrameSource, GoalCategory};
use l2m_ensemble::models::{predictor_config, segmenter_config};
use l2m_ensemble::{Ensemble, ImageSegmenter, LearnedSource};
use l2m_nn::Backend;
use l2m_nn::cpu::CpuBackend;
use l2m_nn::model::Model;
use l2m_policy::{Strategy, UncertaintyGoalConfig};
use l2m_runner::Agent;

const WIDTH: f64 = 0.0625;

fn source(members: usize) -> LearnedSource {
    let cpu: Arc<dyn Backend> = Arc::new(CpuBackend::new());
    let seg =
        ImageSegmenter::new(Model::new(segmenter_config(WIDTH), 7, cpu.clone()).unwrap()).unwrap();
    let ens = Ensemble::new(
        (0..members)
            .map(|k| Model::new(predictor_config(WIDTH), 100 + k as u64, cpu.clone()).unwrap())
            .collect(),
    )
    .unwrap();
    LearnedSource::new(seg, ens, "test-ensemble")
}

/// L2M with UpperBound goals on `source`'s map, without a stop rule.
fn upper_bound_agent(
    camera: l2m_core::CameraIntrinsics,
    source: LearnedSource,
) -> SensorMapAgent<'static> {
    let cfg = MapAgentConfig {
        goal: GoalKind::Uncertainty(UncertaintyGoalConfig::for_strategy(Strategy::UpperBound)),
        stop: None,
        ..MapAgentConfig::default()
    };
    SensorMapAgent::with_source(cfg, camera, None, Box::new(source)).unwrap()
}

#[test]
fn learned_source_fills_the_maps_and_the_snapshot() {
    let mut env = common::env(common::two_rooms());
    let camera = env.camera();
    let mut agent = upper_bound_agent(camera, source(3));
    let mut obs = env.reset(common::start()).unwrap();
    agent.reset(&obs, GoalCategory::Bed, 1);
    for _ in 0..3 {
        let a = agent.act(&obs);
        let out = env.step(a).unwrap();
        agent.notify(&out);
        obs = env.observe().unwrap();
    }
    let stats = agent.stats();
    assert_eq!(stats.errors, 0, "{:?}", stats.first_error);
    let snap = agent.step_frame().unwrap();
    assert_eq!(snap.step, 2);
    let o = snap
        .ego
        .clone()
        .expect("the learned source's outputs are kept");
    let g = o.grid.size;
    assert_eq!(o.occupancy_input.unwrap().len(), 3 * g * g);
    assert_eq!(o.predicted_occupancy.unwrap().len(), 3 * g * g);
    assert_eq!(o.semantic_mean.len(), NUM_SEMANTIC * g * g);
    let seg = o.segmentation.unwrap();
    assert_eq!((seg.width, seg.height), (128, 128));
    // Three members disagree somewhere, so V has registered something.
    let v = snap.map.uncertainty.expect("an ensemble gives V");
    assert!(
        v.iter().any(|&x| x > 0.0),
        "the ensemble variance reached V"
    );
    // The ensemble mean is a distribution per cell.
    for cell in [0, g * g / 2 + g / 2] {
        let s: f32 = (0..NUM_SEMANTIC)
            .map(|k| o.semantic_mean[k * g * g + cell])
            .sum();
        assert!((s - 1.0).abs() < 1e-4, "cell {cell} sums to {s}");
    }
    // UpperBound picked a goal among the cells observed or hallucinated
    // (the default candidates): explored by depth or covered by a
    // prediction, never a cell that is neither.
    let goal = snap.goal.expect("a goal was selected");
    let n = snap.map.size;
    let i = goal.0 * n + goal.1;
    let counts = agent.map().unwrap().uncertainty_counts();
    assert!(
        snap.map.explored[i] || counts[i] > 0,
        "goal {goal:?} was observed or predicted"
    );
}

#[test]
fn active_goal_is_the_argmax_of_the_accumulated_uncertainty() {
    let mut env = common::env(common::two_rooms());
    let camera = env.camera();
    let cfg = MapAgentConfig {
        goal: GoalKind::Active(ActiveGoalConfig {
            objective: Objective::Variance,
            ..ActiveGoalConfig::default()
        }),
        stop: None,
        replan_interval: 1,
        ..MapAgentConfig::default()
    };
    let mut agent = SensorMapAgent::with_source(cfg, camera, None, Box::new(source(2))).unwrap();
    let obs = env.reset(common::start()).unwrap();
    agent.reset(&obs, GoalCategory::Bed, 2);
    agent.act(&obs);
    let stats = agent.stats();
    assert_eq!(stats.errors, 0, "{:?}", stats.first_error);
    let snap = agent.step_frame().unwrap();
    let u = snap
        .map
        .active_uncertainty
        .as_ref()
        .expect("active agents keep U");
    let crop = snap
        .ego
        .as_ref()
        .and_then(|o| o.active_uncertainty)
        .expect("the blurred crop u_t is kept");
    assert!(crop.iter().all(|&x| x >= 0.0) && crop.iter().any(|&x| x > 0.0));
    // Recompute the destination from the snapshot's own U and mask: the
    // first maximum over unexplored cells.
    let n = snap.map.size;
    let mut best: Option<(usize, f32)> = None;
    for (i, &x) in u.iter().enumerate() {
        if !snap.map.explored[i] && x > 0.0 && best.is_none_or(|(_, b)| x > b) {
            best = Some((i, x));
        }
    }
    let (i, _) = best.expect("some unexplored cell is uncertain");
    assert_eq!(snap.goal, Some((i / n, i % n)));
}

#[test]
fn active_goals_need_ensemble_members() {
    let mut env = common::env(common::two_rooms());
    let camera = env.camera();
    let cfg = MapAgentConfig {
        goal: GoalKind::Active(ActiveGoalConfig::default()),
        ..MapAgentConfig::default()
    };
    // The sensor projection has no members: the step records a clear error.
    let mut agent = SensorMapAgent::new(cfg, camera, None).unwrap();
    let obs = env.reset(common::start()).unwrap();
    agent.reset(&obs, GoalCategory::Bed, 3);
    agent.act(&obs);
    let e = agent.stats().first_error.expect("an error was recorded");
    assert!(e.contains("ensemble members"), "{e}");
}

/// One `s_t`: the projected segmentation the agent's learned source makes
/// from a live 256 x 256 observation equals the one training reads, i.e.
/// the collection's stored frame of the same observation
/// (`l2m_collect::sequence::frame_sample`) written to a dataset and
/// projected by `l2m_ensemble::project_dataset`.
#[test]
fn train_and_eval_make_the_same_projected_segmentation() {
    use l2m_collect::CollectConfig;
    use l2m_collect::sequence::{SceneData, frame_sample};
    use l2m_core::{SemanticInput, SemanticSource};
    use l2m_record::{DatasetMeta, DatasetReader, DatasetWriter, Shard};
    use l2m_world::agent::AgentConfig;
    use l2m_world::env::SimEnv;

    let scene = common::two_rooms();
    let agent_cfg = AgentConfig::default();
    let camera = agent_cfg.camera();
    assert_eq!((camera.width, camera.height), (256, 256));
    let mut env = SimEnv::new(scene.clone(), camera, agent_cfg).with_semantic(true);
    env.set_render_threads(1);
    let obs = env.reset(common::start()).unwrap();

    // Train time: the stored frame, through a dataset file.
    let cfg = CollectConfig::default();
    let g = cfg.crop_size;
    let sd = SceneData::new(scene, &cfg);
    let zeros = vec![0.0f32; 3 * g * g];
    let frame = frame_sample(&env, &obs, &sd, &cfg, 0, 0, zeros.clone(), zeros.clone()).unwrap();
    let dir = std::env::temp_dir().join(format!("l2m-agent-st-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (raw, projected) = (dir.join("raw.mcap"), dir.join("projected.mcap"));
    let meta = DatasetMeta {
        preset: "test".into(),
        seed: 0,
        shard: Shard::FULL,
        steps_per_sequence: 1,
        params: serde_json::json!({}),
    };
    let mut w = DatasetWriter::create(&raw, meta).unwrap();
    w.write_sequence(&[frame]).unwrap();
    w.finish().unwrap();
    let cpu: Arc<dyn Backend> = Arc::new(CpuBackend::new());
    let mut seg =
        ImageSegmenter::new(Model::new(segmenter_config(WIDTH), 7, cpu).unwrap()).unwrap();
    l2m_ensemble::project_dataset(&raw, &projected, &mut seg, None).unwrap();
    let stored = DatasetReader::open(&projected)
        .unwrap()
        .read_sequence(0)
        .unwrap()[0]
        .segm_proj
        .clone()
        .expect("project_dataset adds segm_proj");

    // Test time: the agent's source on the live observation (the same
    // segmenter weights: seed 7).
    let mut src = source(1);
    let live = src
        .frame(&SemanticInput {
            obs: &obs,
            camera: &camera,
            occupancy_input: Some(&zeros),
            step: 0,
        })
        .unwrap()
        .projected_segmentation
        .expect("the learned source reports s_t");
    assert_eq!(stored.shape(), &[NUM_SEMANTIC, g, g]);
    assert!(stored.data().iter().any(|&x| x > 0.0), "s_t is not empty");
    assert_eq!(live, stored.data(), "train- and test-time s_t differ");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The networks on the calling thread only (`with_sequential`, what each
/// worker of a multi-threaded `eval` does) give the same maps, bit for bit,
/// as their ops split across the pool.
#[test]
fn sequential_networks_give_the_pool_maps() {
    let run = |sequential: bool| {
        let mut env = common::env(common::two_rooms());
        let camera = env.camera();
        let mut agent = upper_bound_agent(camera, source(2).with_sequential(sequential));
        let mut obs = env.reset(common::start()).unwrap();
        agent.reset(&obs, GoalCategory::Bed, 1);
        let mut actions = Vec::new();
        for _ in 0..4 {
            let a = agent.act(&obs);
            actions.push(a);
            let out = env.step(a).unwrap();
            agent.notify(&out);
            obs = env.observe().unwrap();
        }
        let snap = agent.step_frame().unwrap();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        (
            actions,
            bits(snap.map.semantic),
            bits(snap.map.uncertainty.unwrap()),
        )
    };
    // On a pool of two threads, so that the default really splits.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let split = pool.install(|| run(false));
    let here = pool.install(|| run(true));
    assert_eq!(split, here);
}
