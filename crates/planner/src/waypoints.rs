//! Waypoints a robot's navigation stack can follow: the planned path's cell chain thinned to
//! the few vertices that keep it within a tolerance (Ramer-Douglas-Peucker), with one rule the
//! plain algorithm lacks: a straight leg between two waypoints may not cross an untraversable
//! pixel, so following the legs never drives into an obstacle the path went around.

use crate::map::CostMap;
use crate::path::Path;

impl CostMap {
    /// Indices into `path.cells` of the waypoints: the first and last cell and as few between
    /// as keep every cell within `tolerance_m` of the legs and every leg on traversable ground.
    pub fn waypoints(&self, path: &Path, tolerance_m: f64) -> Vec<usize> {
        let cells = &path.cells;
        if cells.len() <= 2 {
            return (0..cells.len()).collect();
        }
        let tol_px = (tolerance_m / self.gsd_m()).max(0.0);
        let mut keep = vec![false; cells.len()];
        keep[0] = true;
        keep[cells.len() - 1] = true;
        let mut stack = vec![(0usize, cells.len() - 1)];
        while let Some((a, b)) = stack.pop() {
            if b <= a + 1 {
                continue;
            }
            let (far, dist) = farthest(cells, a, b);
            if dist > tol_px || !self.leg_is_clear(cells[a], cells[b]) {
                keep[far] = true;
                stack.push((a, far));
                stack.push((far, b));
            }
        }
        (0..cells.len()).filter(|&i| keep[i]).collect()
    }

    /// Whether the straight leg between two cell centres touches only traversable pixels
    /// (sampled at a quarter pixel, so no pixel it crosses is skipped by more than a corner).
    fn leg_is_clear(&self, from: (usize, usize), to: (usize, usize)) -> bool {
        let (x0, y0) = (from.0 as f64 + 0.5, from.1 as f64 + 0.5);
        let (dx, dy) = (to.0 as f64 - from.0 as f64, to.1 as f64 - from.1 as f64);
        let steps = (4.0 * dx.abs().max(dy.abs())).ceil().max(1.0) as usize;
        (0..=steps).all(|k| {
            let t = k as f64 / steps as f64;
            let (x, y) = (x0 + t * dx, y0 + t * dy);
            self.traversable(x.floor() as usize, y.floor() as usize)
        })
    }
}

/// The cell between `a` and `b` farthest from the chord a-b, and its distance (px).
fn farthest(cells: &[(usize, usize)], a: usize, b: usize) -> (usize, f64) {
    let p = |i: usize| (cells[i].0 as f64, cells[i].1 as f64);
    let ((ax, ay), (bx, by)) = (p(a), p(b));
    let (dx, dy) = (bx - ax, by - ay);
    let len = dx.hypot(dy);
    (a + 1..b)
        .map(|i| {
            let (x, y) = p(i);
            let d = if len == 0.0 {
                (x - ax).hypot(y - ay)
            } else {
                ((x - ax) * dy - (y - ay) * dx).abs() / len
            };
            (i, d)
        })
        .fold((a + 1, -1.0), |best, c| if c.1 > best.1 { c } else { best })
}

#[cfg(test)]
mod tests {
    use energymap_grid::Grid;

    use crate::{Algorithm, CostMap, Untraversable};

    #[test]
    fn a_straight_run_is_two_waypoints_and_legs_avoid_obstacles() {
        let open = Grid::filled(20, 20, 100.0f32);
        let map = CostMap::new(&open, 0.5, Untraversable::default()).unwrap();
        let p = map
            .energy_path((1, 10), (18, 10), Algorithm::AStar)
            .unwrap();
        assert_eq!(map.waypoints(&p.path, 0.1), vec![0, p.path.cells.len() - 1]);

        // A wall with a gap at the bottom: the path bends through it, and no leg may cut the
        // wall's corner even with a generous tolerance.
        let walled = Grid::from_fn(
            20,
            20,
            |x, y| {
                if x == 10 && y < 17 { f32::NAN } else { 100.0 }
            },
        );
        let map = CostMap::new(&walled, 0.5, Untraversable::default()).unwrap();
        let p = map.energy_path((2, 2), (18, 2), Algorithm::AStar).unwrap();
        let w = map.waypoints(&p.path, 50.0);
        assert!(w.len() >= 3, "{w:?}");
        for leg in w.windows(2) {
            assert!(map.leg_is_clear(p.path.cells[leg[0]], p.path.cells[leg[1]]));
        }
        // Within tolerance: every cell lies within it of some leg.
        let w = map.waypoints(&p.path, 1.0);
        let tol_px = 1.0 / 0.5;
        for (i, _) in p.path.cells.iter().enumerate() {
            let leg = w.windows(2).find(|l| l[0] <= i && i <= l[1]).unwrap();
            let (_, d) = super::farthest(&p.path.cells[leg[0]..=leg[1]], 0, leg[1] - leg[0]);
            assert!(d <= tol_px + 1e-9, "cell {i}: {d}");
        }
    }
}
