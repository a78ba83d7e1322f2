//! Agent steps per second of the whole ObjectNav loop (divan): render (RGB,
//! depth, semantics), project, register into the global map, plan (frontier
//! goal selection, stop test, grid planner), on a default validation house.
//!
//! `cargo bench -p l2m-agent --bench step`. One iteration is one step of a
//! single episode from the middle of the house (render on one thread);
//! divan prints the time per step and the steps per second (`item/s`), and
//! the bench prints the time per stage after it.
//!
//! * `frontier_step`: the frontier agent on the semantic sensor (300 steps);
//! * `learned_step`: L2M, UpperBound goals on the learned map of the bundled
//!   small models (`datasets/models/small/segmenter` and `active`): the
//!   segmenter, the 4 members and the registration of their mean and
//!   variance at every step (100 steps, CPU backend, its default threads);
//! * `learned_step_one_core`: the same with the networks on the calling
//!   thread only (`LearnedSource::with_sequential`), as each worker of a
//!   multi-threaded `eval` runs them.

#![allow(clippy::unwrap_used)]

use divan::Bencher;
use divan::counter::ItemsCount;
use l2m_agent::{MapAgentConfig, SensorMapAgent};
use l2m_core::{Environment, GoalCategory, Pose2};
use l2m_policy::FrontierConfig;
use l2m_runner::Agent;
use l2m_world::agent::AgentConfig;
use l2m_world::env::SimEnv;
use l2m_world::nav::{NAV_CELL, NavGrid};
use l2m_world::sets::{Split, generate_scene};

const STEPS: u32 = 300;

/// Lines printed after divan's table (printing inside a benchmark would
/// split the table).
static NOTES: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());

fn main() {
    divan::main();
    for n in NOTES.lock().unwrap().iter() {
        println!("{n}");
    }
}

/// The bench house (the first default validation house), with the semantic
/// sensor on or off, the start in the middle of its largest navigable
/// component, rendering on one thread.
fn house(semantic: bool) -> (SimEnv, Pose2) {
    let scene = generate_scene(Split::Val, 0);
    let body = AgentConfig::default();
    let nav = NavGrid::build(&scene, &body, NAV_CELL);
    let p = nav.cell_center(nav.middle_cell_of_largest_component().unwrap());
    let mut env = SimEnv::new(scene, body.camera(), body).with_semantic(semantic);
    env.set_render_threads(1);
    (env, Pose2::new(p.x, p.y, 0.0))
}

/// One episode of `agent` from the middle of the house, one step per
/// iteration; the time per stage goes to [`NOTES`] under `name`.
fn episode(bencher: Bencher, name: &str, mut agent: SensorMapAgent<'_>, semantic: bool) {
    let (mut env, start) = house(semantic);
    let mut obs = env.reset(start).unwrap();
    agent.reset(&obs, GoalCategory::Chair, 0);
    let mut steps = 0u32;
    let mut env_s = 0.0f64;
    bencher.counter(ItemsCount::new(1usize)).bench_local(|| {
        let a = agent.act(&obs);
        let t = std::time::Instant::now();
        let out = env.step(a).unwrap();
        obs = env.observe().unwrap();
        env_s += t.elapsed().as_secs_f64();
        agent.notify(&out);
        steps += 1;
    });
    let camera = env.camera();
    let st = agent.stats();
    let per = |s: f64| 1e3 * s / f64::from(steps.max(1));
    NOTES.lock().unwrap().push(format!(
        "{name}, {} x {} camera, {steps} steps: render+move {:.2} ms, project (+ predict) {:.2} ms, register {:.2} ms, plan {:.2} ms per step; goal selections {}, planner errors {}, pipeline errors {}",
        camera.width,
        camera.height,
        per(env_s),
        per(st.timings.project_s),
        per(st.timings.register_s),
        per(st.timings.plan_s),
        st.nav.selections,
        st.nav.plan_errors,
        st.errors
    ));
}

/// The frontier agent with the semantic sensor, exploring only: no stop
/// rule and no heading for detected targets (with them the agent reaches
/// the target and stops, or, without the stop, circles it), so every step
/// runs the whole loop.
#[divan::bench(sample_count = STEPS, sample_size = 1)]
fn frontier_step(bencher: Bencher) {
    let cfg = MapAgentConfig {
        stop: None,
        frontier: FrontierConfig {
            target_first: false,
            ..FrontierConfig::default()
        },
        ..MapAgentConfig::frontier()
    };
    let agent = SensorMapAgent::new(cfg, AgentConfig::default().camera(), None).unwrap();
    episode(bencher, "frontier_step", agent, true);
}

/// The bundled small models, run on the pool (`sequential = false`) or on
/// the calling thread only.
fn learned_agent(sequential: bool) -> SensorMapAgent<'static> {
    let models =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/models/small");
    let backend = l2m_nn::backend_for(l2m_nn::Device::Cpu).unwrap();
    let source = l2m_ensemble::LearnedSource::load(
        &models.join("segmenter"),
        &models.join("active"),
        backend,
        "l2m-active",
    )
    .unwrap()
    .with_sequential(sequential);
    let cfg = MapAgentConfig {
        stop: None,
        ..MapAgentConfig::default()
    };
    let camera = AgentConfig::default().camera();
    SensorMapAgent::with_source(cfg, camera, None, Box::new(source)).unwrap()
}

/// L2M with the bundled small ensemble, exploring without a stop rule so
/// that every step runs the whole learned pipeline; the networks' ops split
/// across the rayon pool (what `eval --threads 1` does).
#[divan::bench(sample_count = 100, sample_size = 1)]
fn learned_step(bencher: Bencher) {
    episode(bencher, "learned_step", learned_agent(false), false);
}

/// As `learned_step`, with the networks on the calling thread only (what
/// each worker of `eval --threads N` does, N > 1, one episode per core).
#[divan::bench(sample_count = 100, sample_size = 1)]
fn learned_step_one_core(bencher: Bencher) {
    episode(bencher, "learned_step_one_core", learned_agent(true), false);
}
