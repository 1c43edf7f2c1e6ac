//! The benchmark case shared with the scikit-learn peer (`experiments/gp_sklearn.py`,
//! `bench_case` and `truth` there), so both tools fit the same measurements and are scored
//! against the same map.

use crate::error::Result;
use crate::kernel::Observations;

/// `n` pixels of a `size`-square map at `gsd_m` on the R2 low-discrepancy sequence, each
/// measured as [`bench_truth`] plus a deterministic pseudo-noise of at most 1.5 J/m.
pub fn bench_case(n: usize, size: usize, gsd_m: f64) -> Result<Observations> {
    let g = 1.324_717_957_244_746_f64;
    let (a1, a2) = (1.0 / g, 1.0 / (g * g));
    let (points, values) = (0..n)
        .map(|i| {
            let k = (i + 1) as f64;
            let px = (((0.5 + a1 * k) % 1.0) * size as f64).floor() as usize;
            let py = (((0.5 + a2 * k) % 1.0) * size as f64).floor() as usize;
            let h = (i as f64 * 12.9898).sin() * 43758.5453;
            let noise = 3.0 * ((h - h.floor()) - 0.5);
            let centre = [(px as f64 + 0.5) * gsd_m, (py as f64 + 0.5) * gsd_m];
            (centre, bench_truth(px, py) + noise)
        })
        .unzip();
    Observations::new(points, values)
}

/// The case's true e (J/m) at pixel (`px`, `py`): three classes in 64 px squares (the
/// reference's Rover costs) plus a smooth term of +-10 J/m.
pub fn bench_truth(px: usize, py: usize) -> f64 {
    let class = (px / 64 + py / 64) % 3;
    let base = [117.0, 185.0, 250.0][class];
    base + 10.0 * (px as f64 / 17.0).sin() * (py as f64 / 23.0).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_case_measures_its_truth_within_the_noise() {
        let obs = bench_case(500, 256, 0.1).unwrap();
        assert_eq!(obs.len(), 500);
        for (p, v) in obs.points().iter().zip(obs.values()) {
            let (px, py) = ((p[0] / 0.1) as usize, (p[1] / 0.1) as usize);
            assert!((v - bench_truth(px, py)).abs() <= 1.5, "{p:?}: {v}");
        }
    }
}
