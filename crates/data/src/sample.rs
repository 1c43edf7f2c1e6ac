//! A scene measured along transects, with the reference's ground truth: what training,
//! the baselines and the metrics consume, whatever made the scene.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::measure::{LoggingConfig, Measurements, simulate_transects};
use crate::robot::RobotProfile;
use crate::scene::{Environment, Scene};
use crate::transect::{Coverage, Transect, TransectConfig, TransectSet};
use crate::truth::{GroundTruth, Unmeasured, interpolate_ground_truth};
use energymap_grid::Grid;

/// One labelled image measured along transects: the unit every trainer, baseline and
/// metric consumes, whether its scene was generated or read from a labelled folder.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The image, its per-pixel labels and its class table.
    pub scene: Scene,
    /// The robot's true per-pixel e (J/m): what an ideal map would show.
    pub true_energy: Grid<f32>,
    /// The transects as planned, and the traversable pieces of them that were driven.
    pub transects: TransectSet,
    /// Share of the pixels planned and measured (the reference: about 1.5 % at 256x256).
    pub coverage: Coverage,
    /// The simulated logs along the driven pieces, per pixel (J/m): the sparse input.
    pub measurements: Measurements,
    /// The reference's ground truth (per-class E/L of the measurements).
    pub truth: GroundTruth,
}

/// How samples are drawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleConfig {
    /// Side of generated scenes, which are square (px; the reference: 256).
    /// [`Sample::measure`] keeps the scene's own size.
    pub size: usize,
    /// How many transects and how long (the reference: 6 to 16, of 60 to 120 px).
    pub transects: TransectConfig,
    /// The simulated robot's speed, logging rate and ground sample distance (m/px).
    pub logging: LoggingConfig,
}

impl Default for SampleConfig {
    fn default() -> Self {
        Self {
            size: 256,
            transects: TransectConfig::default(),
            logging: LoggingConfig::default(),
        }
    }
}

/// Makes the scene of one seed (`environment`, width, height, seed):
/// `energymap_synthetic::generate` for the study's scenes. A function rather than a
/// dependency, so that the crates which train on generated scenes (the network) do not pull
/// the synthesis in.
pub type SceneGenerator = fn(Environment, usize, usize, u64) -> Scene;

impl Sample {
    /// A scene of `environment` from `generate`, measured by `robot` along fresh transects,
    /// all drawn from `seed`. A traversable class the transects missed gets the robot's own
    /// cost, and is listed in `truth.unmeasured`.
    pub fn generate_with(
        generate: SceneGenerator,
        environment: Environment,
        robot: &RobotProfile,
        config: &SampleConfig,
        seed: u64,
    ) -> Result<Self> {
        let scene = generate(environment, config.size, config.size, seed);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7a5e_c700_0000_0000);
        Self::measure(scene, robot, config, &mut rng)
    }

    /// Measures an existing scene with transects drawn from `rng`.
    ///
    /// ```
    /// use energymap_data::{Environment, RobotProfile, Sample, SampleConfig, Scene};
    /// use energymap_grid::Grid;
    /// use rand::SeedableRng;
    /// // A garden whose left half is dirt and right half grass, measured by the Husky along
    /// // the reference's transects.
    /// let classes = Environment::Garden.class_table();
    /// let (dirt, grass) = (classes.index_of("dirt").unwrap(), classes.index_of("grass").unwrap());
    /// let labels = Grid::from_fn(128, 128, |x, _| if x < 64 { dirt } else { grass });
    /// let scene = Scene::from_labelled(image::RgbImage::new(128, 128), labels, classes);
    /// let husky = RobotProfile::builtin("husky").unwrap();
    /// let config = SampleConfig { size: 128, ..SampleConfig::default() };
    /// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    /// let s = Sample::measure(scene, &husky, &config, &mut rng).unwrap();
    /// assert!(!s.measurements.is_empty());
    /// assert!(s.measurements.points().iter().all(|m| m.e > 100.0 && m.e < 300.0));
    /// ```
    pub fn measure(
        scene: Scene,
        robot: &RobotProfile,
        config: &SampleConfig,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let measurable = scene.classes.measurable_mask(&scene.labels);
        let transects = TransectSet::sample(&measurable, &config.transects, rng);
        Self::measure_along(scene, robot, config, transects.transects, rng)
    }

    /// Measures an existing scene along `planned` transects (a drive plan's, say): the robot
    /// drives their traversable pieces, in order, logging with noise from `rng`. Transects
    /// appended to a plan leave the logs of the earlier ones as they were for the same `rng`
    /// state, since each transect draws its noise in turn.
    pub fn measure_along(
        scene: Scene,
        robot: &RobotProfile,
        config: &SampleConfig,
        planned: Vec<Transect>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let true_energy = robot.energy_map(&scene.labels, &scene.classes)?;
        let measurable = scene.classes.measurable_mask(&scene.labels);
        let transects = TransectSet::from_transects(planned, &measurable);
        let coverage = transects.coverage(&measurable);
        let measurements = simulate_transects(
            &true_energy,
            &transects.drives,
            robot.noise_std,
            &config.logging,
            rng,
        )?;
        let truth = interpolate_ground_truth(
            &scene.labels,
            &scene.classes,
            &measurements,
            robot.untraversable_cost,
            config.logging.gsd_m,
            Unmeasured::Robot(robot),
        )?;
        Ok(Self {
            scene,
            true_energy,
            transects,
            coverage,
            measurements,
            truth,
        })
    }
}

/// A well-mixed seed per image (splitmix64), so neighbouring images are unrelated.
pub fn image_seed(seed: u64, split: u64, index: u64) -> u64 {
    let mut z = seed
        .wrapping_add(split.wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(index.wrapping_mul(0xD1B5_4A32_D192_ED03));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
