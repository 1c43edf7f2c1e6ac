//! The U-Net. Each level is two 3x3 convolutions with batch norm and ReLU; down by 2x2 max
//! pooling, up by 2x2 transposed convolution, skips concatenated.
//!
//! Early fusion: the four input channels enter the first convolution. Late fusion: an RGB
//! encoder and a measurement encoder of the same widths run side by side; at every level their
//! features are concatenated, so the decoder's skips and bottleneck see both, and the decoder
//! is where they fuse.
//!
//! With [`Backbone::EfficientNetLite0`] the image encoder is the ImageNet-pretrained network
//! ([`crate::efficientnet`]) at strides 2 to 32, and one double convolution of the input at full
//! resolution gives the finest skip, so the decoder can draw one-pixel transects and class
//! edges the stride-2 features blur. Early fusion: the measurement channel is a fourth input of
//! the pretrained stem (zero weights at the start) and of the full-resolution level; late
//! fusion: the measurement encoder reaches depth 5 and joins every level.
//!
//! Head: a 1x1 convolution to e and the untraversable logit ([`Head::Direct`]), or with
//! [`Head::Pooled`] also to soft segments, each taking the mean measurement on it
//! ([`Head::PooledHard`]: each pixel taking its most likely segment's alone).

use burn::module::{Flag, Module, ModuleMapper, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Device, Tensor};

use crate::config::{Backbone, Fusion, Head, Trainable, UNetConfig};
use crate::efficientnet::{EfficientNetLite0, IMAGENET_MEAN, IMAGENET_STD, LITE0_FEATURES};
use crate::example::{RGB_MEAN, RGB_STD};

/// Two 3x3 convolutions, each followed by batch norm and ReLU.
#[derive(Module, Debug)]
pub struct DoubleConv {
    conv1: Conv2d,
    norm1: BatchNorm,
    conv2: Conv2d,
    norm2: BatchNorm,
}

impl DoubleConv {
    fn new(input: usize, output: usize, device: &Device) -> Self {
        let conv = |i, o| {
            Conv2dConfig::new([i, o], [3, 3])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .with_bias(false)
                .init(device)
        };
        Self {
            conv1: conv(input, output),
            norm1: BatchNormConfig::new(output).init(device),
            conv2: conv(output, output),
            norm2: BatchNormConfig::new(output).init(device),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        // Batch statistics only where they are wanted: in training, unless the layer's batch
        // norm was frozen (fine-tuning), which normalises by the running statistics and still
        // passes gradients to the convolution, gamma and beta through the folded form.
        if x.device().is_autodiff() && self.norm1.training.is_enabled() {
            let x = relu(self.norm1.forward(self.conv1.forward(x)));
            return relu(self.norm2.forward(self.conv2.forward(x)));
        }
        // Inference: batch norm with running statistics is an affine map per channel, folded
        // into the convolution's weights and a bias, which saves a pass over every
        // activation (the same result up to rounding).
        let x = relu(folded(&self.conv1, &self.norm1, x));
        relu(folded(&self.conv2, &self.norm2, x))
    }
}

/// `norm(conv(x))` with the norm's running statistics folded into the convolution: weights
/// scaled per output channel by gamma / sqrt(var + eps), bias beta - mean x that scale.
fn folded(conv: &Conv2d, norm: &BatchNorm, x: Tensor<4>) -> Tensor<4> {
    let device = x.device();
    let scale = norm.gamma.val()
        / norm
            .running_var
            .value()
            .to_device(&device)
            .add_scalar(norm.epsilon)
            .sqrt();
    let bias = norm.beta.val() - norm.running_mean.value().to_device(&device) * scale.clone();
    let c_out = scale.dims()[0];
    let weight = conv.weight.val() * scale.reshape([c_out, 1, 1, 1]);
    // DoubleConv's convolutions are 3x3 with one pixel of padding (`DoubleConv::new`).
    let options = ConvOptions::new(conv.stride, [1, 1], conv.dilation, conv.groups);
    conv2d(x, weight, Some(bias), options)
}

/// One encoder: a double convolution per level, the last one below `depth` poolings.
#[derive(Module, Debug)]
pub struct Encoder {
    levels: Vec<DoubleConv>,
    pool: MaxPool2d,
}

impl Encoder {
    fn new(input: usize, base: usize, depth: usize, device: &Device) -> Self {
        let mut levels = Vec::with_capacity(depth + 1);
        let mut c_in = input;
        for level in 0..=depth {
            let c = base << level;
            levels.push(DoubleConv::new(c_in, c, device));
            c_in = c;
        }
        Self {
            levels,
            pool: MaxPool2dConfig::new([2, 2]).init(),
        }
    }

