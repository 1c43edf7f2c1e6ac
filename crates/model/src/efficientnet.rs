//! EfficientNet-Lite0 (Tan and Le 2019, the Lite variant: no squeeze-excitation, ReLU6, stem
//! and head not rescaled), the ImageNet-pretrained encoder of [`crate::Encoder::EfficientNetLite0`].
//!
//! It mirrors the TensorFlow original as lukemelas' EfficientNet-PyTorch ports it: every
//! convolution pads "same" the TensorFlow way (for a stride-2 convolution on an even size the
//! extra row and column go at the bottom and right, which no symmetric padding reproduces),
//! batch norm has epsilon 1e-3, and the input is RGB in 0-255 mapped by (x - 127) / 128
//! ([`IMAGENET_MEAN`], [`IMAGENET_STD`]). `crates/model/tests/efficientnet.rs` checks its
//! ImageNet logits against PyTorch's on the same file.

use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::relu6;
use burn::tensor::{Device, Tensor, TensorData};
use energymap_weights::StateDict;

use crate::error::{ModelError, Result};

/// The pixel value (0-255) the pretrained network's input is centred on.
pub const IMAGENET_MEAN: f32 = 127.0;
/// The pixel spread (0-255) the pretrained network's input is divided by.
pub const IMAGENET_STD: f32 = 128.0;

/// Channels of the encoder's five feature levels, at strides 2, 4, 8, 16 and 32.
pub const LITE0_FEATURES: [usize; 5] = [16, 24, 40, 112, 320];

/// The blocks of EfficientNet-Lite0, each stage as (repeats, kernel, stride, expansion, input
/// channels, output channels): `efficientnet_lite_builder.py`'s block strings.
const STAGES: [(usize, usize, usize, usize, usize, usize); 7] = [
    (1, 3, 1, 1, 32, 16),
    (2, 3, 2, 6, 16, 24),
    (2, 5, 2, 6, 24, 40),
    (3, 3, 2, 6, 40, 80),
    (3, 5, 1, 6, 80, 112),
    (4, 5, 2, 6, 112, 192),
    (1, 3, 1, 6, 192, 320),
];

/// The index of the last block of each feature level (strides 2 to 32).
const LEVEL_ENDS: [usize; 5] = [0, 2, 4, 10, 15];

const STEM: usize = 32;
const HEAD: usize = 1280;
const CLASSES: usize = 1000;
const EPSILON: f64 = 1e-3;

/// A convolution without bias followed by batch norm (every convolution of the network).
#[derive(Module, Debug)]
pub struct ConvNorm {
    conv: Conv2d,
    norm: BatchNorm,
}

/// A mobile inverted bottleneck: 1x1 expansion (absent where the expansion is 1), depthwise
/// convolution, 1x1 projection, and the input added back where shapes allow.
#[derive(Module, Debug)]
pub struct MbConv {
    expand: Option<ConvNorm>,
    depthwise: ConvNorm,
    project: ConvNorm,
    residual: bool,
}

/// EfficientNet-Lite0. `classifier` is ImageNet's (absent in the energy-map encoder).
#[derive(Module, Debug)]
pub struct EfficientNetLite0 {
    stem: ConvNorm,
    blocks: Vec<MbConv>,
    head: Option<ConvNorm>,
    classifier: Option<Linear>,
}

