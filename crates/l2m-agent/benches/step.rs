//! Agent steps per second of the whole ObjectNav loop: render (RGB, depth,
//! semantics), project, register into the global map, plan (frontier goal
//! selection, stop test, grid planner), on a default validation house.
//!
//! `cargo bench -p l2m-agent --bench step` (set `L2M_BENCH_STEPS`, default
//! 300, and `L2M_BENCH_RENDER_THREADS`, default 1). Prints the rate and the
//! time per stage.

use std::time::Instant;

use l2m_agent::{MapAgentConfig, SensorMapAgent};
use l2m_core::{Environment, GoalCategory, Pose2};
use l2m_policy::FrontierConfig;
use l2m_runner::Agent;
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

fn main() {
    let steps = env_usize("L2M_BENCH_STEPS", 300);
    let render_threads = env_usize("L2M_BENCH_RENDER_THREADS", 1);
    let scene = generate_scene(Split::Val, 0);
    let body = AgentConfig::default();
    let nav = NavGrid::build(&scene, &body, NAV_CELL);
    let cell = nav
        .middle_cell_of_largest_component()
        .expect("the house has a navigable floor");
    let p = nav.cell_center(cell);
    let start = Pose2::new(p.x, p.y, 0.0);
    // Pure exploration for the whole run: no stop rule and no heading for
    // detected targets (with them the agent reaches the target and stops,
    // or, without the stop, circles it), so every step runs the whole loop.
    let target = GoalCategory::Chair;
    let camera = body.camera();
    let mut env = SimEnv::new(scene, camera, body).with_semantic(true);
    env.set_render_threads(render_threads);
    let cfg = MapAgentConfig {
        stop: None,
        frontier: FrontierConfig {
            target_first: false,
            ..FrontierConfig::default()
        },
        ..MapAgentConfig::frontier()
    };
    let mut agent = SensorMapAgent::new(cfg, camera, None).expect("valid agent config");

    let t0 = Instant::now();
    let mut obs = env.reset(start).expect("start on the floor");
    agent.reset(&obs, target, 0);
    let mut env_s = 0.0f64;
    for _ in 0..steps {
        let a = agent.act(&obs);
        let te = Instant::now();
        let out = env.step(a).expect("step");
        obs = env.observe().expect("observe");
        env_s += te.elapsed().as_secs_f64();
        agent.notify(&out);
    }
    let total = t0.elapsed().as_secs_f64();
    let st = agent.stats();
    let per = |s: f64| 1e3 * s / steps as f64;
    println!(
        "agent step (render + project + register + plan), {} x {} camera, {} render thread(s), {} steps:",
        camera.width, camera.height, render_threads, steps
    );
    println!(
        "  {:.1} steps/s ({:.2} ms/step)",
        steps as f64 / total,
        per(total)
    );
    println!(
        "  render+move {:.2} ms, project {:.2} ms, register {:.2} ms, plan {:.2} ms per step",
        per(env_s),
        per(st.timings.project_s),
        per(st.timings.register_s),
        per(st.timings.plan_s)
    );
    println!(
        "  goal selections {}, planner errors {}, pipeline errors {}",
        st.nav.selections, st.nav.plan_errors, st.errors
    );
}
