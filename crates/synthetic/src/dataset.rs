//! Synthetic labelled samples and the paper-shaped synthetic dataset: scenes, transects,
//! simulated measurements and the reference's E/L ground truth, written in the labelled-folder
//! layout that [`energymap_formats::folder::LabelledFolder`] reads.

use std::io::Write;
use std::path::{Path, PathBuf};

use polars::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::scene::generate;
use energymap_data::robot::RobotProfile;
use energymap_data::scene::Environment;
use energymap_data::transect::{Orientation, TransectSet};
use energymap_data::{Sample, SampleConfig, image_seed};
use energymap_formats::Error as FormatError;
use energymap_formats::MeasurementsCsv;
use energymap_formats::io::{write_atomic, write_png, write_text};
use energymap_grid::Grid;

/// A generated scene of `environment`, driven by `robot` along fresh transects, with its
/// ground truth. A traversable class the transects missed gets the robot's own cost, and is
/// listed in `truth.unmeasured`.
///
/// ```
/// use energymap_data::{Environment, RobotProfile, SampleConfig};
/// use energymap_synthetic::generate_sample;
/// let rover = RobotProfile::builtin("rover").unwrap();
/// let config = SampleConfig { size: 128, ..SampleConfig::default() };
/// let s = generate_sample(Environment::Cornfield, &rover, &config, 3).unwrap();
/// // The reference's sparse transects: a few percent of the pixels at most.
/// assert!(s.coverage.fraction() < 0.05);
/// // Each measured class gets its E/L; the Rover's dirt is cheaper than its grass.
/// let e = |name| s.truth.classes.iter().find(|c| c.class == name).and_then(|c| c.value);
/// if let (Some(dirt), Some(grass)) = (e("dirt"), e("grass")) {
///     assert!(dirt < grass);
/// }
/// ```
pub fn generate_sample(
    environment: Environment,
    robot: &RobotProfile,
    config: &SampleConfig,
    seed: u64,
) -> energymap_data::Result<Sample> {
    Sample::generate_with(generate, environment, robot, config, seed)
}

/// One split of the synthetic dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitSpec {
    /// Folder name under the dataset root.
    pub name: String,
    /// The kind of scene its images show.
    pub environment: Environment,
    /// A built-in robot name.
    pub robot: String,
    /// Number of images.
    pub count: usize,
}

/// The whole dataset: splits, sizes and seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetConfig {
    /// Master seed: each image's own seed mixes it with its split's position and its index.
    pub seed: u64,
    /// Scene size, transects and simulated logging, shared by every split.
    pub sample: SampleConfig,
    /// The splits, in order: an image's seed depends on its split's position here.
    pub splits: Vec<SplitSpec>,
}

impl DatasetConfig {
    /// The reference's shape: 79 labelled cornfield images (40 train, 39 validation) with the
    /// Rover, a similar-area cornfield test set, and a garden with the Husky (4 images to
    /// fine-tune on, the rest to test).
    pub fn paper(seed: u64) -> Self {
        Self::with_counts(seed, 256, [40, 39, 20, 4, 20])
    }

    /// A small version for quick runs and tests.
    pub fn quick(seed: u64) -> Self {
        Self::with_counts(seed, 256, [12, 6, 6, 4, 6])
    }

    /// Counts for cornfield-train, cornfield-val, similar-area, garden-train, garden-test.
    pub fn with_counts(seed: u64, size: usize, counts: [usize; 5]) -> Self {
        let split = |name: &str, environment, robot: &str, count| SplitSpec {
            name: name.into(),
            environment,
            robot: robot.into(),
            count,
        };
        Self {
            seed,
            sample: SampleConfig {
                size,
                ..SampleConfig::default()
            },
            splits: vec![
                split(
                    "cornfield-train",
                    Environment::Cornfield,
                    "rover",
                    counts[0],
                ),
                split("cornfield-val", Environment::Cornfield, "rover", counts[1]),
                split(
                    "similar-area",
                    Environment::SimilarCornfield,
                    "rover",
                    counts[2],
                ),
                split("garden-train", Environment::Garden, "husky", counts[3]),
                split("garden-test", Environment::Garden, "husky", counts[4]),
            ],
        }
    }

    /// Total number of images.
    pub fn total(&self) -> usize {
        self.splits.iter().map(|s| s.count).sum()
    }

    /// Image `index` of the split named `split`, regenerated: the same sample (scene,
    /// transects, measurements, truth) that [`write_dataset`] writes, without reading files.
    pub fn sample(&self, split: &str, index: usize) -> Result<Sample> {
        let (k, spec) = self
            .splits
            .iter()
            .enumerate()
            .find(|(_, s)| s.name == split)
            .ok_or_else(|| Error::Invalid(format!("no split named '{split}'")))?;
        if index >= spec.count {
            return Err(Error::Invalid(format!(
                "split '{split}' has {} images, asked for image {index}",
                spec.count
            )));
        }
        let robot = self.robot_of(split)?;
        let seed = image_seed(self.seed, k as u64, index as u64);
        Ok(generate_sample(
            spec.environment,
            &robot,
            &self.sample,
            seed,
        )?)
    }

