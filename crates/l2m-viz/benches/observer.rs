//! The cost of the step observer in the agent step loop: the same loop as
//! `l2m-agent`'s `step` benchmark (render, project, register, plan with the
//! frontier policy on a default validation house) with
//!
//! * `none`: no observer call at all,
//! * `disabled`: `StepObserver::disabled()` called after every step (what
//!   `eval` does without `--rrd`, `--connect` or `--record`),
//! * `rrd-memory`: a rerun recording kept in memory,
//! * `rrd-file`: a rerun recording written to an `.rrd` file,
//! * `mcap`: an episode recording (MCAP, snapshots every 10 steps).
//!
//! `cargo bench -p l2m-viz --bench observer` (`L2M_BENCH_STEPS`, default
//! 200 steps per run; `L2M_BENCH_ROUNDS`, default 3 rounds of `none` and
//! `disabled` interleaved). Prints the median ms per step of each variant.

use std::time::Instant;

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

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[derive(Clone, Copy, PartialEq)]
enum Variant {
    None,
    Disabled,
    RrdMemory,
    RrdFile,
    Mcap,
}

impl Variant {
    fn name(self) -> &'static str {
        match self {
            Variant::None => "none",
            Variant::Disabled => "disabled",
            Variant::RrdMemory => "rrd-memory",
            Variant::RrdFile => "rrd-file",
            Variant::Mcap => "mcap",
        }
    }
}

/// Runs `steps` agent steps from `start` and returns the ms per step.
fn run(env: &mut SimEnv, start: Pose2, steps: usize, v: Variant, dir: &std::path::Path) -> f64 {
    let body = AgentConfig::default();
    let camera = body.camera();
    let cfg = MapAgentConfig {
        stop: None,
        frontier: FrontierConfig {
            target_first: false,
            ..FrontierConfig::default()
        },
        ..MapAgentConfig::frontier()
    };
    let mut agent = SensorMapAgent::new(cfg, camera, None).expect("valid agent config");
    let mut _keep = None;
    let mut observer = match v {
        Variant::None | Variant::Disabled => StepObserver::disabled(),
        Variant::RrdMemory => {
            let (rec, log) = Recorder::memory("bench", VizOptions::default()).expect("memory");
            _keep = Some(log);
            StepObserver::new(rec.episode("bench"), None, None)
        }
        Variant::RrdFile => {
            let rec = Recorder::save(dir.join("bench.rrd"), "bench", VizOptions::default())
                .expect("rrd file");
            StepObserver::new(rec.episode("bench"), None, None)
        }
        Variant::Mcap => {
            let m = EpisodeRecorder::create(dir.join("bench.mcap"), EpisodeMeta::new(0, 10))
                .expect("mcap");
            StepObserver::new(l2m_viz::EpisodeViz::disabled(), Some(m), None)
        }
    };
    let t0 = Instant::now();
    let mut obs = env.reset(start).expect("start on the floor");
    agent.reset(&obs, GoalCategory::Chair, 0);
    if v != Variant::None {
        let map = agent.map().expect("reset made the map");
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
        observer
            .begin(&header, &GroundTruth::default())
            .expect("begin");
    }
    for _ in 0..steps {
        let a = agent.act(&obs);
        if v != Variant::None {
            observer.after_act(&obs, a, &agent);
        }
        let out = env.step(a).expect("step");
        obs = env.observe().expect("observe");
        agent.notify(&out);
    }
    let ms = 1e3 * t0.elapsed().as_secs_f64() / steps as f64;
    if let Some(e) = observer.take_error() {
        panic!("{}: {e}", v.name());
    }
    if let Some(m) = observer.take_recording() {
        m.finish(&serde_json::Value::Null).expect("finish");
    }
    ms
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let steps = env_usize("L2M_BENCH_STEPS", 200);
    let rounds = env_usize("L2M_BENCH_ROUNDS", 3).max(1);
    let scene = generate_scene(Split::Val, 0);
    let body = AgentConfig::default();
    let nav = NavGrid::build(&scene, &body, NAV_CELL);
    let cell = nav
        .middle_cell_of_largest_component()
        .expect("the house has a navigable floor");
    let p = nav.cell_center(cell);
    let start = Pose2::new(p.x, p.y, 0.0);
    let mut env = SimEnv::new(scene, body.camera(), body).with_semantic(true);
    env.set_render_threads(1);
    let dir = std::env::temp_dir().join(format!("l2m-viz-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");

    let mut none = Vec::new();
    let mut disabled = Vec::new();
    for _ in 0..rounds {
        none.push(run(&mut env, start, steps, Variant::None, &dir));
        disabled.push(run(&mut env, start, steps, Variant::Disabled, &dir));
    }
    println!("agent step with the step observer, {steps} steps per run, median of {rounds}:");
    let (n, d) = (median(none.clone()), median(disabled.clone()));
    println!("  none        {n:.2} ms/step  (runs {none:.2?})");
    println!(
        "  disabled    {d:.2} ms/step  (runs {disabled:.2?}; {:+.1} % vs none)",
        100.0 * (d - n) / n
    );
    for v in [Variant::RrdMemory, Variant::RrdFile, Variant::Mcap] {
        let ms = run(&mut env, start, steps, v, &dir);
        println!(
            "  {:<11} {ms:.2} ms/step  ({:+.1} % vs none)",
            v.name(),
            100.0 * (ms - n) / n
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
