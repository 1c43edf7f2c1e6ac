//! Judging a planned path as the field would: driving it on the true map with the traversal
//! simulator and integrating the log, and drawing paths over a picture.

use std::path::Path;

use energymap_data::{LoggingConfig, RobotProfile};

use energymap_data::simulate_path;
use energymap_formats::{Telemetry, TelemetryConfig};
use energymap_grid::Grid;
use image::RgbImage;
use rand_chacha::ChaCha8Rng;

use crate::error::Result;

/// What driving a path cost, from the simulated log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Distance driven (m), summed over the log's segments.
    pub length_m: f64,
    /// Energy drawn (J), untraversable cells at the robot's fixed cost.
    pub energy_j: f64,
}

/// Drives `cells` on `truth` (J/m; non-finite where untraversable, where the robot pays its
/// fixed untraversable cost, as the reference prices a wrong map) at 1 m/s, logged at 20 Hz
/// with the robot's noise, and integrates the log as `ingest` would.
pub fn drive(
    truth: &Grid<f32>,
    cells: &[(usize, usize)],
    robot: &RobotProfile,
    gsd_m: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Drive> {
    let logging = LoggingConfig {
        speed_m_per_s: 1.0,
        rate_hz: 20.0,
        gsd_m: gsd_m as f32,
    };
    let cost = robot.untraversable_cost;
    let priced = truth.map(|&e| if e.is_finite() { e } else { cost });
    let log = simulate_path(&priced, cells, robot.noise_std, &logging, 0.0, rng);
    let config = TelemetryConfig {
        gsd_m,
        ..TelemetryConfig::default()
    };
    let t = Telemetry::from_samples(Path::new("simulated traversal"), log, &config)?;
    let (segments, _) = t.segments()?;
    Ok(Drive {
        length_m: segments.iter().map(|s| s.length_m).sum(),
        energy_j: segments.iter().map(|s| s.energy_j).sum(),
    })
}

/// A path's cells (x, y) and the RGB colour it is drawn in.
pub type DrawnPath<'a> = (&'a [(usize, usize)], [u8; 3]);

/// Draws each path's cells over `picture` in its colour, later paths on top, as squares of
/// side `2 * radius + 1`.
pub fn draw_paths(picture: &mut RgbImage, paths: &[DrawnPath<'_>], radius: usize) {
    let r = radius as i64;
    let (w, h) = (i64::from(picture.width()), i64::from(picture.height()));
    for &(cells, colour) in paths {
        for &(x, y) in cells {
            for dy in -r..=r {
                for dx in -r..=r {
                    let (px, py) = (x as i64 + dx, y as i64 + dy);
                    if (0..w).contains(&px) && (0..h).contains(&py) {
                        picture.put_pixel(px as u32, py as u32, image::Rgb(colour));
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn driving_a_straight_path_costs_its_length_times_e() {
        let truth = Grid::filled(40, 5, 150.0f32);
        let cells: Vec<(usize, usize)> = (0..40).map(|x| (x, 2)).collect();
        let robot = RobotProfile {
            noise_std: 0.0,
            ..RobotProfile::builtin("rover").unwrap()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let d = drive(&truth, &cells, &robot, 0.5, &mut rng).unwrap();
        // 39 steps of 0.5 m at 150 J/m, to the simulator's sampling.
        assert!((d.length_m - 19.5).abs() < 0.6, "{d:?}");
        assert!((d.energy_j / d.length_m - 150.0).abs() < 1.0, "{d:?}");
    }

    #[test]
    fn paths_are_drawn_in_order_and_clipped_at_the_edges() {
        let mut img = RgbImage::new(4, 4);
        let a = [(0usize, 0usize), (1, 0)];
        let b = [(1usize, 0usize)];
        draw_paths(&mut img, &[(&a, [255, 0, 0]), (&b, [0, 255, 0])], 0);
        assert_eq!(img.get_pixel(0, 0).0, [255, 0, 0]);
        assert_eq!(
            img.get_pixel(1, 0).0,
            [0, 255, 0],
            "the later path is on top"
        );
        assert_eq!(img.get_pixel(2, 2).0, [0, 0, 0]);
        draw_paths(&mut img, &[(&[(3, 3)], [9, 9, 9])], 1);
        assert_eq!(img.get_pixel(2, 2).0, [9, 9, 9]);
    }
}