impl EfficientNetLite0 {
    /// A randomly initialised network whose stem takes `inputs` channels; `classifier` adds the
    /// 1x1 head convolution and ImageNet's linear layer.
    pub fn new(inputs: usize, classifier: bool, device: &Device) -> Self {
        let mut blocks = Vec::new();
        for (repeats, kernel, stride, expansion, c_in, c_out) in STAGES {
            for r in 0..repeats {
                let (c_in, stride) = if r == 0 { (c_in, stride) } else { (c_out, 1) };
                let wide = c_in * expansion;
                blocks.push(MbConv {
                    expand: (expansion != 1).then(|| ConvNorm::new(c_in, wide, 1, 1, 1, device)),
                    depthwise: ConvNorm::new(wide, wide, kernel, stride, wide, device),
                    project: ConvNorm::new(wide, c_out, 1, 1, 1, device),
                    residual: stride == 1 && c_in == c_out,
                });
            }
        }
        Self {
            stem: ConvNorm::new(inputs, STEM, 3, 2, 1, device),
            blocks,
            head: classifier.then(|| ConvNorm::new(320, HEAD, 1, 1, 1, device)),
            classifier: classifier.then(|| LinearConfig::new(HEAD, CLASSES).init(device)),
        }
    }

    /// The RGB network of a PyTorch state dict in lukemelas' naming (`_conv_stem`, `_bn0`,
    /// `_blocks.N._expand_conv`, ..., `_fc`), with ImageNet's head and classifier.
    pub fn from_state_dict(state: &StateDict, device: &Device) -> Result<Self> {
        let mut net = Self::new(3, true, device);
        let mut loader = Loader { state, device };
        loader.conv(&mut net.stem.conv, "_conv_stem.weight")?;
        loader.norm(&mut net.stem.norm, "_bn0")?;
        for (i, block) in net.blocks.iter_mut().enumerate() {
            let at = format!("_blocks.{i}");
            if let Some(expand) = &mut block.expand {
                loader.conv(&mut expand.conv, &format!("{at}._expand_conv.weight"))?;
                loader.norm(&mut expand.norm, &format!("{at}._bn0"))?;
            }
            loader.conv(
                &mut block.depthwise.conv,
                &format!("{at}._depthwise_conv.weight"),
            )?;
            loader.norm(&mut block.depthwise.norm, &format!("{at}._bn1"))?;
            loader.conv(
                &mut block.project.conv,
                &format!("{at}._project_conv.weight"),
            )?;
            loader.norm(&mut block.project.norm, &format!("{at}._bn2"))?;
        }
        if let (Some(head), Some(fc)) = (&mut net.head, &mut net.classifier) {
            loader.conv(&mut head.conv, "_conv_head.weight")?;
            loader.norm(&mut head.norm, "_bn1")?;
            // PyTorch's linear weight is [out, in]; burn's is [in, out].
            let w = loader.tensor::<2>("_fc.weight", [CLASSES, HEAD])?;
            fc.weight = Param::from_tensor(w.transpose());
            fc.bias = Some(Param::from_tensor(
                loader.tensor::<1>("_fc.bias", [CLASSES])?,
            ));
        }
        Ok(net)
    }

    /// The features at strides 2, 4, 8, 16 and 32 ([`LITE0_FEATURES`] channels), for an input
    /// normalised as [`IMAGENET_MEAN`] and [`IMAGENET_STD`] say.
    pub fn features(&self, x: Tensor<4>) -> Vec<Tensor<4>> {
        let mut x = relu6(self.stem.forward(x));
        let mut out = Vec::with_capacity(LEVEL_ENDS.len());
        let mut level = 0;
        for (i, block) in self.blocks.iter().enumerate() {
            x = block.forward(x);
            if level < LEVEL_ENDS.len() && i == LEVEL_ENDS[level] {
                out.push(x.clone());
                level += 1;
            }
        }
        out
    }

    /// ImageNet logits `[batch, 1000]` (a network built with its classifier).
    pub fn logits(&self, x: Tensor<4>) -> Option<Tensor<2>> {
        let (head, fc) = (self.head.as_ref()?, self.classifier.as_ref()?);
        let x = self.features(x).pop()?;
        let x = relu6(head.forward(x));
        let [b, c, _, _] = x.dims();
        let pooled = x.mean_dim(3).mean_dim(2).reshape([b, c]);
        Some(fc.forward(pooled))
    }

