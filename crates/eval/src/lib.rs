//! Error metrics between predicted and ground-truth energy maps, over evaluated pixels only
//! (pixels of `ignore` classes, and NaN truth, never count).

pub mod uncertainty;

pub use uncertainty::{
    Calibration, IntervalCalibration, Platt, ReliabilityBin, Scored, Sparsified, SpreadSource,
    VarianceHead, fit_platt, gaussian_coverage, reliability, sparsification,
};

use energymap_grid::EnergyMap;
use energymap_grid::Grid;
use serde::{Deserialize, Serialize};

/// Errors of one prediction, or of many pooled together.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MapMetrics {
    /// Mean absolute error (J/m).
    pub mae_j_per_m: f64,
    /// Root mean squared error (J/m).
    pub rmse_j_per_m: f64,
    /// Mean absolute relative error, |pred - true| / true, as a fraction (0.02 = 2 %).
    pub mare: f64,
    /// Pixels evaluated.
    pub pixels: usize,
}

/// The reference a map is scored against: the truth (J/m, NaN where there is none) and the
/// pixels that count.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// J/m: the robot's fixed cost on untraversable ground, E/L on measured classes.
    pub map: Grid<f32>,
    /// The pixels scored (not an `ignore` class).
    pub evaluated: Grid<bool>,
}

/// One image's training target as row-major planes (1.0 for yes, 0.0 for no), the form the
/// network learns from: what [`truth_of`] scores maps against.
#[derive(Debug, Clone, Copy)]
pub struct TargetPlanes<'a> {
    /// Image width (px).
    pub width: usize,
    /// Image height (px).
    pub height: usize,
    /// True e over `scale` where `e_weight` is 1.
    pub e: &'a [f32],
    /// 1 on evaluated traversable pixels.
    pub e_weight: &'a [f32],
    /// 1 on untraversable pixels.
    pub untraversable: &'a [f32],
    /// 1 on evaluated pixels.
    pub evaluated: &'a [f32],
    /// J/m per unit of `e` (the image's measurement scale).
    pub scale: f32,
}

/// The truth of a target, as the reference scores maps: untraversable pixels at
/// `untraversable_cost`, evaluated traversable pixels at e x scale, NaN (no truth) elsewhere.
pub fn truth_of(t: &TargetPlanes<'_>, untraversable_cost: f32) -> Truth {
    let n = t.width * t.height;
    let map = (0..n)
        .map(|i| {
            if t.untraversable[i] > 0.5 {
                untraversable_cost
            } else if t.e_weight[i] > 0.5 {
                t.e[i] * t.scale
            } else {
                f32::NAN
            }
        })
        .collect();
    let evaluated = (0..n).map(|i| t.evaluated[i] > 0.5).collect();
    Truth {
        map: Grid::from_vec(t.width, t.height, map).expect("one value per pixel"),
        evaluated: Grid::from_vec(t.width, t.height, evaluated).expect("one flag per pixel"),
    }
}

/// Why metrics could not be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MetricsError {
    /// The prediction, or a mask, is not the size of the ground truth (or of the held-out
    /// measurements).
    #[error("prediction is {pred:?} but ground truth is {truth:?} (width, height)")]
    SizeMismatch {
        /// (width, height) of the offending grid (px): the prediction, or a mask.
        pred: (usize, usize),
        /// (width, height) of the reference (px).
        truth: (usize, usize),
    },
    /// The prediction is NaN or infinite at an evaluated pixel with a valid truth.
    #[error("prediction has a non-finite value {value} at ({x}, {y})")]
    NonFinitePrediction {
        /// Column (px).
        x: usize,
        /// Row (px).
        y: usize,
        /// The offending value.
        value: f32,
    },
    /// Nothing was scored: every pixel was masked out, had no valid truth or was skipped.
    #[error("no pixel to evaluate: every pixel is masked out or has no ground truth")]
    Empty,
}

/// Accumulates absolute, squared and relative errors, so metrics pool exactly over many maps.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MetricsAccumulator {
    abs: f64,
    sq: f64,
    rel: f64,
    n: usize,
}

