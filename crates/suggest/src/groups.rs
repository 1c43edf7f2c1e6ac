//! Groups of pixels the map prices as one, and the share of the expected error a measurement
//! anywhere in a group removes from all of it.
//!
//! A network that reads each terrain's cost from the measurements on it (the pooled head
//! takes the mean measurement over each soft segment) learns a class's e from a transect
//! anywhere on that class: a transect across grass nobody drove yet informs every grass pixel
//! of the image, a second one on the same grass little more. The neighbourhood box cannot say
//! so; the group term does, with diminishing returns per group.

use energymap_grid::Grid;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::candidates::Candidate;

/// Groups standing for the terrain classes: `k` clusters of colour and predicted e (the map's
/// e over its mean, weighted by a half against the colour channels in [0, 1]; an
/// unpriced pixel counts as 0).
pub fn colour_groups(rgb: &Grid<[u8; 3]>, map: &Grid<f32>, k: usize, seed: u64) -> Grid<u16> {
    let finite = map.as_slice().iter().filter(|e| e.is_finite());
    let (sum, n) = finite.fold((0.0f64, 0usize), |(s, n), &e| (s + f64::from(e), n + 1));
    let mean = if n > 0 { (sum / n as f64) as f32 } else { 1.0 };
    let features = Grid::from_fn(map.width(), map.height(), |x, y| {
        let p = rgb.get(x, y);
        let e = *map.get(x, y);
        let e = if e.is_finite() {
            0.5 * e / mean.max(1e-3)
        } else {
            0.0
        };
        let c = |v: u8| f32::from(v) / 255.0;
        [c(p[0]), c(p[1]), c(p[2]), e]
    });
    kmeans_groups(&features, k, seed)
}

/// Groups by colour (and whatever else the features carry): k-means with k-means++ seeding
/// from `seed`, fitted on an even subsample of at most 20,000 pixels, every pixel then given
/// its nearest centre. Deterministic for a seed; `k` is capped at 65,535 and at the pixels.
pub fn kmeans_groups<const N: usize>(features: &Grid<[f32; N]>, k: usize, seed: u64) -> Grid<u16> {
    let (w, h) = (features.width(), features.height());
    let all = features.as_slice();
    let k = k.clamp(1, usize::from(u16::MAX)).min(all.len().max(1));
    let every = all.len().div_ceil(20_000).max(1);
    let sample: Vec<[f32; N]> = all.iter().step_by(every).copied().collect();
    let mut centres = seed_centres(&sample, k, seed);
    let mut assigned = vec![0u16; sample.len()];
    for _ in 0..20 {
        let mut changed = false;
        for (a, p) in assigned.iter_mut().zip(&sample) {
            let c = nearest(&centres, p);
            changed |= *a != c;
            *a = c;
        }
        let mut sums = vec![([0.0f64; N], 0usize); centres.len()];
        for (a, p) in assigned.iter().zip(&sample) {
            let s = &mut sums[usize::from(*a)];
            for (acc, v) in s.0.iter_mut().zip(p) {
                *acc += f64::from(*v);
            }
            s.1 += 1;
        }
        for (c, (sum, n)) in centres.iter_mut().zip(sums) {
            if n > 0 {
                for (c, s) in c.iter_mut().zip(sum) {
                    *c = (s / n as f64) as f32;
                }
            }
        }
        if !changed {
            break;
        }
    }
    Grid::from_fn(w, h, |x, y| nearest(&centres, features.get(x, y)))
}

/// Each candidate's pixels per group, stored flat.
#[derive(Debug, Clone, Default)]
pub(crate) struct GroupCounts {
    /// Candidate `i`'s entries are `entries[offsets[i]..offsets[i + 1]]`.
    offsets: Vec<u32>,
    entries: Vec<(u16, u32)>,
}

impl GroupCounts {
    /// Counts the groups along every candidate.
    pub fn new(cands: &[Candidate], groups: &Grid<u16>) -> Self {
        let mut out = Self {
            offsets: Vec::with_capacity(cands.len() + 1),
            entries: Vec::new(),
        };
        out.offsets.push(0);
        let mut local: Vec<(u16, u32)> = Vec::new();
        for c in cands {
            local.clear();
            for (x, y) in c.transect().pixels() {
                let g = *groups.get(x, y);
                match local.iter_mut().find(|(h, _)| *h == g) {
                    Some(e) => e.1 += 1,
                    None => local.push((g, 1)),
                }
            }
            out.entries.extend_from_slice(&local);
            out.offsets.push(out.entries.len() as u32);
        }
        out
    }

