//! The U-Net. Each level is two 3x3 convolutions with batch norm and ReLU; down by 2x2 max
//! pooling, up by 2x2 transposed convolution, skips concatenated.
//!
//! Early fusion: the four input channels enter the first convolution. Late fusion: an RGB
//! encoder and a measurement encoder of the same widths run side by side; at every level their
//! features are concatenated, so the decoder's skips and bottleneck see both, and the decoder
//! is where they fuse.

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

use crate::config::{Fusion, UNetConfig};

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
        let x = relu(self.norm1.forward(self.conv1.forward(x)));
        relu(self.norm2.forward(self.conv2.forward(x)))
    }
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

/// The network. Output: `[batch, 2, h, w]`, channel 0 the normalised e, channel 1 the logit of
/// "untraversable".
#[derive(Module, Debug)]
pub struct UNet {
    encoder: Encoder,
    /// Late fusion only: the measurement encoder.
    measurement_encoder: Option<Encoder>,
    ups: Vec<Up>,
    head: Conv2d,
}

/// Output channels: normalised e and the untraversable logit.
pub const OUTPUT_CHANNELS: usize = 2;

impl UNet {
    pub fn new(config: &UNetConfig, device: &Device) -> Self {
        let (base, depth) = (config.base_width, config.depth);
        let (encoder, measurement_encoder, fused) = match config.fusion {
            Fusion::Early => (Encoder::new(4, base, depth, device), None, 1),
            Fusion::Late => (
                Encoder::new(3, base, depth, device),
                Some(Encoder::new(1, base, depth, device)),
                2,
            ),
        };
        // Decoder level l (from the bottom) goes from c(l+1) channels to c(l), with a skip of
        // `fused * c(l)` channels.
        let ups = (0..depth)
            .rev()
            .map(|level| {
                let c = base << level;
                let below = if level + 1 == depth {
                    fused * (base << depth)
                } else {
                    base << (level + 1)
                };
                Up {
                    up: ConvTranspose2dConfig::new([below, c], [2, 2])
                        .with_stride([2, 2])
                        .init(device),
                    conv: DoubleConv::new(c + fused * c, c, device),
                }
            })
            .collect();
        Self {
            encoder,
            measurement_encoder,
            ups,
            head: Conv2dConfig::new([base, OUTPUT_CHANNELS], [1, 1]).init(device),
        }
    }

    /// Weights of the first convolution of the image (or early-fusion) encoder and of the
    /// measurement encoder (late fusion).
    pub fn first_convolutions(&self) -> (Tensor<4>, Option<Tensor<4>>) {
        (
            self.encoder.levels[0].conv1.weight.val(),
            self.measurement_encoder
                .as_ref()
                .map(|m| m.levels[0].conv1.weight.val()),
        )
    }

    /// `input`: `[batch, 4, h, w]` (normalised RGB, then the normalised measurement channel).
    pub fn forward(&self, input: Tensor<4>) -> Tensor<4> {
        let mut skips = match &self.measurement_encoder {
            None => self.encoder.forward(input),
            Some(m) => {
                let [b, _, h, w] = input.dims();
                let rgb = input.clone().slice([0..b, 0..3, 0..h, 0..w]);
                let meas = input.slice([0..b, 3..4, 0..h, 0..w]);
                self.encoder
                    .forward(rgb)
                    .into_iter()
                    .zip(m.forward(meas))
                    .map(|(a, b)| Tensor::cat(vec![a, b], 1))
                    .collect()
            }
        };
        let mut x = skips.pop().expect("at least one level");
        for up in &self.ups {
            let skip = skips.pop().expect("one skip per decoder level");
            x = up.up.forward(x);
            x = up.conv.forward(Tensor::cat(vec![x, skip], 1));
        }
        self.head.forward(x)
    }
}