    /// Features at every level, finest first; the last is the bottleneck.
    fn forward(&self, x: Tensor<4>) -> Vec<Tensor<4>> {
        let mut out = Vec::with_capacity(self.levels.len());
        let mut x = x;
        for (i, level) in self.levels.iter().enumerate() {
            if i > 0 {
                x = self.pool.forward(x);
            }
            x = level.forward(x);
            out.push(x.clone());
        }
        out
    }
}

/// One decoder level: up-sample, concatenate the skip, double convolution.
#[derive(Module, Debug)]
pub struct Up {
    up: ConvTranspose2d,
    conv: DoubleConv,
}

/// The pretrained image encoder and the full-resolution level beside it.
#[derive(Module, Debug)]
pub struct PretrainedEncoder {
    backbone: EfficientNetLite0,
    full: DoubleConv,
}

/// The network. Output: `[batch, 2, h, w]`, channel 0 the normalised e, channel 1 the logit of
/// "untraversable".
#[derive(Module, Debug)]
pub struct UNet {
    /// The encoder trained from nothing ([`Backbone::Scratch`]).
    encoder: Option<Encoder>,
    /// The pretrained encoder ([`Backbone::EfficientNetLite0`]).
    pretrained: Option<PretrainedEncoder>,
    /// Late fusion only: the measurement encoder.
    measurement_encoder: Option<Encoder>,
    ups: Vec<Up>,
    /// Direct: e and logit; pooled: also one logit per segment.
    head: Conv2d,
    pooled: bool,
    /// A pooled head weighs each pixel's most likely segment alone ([`Head::PooledHard`]).
    hard: bool,
}

/// Output channels: normalised e and the untraversable logit.
pub const OUTPUT_CHANNELS: usize = 2;

/// Soft segments of the pooled head: more than the classes of any one scene, so that one
/// class need not share a segment with another of a different cost.
pub const SEGMENTS: usize = 8;

/// Measured pixels (soft count) at which a segment's pooled value gets half the weight and
/// the direct prediction the other half: a segment touched by a pixel or two of a transect's
/// edge leans on the direct prediction.
const POOL_CONFIDENCE_PX: f32 = 4.0;

impl UNet {
    /// A randomly initialised network (a pretrained encoder's weights come with
    /// [`Self::with_backbone`]).
    pub fn new(config: &UNetConfig, device: &Device) -> Self {
        let (base, depth) = (config.base_width, config.depth);
        let pooled = usize::from(config.head.is_pooled());
        let late = config.fusion == Fusion::Late;
        let image_inputs = if late { 3 } else { 4 };
        let (encoder, pretrained, measurement_encoder, skips, widths) = match config.encoder {
            Backbone::Scratch => {
                let widths: Vec<usize> = (0..=depth).map(|l| base << l).collect();
                let fused = 1 + usize::from(late);
                (
                    Some(Encoder::new(image_inputs, base, depth, device)),
                    None,
                    late.then(|| Encoder::new(1, base, depth, device)),
                    widths.iter().map(|c| fused * c).collect::<Vec<_>>(),
                    widths,
                )
            }
            Backbone::EfficientNetLite0 => {
                let measured =
                    late.then(|| Encoder::new(1, lite_measurement_width(base), depth, device));
                let mut skips: Vec<usize> = std::iter::once(base).chain(LITE0_FEATURES).collect();
                if late {
                    for (l, c) in skips.iter_mut().enumerate() {
                        *c += lite_measurement_width(base) << l;
                    }
                }
                let pretrained = PretrainedEncoder {
                    backbone: EfficientNetLite0::new(image_inputs, false, device),
                    full: DoubleConv::new(image_inputs, base, device),
                };
                (
                    None,
                    Some(pretrained),
                    measured,
                    skips,
                    lite_decoder_widths(base),
                )
            }
        };
        // Decoder level l (from the bottom) goes from the level below's channels to
        // `widths[l]`, with a skip of `skips[l]` channels; the bottleneck is `skips[depth]`.
        let ups = (0..depth)
            .rev()
            .map(|level| {
                let c = widths[level];
                let below = if level + 1 == depth {
                    skips[depth]
                } else {
                    widths[level + 1]
                };
                Up {
                    up: ConvTranspose2dConfig::new([below, c], [2, 2])
                        .with_stride([2, 2])
                        .init(device),
                    conv: DoubleConv::new(c + skips[level], c, device),
                }
            })
            .collect();
        Self {
            encoder,
            pretrained,
            measurement_encoder,
            ups,
            head: Conv2dConfig::new([widths[0], OUTPUT_CHANNELS + pooled * SEGMENTS], [1, 1])
                .init(device),
            pooled: pooled == 1,
            hard: config.head == Head::PooledHard,
        }
    }