impl MetricsAccumulator {
    /// Adds every pixel where `evaluate` is true (all when `None`) and the truth is finite and
    /// positive (relative error needs a positive truth).
    pub fn add(
        &mut self,
        pred: &Grid<f32>,
        truth: &Grid<f32>,
        evaluate: Option<&Grid<bool>>,
    ) -> Result<(), MetricsError> {
        let (ps, ts) = (
            (pred.width(), pred.height()),
            (truth.width(), truth.height()),
        );
        if ps != ts || evaluate.is_some_and(|m| (m.width(), m.height()) != ts) {
            return Err(MetricsError::SizeMismatch {
                pred: ps,
                truth: ts,
            });
        }
        for (i, (&p, &t)) in pred.as_slice().iter().zip(truth.as_slice()).enumerate() {
            if !(t.is_finite() && t > 0.0) || evaluate.is_some_and(|m| !m.as_slice()[i]) {
                continue;
            }
            if !p.is_finite() {
                return Err(MetricsError::NonFinitePrediction {
                    x: i % pred.width(),
                    y: i / pred.width(),
                    value: p,
                });
            }
            let d = (p as f64 - t as f64).abs();
            self.abs += d;
            self.sq += d * d;
            self.rel += d / t as f64;
            self.n += 1;
        }
        Ok(())
    }

    /// Adds a predicted [`EnergyMap`] against the reference's ground truth (true e, the
    /// robot's fixed `untraversable_cost` on untraversable ground, NaN where unknown): the map's
    /// untraversable pixels are priced at the same cost, so a wall called ground, or ground
    /// called a wall, counts as the difference, as the reference scores it.
    pub fn add_map(
        &mut self,
        pred: &EnergyMap,
        truth: &Grid<f32>,
        untraversable_cost: f32,
        evaluate: Option<&Grid<bool>>,
    ) -> Result<(), MetricsError> {
        self.add(&pred.priced(untraversable_cost), truth, evaluate)
    }

    /// The pooled metrics.
    pub fn finish(&self) -> Result<MapMetrics, MetricsError> {
        if self.n == 0 {
            return Err(MetricsError::Empty);
        }
        let n = self.n as f64;
        Ok(MapMetrics {
            mae_j_per_m: self.abs / n,
            rmse_j_per_m: (self.sq / n).sqrt(),
            mare: self.rel / n,
            pixels: self.n,
        })
    }
}

/// Metrics of one predicted map against its ground truth.
///
/// ```
/// use energymap_grid::Grid;
/// let truth = Grid::from_vec(2, 1, vec![100.0f32, 200.0]).unwrap();
/// let pred = Grid::from_vec(2, 1, vec![110.0f32, 180.0]).unwrap();
/// let m = energymap_eval::map_metrics(&pred, &truth, None).unwrap();
/// assert!((m.mae_j_per_m - 15.0).abs() < 1e-9);
/// assert!((m.mare - 0.1).abs() < 1e-9, "10 % and 10 %");
/// ```
pub fn map_metrics(
    pred: &Grid<f32>,
    truth: &Grid<f32>,
    evaluate: Option<&Grid<bool>>,
) -> Result<MapMetrics, MetricsError> {
    let mut acc = MetricsAccumulator::default();
    acc.add(pred, truth, evaluate)?;
    acc.finish()
}

/// Pixels within `radius` (in the max-norm) of a pixel of another class. A class boundary
/// is a step in the ground truth, and a network's map is smooth across it, so this is where
/// the errors of a good map concentrate: metrics on and off this mask tell a boundary error
/// from a wrong class value.
pub fn boundary_mask(labels: &Grid<u8>, radius: usize) -> Grid<bool> {
    let (w, h) = (labels.width(), labels.height());
    let l = labels.as_slice();
    let r = radius as i64;
    Grid::from_fn(w, h, |x, y| {
        let here = l[y * w + x];
        (-r..=r).any(|dy| {
            (-r..=r).any(|dx| {
                let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                labels.contains(xx, yy) && l[yy as usize * w + xx as usize] != here
            })
        })
    })
}

