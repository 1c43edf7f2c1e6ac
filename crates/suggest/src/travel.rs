//! Travel between transects on the planner's graph: least-energy paths on the belief's energy
//! map, shortest paths on a uniform map of the same walls (1 J/m, so its "energy" is metres).

use energymap_grid::Grid;
use energymap_planner::{BlockedPolicy, CostField, CostMap, Path, PlanError, Untraversable};

use crate::candidates::Candidate;
use crate::types::Unit;

/// The graphs travel is planned on.
#[derive(Debug, Clone)]
pub(crate) struct Travel {
    energy: CostMap,
    /// The uniform map, built only when metres are asked for.
    uniform: Option<CostMap>,
    gsd_m: f64,
    mean_e: f64,
}

/// A leg as driven, with its figures on the energy map.
#[derive(Debug, Clone)]
pub(crate) struct Drive {
    pub approach: Vec<(usize, usize)>,
    pub travel_m: f64,
    pub travel_j: f64,
    pub transect_m: f64,
    pub transect_j: f64,
}

impl Drive {
    /// Travel and transect together, in `unit`.
    pub fn total(&self, unit: Unit) -> f64 {
        match unit {
            Unit::Metres => self.travel_m + self.transect_m,
            Unit::Joules => self.travel_j + self.transect_j,
        }
    }
}

impl Travel {
    /// The graphs of `energy` at `gsd_m` (NaN and infinite pixels are walls); the uniform one
    /// only if `metres`.
    pub fn new(energy: &Grid<f32>, gsd_m: f64, metres: bool) -> Result<Self, PlanError> {
        let walls = Untraversable {
            nan: true,
            threshold: None,
            policy: BlockedPolicy::Blocked,
        };
        let map = CostMap::new(energy, gsd_m, walls)?;
        let uniform = if metres {
            let ones = energy.map(|&e| if e.is_finite() { 1.0 } else { f32::NAN });
            Some(CostMap::new(&ones, gsd_m, walls)?)
        } else {
            None
        };
        let (sum, n) = energy
            .as_slice()
            .iter()
            .filter(|e| e.is_finite())
            .fold((0.0, 0usize), |(s, n), &e| (s + e as f64, n + 1));
        Ok(Self {
            energy: map,
            uniform,
            gsd_m,
            mean_e: if n > 0 { sum / n as f64 } else { 0.0 },
        })
    }

    /// Cost to go from `from` to every pixel, in `unit` (cheapest paths in that unit).
    pub fn field(&self, unit: Unit, from: (usize, usize)) -> Result<CostField, PlanError> {
        match (unit, &self.uniform) {
            (Unit::Metres, Some(uniform)) => uniform.cost_field(from),
            // Not reached: `new` builds the uniform map whenever metres are used.
            _ => self.energy.cost_field(from),
        }
    }

    /// Straight-line cost per pixel of distance in `unit`: the look-ahead's travel estimate.
    pub fn rate_per_px(&self, unit: Unit) -> f64 {
        match unit {
            Unit::Metres => self.gsd_m,
            Unit::Joules => self.gsd_m * self.mean_e,
        }
    }

    /// Drives to a candidate along `field`'s tree and through it, with the exact figures of
    /// both parts on the energy map.
    pub fn drive(
        &self,
        field: &CostField,
        cand: &Candidate,
        reversed: bool,
    ) -> Result<Drive, PlanError> {
        let (entry, _) = cand.ends(reversed);
        let approach = field.path_to(entry)?;
        let travel = self.energy.evaluate(&approach)?;
        let mut cells: Vec<(usize, usize)> = cand.transect().pixels().collect();
        if reversed {
            cells.reverse();
        }
        let transect = self.energy.evaluate(&Path { cells })?;
        Ok(Drive {
            approach: approach.cells,
            travel_m: travel.length_m,
            travel_j: travel.energy_j,
            transect_m: (cand.length as f64 - 1.0) * self.gsd_m,
            transect_j: transect.energy_j,
        })
    }
}
