//! ObjectNav episode generation and habitat-format episode files.
