//! The network with its configuration: batching examples into tensors and prediction in
//! J/m. Its checkpoints are [`crate::checkpoint`]'s.

use std::path::Path;

use burn::module::Module;
use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Tensor, TensorData};
use energymap_eval::{SpreadSource, VarianceHead};
use energymap_grid::Grid;

use crate::config::{Backbone, UNetConfig};
use crate::error::{ModelError, Result};
use crate::example::Example;
use crate::unet::UNet;
use energymap_weights::Network;

/// A U-Net and the configuration it was built from.
///
/// ```
/// use energymap_data::{Measurement, Measurements};
/// use energymap_model::{EnergyNet, Example, Fusion, UNetConfig, device};
/// let device = device("cpu").unwrap();
/// // A tiny early-fusion network (untrained: the map's values mean nothing yet).
/// let config = UNetConfig { base_width: 4, depth: 2, fusion: Fusion::Early, ..UNetConfig::default() };
/// let net = EnergyNet::new(&config, &device, 1).unwrap();
/// // An image with one measured transect: 150 J/m along row 8.
/// let rgb = image::RgbImage::from_pixel(32, 32, image::Rgb([90, 140, 60]));
/// let points = (0..32).map(|x| Measurement { x, y: 8, e: 150.0, length_px: 1.0 }).collect();
/// let example = Example::new(&rgb, &Measurements::new(32, 32, points).unwrap()).unwrap();
/// let maps = net.predict_batched([&example], 250.0, 4, true, &device).unwrap();
/// assert_eq!((maps[0].width(), maps[0].height()), (32, 32));
/// // Checkpoints round-trip: the same weights give the same map.
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join(energymap_model::WEIGHTS_FILE);
/// net.save(&path, 0, serde_json::Value::Null).unwrap();
/// let (back, meta) = EnergyNet::load(&path, Some(&config), &device).unwrap();
/// assert_eq!(meta.config, config);
/// assert_eq!(back.predict_batched([&example], 250.0, 4, true, &device).unwrap(), maps);
/// ```
#[derive(Debug, Clone)]
pub struct EnergyNet {
    pub(crate) config: UNetConfig,
    pub(crate) net: UNet,
}

impl EnergyNet {
    /// A freshly initialised network. The seed seeds the device's random generator, which
    /// burn shares across the device: the same seed gives the same weights when nothing else
    /// draws from that device meanwhile. A pretrained encoder's weights come from
    /// [`energymap_weights::default_dir`], fetched there on first use.
    pub fn new(config: &UNetConfig, device: &Device, seed: u64) -> Result<Self> {
        Self::with_weights_in(config, device, seed, &energymap_weights::default_dir())
    }

    /// [`Self::new`] with the pretrained encoder's weights kept in `weights` (fetched and
    /// converted there on first use).
    pub fn with_weights_in(
        config: &UNetConfig,
        device: &Device,
        seed: u64,
        weights: &Path,
    ) -> Result<Self> {
        config.validate()?;
        // Converting draws from the device's generator otherwise than reading does, so the
        // file is made ready before the seed and read after it, as on every later run.
        let backbone = (config.encoder == Backbone::EfficientNetLite0)
            .then(|| crate::pretrained::ensure_lite0(weights, Network::Allowed, device))
            .transpose()?;
        device.seed(seed);
        let mut net = UNet::new(config, device);
        if let Some(path) = backbone {
            net = net.with_backbone(crate::pretrained::read_lite0(&path, device)?);
        }
        Ok(Self {
            config: config.clone(),
            net,
        })
    }

    /// The architecture it was built from (or its checkpoint recorded).
    pub fn config(&self) -> &UNetConfig {
        &self.config
    }

    /// The burn module itself.
    pub fn unet(&self) -> &UNet {
        &self.net
    }

    pub(crate) fn from_parts(config: UNetConfig, net: UNet) -> Self {
        Self { config, net }
    }

    pub(crate) fn into_unet(self) -> UNet {
        self.net
    }

    /// Learnable parameters.
    pub fn num_params(&self) -> usize {
        self.net.num_params()
    }

    /// Raw network output `[batch, 2, h, w]` for a batch of same-size examples.
    pub fn forward(&self, examples: &[&Example], device: &Device) -> Result<Tensor<4>> {
        Ok(self.net.forward(self.checked_input(examples, device)?))
    }

