//! What a suggestion is asked with (belief, budget, rule, options) and what it returns.

use serde::{Deserialize, Serialize};

use energymap_data::Transect;
use energymap_grid::Grid;

/// What the planner knows: per-pixel e (J/m) for driving costs (NaN = untraversable, never
/// driven), where a transect may lie, and the expected absolute error of the map (J/m) that
/// measurements would reduce.
#[derive(Debug, Clone, Copy)]
pub struct Belief<'a> {
    /// Predicted unit-distance energy (J/m); NaN marks walls.
    pub energy: &'a Grid<f32>,
    /// Where a transect may lie (traversable ground the robot may measure on).
    pub transect_ok: &'a Grid<bool>,
    /// Expected absolute error of the predicted map (J/m); NaN, infinite or negative counts
    /// as 0.
    pub expected_error: &'a Grid<f32>,
    /// Ground sample distance (m/px).
    pub gsd_m: f64,
    /// Pixels the map prices as one (terrain classes, or colour clusters from
    /// [`kmeans_groups`](crate::kmeans_groups)): a share of each pixel's expected error
    /// ([`SuggestOptions::group_share`]) goes with a measurement anywhere in its group, with
    /// diminishing returns per group. `None`: the neighbourhood alone.
    pub groups: Option<&'a Grid<u16>>,
}

/// A cap on the whole route (travel and transects, no return to the start).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Budget {
    /// Metres driven.
    Metres(f64),
    /// Joules spent, on the belief's energy map.
    Joules(f64),
}

impl Budget {
    /// The unit it is counted in.
    pub fn unit(&self) -> Unit {
        match self {
            Self::Metres(_) => Unit::Metres,
            Self::Joules(_) => Unit::Joules,
        }
    }

    /// The amount, in [`Budget::unit`].
    pub fn amount(&self) -> f64 {
        match *self {
            Self::Metres(v) | Self::Joules(v) => v,
        }
    }
}

/// Metres or joules: the unit of a budget or of a cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    /// Metres driven.
    Metres,
    /// Joules spent.
    Joules,
}

impl std::fmt::Display for Unit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Metres => "m",
            Self::Joules => "J",
        })
    }
}

/// How the next transect is chosen; the simpler rules are the study's comparisons.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// The reference's draw: uniform over the valid, affordable candidates (seeded), no travel
    /// in the choice.
    Random {
        /// Seed of the draw.
        seed: u64,
    },
    /// Largest summed expected error along the transect's own pixels, no travel, no
    /// neighbourhood (the "max variance" rule, used with a GP's sd or the network's spread).
    MaxUncertainty,
    /// Expected error reduction over the transect and its neighbourhood per metre (or joule) of
    /// travel and transect, greedy with diminishing returns and optional look-ahead.
    Gain {
        /// The cost the reduction is divided by; travel follows the cheapest paths in it.
        per: Per,
        /// First picks (the best by ratio) that get a one-step look-ahead each round: each is
        /// scored with the best second pick after it, its travel the straight line from the
        /// first's exit. 0 is plain greedy; the last leg is always chosen greedily.
        lookahead: usize,
    },
}

/// The cost a [`Rule::Gain`] divides by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Per {
    /// Metres driven (travel along shortest paths).
    Metre,
    /// Joules spent (travel along least-energy paths).
    Joule,
}

impl Per {
    /// The unit of this cost.
    pub fn unit(&self) -> Unit {
        match self {
            Self::Metre => Unit::Metres,
            Self::Joule => Unit::Joules,
        }
    }
}

/// Candidate geometry, the neighbourhood model and the rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuggestOptions {
    /// Transects to propose (K).
    pub count: usize,
    /// Candidate lengths (px), each at least 1.
    pub lengths: Vec<usize>,
    /// Candidate starts lie every `stride_px` pixels in x and y.
    pub stride_px: usize,
    /// Half-width (px) of the neighbourhood a transect informs, around its bounding box.
    pub reach_px: usize,
    /// Share of a neighbour's expected error a transect removes, in [0, 1].
    pub neighbour_reduction: f32,
    /// How each transect is chosen.
    pub rule: Rule,
    /// With [`Belief::groups`]: the share of each pixel's expected error that a measurement
    /// anywhere in its group removes (the rest only nearby), in [0, 1].
    pub group_share: f32,
    /// Pixels measured in a group after which 1 - 1/e of its share is gone (> 0).
    pub group_scale_px: f32,
}

impl Default for SuggestOptions {
    fn default() -> Self {
        Self {
            count: 4,
            lengths: vec![60, 90, 120],
            stride_px: 4,
            reach_px: 16,
            neighbour_reduction: 0.5,
            rule: Rule::Gain {
                per: Per::Metre,
                lookahead: 0,
            },
            group_share: 0.5,
            group_scale_px: 30.0,
        }
    }
}

/// The proposed transects in driving order, with the route's totals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Suggestion {
    /// One leg per transect: travel to it, then the transect.
    pub legs: Vec<Leg>,
    /// Metres of the whole route (travel and transects).
    pub metres: f64,
    /// Joules of the whole route on the belief's energy map.
    pub joules: f64,
    /// Summed expected error (J/m x pixels) after the existing measurements.
    pub expected_error_before: f64,
    /// The same after the legs, by the neighbourhood model (whatever the rule chose with).
    pub expected_error_after: f64,
}

/// Travel from the previous position to a transect, then the transect.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Leg {
    /// Position in the route, from 0.
    pub order: usize,
    /// The transect as drawn (start at its left or top end).
    pub transect: Transect,
    /// Whether it is driven from its far (right or bottom) end.
    pub reversed: bool,
    /// Cells from the previous position to the transect's entry, both included.
    pub approach: Vec<(usize, usize)>,
    /// Expected error it removes (J/m x pixels), after the legs before it.
    pub gain: f64,
    /// Metres of the approach.
    pub travel_m: f64,
    /// Joules of the approach.
    pub travel_j: f64,
    /// Metres of the transect: (length - 1) x gsd.
    pub transect_m: f64,
    /// Joules of the transect on the energy map.
    pub transect_j: f64,
}

impl Leg {
    /// The transect's pixels in driving order.
    pub fn driven(&self) -> Vec<(usize, usize)> {
        let mut cells: Vec<_> = self.transect.pixels().collect();
        if self.reversed {
            cells.reverse();
        }
        cells
    }

    /// Where the robot stands after it: the transect's exit end.
    pub fn exit(&self) -> (usize, usize) {
        let t = &self.transect;
        if self.reversed || t.length == 0 {
            (t.x, t.y)
        } else {
            match t.orientation {
                energymap_data::Orientation::Horizontal => (t.x + t.length - 1, t.y),
                energymap_data::Orientation::Vertical => (t.x, t.y + t.length - 1),
            }
        }
    }
}

impl Suggestion {
    /// Every cell driven, in order: each approach then its transect, junction cells once.
    pub fn route(&self) -> Vec<(usize, usize)> {
        let mut route: Vec<(usize, usize)> = Vec::new();
        for leg in &self.legs {
            for c in leg.approach.iter().copied().chain(leg.driven()) {
                if route.last() != Some(&c) {
                    route.push(c);
                }
            }
        }
        route
    }

    /// The proposed transects in driving order.
    pub fn transects(&self) -> Vec<Transect> {
        self.legs.iter().map(|l| l.transect).collect()
    }
}
