//! Energy-optimal paths on energy-cost maps. This crate will hold Dijkstra, A*, cost fields,
//! the shortest-path baseline, budgets and turn costs; for now it holds the grid model they
//! share: 8-connected moves and their energy.

/// The eight moves of the grid: (dx, dy, length in pixels).
pub const MOVES: [(i32, i32, f64); 8] = [
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 1, std::f64::consts::SQRT_2),
    (1, -1, std::f64::consts::SQRT_2),
    (-1, 1, std::f64::consts::SQRT_2),
    (-1, -1, std::f64::consts::SQRT_2),
];

/// Energy (J) of one move between neighbours with unit-distance energies `e_from` and `e_to`
/// (J/m): the step length in metres times the mean of the two.
pub fn step_energy(e_from: f32, e_to: f32, length_px: f64, gsd_m: f64) -> f64 {
    length_px * gsd_m * 0.5 * (e_from as f64 + e_to as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_energy_is_length_times_mean() {
        assert_eq!(step_energy(100.0, 200.0, 1.0, 0.5), 75.0);
        let diag = MOVES[4].2;
        assert!((step_energy(100.0, 100.0, diag, 1.0) - 100.0 * 2f64.sqrt()).abs() < 1e-9);
    }
}
