//! An energy-cost map: what a prediction makes, the planner searches and an evaluation scores.

use crate::error::{Error, Result};
use crate::georef::Georef;
use crate::raster::Grid;

/// Unit-distance energy e (J/m) per pixel, with untraversable ground marked as such rather than
/// by a magic cost, on a known ground sample distance and, for a map of a placed image, where
/// it lies on the ground.
///
/// ```
/// use energymap_grid::{Cell, EnergyMap, Grid};
/// // A map that priced untraversable ground at the reference's 250 J/m.
/// let priced = Grid::from_vec(3, 1, vec![117.0, 250.0, 185.0]).unwrap();
/// let map = EnergyMap::from_priced(priced, 250.0, 0.1).unwrap();
/// assert_eq!(map.cell(1, 0), Cell::Untraversable);
/// assert_eq!(map.cell(2, 0), Cell::Traversable(185.0));
/// assert_eq!(map.priced(300.0).as_slice(), &[117.0, 300.0, 185.0]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct EnergyMap {
    /// J/m; NaN exactly where untraversable.
    values: Grid<f32>,
    gsd_m: f64,
    georef: Option<Georef>,
}

/// One pixel of an [`EnergyMap`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cell {
    /// The robot spends this many J/m here.
    Traversable(f32),
    /// The robot cannot drive here.
    Untraversable,
}

impl EnergyMap {
    /// A map from per-pixel e (J/m), NaN where untraversable. A negative or infinite e is an
    /// error naming the first such pixel, as is a ground sample distance that is not a
    /// positive number.
    pub fn new(values: Grid<f32>, gsd_m: f64) -> Result<Self> {
        if !(gsd_m.is_finite() && gsd_m > 0.0) {
            return Err(Error::Invalid(format!(
                "ground sample distance must be a positive number of metres per pixel, got {gsd_m}"
            )));
        }
        let w = values.width().max(1);
        if let Some((i, e)) = values
            .as_slice()
            .iter()
            .enumerate()
            .find(|(_, e)| e.is_infinite() || **e < 0.0)
        {
            return Err(Error::Invalid(format!(
                "pixel ({}, {}) has e = {e} J/m: an energy map holds non-negative finite values, \
                 NaN where untraversable",
                i % w,
                i / w
            )));
        }
        Ok(Self {
            values,
            gsd_m,
            georef: None,
        })
    }

    /// A map that priced untraversable ground at `untraversable_cost` (the reference's
    /// convention: 250 J/m): values at or above it, and NaN, are untraversable.
    pub fn from_priced(priced: Grid<f32>, untraversable_cost: f32, gsd_m: f64) -> Result<Self> {
        let values = priced.map(|&e| if e >= untraversable_cost { f32::NAN } else { e });
        Self::new(values, gsd_m)
    }

    /// The same map placed on the ground.
    pub fn with_georef(mut self, georef: Option<Georef>) -> Self {
        self.georef = georef;
        self
    }

    /// Width in pixels (columns, the range of `x`).
    pub fn width(&self) -> usize {
        self.values.width()
    }

    /// Height in pixels (rows, the range of `y`).
    pub fn height(&self) -> usize {
        self.values.height()
    }

    /// Ground sample distance: metres of ground per pixel side.
    pub fn gsd_m(&self) -> f64 {
        self.gsd_m
    }

    /// Where the map lies on the ground; `None` for a map of an image that was not placed.
    pub fn georef(&self) -> Option<&Georef> {
        self.georef.as_ref()
    }

    /// The pixel at (x, y); panics outside the map, as indexing does.
    pub fn cell(&self, x: usize, y: usize) -> Cell {
        let e = *self.values.get(x, y);
        if e.is_nan() {
            Cell::Untraversable
        } else {
            Cell::Traversable(e)
        }
    }

    /// Whether the robot can drive on pixel (x, y), which must lie on the map (see
    /// [`Grid::get`]).
    pub fn is_traversable(&self, x: usize, y: usize) -> bool {
        !self.values.get(x, y).is_nan()
    }

    /// e per pixel, NaN where untraversable (what a GeoTIFF map stores, nodata NaN).
    pub fn values(&self) -> &Grid<f32> {
        &self.values
    }

    /// e per pixel with untraversable ground at `untraversable_cost`: how the reference
    /// scores a map and how a robot that drives there anyway pays.
    pub fn priced(&self, untraversable_cost: f32) -> Grid<f32> {
        self.values
            .map(|&e| if e.is_nan() { untraversable_cost } else { e })
    }

    /// Share of the pixels that are untraversable.
    pub fn untraversable_share(&self) -> f64 {
        let n = self.values.len().max(1);
        let blocked = self.values.as_slice().iter().filter(|e| e.is_nan()).count();
        blocked as f64 / n as f64
    }

    /// The per-pixel e (J/m), NaN where untraversable, without a copy.
    pub fn into_values(self) -> Grid<f32> {
        self.values
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_values_and_gsd_are_named() {
        let g = Grid::from_vec(2, 2, vec![1.0, 2.0, -3.0, f32::NAN]).unwrap();
        let e = EnergyMap::new(g, 0.1).unwrap_err().to_string();
        assert!(e.contains("(0, 1)") && e.contains("-3"), "{e}");
        let g = Grid::filled(2, 2, 1.0f32);
        let e = EnergyMap::new(g.clone(), 0.0).unwrap_err().to_string();
        assert!(e.contains("ground sample distance"), "{e}");
        let e = EnergyMap::new(Grid::filled(1, 1, f32::INFINITY), 1.0).unwrap_err();
        assert!(e.to_string().contains("inf"), "{e}");
    }

    #[test]
    fn untraversable_is_typed_and_priced_on_demand() {
        let g = Grid::from_vec(4, 1, vec![100.0, f32::NAN, 250.0, 300.0]).unwrap();
        let m = EnergyMap::from_priced(g, 250.0, 0.5).unwrap();
        let cells: Vec<Cell> = (0..4).map(|x| m.cell(x, 0)).collect();
        assert_eq!(
            cells,
            [
                Cell::Traversable(100.0),
                Cell::Untraversable,
                Cell::Untraversable,
                Cell::Untraversable
            ]
        );
        assert_eq!(m.untraversable_share(), 0.75);
        assert_eq!(m.priced(250.0).as_slice(), &[100.0, 250.0, 250.0, 250.0]);
        assert!(m.values().get(1, 0).is_nan());
        assert_eq!(m.gsd_m(), 0.5);
    }
}
