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

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use energymap_formats::io::write_text;
use energymap_pipeline::{Stage, StageState};
use energymap_synthetic::{DatasetConfig, SplitSummary};
pub use experiments::scene_samples::write_scene_samples;
pub use models::Model;
pub use profile::EncoderSchedule;
use results::{Outcome, Results};
use serde_json::json;

/// How to run the study (`cargo xtask reproduce`'s flags).
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// The reference's scale (hours) instead of the quick profile (minutes).
    pub full: bool,
    /// Only these experiments (all when empty).
    pub only: Vec<String>,
    /// Seeds the dataset, the trainings and every random draw: a seed gives the same tables.
    pub seed: u64,
    /// Rerun stages even when their inputs are unchanged.
    pub force: bool,
    /// Where the networks run: `cpu` (burn's flex backend) or a device of a backend compiled in.
    pub device: String,
    /// The networks' head, instead of the profile's (late fusion's follows it but for
    /// `fusion_ablation::late_head`).
    pub head: Option<energymap_model::Head>,
    /// How the pretrained-encoder networks pretrain, instead of the profile's (encoder frozen
    /// first).
    pub encoder_schedule: EncoderSchedule,
}

/// An experiment of the study, the trained networks it reads (`models/<name>`) and how it
/// runs. The networks are part of its stage inputs, so retraining one reruns the experiments
/// that read it.
pub struct Experiment {
    /// Its `--only` name, its stage record's (`stages/<name>.json`) and its log lines' prefix.
    pub name: &'static str,
    /// The networks it reads, their checkpoints among its stage inputs.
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
pub const EXPERIMENTS: [Experiment; 18] = [
    experiment("dataset", &[], |r| {
        *r.splits = Some(experiments::dataset::dataset_stage(
            r.data_dir,
            &r.cx.dataset,
            r.args.force,
        )?);
        Ok(Outcome::Files)
    }),
    experiment("transect_coverage", &[], |r| {
        let s = r.splits.as_deref().context("dataset stage did not run")?;
        let draws = if r.args.full { 4000 } else { 1000 };
        let mean = experiments::transect_coverage::transect_coverage(r.out, s, r.args.seed, draws)?;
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
        let (uniform_mare, transect_mare) =
            experiments::gp_sampling::gp_sampling(r.out, r.args.seed, maps)?;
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
        &[
            Model::Early,
            Model::Direct,
            Model::Pooled,
            Model::PooledHard,
        ],
        |r| experiments::head_ablation::head_ablation(r.cx),
    ),
    experiment("baselines", &[Model::Early], |r| {
        experiments::baselines::baselines(r.cx)
    }),
    experiment(
        "uncertainty",
        &[Model::Early, Model::LiteEarly, Model::LiteEarlyUnfrozen],
        |r| experiments::uncertainty::uncertainty(r.cx),
    ),
    experiment("active_sampling", &[Model::Early], |r| {
        experiments::active_sampling::active_sampling(r.cx)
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
    check_only(args)?;
    let config = if args.full {
        DatasetConfig::paper(args.seed)
    } else {
        DatasetConfig::quick(args.seed)
    };
    let started = Instant::now();
    // Results of earlier runs stay when `--only` reruns one experiment.
    let mut results = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Summary>(&t).ok())
        .map(|s| s.results)
        .unwrap_or_default();
    let (mut cx, real_dir) = open_context(args, &root, &out, &config)?;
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
    let inputs = StudyInputs {
        args,
        config: &config,
        extra: &extra,
        out: &out,
        data_dir: &data_dir,
    };
    run_experiments(&inputs, &mut cx, &mut results)?;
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

/// Fails on an `--only` name no experiment has, before anything runs.
fn check_only(args: &Options) -> Result<()> {
    let names: Vec<&str> = EXPERIMENTS.iter().map(|e| e.name).collect();
    for only in &args.only {
        anyhow::ensure!(
            names.contains(&only.as_str()),
            "unknown experiment '{only}'; known: {}",
            names.join(", ")
        );
    }
    Ok(())
}

/// The experiments' shared context for `args`, and the real imagery's folder (read whether
/// or not it is there: the stages depend on it).
fn open_context(
    args: &Options,
    root: &Path,
    out: &Path,
    config: &DatasetConfig,
) -> Result<(context::Context, PathBuf)> {
    let mut net_profile = if args.full {
        profile::Profile::full()
    } else {
        profile::Profile::quick()
    };
    if let Some(head) = args.head {
        net_profile.net.head = head;
        net_profile.lite_net.head = head;
    }
    if args.encoder_schedule == EncoderSchedule::Unfrozen {
        net_profile.lite_trainable = energymap_model::Trainable::All;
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
    let cx = context::Context::new(
        out,
        net_profile,
        config.clone(),
        args.seed,
        args.force,
        device,
        real,
    );
    Ok((cx, real_dir))
}

/// What every experiment's stage reads, beyond the shared context.
struct StudyInputs<'a> {
    args: &'a Options,
    config: &'a DatasetConfig,
    /// Inputs beyond the profile (see [`stage_inputs`]).
    extra: &'a serde_json::Value,
    out: &'a Path,
    data_dir: &'a Path,
}

/// Every wanted experiment in order, into `results`: kept while its stage's inputs are
/// unchanged, else run and its stage recorded.
fn run_experiments(
    inputs: &StudyInputs<'_>,
    cx: &mut context::Context,
    results: &mut Results,
) -> Result<()> {
    let StudyInputs {
        args,
        config,
        extra,
        out,
        data_dir,
    } = *inputs;
    let wanted = |name: &str| args.only.is_empty() || args.only.iter().any(|o| o == name);
    let mut splits: Option<Vec<SplitSummary>> = None;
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
            let inputs = stage_inputs(experiment, out, &cx.profile, config, args.seed, extra);
            Stage::new(&record, &inputs)
        });
        if let Some(kept) = stage.as_ref().and_then(|s| kept_outcome(s, args.force)) {
            results.record(kept);
            println!("[{name}] inputs unchanged since its last run: kept (--force reruns)");
            continue;
        }
        let outcome = (experiment.run)(&mut Run {
            cx,
            args,
            out,
            splits: &mut splits,
            data_dir,
        })?;
        if stage.is_some() {
            // Inputs as they stand after the run: a network this experiment trained is one.
            let inputs = stage_inputs(experiment, out, &cx.profile, config, args.seed, extra);
            Stage::new(&record, &inputs).finished(outcome_record(&outcome)?)?;
        }
        results.record(outcome);
        println!("[{name}] done in {:.1} s", t.elapsed().as_secs_f64());
    }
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
