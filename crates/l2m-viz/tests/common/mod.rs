//! A short live episode in the simulator (frontier agent on the semantic
//! sensor's projection, validation house 0) observed by a `StepObserver`.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::Arc;

use l2m_agent::{ArcOracle, MapAgentConfig, SensorMapAgent};
use l2m_core::{Environment, GoalCategory, Pose2};
use l2m_record::{Array, EpisodeMeta, EpisodeRecorder};
use l2m_runner::Agent;
use l2m_viz::{EpisodeHeader, EpisodeViz, GroundTruth, StepObserver};
use l2m_world::agent::AgentConfig;
use l2m_world::env::SimEnv;
use l2m_world::nav::{NAV_CELL, NavGrid, SceneOracle};
use l2m_world::sets::{Split, generate_scene};
use l2m_world::topdown::{TopDownConfig, topdown_maps};

/// A fresh scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-viz-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `steps` agent steps observed by `viz` and, if `mcap` is given, an
/// episode recording with snapshots every `interval` steps. Returns the
/// header that was logged.
pub fn observed_episode(
    steps: usize,
    viz: EpisodeViz,
    mcap: Option<(PathBuf, u32)>,
    ground_truth: bool,
) -> EpisodeHeader {
    let scene = generate_scene(Split::Val, 0);
    let body = AgentConfig::default();
    let nav = NavGrid::build(&scene, &body, NAV_CELL);
    let comp = nav.largest_component().unwrap();
    let cells: Vec<_> = nav
        .navigable_cells()
        .filter(|&c| nav.component(c) == Some(comp))
        .collect();
    let p = nav.cell_center(cells[cells.len() / 2]);
    let goal = nav.cell_center(cells[cells.len() / 3]);
    let start = Pose2::new(p.x, p.y, 0.0);
    let camera = body.camera();
    let oracle: ArcOracle = Arc::new(SceneOracle::new(nav.clone(), vec![goal], &body));
    let mut env = SimEnv::new(scene.clone(), camera, body).with_semantic(true);
    let mut agent =
        SensorMapAgent::new(MapAgentConfig::frontier(), camera, None).expect("valid config");
    let mut obs = env.reset(start).unwrap();
    let target = GoalCategory::Bed;
    agent.reset(&obs, target, 7);
    let map = agent.map().unwrap();
    let frame = *map.frame();
    let n = map.size();
    let view_points: Vec<[usize; 2]> = if ground_truth {
        let (r, c) = frame.world_to_cell(goal);
        vec![[r as usize, c as usize]]
    } else {
        Vec::new()
    };
    let header = EpisodeHeader {
        episode_id: "val_test".into(),
        scene: scene.name.clone(),
        target: target.semantic().name().into(),
        target_index: target.semantic().index(),
        camera,
        start: obs.pose,
        map_size: n,
        map_cell: map.config().cell,
        method: "Frontier + Multi-view Sem. Sensor Proj.".into(),
        gt_view_points: view_points.clone(),
    };
    let semantic = ground_truth.then(|| {
        let td = topdown_maps(&scene, &TopDownConfig::default());
        let mut d = vec![0.0f32; n * n];
        for r in 0..n {
            for c in 0..n {
                if let Some(k) = td.semantic_at(frame.cell_to_world(r as i64, c as i64)) {
                    d[r * n + c] = k.index() as f32;
                }
            }
        }
        Array::new(vec![1, n, n], d).unwrap()
    });
    let gt = GroundTruth {
        semantic,
        view_points,
    };
    let rec = mcap.map(|(path, interval)| {
        EpisodeRecorder::create(
            path,
            EpisodeMeta {
                episode_index: 3,
                snapshot_interval: interval,
                params: header.to_json(),
                camera: Some(header.camera),
                map: None,
            },
        )
        .unwrap()
    });
    let mut observer = StepObserver::new(viz, rec, Some(oracle));
    observer.begin(&header, &gt).unwrap();
    for _ in 0..steps {
        let a = agent.act(&obs);
        observer.after_act(&obs, a, &agent);
        let out = env.step(a).unwrap();
        if out.stopped {
            break;
        }
        agent.notify(&out);
        obs = env.observe().unwrap();
    }
    observer.finish_maps(&agent);
    assert_eq!(observer.take_error(), None);
    if let Some(r) = observer.take_recording() {
        r.finish(&serde_json::json!({"id": "val_test", "success": false}))
            .unwrap();
    }
    header
}
