//! Where training examples come from: fresh synthetic scenes with robots whose class costs are
//! randomised per image, so the network must read costs from the measurements rather than
//! memorise them from appearance; fixed labelled images with fresh transects each draw, varied
//! as real cameras and flights vary; and mixtures of both.

use energymap_data::{Environment, RobotProfile, Scene};
use energymap_data::{Sample, SampleConfig, SceneGenerator};
use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::example::Example;

/// How a robot's costs are randomised per example.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CostRandomisation {
    /// Overall factor on every traversable cost, drawn uniformly.
    pub scale: (f32, f32),
    /// Independent factor per class, drawn uniformly.
    pub per_class: (f32, f32),
    /// Chance that every traversable class costs the same: teaches the network that uniform
    /// measurements mean a uniform map (the reference's constant-input ablation).
    pub uniform: f64,
}

impl Default for CostRandomisation {
    fn default() -> Self {
        Self {
            scale: (0.6, 1.6),
            per_class: (0.8, 1.25),
            uniform: 0.1,
        }
    }
}

impl CostRandomisation {
    /// No randomisation: the robot as given.
    pub fn none() -> Self {
        Self {
            scale: (1.0, 1.0),
            per_class: (1.0, 1.0),
            uniform: 0.0,
        }
    }

    /// `robot` with costs drawn anew; its untraversable cost stays.
    pub fn apply<R: Rng + ?Sized>(&self, robot: &RobotProfile, rng: &mut R) -> RobotProfile {
        let k = uniform_in(rng, self.scale);
        let uniform = self.uniform > 0.0 && rng.random_bool(self.uniform.clamp(0.0, 1.0));
        let mean = robot.costs.values().sum::<f32>() / robot.costs.len().max(1) as f32;
        let mut r = robot.clone();
        for v in r.costs.values_mut() {
            *v = if uniform {
                mean
            } else {
                *v * uniform_in(rng, self.per_class)
            };
        }
        r.scaled(k)
    }
}

/// Something that yields training examples with targets. `Send`, because a training run draws
/// the next step's examples on a second thread while the current step trains.
pub trait ExampleSource: Send {
    /// `count` examples, drawn with `rng`.
    fn draw(&mut self, count: usize, rng: &mut ChaCha8Rng) -> Result<Vec<Example>>;
}

/// Fresh procedural scenes of one environment, each measured along fresh transects by a
/// randomised robot, randomly rotated and mirrored.
#[derive(Debug, Clone)]
pub struct SyntheticSource {
    /// `energymap_synthetic::generate`, or any other maker of scenes.
    pub generate: SceneGenerator,
    /// The kind of scene generated.
    pub environment: Environment,
    /// The robot whose costs are randomised for each scene.
    pub robot: RobotProfile,
    /// How its costs are randomised.
    pub costs: CostRandomisation,
    /// Scene size, transects and logging.
    pub sample: SampleConfig,
    /// Random quarter turns and mirroring.
    pub augment: bool,
}

impl ExampleSource for SyntheticSource {
    fn draw(&mut self, count: usize, rng: &mut ChaCha8Rng) -> Result<Vec<Example>> {
        (0..count)
            .map(|_| {
                // A scene whose transects all fell on untraversable ground has no measurement
                // to set the scale: draw another.
                let mut tries = 0;
                loop {
                    let robot = self.costs.apply(&self.robot, rng);
                    let seed = rng.random::<u64>();
                    let sample = Sample::generate_with(
                        self.generate,
                        self.environment,
                        &robot,
                        &self.sample,
                        seed,
                    )?;
                    match example_of(&sample, self.augment, rng) {
                        Err(ModelError::NoMeasurements) if tries < 20 => tries += 1,
                        other => return other,
                    }
                }
            })
            .collect()
    }
}

/// Fixed labelled scenes (a few images of a new site, say), re-measured along fresh transects
/// on every draw; a scene larger than `sample.size` gives a random crop of that size.
#[derive(Debug, Clone)]
pub struct SceneSource {
    /// The labelled scenes, each drawn with equal chance; none is an error on drawing.
    pub scenes: Vec<Scene>,
    /// The robot whose costs are randomised for each draw.
    pub robot: RobotProfile,
    /// How its costs are randomised.
    pub costs: CostRandomisation,
    /// Crop size, transects and logging.
    pub sample: SampleConfig,
    /// How each crop is varied.
    pub augment: Augment,
}

