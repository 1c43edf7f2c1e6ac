//! Where the robot measures: the reference's straight transects, and uniform point samples.

use std::ops::RangeInclusive;

use rand::Rng;
use rand::seq::index;
use serde::{Deserialize, Serialize};

use energymap_grid::Grid;

/// Direction of a transect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Orientation {
    /// Runs right from its start, along a row (increasing x).
    Horizontal,
    /// Runs down from its start, along a column (increasing y).
    Vertical,
}

/// A one-pixel-wide straight run starting at `(x, y)` and going `length` pixels right
/// (horizontal) or down (vertical); always inside the image it was drawn for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Transect {
    /// Column of the first pixel (px from the left).
    pub x: usize,
    /// Row of the first pixel (px from the top).
    pub y: usize,
    /// Whether it runs right or down.
    pub orientation: Orientation,
    /// Pixels covered (the reference draws 60 to 120); 0 never fits an image.
    pub length: usize,
}

impl Transect {
    /// The pixels it covers, in driving order.
    pub fn pixels(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..self.length).map(move |i| match self.orientation {
            Orientation::Horizontal => (self.x + i, self.y),
            Orientation::Vertical => (self.x, self.y + i),
        })
    }

    /// Whether it lies inside a `width` x `height` image.
    pub fn fits(&self, width: usize, height: usize) -> bool {
        let (end_x, end_y) = match self.orientation {
            Orientation::Horizontal => (self.x + self.length, self.y + 1),
            Orientation::Vertical => (self.x + 1, self.y + self.length),
        };
        self.length > 0 && end_x <= width && end_y <= height
    }

    /// The maximal pieces of it the robot can actually drive: untraversable pixels split it,
    /// since the robot never measures where it cannot go.
    pub fn drives(&self, measurable: &Grid<bool>) -> Vec<Transect> {
        let mut out = Vec::new();
        let mut run: Option<Transect> = None;
        for (x, y) in self.pixels() {
            if *measurable.get(x, y) {
                match &mut run {
                    Some(r) => r.length += 1,
                    None => {
                        run = Some(Transect {
                            x,
                            y,
                            orientation: self.orientation,
                            length: 1,
                        })
                    }
                }
            } else if let Some(r) = run.take() {
                out.push(r);
            }
        }
        out.extend(run);
        out
    }
}

/// The reference's transect sampling: per image a uniform count, each with a uniform length,
/// orientation and start.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TransectConfig {
    /// Transects per image, drawn uniformly (the reference: 6 to 16).
    pub count: RangeInclusive<usize>,
    /// Length in pixels, drawn uniformly (the reference: 60 to 120), clipped to the image.
    pub length: RangeInclusive<usize>,
    /// Redraws of a start that falls on untraversable terrain before the transect is dropped.
    pub start_tries: usize,
}

impl Default for TransectConfig {
    fn default() -> Self {
        Self {
            count: 6..=16,
            length: 60..=120,
            start_tries: 100,
        }
    }
}

/// Transect-sampling outcome for one image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransectSet {
    /// The planned transects (geometry as drawn).
    pub transects: Vec<Transect>,
    /// The traversable pieces that were driven and measured.
    pub drives: Vec<Transect>,
}

/// Share of an image's pixels that a set of transects measures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Coverage {
    /// Distinct pixels on the planned transects.
    pub planned_pixels: usize,
    /// Distinct pixels actually measured (traversable ones).
    pub measured_pixels: usize,
    /// All pixels of the image (width x height).
    pub total_pixels: usize,
}

impl Coverage {
    /// Measured pixels over all pixels.
    pub fn fraction(&self) -> f64 {
        self.measured_pixels as f64 / self.total_pixels.max(1) as f64
    }

    /// Planned pixels over all pixels (what the reference's 1.5 % refers to).
    pub fn planned_fraction(&self) -> f64 {
        self.planned_pixels as f64 / self.total_pixels.max(1) as f64
    }
}