    /// Energy maps (J/m): normalised output times each image's scale (negative values clamped
    /// to 0, NaN kept so divergence shows), and `untraversable_cost` where the untraversable
    /// logit is positive, except on measured pixels: the robot drove there, so they are
    /// traversable whatever the logit says.
    pub fn predict(
        &self,
        examples: &[&Example],
        untraversable_cost: f32,
        device: &Device,
    ) -> Result<Vec<Grid<f32>>> {
        let (e, p) = self.raw(examples, device)?;
        Ok(maps_of(examples, &e, &p, untraversable_cost))
    }

    /// Maps of any number of examples, `batch` per forward pass, each from the mean over its
    /// 8 views when `average_views` ([`Self::predict_averaged`]): the one prediction path of
    /// [`evaluate`](crate::evaluate), the pipeline's predictor and the study.
    pub fn predict_batched<'a>(
        &self,
        examples: impl IntoIterator<Item = &'a Example>,
        untraversable_cost: f32,
        batch: usize,
        average_views: bool,
        device: &Device,
    ) -> Result<Vec<Grid<f32>>> {
        let mut out = Vec::new();
        for refs in batches(examples, batch) {
            out.extend(if average_views {
                self.predict_averaged(&refs, untraversable_cost, device)?
            } else {
                self.predict(&refs, untraversable_cost, device)?
            });
        }
        Ok(out)
    }

    /// [`Self::predict`] from the mean output over the 8 turns and mirrorings of each example
    /// (test-time averaging): training saw its crops turned and mirrored at random, so each
    /// view is as valid as the image itself, and the mean e and untraversable probability
    /// vary less from one view to the next than any one does. Costs 8 forward passes.
    pub fn predict_averaged(
        &self,
        examples: &[&Example],
        untraversable_cost: f32,
        device: &Device,
    ) -> Result<Vec<Grid<f32>>> {
        let (e, p) = self.raw_averaged(examples, device)?;
        Ok(maps_of(examples, &e, &p, untraversable_cost))
    }

    /// Maps of any number of examples as [`Self::predict_batched`] gives them with view
    /// averaging, each with its uncertainty: the spread of e over the 8 views and the mean
    /// probability of being untraversable. The spread says how much the network's answer
    /// hangs on the view; it is no interval until calibrated on images with a known truth
    /// (`energymap_eval::IntervalCalibration`).
    pub fn predict_uncertain<'a>(
        &self,
        examples: impl IntoIterator<Item = &'a Example>,
        untraversable_cost: f32,
        batch: usize,
        device: &Device,
    ) -> Result<Vec<UncertainMap>> {
        self.predict_uncertain_from(
            examples,
            untraversable_cost,
            batch,
            &SpreadSource::Views,
            device,
        )
    }

    /// [`Self::predict_uncertain`] with the spread from `spread`: with a variance head alone,
    /// one forward pass per image (the map then is the plain [`Self::predict`] one).
    pub fn predict_uncertain_from<'a>(
        &self,
        examples: impl IntoIterator<Item = &'a Example>,
        untraversable_cost: f32,
        batch: usize,
        spread: &SpreadSource,
        device: &Device,
    ) -> Result<Vec<UncertainMap>> {
        let mut out = Vec::new();
        for refs in batches(examples, batch) {
            let views = self.raw_moments(&refs, spread, device)?;
            let maps = maps_of(&refs, &views.e_mean, &views.p_mean, untraversable_cost);
            let n = refs.first().map_or(0, |ex| ex.width * ex.height);
            for (k, (ex, map)) in refs.iter().zip(maps).enumerate() {
                let at = |v: &[f32], i: usize| v[k * n + i];
                let spread = (0..n)
                    .map(|i| at(&views.e_var, i).max(0.0).sqrt() * ex.scale)
                    .collect();
                let untraversable = (0..n).map(|i| at(&views.p_mean, i)).collect();
                let grid = |v| Grid::from_vec(ex.width, ex.height, v).expect("one per pixel");
                out.push(UncertainMap {
                    map,
                    spread: grid(spread),
                    untraversable: grid(untraversable),
                });
            }
        }
        Ok(out)
    }

    /// [`Self::raw`] averaged over the 8 turns and mirrorings of each example, each view's
    /// output put back in place before it is summed.
    pub(crate) fn raw_averaged(
        &self,
        examples: &[&Example],
        device: &Device,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        let views = self.raw_views(examples, device)?;
        Ok((views.e_mean, views.p_mean))
    }

    /// The mean e, its variance (normalised) and the mean untraversable probability over the 8
    /// turns and mirrorings of each example, each view's output put back in place first. The
    /// variance takes a second pass over the views, since the mean of squares less the squared
    /// mean loses a small spread to rounding in f32.
    pub(crate) fn raw_views(&self, examples: &[&Example], device: &Device) -> Result<ViewMoments> {
        self.raw_moments(examples, &SpreadSource::Views, device)
    }

    /// [`Self::raw_views`] with the spread from `spread`: over the 8 views, or from a
    /// variance head on the first view alone (its variance standing for the whole residual's,
    /// a hard pooled head's assignment variance included).
    pub(crate) fn raw_moments(
        &self,
        examples: &[&Example],
        spread: &SpreadSource,
        device: &Device,
    ) -> Result<ViewMoments> {
        let views: u8 = if spread.uses_views() { 8 } else { 1 };
        let head = spread.head();
        let (w, h) = check_batch(examples)?;
        let n = w * h;
        let mut e_sum = vec![0.0f32; examples.len() * n];
        let mut p_sum = e_sum.clone();
        // The segment assignment's variance, summed over the views (a hard head's only).
        let mut spread_sum = vec![0.0f32; examples.len() * n];
        let mut placed_views = Vec::with_capacity(usize::from(views));
        for view in 0..views {
            let (turns, flip) = (view / 2, view % 2 == 1);
            let turned: Vec<Example> = examples
                .iter()
                .map(|ex| ex.transformed(turns, flip))
                .collect();
            let RawOutput { e, p, variance } =
                self.raw_with_spread(&turned.iter().collect::<Vec<_>>(), head, device)?;
            let (_, _, source) = crate::example::view_source(w, h, turns, flip);
            let mut placed = vec![0.0f32; e.len()];
            for k in 0..examples.len() {
                for (j, &i) in source.iter().enumerate() {
                    let v = e[k * n + j];
                    e_sum[k * n + i] += v;
                    placed[k * n + i] = v;
                    p_sum[k * n + i] += p[k * n + j];
                    if let Some(v) = &variance {
                        spread_sum[k * n + i] += v[k * n + j];
                    }
                }
            }
            placed_views.push(placed);
        }
        let mean =
            |v: Vec<f32>| -> Vec<f32> { v.into_iter().map(|x| x / f32::from(views)).collect() };
        let e_mean = mean(e_sum);
        // The views' spread, and the assignment's (zero for a soft head, whose mean already
        // mixes the segments): the variance of e over views and segments together.
        let mut e_var = spread_sum;
        for view in &placed_views {
            for ((var, &m), &v) in e_var.iter_mut().zip(&e_mean).zip(view) {
                *var += (v - m) * (v - m);
            }
        }
        Ok(ViewMoments {
            e_mean,
            e_var: mean(e_var),
            p_mean: mean(p_sum),
        })
    }

    /// The normalised e and the untraversable probability of every pixel of a batch, image
    /// after image, row-major.
    pub(crate) fn raw(
        &self,
        examples: &[&Example],
        device: &Device,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        let raw = self.raw_with_spread(examples, None, device)?;
        Ok((raw.e, raw.p))
    }

    /// [`Self::raw`], and a variance (normalised) per pixel: `head`'s where given, else from a
    /// head that reads each pixel's most likely segment the variance of the segments' values
    /// under its soft assignment.
    fn raw_with_spread(
        &self,
        examples: &[&Example],
        head: Option<&VarianceHead>,
        device: &Device,
    ) -> Result<RawOutput> {
        let (out, head_variance) = match head {
            None => (self.forward(examples, device)?, None),
            Some(head) => {
                let (out, features) = self.forward_with_features(examples, device)?;
                (out, Some(to_vec(head_variance(head, features)?)?))
            }
        };
        let [b, c, h, w] = out.dims();
        let e = out.clone().slice([0..b, 0..1, 0..h, 0..w]);
        let p = sigmoid(out.clone().slice([0..b, 1..2, 0..h, 0..w]));
        // A head was fitted on the whole residual, the assignment's error included, so its
        // variance stands alone.
        let variance = match head_variance {
            Some(v) => Some(v),
            None => (c > 2)
                .then(|| to_vec(out.slice([0..b, 2..3, 0..h, 0..w])))
                .transpose()?,
        };
        Ok(RawOutput {
            e: to_vec(e)?,
            p: to_vec(p)?,
            variance,
        })
    }

    /// [`Self::forward`] and the last decoder level's features, which a variance head reads.
    pub(crate) fn forward_with_features(
        &self,
        examples: &[&Example],
        device: &Device,
    ) -> Result<(Tensor<4>, Tensor<4>)> {
        Ok(self
            .net
            .forward_with_features(self.checked_input(examples, device)?))
    }

    /// The input tensor of a batch, its size checked against the architecture.
    fn checked_input(&self, examples: &[&Example], device: &Device) -> Result<Tensor<4>> {
        let input = input_tensor(examples, device)?;
        let (w, h) = (examples[0].width, examples[0].height);
        self.config.check_input(w, h)?;
        Ok(input)
    }

    /// Whether every weight is a finite number.
    pub fn all_finite(&self) -> bool {
        struct Finite(bool);
        impl burn::module::ModuleVisitor for Finite {
            fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
                // A sum is finite only if every element is (weights are far from overflow).
                let sum = to_vec(param.val().sum()).map_or(f32::NAN, |v| v[0]);
                self.0 &= sum.is_finite();
            }
        }
        let mut check = Finite(true);
        self.net.visit(&mut check);
        check.0
    }
}