/// Where a map's error lies: the four disjoint kinds of evaluated pixel, so the next
/// improvement is chosen from numbers (a network that calls lawn a wall needs another fix than
/// one that blurs class edges).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorBreakdown {
    /// Mean absolute relative error over every evaluated pixel, untraversable ones at their
    /// fixed cost (the study's MARE).
    pub mare: f64,
    /// Truly untraversable pixels the map calls traversable.
    pub missed_untraversable: ErrorPart,
    /// Truly traversable pixels the map calls untraversable.
    pub false_untraversable: ErrorPart,
    /// Traversability right, within the boundary radius of another class.
    pub boundary: ErrorPart,
    /// Traversability right, away from class boundaries.
    pub interior: ErrorPart,
}

/// One kind of pixel of an [`ErrorBreakdown`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorPart {
    /// Share of the evaluated pixels.
    pub pixel_share: f64,
    /// Share of the summed relative error: the parts' shares add up to 1.
    pub error_share: f64,
    /// Mean relative error on these pixels (0 when there are none).
    pub mare: f64,
}

/// Accumulates an [`ErrorBreakdown`] over many maps.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BreakdownAccumulator {
    /// Pixels and summed relative error of: missed, false, boundary, interior.
    parts: [(usize, f64); 4],
}

impl BreakdownAccumulator {
    /// Adds the `evaluated` pixels of one map. `pred` and `truth` are NaN where untraversable
    /// (as the planner reads them), `untraversable_cost` their value for the relative error,
    /// and `boundary` marks the class-boundary pixels ([`boundary_mask`]).
    pub fn add(
        &mut self,
        pred: &Grid<f32>,
        truth: &Grid<f32>,
        evaluated: &Grid<bool>,
        boundary: &Grid<bool>,
        untraversable_cost: f32,
    ) -> Result<(), MetricsError> {
        let ts = (truth.width(), truth.height());
        for other in [
            (pred.width(), pred.height()),
            (evaluated.width(), evaluated.height()),
            (boundary.width(), boundary.height()),
        ] {
            if other != ts {
                return Err(MetricsError::SizeMismatch {
                    pred: other,
                    truth: ts,
                });
            }
        }
        let c = untraversable_cost as f64;
        for i in 0..pred.as_slice().len() {
            if !evaluated.as_slice()[i] {
                continue;
            }
            let (p, t) = (pred.as_slice()[i], truth.as_slice()[i]);
            let (p_blocked, t_blocked) = (p.is_nan(), t.is_nan());
            let (pv, tv) = (
                if p_blocked { c } else { p as f64 },
                if t_blocked { c } else { t as f64 },
            );
            if !(pv.is_finite() && tv.is_finite() && tv > 0.0) {
                if pv.is_finite() {
                    continue; // a truth without a value: nothing to compare with
                }
                return Err(MetricsError::NonFinitePrediction {
                    x: i % pred.width(),
                    y: i / pred.width(),
                    value: p,
                });
            }
            let part = match (t_blocked, p_blocked) {
                (true, false) => 0,
                (false, true) => 1,
                _ if boundary.as_slice()[i] => 2,
                _ => 3,
            };
            self.parts[part].0 += 1;
            self.parts[part].1 += (pv - tv).abs() / tv;
        }
        Ok(())
    }

    /// The pooled breakdown; [`MetricsError::Empty`] when no pixel was added.
    pub fn finish(&self) -> Result<ErrorBreakdown, MetricsError> {
        let n: usize = self.parts.iter().map(|p| p.0).sum();
        if n == 0 {
            return Err(MetricsError::Empty);
        }
        let total: f64 = self.parts.iter().map(|p| p.1).sum();
        let part = |k: usize| {
            let (m, e) = self.parts[k];
            ErrorPart {
                pixel_share: m as f64 / n as f64,
                error_share: if total > 0.0 { e / total } else { 0.0 },
                mare: if m > 0 { e / m as f64 } else { 0.0 },
            }
        };
        Ok(ErrorBreakdown {
            mare: total / n as f64,
            missed_untraversable: part(0),
            false_untraversable: part(1),
            boundary: part(2),
            interior: part(3),
        })
    }
}

/// How well a map agrees with measurements it was not given: held-out transects.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeldoutMetrics {
    /// Mean of |pred - measured| / measured over the held-out measured pixels (a fraction).
    pub mean_relative_error: f64,
    /// Mean |pred - measured| (J/m).
    pub mean_abs_error_j_per_m: f64,
    /// Held-out pixels compared (after skipping).
    pub pixels: usize,
}

