//! The planner's typed errors: each names the endpoint, pixel or value at fault.

/// Which end of a query.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    Start,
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

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("the map is empty")]
    EmptyMap,
    #[error("ground sample distance must be positive and finite, got {0} m/px")]
    InvalidGsd(f64),
    #[error("untraversable threshold must be finite, got {0} J/m")]
    InvalidThreshold(f32),
    #[error("pixel ({x}, {y}) has cost {value} J/m: costs must be finite and non-negative")]
    InvalidCost { x: usize, y: usize, value: f32 },
    #[error("{which} ({x}, {y}) is outside the {width}x{height} map")]
    OutOfBounds {
        which: Endpoint,
        x: i64,
        y: i64,
        width: usize,
        height: usize,
    },
    #[error("{which} ({x}, {y}) is on an untraversable pixel")]
    Untraversable { which: Endpoint, x: usize, y: usize },
    #[error("no path from ({}, {}) to ({}, {}): the goal is unreachable", from.0, from.1, to.0, to.1)]
    NoPath {
        from: (usize, usize),
        to: (usize, usize),
    },
    #[error("energy budget {budget} J is below the minimum energy {minimum} J of any path")]
    BudgetBelowMinimum { budget: f64, minimum: f64 },
    #[error("energy budget must be finite and positive, got {0} J")]
    InvalidBudget(f64),
    #[error("turn cost must be finite and non-negative, got {0} J per 45 degrees")]
    InvalidTurnCost(f64),
    #[error(
        "exact budget search stopped at {limit} labels; use the Lagrangian method on maps this large"
    )]
    LabelLimit { limit: usize },
    #[error("path step {index} is invalid: {reason}")]
    InvalidPath { index: usize, reason: String },
}
