//! How far a map's stated uncertainty can be trusted: intervals calibrated on some images and
//! checked on others (the share of true values inside), the sparsification curve (error left
//! as the most uncertain pixels are dropped, against the oracle that drops the worst), and the
//! reliability of a predicted probability of being untraversable.

use serde::{Deserialize, Serialize};

/// One pixel's prediction with its uncertainty, and the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scored {
    /// Predicted e (J/m).
    pub predicted: f32,
    /// Its stated spread (J/m): a standard deviation, or what stands for one.
    pub spread: f32,
    /// True e (J/m), positive.
    pub truth: f32,
}

/// Symmetric intervals `predicted ± q (spread + floor)`, with `q` chosen on calibration pixels
/// so that the wanted share of them falls inside (split conformal prediction). The floor keeps
/// a pixel whose spread is nil from claiming certainty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IntervalCalibration {
    /// J/m added to every spread.
    pub floor: f32,
    /// Multiplier of the 50 % interval.
    pub q50: f32,
    /// Multiplier of the 90 % interval.
    pub q90: f32,
}

impl IntervalCalibration {
    /// Calibrated on `pixels`; `None` without any.
    pub fn fit(pixels: &[Scored], floor: f32) -> Option<Self> {
        let mut r: Vec<f32> = pixels
            .iter()
            .map(|p| (p.truth - p.predicted).abs() / (p.spread.max(0.0) + floor))
            .filter(|r| r.is_finite())
            .collect();
        if r.is_empty() {
            return None;
        }
        r.sort_by(f32::total_cmp);
        Some(Self {
            floor,
            q50: conformal_quantile(&r, 0.5),
            q90: conformal_quantile(&r, 0.9),
        })
    }

    /// Calibrated on whole images rather than pooled pixels: the pixels of one image are not
    /// exchangeable with another's (an image's errors move together), the images are. Each
    /// image gets its own multipliers; the calibration takes, at each level, split
    /// conformal's quantile over the images' multipliers (for few images, the largest), so
    /// that a new image is covered as well as most calibration images were. `None` without
    /// an image holding pixels.
    pub fn fit_by_image(images: &[&[Scored]], floor: f32) -> Option<Self> {
        let per: Vec<Self> = images
            .iter()
            .filter_map(|px| Self::fit(px, floor))
            .collect();
        if per.is_empty() {
            return None;
        }
        let level = |f: fn(&Self) -> f32, at: f64| {
            let mut q: Vec<f32> = per.iter().map(f).collect();
            q.sort_by(f32::total_cmp);
            conformal_quantile(&q, at)
        };
        Some(Self {
            floor,
            q50: level(|c| c.q50, 0.5),
            q90: level(|c| c.q90, 0.9),
        })
    }

    /// The shares of `pixels` whose truth lies inside the 50 % and the 90 % interval.
    pub fn coverage(&self, pixels: &[Scored]) -> (f64, f64) {
        if pixels.is_empty() {
            return (f64::NAN, f64::NAN);
        }
        let inside = |q: f32| {
            pixels
                .iter()
                .filter(|p| (p.truth - p.predicted).abs() <= q * (p.spread.max(0.0) + self.floor))
                .count() as f64
                / pixels.len() as f64
        };
        (inside(self.q50), inside(self.q90))
    }
}

/// A network's calibration as its checkpoint keeps it: the e-intervals and the Platt scaling
/// of its untraversable probability, with what they were fitted on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The e-intervals `map ± q (spread + floor)`.
    pub interval: IntervalCalibration,
    /// The untraversable probability is read as `sigmoid(a logit(p) + b)`.
    pub probability: Platt,
    /// Pixels the intervals were fitted on.
    pub pixels: u64,
    /// Images (crops) they came from.
    pub images: usize,
    /// What the images were (a folder, a site).
    pub data: String,
    /// Where the spread the intervals scale comes from. Calibrations written before there
    /// was a choice are the 8 views'.
    #[serde(default)]
    pub spread: SpreadSource,
}

