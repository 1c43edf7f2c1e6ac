//! Sparse energy measurements: simulated robot logs along transects. Their CSV format
//! (`x_px,y_px,e_j_per_m`) is `energymap-formats`'.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::transect::Transect;
use energymap_grid::Grid;

/// Header of a measurements CSV.
pub const MEASUREMENT_COLUMNS: [&str; 3] = ["x_px", "y_px", "e_j_per_m"];

/// One measured pixel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// Column of the pixel (px from the left).
    pub x: usize,
    /// Row of the pixel (px from the top).
    pub y: usize,
    /// Unit-distance energy (J/m).
    pub e: f32,
    /// Distance driven inside this pixel (px); weights the pixel in per-class E/L sums.
    pub length_px: f32,
}

/// The measurements of one image: at most one per pixel, sorted by row then column.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Measurements {
    width: usize,
    height: usize,
    points: Vec<Measurement>,
}

/// How a robot logs: at a fixed rate while driving at constant speed. Each logged sample is the
/// mean unit-distance energy over the stretch driven since the previous one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoggingConfig {
    /// Constant driving speed (m/s).
    pub speed_m_per_s: f32,
    /// Logged samples per second (Hz).
    pub rate_hz: f32,
    /// Ground sample distance (m/px).
    pub gsd_m: f32,
}

impl Default for LoggingConfig {
    /// 1 m/s logged at 5 Hz over 0.1 m/px imagery: one sample every 2 px.
    fn default() -> Self {
        Self {
            speed_m_per_s: 1.0,
            rate_hz: 5.0,
            gsd_m: 0.1,
        }
    }
}

impl LoggingConfig {
    /// Distance between logged samples, in pixels.
    pub fn sample_length_px(&self) -> f32 {
        self.speed_m_per_s / (self.rate_hz * self.gsd_m)
    }
}

impl Measurements {
    /// Checks and normalises points: inside the image, finite and non-negative energy, positive
    /// length; several points on one pixel merge into their length-weighted mean.
    pub fn new(width: usize, height: usize, mut points: Vec<Measurement>) -> Result<Self> {
        for p in &points {
            if p.x >= width || p.y >= height {
                return Err(Error::invalid(format!(
                    "measurement at ({}, {}) lies outside the {width}x{height} image",
                    p.x, p.y
                )));
            }
            if !p.e.is_finite() || p.e < 0.0 {
                return Err(Error::InvalidValue {
                    what: format!("measurement at ({}, {})", p.x, p.y),
                    value: p.e as f64,
                });
            }
            if !(p.length_px.is_finite() && p.length_px > 0.0) {
                return Err(Error::InvalidValue {
                    what: format!("measured length at ({}, {})", p.x, p.y),
                    value: p.length_px as f64,
                });
            }
        }
        points.sort_by_key(|p| (p.y, p.x));
        let mut merged: Vec<Measurement> = Vec::with_capacity(points.len());
        for p in points {
            match merged.last_mut() {
                Some(q) if q.x == p.x && q.y == p.y => {
                    let l = q.length_px + p.length_px;
                    q.e = (q.e * q.length_px + p.e * p.length_px) / l;
                    q.length_px = l;
                }
                _ => merged.push(p),
            }
        }
        Ok(Self {
            width,
            height,
            points: merged,
        })
    }

    /// Builds measurements from per-pixel sums of `e * length` and of `length` (a log
    /// integrated over the pixels it crossed).
    pub fn from_sums(energy_length: &Grid<f64>, length: &Grid<f64>) -> Self {
        Self::from_pixel_sums(
            energy_length.width(),
            energy_length.height(),
            energy_length
                .iter_xy()
                .zip(length.as_slice())
                .map(|((x, y, &el), &l)| ((x, y), (el, l))),
        )
    }

    /// The same from sums of only the pixels a log crossed, `((x, y), (e * length, length))`
    /// in row-major order inside the image: a drive over a large orthophoto then needs memory
    /// for the pixels it crossed, not for the image.
    pub fn from_pixel_sums(
        width: usize,
        height: usize,
        sums: impl IntoIterator<Item = ((usize, usize), (f64, f64))>,
    ) -> Self {
        let points: Vec<Measurement> = sums
            .into_iter()
            .filter(|&(_, (_, l))| l > 0.0)
            .map(|((x, y), (el, l))| Measurement {
                x,
                y,
                e: (el / l) as f32,
                length_px: l as f32,
            })
            .collect();
        debug_assert!(
            points
                .windows(2)
                .all(|w| (w[0].y, w[0].x) < (w[1].y, w[1].x)),
            "sums in row-major order, one per pixel"
        );
        debug_assert!(points.iter().all(|p| p.x < width && p.y < height));
        Self {
            width,
            height,
            points,
        }
    }

