//! Candidate transects: every start on the stride grid, both orientations, every length, that
//! lies wholly on measurable ground and is mostly unmeasured; with what driving each costs.

use energymap_data::{Orientation, Transect};
use energymap_grid::Grid;

use crate::field::{Rect, Sat, Taken, mostly_taken};
use crate::types::Unit;

/// One candidate, compact (a 1 Mpx map has some 400 000 of them).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Candidate {
    pub x: u32,
    pub y: u32,
    pub length: u32,
    pub horizontal: bool,
    /// Metres of the transect itself: (length - 1) x gsd.
    pub metres: f64,
    /// Joules of the transect itself on the energy map (the planner's step model).
    pub joules: f64,
}

impl Candidate {
    /// The transect as drawn.
    pub fn transect(&self) -> Transect {
        Transect {
            x: self.x as usize,
            y: self.y as usize,
            orientation: if self.horizontal {
                Orientation::Horizontal
            } else {
                Orientation::Vertical
            },
            length: self.length as usize,
        }
    }

    /// Its pixels as a rectangle, one pixel wide.
    #[inline]
    pub fn own(&self) -> Rect {
        let (x, y, n) = (self.x as usize, self.y as usize, self.length as usize);
        if self.horizontal {
            Rect {
                x0: x,
                y0: y,
                x1: x + n,
                y1: y + 1,
            }
        } else {
            Rect {
                x0: x,
                y0: y,
                x1: x + 1,
                y1: y + n,
            }
        }
    }

    /// Its first (left or top) pixel.
    #[inline]
    pub fn first(&self) -> (usize, usize) {
        (self.x as usize, self.y as usize)
    }

    /// Its last (right or bottom) pixel.
    #[inline]
    pub fn last(&self) -> (usize, usize) {
        let n = self.length as usize - 1;
        if self.horizontal {
            (self.x as usize + n, self.y as usize)
        } else {
            (self.x as usize, self.y as usize + n)
        }
    }

    /// The end it is entered at and the end it leaves by.
    #[inline]
    pub fn ends(&self, reversed: bool) -> ((usize, usize), (usize, usize)) {
        if reversed {
            (self.last(), self.first())
        } else {
            (self.first(), self.last())
        }
    }

    /// What driving it costs in `unit`.
    #[inline]
    pub fn cost(&self, unit: Unit) -> f64 {
        match unit {
            Unit::Metres => self.metres,
            Unit::Joules => self.joules,
        }
    }
}

/// All candidates, in a fixed order (rows of starts, then columns, then horizontal before
/// vertical, then shorter before longer): the order that breaks ties.
pub(crate) fn enumerate(
    energy: &Grid<f32>,
    transect_ok: &Grid<bool>,
    measured: &Taken,
    lengths: &[usize],
    stride: usize,
    gsd_m: f64,
) -> Vec<Candidate> {
    let (w, h) = (energy.width(), energy.height());
    let e = energy.as_slice();
    let ok: Vec<bool> = transect_ok
        .as_slice()
        .iter()
        .zip(e)
        .map(|(&ok, &v)| ok && v.is_finite() && v >= 0.0)
        .collect();
    let (right, down) = runs(&ok, w, h);
    // Sums of e over any rectangle, for a transect's joules in O(1).
    let sums = Sat::new(w, h, |i| if ok[i] { e[i] as f64 } else { 0.0 });
    let max_len = lengths.iter().copied().max().unwrap_or(0);
    let mut out = Vec::new();
    for y in (0..h).step_by(stride) {
        for x in (0..w).step_by(stride) {
            let i = y * w + x;
            for horizontal in [true, false] {
                let run = if horizontal { right[i] } else { down[i] } as usize;
                for &n in lengths.iter().filter(|&&n| n <= run.min(max_len)) {
                    let mut c = Candidate {
                        x: x as u32,
                        y: y as u32,
                        length: n as u32,
                        horizontal,
                        metres: (n - 1) as f64 * gsd_m,
                        joules: 0.0,
                    };
                    if mostly_taken(measured.count(&c.own()), n) {
                        continue;
                    }
                    let (a, b) = (c.first(), c.last());
                    let sum = sums.sum(&c.own());
                    let ends = 0.5 * (e[a.1 * w + a.0] as f64 + e[b.1 * w + b.0] as f64);
                    c.joules = gsd_m * (sum - ends).max(0.0);
                    out.push(c);
                }
            }
        }
    }
    out
}

/// Consecutive usable pixels from each pixel rightwards and downwards (0 on unusable ones).
fn runs(ok: &[bool], w: usize, h: usize) -> (Vec<u32>, Vec<u32>) {
    let mut right = vec![0u32; w * h];
    let mut down = vec![0u32; w * h];
    for y in (0..h).rev() {
        for x in (0..w).rev() {
            let i = y * w + x;
            if ok[i] {
                right[i] = 1 + if x + 1 < w { right[i + 1] } else { 0 };
                down[i] = 1 + if y + 1 < h { down[i + w] } else { 0 };
            }
        }
    }
    (right, down)
}