/// Where a map's spread of e comes from: each costs a different number of forward passes
/// and says different things, so a calibration holds only for the source it was fitted on.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SpreadSource {
    /// The standard deviation over the 8 turns and mirrorings (8 forward passes): how much
    /// the answer hangs on the view.
    #[default]
    Views,
    /// A variance head's standard deviation (1 forward pass): where errors were large on
    /// labelled images, learned from the network's own features.
    Head(VarianceHead),
}

impl SpreadSource {
    /// The variance head, if this source uses one.
    pub fn head(&self) -> Option<&VarianceHead> {
        match self {
            Self::Views => None,
            Self::Head(h) => Some(h),
        }
    }

    /// Whether the spread takes the 8 views (and the map is their mean).
    pub fn uses_views(&self) -> bool {
        matches!(self, Self::Views)
    }

    /// A short name for tables and messages.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Views => "views",
            Self::Head(_) => "head",
        }
    }
}

/// A linear head on the network's last decoder features giving the log variance of the
/// normalised e (e / the image's mean measured e), fitted by a Gaussian negative
/// log-likelihood on labelled images with the network frozen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VarianceHead {
    /// One weight per feature channel.
    pub weights: Vec<f32>,
    /// The constant term.
    pub bias: f32,
    /// Pixels it was fitted on.
    pub pixels: u64,
}

/// Platt scaling of a probability: `sigmoid(a logit(p) + b)`. A scale `a` above 1 sharpens an
/// under-confident probability (a temperature of 1 / a); the shift `b` moves its threshold,
/// which a temperature alone cannot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Platt {
    /// Multiplies the logit.
    pub a: f32,
    /// Added to it.
    pub b: f32,
}

impl Platt {
    /// The identity: the probability as it is.
    pub const IDENTITY: Self = Self { a: 1.0, b: 0.0 };

    /// The calibrated probability.
    pub fn apply(&self, p: f32) -> f32 {
        let z = f64::from(self.a) * logit(p) + f64::from(self.b);
        (1.0 / (1.0 + (-z).exp())) as f32
    }
}

impl Calibration {
    /// The half-width (J/m) of the 90 % interval of e at a pixel of this spread.
    pub fn half_width_90(&self, spread: f32) -> f32 {
        self.interval.q90 * (spread.max(0.0) + self.interval.floor)
    }

    /// The calibrated probability of being untraversable.
    pub fn probability(&self, p: f32) -> f32 {
        self.probability.apply(p)
    }
}

/// The Platt scaling most likely on `pairs` (probability, truly untraversable): logistic
/// regression on the logit, by Newton's method. The identity without pairs of both kinds.
pub fn fit_platt(pairs: &[(f32, bool)]) -> Platt {
    let data: Vec<(f64, f64)> = pairs
        .iter()
        .filter(|(p, _)| p.is_finite())
        .map(|&(p, t)| (logit(p), f64::from(u8::from(t))))
        .collect();
    let positives = data.iter().filter(|d| d.1 > 0.5).count();
    if positives == 0 || positives == data.len() {
        return Platt::IDENTITY;
    }
    let (mut a, mut b) = (1.0f64, 0.0f64);
    for _ in 0..50 {
        // Gradient and Hessian of the negative log-likelihood in (a, b).
        let (mut ga, mut gb, mut haa, mut hab, mut hbb) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(z, y) in &data {
            let q = 1.0 / (1.0 + (-(a * z + b)).exp());
            let (r, w) = (q - y, (q * (1.0 - q)).max(1e-12));
            ga += r * z;
            gb += r;
            haa += w * z * z;
            hab += w * z;
            hbb += w;
        }
        let det = haa * hbb - hab * hab;
        if det.abs() < 1e-12 {
            break;
        }
        let (da, db) = ((hbb * ga - hab * gb) / det, (haa * gb - hab * ga) / det);
        a -= da;
        b -= db;
        if da.abs() + db.abs() < 1e-9 {
            break;
        }
    }
    Platt {
        a: a as f32,
        b: b as f32,
    }
}

/// The logit of a probability clamped off 0 and 1.
fn logit(p: f32) -> f64 {
    let p = f64::from(p).clamp(1e-6, 1.0 - 1e-6);
    (p / (1.0 - p)).ln()
}

