//! Network inputs and targets in network units.
//!
//! Scale-aware normalisation: the measurement channel and the target are divided by the
//! image's mean measured e (its *scale*), and the output is multiplied back. The network thus
//! reads relative costs from the measurements, and its response is exactly proportional to
//! them: doubling every measurement doubles the map, and constant measurements give back that
//! constant wherever the network sees no reason for contrast. Untraversable terrain, whose
//! fixed cost does not scale with the robot, is a separate output: a logit per pixel.

use energymap_data::{ClassTable, LabelMap, Measurements};
use energymap_eval::{TargetPlanes, Truth, truth_of};

use energymap_grid::Grid;
use image::RgbImage;

use crate::error::{ModelError, Result};

/// RGB is mapped to `(v / 255 - 0.5) / 0.25`, about [-2, 2].
pub const RGB_MEAN: f32 = 0.5;
/// The divisor of that mapping (see [`RGB_MEAN`]).
pub const RGB_STD: f32 = 0.25;

/// One image's network input, and its targets when it is for training.
#[derive(Debug, Clone, PartialEq)]
pub struct Example {
    /// Image width (px).
    pub width: usize,
    /// Image height (px).
    pub height: usize,
    /// Channel-major planes: R, G, B (normalised), then measurements / scale (0 unmeasured).
    pub input: Vec<f32>,
    /// Mean measured e of the image (J/m).
    pub scale: f32,
    /// The training targets; `None` for an input to predict from.
    pub target: Option<Target>,
}

/// Per-pixel training targets, row-major planes of `width * height`.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// True e / scale where `e_weight` is 1, else 0.
    pub e: Vec<f32>,
    /// 1 on evaluated traversable pixels: the pixels the e loss is taken over.
    pub e_weight: Vec<f32>,
    /// 1 on untraversable pixels.
    pub untraversable: Vec<f32>,
    /// 1 on evaluated pixels (not an `ignore` class): the pixels the untraversable loss counts.
    pub evaluated: Vec<f32>,
}

impl Example {
    /// The truth (J/m) and scored pixels of an example with targets: see
    /// [`energymap_eval::truth_of`].
    pub fn truth(&self, untraversable_cost: f32) -> Result<Truth> {
        let t = self.target.as_ref().ok_or(ModelError::BadBatch)?;
        let planes = TargetPlanes {
            width: self.width,
            height: self.height,
            e: &t.e,
            e_weight: &t.e_weight,
            untraversable: &t.untraversable,
            evaluated: &t.evaluated,
            scale: self.scale,
        };
        Ok(truth_of(&planes, untraversable_cost))
    }

    /// Input of one image with its measurements.
    pub fn new(rgb: &RgbImage, measurements: &Measurements) -> Result<Self> {
        let (w, h) = (rgb.width() as usize, rgb.height() as usize);
        let scale = scale_of(w, h, measurements)?;
        let n = w * h;
        let mut input = vec![0.0f32; 4 * n];
        for (i, p) in rgb.pixels().enumerate() {
            for c in 0..3 {
                input[c * n + i] = (p.0[c] as f32 / 255.0 - RGB_MEAN) / RGB_STD;
            }
        }
        for m in measurements.points() {
            input[3 * n + m.y * w + m.x] = m.e / scale;
        }
        Ok(Self {
            width: w,
            height: h,
            input,
            scale,
            target: None,
        })
    }

    /// Adds training targets: `truth` (J/m, NaN where unknown) on a labelled image.
    pub fn with_target(
        mut self,
        truth: &Grid<f32>,
        labels: &LabelMap,
        classes: &ClassTable,
    ) -> Result<Self> {
        let (w, h) = (self.width, self.height);
        for (what, got) in [
            ("ground truth", (truth.width(), truth.height())),
            ("labels", (labels.width(), labels.height())),
        ] {
            if got != (w, h) {
                return Err(ModelError::SizeMismatch {
                    what,
                    got,
                    want: (w, h),
                });
            }
        }
        let evaluated = classes.evaluated_mask(labels);
        let measurable = classes.measurable_mask(labels);
        let n = w * h;
        let mut t = Target {
            e: vec![0.0; n],
            e_weight: vec![0.0; n],
            untraversable: vec![0.0; n],
            evaluated: vec![0.0; n],
        };
        for i in 0..n {
            let (ev, me, v) = (
                evaluated.as_slice()[i],
                measurable.as_slice()[i],
                truth.as_slice()[i],
            );
            if !ev {
                continue;
            }
            t.evaluated[i] = 1.0;
            if !me {
                t.untraversable[i] = 1.0;
            } else if v.is_finite() {
                t.e[i] = v / self.scale;
                t.e_weight[i] = 1.0;
            }
        }
        self.target = Some(t);
        Ok(self)
    }

