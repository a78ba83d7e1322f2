//! The default train and validation scene sets.