/// How a drawn crop is varied before it is measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Augment {
    /// Random quarter turns and mirroring (transects stay straight one-pixel lines).
    pub geometric: bool,
    /// Range of the ground-sample-distance factor s, drawn log-uniformly: the crop covers
    /// `size * s` image pixels, resampled to `size` (labels by nearest neighbour). Unit-distance
    /// energy is per metre, so only the pixels change, not the costs. `(1, 1)` keeps the GSD.
    pub scale: (f32, f32),
    /// Colour, exposure, focus and compression of real cameras; `None` keeps the pixels.
    pub photometric: Option<Photometric>,
}

impl Augment {
    /// Turns and mirroring only: synthetic scenes, and a site's own images.
    pub fn geometric() -> Self {
        Self {
            geometric: true,
            scale: (1.0, 1.0),
            photometric: None,
        }
    }

    /// Nothing varied.
    pub fn none() -> Self {
        Self {
            geometric: false,
            ..Self::geometric()
        }
    }

    /// What orthophotos of other flights and cameras differ in: GSD within 0.7x to 1.4x,
    /// and [`Photometric::default`].
    pub fn real_imagery() -> Self {
        Self {
            geometric: true,
            scale: (0.7, 1.4),
            photometric: Some(Photometric::default()),
        }
    }
}

/// Photometric variation, each factor drawn uniformly per example.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Photometric {
    /// Factor on every channel (exposure).
    pub brightness: (f32, f32),
    /// Factor on the deviation from the image's mean grey.
    pub contrast: (f32, f32),
    /// Factor on each pixel's deviation from its grey.
    pub saturation: (f32, f32),
    /// Each channel's gain is drawn within 1 +- this (white balance).
    pub channel_gain: f32,
    /// Chance of a Gaussian blur, and its sigma range (px): focus, motion, resampling.
    pub blur_chance: f64,
    /// Range of the blur's sigma (px), drawn uniformly.
    pub blur_sigma: (f32, f32),
    /// Chance of a JPEG round trip, and its quality range: the artefacts of compressed tiles.
    pub jpeg_chance: f64,
    /// Range of the JPEG quality (1 to 100), drawn uniformly.
    pub jpeg_quality: (u8, u8),
}

impl Default for Photometric {
    fn default() -> Self {
        Self {
            brightness: (0.75, 1.3),
            contrast: (0.75, 1.3),
            saturation: (0.7, 1.3),
            channel_gain: 0.08,
            blur_chance: 0.3,
            blur_sigma: (0.4, 1.5),
            jpeg_chance: 0.3,
            jpeg_quality: (30, 90),
        }
    }
}

impl Photometric {
    /// `rgb` as another camera on another day might have taken it.
    pub fn apply<R: Rng + ?Sized>(&self, rgb: &RgbImage, rng: &mut R) -> RgbImage {
        let (bright, contrast, sat) = (
            uniform_in(rng, self.brightness),
            uniform_in(rng, self.contrast),
            uniform_in(rng, self.saturation),
        );
        let g = self.channel_gain.abs();
        let gain: [f32; 3] = std::array::from_fn(|_| uniform_in(rng, (1.0 - g, 1.0 + g)));
        let grey = |p: &[u8; 3]| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32;
        let n = (rgb.width() as usize * rgb.height() as usize).max(1);
        let mean = rgb.pixels().map(|p| grey(&p.0)).sum::<f32>() / n as f32;
        let mut out = rgb.clone();
        for p in out.pixels_mut() {
            let y = grey(&p.0);
            for (c, v) in p.0.iter_mut().enumerate() {
                let coloured = y + sat * (*v as f32 - y);
                let stretched = mean + contrast * (coloured - mean);
                *v = (stretched * bright * gain[c]).round().clamp(0.0, 255.0) as u8;
            }
        }
        if rng.random_bool(self.blur_chance.clamp(0.0, 1.0)) {
            out = image::imageops::blur(&out, uniform_in(rng, self.blur_sigma));
        }
        if rng.random_bool(self.jpeg_chance.clamp(0.0, 1.0)) {
            let (a, b) = self.jpeg_quality;
            let q = if b > a { rng.random_range(a..=b) } else { a };
            // An in-memory round trip of a valid image does not fail; if it did, the
            // example would simply keep its uncompressed pixels.
            if let Some(j) = jpeg_round_trip(&out, q.clamp(1, 100)) {
                out = j;
            }
        }
        out
    }
}

