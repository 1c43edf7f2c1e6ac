//! The expected-error field and the summed-area tables that make a candidate's gain and its
//! overlap with measured pixels O(1).

use energymap_grid::Grid;

/// A half-open pixel rectangle `[x0, x1) x [y0, y1)`; empty when `x0 >= x1` or `y0 >= y1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Rect {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl Rect {
    /// The overlap of two rectangles (possibly empty).
    #[inline]
    pub fn intersect(&self, o: &Rect) -> Rect {
        Rect {
            x0: self.x0.max(o.x0),
            y0: self.y0.max(o.y0),
            x1: self.x1.min(o.x1),
            y1: self.y1.min(o.y1),
        }
    }

    /// Whether it holds no pixel.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.x0 >= self.x1 || self.y0 >= self.y1
    }

    /// Pixels it holds.
    #[inline]
    pub fn area(&self) -> usize {
        if self.is_empty() {
            0
        } else {
            (self.x1 - self.x0) * (self.y1 - self.y0)
        }
    }

    /// Grown by `reach` on every side and clipped to a `width` x `height` image.
    #[inline]
    pub fn grown(&self, reach: usize, width: usize, height: usize) -> Rect {
        Rect {
            x0: self.x0.saturating_sub(reach),
            y0: self.y0.saturating_sub(reach),
            x1: (self.x1.saturating_add(reach)).min(width),
            y1: (self.y1.saturating_add(reach)).min(height),
        }
    }
}

/// A summed-area table: `t[(y) * (w + 1) + x]` is the sum over `[0, x) x [0, y)`.
#[derive(Debug, Clone)]
pub(crate) struct Sat<T> {
    w1: usize,
    t: Vec<T>,
}

impl<T> Sat<T>
where
    T: Copy + Default + std::ops::Add<Output = T> + std::ops::Sub<Output = T>,
{
    /// The table of `values` (row-major, `width` per row).
    pub fn new(width: usize, height: usize, values: impl Fn(usize) -> T) -> Self {
        let mut sat = Self {
            w1: width + 1,
            t: vec![T::default(); (width + 1) * (height + 1)],
        };
        sat.rebuild(width, height, values);
        sat
    }

    /// Recomputes the table in place.
    pub fn rebuild(&mut self, width: usize, height: usize, values: impl Fn(usize) -> T) {
        let w1 = self.w1;
        for y in 0..height {
            let mut row = T::default();
            for x in 0..width {
                row = row + values(y * width + x);
                self.t[(y + 1) * w1 + x + 1] = self.t[y * w1 + x + 1] + row;
            }
        }
    }

    /// Sum over a rectangle (0 when empty).
    #[inline]
    pub fn sum(&self, r: &Rect) -> T {
        if r.is_empty() {
            return T::default();
        }
        let w1 = self.w1;
        let (a, b) = (self.t[r.y1 * w1 + r.x1], self.t[r.y0 * w1 + r.x0]);
        let (c, d) = (self.t[r.y0 * w1 + r.x1], self.t[r.y1 * w1 + r.x0]);
        a + b - c - d
    }
}

/// The expected error still to remove, u (J/m per pixel), with its summed-area table.
#[derive(Debug, Clone)]
pub(crate) struct ErrorField {
    width: usize,
    height: usize,
    u: Vec<f64>,
    sat: Sat<f64>,
}

impl ErrorField {
    /// u from the expected error (NaN or negative as 0), with the existing measurements
    /// applied: a measured pixel's u is 0, and u within `reach` of any measured pixel (a square
    /// box) is scaled once by `1 - reduction`.
    pub fn new(expected: &Grid<f32>, measured: &Grid<bool>, reach: usize, reduction: f64) -> Self {
        let (w, h) = (expected.width(), expected.height());
        let m = measured.as_slice();
        let counts = Sat::<u64>::new(w, h, |i| u64::from(m[i]));
        let u: Vec<f64> = expected
            .iter_xy()
            .map(|(x, y, &e)| {
                let e = if e.is_finite() && e > 0.0 {
                    e as f64
                } else {
                    0.0
                };
                let i = y * w + x;
                if m[i] {
                    0.0
                } else if counts.sum(&pixel(x, y).grown(reach, w, h)) > 0 {
                    e * (1.0 - reduction)
                } else {
                    e
                }
            })
            .collect();
        let sat = Sat::new(w, h, |i| u[i]);
        Self {
            width: w,
            height: h,
            u,
            sat,
        }
    }

