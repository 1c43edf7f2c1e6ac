//! The study behind `cargo xtask reproduce`: every experiment, in order, into
//! `experiments/results/<profile>/`, each a stage skipped while its inputs are unchanged, and
//! the report. An application over the pipeline crate (its errors are `anyhow`'s); a library
//! so that its stage logic is tested and the xtask stays a command line.

pub mod alloc;
mod context;
mod experiments;
mod figures;
pub mod models;
pub mod orthophoto;
mod profile;
mod real;
mod report;
pub mod results;
pub mod results_page;
mod scale_change;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use energymap_data::Sample;
use energymap_data::transect::{TransectConfig, TransectSet};
use energymap_data::{Environment, RobotProfile};
use energymap_formats::io::{write_png, write_text};
use energymap_gp_baseline::{CompareOptions, SamplingCase, compare_sampling};
use energymap_grid::Grid;
use energymap_pipeline::{Stage, StageState};
use energymap_plot::viz::{colour_map, overlay_measurements, side_by_side, stacked};
use energymap_plot::{titled, with_colour_bar};
use energymap_synthetic::{DatasetConfig, SplitSummary, write_dataset};
pub use models::Model;
use polars::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use results::{Outcome, Results};
use serde_json::json;

/// How to run the study (`cargo xtask reproduce`'s flags).
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// The reference's scale (hours) instead of the quick profile (minutes).
    pub full: bool,
    /// Only these experiments (all when empty).
    pub only: Vec<String>,
    pub seed: u64,
    /// Rerun stages even when their inputs are unchanged.
    pub force: bool,
    /// Where the networks run: `cpu` (burn's flex backend) or a device of a backend compiled in.
    pub device: String,
    /// The networks' head, instead of the profile's.
    pub head: Option<energymap_model::Head>,
}

/// An experiment of the study, the trained networks it reads (`models/<name>`) and how it
/// runs. The networks are part of its stage inputs, so retraining one reruns the experiments
/// that read it.
pub struct Experiment {
    pub name: &'static str,
    pub models: &'static [Model],
    run: fn(&mut Run<'_>) -> Result<Outcome>,
}

/// What an experiment's run sees: the shared context, the flags, the output folder, and the
/// dataset's splits (the `dataset` experiment leaves them for the next ones).
struct Run<'a> {
    cx: &'a mut context::Context,
    args: &'a Options,
    out: &'a Path,
    splits: &'a mut Option<Vec<SplitSummary>>,
    data_dir: &'a Path,
}

