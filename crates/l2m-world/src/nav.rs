//! Navigable grid and geodesic distances.