/// How far each encoder's first convolution moved between two versions of one network (sum of
/// absolute weight changes): a check that training reaches both encoders of late fusion.
/// The second figure is 0 for early fusion.
pub fn encoder_change(before: &EnergyNet, after: &EnergyNet) -> (f32, f32) {
    let (a0, a1) = before.net.first_convolutions();
    let (b0, b1) = after.net.first_convolutions();
    let dist = |a: Tensor<4>, b: Tensor<4>| -> f32 {
        let device = b.device();
        to_vec((a.to_device(&device) - b).abs().sum()).map_or(f32::NAN, |v| v[0])
    };
    let m = match (a1, b1) {
        (Some(a), Some(b)) => dist(a, b),
        _ => 0.0,
    };
    (dist(a0, b0), m)
}

/// A predicted map with its uncertainty ([`EnergyNet::predict_uncertain`]).
#[derive(Debug, Clone, PartialEq)]
pub struct UncertainMap {
    /// e (J/m), the mean over the 8 views, priced as [`EnergyNet::predict`] prices it.
    pub map: Grid<f32>,
    /// Standard deviation of e over the 8 views (J/m); for a head that reads each pixel's most
    /// likely segment, over the views and the soft assignment's segments together.
    pub spread: Grid<f32>,
    /// Mean probability over the views that the pixel is untraversable.
    pub untraversable: Grid<f32>,
}

