//! The network's uncertainty scored against the truth, pixel by pixel: what calibration is
//! fitted on (`energymap calibrate`) and what the study checks it with.

use energymap_eval::{Calibration, IntervalCalibration, Scored, SpreadSource, fit_platt};
use energymap_gp_baseline::{GpError, ReconstructOptions, reconstruct};
use energymap_model::{Device, EnergyNet, Example, fit_variance_head};

use crate::measured::Measured;

use crate::error::{PipelineError, Result};

/// J/m added to every spread before it is scaled into an interval: a pixel on which the 8
/// views agree exactly still has the error of the class value itself.
pub const SPREAD_FLOOR: f32 = 2.0;

/// A network's uncertainty on labelled examples, pixel by pixel.
#[derive(Debug, Clone, Default)]
pub struct UncertainPixels {
    /// Evaluated pixels that are truly traversable and that the map calls traversable, with
    /// their spread. Where the map says untraversable its value is the fixed cost, not an e
    /// the spread describes: such a pixel's uncertainty is its probability.
    pub scored: Vec<Scored>,
    /// Every evaluated pixel's probability of being untraversable, and whether it truly is.
    pub traversability: Vec<(f32, bool)>,
    /// Examples they came from.
    pub images: usize,
    /// Where each example's pixels end in `scored`, in order.
    pub ends: Vec<usize>,
}

impl UncertainPixels {
    /// Each example's scored pixels.
    pub fn by_image(&self) -> Vec<&[Scored]> {
        let mut start = 0;
        self.ends
            .iter()
            .map(|&end| {
                let px = &self.scored[start..end];
                start = end;
                px
            })
            .collect()
    }
}

/// Scores `net`'s uncertainty from `spread` on labelled `examples` (the robot's `cost` on
/// untraversable ground), `batch` at a time.
pub fn uncertain_pixels(
    net: &EnergyNet,
    examples: &[Example],
    cost: f32,
    batch: usize,
    spread: &SpreadSource,
    device: &Device,
) -> Result<UncertainPixels> {
    let maps = net.predict_uncertain_from(examples, cost, batch, spread, device)?;
    let mut out = UncertainPixels {
        images: examples.len(),
        ..UncertainPixels::default()
    };
    for (ex, m) in examples.iter().zip(&maps) {
        let truth = ex.truth(cost)?;
        let target = ex.target.as_ref().ok_or_else(|| {
            PipelineError::Invalid("an example without a target cannot be scored".into())
        })?;
        for (i, &u) in target.untraversable.iter().enumerate() {
            if !truth.evaluated.as_slice()[i] {
                continue;
            }
            let blocked = u > 0.5;
            let t = truth.map.as_slice()[i];
            out.traversability
                .push((m.untraversable.as_slice()[i], blocked));
            let called_traversable = m.map.as_slice()[i] < cost;
            if t.is_finite() && !blocked && called_traversable {
                out.scored.push(Scored {
                    predicted: m.map.as_slice()[i],
                    spread: m.spread.as_slice()[i],
                    truth: t,
                });
            }
        }
        out.ends.push(out.scored.len());
    }
    Ok(out)
}

/// The GP's uncertainty on measured crops, pixel by pixel: its posterior sd as the spread,
/// each crop fitted on its own measurements. The GP never calls ground untraversable, so
/// it scores the truly traversable pixels and has no probability to calibrate. A crop with
/// too few measurements to fit is left out.
pub fn gp_uncertain_pixels(
    crops: &Measured,
    gsd_m: f64,
    cost: f32,
    options: &ReconstructOptions,
) -> Result<UncertainPixels> {
    let options = ReconstructOptions {
        variance: true,
        ..options.clone()
    };
    let mut out = UncertainPixels::default();
    for (s, ex) in crops.samples.iter().zip(&crops.examples) {
        let r = match reconstruct(&s.measurements, gsd_m, &options) {
            Ok(r) => r,
            Err(GpError::TooFewMeasurements(_)) => continue,
            Err(e) => return Err(e.into()),
        };
        let Some(variance) = &r.map.variance else {
            continue;
        };
        let truth = ex.truth(cost)?;
        let target = ex.target.as_ref().ok_or_else(|| {
            PipelineError::Invalid("an example without a target cannot be scored".into())
        })?;
        for (i, &u) in target.untraversable.iter().enumerate() {
            let t = truth.map.as_slice()[i];
            if truth.evaluated.as_slice()[i] && u <= 0.5 && t.is_finite() {
                out.scored.push(Scored {
                    predicted: r.map.mean.as_slice()[i],
                    spread: variance.as_slice()[i].max(0.0).sqrt(),
                    truth: t,
                });
            }
        }
        out.images += 1;
        out.ends.push(out.scored.len());
    }
    Ok(out)
}

/// The calibration these pixels give: split-conformal intervals over [`SPREAD_FLOOR`],
/// calibrated image by image ([`IntervalCalibration::fit_by_image`]: pooled pixels, whose
/// errors move together within an image, held 79-84 % of other images' pixels in the 90 %
/// interval where images as the unit held 85-95 %), and
/// the probability's Platt scaling; `data` says what they were. An error without a scored
/// pixel.
pub fn fit_calibration(
    pixels: &UncertainPixels,
    data: &str,
    spread: SpreadSource,
) -> Result<Calibration> {
    let interval =
        IntervalCalibration::fit_by_image(&pixels.by_image(), SPREAD_FLOOR).ok_or_else(|| {
            PipelineError::Invalid(format!(
                "{data}: no evaluated traversable pixel to calibrate the intervals on"
            ))
        })?;
    Ok(Calibration {
        interval,
        probability: fit_platt(&pixels.traversability),
        pixels: pixels.scored.len() as u64,
        images: pixels.images,
        data: data.to_string(),
        spread,
    })
}

/// A calibration whose spread comes from a variance head ([`SpreadSource::Head`]), on
/// labelled `examples` split in two: the head is fitted on every other example from the
/// first, the intervals on the others, so that the intervals are checked on crops the head
/// never saw (crops of one image may fall on both sides). Also returns the pixels the
/// intervals were fitted on.
pub fn fit_head_calibration(
    net: &EnergyNet,
    examples: &[Example],
    cost: f32,
    batch: usize,
    data: &str,
    device: &Device,
) -> Result<(Calibration, UncertainPixels)> {
    if examples.len() < 2 {
        return Err(PipelineError::Invalid(format!(
            "{data}: a variance head's calibration needs at least 2 labelled crops (the head \
             is fitted on half of them, the intervals on the other half); it has {}",
            examples.len()
        )));
    }
    let every_other = |first: usize| -> Vec<Example> {
        examples.iter().skip(first).step_by(2).cloned().collect()
    };
    let (head_part, interval_part) = (every_other(0), every_other(1));
    let spread = SpreadSource::Head(fit_variance_head(net, &head_part, batch, device)?);
    let pixels = uncertain_pixels(net, &interval_part, cost, batch, &spread, device)?;
    Ok((fit_calibration(&pixels, data, spread)?, pixels))
}
