//! The traversal simulator: the log a robot's power logger would record driving a path over
//! a known energy map. Synthetic datasets ship such logs as raw input for ingestion, and
//! planned paths are judged by ingesting the log of driving them, so that both go through the
//! same arithmetic as a field log.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::measure::LoggingConfig;
use crate::transect::Transect;
use energymap_grid::Grid;

/// One logged sample, position in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LogSample {
    /// Timestamp (s); a simulated log starts at the `start_s` it was given.
    pub time_s: f64,
    /// Position across the image (px from the left edge; a pixel's centre is at +0.5).
    pub x_px: f64,
    /// Position down the image (px from the top edge; a pixel's centre is at +0.5).
    pub y_px: f64,
    /// Battery voltage (V); [`SIMULATED_PACK_V`] in simulated logs.
    pub voltage_v: f64,
    /// Battery current (A): voltage times current is the motor power, e (J/m) times speed.
    pub current_a: f64,
}

/// Battery voltage of simulated logs (V): a 24 V pack, as on both reference robots.
pub const SIMULATED_PACK_V: f64 = 24.0;

/// The log a robot would record driving `drive` at constant speed over `energy` (J/m).
/// See [`simulate_path`].
pub fn simulate_drive<R: Rng + ?Sized>(
    energy: &Grid<f32>,
    drive: &Transect,
    noise_std: f32,
    logging: &LoggingConfig,
    start_s: f64,
    rng: &mut R,
) -> Vec<LogSample> {
    let cells: Vec<(usize, usize)> = drive.pixels().collect();
    simulate_path(energy, &cells, noise_std, logging, start_s, rng)
}

/// The log a robot would record driving through the centres of `cells` (neighbouring
/// pixels) at constant speed over `energy` (J/m): one sample per logging period along the
/// polyline, motor power e x speed with the robot's per-sample noise (J/m) on a 24 V pack,
/// and a last sample at the end. Times start at `start_s`; positions are in pixels. This is
/// the traversal simulator paths are judged with: ingesting the log gives the energy a robot
/// would have spent.
pub fn simulate_path<R: Rng + ?Sized>(
    energy: &Grid<f32>,
    cells: &[(usize, usize)],
    noise_std: f32,
    logging: &LoggingConfig,
    start_s: f64,
    rng: &mut R,
) -> Vec<LogSample> {
    let step = logging.sample_length_px() as f64;
    let noise = Normal::new(0.0, noise_std.max(0.0) as f64).ok();
    let speed = logging.speed_m_per_s as f64;
    let px_time = logging.gsd_m as f64 / speed;
    let mut out = Vec::new();
    let mut sample_at = |x: f64, y: f64, along: f64, rng: &mut R| {
        let (ix, iy) = (x.floor() as usize, y.floor() as usize);
        let e = *energy.get(ix.min(energy.width() - 1), iy.min(energy.height() - 1)) as f64
            + noise.map_or(0.0, |n| n.sample(&mut *rng));
        let power = e.max(0.0) * speed;
        out.push(LogSample {
            time_s: start_s + along * px_time,
            x_px: x,
            y_px: y,
            voltage_v: SIMULATED_PACK_V,
            current_a: power / SIMULATED_PACK_V,
        });
    };
    let Some(&(x0, y0)) = cells.first() else {
        return out;
    };
    let centre = |(x, y): (usize, usize)| (x as f64 + 0.5, y as f64 + 0.5);
    let (mut px, mut py) = centre((x0, y0));
    sample_at(px, py, 0.0, rng);
    // Distance travelled, and distance since the last sample.
    let (mut along, mut since) = (0.0f64, 0.0f64);
    for &c in &cells[1..] {
        let (qx, qy) = centre(c);
        let seg = (qx - px).hypot(qy - py);
        let mut used = 0.0;
        while step > 0.0 && since + (seg - used) >= step {
            used += step - since;
            since = 0.0;
            let t = used / seg;
            sample_at(px + t * (qx - px), py + t * (qy - py), along + used, rng);
        }
        since += seg - used;
        along += seg;
        (px, py) = (qx, qy);
    }
    if since > 1e-9 {
        sample_at(px, py, along, rng);
    }
    out
}
