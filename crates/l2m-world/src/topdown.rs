//! Ground-truth top-down maps.
