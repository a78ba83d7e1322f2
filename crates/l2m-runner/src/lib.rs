//! `l2m-runner`: the episode loop, metrics, result files, tables. Depends on `l2m-core` and the traits only.
