//! Architecture configuration shared by both fusion variants.

use serde::{Deserialize, Serialize};

/// Where the measurement channel meets the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fusion {
    /// RGB and measurements are stacked into four channels before the first convolution (the
    /// reference's choice).
    Early,
    /// RGB and measurements have their own encoders, fused before the decoder.
    Late,
}

impl std::str::FromStr for Fusion {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "early" => Ok(Self::Early),
            "late" => Ok(Self::Late),
            other => Err(ConfigError::UnknownFusion(other.to_string())),
        }
    }
}

/// What turns the decoder's features into the e map.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Head {
    /// A 1x1 convolution predicts e per pixel (the reference's U-Net).
    #[default]
    Direct,
    /// The network segments the image softly into [`crate::unet::SEGMENTS`] parts and each
    /// part takes the mean of the measurements that fall on it: the reference's own ground
    /// truth (per class, E over L) built into the output, so measured classes need no value
    /// regression; parts nothing measured fall back to the direct prediction.
    Pooled,
    /// [`Self::Pooled`], each pixel taking the measurements of its most likely segment alone
    /// (trained straight through the soft assignment). The soft assignment's small weights
    /// on other segments mix their measurements in, and the more of them are measured the
    /// more: with it, maps got worse beyond about 8 transects per image.
    #[serde(rename = "pooled-hard")]
    PooledHard,
}

impl Head {
    /// Whether the head pools measurements over segments.
    pub fn is_pooled(self) -> bool {
        self != Self::Direct
    }

    /// The name `train --head` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Direct => "direct",
            Self::Pooled => "pooled",
            Self::PooledHard => "pooled-hard",
        }
    }
}

impl std::str::FromStr for Head {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "direct" => Ok(Self::Direct),
            "pooled" => Ok(Self::Pooled),
            "pooled-hard" => Ok(Self::PooledHard),
            other => Err(ConfigError::UnknownHead(other.to_string())),
        }
    }
}

/// The image encoder under the U-Net's decoder.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Backbone {
    /// Two 3x3 convolutions per level, trained from nothing (the reference's U-Net).
    #[default]
    #[serde(rename = "scratch")]
    Scratch,
    /// EfficientNet-Lite0 with its ImageNet weights (`energymap weights fetch`): features at
    /// strides 2 to 32, so depth 5; the decoder adds a full-resolution level of its own.
    #[serde(rename = "efficientnet-lite0")]
    EfficientNetLite0,
}

impl Backbone {
    /// The name `--encoder` takes and checkpoints record.
    pub fn name(self) -> &'static str {
        match self {
            Self::Scratch => "scratch",
            Self::EfficientNetLite0 => "efficientnet-lite0",
        }
    }

    /// The depth a network on this encoder takes when none is asked for: the reference's 4,
    /// and the pretrained encoder's own 5 (the only one it takes).
    pub fn default_depth(self) -> usize {
        match self {
            Self::Scratch => 4,
            Self::EfficientNetLite0 => LITE0_DEPTH,
        }
    }
}

impl std::str::FromStr for Backbone {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        [Self::Scratch, Self::EfficientNetLite0]
            .into_iter()
            .find(|b| b.name() == s)
            .ok_or_else(|| ConfigError::UnknownEncoder(s.to_string()))
    }
}

/// Architecture of the U-Net.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UNetConfig {
    /// Channels of the first encoder level; each level down doubles them.
    pub base_width: usize,
    /// Number of 2x down-samplings.
    pub depth: usize,
    /// Where the measurement channel joins the image.
    pub fusion: Fusion,
    /// Checkpoints from before the field read as [`Head::Direct`], which they are.
    #[serde(default)]
    pub head: Head,
    /// Checkpoints from before the field read as [`Backbone::Scratch`], which they are.
    #[serde(default)]
    pub encoder: Backbone,
}

impl Default for UNetConfig {
    fn default() -> Self {
        Self {
            base_width: 16,
            depth: 4,
            fusion: Fusion::Early,
            head: Head::Direct,
            encoder: Backbone::Scratch,
        }
    }
}

