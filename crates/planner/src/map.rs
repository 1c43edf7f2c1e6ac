//! The planning graph: every traversable pixel a node, 8-connected, stored padded by a blocked
//! border so neighbour moves need no bounds checks.

use energymap_grid::{EnergyMap, Grid};

use crate::error::{Endpoint, PlanError};

/// Moves by heading, counter-clockwise from east in 45-degree steps (y grows downwards).
pub const DIRECTIONS: [(i64, i64); 8] = [
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// Step length in pixels by heading.
pub const STEP_PX: [f64; 8] = [
    1.0,
    std::f64::consts::SQRT_2,
    1.0,
    std::f64::consts::SQRT_2,
    1.0,
    std::f64::consts::SQRT_2,
    1.0,
    std::f64::consts::SQRT_2,
];

/// What marks a pixel untraversable in an energy map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Untraversable {
    /// NaN marks untraversable pixels (otherwise NaN is an invalid cost).
    pub nan: bool,
    /// Values at or above this are untraversable.
    pub threshold: Option<f32>,
    /// How untraversable pixels are treated.
    pub policy: BlockedPolicy,
}

impl Default for Untraversable {
    fn default() -> Self {
        Self {
            nan: true,
            threshold: None,
            policy: BlockedPolicy::Blocked,
        }
    }
}

/// Untraversable pixels are either removed from the graph or kept at a high cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BlockedPolicy {
    /// Left out of the graph: no path enters them.
    Blocked,
    /// Drivable at this cost (J/m), the way the reference assigns 250 J/m.
    HighCost(f32),
}

/// An energy-cost map ready for planning.
#[derive(Debug, Clone)]
pub struct CostMap {
    pub(crate) width: usize,
    pub(crate) height: usize,
    /// Padded row length (`width + 2`).
    pub(crate) stride: usize,
    /// e (J/m) per padded cell; `INFINITY` where blocked (and on the border).
    pub(crate) e: Vec<f32>,
    pub(crate) gsd_m: f64,
    pub(crate) min_e: f64,
    /// Index offsets of the eight moves.
    pub(crate) offsets: [isize; 8],
}

impl CostMap {
    /// The graph of an energy map at its own ground sample distance: its untraversable pixels
    /// left out (`Blocked`) or drivable at a high cost.
    ///
    /// ```
    /// use energymap_grid::{EnergyMap, Grid};
    /// use energymap_planner::{Algorithm, BlockedPolicy, CostMap};
    /// // A wall (NaN) down the middle column, open at the bottom row.
    /// let e = Grid::from_fn(5, 5, |x, y| if x == 2 && y < 4 { f32::NAN } else { 100.0 });
    /// let map = EnergyMap::new(e, 0.5).unwrap();
    /// let costs = CostMap::from_energy_map(&map, BlockedPolicy::Blocked).unwrap();
    /// let p = costs.energy_path((0, 0), (4, 0), Algorithm::AStar).unwrap();
    /// assert!(p.path.cells.contains(&(2, 4)), "around the wall");
    /// assert!((p.stats.energy_j / p.stats.length_m - 100.0).abs() < 1e-6);
    /// ```
    pub fn from_energy_map(map: &EnergyMap, policy: BlockedPolicy) -> Result<Self, PlanError> {
        let untraversable = Untraversable {
            nan: true,
            threshold: None,
            policy,
        };
        Self::new(map.values(), map.gsd_m(), untraversable)
    }

    /// Builds the graph from per-pixel e (J/m) at `gsd_m` metres per pixel.
    pub fn new(
        energy: &Grid<f32>,
        gsd_m: f64,
        untraversable: Untraversable,
    ) -> Result<Self, PlanError> {
        let (w, h) = (energy.width(), energy.height());
        if w == 0 || h == 0 {
            return Err(PlanError::EmptyMap);
        }
        if !(gsd_m.is_finite() && gsd_m > 0.0) {
            return Err(PlanError::InvalidGsd(gsd_m));
        }
        if let Some(t) = untraversable.threshold.filter(|t| !t.is_finite()) {
            return Err(PlanError::InvalidThreshold(t));
        }
        let stride = w + 2;
        let mut e = vec![f32::INFINITY; stride * (h + 2)];
        let mut min_e = f64::INFINITY;
        for (x, y, &v) in energy.iter_xy() {
            let blocked = (v.is_nan() && untraversable.nan)
                || untraversable.threshold.is_some_and(|t| v >= t);
            let cost = if blocked {
                match untraversable.policy {
                    BlockedPolicy::Blocked => f32::INFINITY,
                    // Never cheaper than the map says: a 1000 J/m pixel stays 1000.
                    BlockedPolicy::HighCost(c) if v.is_nan() => c,
                    BlockedPolicy::HighCost(c) => c.max(v),
                }
            } else {
                v
            };
            if cost != f32::INFINITY && !(cost.is_finite() && cost >= 0.0) {
                return Err(PlanError::InvalidCost {
                    x,
                    y,
                    value: if blocked { cost } else { v },
                });
            }
            if cost.is_finite() {
                min_e = min_e.min(cost as f64);
            }
            e[(y + 1) * stride + x + 1] = cost;
        }
        let offsets = move_offsets(stride);
        Ok(Self {
            width: w,
            height: h,
            stride,
            e,
            gsd_m,
            min_e: if min_e.is_finite() { min_e } else { 0.0 },
            offsets,
        })
    }