    /// Candidate `i`'s (group, pixels) entries.
    #[inline]
    pub fn of(&self, i: usize) -> &[(u16, u32)] {
        &self.entries[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }
}

/// The class-level expected error still to remove, per group.
#[derive(Debug, Clone)]
pub(crate) struct Pools {
    pub pool: Vec<f64>,
    /// Pixels of a group after which 1 - 1/e of its pool is gone.
    pub scale_px: f64,
}

impl Pools {
    /// `share` of each pixel's expected error `u`, pooled by group, less what the pixels
    /// already `measured` in each group removed.
    pub fn new(
        u: &[f64],
        groups: &Grid<u16>,
        measured: &Grid<bool>,
        share: f64,
        scale_px: f64,
    ) -> Self {
        let n = groups
            .as_slice()
            .iter()
            .map(|&g| usize::from(g) + 1)
            .max()
            .unwrap_or(0);
        let mut pool = vec![0.0; n];
        let mut seen = vec![0u32; n];
        for ((&g, &v), &m) in groups.as_slice().iter().zip(u).zip(measured.as_slice()) {
            pool[usize::from(g)] += share * v;
            seen[usize::from(g)] += u32::from(m);
        }
        for (p, &m) in pool.iter_mut().zip(&seen) {
            *p *= kept(m, scale_px);
        }
        Self { pool, scale_px }
    }

    /// What a candidate with these entries would remove.
    #[inline]
    pub fn gain(&self, entries: &[(u16, u32)]) -> f64 {
        entries
            .iter()
            .map(|&(g, t)| self.pool[usize::from(g)] * (1.0 - kept(t, self.scale_px)))
            .sum()
    }

    /// What `second` would remove after `first` had.
    #[inline]
    pub fn gain_after(&self, first: &[(u16, u32)], second: &[(u16, u32)]) -> f64 {
        second
            .iter()
            .map(|&(g, t)| {
                let before = first.iter().find(|e| e.0 == g).map_or(0, |e| e.1);
                self.pool[usize::from(g)]
                    * kept(before, self.scale_px)
                    * (1.0 - kept(t, self.scale_px))
            })
            .sum()
    }

    /// Applies a measured candidate.
    pub fn apply(&mut self, entries: &[(u16, u32)]) {
        for &(g, t) in entries {
            self.pool[usize::from(g)] *= kept(t, self.scale_px);
        }
    }

    /// The pools together.
    pub fn total(&self) -> f64 {
        self.pool.iter().sum()
    }
}

/// The share of a group's pool left after `t` of its pixels are measured.
#[inline]
fn kept(t: u32, scale_px: f64) -> f64 {
    (-f64::from(t) / scale_px.max(f64::MIN_POSITIVE)).exp()
}

/// k-means++ seeding: the first centre drawn uniformly, each next with probability
/// proportional to its squared distance from the nearest centre so far.
fn seed_centres<const N: usize>(sample: &[[f32; N]], k: usize, seed: u64) -> Vec<[f32; N]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let Some(&first) = sample.get(rng.random_range(0..sample.len().max(1))) else {
        return vec![[0.0; N]];
    };
    let mut centres = vec![first];
    let mut d2: Vec<f64> = sample.iter().map(|p| dist2(p, &first)).collect();
    while centres.len() < k {
        let total: f64 = d2.iter().sum();
        if total <= 0.0 {
            break;
        }
        let mut r = rng.random::<f64>() * total;
        let pick = d2.iter().position(|&d| {
            r -= d;
            r <= 0.0
        });
        let c = sample[pick.unwrap_or(sample.len() - 1)];
        for (d, p) in d2.iter_mut().zip(sample) {
            *d = d.min(dist2(p, &c));
        }
        centres.push(c);
    }
    centres
}

#[inline]
fn nearest<const N: usize>(centres: &[[f32; N]], p: &[f32; N]) -> u16 {
    let mut best = (f64::INFINITY, 0u16);
    for (i, c) in centres.iter().enumerate() {
        let d = dist2(p, c);
        if d < best.0 {
            best = (d, i as u16);
        }
    }
    best.1
}

#[inline]
fn dist2<const N: usize>(a: &[f32; N], b: &[f32; N]) -> f64 {
    a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kmeans_separates_two_colours_and_is_seeded() {
        let f = Grid::from_fn(20, 10, |x, _| {
            if x < 10 {
                [0.1f32, 0.8, 0.1]
            } else {
                [0.6, 0.4, 0.2]
            }
        });
        let g = kmeans_groups(&f, 2, 3);
        assert_ne!(g.get(0, 0), g.get(19, 9));
        assert!((0..10).all(|x| g.get(x, 5) == g.get(0, 0)));
        assert_eq!(g.as_slice(), kmeans_groups(&f, 2, 3).as_slice());
    }

    #[test]
    fn pools_shrink_with_diminishing_returns() {
        let groups = Grid::from_fn(4, 1, |x, _| u16::from(x >= 2));
        let measured = Grid::filled(4, 1, false);
        let u = [10.0, 10.0, 4.0, 4.0];
        let mut p = Pools::new(&u, &groups, &measured, 0.5, 2.0);
        assert_eq!(p.pool, vec![10.0, 4.0]);
        let first = [(0u16, 2u32)];
        let g1 = p.gain(&first);
        assert!((g1 - 10.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-12);
        let again = p.gain_after(&first, &first);
        p.apply(&first);
        assert!((p.gain(&first) - again).abs() < 1e-12);
        assert!(
            again < g1,
            "a second transect on the same group removes less"
        );
        assert!(
            p.gain(&[(1, 2)]) > again,
            "now the other group is worth more"
        );
    }
}