/// The reference's held-out transect check (its Fig. 6): the predicted e at every pixel of
/// measurements that were not network inputs, against the measured e there. Pixels whose
/// prediction is not finite (untraversable) or whose measurement is not positive are skipped.
pub fn heldout_consistency(
    pred: &Grid<f32>,
    held_out: &energymap_data::Measurements,
) -> Result<HeldoutMetrics, MetricsError> {
    if (pred.width(), pred.height()) != (held_out.width(), held_out.height()) {
        return Err(MetricsError::SizeMismatch {
            pred: (pred.width(), pred.height()),
            truth: (held_out.width(), held_out.height()),
        });
    }
    let (mut rel, mut abs, mut n) = (0.0f64, 0.0f64, 0usize);
    for m in held_out.points() {
        let p = *pred.get(m.x, m.y);
        if !p.is_finite() || m.e <= 0.0 {
            continue;
        }
        let d = (p as f64 - m.e as f64).abs();
        rel += d / m.e as f64;
        abs += d;
        n += 1;
    }
    if n == 0 {
        return Err(MetricsError::Empty);
    }
    Ok(HeldoutMetrics {
        mean_relative_error: rel / n as f64,
        mean_abs_error_j_per_m: abs / n as f64,
        pixels: n,
    })
}

/// Energy a path planned on a predicted map wastes over the best possible path (planned on
/// the true map), both judged on the true map: percent of the best (0 when it costs nothing).
pub fn regret_pct(best_j: f64, candidate_j: f64) -> f64 {
    if best_j > 0.0 {
        100.0 * (candidate_j - best_j) / best_j
    } else {
        0.0
    }
}

