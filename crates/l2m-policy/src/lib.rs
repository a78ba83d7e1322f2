//! `l2m-policy`: goal policies, stop decision, grid planner, oracle modes. Depends on `l2m-core` only.