/// A configuration or input the network cannot take.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// A fusion name other than `early` or `late`.
    #[error("unknown fusion '{0}' (early, late)")]
    UnknownFusion(String),
    /// A head name other than `direct`, `pooled` or `pooled-hard`.
    #[error("unknown head '{0}' (direct, pooled, pooled-hard)")]
    UnknownHead(String),
    /// An encoder name other than `scratch` or `efficientnet-lite0`.
    #[error("unknown encoder '{0}' (scratch, efficientnet-lite0)")]
    UnknownEncoder(String),
    /// A pretrained encoder asked for at a depth other than its own.
    #[error("the {encoder} encoder has depth {want} (strides 2 to 32), got depth {got}")]
    EncoderDepth {
        /// The encoder's name, as `--encoder` takes it.
        encoder: &'static str,
        /// The only depth it takes.
        want: usize,
        /// The depth asked for.
        got: usize,
    },
    /// Base width, depth or bottleneck out of range (see [`UNetConfig::validate`]).
    #[error(
        "base width must be 1 to 512, depth 1 to 10 and the bottleneck (width x 2^depth) at most {MAX_BOTTLENECK} channels, got width {width}, depth {depth}"
    )]
    Degenerate {
        /// The base width asked for (channels).
        width: usize,
        /// The depth asked for.
        depth: usize,
    },
    /// An input that is empty, or whose sides are not multiples of 2^depth.
    #[error("input {width}x{height} is not divisible by 2^{depth} = {multiple}")]
    Indivisible {
        /// Input width (px).
        width: usize,
        /// Input height (px).
        height: usize,
        /// The network's depth.
        depth: usize,
        /// 2^depth: what both sides must be multiples of (px).
        multiple: usize,
    },
}

/// Down-samplings of EfficientNet-Lite0 (strides 2 to 32).
pub const LITE0_DEPTH: usize = 5;

/// The most channels the deepest level may have (about 300 M weights there).
pub const MAX_BOTTLENECK: usize = 4096;

impl UNetConfig {
    /// Base width 1 to 512, depth 1 to 10, at most [`MAX_BOTTLENECK`] channels at the bottom:
    /// beyond that the network does not fit a machine (and a checkpoint's JSON asking for more
    /// is refused before anything is allocated).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bottleneck = self.base_width.checked_shl(self.depth as u32);
        if self.base_width == 0
            || self.base_width > 512
            || self.depth == 0
            || self.depth > 10
            || bottleneck.is_none_or(|c| c > MAX_BOTTLENECK)
        {
            return Err(ConfigError::Degenerate {
                width: self.base_width,
                depth: self.depth,
            });
        }
        if self.encoder == Backbone::EfficientNetLite0 && self.depth != LITE0_DEPTH {
            return Err(ConfigError::EncoderDepth {
                encoder: self.encoder.name(),
                want: LITE0_DEPTH,
                got: self.depth,
            });
        }
        Ok(())
    }

    /// Checks the network can take a `width` x `height` input: fully convolutional, so any
    /// size divisible by 2^depth works.
    pub fn check_input(&self, width: usize, height: usize) -> Result<(), ConfigError> {
        self.validate()?;
        let multiple = 1usize << self.depth;
        if width == 0
            || height == 0
            || !width.is_multiple_of(multiple)
            || !height.is_multiple_of(multiple)
        {
            return Err(ConfigError::Indivisible {
                width,
                height,
                depth: self.depth,
                multiple,
            });
        }
        Ok(())
    }
}

/// Which parts of the network a training run updates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Trainable {
    /// Every weight.
    #[default]
    All,
    /// The decoder and the head; the encoder (both encoders with late fusion) keeps its weights.
    /// A pretrained encoder keeps its batch norm's ImageNet statistics too, and the parts new
    /// beside it (its full-resolution level, a late-fusion measurement encoder) learn.
    Decoder,
    /// The 1x1 head alone.
    Head,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_must_divide_by_two_to_the_depth() {
        let c = UNetConfig::default();
        assert!(c.check_input(256, 256).is_ok());
        assert!(c.check_input(512, 128).is_ok());
        let e = c.check_input(250, 256).unwrap_err();
        assert!(e.to_string().contains("2^4 = 16"), "{e}");
        assert_eq!("late".parse::<Fusion>().unwrap(), Fusion::Late);
        assert!("mid".parse::<Fusion>().is_err());
        assert_eq!("pooled".parse::<Head>().unwrap(), Head::Pooled);
        for head in [Head::Direct, Head::Pooled, Head::PooledHard] {
            assert_eq!(head.name().parse::<Head>().unwrap(), head);
            let json = serde_json::to_string(&head).unwrap();
            assert_eq!(json, format!("\"{}\"", head.name()));
        }
        assert!("mean".parse::<Head>().is_err());
        for b in [Backbone::Scratch, Backbone::EfficientNetLite0] {
            assert_eq!(b.name().parse::<Backbone>().unwrap(), b);
        }
        assert!("resnet18".parse::<Backbone>().is_err());
        let lite = UNetConfig {
            encoder: Backbone::EfficientNetLite0,
            ..UNetConfig::default()
        };
        assert!(
            lite.validate().is_err(),
            "depth 4 on the pretrained encoder"
        );
        let lite = UNetConfig {
            depth: Backbone::EfficientNetLite0.default_depth(),
            ..lite
        };
        assert!(lite.check_input(64, 64).is_ok() && lite.check_input(48, 48).is_err());
    }
}