    /// The network with `backbone`'s weights in its pretrained encoder (its stem widened to
    /// the network's inputs with zero weights, its classifier dropped); unchanged without one.
    pub fn with_backbone(mut self, backbone: EfficientNetLite0) -> Self {
        if let Some(p) = &mut self.pretrained {
            let inputs = p.backbone.stem_weight().dims()[1];
            let device = p.backbone.stem_weight().device();
            p.backbone = backbone.into_encoder(inputs).to_device(&device);
        }
        self
    }

    /// The same network with only `trainable` learning, and with `freeze_batch_norm` every
    /// batch norm normalising by its running statistics without updating them.
    pub(crate) fn restricted(mut self, trainable: Trainable, freeze_batch_norm: bool) -> Self {
        if freeze_batch_norm {
            self = self.map(&mut FreezeBatchNorm);
        }
        match trainable {
            Trainable::All => self,
            // A pretrained encoder is frozen whole, its batch norm included: its running
            // statistics are ImageNet's, which a few batches of one site should not move. The
            // full-resolution level and the measurement encoder beside it are new and learn.
            Trainable::Decoder if self.pretrained.is_some() => Self {
                pretrained: self.pretrained.map(|p| PretrainedEncoder {
                    backbone: p.backbone.map(&mut FreezeBatchNorm).no_grad(),
                    full: p.full,
                }),
                ..self
            },
            Trainable::Decoder => Self {
                encoder: self.encoder.map(Module::no_grad),
                measurement_encoder: self.measurement_encoder.map(Module::no_grad),
                ..self
            },
            Trainable::Head => Self {
                encoder: self.encoder.map(Module::no_grad),
                pretrained: self.pretrained.map(Module::no_grad),
                measurement_encoder: self.measurement_encoder.map(Module::no_grad),
                ups: self.ups.no_grad(),
                ..self
            },
        }
    }

    /// Weights of the first convolution of the image (or early-fusion) encoder and of the
    /// measurement encoder (late fusion).
    pub fn first_convolutions(&self) -> (Tensor<4>, Option<Tensor<4>>) {
        let image = match (&self.encoder, &self.pretrained) {
            (Some(e), _) => e.levels[0].conv1.weight.val(),
            (None, Some(p)) => p.backbone.stem_weight(),
            (None, None) => unreachable!("a U-Net has an image encoder"),
        };
        (
            image,
            self.measurement_encoder
                .as_ref()
                .map(|m| m.levels[0].conv1.weight.val()),
        )
    }

