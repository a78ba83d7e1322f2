//! Procedural house generation.
