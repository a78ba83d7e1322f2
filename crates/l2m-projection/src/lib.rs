//! `l2m-projection`: depth to egocentric occupancy, semantic ground projection, ground-truth crops. Depends on `l2m-core` and `glam` only.