impl TransectSet {
    /// Draws transects for an image whose measurable pixels are `measurable`. Each start lies on
    /// measurable terrain (redrawn up to `start_tries` times) and each transect is placed so it
    /// fits the image, which keeps the mean coverage at the reference's ~1.5 % at 256x256.
    pub fn sample<R: Rng + ?Sized>(
        measurable: &Grid<bool>,
        config: &TransectConfig,
        rng: &mut R,
    ) -> Self {
        let (w, h) = (measurable.width(), measurable.height());
        let mut transects = Vec::new();
        // Empty ranges (a misconfiguration) draw nothing rather than panic.
        if w == 0 || h == 0 || config.count.is_empty() || config.length.is_empty() {
            return Self::from_transects(transects, measurable);
        }
        let count = rng.random_range(config.count.clone());
        for _ in 0..count {
            let orientation = if rng.random_bool(0.5) {
                Orientation::Horizontal
            } else {
                Orientation::Vertical
            };
            let span = match orientation {
                Orientation::Horizontal => w,
                Orientation::Vertical => h,
            };
            let length = rng.random_range(config.length.clone()).clamp(1, span);
            for _ in 0..config.start_tries.max(1) {
                let along = rng.random_range(0..=span - length);
                let t = match orientation {
                    Orientation::Horizontal => Transect {
                        x: along,
                        y: rng.random_range(0..h),
                        orientation,
                        length,
                    },
                    Orientation::Vertical => Transect {
                        x: rng.random_range(0..w),
                        y: along,
                        orientation,
                        length,
                    },
                };
                if *measurable.get(t.x, t.y) {
                    transects.push(t);
                    break;
                }
            }
        }
        Self::from_transects(transects, measurable)
    }

    /// Splits given transects into their drivable pieces; any that leave the image are dropped.
    pub fn from_transects(mut transects: Vec<Transect>, measurable: &Grid<bool>) -> Self {
        transects.retain(|t| t.fits(measurable.width(), measurable.height()));
        let drives = transects
            .iter()
            .flat_map(|t| t.drives(measurable))
            .collect();
        Self { transects, drives }
    }

    /// Distinct planned and measured pixels.
    pub fn coverage(&self, measurable: &Grid<bool>) -> Coverage {
        let (w, h) = (measurable.width(), measurable.height());
        let count = |ts: &[Transect]| {
            let mut hit = Grid::filled(w, h, false);
            let mut n = 0;
            for (x, y) in ts
                .iter()
                .filter(|t| t.fits(w, h))
                .flat_map(Transect::pixels)
            {
                if !*hit.get(x, y) {
                    hit.set(x, y, true);
                    n += 1;
                }
            }
            n
        };
        Coverage {
            planned_pixels: count(&self.transects),
            measured_pixels: count(&self.drives),
            total_pixels: w * h,
        }
    }
}

/// `round(fraction * width * height)` distinct measurable pixels drawn uniformly (fewer if the
/// image has fewer measurable pixels): the reference's 1 % comparison for the GP baseline.
pub fn uniform_samples<R: Rng + ?Sized>(
    measurable: &Grid<bool>,
    fraction: f64,
    rng: &mut R,
) -> Vec<(usize, usize)> {
    let candidates: Vec<usize> = measurable
        .as_slice()
        .iter()
        .enumerate()
        .filter_map(|(i, &m)| m.then_some(i))
        .collect();
    let wanted = (fraction.clamp(0.0, 1.0) * measurable.len() as f64).round() as usize;
    let n = wanted.min(candidates.len());
    let w = measurable.width();
    let mut picked: Vec<usize> = index::sample(rng, candidates.len(), n)
        .into_iter()
        .map(|k| candidates[k])
        .collect();
    picked.sort_unstable();
    picked.into_iter().map(|i| (i % w, i / w)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn drives_split_at_obstacles() {
        let mut m = Grid::filled(10, 1, true);
        m.set(3, 0, false);
        m.set(4, 0, false);
        m.set(9, 0, false);
        let t = Transect {
            x: 0,
            y: 0,
            orientation: Orientation::Horizontal,
            length: 10,
        };
        let d = t.drives(&m);
        assert_eq!(d.len(), 2);
        assert_eq!((d[0].x, d[0].length), (0, 3));
        assert_eq!((d[1].x, d[1].length), (5, 4));
    }

    #[test]
    fn mean_coverage_is_the_references_one_and_a_half_percent() {
        let m = Grid::filled(256, 256, true);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 400;
        let mean: f64 = (0..n)
            .map(|_| TransectSet::sample(&m, &TransectConfig::default(), &mut rng).coverage(&m))
            .map(|c| c.fraction())
            .sum::<f64>()
            / n as f64;
        assert!((0.0135..0.0160).contains(&mean), "mean coverage {mean}");
    }

    #[test]
    fn uniform_samples_hit_the_fraction_on_measurable_pixels() {
        let m = Grid::from_fn(100, 100, |x, _| x < 50);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let s = uniform_samples(&m, 0.01, &mut rng);
        assert_eq!(s.len(), 100);
        assert!(s.iter().all(|&(x, y)| *m.get(x, y)));
        let mut d = s.clone();
        d.dedup();
        assert_eq!(d.len(), s.len());
    }
}