    /// The same example rotated by `quarter_turns` x 90 degrees, then mirrored left-right if
    /// `flip`: transects stay straight one-pixel lines, so augmented inputs remain valid.
    pub fn transformed(&self, quarter_turns: u8, flip: bool) -> Self {
        let (nw, nh, map) = view_source(self.width, self.height, quarter_turns, flip);
        self.gather(nw, nh, &map)
    }

    /// The `cw x ch` window whose top-left pixel is `(x0, y0)`, or `None` if it does not fit.
    pub fn crop(&self, x0: usize, y0: usize, cw: usize, ch: usize) -> Option<Self> {
        let fits = |o: usize, len: usize, max: usize| o.checked_add(len).is_some_and(|e| e <= max);
        if cw == 0 || ch == 0 || !fits(x0, cw, self.width) || !fits(y0, ch, self.height) {
            return None;
        }
        let w = self.width;
        let map: Vec<usize> = (y0..y0 + ch)
            .flat_map(|y| (x0..x0 + cw).map(move |x| y * w + x))
            .collect();
        Some(self.gather(cw, ch, &map))
    }

    /// A `nw x nh` example whose pixel `i` is this one's pixel `source[i]`, on every plane.
    fn gather(&self, nw: usize, nh: usize, source: &[usize]) -> Self {
        let n = self.width * self.height;
        let remap = |planes: &[f32]| -> Vec<f32> {
            planes
                .chunks(n)
                .flat_map(|p| source.iter().map(move |&i| p[i]))
                .collect()
        };
        Self {
            width: nw,
            height: nh,
            input: remap(&self.input),
            scale: self.scale,
            target: self.target.as_ref().map(|t| Target {
                e: remap(&t.e),
                e_weight: remap(&t.e_weight),
                untraversable: remap(&t.untraversable),
                evaluated: remap(&t.evaluated),
            }),
        }
    }
}

/// The size of a `w x h` image turned by `quarter_turns` x 90 degrees then mirrored if
/// `flip` ([`Example::transformed`]), and the source pixel (row-major index into the
/// original) of each of its pixels: a permutation, so a map of the view can be put back.
pub(crate) fn view_source(
    w: usize,
    h: usize,
    quarter_turns: u8,
    flip: bool,
) -> (usize, usize, Vec<usize>) {
    let turns = quarter_turns % 4;
    let (nw, nh) = if turns % 2 == 1 { (h, w) } else { (w, h) };
    let src = |x: usize, y: usize| -> usize {
        let x = if flip { nw - 1 - x } else { x };
        let (sx, sy) = match turns {
            0 => (x, y),
            1 => (y, h - 1 - x),
            2 => (w - 1 - x, h - 1 - y),
            _ => (w - 1 - y, x),
        };
        sy * w + sx
    };
    let map = (0..nh)
        .flat_map(|y| (0..nw).map(move |x| (x, y)))
        .map(|(x, y)| src(x, y))
        .collect();
    (nw, nh, map)
}

/// The normalisation scale of an image's measurements (their mean e), checking they belong
/// to a `w` x `h` image.
pub(crate) fn scale_of(w: usize, h: usize, measurements: &Measurements) -> Result<f32> {
    if (measurements.width(), measurements.height()) != (w, h) {
        return Err(ModelError::SizeMismatch {
            what: "measurements",
            got: (measurements.width(), measurements.height()),
            want: (w, h),
        });
    }
    let scale = measurements.mean().ok_or(ModelError::NoMeasurements)?;
    if !(scale.is_finite() && scale > 0.0) {
        return Err(ModelError::InvalidScale(scale));
    }
    Ok(scale)
}
