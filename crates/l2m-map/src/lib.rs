//! `l2m-map`: the global map of an episode, in the frame of its first pose
//! (reference section 5).
//!
//! * [`frame`]: the map frame ([`MapFrame`]: the episode's first pose and a
//!   384-cell [`l2m_core::EgoGrid`], the agent starting at `(191, 191)`
//!   facing row 0), world and cell conversions, the agent cell, and the
//!   affine maps between crop and map cells. The rotation-centre convention
//!   (quirk Q16) is documented there.
//! * [`warp`]: ego-to-global and global-to-ego bilinear resampling of
//!   `C x G x G` crops, visiting only the window a crop covers; exact for
//!   90-degree turns and whole-cell moves.
//! * [`map`]: [`GlobalMap`] with occupancy `P` (3 channels), semantics `M`
//!   (27), per-class uncertainty `V` (27), the explored mask, Bayes
//!   registration in probability space ([`BayesMode`], the reference rule and
//!   a floored safe rule), uncertainty accumulation ([`UncertaintyMode`], a
//!   true running mean by default and the published halving, quirk Q1), and
//!   the re-cut of any layer into the current ego frame (the predictor's
//!   input `p_t`).
//! * [`layers`]: what the agent keeps beside it: the single-view semantic
//!   layer ([`SingleView`]) and the observed-or-swept explored mask.
//!
//! Layout: every layer and crop is a channel-major `Vec<f32>` (`C x H x W`),
//! channel `k` being the row-major slice `[k*H*W..(k+1)*H*W]`.
//!
//! Dependency rule: depends on `l2m-core` (and its `glam`) only.

pub mod error;
pub mod frame;
pub mod layers;
pub mod map;
pub mod warp;

pub use error::MapError;
pub use frame::{Affine2, MapFrame};
pub use layers::{SingleView, observed_or_swept, sweep_disk};
pub use map::{BayesMode, GlobalMap, Layer, MapConfig, OBSERVATION_EPS, UncertaintyMode};
pub use warp::{GlobalPatch, Window, crop_window, ego_to_global, global_to_ego};