    /// Every image of a split, regenerated.
    pub fn samples(&self, split: &str) -> Result<Vec<Sample>> {
        let n = self
            .splits
            .iter()
            .find(|s| s.name == split)
            .map_or(0, |s| s.count);
        (0..n).map(|i| self.sample(split, i)).collect()
    }

    /// The robot of a split.
    pub fn robot_of(&self, split: &str) -> Result<RobotProfile> {
        let spec = self
            .splits
            .iter()
            .find(|s| s.name == split)
            .ok_or_else(|| Error::Invalid(format!("no split named '{split}'")))?;
        let robot = RobotProfile::builtin(&spec.robot).ok_or_else(|| {
            energymap_data::Error::UnknownRobot {
                name: spec.robot.clone(),
                builtins: energymap_data::robot::BUILTIN_ROBOTS.join(", "),
            }
        })?;
        Ok(robot)
    }
}

/// Per-split figures written to `split.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitSummary {
    /// The split's folder name.
    pub name: String,
    /// The kind of scene its images show.
    pub environment: Environment,
    /// The built-in robot that drove its transects.
    pub robot: String,
    /// Number of images.
    pub images: usize,
    /// Mean fraction of an image's pixels that the transects planned to cross (the reference:
    /// 1.5 %).
    pub mean_planned_coverage: f64,
    /// Mean fraction of an image's pixels that got a measurement.
    pub mean_measured_coverage: f64,
    /// Images where some traversable class got no measurement (its truth is the robot's cost).
    pub images_with_unmeasured_class: usize,
    /// Each class's name and its fraction of the split's pixels, in class-table order.
    pub class_pixel_share: Vec<(String, f64)>,
}

/// Writes every split under `out` (`<split>/{images,masks,measurements,truth,transects}/`,
/// `classes.toml`, `split.json`, and `dataset.json` at the root). `progress(done, total)` is
/// called after each image.
pub fn write_dataset(
    out: &Path,
    config: &DatasetConfig,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<SplitSummary>> {
    let total = config.total();
    let mut done = 0;
    let mut summaries = Vec::new();
    for (split_index, split) in config.splits.iter().enumerate() {
        let robot = config.robot_of(&split.name)?;
        let dir = out.join(&split.name);
        let classes = split.environment.class_table();
        write_text(&dir.join("classes.toml"), &classes.to_toml_string())?;
        let mut planned = 0.0;
        let mut measured = 0.0;
        let mut with_unmeasured = 0;
        let mut class_pixels = vec![0usize; classes.len()];
        for i in 0..split.count {
            let seed = image_seed(config.seed, split_index as u64, i as u64);
            let sample = generate_sample(split.environment, &robot, &config.sample, seed)?;
            let stem = format!("{}_{i:03}", split.name);
            write_sample(&dir, &stem, &sample)?;
            write_drive_logs(&dir, &stem, &sample, &robot, &config.sample.logging, seed)?;
            planned += sample.coverage.planned_fraction();
            measured += sample.coverage.fraction();
            with_unmeasured += usize::from(!sample.truth.unmeasured.is_empty());
            for &l in sample.scene.labels.as_slice() {
                class_pixels[l as usize] += 1;
            }
            done += 1;
            progress(done, total);
        }
        let n = split.count.max(1) as f64;
        let all: usize = class_pixels.iter().sum::<usize>().max(1);
        let summary = SplitSummary {
            name: split.name.clone(),
            environment: split.environment,
            robot: split.robot.clone(),
            images: split.count,
            mean_planned_coverage: planned / n,
            mean_measured_coverage: measured / n,
            images_with_unmeasured_class: with_unmeasured,
            class_pixel_share: classes
                .iter()
                .zip(&class_pixels)
                .map(|(c, &p)| (c.name.clone(), p as f64 / all as f64))
                .collect(),
        };
        write_json(&dir.join("split.json"), &summary)?;
        summaries.push(summary);
    }
    #[derive(Serialize)]
    struct Manifest<'a> {
        config: &'a DatasetConfig,
        splits: &'a [SplitSummary],
    }
    write_json(
        &out.join("dataset.json"),
        &Manifest {
            config,
            splits: &summaries,
        },
    )?;
    Ok(summaries)
}

/// The telemetry a robot would have logged on each of the sample's drives, one CSV per drive
/// (`telemetry/<stem>/drive_<k>.csv`, positions in metres): raw input for `energymap ingest`.
pub fn write_drive_logs(
    dir: &Path,
    stem: &str,
    sample: &Sample,
    robot: &RobotProfile,
    logging: &energymap_data::measure::LoggingConfig,
    seed: u64,
) -> Result<()> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x1095_0000_0000_0000);
    let mut t = 0.0;
    for (k, drive) in sample.transects.drives.iter().enumerate() {
        let log = energymap_data::simulate_drive(
            &sample.true_energy,
            drive,
            robot.noise_std,
            logging,
            t,
            &mut rng,
        );
        t = log.last().map_or(t, |s| s.time_s) + 60.0;
        if log.len() < 2 {
            continue;
        }
        let path = dir
            .join("telemetry")
            .join(stem)
            .join(format!("drive_{k:02}.csv"));
        energymap_formats::telemetry::write_log_csv(&path, &log, logging.gsd_m as f64)?;
    }
    Ok(())
}