    /// `input`: `[batch, 4, h, w]` (normalised RGB, then the normalised measurement channel).
    pub fn forward(&self, input: Tensor<4>) -> Tensor<4> {
        self.run(input, false).0
    }

    /// The training forward: [`Self::forward`], and with a pooled head its soft segment
    /// assignment `[batch, SEGMENTS, h, w]` (each pixel's weights summing to 1), which
    /// training pulls toward segments of one cost each. [`Head::PooledHard`]'s gradient
    /// goes straight through the soft assignment, since the most likely segment has none.
    pub(crate) fn forward_with_segments(&self, input: Tensor<4>) -> (Tensor<4>, Option<Tensor<4>>) {
        self.run(input, true)
    }

    /// [`Self::forward`], and what a variance head is fitted on `[batch, channels, h, w]`:
    /// the last decoder level's features that the head reads and, with a pooled head, the
    /// weight of the pooled measurements in each pixel's e (near 0 where the pixel's segment
    /// was not measured and e is the network's guess).
    pub(crate) fn forward_with_features(&self, input: Tensor<4>) -> (Tensor<4>, Tensor<4>) {
        let (out, _, features) = self.run_with_features(input, false);
        let features = match features.pooled_weight {
            Some(weight) => Tensor::cat(vec![features.decoder, weight], 1),
            None => features.decoder,
        };
        (out, features)
    }

    fn run(&self, input: Tensor<4>, training: bool) -> (Tensor<4>, Option<Tensor<4>>) {
        let (out, segments, _) = self.run_with_features(input, training);
        (out, segments)
    }

