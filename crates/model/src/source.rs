//! Where training examples come from: fresh synthetic scenes with robots whose class costs are
//! randomised per image, so the network must read costs from the measurements rather than
//! memorise them from appearance; and fixed labelled images with fresh transects each draw.

use energymap_data::{Environment, RobotProfile, Sample, SampleConfig, Scene};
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

    pub fn apply<R: Rng + ?Sized>(&self, robot: &RobotProfile, rng: &mut R) -> RobotProfile {
        let draw = |rng: &mut R, (a, b): (f32, f32)| if b > a { rng.random_range(a..b) } else { a };
        let k = draw(rng, self.scale);
        let uniform = self.uniform > 0.0 && rng.random_bool(self.uniform.clamp(0.0, 1.0));
        let mean = robot.costs.values().sum::<f32>() / robot.costs.len().max(1) as f32;
        let mut r = robot.clone();
        for v in r.costs.values_mut() {
            *v = if uniform {
                mean
            } else {
                *v * draw(rng, self.per_class)
            };
        }
        r.scaled(k)
    }
}

/// Something that yields training examples with targets.
pub trait ExampleSource {
    /// `count` examples, drawn with `rng`.
    fn draw(&mut self, count: usize, rng: &mut ChaCha8Rng) -> Result<Vec<Example>>;
}

/// Fresh procedural scenes of one environment, each measured along fresh transects by a
/// randomised robot, randomly rotated and mirrored.
#[derive(Debug, Clone)]
pub struct SyntheticSource {
    pub environment: Environment,
    pub robot: RobotProfile,
    pub costs: CostRandomisation,
    pub sample: SampleConfig,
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
                    let sample = Sample::generate(self.environment, &robot, &self.sample, seed)?;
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
    pub scenes: Vec<Scene>,
    pub robot: RobotProfile,
    pub costs: CostRandomisation,
    pub sample: SampleConfig,
    pub augment: bool,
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
                    let scene = random_crop(
                        &self.scenes[rng.random_range(0..self.scenes.len())],
                        self.sample.size,
                        rng,
                    );
                    let robot = self.costs.apply(&self.robot, rng);
                    let mut sub = ChaCha8Rng::seed_from_u64(rng.random());
                    let sample = Sample::measure(scene, &robot, &self.sample, &mut sub)?;
                    match example_of(&sample, self.augment, rng) {
                        Err(ModelError::NoMeasurements) if tries < 50 => tries += 1,
                        other => return other,
                    }
                }
            })
            .collect()
    }
}

/// A random `size` x `size` window of `scene`, or the scene itself when it is not larger.
fn random_crop(scene: &Scene, size: usize, rng: &mut ChaCha8Rng) -> Scene {
    let (w, h) = (scene.labels.width(), scene.labels.height());
    if size == 0 || w < size || h < size || (w == size && h == size) {
        return scene.clone();
    }
    let x0 = rng.random_range(0..=w - size);
    let y0 = rng.random_range(0..=h - size);
    scene
        .crop(x0, y0, size, size)
        .unwrap_or_else(|| scene.clone())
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

/// Examples of fixed scenes measured by `robot` as given, along transects drawn from `seed`
/// (one stream for all, in order); scenes whose transects all fell on untraversable ground
/// have nothing to set the scale and are left out.
pub fn measured_examples(
    scenes: &[Scene],
    robot: &RobotProfile,
    sample: &SampleConfig,
    seed: u64,
) -> Result<Vec<Example>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for scene in scenes {
        let s = Sample::measure(scene.clone(), robot, sample, &mut rng)?;
        match example_of(&s, false, &mut rng) {
            Ok(ex) => out.push(ex),
            Err(ModelError::NoMeasurements) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(out)
}
