//! The planner's typed errors: each names the endpoint, pixel or value at fault.

/// Which end of a query.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    /// The pixel the path leaves from.
    Start,
    /// The pixel the path must reach.
    Goal,
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Start => "start",
            Self::Goal => "goal",
        })
    }
}

/// Why a cost map could not be built or a query, budget or path was refused. Coordinates are
/// pixels, x = column and y = row.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The energy map has zero width or height.
    #[error("the map is empty")]
    EmptyMap,
    /// The ground sample distance (m/px) is zero, negative or not finite.
    #[error("ground sample distance must be positive and finite, got {0} m/px")]
    InvalidGsd(f64),
    /// [`Untraversable::threshold`](crate::Untraversable::threshold) is NaN or infinite.
    #[error("untraversable threshold must be finite, got {0} J/m")]
    InvalidThreshold(f32),
    /// A pixel's cost, after the untraversable rules, is negative or NaN: a NaN that does not
    /// mark untraversable ground, or a bad [`BlockedPolicy::HighCost`](crate::BlockedPolicy).
    #[error("pixel ({x}, {y}) has cost {value} J/m: costs must be finite and non-negative")]
    InvalidCost {
        /// Column of the pixel.
        x: usize,
        /// Row of the pixel.
        y: usize,
        /// The offending cost (J/m): the map's value, or the high cost that replaced it.
        value: f32,
    },
    /// An endpoint lies outside the map.
    #[error("{which} ({x}, {y}) is outside the {width}x{height} map")]
    OutOfBounds {
        /// Which endpoint.
        which: Endpoint,
        /// Column asked for.
        x: i64,
        /// Row asked for.
        y: i64,
        /// Map width in pixels.
        width: usize,
        /// Map height in pixels.
        height: usize,
    },
    /// An endpoint lies on a pixel the robot cannot drive on.
    #[error("{which} ({x}, {y}) is on an untraversable pixel")]
    Untraversable {
        /// Which endpoint.
        which: Endpoint,
        /// Column of the endpoint.
        x: usize,
        /// Row of the endpoint.
        y: usize,
    },
    /// No chain of allowed moves joins start and goal: untraversable pixels, and the rule that
    /// a diagonal never cuts a blocked corner, separate them.
    #[error("no path from ({}, {}) to ({}, {}): the goal is unreachable", from.0, from.1, to.0, to.1)]
    NoPath {
        /// The start pixel, (x, y).
        from: (usize, usize),
        /// The goal pixel, (x, y).
        to: (usize, usize),
    },
    /// Even the least-energy path between the endpoints needs more than the budget.
    #[error("energy budget {budget} J is below the minimum energy {minimum} J of any path")]
    BudgetBelowMinimum {
        /// The budget asked for (J).
        budget: f64,
        /// The energy of the least-energy path (J): the smallest budget that can be met.
        minimum: f64,
    },
    /// The energy budget (J) is zero, negative or not finite.
    #[error("energy budget must be finite and positive, got {0} J")]
    InvalidBudget(f64),
    /// The turn cost (J per 45 degrees of heading change) is negative or not finite.
    #[error("turn cost must be finite and non-negative, got {0} J per 45 degrees")]
    InvalidTurnCost(f64),
    /// The exact budget search needed more labels than allowed; the Lagrangian method
    /// ([`CostMap::shortest_within_budget_larac`](crate::CostMap::shortest_within_budget_larac))
    /// has no such limit.
    #[error(
        "exact budget search stopped at {limit} labels; use the Lagrangian method on maps this large"
    )]
    LabelLimit {
        /// The label cap it was given.
        limit: usize,
    },
    /// A path to evaluate is empty, visits a pixel outside the map or untraversable, or makes
    /// a move the planner does not allow (not to a neighbour, or cutting a blocked corner).
    #[error("path step {index} is invalid: {reason}")]
    InvalidPath {
        /// Index into [`Path::cells`](crate::Path::cells) of the first bad cell.
        index: usize,
        /// What is wrong with it.
        reason: String,
    },
}