/// The share of Gaussian intervals `predicted ± z spread` holding the truth, for the 50 % and
/// 90 % intervals (z = 0.674, 1.645): how a posterior standard deviation (the GP's) is read.
pub fn gaussian_coverage(pixels: &[Scored]) -> (f64, f64) {
    if pixels.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let inside = |z: f32| {
        pixels
            .iter()
            .filter(|p| (p.truth - p.predicted).abs() <= z * p.spread.max(0.0))
            .count() as f64
            / pixels.len() as f64
    };
    (inside(0.674_49), inside(1.644_85))
}

/// One point of a sparsification curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sparsified {
    /// Share of the pixels dropped, most uncertain first.
    pub dropped: f64,
    /// Mean absolute relative error of the rest, as a fraction.
    pub mare: f64,
    /// The same when the pixels with the largest error are dropped first: the best any
    /// ordering can do.
    pub oracle_mare: f64,
}

/// The error of what is left as the `steps` shares 0, 1/steps, ... of the most uncertain
/// pixels are dropped. A useful uncertainty gives a falling curve, below the flat one of a
/// random order (the first point) everywhere.
pub fn sparsification(pixels: &[Scored], steps: usize) -> Vec<Sparsified> {
    let rel = |p: &Scored| f64::from((p.truth - p.predicted).abs() / p.truth);
    let mut by_spread: Vec<&Scored> = pixels.iter().collect();
    by_spread.sort_by(|a, b| b.spread.total_cmp(&a.spread));
    let mut by_error: Vec<f64> = pixels.iter().map(rel).collect();
    by_error.sort_by(|a, b| b.total_cmp(a));
    let by_spread: Vec<f64> = by_spread.into_iter().map(rel).collect();
    let n = pixels.len();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    (0..steps.max(1))
        .map(|k| {
            let dropped = k as f64 / steps.max(1) as f64;
            let cut = ((dropped * n as f64) as usize).min(n.saturating_sub(1));
            Sparsified {
                dropped,
                mare: mean(&by_spread[cut..]),
                oracle_mare: mean(&by_error[cut..]),
            }
        })
        .collect()
}

/// One bin of a reliability table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReliabilityBin {
    /// Mean predicted probability in the bin.
    pub predicted: f64,
    /// Share of its pixels that are truly untraversable.
    pub observed: f64,
    /// Pixels in the bin.
    pub pixels: usize,
}

/// Predicted probabilities of being untraversable against how often the ground truly is, in
/// `bins` equal bins of probability; empty bins left out. `pairs` are (probability, truly
/// untraversable).
pub fn reliability(pairs: &[(f32, bool)], bins: usize) -> Vec<ReliabilityBin> {
    let bins = bins.max(1);
    let mut sums = vec![(0.0f64, 0usize, 0usize); bins];
    for &(p, truly) in pairs {
        if !p.is_finite() {
            continue;
        }
        let b = ((p.clamp(0.0, 1.0) * bins as f32) as usize).min(bins - 1);
        sums[b].0 += f64::from(p);
        sums[b].1 += usize::from(truly);
        sums[b].2 += 1;
    }
    sums.into_iter()
        .filter(|s| s.2 > 0)
        .map(|(p, t, n)| ReliabilityBin {
            predicted: p / n as f64,
            observed: t as f64 / n as f64,
            pixels: n,
        })
        .collect()
}

