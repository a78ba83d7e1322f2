//! The cost of the step observer in the agent step loop (divan): the same
//! loop as `l2m-agent`'s `step` benchmark (render, project, register, plan
//! with the frontier policy on a default validation house) with
//!
//! * `none`: no observer call at all,
//! * `disabled`: `StepObserver::disabled()` called after every step (what
//!   `eval` does without `--rrd`, `--connect` or `--record`),
//! * `rrd-memory`: a rerun recording kept in memory,
//! * `rrd-file`: a rerun recording written to an `.rrd` file,
//! * `mcap`: an episode recording (MCAP, snapshots every 10 steps).
//!
//! `cargo bench -p l2m-viz --features rerun --bench observer`. One iteration
//! is one step; every variant runs the same 200-step episode, so divan's
//! times per step compare like with like.

#![allow(clippy::unwrap_used)]

use divan::Bencher;
use divan::counter::ItemsCount;
use l2m_agent::{MapAgentConfig, SensorMapAgent};
use l2m_core::{Environment, GoalCategory, Pose2};
use l2m_policy::FrontierConfig;
use l2m_record::{EpisodeMeta, EpisodeRecorder};
use l2m_runner::Agent;
use l2m_viz::{EpisodeHeader, GroundTruth, Recorder, StepObserver, VizOptions};
use l2m_world::agent::AgentConfig;
use l2m_world::env::SimEnv;
use l2m_world::nav::{NAV_CELL, NavGrid};
use l2m_world::sets::{Split, generate_scene};

const STEPS: u32 = 200;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Variant {
    None,
    Disabled,
    RrdMemory,
    RrdFile,
    Mcap,
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Variant::None => "none",
            Variant::Disabled => "disabled",
            Variant::RrdMemory => "rrd-memory",
            Variant::RrdFile => "rrd-file",
            Variant::Mcap => "mcap",
        })
    }
}

fn main() {
    divan::main();
}

#[divan::bench(
    args = [Variant::None, Variant::Disabled, Variant::RrdMemory, Variant::RrdFile, Variant::Mcap],
    sample_count = STEPS,
    sample_size = 1
)]
fn observer_step(bencher: Bencher, v: Variant) {
    let scene = generate_scene(Split::Val, 0);
    let body = AgentConfig::default();
    let nav = NavGrid::build(&scene, &body, NAV_CELL);
    let p = nav.cell_center(nav.middle_cell_of_largest_component().unwrap());
    let start = Pose2::new(p.x, p.y, 0.0);
    let camera = body.camera();
    let mut env = SimEnv::new(scene, camera, body).with_semantic(true);
    env.set_render_threads(1);
    let dir = tempfile::tempdir().unwrap();
    let cfg = MapAgentConfig {
        stop: None,
        frontier: FrontierConfig {
            target_first: false,
            ..FrontierConfig::default()
        },
        ..MapAgentConfig::frontier()
    };
    let mut agent = SensorMapAgent::new(cfg, camera, None).unwrap();
    let mut _keep = None;
    let mut observer = match v {
        Variant::None | Variant::Disabled => StepObserver::disabled(),
        Variant::RrdMemory => {
            let (rec, log) = Recorder::memory("bench", VizOptions::default()).unwrap();
            _keep = Some(log);
            StepObserver::new(rec.episode("bench"), None, None)
        }
        Variant::RrdFile => {
            let rec = Recorder::save(dir.path().join("bench.rrd"), "bench", VizOptions::default())
                .unwrap();
            StepObserver::new(rec.episode("bench"), None, None)
        }
        Variant::Mcap => {
            let m = EpisodeRecorder::create(dir.path().join("bench.mcap"), EpisodeMeta::new(0, 10))
                .unwrap();
            StepObserver::new(l2m_viz::EpisodeViz::disabled(), Some(m), None)
        }
    };
    let mut obs = env.reset(start).unwrap();
    agent.reset(&obs, GoalCategory::Chair, 0);
    if v != Variant::None {
        let map = agent.map().unwrap();
        let header = EpisodeHeader {
            episode_id: "bench".into(),
            scene: "val_000".into(),
            target: "chair".into(),
            target_index: GoalCategory::Chair.semantic().index(),
            camera,
            start,
            map_size: map.size(),
            map_cell: map.config().cell,
            method: "frontier".into(),
            gt_view_points: Vec::new(),
        };
        observer.begin(&header, &GroundTruth::default()).unwrap();
    }
    bencher.counter(ItemsCount::new(1usize)).bench_local(|| {
        let a = agent.act(&obs);
        if v != Variant::None {
            observer.after_act(&obs, a, &agent);
        }
        let out = env.step(a).unwrap();
        obs = env.observe().unwrap();
        agent.notify(&out);
    });
    if let Some(e) = observer.take_error() {
        panic!("{v}: {e}");
    }
    if let Some(m) = observer.take_recording() {
        m.finish(&serde_json::Value::Null).unwrap();
    }
}