impl ExampleSource for SceneSource {
    fn draw(&mut self, count: usize, rng: &mut ChaCha8Rng) -> Result<Vec<Example>> {
        if self.scenes.is_empty() {
            return Err(ModelError::BadBatch);
        }
        (0..count)
            .map(|_| {
                // A crop all of water or buildings, say, measures nothing: draw another.
                let mut tries = 0;
                loop {
                    let mut scene = random_crop(
                        &self.scenes[rng.random_range(0..self.scenes.len())],
                        self.sample.size,
                        self.augment.scale,
                        rng,
                    );
                    if let Some(p) = &self.augment.photometric {
                        scene.rgb = p.apply(&scene.rgb, rng);
                    }
                    let robot = self.costs.apply(&self.robot, rng);
                    let mut sub = ChaCha8Rng::seed_from_u64(rng.random());
                    let sample = Sample::measure(scene, &robot, &self.sample, &mut sub)?;
                    match example_of(&sample, self.augment.geometric, rng) {
                        Err(ModelError::NoMeasurements) if tries < 50 => tries += 1,
                        other => return other,
                    }
                }
            })
            .collect()
    }
}

/// Examples from several sources, each example from one picked at random by its weight:
/// synthetic scenes and real labelled tiles in one pretraining, say.
pub struct Mixture {
    /// Each source with its weight (relative; negative counts as 0).
    pub parts: Vec<(f64, Box<dyn ExampleSource>)>,
}

impl ExampleSource for Mixture {
    fn draw(&mut self, count: usize, rng: &mut ChaCha8Rng) -> Result<Vec<Example>> {
        let total: f64 = self.parts.iter().map(|(w, _)| w.max(0.0)).sum();
        if !(total > 0.0 && total.is_finite()) {
            return Err(ModelError::BadBatch);
        }
        let mut out = Vec::with_capacity(count);
        for _ in 0..count {
            let mut u = rng.random::<f64>() * total;
            let mut pick = self.parts.len() - 1;
            for (i, (w, _)) in self.parts.iter().enumerate() {
                if u < w.max(0.0) {
                    pick = i;
                    break;
                }
                u -= w.max(0.0);
            }
            out.extend(self.parts[pick].1.draw(1, rng)?);
        }
        Ok(out)
    }
}

/// A random `size` x `size` window of `scene` (covering `size * s` pixels resampled to `size`,
/// s drawn log-uniformly from `scale`), or the scene itself when it is not larger.
fn random_crop(scene: &Scene, size: usize, scale: (f32, f32), rng: &mut ChaCha8Rng) -> Scene {
    let (w, h) = (scene.labels.width(), scene.labels.height());
    if size == 0 || w < size || h < size || (w == size && h == size) {
        return scene.clone();
    }
    let (lo, hi) = (scale.0.max(1e-3).ln(), scale.1.max(1e-3).ln());
    let s = if hi > lo {
        rng.random_range(lo..hi).exp()
    } else {
        lo.exp()
    };
    let side = ((size as f32 * s).round() as usize).clamp(1, w.min(h));
    let x0 = rng.random_range(0..=w - side);
    let y0 = rng.random_range(0..=h - side);
    let Some(crop) = scene.crop(x0, y0, side, side) else {
        return scene.clone();
    };
    if side == size {
        return crop;
    }
    crop.resized(size, size).unwrap_or(crop)
}

/// A uniform draw from `[a, b)`, or `a` when the range is empty (a fixed factor).
fn uniform_in<R: Rng + ?Sized>(rng: &mut R, (a, b): (f32, f32)) -> f32 {
    if b > a { rng.random_range(a..b) } else { a }
}

fn jpeg_round_trip(rgb: &RgbImage, quality: u8) -> Option<RgbImage> {
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality)
        .encode_image(rgb)
        .ok()?;
    Some(
        image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
            .ok()?
            .to_rgb8(),
    )
}

/// The example of a measured sample, with targets, randomly transformed when `augment`.
pub fn example_of(sample: &Sample, augment: bool, rng: &mut ChaCha8Rng) -> Result<Example> {
    let ex = Example::new(&sample.scene.rgb, &sample.measurements)?.with_target(
        &sample.truth.map,
        &sample.scene.labels,
        &sample.scene.classes,
    )?;
    Ok(if augment {
        // Quarter turns would give non-square images another shape than their batch.
        let turns = if ex.width == ex.height {
            rng.random_range(0..4)
        } else {
            2 * rng.random_range(0..2)
        };
        ex.transformed(turns, rng.random_bool(0.5))
    } else {
        ex
    })
}

/// The example of a measured sample as it is (targets, no augmentation); `None` when every
/// transect fell on untraversable ground, so nothing sets the scale. The one place that skip
/// is decided.
pub fn measured_example(sample: &Sample) -> Result<Option<Example>> {
    let ex = Example::new(&sample.scene.rgb, &sample.measurements);
    match ex {
        Ok(ex) => Ok(Some(ex.with_target(
            &sample.truth.map,
            &sample.scene.labels,
            &sample.scene.classes,
        )?)),
        Err(ModelError::NoMeasurements) => Ok(None),
        Err(e) => Err(e),
    }
}

