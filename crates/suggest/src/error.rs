//! The crate's typed errors: each names the grid, pixel or value at fault in one line.

use energymap_planner::PlanError;

use crate::types::Unit;

/// Why no suggestion could be made. Coordinates are pixels, x = column and y = row.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SuggestError {
    /// A grid's size differs from the energy map's.
    #[error(
        "{grid} is {width}x{height} but the energy map is {expected_width}x{expected_height}: all grids must be the same size"
    )]
    SizeMismatch {
        /// Which grid: `transect_ok`, `expected_error` or `measured`.
        grid: &'static str,
        /// Its width in pixels.
        width: usize,
        /// Its height in pixels.
        height: usize,
        /// The energy map's width.
        expected_width: usize,
        /// The energy map's height.
        expected_height: usize,
    },
    /// The ground sample distance (m/px) is zero, negative or not finite.
    #[error("ground sample distance must be finite and positive, got {0} m/px")]
    InvalidGsd(f64),
    /// The budget is zero, negative or not finite.
    #[error("budget must be finite and positive, got {value} {unit}")]
    InvalidBudget {
        /// The budget asked for.
        value: f64,
        /// Its unit.
        unit: Unit,
    },
    /// [`SuggestOptions::count`](crate::SuggestOptions::count) is 0.
    #[error("count must be at least 1: no transect was asked for")]
    ZeroCount,
    /// [`SuggestOptions::lengths`](crate::SuggestOptions::lengths) is empty.
    #[error("lengths is empty: no candidate transect length was given")]
    NoLengths,
    /// A length in [`SuggestOptions::lengths`](crate::SuggestOptions::lengths) is 0.
    #[error("transect lengths must be at least 1 px, got 0")]
    ZeroLength,
    /// [`SuggestOptions::stride_px`](crate::SuggestOptions::stride_px) is 0.
    #[error("candidate stride must be at least 1 px, got 0")]
    ZeroStride,
    /// [`SuggestOptions::neighbour_reduction`](crate::SuggestOptions::neighbour_reduction) is
    /// outside [0, 1] or NaN.
    #[error("neighbour_reduction must be in [0, 1], got {0}")]
    InvalidReduction(f32),
    /// [`SuggestOptions::group_share`](crate::SuggestOptions::group_share) is outside [0, 1]
    /// or NaN.
    #[error("group_share must be in [0, 1], got {0}")]
    InvalidGroupShare(f32),
    /// The group scale is not a positive number of pixels.
    #[error("group scale {0} px must be positive")]
    InvalidGroupScale(f32),
    /// The start lies outside the image.
    #[error("start ({x}, {y}) is outside the {width}x{height} map")]
    StartOutside {
        /// Column asked for.
        x: usize,
        /// Row asked for.
        y: usize,
        /// Map width in pixels.
        width: usize,
        /// Map height in pixels.
        height: usize,
    },
    /// The start lies on a pixel the robot cannot drive on.
    #[error("start ({x}, {y}) is in a wall: the pixel is untraversable (energy NaN)")]
    StartUntraversable {
        /// Column of the start.
        x: usize,
        /// Row of the start.
        y: usize,
    },
    /// No transect of any asked length fits on `transect_ok` ground with finite energy and
    /// mostly unmeasured pixels.
    #[error(
        "no candidate transect: no run of {shortest} px on transect_ok ground with finite energy (and at most 10 % measured) starts on the {stride} px grid"
    )]
    NoCandidates {
        /// The shortest length asked for (px).
        shortest: usize,
        /// The candidate stride (px).
        stride: usize,
    },
    /// Candidates exist, but walls separate all of them from the start.
    #[error("no candidate transect can be reached from start ({x}, {y}): walls enclose it")]
    Unreachable {
        /// Column of the start.
        x: usize,
        /// Row of the start.
        y: usize,
    },
    /// Even the cheapest reachable transect (travel and transect together) needs more than the
    /// budget.
    #[error(
        "budget {budget:.1} {unit} is below the nearest transect: {:.1} {unit} to reach and drive it", travel + transect
    )]
    BudgetBelowNearest {
        /// The budget asked for.
        budget: f64,
        /// Its unit.
        unit: Unit,
        /// Travel to the cheapest transect's entry.
        travel: f64,
        /// Driving that transect.
        transect: f64,
    },
    /// The planner refused the energy map (a negative cost, an empty map) or a query.
    #[error("planner: {0}")]
    Planner(#[from] PlanError),
}
