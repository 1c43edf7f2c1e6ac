//! Energy-optimal paths on energy-cost maps.
//!
//! The grid model: every traversable pixel is a node, 8-connected; a move costs its length
//! (m) times the mean e (J/m) of the two pixels; diagonals never cut the corner of a blocked
//! pixel. On it: Dijkstra, A* and a bidirectional Dijkstra on two cores (same optimal energy),
//! single-source cost fields, the geometric shortest path as the baseline, path evaluation on
//! any map, energy budgets (exact and Lagrangian) and turn costs.

mod bidirectional;
mod budget;
mod error;
mod map;
mod path;
mod search;
mod turn;
mod waypoints;

pub use budget::{BudgetPath, DEFAULT_LABEL_LIMIT};
pub use error::{Endpoint, PlanError};
pub use map::{BlockedPolicy, CostMap, DIRECTIONS, STEP_PX, Untraversable};
pub use path::{Path, PathStats, PlannedPath, ProfilePoint, savings_pct};
pub use search::{Algorithm, CostField};
pub use turn::TurnStats;