    /// Sum of u over a rectangle, never below 0 (the table's rounding can dip under it).
    #[inline]
    pub fn sum(&self, r: &Rect) -> f64 {
        self.sat.sum(r).max(0.0)
    }

    /// Sum of u over the whole image.
    pub fn total(&self) -> f64 {
        self.u.iter().sum()
    }

    /// The neighbourhood model's gain of a transect with pixels `own` inside `boxed`, summed
    /// pixel by pixel (exact, O(box)).
    pub fn exact_gain(&self, own: &Rect, boxed: &Rect, reduction: f64) -> f64 {
        let mut gain = 0.0;
        for y in boxed.y0..boxed.y1 {
            for x in boxed.x0..boxed.x1 {
                let v = self.u[y * self.width + x];
                gain += if inside(own, x, y) { v } else { reduction * v };
            }
        }
        gain
    }

    /// The u a transect with pixels `own` inside `boxed` would remove from `region` by the
    /// neighbourhood model, without applying it: what [`ErrorField::apply_model`] takes away.
    #[inline]
    pub fn removed_by(&self, region: &Rect, own: &Rect, boxed: &Rect, reduction: f64) -> f64 {
        (1.0 - reduction) * self.sum(&region.intersect(own))
            + reduction * self.sum(&region.intersect(boxed))
    }

    /// Applies a measured transect by the neighbourhood model: u on `own` to 0, the rest of
    /// `boxed` scaled by `1 - reduction`; then rebuilds the table.
    pub fn apply_model(&mut self, own: &Rect, boxed: &Rect, reduction: f64) {
        for y in boxed.y0..boxed.y1 {
            for x in boxed.x0..boxed.x1 {
                let v = &mut self.u[y * self.width + x];
                *v = if inside(own, x, y) {
                    0.0
                } else {
                    *v * (1.0 - reduction)
                };
            }
        }
        self.rebuild();
    }

    /// Applies a measured transect by the max-uncertainty rule: u on `own` to 0, nothing else.
    pub fn apply_own(&mut self, own: &Rect) {
        for y in own.y0..own.y1 {
            for x in own.x0..own.x1 {
                self.u[y * self.width + x] = 0.0;
            }
        }
        self.rebuild();
    }

    fn rebuild(&mut self) {
        let u = &self.u;
        self.sat.rebuild(self.width, self.height, |i| u[i]);
    }
}

/// Measured (or already proposed) pixels, counted over any segment in O(1).
#[derive(Debug, Clone)]
pub(crate) struct Taken {
    width: usize,
    height: usize,
    mask: Vec<bool>,
    sat: Sat<u64>,
}

impl Taken {
    /// The measured mask.
    pub fn new(measured: &Grid<bool>) -> Self {
        let (w, h) = (measured.width(), measured.height());
        let mask = measured.as_slice().to_vec();
        let sat = Sat::new(w, h, |i| u64::from(mask[i]));
        Self {
            width: w,
            height: h,
            mask,
            sat,
        }
    }

    /// Taken pixels in a rectangle.
    #[inline]
    pub fn count(&self, r: &Rect) -> usize {
        self.sat.sum(r) as usize
    }

    /// Marks a rectangle taken and rebuilds the table.
    pub fn take(&mut self, r: &Rect) {
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                self.mask[y * self.width + x] = true;
            }
        }
        let mask = &self.mask;
        self.sat
            .rebuild(self.width, self.height, |i| u64::from(mask[i]));
    }
}

/// Whether more than 10 % of a transect's `length` pixels are among `overlap`.
#[inline]
pub(crate) fn mostly_taken(overlap: usize, length: usize) -> bool {
    overlap * 10 > length
}