    /// Width of the measured image (px).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height of the measured image (px).
    pub fn height(&self) -> usize {
        self.height
    }

    /// The measured pixels, at most one per pixel, row-major (by row, then column).
    pub fn points(&self) -> &[Measurement] {
        &self.points
    }

    /// Number of measured pixels.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether no pixel is measured.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The sparse measurement channel: e where measured, 0 elsewhere.
    pub fn raster(&self) -> Grid<f32> {
        let mut g = Grid::filled(self.width, self.height, 0.0);
        for p in &self.points {
            g.set(p.x, p.y, p.e);
        }
        g
    }

    /// Which pixels are measured.
    pub fn mask(&self) -> Grid<bool> {
        let mut g = Grid::filled(self.width, self.height, false);
        for p in &self.points {
            g.set(p.x, p.y, true);
        }
        g
    }

    /// Length-weighted mean e (J/m); `None` when empty.
    pub fn mean(&self) -> Option<f32> {
        let l: f64 = self.points.iter().map(|p| p.length_px as f64).sum();
        (l > 0.0).then(|| {
            (self
                .points
                .iter()
                .map(|p| (p.e * p.length_px) as f64)
                .sum::<f64>()
                / l) as f32
        })
    }

    /// Every pixel set to the e of its nearest measured pixel (8-connected breadth-first
    /// distance, ties to the first reached): the simplest map a robot's logs give, a
    /// baseline. `None` without measurements.
    pub fn nearest_fill(&self) -> Option<Grid<f32>> {
        if self.points.is_empty() {
            return None;
        }
        let (w, h) = (self.width, self.height);
        let mut out = Grid::filled(w, h, f32::NAN);
        let mut queue = std::collections::VecDeque::with_capacity(w * h);
        for p in &self.points {
            *out.get_mut(p.x, p.y) = p.e;
            queue.push_back((p.x, p.y));
        }
        while let Some((x, y)) = queue.pop_front() {
            let e = *out.get(x, y);
            for (dx, dy) in [
                (-1i64, 0i64),
                (1, 0),
                (0, -1),
                (0, 1),
                (-1, -1),
                (1, -1),
                (-1, 1),
                (1, 1),
            ] {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if out.contains(nx, ny) && out.get(nx as usize, ny as usize).is_nan() {
                    *out.get_mut(nx as usize, ny as usize) = e;
                    queue.push_back((nx as usize, ny as usize));
                }
            }
        }
        Some(out)
    }

    /// Every value multiplied by `k` (the reference's "inputs x2" ablation).
    pub fn scaled(&self, k: f32) -> Self {
        let mut s = self.clone();
        s.points.iter_mut().for_each(|p| p.e *= k);
        s
    }

    /// The measurements inside a window, in the window's coordinates.
    pub fn crop(&self, x0: usize, y0: usize, w: usize, h: usize) -> Self {
        let points = self
            .points
            .iter()
            .filter(|p| p.x >= x0 && p.x < x0 + w && p.y >= y0 && p.y < y0 + h)
            .map(|p| Measurement {
                x: p.x - x0,
                y: p.y - y0,
                ..*p
            })
            .collect();
        Self {
            width: w,
            height: h,
            points,
        }
    }
}

/// Simulates a robot driving each transect over the true map `energy` (J/m) and logging at a
/// fixed rate: every sample is the mean e over its stretch plus Gaussian noise of `noise_std`,
/// and a pixel's value is the overlap-weighted mean of the samples that cover it. Boundaries
/// between classes are therefore blurred over one sample length, as in real logs.
pub fn simulate_transects<R: Rng + ?Sized>(
    energy: &Grid<f32>,
    drives: &[Transect],
    noise_std: f32,
    logging: &LoggingConfig,
    rng: &mut R,
) -> Result<Measurements> {
    let step = logging.sample_length_px();
    if !(step.is_finite() && step > 0.0) {
        return Err(Error::invalid(format!(
            "logging gives a sample length of {step} px; speed, rate and gsd must be positive"
        )));
    }
    let noise = noise_distribution(noise_std)?;
    let (w, h) = (energy.width(), energy.height());
    if let Some(d) = drives.iter().find(|d| !d.fits(w, h)) {
        return Err(Error::invalid(format!(
            "transect {d:?} leaves the {w}x{h} map"
        )));
    }
    let mut el = Grid::filled(w, h, 0.0f64);
    let mut len = Grid::filled(w, h, 0.0f64);
    let step = step as f64;
    for d in drives {
        let pixels: Vec<(usize, usize)> = d.pixels().collect();
        let n = pixels.len() as f64;
        // The first log falls at a random phase, so sample edges do not align with pixels.
        let mut a = -rng.random::<f64>() * step;
        while a < n {
            let (s0, s1) = (a.max(0.0), (a + step).min(n));
            a += step;
            if s1 <= s0 {
                continue;
            }
            let covered = (s0.floor() as usize)..(s1.ceil() as usize);
            let overlap = |i: usize| (s1.min(i as f64 + 1.0) - s0.max(i as f64)).max(0.0);
            let mean = covered
                .clone()
                .map(|i| overlap(i) * *energy.get(pixels[i].0, pixels[i].1) as f64)
                .sum::<f64>()
                / (s1 - s0);
            let logged = (mean + noise.sample(rng)).max(0.0);
            for i in covered {
                let (x, y) = pixels[i];
                let o = overlap(i);
                *el.get_mut(x, y) += o * logged;
                *len.get_mut(x, y) += o;
            }
        }
    }
    Ok(Measurements::from_sums(&el, &len))
}

