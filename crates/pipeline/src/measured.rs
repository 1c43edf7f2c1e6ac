//! Measured crops: what every evaluation and prediction of labelled imagery starts from.

use energymap_data::{RobotProfile, Scene};
use energymap_data::{Sample, SampleConfig};
use energymap_model::{Example, measured_example};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::Result;

/// Measured crops with the network inputs built from them, in step. A crop whose transects
/// all fell on untraversable ground has no mean measurement to scale by: it is counted in
/// `skipped`, not kept.
#[derive(Debug, Clone, Default)]
pub struct Measured {
    /// The kept crops with their truth and measurements, one per example.
    pub samples: Vec<Sample>,
    /// The network inputs of `samples`, in the same order.
    pub examples: Vec<Example>,
    /// Crops dropped because every transect fell on untraversable ground.
    pub skipped: usize,
}

impl Measured {
    /// Crops kept.
    pub fn len(&self) -> usize {
        self.examples.len()
    }

    /// Whether no crop was kept.
    pub fn is_empty(&self) -> bool {
        self.examples.is_empty()
    }
}

/// The network inputs of samples measured already (a dataset split, say).
pub fn measured(samples: impl IntoIterator<Item = Sample>) -> Result<Measured> {
    let mut out = Measured::default();
    for s in samples {
        match measured_example(&s)? {
            Some(ex) => {
                out.examples.push(ex);
                out.samples.push(s);
            }
            None => out.skipped += 1,
        }
    }
    Ok(out)
}

/// Measures each scene by `robot` along transects of its own generator (`seed_of(k)` for the
/// k-th), so a crop's transects depend on the seed and the crop only, whichever method is
/// judged on them.
pub fn measure_each(
    scenes: Vec<Scene>,
    robot: &RobotProfile,
    sample: &SampleConfig,
    seed_of: impl Fn(usize) -> u64,
) -> Result<Measured> {
    let mut samples = Vec::with_capacity(scenes.len());
    for (k, scene) in scenes.into_iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(seed_of(k));
        samples.push(Sample::measure(scene, robot, sample, &mut rng)?);
    }
    measured(samples)
}
