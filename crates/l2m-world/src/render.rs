//! Ray-cast rendering of RGB, depth and semantics.