/// Writes one sample's files under a split folder.
pub fn write_sample(dir: &Path, stem: &str, sample: &Sample) -> Result<()> {
    let path = |sub: &str, ext: &str| -> PathBuf { dir.join(sub).join(format!("{stem}.{ext}")) };
    write_png(&path("images", "png"), &sample.scene.rgb)?;
    write_png(
        &path("masks", "png"),
        &sample.scene.classes.colourise(&sample.scene.labels),
    )?;
    sample
        .measurements
        .write_csv(&path("measurements", "csv"))?;
    energymap_geo::write_energy_map(&path("truth", "tif"), &truth_file(sample), None)?;
    write_transects_csv(&path("transects", "csv"), &sample.transects)
}

/// The ground truth as an energy-map file: J/m, NaN where the robot cannot drive (and on
/// ignored classes), the convention of every map the project writes, so `energymap plan`
/// reads it as it reads a prediction. The in-memory truth keeps the reference's fixed cost.
fn truth_file(sample: &Sample) -> Grid<f32> {
    let classes = &sample.scene.classes;
    let labels = &sample.scene.labels;
    Grid::from_fn(labels.width(), labels.height(), |x, y| {
        match classes.get(*labels.get(x, y)) {
            Some(c) if c.traversable => *sample.truth.map.get(x, y),
            _ => f32::NAN,
        }
    })
}

/// Transect geometry: one row per planned transect (`x_px,y_px,orientation,length_px`).
pub fn write_transects_csv(path: &Path, set: &TransectSet) -> Result<()> {
    let table_err = |e: PolarsError| FormatError::Table {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let t = &set.transects;
    let mut df = df!(
        "x_px" => t.iter().map(|t| t.x as u32).collect::<Vec<_>>(),
        "y_px" => t.iter().map(|t| t.y as u32).collect::<Vec<_>>(),
        "orientation" => t.iter().map(|t| match t.orientation {
            Orientation::Horizontal => "horizontal",
            Orientation::Vertical => "vertical",
        }).collect::<Vec<_>>(),
        "length_px" => t.iter().map(|t| t.length as u32).collect::<Vec<_>>(),
    )
    .map_err(table_err)?;
    Ok(energymap_formats::table::write_csv(path, &mut df)?)
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    write_atomic(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value)
            .map_err(|e| FormatError::invalid(format!("{}: {e}", path.display())))?;
        w.write_all(b"\n").map_err(|e| FormatError::io(path, e))
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use energymap_data::measure::Measurements;
    use energymap_formats::folder::LabelledFolder;
    use energymap_geo::{MemoryCap, read_energy_map};

    #[test]
    fn written_split_reads_back_as_a_labelled_folder() {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = DatasetConfig::with_counts(5, 64, [2, 1, 1, 1, 1]);
        cfg.sample.transects.length = 20..=40;
        let mut calls = 0;
        let summaries = write_dataset(dir.path(), &cfg, |_, _| calls += 1).unwrap();
        assert_eq!(calls, 6);
        assert_eq!(summaries.len(), 5);
        let folder = LabelledFolder::open(&dir.path().join("cornfield-train")).unwrap();
        assert_eq!(folder.len(), 2);
        let img = folder.load(0).unwrap();
        let stem = &folder.entries()[0].stem;
        let truth = read_energy_map(
            &dir.path().join(format!("cornfield-train/truth/{stem}.tif")),
            MemoryCap::default(),
        )
        .unwrap()
        .map;
        assert_eq!((truth.width(), truth.height()), (64, 64));
        // NaN exactly where the robot cannot drive; the reference's E/L elsewhere.
        for (x, y, &e) in truth.iter_xy() {
            let class = folder.classes().get(*img.labels.get(x, y)).unwrap();
            assert_eq!(e.is_nan(), !class.traversable, "({x}, {y}): {e}");
        }
        let m = Measurements::read_csv(
            &dir.path()
                .join(format!("cornfield-train/measurements/{stem}.csv")),
            64,
            64,
        )
        .unwrap();
        let measurable = folder.classes().measurable_mask(&img.labels);
        assert!(m.points().iter().all(|p| *measurable.get(p.x, p.y)));
        assert!(dir.path().join("dataset.json").is_file());
        // Regenerating with the same seed gives identical files.
        let again = tempfile::tempdir().unwrap();
        write_dataset(again.path(), &cfg, |_, _| {}).unwrap();
        let a = std::fs::read(
            dir.path()
                .join(format!("cornfield-train/images/{stem}.png")),
        )
        .unwrap();
        let b = std::fs::read(
            again
                .path()
                .join(format!("cornfield-train/images/{stem}.png")),
        )
        .unwrap();
        assert_eq!(a, b);
    }
}
