//! Hand-computed episodes through `run_episode`, and serial vs parallel runs.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;

use common::{Noisy, Scripted, ToyEnv, ToyOracle, spec};
use glam::Vec2;
use l2m_core::{Action, GoalCategory, Pose2, Rng};
use l2m_runner::{
    D0Source, EpisodeParts, RunConfig, SuccessRule, episode_seed, run_episode, run_episodes,
};

const F: Action = Action::MoveForward;
const L: Action = Action::TurnLeft;
const R: Action = Action::TurnRight;
const S: Action = Action::Stop;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-5
}

fn run(actions: Vec<Action>, goal: Vec2, d0: f32, cfg: &RunConfig) -> l2m_runner::EpisodeRecord {
    let mut env = ToyEnv::new(10.0);
    let oracle = ToyOracle { goal, success: 0.1 };
    let mut agent = Scripted::new(actions);
    let s = spec(
        "e",
        GoalCategory::Chair,
        "easy",
        Pose2::new(1.0, 1.0, 0.0),
        d0,
    );
    run_episode(&mut env, &oracle, &mut agent, &s, cfg).unwrap()
}

fn seq(parts: &[(Action, usize)]) -> Vec<Action> {
    parts
        .iter()
        .flat_map(|&(a, n)| std::iter::repeat_n(a, n))
        .collect()
}

#[test]
fn straight_success_has_spl_one() {
    let r = run(
        seq(&[(F, 4), (S, 1)]),
        Vec2::new(2.0, 1.0),
        1.0,
        &RunConfig::default(),
    );
    assert!(r.success && r.stop_called);
    assert!(close(r.d0, 1.0) && close(r.path_length, 1.0) && r.dts < 1e-5);
    assert!(close(r.spl, 1.0) && close(r.soft_spl, 1.0));
    assert_eq!(r.steps, 5, "4 forwards and the STOP");
    assert_eq!(r.collisions, 0);
    assert!(r.warnings.is_empty());
}

#[test]
fn detour_of_twice_the_shortest_path_has_spl_one_half() {
    // Up 0.5 m, east 1.0 m, down 0.5 m: L = 2.0 = 2 * d0, ending on the goal.
    let actions = seq(&[(L, 9), (F, 2), (R, 9), (F, 4), (R, 9), (F, 2), (S, 1)]);
    let r = run(actions, Vec2::new(2.0, 1.0), 1.0, &RunConfig::default());
    assert!(r.success, "dts {}", r.dts);
    assert!(close(r.path_length, 2.0), "L {}", r.path_length);
    assert!(close(r.spl, 0.5), "spl {}", r.spl);
    // Soft SPL: (1 - 0/1) * 1 / 2.
    assert!((r.soft_spl - 0.5).abs() < 1e-4, "soft {}", r.soft_spl);
    assert_eq!(r.steps, 36);
}

#[test]
fn failed_episodes_score_zero_spl_and_partial_soft_spl() {
    // d0 = 2; stop after 1 m: dts = 1, L = 1.
    let r = run(
        seq(&[(F, 4), (S, 1)]),
        Vec2::new(3.0, 1.0),
        2.0,
        &RunConfig::default(),
    );
    assert!(!r.success && r.stop_called);
    assert!(close(r.dts, 1.0));
    assert_eq!(r.spl, 0.0);
    // (1 - 1/2) * 2 / max(2, 1) = 0.5
    assert!(close(r.soft_spl, 0.5), "{}", r.soft_spl);
    // Out 1 m, back 0.5 m: dts = 1.5, L = 1.5: (1 - 0.75) * 2 / 2 = 0.25.
    let r = run(
        seq(&[(F, 4), (L, 18), (F, 2), (S, 1)]),
        Vec2::new(3.0, 1.0),
        2.0,
        &RunConfig::default(),
    );
    assert!(!r.success);
    assert!((r.dts - 1.5).abs() < 1e-4 && close(r.path_length, 1.5));
    assert!((r.soft_spl - 0.25).abs() < 1e-4, "{}", r.soft_spl);
    // Walking away: dts > d0 clamps the progress at 0.
    let r = run(
        seq(&[(L, 18), (F, 2), (S, 1)]),
        Vec2::new(3.0, 1.0),
        2.0,
        &RunConfig::default(),
    );
    assert_eq!(r.soft_spl, 0.0);
}

