//! Agent motion and collisions.
