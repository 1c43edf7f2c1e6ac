//! Paths and their evaluation on any map: length, energy, savings and the energy profile.

use serde::{Deserialize, Serialize};

use crate::error::PlanError;
use crate::map::{CostMap, STEP_PX};

/// A path as the pixels it visits, each a neighbour of the one before.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Path {
    /// Pixels (x = column, y = row) from start to goal, both included.
    pub cells: Vec<(usize, usize)>,
}

/// What a path costs on a map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PathStats {
    /// Length (m): steps of 1 or sqrt(2) pixels times the ground sample distance.
    pub length_m: f64,
    /// Energy (J): each step's length times the mean e of its two pixels.
    pub energy_j: f64,
}

/// A planned path with its figures on the map it was planned on.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPath {
    /// The pixels visited, start to goal.
    pub path: Path,
    /// Length and energy re-evaluated by [`CostMap::evaluate`] (turns excluded).
    pub stats: PathStats,
    /// The search's own objective at the goal (energy in J, or length in m for the shortest
    /// path); equals the re-evaluated figure up to rounding.
    pub cost: f64,
    /// Nodes the search settled (a measure of its work).
    pub expanded: usize,
}

/// One point of an energy profile: distance along the path and e there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProfilePoint {
    /// Distance driven from the start (m).
    pub distance_m: f64,
    /// e of this pixel (J/m) as the map holds it: a priced untraversable pixel shows its high
    /// cost.
    pub e_j_per_m: f64,
    /// Energy spent from the start up to here (J).
    pub cumulative_j: f64,
}

/// Energy saved by `candidate` relative to `baseline`, in percent of the baseline (0 when
/// the baseline costs nothing, as for a start equal to the goal).
pub fn savings_pct(baseline_j: f64, candidate_j: f64) -> f64 {
    if baseline_j > 0.0 {
        100.0 * (baseline_j - candidate_j) / baseline_j
    } else {
        0.0
    }
}

impl CostMap {
    /// Length and energy of `path` on this map, with the planner's own step model. Every step
    /// must join neighbours and stay on traversable pixels without cutting blocked corners.
    pub fn evaluate(&self, path: &Path) -> Result<PathStats, PlanError> {
        let mut stats = PathStats {
            length_m: 0.0,
            energy_j: 0.0,
        };
        for p in self.profile(path)? {
            stats.length_m = p.distance_m;
            stats.energy_j = p.cumulative_j;
        }
        Ok(stats)
    }

    /// e along the path at every visited pixel, with distance and energy so far (the
    /// reference's Fig. 11b/12b).
    pub fn profile(&self, path: &Path) -> Result<Vec<ProfilePoint>, PlanError> {
        let Some(&first) = path.cells.first() else {
            return Err(PlanError::InvalidPath {
                index: 0,
                reason: "the path is empty".into(),
            });
        };
        let check = |index: usize, c: (usize, usize)| {
            if self.traversable(c.0, c.1) {
                Ok(self.index(c.0, c.1))
            } else {
                Err(PlanError::InvalidPath {
                    index,
                    reason: format!("({}, {}) is outside the map or untraversable", c.0, c.1),
                })
            }
        };
        let mut i = check(0, first)?;
        let mut out = vec![ProfilePoint {
            distance_m: 0.0,
            e_j_per_m: self.e[i] as f64,
            cumulative_j: 0.0,
        }];
        let (mut dist, mut energy) = (0.0, 0.0);
        for (k, pair) in path.cells.windows(2).enumerate() {
            let j = check(k + 1, pair[1])?;
            let d = CostMap::heading(pair[0], pair[1])
                .filter(|&d| self.step(i, d) == Some(j))
                .ok_or_else(|| PlanError::InvalidPath {
                    index: k + 1,
                    reason: format!(
                        "({}, {}) -> ({}, {}) is not an allowed move",
                        pair[0].0, pair[0].1, pair[1].0, pair[1].1
                    ),
                })?;
            dist += STEP_PX[d] * self.gsd_m;
            energy += self.step_energy(i, j, d);
            out.push(ProfilePoint {
                distance_m: dist,
                e_j_per_m: self.e[j] as f64,
                cumulative_j: energy,
            });
            i = j;
        }
        Ok(out)
    }
}