    /// The stem's weights, `[32, inputs, 3, 3]`.
    pub fn stem_weight(&self) -> Tensor<4> {
        self.stem.conv.weight.val()
    }

    /// The same encoder without the head convolution and the classifier, its stem widened to
    /// `inputs` channels with zero weights for the new ones: the pretrained response to RGB is
    /// intact until training moves them (early fusion's measurement channel).
    pub fn into_encoder(self, inputs: usize) -> Self {
        let weight = self.stem.conv.weight.val();
        let [c_out, c_in, kh, kw] = weight.dims();
        let stem_conv = if inputs > c_in {
            let zeros = Tensor::zeros([c_out, inputs - c_in, kh, kw], &weight.device());
            let mut conv = self.stem.conv;
            conv.weight = Param::from_tensor(Tensor::cat(vec![weight, zeros], 1));
            conv
        } else {
            self.stem.conv
        };
        Self {
            stem: ConvNorm {
                conv: stem_conv,
                norm: self.stem.norm,
            },
            blocks: self.blocks,
            head: None,
            classifier: None,
        }
    }
}

impl ConvNorm {
    fn new(
        c_in: usize,
        c_out: usize,
        kernel: usize,
        stride: usize,
        groups: usize,
        device: &Device,
    ) -> Self {
        Self {
            conv: Conv2dConfig::new([c_in, c_out], [kernel, kernel])
                .with_stride([stride, stride])
                .with_groups(groups)
                .with_padding(PaddingConfig2d::Same)
                .with_bias(false)
                .init(device),
            norm: BatchNormConfig::new(c_out)
                .with_epsilon(EPSILON)
                .init(device),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.norm.forward(self.conv.forward(x))
    }
}

impl MbConv {
    fn forward(&self, input: Tensor<4>) -> Tensor<4> {
        let x = match &self.expand {
            Some(expand) => relu6(expand.forward(input.clone())),
            None => input.clone(),
        };
        let x = relu6(self.depthwise.forward(x));
        let x = self.project.forward(x);
        if self.residual { x + input } else { x }
    }
}

/// Copies tensors of a state dict into a network, checking names and shapes.
struct Loader<'a> {
    state: &'a StateDict,
    device: &'a Device,
}

impl Loader<'_> {
    fn tensor<const D: usize>(&mut self, name: &str, shape: [usize; D]) -> Result<Tensor<D>> {
        let t = self
            .state
            .get(name)
            .ok_or_else(|| mismatch(name, "missing"))?;
        if t.shape != shape {
            return Err(mismatch(
                name,
                &format!("shape {:?}, expected {shape:?}", t.shape),
            ));
        }
        Ok(Tensor::from_data(
            TensorData::new(t.values.clone(), shape),
            self.device,
        ))
    }

    fn conv(&mut self, conv: &mut Conv2d, name: &str) -> Result<()> {
        let shape = conv.weight.val().dims();
        conv.weight = Param::from_tensor(self.tensor::<4>(name, shape)?);
        Ok(())
    }

    fn norm(&mut self, norm: &mut BatchNorm, prefix: &str) -> Result<()> {
        let c = norm.gamma.val().dims()[0];
        norm.gamma = Param::from_tensor(self.tensor::<1>(&format!("{prefix}.weight"), [c])?);
        norm.beta = Param::from_tensor(self.tensor::<1>(&format!("{prefix}.bias"), [c])?);
        norm.running_mean = burn::module::RunningState::new(
            self.tensor::<1>(&format!("{prefix}.running_mean"), [c])?,
        );
        norm.running_var = burn::module::RunningState::new(
            self.tensor::<1>(&format!("{prefix}.running_var"), [c])?,
        );
        Ok(())
    }
}

fn mismatch(name: &str, what: &str) -> ModelError {
    ModelError::Pretrained(format!(
        "the EfficientNet-Lite0 checkpoint's {name}: {what}"
    ))
}