/// The network's output on a batch, image after image, row-major: normalised e, the
/// untraversable probability and a variance of e: a variance head's, or from a hard pooled
/// head the assignment's.
struct RawOutput {
    e: Vec<f32>,
    p: Vec<f32>,
    variance: Option<Vec<f32>>,
}

/// Per-pixel moments over the views of a batch (8, or 1 with a variance head), image after
/// image, row-major.
pub(crate) struct ViewMoments {
    pub e_mean: Vec<f32>,
    pub e_var: Vec<f32>,
    pub p_mean: Vec<f32>,
}

/// A variance head's variance (normalised e squared) of every pixel, `[batch, 1, h, w]`, from the
/// features `[batch, channels, h, w]` that [`EnergyNet`]'s head reads.
fn head_variance(head: &VarianceHead, features: Tensor<4>) -> Result<Tensor<4>> {
    let [_, c, _, _] = features.dims();
    if head.weights.len() != c {
        return Err(ModelError::VarianceHeadMismatch {
            head: head.weights.len(),
            features: c,
        });
    }
    let device = features.device();
    let weights = Tensor::<1>::from_data(TensorData::new(head.weights.clone(), [c]), &device)
        .reshape([1, c, 1, 1]);
    let (lo, hi) = LOG_VARIANCE_RANGE;
    Ok((features * weights)
        .sum_dim(1)
        .add_scalar(head.bias)
        .clamp(lo, hi)
        .exp())
}