/// The `level` quantile of sorted scores with split conformal's finite-sample correction: the
/// ceil((n + 1) level)-th smallest, so that a new pixel from the same distribution falls
/// inside with probability at least `level`.
fn conformal_quantile(sorted: &[f32], level: f64) -> f32 {
    let n = sorted.len();
    let k = (((n + 1) as f64 * level).ceil() as usize).clamp(1, n);
    sorted[k - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calibrated_intervals_cover_as_asked_and_sparsification_falls() {
        // Errors that grow with the spread: the spread is informative.
        let pixels: Vec<Scored> = (0..2000)
            .map(|i| {
                let spread = 1.0 + (i % 20) as f32;
                let u = ((i * 7919) % 1000) as f32 / 1000.0 - 0.5;
                Scored {
                    predicted: 150.0 + 2.0 * spread * u,
                    spread,
                    truth: 150.0,
                }
            })
            .collect();
        let (calibrate, test) = pixels.split_at(1000);
        let c = IntervalCalibration::fit(calibrate, 1.0).unwrap();
        let (c50, c90) = c.coverage(test);
        assert!((c50 - 0.5).abs() < 0.05, "{c50}");
        assert!((c90 - 0.9).abs() < 0.05, "{c90}");
        let curve = sparsification(&pixels, 10);
        assert_eq!(curve.len(), 10);
        assert!(curve.windows(2).all(|w| w[1].mare <= w[0].mare + 1e-12));
        assert!(curve.iter().all(|p| p.oracle_mare <= p.mare + 1e-12));
        assert!(curve[9].mare < curve[0].mare);
    }

    #[test]
    fn platt_scaling_fixes_an_under_confident_and_shifted_probability() {
        // Ground called 0.3 is untraversable 10 % of the time, ground called 0.6 90 %: the
        // truth is sharper than the probability and its threshold lower.
        let pairs: Vec<(f32, bool)> = (0..1000)
            .map(|i| {
                if i < 500 {
                    (0.3, i % 10 == 0)
                } else {
                    (0.6, i % 10 != 0)
                }
            })
            .collect();
        let p = fit_platt(&pairs);
        assert!((p.apply(0.3) - 0.1).abs() < 0.01, "{}", p.apply(0.3));
        assert!((p.apply(0.6) - 0.9).abs() < 0.01, "{}", p.apply(0.6));
        assert!(p.a > 1.0, "sharpened: {p:?}");
        assert_eq!(fit_platt(&[(0.2, false), (0.4, false)]), Platt::IDENTITY);
        let c = Calibration {
            interval: IntervalCalibration {
                floor: 2.0,
                q50: 0.5,
                q90: 1.5,
            },
            probability: p,
            pixels: 1000,
            images: 1,
            data: "test".into(),
            spread: SpreadSource::Views,
        };
        assert_eq!(c.half_width_90(4.0), 9.0);
        // A calibration written before the spread's source was recorded is the views'.
        let mut old = serde_json::to_value(&c).unwrap();
        old.as_object_mut().unwrap().remove("spread");
        let back: Calibration = serde_json::from_value(old).unwrap();
        assert_eq!(back, c);
        assert!(c.probability(0.6) > 0.85);
    }

    #[test]
    fn calibrating_by_image_covers_an_image_whose_errors_are_larger() {
        // Five images whose errors are 1x to 3x their spread's scale: pooled pixels set q for
        // the typical image, so the worst holds far fewer than 90 %; by image, q is the
        // largest image's (few images), and every image is covered.
        let image = |k: usize| -> Vec<Scored> {
            (0..400)
                .map(|i| {
                    let u = ((i * 7919) % 400) as f32 / 400.0 - 0.5;
                    let scale = 1.0 + 0.5 * k as f32;
                    Scored {
                        predicted: 150.0 + 4.0 * scale * u,
                        spread: 2.0,
                        truth: 150.0,
                    }
                })
                .collect()
        };
        let images: Vec<Vec<Scored>> = (0..5).map(image).collect();
        let refs: Vec<&[Scored]> = images.iter().map(Vec::as_slice).collect();
        let pooled: Vec<Scored> = images.concat();
        let p = IntervalCalibration::fit(&pooled, 0.0).unwrap();
        let b = IntervalCalibration::fit_by_image(&refs, 0.0).unwrap();
        assert!(b.q90 > p.q90);
        assert!(
            p.coverage(&images[4]).1 < 0.8,
            "{:?}",
            p.coverage(&images[4])
        );
        for img in &images {
            assert!(b.coverage(img).1 >= 0.9 - 1e-9, "{:?}", b.coverage(img));
        }
        assert_eq!(IntervalCalibration::fit_by_image(&[], 1.0), None);
    }

    #[test]
    fn reliability_bins_what_it_is_given() {
        let pairs = [(0.05, false), (0.1, false), (0.95, true), (0.9, false)];
        let bins = reliability(&pairs, 2);
        assert_eq!(bins.len(), 2);
        assert_eq!((bins[0].pixels, bins[0].observed), (2, 0.0));
        assert_eq!((bins[1].pixels, bins[1].observed), (2, 0.5));
        assert!(IntervalCalibration::fit(&[], 1.0).is_none());
    }
}
