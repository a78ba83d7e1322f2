//! A seeded mutation fuzzer for the readers' tests (issue 23).
//!
//! [`run`] takes seed inputs (committed files), derives mutants from them
//! (bit flips, random bytes, truncation, repeated and deleted slices, and,
//! for text, numbers replaced by extreme values), feeds each to a target
//! under `catch_unwind` for a time budget, and reports the first input that
//! panicked, saving it for reproduction. Every choice comes from
//! [`crate::Rng`] seeded by the target's name and the round, so a run is
//! reproducible. The budget is `L2M_FUZZ_SECONDS` (default 3 s per target)
//! so that CI runs each target briefly and a campaign runs them for hours.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::Rng;

/// What a fuzzing run did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Report {
    /// Inputs tried.
    pub inputs: u64,
    /// Inputs the target accepted (returned `true`).
    pub accepted: u64,
}

/// Extreme values that replace numbers in text inputs.
const EXTREMES: [&str; 10] = [
    "1e308",
    "-1e308",
    "1e39",
    "-1",
    "0",
    "4294967296",
    "18446744073709551616",
    "NaN",
    "1e-45",
    "999999999",
];

/// One mutant of `seed`.
pub fn mutate(seed: &[u8], rng: &mut Rng, text: bool) -> Vec<u8> {
    let mut v = seed.to_vec();
    let rounds = 1 + rng.below(4);
    for _ in 0..rounds {
        let len = v.len();
        match rng.below(if text { 8 } else { 7 }) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                v[i] = rng.below(256) as u8;
            }
            2 if len > 0 => v.truncate(rng.below(len)),
            3 if len > 1 => {
                let a = rng.below(len);
                let b = (a + 1 + rng.below(64)).min(len);
                let piece = v[a..b].to_vec();
                let at = rng.below(v.len() + 1);
                v.splice(at..at, piece);
            }
            4 if len > 1 => {
                let a = rng.below(len);
                let b = (a + 1 + rng.below(64)).min(len);
                v.drain(a..b);
            }
            5 => {
                let at = rng.below(len + 1);
                let n = 1 + rng.below(8);
                let bytes: Vec<u8> = (0..n).map(|_| rng.below(256) as u8).collect();
                v.splice(at..at, bytes);
            }
            6 if len >= 8 => {
                // A little-endian length or size field made huge.
                let i = rng.below(len - 7);
                let x = [u64::MAX, 1 << 40, u32::MAX as u64, 0][rng.below(4)];
                v[i..i + 8].copy_from_slice(&x.to_le_bytes());
            }
            7 => replace_number(&mut v, rng),
            _ => {}
        }
    }
    v
}

/// Replaces one run of ASCII digits with an extreme value.
fn replace_number(v: &mut Vec<u8>, rng: &mut Rng) {
    let starts: Vec<usize> = (0..v.len())
        .filter(|&i| v[i].is_ascii_digit() && (i == 0 || !v[i - 1].is_ascii_digit()))
        .collect();
    let Some(&a) = rng.choose(&starts) else {
        return;
    };
    let mut b = a;
    while b < v.len() && (v[b].is_ascii_digit() || v[b] == b'.') {
        b += 1;
    }
    let x = EXTREMES[rng.below(EXTREMES.len())];
    v.splice(a..b, x.bytes());
}

/// The time budget per target: `L2M_FUZZ_SECONDS`, default 3.
pub fn budget() -> Duration {
    let s = std::env::var("L2M_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0)
        .unwrap_or(3.0);
    Duration::from_secs_f64(s)
}

/// Fuzzes `target` with mutants of `seeds` for [`budget`] (at least
/// `min_inputs` inputs). `target` returns whether it accepted the input
/// (an `Ok` from the reader); a panic is a failure: the input is saved
/// under the system temp folder and the run panics naming it. `text` adds
/// number replacements to the mutations.
///
/// # Panics
/// When the target panics on an input.
pub fn run(
    name: &str,
    seeds: &[Vec<u8>],
    text: bool,
    min_inputs: u64,
    mut target: impl FnMut(&[u8]) -> bool,
) -> Report {
    assert!(!seeds.is_empty(), "fuzz target {name}: no seed inputs");
    let key = crate::hash::fnv1a(name.as_bytes());
    let deadline = Instant::now() + budget();
    let mut report = Report {
        inputs: 0,
        accepted: 0,
    };
    // Seeds themselves first.
    let mut round = 0u64;
    while report.inputs < min_inputs || Instant::now() < deadline {
        let input = if (round as usize) < seeds.len() {
            seeds[round as usize].clone()
        } else {
            let mut rng = Rng::derive(key, round);
            let s = &seeds[rng.below(seeds.len())];
            mutate(s, &mut rng, text)
        };
        round += 1;
        report.inputs += 1;
        let quiet = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        let r = catch_unwind(AssertUnwindSafe(|| target(&input)));
        std::panic::set_hook(quiet);
        match r {
            Ok(true) => report.accepted += 1,
            Ok(false) => {}
            Err(e) => {
                let msg = e
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                let path: PathBuf =
                    std::env::temp_dir().join(format!("l2m-fuzz-{name}-{round}.bin"));
                let _ = std::fs::write(&path, &input);
                panic!(
                    "fuzz target {name}: input {round} panicked ({msg}); saved to {}",
                    path.display()
                );
            }
        }
    }
    report
}