/// Log variances are clamped to this range before `exp`, far outside any fitted value.
const LOG_VARIANCE_RANGE: (f32, f32) = (-30.0, 10.0);

/// `examples` in batches of `batch` (at least 1), the last one shorter.
pub(crate) fn batches<'a>(
    examples: impl IntoIterator<Item = &'a Example>,
    batch: usize,
) -> impl Iterator<Item = Vec<&'a Example>> {
    let mut examples = examples.into_iter().peekable();
    std::iter::from_fn(move || {
        examples.peek()?;
        Some(examples.by_ref().take(batch.max(1)).collect())
    })
}

/// `[batch, 4, h, w]` from same-size examples.
pub(crate) fn input_tensor(examples: &[&Example], device: &Device) -> Result<Tensor<4>> {
    let (w, h) = check_batch(examples)?;
    let mut data = Vec::with_capacity(examples.len() * 4 * w * h);
    for e in examples {
        data.extend_from_slice(&e.input);
    }
    Ok(Tensor::from_data(
        TensorData::new(data, [examples.len(), 4, h, w]),
        device,
    ))
}

/// Maps (J/m) of a batch from its normalised e and untraversable probabilities
/// ([`EnergyNet::predict`]'s rule).
fn maps_of(examples: &[&Example], e: &[f32], p: &[f32], untraversable_cost: f32) -> Vec<Grid<f32>> {
    examples
        .iter()
        .enumerate()
        .map(|(k, ex)| {
            let (w, h) = (ex.width, ex.height);
            let n = w * h;
            let measured = &ex.input[3 * n..4 * n];
            let data = (0..n)
                .map(|i| {
                    if p[k * n + i] > 0.5 && measured[i] == 0.0 {
                        untraversable_cost
                    } else {
                        let v = e[k * n + i] * ex.scale;
                        if v < 0.0 { 0.0 } else { v }
                    }
                })
                .collect();
            Grid::from_vec(w, h, data).expect("one value per pixel")
        })
        .collect()
}

/// The common size of a batch whose examples all have consistent planes.
pub(crate) fn check_batch(examples: &[&Example]) -> Result<(usize, usize)> {
    let first = examples.first().ok_or(ModelError::BadBatch)?;
    let (w, h) = (first.width, first.height);
    let n = w * h;
    let consistent = |e: &Example| {
        (e.width, e.height) == (w, h)
            && e.input.len() == 4 * n
            && e.target.as_ref().is_none_or(|t| {
                [&t.e, &t.e_weight, &t.untraversable, &t.evaluated]
                    .iter()
                    .all(|p| p.len() == n)
            })
    };
    if n == 0 || !examples.iter().all(|e| consistent(e)) {
        return Err(ModelError::BadBatch);
    }
    Ok((w, h))
}

