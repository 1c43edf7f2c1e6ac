//! Training and inference throughput of the U-Net on synthetic inputs, and the arithmetic it
//! costs: the figures `cargo xtask bench` sets beside PyTorch's.

use std::time::Instant;

use burn::tensor::Device;
use energymap_data::{Environment, RobotProfile};
use energymap_data::{SampleConfig, SceneGenerator};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::{
    CostRandomisation, EnergyNet, ExampleSource, Result, SyntheticSource, TrainConfig, Trainer,
    UNetConfig,
};

/// One throughput measurement: `steps` timed calls after one untimed warm-up of each.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Throughput {
    /// The network's base width (channels of its first level).
    pub width: usize,
    /// Learnable parameters.
    pub params: usize,
    /// Examples per step.
    pub batch: usize,
    /// Side of the square examples (px).
    pub size: usize,
    /// Images per second through training steps (forward, backward, Adam).
    pub train_images_per_s: f64,
    /// Images per second through batched predictions.
    pub infer_images_per_s: f64,
}

/// Times `steps` training steps (forward, backward, Adam) and `steps` batched predictions of
/// a network of `config` on `batch` `size`-pixel examples of cornfield scenes from `generate`
/// (`energymap_synthetic::generate`).
pub fn measure_throughput(
    generate: SceneGenerator,
    config: &UNetConfig,
    batch: usize,
    size: usize,
    steps: usize,
    device: &Device,
) -> Result<Throughput> {
    let mut source = SyntheticSource {
        generate,
        environment: Environment::Cornfield,
        robot: RobotProfile::builtin("rover").expect("a built-in robot"),
        costs: CostRandomisation::default(),
        sample: SampleConfig {
            size,
            ..SampleConfig::default()
        },
        augment: true,
    };
    let examples = source.draw(batch, &mut ChaCha8Rng::seed_from_u64(1))?;
    let net = EnergyNet::new(config, device, 0)?;
    let params = net.num_params();
    let refs: Vec<_> = examples.iter().collect();
    net.predict(&refs, 250.0, device)?;
    let t = Instant::now();
    for _ in 0..steps {
        net.predict(&refs, 250.0, device)?;
    }
    let infer = (steps * batch) as f64 / t.elapsed().as_secs_f64();
    let mut trainer = Trainer::new(net, TrainConfig::default(), device);
    trainer.step(&examples)?;
    let t = Instant::now();
    for _ in 0..steps {
        trainer.step(&examples)?;
    }
    let train = (steps * batch) as f64 / t.elapsed().as_secs_f64();
    Ok(Throughput {
        width: config.base_width,
        params,
        batch,
        size,
        train_images_per_s: train,
        infer_images_per_s: infer,
    })
}

impl UNetConfig {
    /// Floating-point operations (multiply and add counted apart) of one forward pass over a
    /// `size` x `size` image: the convolutions, which are all but a fraction of a percent of
    /// the work. A training step costs about three times this (forward, input and weight
    /// gradients).
    pub fn forward_flop(&self, size: usize) -> f64 {
        let conv = |c_in: usize, c_out: usize, taps: usize, pixels: usize| {
            2.0 * (c_in * c_out * taps * pixels) as f64
        };
        let encoders: &[usize] = match self.fusion {
            crate::Fusion::Early => &[4],
            crate::Fusion::Late => &[3, 1],
        };
        let fused = encoders.len();
        let mut flop = 0.0;
        for &input in encoders {
            let mut c_in = input;
            for level in 0..=self.depth {
                let (c, pixels) = (self.base_width << level, (size >> level).pow(2));
                flop += conv(c_in, c, 9, pixels) + conv(c, c, 9, pixels);
                c_in = c;
            }
        }
        for level in (0..self.depth).rev() {
            let (c, pixels) = (self.base_width << level, (size >> level).pow(2));
            let below = if level + 1 == self.depth {
                fused * (self.base_width << self.depth)
            } else {
                self.base_width << (level + 1)
            };
            // The 2x2 stride-2 transposed convolution: each input pixel feeds 4 outputs.
            flop += conv(below, c, 4, (size >> (level + 1)).pow(2));
            flop += conv(c + fused * c, c, 9, pixels) + conv(c, c, 9, pixels);
        }
        let head = crate::OUTPUT_CHANNELS + usize::from(self.head.is_pooled()) * crate::SEGMENTS;
        flop + conv(self.base_width, head, 1, size * size)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Counted by hand for width 16, depth 4, early fusion, 256x256: 5.813 GFLOP in the 3x3
    /// convolutions of encoder and decoder, 0.268 in the transposed ones, 0.004 in the head.
    #[test]
    fn forward_flop_counts_every_convolution() {
        let config = UNetConfig::default();
        assert_eq!(config.forward_flop(256), 6_085_935_104.0);
        let late = UNetConfig {
            fusion: crate::Fusion::Late,
            ..UNetConfig::default()
        };
        assert!(late.forward_flop(256) > config.forward_flop(256));
    }
}