#[test]
fn timeout_on_the_goal_fails_under_habitat_and_succeeds_under_the_published_rule() {
    let cfg = RunConfig {
        max_steps: 4,
        ..RunConfig::default()
    };
    let r = run(seq(&[(F, 10)]), Vec2::new(2.0, 1.0), 1.0, &cfg);
    assert_eq!(r.steps, 4);
    assert!(!r.stop_called && !r.success && r.dts < 1e-5);
    assert_eq!(r.spl, 0.0);
    assert!(close(r.soft_spl, 1.0), "soft SPL needs no stop");
    let published = RunConfig {
        success_rule: SuccessRule::PUBLISHED,
        ..cfg
    };
    let r = run(seq(&[(F, 10)]), Vec2::new(2.0, 1.0), 1.0, &published);
    assert!(r.success && close(r.spl, 1.0));
}

#[test]
fn success_distance_boundary_q6() {
    assert!(!SuccessRule::HABITAT.success(true, 0.1, 0.1));
    assert!(SuccessRule::HABITAT.success(true, 0.0999, 0.1));
    assert!(SuccessRule::PUBLISHED.success(true, 0.1, 0.1));
    assert!(SuccessRule::PUBLISHED.success(false, 0.05, 0.1));
    assert!(!SuccessRule::HABITAT.success(false, 0.05, 0.1));
    // A configurable success distance: 1.0 m turns the 1 m-short stop into a success.
    let cfg = RunConfig {
        success_distance: Some(1.01),
        ..RunConfig::default()
    };
    let r = run(seq(&[(F, 4), (S, 1)]), Vec2::new(3.0, 1.0), 2.0, &cfg);
    assert!(r.success && close(r.spl, 1.0 * 2.0 / 2.0));
}

#[test]
fn budget_collisions_and_path_length_count_real_motion() {
    // Facing the west wall at x = 0.3: one forward moves to 0.05, the next are blocked.
    let mut env = ToyEnv::new(10.0);
    let oracle = ToyOracle {
        goal: Vec2::new(5.0, 5.0),
        success: 0.1,
    };
    let mut agent = Scripted::new(vec![F]);
    let s = spec(
        "wall",
        GoalCategory::Bed,
        "hard",
        Pose2::new(0.3, 5.0, std::f32::consts::PI),
        4.7,
    );
    let r = run_episode(&mut env, &oracle, &mut agent, &s, &RunConfig::default()).unwrap();
    assert_eq!(r.steps, 500, "a never-stopping agent uses the whole budget");
    assert_eq!(r.collisions, 499);
    assert!(close(r.path_length, 0.25));
    assert!(!r.stop_called && !r.success);
    assert_eq!(agent.notified, 500, "told about every executed action");
    let cfg = RunConfig {
        max_steps: RunConfig::REFERENCE_MAX_STEPS,
        ..RunConfig::default()
    };
    let mut agent = Scripted::new(vec![F]);
    let r = run_episode(&mut env, &oracle, &mut agent, &s, &cfg).unwrap();
    assert_eq!(r.steps, 499);
}

#[test]
fn stored_distance_disagreement_is_a_warning_and_a_d0_option() {
    let actions = seq(&[(F, 4), (S, 1)]);
    let r = run(
        actions.clone(),
        Vec2::new(2.0, 1.0),
        1.5,
        &RunConfig::default(),
    );
    assert_eq!(r.warnings.len(), 1, "{:?}", r.warnings);
    assert!(r.warnings[0].contains("1.000") && r.warnings[0].contains("1.500"));
    assert!(close(r.d0, 1.0), "d0 from reset by default");
    let r = run(
        actions.clone(),
        Vec2::new(2.0, 1.0),
        1.005,
        &RunConfig::default(),
    );
    assert!(r.warnings.is_empty(), "5 mm is within the 1 cm tolerance");
    let stored = RunConfig {
        d0_source: D0Source::Stored,
        ..RunConfig::default()
    };
    let r = run(actions, Vec2::new(2.0, 1.0), 1.5, &stored);
    assert!(close(r.d0, 1.5) && close(r.spl, 1.0), "L = 1 < d0 = 1.5");
}

#[test]
fn oracle_stop_ends_the_episode_within_the_success_distance() {
    let cfg = RunConfig {
        oracle_stop: true,
        ..RunConfig::default()
    };
    // The agent never stops; the oracle stops it once within 0.1 m. Goal at
    // 1.05 m: after 4 forwards it is 0.05 m away.
    let r = run(seq(&[(F, 50)]), Vec2::new(2.05, 1.0), 1.05, &cfg);
    assert!(r.stop_called && r.success);
    assert_eq!(r.steps, 5);
    assert!(close(r.spl, 1.05 / 1.05));
}