const fn experiment(
    name: &'static str,
    models: &'static [Model],
    run: fn(&mut Run<'_>) -> Result<Outcome>,
) -> Experiment {
    Experiment { name, models, run }
}

/// Every experiment of the study, in run order.
pub const EXPERIMENTS: [Experiment; 16] = [
    experiment("dataset", &[], |r| {
        *r.splits = Some(dataset_stage(r.data_dir, &r.cx.dataset, r.args.force)?);
        Ok(Outcome::Files)
    }),
    experiment("transect_coverage", &[], |r| {
        let s = r.splits.as_deref().context("dataset stage did not run")?;
        let draws = if r.args.full { 4000 } else { 1000 };
        let mean = transect_coverage(r.out, s, r.args.seed, draws)?;
        Ok(Outcome::TransectCoverage(results::TransectCoverage {
            mean,
        }))
    }),
    experiment("scene_samples", &[], |r| {
        let paths = write_scene_samples(&r.out.join("figures"), r.args.seed, true)?;
        println!("[scene_samples] wrote {} figures", paths.len());
        Ok(Outcome::Files)
    }),
    experiment("gp_sampling", &[], |r| {
        let maps = if r.args.full { 20 } else { 4 };
        let (uniform_mare, transect_mare) = gp_sampling(r.out, r.args.seed, maps)?;
        Ok(Outcome::GpSampling(results::GpSampling {
            uniform_mare,
            transect_mare,
        }))
    }),
    experiment(
        "map_building",
        &[Model::Early, Model::LiteEarly, Model::LiteEarlyUnfrozen],
        |r| experiments::map_building::map_building(r.cx),
    ),
    experiment("heldout_transects", &[Model::Early], |r| {
        experiments::heldout_transects::heldout_transects(r.cx)
    }),
    experiment("similar_area", &[Model::Early], |r| {
        experiments::similar_area::similar_area(r.cx)
    }),
    experiment(
        "finetune_new_robot",
        &[Model::Early, Model::LiteEarlyUnfrozen],
        |r| experiments::finetune_new_robot::finetune_new_robot(r.cx),
    ),
    experiment("finetune_options", &[Model::Early], |r| {
        experiments::finetune_options::finetune_options(r.cx)
    }),
    experiment("measurement_ablation", &[Model::Early], |r| {
        experiments::measurement_ablation::measurement_ablation(r.cx)
    }),
    experiment(
        "fusion_ablation",
        &[
            Model::Early,
            Model::Late,
            Model::LiteEarlyUnfrozen,
            Model::LiteLateUnfrozen,
        ],
        |r| experiments::fusion_ablation::fusion_ablation(r.cx),
    ),
    experiment(
        "head_ablation",
        &[Model::Early, Model::Direct, Model::Pooled],
        |r| experiments::head_ablation::head_ablation(r.cx),
    ),
    experiment("baselines", &[Model::Early], |r| {
        experiments::baselines::baselines(r.cx)
    }),
    experiment(
        "real_imagery",
        &[Model::Early, Model::LiteEarly, Model::LiteEarlyUnfrozen],
        |r| {
            Ok(match experiments::real_imagery::real_imagery(r.cx)? {
                Some(found) => Outcome::RealImagery(found),
                None => Outcome::RealImagerySkipped {
                    reason: "the real imagery was not found".into(),
                },
            })
        },
    ),
    experiment(
        "path_planning",
        &[
            Model::Early,
            Model::Finetuned,
            Model::Dubai,
            Model::LiteEarlyUnfrozen,
            Model::FinetunedLite,
            Model::DubaiLite,
        ],
        |r| experiments::path_planning::path_planning(r.cx),
    ),
    experiment("scaling", &[Model::Early], |r| {
        experiments::scaling::scaling(r.cx)
    }),
];

/// Runs the study into `experiments/results/<profile>/` of the workspace.
pub fn run(args: &Options) -> Result<()> {
    let profile = if args.full { "full" } else { "quick" };
    let root = workspace_root();
    let out = root.join("experiments/results").join(profile);
    let data_dir = root.join("datasets/synthetic").join(profile);
    let names: Vec<&str> = EXPERIMENTS.iter().map(|e| e.name).collect();
    for only in &args.only {
        anyhow::ensure!(
            names.contains(&only.as_str()),
            "unknown experiment '{only}'; known: {}",
            names.join(", ")
        );
    }
    let config = if args.full {
        DatasetConfig::paper(args.seed)
    } else {
        DatasetConfig::quick(args.seed)
    };
    let wanted = |name: &str| args.only.is_empty() || args.only.iter().any(|o| o == name);
    let started = Instant::now();
    // Results of earlier runs stay when `--only` reruns one experiment.
    let mut results = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Summary>(&t).ok())
        .map(|s| s.results)
        .unwrap_or_default();
    let mut splits: Option<Vec<SplitSummary>> = None;
    let mut net_profile = if args.full {
        profile::Profile::full()
    } else {
        profile::Profile::quick()
    };
    if let Some(head) = args.head {
        net_profile.net.head = head;
    }
    let device = energymap_model::device(&args.device)?;
    let real_dir = std::env::var_os("ENERGYMAP_DUBAI_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("datasets/dubai-aerial"));
    let real = real::RealImagery::open(&real_dir)?;
    if real.is_none() {
        println!(
            "[real imagery] {} not found: pretraining on synthetic scenes alone, real-imagery experiments skipped",
            real_dir.display()
        );
    }
    let mut cx = context::Context::new(
        &out,
        net_profile,
        config.clone(),
        args.seed,
        args.force,
        device,
        real,
    );

    // Inputs beyond the profile: the device (timings depend on it) and the real imagery.
    let extra = json!({
        "device": args.device,
        "real_imagery": real_dir.display().to_string(),
        "real_classes": std::fs::metadata(real_dir.join("classes.toml"))
            .ok()
            .and_then(|m| m.modified().ok())
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map(|d| d.as_nanos().to_string()),
    });
    for experiment in &EXPERIMENTS {
        let name = experiment.name;
        // Every experiment but the scene pictures reads the dataset, so `--only` keeps it.
        let input_of_only = name == "dataset" && args.only.iter().any(|o| o != "scene_samples");
        if !(wanted(name) || input_of_only) {
            continue;
        }
        let t = Instant::now();
        let record = out.join("stages").join(format!("{name}.json"));
        let stage = (name != "dataset").then(|| {
            let inputs = stage_inputs(experiment, &out, &cx.profile, &config, args.seed, &extra);
            Stage::new(&record, &inputs)
        });
        if let Some(kept) = stage.as_ref().and_then(|s| kept_outcome(s, args.force)) {
            results.record(kept);
            println!("[{name}] inputs unchanged since its last run: kept (--force reruns)");
            continue;
        }
        let outcome = (experiment.run)(&mut Run {
            cx: &mut cx,
            args,
            out: &out,
            splits: &mut splits,
            data_dir: &data_dir,
        })?;
        if stage.is_some() {
            // Inputs as they stand after the run: a network this experiment trained is one.
            let inputs = stage_inputs(experiment, &out, &cx.profile, &config, args.seed, &extra);
            Stage::new(&record, &inputs).finished(outcome_record(&outcome)?)?;
        }
        results.record(outcome);
        println!("[{name}] done in {:.1} s", t.elapsed().as_secs_f64());
    }
    let model = |m: Model| {
        let path = m.checkpoint(&out);
        path.is_file().then_some(path)
    };
    let summary = Summary {
        profile: profile.to_string(),
        seed: args.seed,
        network_profile: cx.profile.clone(),
        device: args.device.clone(),
        results,
        models: Models {
            pretrained: model(Model::Early),
            late_fusion: model(Model::Late),
            finetuned: model(Model::Finetuned),
            dubai_finetuned: model(Model::Dubai),
        },
        seconds: started.elapsed().as_secs_f64(),
        commit: results_page::commit(&root),
        machine: results_page::machine(),
    };
    let text = serde_json::to_string_pretty(&summary)? + "\n";
    write_text(&out.join("summary.json"), &text)?;
    report::write_report(&out, &summary)?;
    results_page::write_results_page(&root)?;
    println!(
        "results in {} ({:.0} s)",
        out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `summary.json`: the run's settings, every experiment's results and the networks written.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub(crate) struct Summary {
    pub profile: String,
    pub seed: u64,
    pub network_profile: profile::Profile,
    pub device: String,
    pub results: Results,
    pub models: Models,
    /// Wall time of this run (the stages it kept cost nothing).
    pub seconds: f64,
    /// The commit and the machine it ran at (absent in summaries of earlier runs).
    #[serde(default)]
    pub commit: Option<String>,
    #[serde(default)]
    pub machine: Option<String>,
}

/// The checkpoints the study wrote, by role.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub(crate) struct Models {
    pub pretrained: Option<PathBuf>,
    pub late_fusion: Option<PathBuf>,
    pub finetuned: Option<PathBuf>,
    pub dubai_finetuned: Option<PathBuf>,
}

/// An outcome as its stage record keeps it (read back by [`kept_outcome`]).
fn outcome_record(outcome: &Outcome) -> Result<serde_json::Map<String, serde_json::Value>> {
    match serde_json::to_value(outcome)? {
        serde_json::Value::Object(record) => Ok(record),
        other => anyhow::bail!("an outcome serialised as {other}, not an object"),
    }
}

/// A finished stage's outcome, when its inputs are unchanged; a record this build cannot read
/// (another format) reruns the experiment.
fn kept_outcome(stage: &Stage, force: bool) -> Option<Outcome> {
    match stage.state(force) {
        StageState::Done(record) => serde_json::from_value(serde_json::Value::Object(record)).ok(),
        _ => None,
    }
}

/// What an experiment's results depend on: the profile, the dataset, the seed, this build of
/// the code (a rebuilt xtask reruns experiments; trainings keep their own, code-independent
/// stages), the checkpoints of the networks it reads, the device and the real-imagery folder.
fn stage_inputs(
    experiment: &Experiment,
    out: &Path,
    profile: &profile::Profile,
    dataset: &DatasetConfig,
    seed: u64,
    extra: &serde_json::Value,
) -> serde_json::Value {
    let file_id = |p: &Path| {
        std::fs::metadata(p).ok().map(|m| {
            let modified = m
                .modified()
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map_or(0, |d| d.as_nanos());
            format!("{} bytes, modified {modified}", m.len())
        })
    };
    let build = std::env::current_exe().ok().and_then(|p| file_id(&p));
    let models: serde_json::Map<_, _> = experiment
        .models
        .iter()
        .map(|m| {
            let id = file_id(&m.checkpoint(out));
            (m.name().to_string(), json!(id))
        })
        .collect();
    let inputs = json!({
        "profile": profile, "dataset": dataset, "seed": seed, "build": build, "models": models,
        "extra": extra,
    });
    inputs
}

/// Writes the synthetic dataset unless one with the same configuration is already there.
fn dataset_stage(dir: &Path, config: &DatasetConfig, force: bool) -> Result<Vec<SplitSummary>> {
    let manifest = dir.join("dataset.json");
    if !force && let Ok(text) = std::fs::read_to_string(&manifest) {
        let old: serde_json::Value = serde_json::from_str(&text)?;
        // Compared as written: f32 fields read back from text differ from a direct conversion.
        let now: serde_json::Value = serde_json::from_str(&serde_json::to_string(config)?)?;
        if old["config"] == now {
            println!("[dataset] unchanged, kept {}", dir.display());
            return Ok(serde_json::from_value(old["splits"].clone())?);
        }
    }
    let total = config.total();
    let summaries = write_dataset(dir, config, |done, _| {
        if done % 10 == 0 || done == total {
            println!("[dataset] {done}/{total} images");
        }
    })?;
    Ok(summaries)
}

/// The reference's ~1.5 % coverage, checked two ways: a Monte Carlo of transects over fully
/// traversable 256x256 images, and the measured coverage of every dataset split.
fn transect_coverage(out: &Path, splits: &[SplitSummary], seed: u64, draws: usize) -> Result<f64> {
    let open = Grid::filled(256, 256, true);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let fractions: Vec<f64> = (0..draws)
        .map(|_| TransectSet::sample(&open, &TransectConfig::default(), &mut rng).coverage(&open))
        .map(|c| c.fraction() * 100.0)
        .collect();
    let mean = fractions.iter().sum::<f64>() / draws as f64;
    let sd = (fractions.iter().map(|f| (f - mean).powi(2)).sum::<f64>() / draws as f64).sqrt();
    let mut setting = vec!["all-traversable 256x256 (Monte Carlo)".to_string()];
    let mut images = vec![draws as u32];
    let mut planned = vec![mean];
    let mut measured = vec![mean];
    for s in splits {
        setting.push(format!("{} ({})", s.name, s.robot));
        images.push(s.images as u32);
        planned.push(s.mean_planned_coverage * 100.0);
        measured.push(s.mean_measured_coverage * 100.0);
    }
    let reference = vec![1.5f64; setting.len()];
    let mut df = df!(
        "setting" => setting,
        "images" => images,
        "planned_coverage_pct" => planned,
        "measured_coverage_pct" => measured,
        "reference_pct" => reference,
    )?;
    let path = out.join("tables/transect_coverage.csv");
    energymap_formats::table::write_csv(&path, &mut df)?;

    println!(
        "[transect_coverage] mean {mean:.3} % (sd {sd:.3} %) over {draws} draws; reference ~1.5 %"
    );
    Ok(mean / 100.0)
}

/// The reference's Fig. 2: GP reconstruction of cornfield maps (Rover costs) from 1 % uniform
/// samples and from transects, on the same maps. Errors over traversable pixels, where samples
/// can fall. Returns the two mean absolute relative errors.
fn gp_sampling(out: &Path, seed: u64, maps: usize) -> Result<(f64, f64)> {
    let robot = RobotProfile::builtin("rover").context("built-in robot")?;
    let samples: Vec<Sample> = (0..maps as u64)
        .map(|i| {
            let image_seed = energymap_data::image_seed(seed, 0x6770, i);
            energymap_synthetic::generate_sample(
                Environment::Cornfield,
                &robot,
                &Default::default(),
                image_seed,
            )
        })
        .collect::<energymap_data::Result<_>>()?;
    let cases: Vec<SamplingCase> = samples
        .iter()
        .map(|s| {
            let measurable = s.scene.classes.measurable_mask(&s.scene.labels);
            SamplingCase {
                truth: s.truth.map.clone(),
                evaluate: Some(measurable.clone()),
                measurable,
            }
        })
        .collect();
    let options = CompareOptions {
        noise_std: robot.noise_std,
        keep_maps: true,
        ..CompareOptions::default()
    };
    let r = compare_sampling(&cases, &options, seed)?;
    let rows = [&r.uniform, &r.transects];
    let mut df = df!(
        "sampling" => ["1 % uniform", "transects"],
        "maps" => [maps as u32, maps as u32],
        "measured_pixels_per_map" => rows.map(|x| x.measured_pixels),
        "measured_pct" => rows.map(|x| 100.0 * x.measured_fraction),
        "rmse_j_per_m" => rows.map(|x| x.metrics.rmse_j_per_m),
        "mae_j_per_m" => rows.map(|x| x.metrics.mae_j_per_m),
        "mare" => rows.map(|x| x.metrics.mare),
    )?;
    energymap_formats::table::write_csv(&out.join("tables/gp_sampling.csv"), &mut df)?;

    // Figure: per map, truth | uniform samples | GP | transects | GP.
    let (lo, hi) = (100.0, 250.0);
    let figure_rows: Vec<_> = samples
        .iter()
        .zip(r.uniform.maps.iter().zip(&r.transects.maps))
        .take(3)
        .map(|(s, ((um, up), (tm, tp)))| -> Result<_> {
            Ok(side_by_side(
                &[
                    titled(&colour_map(&s.truth.map, lo, hi), "ground truth")?,
                    titled(
                        &overlay_measurements(&s.scene.rgb, um, lo, hi, 1),
                        "1 % uniform samples",
                    )?,
                    titled(&colour_map(up, lo, hi), "GP from the samples")?,
                    titled(
                        &overlay_measurements(&s.scene.rgb, tm, lo, hi, 1),
                        "transects",
                    )?,
                    titled(
                        &with_colour_bar(&colour_map(tp, lo, hi), lo, hi, "e (J/m)")?,
                        "GP from the transects",
                    )?,
                ],
                6,
            ))
        })
        .collect::<Result<_>>()?;
    write_png(
        &out.join("figures/gp_sampling.png"),
        &stacked(&figure_rows, 6),
    )?;
    println!(
        "[gp_sampling] {maps} maps: uniform 1 % MARE {:.1} % (RMSE {:.1} J/m), transects {:.1} % \
         (RMSE {:.1} J/m)",
        100.0 * r.uniform.metrics.mare,
        r.uniform.metrics.rmse_j_per_m,
        100.0 * r.transects.metrics.mare,
        r.transects.metrics.rmse_j_per_m
    );
    Ok((r.uniform.metrics.mare, r.transects.metrics.mare))
}

/// One picture per environment: image | mask | transect measurements | ground truth, and all
/// three stacked in `scenes.png`.
pub fn write_scene_samples(dir: &Path, seed: u64, per_environment: bool) -> Result<Vec<PathBuf>> {
    let mut rows = Vec::new();
    let mut paths = Vec::new();
    for (env, robot) in [
        (Environment::Cornfield, "rover"),
        (Environment::SimilarCornfield, "rover"),
        (Environment::Garden, "husky"),
    ] {
        let robot = RobotProfile::builtin(robot).context("built-in robot")?;
        let s = energymap_synthetic::generate_sample(env, &robot, &Default::default(), seed)?;
        let (lo, hi) = (100.0, 250.0);
        let row = side_by_side(
            &[
                titled(&s.scene.rgb, &format!("{} image", env.name()))?,
                titled(&s.scene.classes.colourise(&s.scene.labels), "labels")?,
                titled(
                    &overlay_measurements(&s.scene.rgb, &s.measurements, lo, hi, 2),
                    "transect measurements",
                )?,
                titled(
                    &with_colour_bar(&colour_map(&s.truth.map, lo, hi), lo, hi, "e (J/m)")?,
                    "ground truth (class E/L)",
                )?,
            ],
            6,
        );
        if per_environment {
            let path = dir.join(format!("{}.png", env.name()));
            write_png(&path, &row)?;
            paths.push(path);
        }
        rows.push(row);
    }
    let path = dir.join("scenes.png");
    write_png(&path, &stacked(&rows, 6))?;
    paths.push(path);
    Ok(paths)
}

/// The workspace root, so the study runs from any directory: the first folder holding a
/// `Cargo.lock` above the package cargo runs (a binary reused from a target folder shared
/// with another checkout must read this one's files), else where this crate was built.
pub fn workspace_root() -> PathBuf {
    let built = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let root = std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .and_then(|dir| {
            dir.ancestors()
                .find(|d| d.join("Cargo.lock").is_file())
                .map(PathBuf::from)
        })
        .unwrap_or(built);
    root.canonicalize().unwrap_or(root)
}

#[cfg(test)]
mod tests {
    use super::*;
    use energymap_pipeline::{Stage, StageState};

    fn experiment_named(name: &str) -> &'static Experiment {
        EXPERIMENTS.iter().find(|e| e.name == name).unwrap()
    }

    /// An experiment's stage is kept while nothing it reads changes, and rerun when a network
    /// it reads is retrained; a network it does not read leaves it alone.
    #[test]
    fn a_retrained_network_reruns_exactly_the_experiments_that_read_it() {
        let out = tempfile::tempdir().unwrap();
        let models = out.path().join("models");
        for m in ["early", "late"] {
            std::fs::create_dir_all(models.join(m)).unwrap();
            std::fs::write(models.join(m).join("model.bpk"), b"weights").unwrap();
        }
        let (profile, dataset) = (profile::Profile::quick(), DatasetConfig::quick(0));
        let extra = json!({ "device": "cpu" });
        let stage_of = |name: &str| {
            let e = experiment_named(name);
            let inputs = stage_inputs(e, out.path(), &profile, &dataset, 0, &extra);
            Stage::new(
                &out.path().join("stages").join(format!("{name}.json")),
                &inputs,
            )
        };
        for name in ["map_building", "fusion_ablation", "gp_sampling"] {
            stage_of(name).finished(Default::default()).unwrap();
            assert!(
                matches!(stage_of(name).state(false), StageState::Done(_)),
                "{name}"
            );
        }
        // Retrain the late-fusion network (other bytes, a later time).
        std::thread::sleep(std::time::Duration::from_millis(20));
        std::fs::write(models.join("late").join("model.bpk"), b"other weights").unwrap();
        assert_eq!(stage_of("fusion_ablation").state(false), StageState::Fresh);
        assert!(matches!(
            stage_of("map_building").state(false),
            StageState::Done(_)
        ));
        assert!(matches!(
            stage_of("gp_sampling").state(false),
            StageState::Done(_)
        ));
        // Another profile reruns everything.
        let mut full = profile::Profile::quick();
        full.train_steps += 1;
        let e = experiment_named("gp_sampling");
        let inputs = stage_inputs(e, out.path(), &full, &dataset, 0, &extra);
        let path = out.path().join("stages/gp_sampling.json");
        assert_eq!(Stage::new(&path, &inputs).state(false), StageState::Fresh);
    }

    /// A finished stage gives back its experiment's typed outcome; a record in another format
    /// (the flat numbers of earlier builds) reruns the experiment rather than failing.
    #[test]
    fn a_kept_stage_gives_back_its_outcome_and_an_unreadable_one_reruns() {
        let out = tempfile::tempdir().unwrap();
        let stage = Stage::new(&out.path().join("gp_sampling.json"), &json!({ "seed": 1 }));
        let outcome = Outcome::GpSampling(results::GpSampling {
            uniform_mare: 0.02,
            transect_mare: 0.3,
        });
        stage.finished(outcome_record(&outcome).unwrap()).unwrap();
        assert_eq!(kept_outcome(&stage, false), Some(outcome));
        assert_eq!(kept_outcome(&stage, true), None, "--force reruns");
        let mut flat = serde_json::Map::new();
        flat.insert("gp_uniform_mare".into(), json!(0.02));
        stage.finished(flat).unwrap();
        assert_eq!(kept_outcome(&stage, false), None);
    }

    #[test]
    fn every_experiment_is_listed_once() {
        let mut names: Vec<&str> = EXPERIMENTS.iter().map(|e| e.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), EXPERIMENTS.len());
    }
}
