//! `l2m-active`: the data-selection side of L2M's active training
//! (reference sections 5.1, 8.2–8.4, quirks D10 and Q1).
//!
//! While collecting active data the frozen offline ensemble drives the agent
//! toward the cells its members disagree about most. This crate holds the
//! pieces of that choice that do not need a simulator or a network:
//!
//! * [`Objective`] and [`objective_map`]: the per-cell information
//!   objective from the members' class probabilities (ensemble variance,
//!   the paper's choice; entropy of the mean; BALD), behind the narrow
//!   [`DestinationScorer`] trait;
//! * [`blur`], [`gaussian_taps`] and [`blurred_score`]: the code's
//!   11 x 11 separable Gaussian (sigma 10.5, zero padding 5) applied to the
//!   objective crop (D10);
//! * [`UncertaintyAccumulator`]: the scalar uncertainty `U` on the global
//!   grid, accumulated from already-warped crops with the published halving
//!   or a running mean ([`AccumulationMode`], Q1);
//! * [`destination`]: the argmax of `U` over unexplored cells.
//!
//! Dependency rule: this crate depends only on `l2m-core` and `thiserror`.
//! It knows nothing of the map crate's warping, the ensemble's networks or
//! the goal-policy trait: callers hand it plain channel-major `f32` slices
//! (class `c` of cell `i` at `c * cells + i`, cells in raster order, row 0
//! first) and wrap [`destination`] in a goal policy themselves.

mod accumulate;
mod blur;
mod destination;
mod objective;

pub use accumulate::{AccumulationMode, UncertaintyAccumulator};
pub use blur::{BLUR_PADDING, BLUR_SIGMA, BLUR_TAPS, blur, blur_with_taps, gaussian_taps};
pub use destination::{Cell, destination};
pub use objective::{DestinationScorer, Objective, blurred_score, objective_map};

/// What can go wrong when scoring, blurring or accumulating uncertainty.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ActiveError {
    /// No ensemble member was given.
    #[error("{objective} objective: no ensemble member given (expected at least {needed})")]
    NoMembers {
        /// The objective's name.
        objective: &'static str,
        /// Members needed.
        needed: usize,
    },
    /// Too few members for the objective (the unbiased variance needs two).
    #[error(
        "{objective} objective: {got} ensemble member(s) given, expected at least {needed} \
         (the unbiased variance divides by N - 1)"
    )]
    TooFewMembers {
        /// The objective's name.
        objective: &'static str,
        /// Members given.
        got: usize,
        /// Members needed.
        needed: usize,
    },
    /// The class count is zero.
    #[error("{objective} objective: `classes` is 0, expected at least one class")]
    NoClasses {
        /// The objective's name.
        objective: &'static str,
    },
    /// A member's probability buffer has the wrong length.
    #[error(
        "member {member} probabilities: {got} values, expected classes x cells = \
         {classes} x {cells} = {expected} (channel-major)"
    )]
    MemberShape {
        /// Index of the member in the slice.
        member: usize,
        /// Values given.
        got: usize,
        /// Classes expected.
        classes: usize,
        /// Cells expected.
        cells: usize,
        /// `classes * cells`.
        expected: usize,
    },
    /// A member probability is NaN, infinite or negative.
    #[error(
        "member {member} probabilities: value {value} at class {class}, cell {cell}; \
         expected a finite probability >= 0"
    )]
    InvalidProbability {
        /// Index of the member.
        member: usize,
        /// Class.
        class: usize,
        /// Cell (raster index).
        cell: usize,
        /// The value.
        value: f32,
    },
    /// A grid buffer (uncertainty, mask) has the wrong length.
    #[error("{what}: {got} values, expected {rows} x {cols} = {expected}")]
    GridShape {
        /// Which buffer.
        what: &'static str,
        /// Values given.
        got: usize,
        /// Rows expected.
        rows: usize,
        /// Columns expected.
        cols: usize,
        /// `rows * cols`.
        expected: usize,
    },
    /// An uncertainty value is NaN, infinite or negative.
    #[error("{what}: value {value} at cell ({row}, {col}); expected a finite number >= 0")]
    InvalidValue {
        /// Which buffer.
        what: &'static str,
        /// Row.
        row: usize,
        /// Column.
        col: usize,
        /// The value.
        value: f32,
    },
    /// A patch does not fit inside the global grid.
    #[error(
        "patch of {rows} x {cols} cells at ({row0}, {col0}) does not fit the {size} x {size} grid"
    )]
    PatchOutside {
        /// First row of the patch.
        row0: usize,
        /// First column of the patch.
        col0: usize,
        /// Patch rows.
        rows: usize,
        /// Patch columns.
        cols: usize,
        /// Side of the grid.
        size: usize,
    },
    /// The blur taps are unusable.
    #[error("blur taps: {len} taps given, expected an odd number >= 1")]
    Taps {
        /// Taps given.
        len: usize,
    },
    /// A grid of side 0.
    #[error("{what}: grid side is 0, expected at least one cell")]
    EmptyGrid {
        /// Which grid.
        what: &'static str,
    },
    /// An objective name that is not known.
    #[error("unknown objective `{name}`: expected one of variance, entropy, bald")]
    UnknownObjective {
        /// The name given.
        name: String,
    },
}