fn specs(n: usize) -> Vec<l2m_runner::EpisodeSpec> {
    let mut rng = Rng::new(11);
    (0..n)
        .map(|i| {
            let start = Pose2::new(
                rng.range_f32(0.5, 4.5),
                rng.range_f32(0.5, 4.5),
                rng.range_f32(-3.0, 3.0),
            );
            let cat = GoalCategory::ALL[i % 3];
            spec(
                &format!("ep{i}"),
                cat,
                if i % 2 == 0 { "easy" } else { "hard" },
                start,
                0.0,
            )
        })
        .collect()
}

fn goal_of(id: &str) -> Vec2 {
    let mut rng = Rng::new(episode_seed(99, id));
    Vec2::new(rng.range_f32(0.5, 4.5), rng.range_f32(0.5, 4.5))
}

fn run_all(threads: usize) -> Vec<l2m_runner::EpisodeRecord> {
    let specs = specs(24);
    let cfg = RunConfig {
        max_steps: 150,
        seed: 5,
        ..RunConfig::default()
    };
    let done = std::sync::atomic::AtomicUsize::new(0);
    let out = run_episodes(
        &specs,
        &cfg,
        threads,
        |s| {
            let goal = goal_of(&s.id);
            Ok(EpisodeParts {
                env: Box::new(ToyEnv::new(5.0)),
                oracle: Box::new(ToyOracle {
                    goal,
                    success: 0.22,
                }),
                agent: Box::new(Noisy {
                    goal,
                    rng: Rng::new(0),
                    pose: Pose2::default(),
                }),
            })
        },
        |n, total, _| {
            assert!(n <= total);
            done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        },
    );
    assert_eq!(done.into_inner(), 24);
    out.into_iter().map(|r| r.unwrap()).collect()
}

#[test]
fn serial_and_parallel_runs_agree() {
    let serial = run_all(1);
    let parallel = run_all(4);
    assert_eq!(serial, parallel);
    // Ordered by episode index, and the randomness matters: the records differ.
    for (i, r) in serial.iter().enumerate() {
        assert_eq!(r.id, format!("ep{i}"));
    }
    let steps: std::collections::BTreeSet<usize> = serial.iter().map(|r| r.steps).collect();
    assert!(steps.len() > 3, "{steps:?}");
    let successes = serial.iter().filter(|r| r.success).count();
    assert!(
        successes > 0 && successes < serial.len(),
        "{successes} successes"
    );
}

#[test]
fn episode_seeds_depend_on_seed_and_id_only() {
    assert_eq!(episode_seed(1, "a"), episode_seed(1, "a"));
    assert_ne!(episode_seed(1, "a"), episode_seed(1, "b"));
    assert_ne!(episode_seed(1, "a"), episode_seed(2, "a"));
}

#[test]
fn setup_errors_are_reported_per_episode_in_order() {
    let specs = specs(3);
    let out = run_episodes(
        &specs,
        &RunConfig::default(),
        2,
        |s| {
            if s.id == "ep1" {
                Err(l2m_runner::RunError::Setup {
                    id: s.id.clone(),
                    message: "scene missing".into(),
                })
            } else {
                Ok(EpisodeParts {
                    env: Box::new(ToyEnv::new(5.0)),
                    oracle: Box::new(ToyOracle {
                        goal: Vec2::new(2.0, 2.0),
                        success: 0.1,
                    }),
                    agent: Box::new(Scripted::new(vec![S])),
                })
            }
        },
        |_, _, _| {},
    );
    assert!(out[0].is_ok() && out[2].is_ok());
    let err = out[1].as_ref().unwrap_err().to_string();
    assert!(
        err.contains("ep1") && err.contains("scene missing"),
        "{err}"
    );
}

#[test]
fn invalid_configs_are_rejected_by_name() {
    let mut env = ToyEnv::new(10.0);
    let oracle = ToyOracle {
        goal: Vec2::new(2.0, 1.0),
        success: 0.1,
    };
    let mut agent = Scripted::new(vec![S]);
    let s = spec(
        "e",
        GoalCategory::Chair,
        "easy",
        Pose2::new(1.0, 1.0, 0.0),
        1.0,
    );
    for (cfg, field) in [
        (
            RunConfig {
                max_steps: 0,
                ..RunConfig::default()
            },
            "max_steps",
        ),
        (
            RunConfig {
                success_distance: Some(-1.0),
                ..RunConfig::default()
            },
            "success_distance",
        ),
        (
            RunConfig {
                d0_tolerance: f32::NAN,
                ..RunConfig::default()
            },
            "d0_tolerance",
        ),
    ] {
        let err = run_episode(&mut env, &oracle, &mut agent, &s, &cfg)
            .unwrap_err()
            .to_string();
        assert!(err.contains(field), "{err}");
    }
}