    /// Map width in pixels (columns).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Map height in pixels (rows).
    pub fn height(&self) -> usize {
        self.height
    }

    /// Ground sample distance (m/px) that turns steps into metres.
    pub fn gsd_m(&self) -> f64 {
        self.gsd_m
    }

    /// The smallest e of any traversable pixel (J/m): the A* heuristic's rate.
    pub fn min_e(&self) -> f64 {
        self.min_e
    }

    /// e at a pixel (J/m); `None` if outside or untraversable.
    pub fn e_at(&self, x: usize, y: usize) -> Option<f32> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let v = self.e[self.index(x, y)];
        v.is_finite().then_some(v)
    }

    /// Whether the pixel can be driven on.
    pub fn traversable(&self, x: usize, y: usize) -> bool {
        self.e_at(x, y).is_some()
    }

    /// Checks an endpoint and returns its padded index.
    pub(crate) fn endpoint(&self, which: Endpoint, p: (usize, usize)) -> Result<usize, PlanError> {
        if p.0 >= self.width || p.1 >= self.height {
            return Err(PlanError::OutOfBounds {
                which,
                x: p.0 as i64,
                y: p.1 as i64,
                width: self.width,
                height: self.height,
            });
        }
        if !self.traversable(p.0, p.1) {
            return Err(PlanError::Untraversable {
                which,
                x: p.0,
                y: p.1,
            });
        }
        Ok(self.index(p.0, p.1))
    }

    #[inline]
    pub(crate) fn index(&self, x: usize, y: usize) -> usize {
        (y + 1) * self.stride + x + 1
    }

    #[inline]
    pub(crate) fn cell(&self, i: usize) -> (usize, usize) {
        padded_cell(i, self.stride)
    }

    /// The neighbour reached from `i` by heading `d`, if the move is allowed: the target is
    /// traversable and a diagonal does not cut the corner of a blocked pixel.
    #[inline]
    pub(crate) fn step(&self, i: usize, d: usize) -> Option<usize> {
        let j = (i as isize + self.offsets[d]) as usize;
        if !self.e[j].is_finite() {
            return None;
        }
        if d % 2 == 1 {
            // The two orthogonal moves a diagonal spans: headings d - 1 and d + 1.
            let a = (i as isize + self.offsets[d - 1]) as usize;
            let b = (i as isize + self.offsets[(d + 1) % 8]) as usize;
            if !self.e[a].is_finite() || !self.e[b].is_finite() {
                return None;
            }
        }
        Some(j)
    }

    /// Energy (J) of the move from `i` by heading `d` to `j`: step length (m) x mean e.
    #[inline]
    pub(crate) fn step_energy(&self, i: usize, j: usize, d: usize) -> f64 {
        STEP_PX[d] * self.gsd_m * 0.5 * (self.e[i] as f64 + self.e[j] as f64)
    }

    /// Heading of the move between two neighbouring pixels.
    pub(crate) fn heading(from: (usize, usize), to: (usize, usize)) -> Option<usize> {
        let d = (to.0 as i64 - from.0 as i64, to.1 as i64 - from.1 as i64);
        DIRECTIONS.iter().position(|&m| m == d)
    }

    /// Octile distance between two pixels, in metres.
    pub(crate) fn octile_m(&self, a: (usize, usize), b: (usize, usize)) -> f64 {
        let dx = (a.0 as f64 - b.0 as f64).abs();
        let dy = (a.1 as f64 - b.1 as f64).abs();
        let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
        (hi - lo + lo * std::f64::consts::SQRT_2) * self.gsd_m
    }

    /// Padded cells (for memory figures).
    pub(crate) fn cells(&self) -> usize {
        self.e.len()
    }
}

/// Index offsets of the eight moves in a padded grid with row length `stride`.
pub(crate) fn move_offsets(stride: usize) -> [isize; 8] {
    let s = stride as isize;
    DIRECTIONS.map(|(dx, dy)| dx as isize + dy as isize * s)
}

/// The pixel of padded index `i` (the border adds one row and column on each side).
#[inline]
pub(crate) fn padded_cell(i: usize, stride: usize) -> (usize, usize) {
    (i % stride - 1, i / stride - 1)
}

/// Whether a turn cost (J per 45 degrees) is usable.
pub(crate) fn check_turn_cost(turn_j: f64) -> Result<(), PlanError> {
    if turn_j.is_finite() && turn_j >= 0.0 {
        Ok(())
    } else {
        Err(PlanError::InvalidTurnCost(turn_j))
    }
}
