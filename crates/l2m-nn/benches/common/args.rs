//! Command-line arguments shared by the `train_step` and `profile_ops`
//! benchmarks: `--reps N` and the bare numbers (widths) around it.

/// The value of `--reps` (`default` when absent; at least 1) and every other
/// argument that parses as a number, in order.
pub fn reps_and_numbers(args: &[String], default: usize) -> (usize, Vec<f64>) {
    let reps = args
        .iter()
        .position(|a| a == "--reps")
        .and_then(|i| args.get(i + 1))
        .map_or(default, |v| v.parse().expect("--reps takes a count"))
        .max(1);
    let numbers = args
        .iter()
        .enumerate()
        .filter(|(i, _)| *i == 0 || args[i - 1] != "--reps")
        .filter_map(|(_, a)| a.parse().ok())
        .collect();
    (reps, numbers)
}