pub(crate) fn to_vec<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>> {
    t.into_data()
        .try_into_vec::<f32>()
        .map_err(|e| ModelError::Io(format!("cannot read a tensor back: {e:?}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Fusion, Head};
    use crate::tiled::{TileOptions, TilePredictor, UncertainRows, predict_tiled};
    use energymap_data::{Environment, RobotProfile};
    use energymap_data::{Sample, SampleConfig};
    use rand::SeedableRng;

    /// A network whose logit calls every pixel untraversable still leaves the measured ones
    /// traversable, whole or tiled.
    #[test]
    fn a_measured_pixel_is_never_called_untraversable() {
        let (device, net) = tiny_pooled(3);
        let net =
            EnergyNet::from_parts(net.config().clone(), net.into_unet().with_logit_shift(1e3));
        let sample = cornfield(64, 1);
        let (rgb, m) = (&sample.scene.rgb, &sample.measurements);
        assert!(!m.points().is_empty());
        let wall = f32::INFINITY;
        let ex = Example::new(rgb, m).unwrap();
        let whole = net.predict(&[&ex], wall, &device).unwrap().remove(0);
        let options = TileOptions {
            tile: 32,
            overlap: 8,
            batch_size: 2,
            untraversable_cost: wall,
            average_views: false,
        };
        let tiled = predict_tiled(&net, rgb, m, &options, &device, &mut |_, _| {})
            .unwrap()
            .map;
        let averaged_options = TileOptions {
            average_views: true,
            ..options
        };
        let tiled_averaged =
            predict_tiled(&net, rgb, m, &averaged_options, &device, &mut |_, _| {})
                .unwrap()
                .map;
        let averaged = net
            .predict_averaged(&[&ex], wall, &device)
            .unwrap()
            .remove(0);
        for map in [&whole, &tiled, &averaged, &tiled_averaged] {
            let measured: std::collections::HashSet<(usize, usize)> =
                m.points().iter().map(|p| (p.x, p.y)).collect();
            for y in 0..64 {
                for x in 0..64 {
                    let v = *map.get(x, y);
                    if measured.contains(&(x, y)) {
                        assert!(v.is_finite() && v >= 0.0, "measured ({x}, {y}): {v}");
                    } else {
                        assert_eq!(v, wall, "({x}, {y})");
                    }
                }
            }
        }
    }

    #[test]
    fn the_uncertain_map_is_the_averaged_one_with_a_spread() {
        let (device, net) = tiny_pooled(4);
        let sample = cornfield(32, 2);
        let ex = Example::new(&sample.scene.rgb, &sample.measurements).unwrap();
        let averaged = net.predict_averaged(&[&ex], 250.0, &device).unwrap();
        let uncertain = net.predict_uncertain([&ex], 250.0, 2, &device).unwrap();
        assert_eq!(uncertain[0].map, averaged[0]);
        let spread = uncertain[0].spread.as_slice();
        assert!(spread.iter().all(|s| s.is_finite() && *s >= 0.0));
        // An untrained network's views disagree somewhere.
        assert!(spread.iter().any(|s| *s > 0.0));
        let p = uncertain[0].untraversable.as_slice();
        assert!(p.iter().all(|p| (0.0..=1.0).contains(p)));
    }

    /// A variance head fitted on labelled examples gives a spread in one pass: the map is
    /// then the plain one, and its spread is the head's, positive everywhere.
    #[test]
    fn a_variance_head_gives_a_one_pass_spread() {
        let (device, net) = tiny_pooled(6);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let examples: Vec<Example> = (0..4)
            .map(|k| crate::source::example_of(&cornfield(32, 10 + k), false, &mut rng).unwrap())
            .collect();
        let head = crate::fit_variance_head(&net, &examples, 2, &device).unwrap();
        assert_eq!(
            head.weights.len(),
            5,
            "a weight per feature of width 4, one for the pooling"
        );
        assert!(head.bias.is_finite() && head.weights.iter().all(|w| w.is_finite()));
        let ex = &examples[0];
        let one = SpreadSource::Head(head);
        let u = net
            .predict_uncertain_from([ex], 250.0, 1, &one, &device)
            .unwrap()
            .remove(0);
        let plain = net.predict(&[ex], 250.0, &device).unwrap().remove(0);
        assert_eq!(u.map, plain);
        assert!(
            u.spread
                .as_slice()
                .iter()
                .all(|s| s.is_finite() && *s > 0.0)
        );
        // A head for another network's features is refused with a clear error.
        let wrong = SpreadSource::Head(VarianceHead {
            weights: vec![0.0; 7],
            bias: 0.0,
            pixels: 1,
        });
        let err = net
            .predict_uncertain_from([ex], 250.0, 1, &wrong, &device)
            .unwrap_err();
        assert!(err.to_string().contains("7 weights"), "{err}");
    }

    /// Test-time averaging sees the same 8 views of an image and of any of its turns or
    /// mirrorings, so the averaged map of a turned image is the turned averaged map.
    #[test]
    fn the_averaged_map_turns_with_the_image() {
        let (device, net) = tiny_pooled(4);
        let sample = cornfield(32, 2);
        let ex = Example::new(&sample.scene.rgb, &sample.measurements).unwrap();
        let averaged = |e: &Example| {
            net.predict_averaged(&[e], 250.0, &device)
                .unwrap()
                .remove(0)
        };
        let base = averaged(&ex);
        let plain = net.predict(&[&ex], 250.0, &device).unwrap().remove(0);
        assert_ne!(
            base.as_slice(),
            plain.as_slice(),
            "averaging changes the map"
        );
        // The tiled predictor averages the same way (one tile: the same map).
        let options = TileOptions {
            tile: 32,
            overlap: 0,
            batch_size: 1,
            untraversable_cost: 250.0,
            average_views: true,
        };
        let (rgb, m) = (&sample.scene.rgb, &sample.measurements);
        let tiled = predict_tiled(&net, rgb, m, &options, &device, &mut |_, _| {})
            .unwrap()
            .map;
        for (a, b) in tiled.as_slice().iter().zip(base.as_slice()) {
            assert!(
                (a - b).abs() <= 1e-3 * b.abs().max(1.0),
                "tiled {a} against {b}"
            );
        }
        for (turns, flip) in [(1, false), (2, true), (3, false)] {
            let turned = averaged(&ex.transformed(turns, flip));
            let (_, _, source) = crate::example::view_source(32, 32, turns, flip);
            for (j, &i) in source.iter().enumerate() {
                let (a, b) = (turned.as_slice()[j], base.as_slice()[i]);
                assert!(
                    (a - b).abs() <= 1e-3 * b.abs().max(1.0),
                    "{turns} {flip}: {a} against {b}"
                );
            }
        }
    }

    /// One tile covering the image: the streamed uncertainty is [`EnergyNet::predict_uncertain`]'s;
    /// two overlapping tiles still give a finite, non-negative spread everywhere.
    #[test]
    fn the_tiled_uncertainty_is_the_views_spread() {
        let (device, net) = tiny_pooled(5);
        let sample = cornfield(32, 3);
        let (rgb, m) = (&sample.scene.rgb, &sample.measurements);
        let ex = Example::new(rgb, m).unwrap();
        let want = net
            .predict_uncertain([&ex], 250.0, 1, &device)
            .unwrap()
            .remove(0);
        let read_whole = |tile: usize, overlap: usize| {
            let options = TileOptions {
                tile,
                overlap,
                batch_size: 2,
                untraversable_cost: 250.0,
                average_views: false,
            };
            let mut tiles = TilePredictor::new(&net, (32, 32), m, &options, &device)
                .unwrap()
                .uncertain();
            let (mut map, mut spread, mut p) =
                (vec![0.0; 32 * 32], vec![0.0; 32 * 32], vec![0.0; 32 * 32]);
            let mut read = |x0: usize, y0: usize, w: usize, h: usize| {
                Ok(
                    image::imageops::crop_imm(rgb, x0 as u32, y0 as u32, w as u32, h as u32)
                        .to_image(),
                )
            };
            let rows = UncertainRows {
                spread: &mut spread,
                untraversable: &mut p,
            };
            tiles
                .rows_uncertain(&mut read, 0, &mut map, rows, &mut |_, _| {})
                .unwrap();
            (map, spread, p)
        };
        let (map, spread, p) = read_whole(32, 0);
        let close = |a: f32, b: f32| (a - b).abs() <= 1e-3 * b.abs().max(1.0);
        for i in 0..32 * 32 {
            assert!(close(map[i], want.map.as_slice()[i]), "map {i}");
            assert!(
                close(spread[i], want.spread.as_slice()[i]),
                "spread {i}: {} {}",
                spread[i],
                want.spread.as_slice()[i]
            );
            assert!(close(p[i], want.untraversable.as_slice()[i]), "p {i}");
        }
        assert!(
            spread.iter().any(|&s| s > 0.0),
            "the views disagree somewhere"
        );
        let (_, spread, p) = read_whole(16, 8);
        assert!(spread.iter().all(|s| s.is_finite() && *s >= 0.0));
        assert!(p.iter().all(|p| (0.0..=1.0).contains(p)));
    }

    /// A width-4, depth-2 pooled-head network on the flex device.
    fn tiny_pooled(seed: u64) -> (Device, EnergyNet) {
        let device = Device::flex();
        let config = UNetConfig {
            base_width: 4,
            depth: 2,
            fusion: Fusion::Early,
            head: Head::Pooled,
            ..UNetConfig::default()
        };
        let net = EnergyNet::new(&config, &device, seed).unwrap();
        (device, net)
    }

    /// A measured `size` px cornfield scene (the Rover).
    fn cornfield(size: usize, seed: u64) -> Sample {
        let robot = RobotProfile::builtin("rover").unwrap();
        let config = SampleConfig {
            size,
            ..SampleConfig::default()
        };
        energymap_synthetic::generate_sample(Environment::Cornfield, &robot, &config, seed).unwrap()
    }
}