/// Point measurements at given pixels: true e plus Gaussian noise (for uniform sampling).
pub fn simulate_points<R: Rng + ?Sized>(
    energy: &Grid<f32>,
    pixels: &[(usize, usize)],
    noise_std: f32,
    rng: &mut R,
) -> Result<Measurements> {
    let noise = noise_distribution(noise_std)?;
    let (w, h) = (energy.width(), energy.height());
    if let Some(p) = pixels.iter().find(|p| p.0 >= w || p.1 >= h) {
        return Err(Error::invalid(format!(
            "pixel {p:?} lies outside the {w}x{h} map"
        )));
    }
    let points = pixels
        .iter()
        .map(|&(x, y)| Measurement {
            x,
            y,
            e: (*energy.get(x, y) as f64 + noise.sample(rng)).max(0.0) as f32,
            length_px: 1.0,
        })
        .collect();
    Measurements::new(energy.width(), energy.height(), points)
}

fn noise_distribution(std: f32) -> Result<Normal<f64>> {
    if !(std.is_finite() && std >= 0.0) {
        return Err(Error::InvalidValue {
            what: "measurement noise std".into(),
            value: std as f64,
        });
    }
    Normal::new(0.0, std as f64).map_err(|e| Error::invalid(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transect::Orientation;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn line(len: usize) -> Transect {
        Transect {
            x: 0,
            y: 0,
            orientation: Orientation::Horizontal,
            length: len,
        }
    }

    #[test]
    fn noise_free_constant_map_is_measured_exactly() {
        let energy = Grid::filled(50, 3, 140.0f32);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let m = simulate_transects(
            &energy,
            &[line(50)],
            0.0,
            &LoggingConfig::default(),
            &mut rng,
        )
        .unwrap();
        assert_eq!(m.len(), 50);
        assert!(m.points().iter().all(|p| (p.e - 140.0).abs() < 1e-4));
        let total: f32 = m.points().iter().map(|p| p.length_px).sum();
        assert!((total - 50.0).abs() < 1e-3);
    }

    #[test]
    fn logging_blurs_a_boundary_but_keeps_far_pixels() {
        let energy = Grid::from_fn(40, 1, |x, _| if x < 20 { 100.0 } else { 200.0 });
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let m = simulate_transects(
            &energy,
            &[line(40)],
            0.0,
            &LoggingConfig::default(),
            &mut rng,
        )
        .unwrap();
        let r = m.raster();
        assert!((r.get(5, 0) - 100.0).abs() < 1e-3 && (r.get(35, 0) - 200.0).abs() < 1e-3);
        let (l, h) = (*r.get(19, 0), *r.get(20, 0));
        assert!(l >= 100.0 && h <= 200.0 && l <= h);
    }

    #[test]
    fn duplicates_merge_by_length() {
        let pts = vec![
            Measurement {
                x: 1,
                y: 1,
                e: 100.0,
                length_px: 1.0,
            },
            Measurement {
                x: 1,
                y: 1,
                e: 200.0,
                length_px: 3.0,
            },
        ];
        let m = Measurements::new(4, 4, pts).unwrap();
        assert_eq!(m.len(), 1);
        assert_eq!(m.points()[0].e, 175.0);
    }

    #[test]
    fn nearest_fill_copies_the_closest_measurement() {
        let m = Measurements::new(
            5,
            1,
            vec![
                Measurement {
                    x: 0,
                    y: 0,
                    e: 100.0,
                    length_px: 1.0,
                },
                Measurement {
                    x: 4,
                    y: 0,
                    e: 200.0,
                    length_px: 1.0,
                },
            ],
        )
        .unwrap();
        let g = m.nearest_fill().unwrap();
        assert_eq!(g.as_slice(), &[100.0, 100.0, 100.0, 200.0, 200.0]);
        assert!(
            Measurements::new(2, 2, vec![])
                .unwrap()
                .nearest_fill()
                .is_none()
        );
    }
}