/// The one-pixel rectangle at `(x, y)`.
#[inline]
pub(crate) fn pixel(x: usize, y: usize) -> Rect {
    Rect {
        x0: x,
        y0: y,
        x1: x + 1,
        y1: y + 1,
    }
}

#[inline]
fn inside(r: &Rect, x: usize, y: usize) -> bool {
    x >= r.x0 && x < r.x1 && y >= r.y0 && y < r.y1
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(w: usize, v: &[f64], r: &Rect) -> f64 {
        let mut s = 0.0;
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                s += v[y * w + x];
            }
        }
        s
    }

    #[test]
    fn table_sums_match_brute_force_on_every_rectangle() {
        let (w, h) = (7, 5);
        let v: Vec<f64> = (0..w * h).map(|i| ((i * 37) % 11) as f64 - 3.0).collect();
        let sat = Sat::new(w, h, |i| v[i]);
        for (x0, y0) in [(0, 0), (2, 1), (6, 4)] {
            for (x1, y1) in [(7, 5), (3, 2), (6, 4), (1, 1)] {
                let r = Rect { x0, y0, x1, y1 };
                let want = if r.is_empty() { 0.0 } else { brute(w, &v, &r) };
                assert!((sat.sum(&r) - want).abs() < 1e-9, "{r:?}");
            }
        }
    }

    #[test]
    fn measured_pixels_zero_their_error_and_halve_their_box_once() {
        let e = Grid::filled(9, 9, 4.0_f32);
        let mut m = Grid::filled(9, 9, false);
        m.set(4, 4, true);
        m.set(5, 4, true); // two measured pixels: the box is still scaled once
        let f = ErrorField::new(&e, &m, 1, 0.5);
        let at = |x: usize, y: usize| f.u[y * 9 + x];
        assert_eq!(at(4, 4), 0.0);
        assert_eq!(at(5, 4), 0.0);
        assert_eq!(at(3, 3), 2.0);
        assert_eq!(at(6, 5), 2.0);
        assert_eq!(at(2, 4), 4.0);
        assert_eq!(at(7, 4), 4.0);
    }

    #[test]
    fn nan_and_negative_error_count_as_zero() {
        let e = Grid::from_vec(3, 1, vec![f32::NAN, -2.0, 3.0]).expect("3 values");
        let f = ErrorField::new(&e, &Grid::filled(3, 1, false), 0, 0.5);
        assert_eq!(f.total(), 3.0);
    }

    #[test]
    fn removed_by_predicts_the_update_and_gains_agree() {
        let (w, h) = (20, 16);
        let e = Grid::from_fn(w, h, |x, y| ((x * 7 + y * 3) % 5) as f32 + 0.5);
        let mut f = ErrorField::new(&e, &Grid::filled(w, h, false), 0, 0.5);
        let own = Rect {
            x0: 3,
            y0: 6,
            x1: 13,
            y1: 7,
        };
        let boxed = own.grown(3, w, h);
        let sat_gain = 0.6 * f.sum(&own) + 0.4 * f.sum(&boxed);
        assert!((f.exact_gain(&own, &boxed, 0.4) - sat_gain).abs() < 1e-9);
        let region = Rect {
            x0: 8,
            y0: 2,
            x1: 20,
            y1: 9,
        };
        let (before, total) = (f.sum(&region), f.total());
        let removed = f.removed_by(&region, &own, &boxed, 0.4);
        let gain = f.exact_gain(&own, &boxed, 0.4);
        f.apply_model(&own, &boxed, 0.4);
        assert!((f.sum(&region) - (before - removed)).abs() < 1e-9);
        assert!((f.total() - (total - gain)).abs() < 1e-9);
    }

    #[test]
    fn taken_counts_overlap() {
        let mut t = Taken::new(&Grid::filled(10, 3, false));
        let row = Rect {
            x0: 0,
            y0: 1,
            x1: 10,
            y1: 2,
        };
        t.take(&Rect {
            x0: 8,
            y0: 0,
            x1: 9,
            y1: 3,
        });
        assert_eq!(t.count(&row), 1);
        assert!(!mostly_taken(t.count(&row), 10));
        t.take(&pixel(2, 1));
        assert!(mostly_taken(t.count(&row), 10));
    }
}