    fn run_with_features(
        &self,
        input: Tensor<4>,
        training: bool,
    ) -> (Tensor<4>, Option<Tensor<4>>, Features) {
        let [b, _, h, w] = input.dims();
        let measured = self
            .pooled
            .then(|| input.clone().slice([0..b, 3..4, 0..h, 0..w]));
        let (image, measurement) = match &self.measurement_encoder {
            None => (input, None),
            Some(_) => (
                input.clone().slice([0..b, 0..3, 0..h, 0..w]),
                Some(input.slice([0..b, 3..4, 0..h, 0..w])),
            ),
        };
        let image_features = match (&self.encoder, &self.pretrained) {
            (Some(e), _) => e.forward(image),
            (None, Some(p)) => p.forward(image),
            (None, None) => unreachable!("a U-Net has an image encoder"),
        };
        let mut skips: Vec<Tensor<4>> = match (&self.measurement_encoder, measurement) {
            (Some(m), Some(meas)) => image_features
                .into_iter()
                .zip(m.forward(meas))
                .map(|(a, b)| Tensor::cat(vec![a, b], 1))
                .collect(),
            _ => image_features,
        };
        let mut x = skips.pop().expect("at least one level");
        for up in &self.ups {
            let skip = skips.pop().expect("one skip per decoder level");
            x = up.up.forward(x);
            x = up.conv.forward(Tensor::cat(vec![x, skip], 1));
        }
        let out = self.head.forward(x.clone());
        let (out, segments, pooled_weight) = match measured {
            None => (out, None, None),
            Some(m) => {
                let assign = softmax(out.clone().slice([0..b, 2..2 + SEGMENTS, 0..h, 0..w]), 1);
                let (weights, spread) = match (self.hard, training) {
                    (false, _) => (assign.clone(), None),
                    (true, false) => (most_likely(assign.clone()), Some(assign.clone())),
                    (true, true) => (
                        most_likely(assign.clone()) + assign.clone() - assign.clone().detach(),
                        None,
                    ),
                };
                let (out, pooled_weight) = pooled_output(out, weights, m, spread);
                (out, Some(assign), Some(pooled_weight))
            }
        };
        let features = Features {
            decoder: x,
            pooled_weight,
        };
        (out, segments, features)
    }
}

#[cfg(test)]
impl UNet {
    /// The network with its untraversable logit shifted by `shift` everywhere (the head's
    /// bias of that channel): a network that calls every pixel a wall, for tests.
    pub(crate) fn with_logit_shift(mut self, shift: f32) -> Self {
        use burn::tensor::TensorData;
        let bias = self
            .head
            .bias
            .take()
            .expect("the head convolution has a bias");
        let t = bias.val();
        let device = t.device();
        let mut v: Vec<f32> = t.into_data().try_to_vec::<f32>().expect("f32 weights");
        v[1] += shift;
        let n = v.len();
        self.head.bias = Some(Param::from_tensor(Tensor::from_data(
            TensorData::new(v, [n]),
            &device,
        )));
        self
    }
}

impl PretrainedEncoder {
    /// Features at strides 1 (the full-resolution level) to 32 of `[b, 3 or 4, h, w]`: the
    /// project's normalised RGB (and the measurement channel), the RGB re-normalised the way
    /// the pretrained network saw ImageNet.
    fn forward(&self, input: Tensor<4>) -> Vec<Tensor<4>> {
        let [b, c, h, w] = input.dims();
        // The project's v = (x - RGB_MEAN) / RGB_STD with x in 0-1, as the pretrained network's
        // (255 x - IMAGENET_MEAN) / IMAGENET_STD: one affine map of the RGB channels.
        let scale = RGB_STD * 255.0 / IMAGENET_STD;
        let shift = (RGB_MEAN * 255.0 - IMAGENET_MEAN) / IMAGENET_STD;
        let rgb = input.clone().slice([0..b, 0..3, 0..h, 0..w]);
        let rgb = rgb.mul_scalar(scale).add_scalar(shift);
        let pretrained_input = if c > 3 {
            Tensor::cat(vec![rgb, input.clone().slice([0..b, 3..c, 0..h, 0..w])], 1)
        } else {
            rgb
        };
        let mut levels = vec![self.full.forward(input)];
        levels.extend(self.backbone.features(pretrained_input));
        levels
    }
}

/// What the head read: the last decoder level's features and, with a pooled head, each
/// pixel's blend weight of the pooled measurements `[b, 1, h, w]`.
struct Features {
    decoder: Tensor<4>,
    pooled_weight: Option<Tensor<4>>,
}

/// Channels of the first level of the late-fusion measurement encoder under a pretrained
/// image encoder: half the decoder's finest width (the measurements are one sparse channel).
fn lite_measurement_width(base: usize) -> usize {
    (base / 2).max(1)
}

/// Decoder widths at strides 1 to 16 over the pretrained encoder: its finest level is
/// `base` wide, and each level about the width of the encoder's features it joins.
fn lite_decoder_widths(base: usize) -> Vec<usize> {
    vec![base, 2 * base, 3 * base, 4 * base, 8 * base]
}

/// Turns off every training flag (the network's only ones are its batch norms').
struct FreezeBatchNorm;

impl ModuleMapper for FreezeBatchNorm {
    fn map_flag(&mut self, flag: Param<Flag>) -> Param<Flag> {
        flag.with_value(false)
    }
}

/// The one-hot assignment to each pixel's most likely segment (a tie shares the weight).
fn most_likely(assign: Tensor<4>) -> Tensor<4> {
    let segments = assign.dims()[1];
    let max = assign.clone().max_dim(1).repeat_dim(1, segments);
    let hot = assign.greater_equal(max).float();
    let ties = hot.clone().sum_dim(1).repeat_dim(1, segments);
    hot / ties
}

/// The pooled head's output from the head convolution's `[b, 2 + SEGMENTS, h, w]`, its
/// segment assignment (the softmax of the segment channels, or the most likely segment) and
/// the measurement channel `[b, 1, h, w]` (e / scale, 0 where unmeasured): per segment the
/// assignment-weighted mean of the measurements, blended per pixel with the direct e by how
/// much of the segment was measured. With `spread_of` (the soft assignment, where `assign`
/// is the most likely segment), a third channel: the variance of the segments' values under
/// it, `sum_s a_s (v_s - e)^2`. The hard readout discards what the soft assignment says about
/// the other segments; where a pixel's segment is in doubt (at boundaries, most of the
/// error), this is how far its value may be off, and the uncertainty map adds it.
/// Also returns `[b, 1, h, w]`, each pixel's blend weight of the pooled value.
fn pooled_output(
    out: Tensor<4>,
    assign: Tensor<4>,
    measured: Tensor<4>,
    spread_of: Option<Tensor<4>>,
) -> (Tensor<4>, Tensor<4>) {
    let [b, _, h, w] = out.dims();
    let direct = out.clone().slice([0..b, 0..1, 0..h, 0..w]);
    let logit = out.slice([0..b, 1..2, 0..h, 0..w]);
    let mask = measured.clone().greater_elem(0.0).float();
    let pool = |t: Tensor<4>| t.sum_dim(3).sum_dim(2);
    // [b, SEGMENTS, 1, 1]: measured pixels and measured e per segment.
    let count = pool(assign.clone() * mask);
    let total = pool(assign.clone() * measured);
    let value = total / count.clone().add_scalar(1e-6);
    let confidence = count.clone() / count.add_scalar(POOL_CONFIDENCE_PX);
    let weight = (assign.clone() * confidence.clone()).sum_dim(1);
    let pooled = (assign * (confidence.clone() * value.clone())).sum_dim(1);
    let e = pooled + (weight.clone().neg().add_scalar(1.0)) * direct.clone();
    let Some(soft) = spread_of else {
        return (Tensor::cat(vec![e, logit], 1), weight);
    };
    // [b, SEGMENTS, h, w]: the value a pixel would take in each segment.
    let segments = soft.dims()[1];
    let v = (confidence.clone() * value)
        .repeat_dim(2, h)
        .repeat_dim(3, w)
        + confidence.neg().add_scalar(1.0) * direct.repeat_dim(1, segments);
    let deviation = v - e.clone().repeat_dim(1, segments);
    let variance = (soft * deviation.powi_scalar(2)).sum_dim(1);
    (Tensor::cat(vec![e, logit, variance], 1), weight)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Distribution, TensorData};