/// Examples of fixed scenes measured by `robot` as given, along transects drawn from `seed`
/// (one stream for all, in order); scenes whose transects all fell on untraversable ground
/// have nothing to set the scale and are left out.
pub fn measured_examples(
    scenes: &[Scene],
    robot: &RobotProfile,
    sample: &SampleConfig,
    seed: u64,
) -> Result<Vec<Example>> {
    Ok(measured_samples(scenes, robot, sample, seed)?
        .into_iter()
        .map(|(_, ex)| ex)
        .collect())
}

/// As [`measured_examples`], with each example's measured sample (truth, transects) beside it.
pub fn measured_samples(
    scenes: &[Scene],
    robot: &RobotProfile,
    sample: &SampleConfig,
    seed: u64,
) -> Result<Vec<(Sample, Example)>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for scene in scenes {
        let s = Sample::measure(scene.clone(), robot, sample, &mut rng)?;
        if let Some(ex) = measured_example(&s)? {
            out.push((s, ex));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use energymap_synthetic::generate;

    #[test]
    fn photometric_variation_is_seeded_and_changes_the_pixels() {
        let scene = generate(Environment::Garden, 48, 40, 3);
        let p = Photometric {
            blur_chance: 1.0,
            jpeg_chance: 1.0,
            ..Photometric::default()
        };
        let a = p.apply(&scene.rgb, &mut ChaCha8Rng::seed_from_u64(5));
        let b = p.apply(&scene.rgb, &mut ChaCha8Rng::seed_from_u64(5));
        let c = p.apply(&scene.rgb, &mut ChaCha8Rng::seed_from_u64(6));
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, scene.rgb);
        assert_eq!(a.dimensions(), scene.rgb.dimensions());
    }

    #[test]
    fn a_rescaled_crop_keeps_its_size_and_the_scene_classes() {
        let scene = generate(Environment::Garden, 96, 80, 1);
        let present: std::collections::BTreeSet<u8> =
            scene.labels.as_slice().iter().copied().collect();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for scale in [(0.5, 0.5), (2.0, 2.0), (0.7, 1.4)] {
            let c = random_crop(&scene, 32, scale, &mut rng);
            assert_eq!(c.rgb.dimensions(), (32, 32));
            assert_eq!((c.labels.width(), c.labels.height()), (32, 32));
            // Nearest-neighbour labels: no class the scene lacks.
            assert!(c.labels.as_slice().iter().all(|l| present.contains(l)));
        }
        // The GSD kept: a plain crop, the random stream as before.
        let mut r1 = ChaCha8Rng::seed_from_u64(9);
        let plain = random_crop(&scene, 32, (1.0, 1.0), &mut r1);
        let mut r2 = ChaCha8Rng::seed_from_u64(9);
        let x0 = r2.random_range(0..=96 - 32);
        let y0 = r2.random_range(0..=80 - 32);
        assert_eq!(plain.rgb, scene.crop(x0, y0, 32, 32).unwrap().rgb);
    }

    /// Examples whose width names the part they came from.
    struct Marked(usize);

    impl ExampleSource for Marked {
        fn draw(&mut self, count: usize, _: &mut ChaCha8Rng) -> Result<Vec<Example>> {
            Ok((0..count)
                .map(|_| Example {
                    width: self.0,
                    height: 1,
                    input: Vec::new(),
                    scale: 1.0,
                    target: None,
                })
                .collect())
        }
    }

    #[test]
    fn a_mixture_draws_each_part_by_its_weight() {
        let mut mix = Mixture {
            parts: vec![
                (0.25, Box::new(Marked(1))),
                (0.0, Box::new(Marked(2))),
                (0.75, Box::new(Marked(3))),
            ],
        };
        let drawn = mix.draw(4000, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
        let count = |w: usize| drawn.iter().filter(|e| e.width == w).count() as f64;
        assert_eq!(count(2), 0.0);
        assert!((count(1) / 4000.0 - 0.25).abs() < 0.03, "{}", count(1));
        assert_eq!(count(1) + count(3), 4000.0);
        let mut empty = Mixture { parts: Vec::new() };
        assert!(matches!(
            empty.draw(1, &mut ChaCha8Rng::seed_from_u64(0)),
            Err(ModelError::BadBatch)
        ));
    }
}