/// The median of finite values (`None` when there is none).
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_energy_map_is_scored_with_its_walls_at_the_robots_cost() {
        // Truth: ground at 100, a wall (the reference's 250), unknown.
        let truth = Grid::from_vec(3, 1, vec![100.0f32, 250.0, f32::NAN]).unwrap();
        // The map calls the ground a wall and the wall ground at 200.
        let e = Grid::from_vec(3, 1, vec![f32::NAN, 200.0, 120.0]).unwrap();
        let map = EnergyMap::new(e, 0.1).unwrap();
        let mut acc = MetricsAccumulator::default();
        acc.add_map(&map, &truth, 250.0, None).unwrap();
        let m = acc.finish().unwrap();
        assert_eq!(m.pixels, 2, "the unknown pixel does not count");
        assert!((m.mae_j_per_m - 100.0).abs() < 1e-9, "150 and 50");
        assert!((m.mare - (1.5 + 0.2) / 2.0).abs() < 1e-9);
    }

    #[test]
    fn boundary_mask_marks_both_sides_of_a_class_edge() {
        // Two classes split at x = 3 of a 6 x 2 map.
        let labels = Grid::from_fn(6, 2, |x, _| u8::from(x >= 3));
        let edge = boundary_mask(&labels, 1);
        let row: Vec<bool> = (0..6).map(|x| edge.as_slice()[x]).collect();
        assert_eq!(row, [false, false, true, true, false, false]);
        let wide = boundary_mask(&labels, 2);
        assert_eq!(wide.as_slice().iter().filter(|&&b| b).count(), 8);
        assert!(
            !boundary_mask(&Grid::filled(4, 4, 7u8), 3)
                .as_slice()
                .iter()
                .any(|&b| b)
        );
    }

    #[test]
    fn breakdown_sorts_pixels_into_four_parts() {
        let nan = f32::NAN;
        // A wall called lawn, lawn called a wall, a boundary pixel and two interior ones.
        let truth = Grid::from_vec(5, 1, vec![nan, 200.0, 100.0, 100.0, 100.0]).unwrap();
        let pred = Grid::from_vec(5, 1, vec![200.0, nan, 150.0, 110.0, 100.0]).unwrap();
        let boundary = Grid::from_vec(5, 1, vec![false, false, true, false, false]).unwrap();
        let all = Grid::filled(5, 1, true);
        let mut acc = BreakdownAccumulator::default();
        acc.add(&pred, &truth, &all, &boundary, 250.0).unwrap();
        let b = acc.finish().unwrap();
        let (missed, false_, edge, inner) = (0.2, 0.25, 0.5, 0.1);
        let total = missed + false_ + edge + inner;
        assert!((b.mare - total / 5.0).abs() < 1e-9);
        assert!((b.missed_untraversable.mare - missed).abs() < 1e-9);
        assert!((b.false_untraversable.error_share - false_ / total).abs() < 1e-9);
        assert!((b.boundary.pixel_share - 0.2).abs() < 1e-12);
        assert!((b.interior.pixel_share - 0.4).abs() < 1e-12);
        assert!((b.interior.mare - 0.05).abs() < 1e-9);
        let shares = [
            b.missed_untraversable,
            b.false_untraversable,
            b.boundary,
            b.interior,
        ];
        assert!((shares.iter().map(|p| p.error_share).sum::<f64>() - 1.0).abs() < 1e-12);
        // The same map against itself has no error, and nothing evaluated is an error.
        let mut same = BreakdownAccumulator::default();
        same.add(&truth, &truth, &all, &boundary, 250.0).unwrap();
        assert_eq!(same.finish().unwrap().mare, 0.0);
        assert_eq!(
            BreakdownAccumulator::default().finish(),
            Err(MetricsError::Empty)
        );
    }

    #[test]
    fn hand_computed_case() {
        let truth = Grid::from_vec(2, 2, vec![100.0f32, 200.0, f32::NAN, 50.0]).unwrap();
        let pred = Grid::from_vec(2, 2, vec![110.0f32, 180.0, 1.0, 50.0]).unwrap();
        let m = map_metrics(&pred, &truth, None).unwrap();
        assert_eq!(m.pixels, 3);
        assert!((m.mae_j_per_m - 10.0).abs() < 1e-12);
        assert!((m.rmse_j_per_m - (500.0f64 / 3.0).sqrt()).abs() < 1e-9);
        assert!((m.mare - (0.1 + 0.1) / 3.0).abs() < 1e-12);
        let mask = Grid::from_vec(2, 2, vec![true, false, true, true]).unwrap();
        let m = map_metrics(&pred, &truth, Some(&mask)).unwrap();
        assert_eq!(m.pixels, 2);
        assert!((m.mare - 0.05).abs() < 1e-12);
    }

    #[test]
    fn errors_are_typed() {
        let a = Grid::filled(2, 2, 1.0f32);
        let b = Grid::filled(3, 2, 1.0f32);
        assert!(matches!(
            map_metrics(&a, &b, None),
            Err(MetricsError::SizeMismatch { .. })
        ));
        let nan = Grid::filled(2, 2, f32::NAN);
        assert_eq!(map_metrics(&a, &nan, None), Err(MetricsError::Empty));
        assert!(matches!(
            map_metrics(&nan, &a, None),
            Err(MetricsError::NonFinitePrediction { x: 0, y: 0, .. })
        ));
    }

    #[test]
    fn heldout_consistency_by_hand() {
        use energymap_data::{Measurement, Measurements};
        let pred = Grid::from_vec(3, 1, vec![110.0f32, f32::NAN, 90.0]).unwrap();
        let m = |x, e| Measurement {
            x,
            y: 0,
            e,
            length_px: 1.0,
        };
        let held = Measurements::new(3, 1, vec![m(0, 100.0), m(1, 100.0), m(2, 120.0)]).unwrap();
        let h = heldout_consistency(&pred, &held).unwrap();
        assert_eq!(h.pixels, 2);
        assert!((h.mean_relative_error - (0.1 + 0.25) / 2.0).abs() < 1e-12);
        assert!((h.mean_abs_error_j_per_m - 20.0).abs() < 1e-12);
        let empty = Measurements::new(3, 1, vec![]).unwrap();
        assert_eq!(heldout_consistency(&pred, &empty), Err(MetricsError::Empty));
    }

    #[test]
    fn regret_and_median_by_hand() {
        assert!((regret_pct(150.0, 165.0) - 10.0).abs() < 1e-12);
        assert_eq!(regret_pct(0.0, 5.0), 0.0);
        assert_eq!(median(&[3.0, f64::NAN, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(&[]), None);
    }
}