    /// Folding batch norm into the convolution gives the unfolded layers' output.
    #[test]
    fn folded_inference_equals_convolution_then_batch_norm() {
        let train = Device::flex().autodiff();
        let mut layer = DoubleConv::new(3, 8, &train);
        // A few training-mode passes move the running statistics away from 0 and 1.
        for i in 0..3 {
            let x =
                Tensor::<4>::random([2, 3, 12, 10], Distribution::Normal(i as f64, 2.0), &train);
            layer.forward(x);
        }
        layer.norm1.gamma = layer.norm1.gamma.map(|g| g.mul_scalar(1.7));
        layer.norm2.beta = layer.norm2.beta.map(|b| b.add_scalar(0.3));
        let plain = Device::flex();
        let layer = layer.valid().to_device(&plain);
        let x = Tensor::<4>::random([2, 3, 12, 10], Distribution::Normal(1.0, 2.0), &plain);
        let unfolded = {
            let y = relu(layer.norm1.forward(layer.conv1.forward(x.clone())));
            relu(layer.norm2.forward(layer.conv2.forward(y)))
        };
        let folded = layer.forward(x);
        let to_vec = |t: Tensor<4>| t.into_data().try_to_vec::<f32>().unwrap();
        let (a, b) = (to_vec(unfolded), to_vec(folded));
        let scale = a.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(scale > 0.1, "a degenerate test: outputs all near zero");
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!((x - y).abs() <= 1e-4 * scale, "{i}: {x} vs {y}");
        }
    }

    /// With the most likely segment alone, a pixel's value does not move with the
    /// measurements of another segment; by the soft assignment it does (the tails' mixing).
    #[test]
    fn a_pixel_takes_its_own_segments_measurements_alone() {
        let device = Device::flex();
        let w = 40;
        let (out, assign) = two_segments(w, &device);
        // Pixels 0-9 measured at 1, pixels 20-29 at `other`.
        let measured = |other: f32| {
            let m: Vec<f32> = (0..w)
                .map(|x| match x {
                    0..10 => 1.0,
                    20..30 => other,
                    _ => 0.0,
                })
                .collect();
            Tensor::<4>::from_data(TensorData::new(m, [1, 1, 1, w]), &device)
        };
        let at_15 = |assign: Tensor<4>, other: f32| {
            let (e, _) = pooled_output(out.clone(), assign, measured(other), None);
            e.into_data().try_to_vec::<f32>().unwrap()[15]
        };
        let hard = most_likely(assign.clone());
        let (near, far) = (at_15(hard.clone(), 3.0), at_15(hard, 30.0));
        assert_eq!(near, far);
        // Segment 0's 10 measured pixels at 1, blended with the direct 0 by its confidence.
        let confidence = 10.0 / (10.0 + POOL_CONFIDENCE_PX);
        assert!((near - confidence).abs() < 1e-5, "{near}");
        let (near, far) = (at_15(assign.clone(), 3.0), at_15(assign, 30.0));
        assert!(far > near + 0.1, "soft: {near} -> {far}");
    }

    /// The hard readout's third channel is the variance of the segments' values under the
    /// soft assignment, about the value read.
    #[test]
    fn the_hard_readout_reports_the_assignments_spread() {
        let device = Device::flex();
        let w = 40;
        let (out, assign) = two_segments(w, &device);
        // Segment 0 measured at 1 on pixels 0-9, segment 1 at 3 on pixels 20-29.
        let m: Vec<f32> = (0..w)
            .map(|x| match x {
                0..10 => 1.0,
                20..30 => 3.0,
                _ => 0.0,
            })
            .collect();
        let measured = Tensor::<4>::from_data(TensorData::new(m, [1, 1, 1, w]), &device);
        let (result, _) = pooled_output(
            out.clone(),
            most_likely(assign.clone()),
            measured.clone(),
            Some(assign.clone()),
        );
        assert_eq!(result.dims(), [1, 3, 1, w]);
        let v = result.into_data().try_to_vec::<f32>().unwrap();
        // Both measured segments are 10 / 14 confident; the six others fall to the direct 0.
        // Off its own segment, a pixel's softmax weight is 1 / (e^2 + 7) on each.
        let c = 10.0 / (10.0 + POOL_CONFIDENCE_PX);
        let (own, other) = (c, 3.0 * c);
        let b = 1.0 / (2.0f32.exp() + 7.0);
        let expected = b * (other - own).powi(2) + 6.0 * b * own.powi(2);
        assert!((v[15] - own).abs() < 1e-5, "e {}", v[15]);
        assert!(
            (v[2 * w + 15] - expected).abs() < 1e-4,
            "{} vs {expected}",
            v[2 * w + 15]
        );
        // The soft readout has no such channel: its value already mixes the segments.
        let (soft, _) = pooled_output(out, assign, measured, None);
        assert_eq!(soft.dims()[1], 2);
    }

    /// A head output one row of `w` pixels wide: direct e 0 and logit 0, pixels left of the
    /// middle leaning to segment 0 and the others to segment 1; and its soft assignment.
    fn two_segments(w: usize, device: &Device) -> (Tensor<4>, Tensor<4>) {
        let mut head = vec![0.0f32; (OUTPUT_CHANNELS + SEGMENTS) * w];
        for x in 0..w {
            head[(OUTPUT_CHANNELS + usize::from(x >= w / 2)) * w + x] = 2.0;
        }
        let out = Tensor::<4>::from_data(
            TensorData::new(head, [1, OUTPUT_CHANNELS + SEGMENTS, 1, w]),
            device,
        );
        let segments = out.clone().slice([
            0..1,
            OUTPUT_CHANNELS..OUTPUT_CHANNELS + SEGMENTS,
            0..1,
            0..w,
        ]);
        (out, softmax(segments, 1))
    }
}
