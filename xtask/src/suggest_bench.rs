//! `cargo xtask suggest-bench`: how long `energymap suggest` takes on a 1,024 px orthophoto,
//! beside its peers in the same run: a plain `predict` of the same image (one view per tile),
//! `predict --uncertainty` (8 views per tile), and `suggest` from the files the latter wrote
//! (the selection and routing alone); then `predict --uncertainty` and `suggest --model` again
//! on a copy of the network calibrated with a variance head (1 view per tile).
//!
//! Writes experiments/results/suggest_bench.json and the table in docs/performance.md.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use energymap_data::{Environment, RobotProfile, Sample, SampleConfig};
use energymap_formats::MeasurementsCsv;
use rand::SeedableRng;
use serde_json::{Value, json};

#[derive(clap::Args)]
pub struct Args {
    /// Side of the square orthophoto (px).
    #[arg(long, default_value_t = 1024)]
    side: usize,
    /// Checkpoint to predict with: by default the quick study's network
    /// (experiments/results/quick/models/early, from `cargo xtask reproduce --quick`).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Transects to propose.
    #[arg(long, default_value_t = 4)]
    count: usize,
    /// Working folder (removed afterwards).
    #[arg(long, default_value = "target/suggest-bench")]
    work: PathBuf,
}

const BEGIN: &str = "<!-- suggest table: cargo xtask suggest-bench -->";
const END: &str = "<!-- end of suggest table -->";

pub fn run(args: &Args, root: &Path) -> Result<()> {
    let model = args
        .model
        .clone()
        .unwrap_or_else(|| root.join("experiments/results/quick/models/early"));
    if !energymap_model::has_checkpoint(&model) {
        bail!(
            "{}: no checkpoint; run `cargo xtask reproduce --quick` first, or give --model",
            model.display()
        );
    }
    let work = root.join(&args.work);
    std::fs::create_dir_all(&work)?;
    let bin = crate::process::energymap_binary(root)?;
    let (image, measurements, from) = write_site(&work, args.side)?;
    let s = |p: &Path| p.display().to_string();
    let (model_s, image_s, m_s) = (s(&model), s(&image), s(&measurements));
    let common = ["--image", &image_s, "--measurements", &m_s, "-q"];
    let map = s(&work.join("map.tif"));
    let unc = s(&work.join("unc.tif"));
    let count = args.count.to_string();
    let owned = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<String>>();
    let predictions: Vec<(&str, Vec<String>)> = vec![
        (
            "predict (1 view per tile)",
            owned(
                &[
                    &["predict", "--model", &model_s, "--out", &map][..],
                    &common,
                ]
                .concat(),
            ),
        ),
        (
            "predict --uncertainty (8 views per tile)",
            owned(
                &[
                    &[
                        "predict",
                        "--uncertainty",
                        "--model",
                        &model_s,
                        "--out",
                        &unc,
                    ][..],
                    &common,
                ]
                .concat(),
            ),
        ),
    ];
    let mut rows = Vec::new();
    let mut time = |name: &str, argv: &[String]| -> Result<()> {
        let refs: Vec<&str> = argv.iter().map(String::as_str).collect();
        let (secs, mib) = crate::process::timed(&bin, &refs)?;
        println!("{name}: {secs:.2} s, {mib:.0} MiB peak");
        rows.push(json!({ "run": name, "seconds": secs, "peak_mib": mib }));
        Ok(())
    };
    for (name, argv) in &predictions {
        time(name, argv)?;
    }
    // The robot stands on the largest stretch of ground the map calls traversable (the
    // last measured pixel may lie on a strip the map walls in).
    let from = open_start(&work.join("unc.tif")).unwrap_or(from);
    let suggest = |extra: &[&str], out: &str| suggest_args(&from, &count, &common, extra, out);
    time(
        "suggest --model (prediction with uncertainty, selection, routing)",
        &suggest(&["--model", &model_s], &s(&work.join("a.csv"))),
    )?;
    time(
        "suggest --prediction (selection and routing from the files)",
        &suggest(&["--prediction", &unc], &s(&work.join("b.csv"))),
    )?;
    time_head(
        root,
        &work,
        &model,
        &bin,
        &common,
        &mut |name, argv| time(name, argv),
        &suggest,
    )?;
    let _ = std::fs::remove_dir_all(&work);
    let value = json!({
        "machine": crate::bench::machine_line(),
        "side_px": args.side,
        "model": model.display().to_string(),
        "count": args.count,
        "runs": rows,
    });
    let text = serde_json::to_string_pretty(&value)?;
    energymap_formats::io::write_text(&root.join("experiments/results/suggest_bench.json"), &text)?;
    crate::bench::replace_between(
        &root.join("docs/performance.md"),
        BEGIN,
        END,
        &table(&value),
    )?;
    println!("wrote experiments/results/suggest_bench.json and the table in docs/performance.md");
    Ok(())
}

/// Times `predict --uncertainty` and `suggest --model` on a copy of `model` calibrated with
/// a variance head (1 pass per tile instead of 8); the calibration itself is not timed.
fn time_head(
    root: &Path,
    work: &Path,
    model: &Path,
    bin: &Path,
    common: &[&str],
    time: &mut dyn FnMut(&str, &[String]) -> Result<()>,
    suggest: &dyn Fn(&[&str], &str) -> Vec<String>,
) -> Result<()> {
    let s = |p: &Path| p.display().to_string();
    let owned = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<String>>();
    let head_model = work.join("head-model");
    copy_checkpoint(model, &head_model)?;
    let head_s = s(&head_model);
    let val = root.join("datasets/synthetic/quick/cornfield-val");
    let calibrate = [
        "calibrate",
        "--model",
        &head_s,
        "--data",
        &s(&val),
        "--spread",
        "head",
        "--robot",
        "rover",
        "-q",
    ];
    crate::process::timed(bin, &calibrate)
        .with_context(|| format!("calibrating a copy of the network on {}", val.display()))?;
    let head_unc = s(&work.join("head-unc.tif"));
    time(
        "predict --uncertainty, variance head (1 view per tile)",
        &owned(
            &[
                &[
                    "predict",
                    "--uncertainty",
                    "--model",
                    &head_s,
                    "--out",
                    &head_unc,
                ][..],
                common,
            ]
            .concat(),
        ),
    )?;
    time(
        "suggest --model, variance head",
        &suggest(&["--model", &head_s], &s(&work.join("c.csv"))),
    )
}

/// Copies the checkpoint at `from` (a folder or its model.bpk) to the folder `to`: its
/// weights and their JSON, which `calibrate` rewrites.
fn copy_checkpoint(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to)?;
    let weights = energymap_model::weights_path(from);
    let meta = energymap_model::meta_path(&weights);
    for file in [&weights, &meta] {
        let name = file.file_name().context("a checkpoint file has a name")?;
        std::fs::copy(file, to.join(name))
            .with_context(|| format!("cannot copy {}", file.display()))?;
    }
    Ok(())
}

/// A `side` px cornfield measured by the Rover along the reference's transects: its image,
/// its measurements CSV and where the robot stands (the last measured pixel).
fn write_site(work: &Path, side: usize) -> Result<(PathBuf, PathBuf, String)> {
    let robot = RobotProfile::builtin("rover").context("the built-in rover")?;
    let scene = energymap_synthetic::generate(Environment::Cornfield, side, side, 11);
    let config = SampleConfig {
        size: side,
        ..SampleConfig::default()
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let sample = Sample::measure(scene, &robot, &config, &mut rng)?;
    let image = work.join("site.png");
    sample.scene.rgb.save(&image)?;
    let measurements = work.join("m.csv");
    sample.measurements.write_csv(&measurements)?;
    let last = sample
        .measurements
        .points()
        .last()
        .context("the transects measured nothing")?;
    Ok((image, measurements, format!("{},{}", last.x, last.y)))
}

/// The arguments of one `suggest` run.
fn suggest_args(
    from: &str,
    count: &str,
    common: &[&str],
    extra: &[&str],
    out: &str,
) -> Vec<String> {
    let head = [
        "suggest",
        "--from",
        from,
        "--pixels",
        "--budget-m",
        "150",
        "--count",
        count,
    ];
    head.iter()
        .chain(&["--out", out])
        .chain(common)
        .chain(extra)
        .map(|s| s.to_string())
        .collect()
}

/// The pixel nearest the centre of the largest 4-connected region of finite e in the map
/// at `path`, as `x,y`.
fn open_start(path: &Path) -> Option<String> {
    let map = energymap_geo::read_energy_map(path, energymap_geo::MemoryCap::default())
        .ok()?
        .map;
    let (w, h) = (map.width(), map.height());
    let open = |i: usize| map.as_slice()[i].is_finite();
    let mut label = vec![u32::MAX; w * h];
    let mut best: (usize, u32) = (0, u32::MAX);
    let mut next = 0u32;
    for seed in 0..w * h {
        if !open(seed) || label[seed] != u32::MAX {
            continue;
        }
        let (mut stack, mut size) = (vec![seed], 0usize);
        label[seed] = next;
        while let Some(i) = stack.pop() {
            size += 1;
            let (x, y) = (i % w, i / w);
            let near = [
                (x > 0).then(|| i - 1),
                (x + 1 < w).then(|| i + 1),
                (y > 0).then(|| i - w),
                (y + 1 < h).then(|| i + w),
            ];
            for j in near.into_iter().flatten() {
                if open(j) && label[j] == u32::MAX {
                    label[j] = next;
                    stack.push(j);
                }
            }
        }
        if size > best.0 {
            best = (size, next);
        }
        next += 1;
    }
    let centre = |i: usize| (i % w).abs_diff(w / 2).pow(2) + (i / w).abs_diff(h / 2).pow(2);
    let i = (0..w * h)
        .filter(|&i| label[i] == best.1)
        .min_by_key(|&i| centre(i))?;
    Some(format!("{},{}", i % w, i / w))
}

fn table(v: &Value) -> String {
    let mut t = format!(
        "`cargo xtask suggest-bench` on a {} px orthophoto ({}), {} transects, wall time and peak memory of each command in one run:\n\n| command | seconds | peak MiB |\n|---|---|---|\n",
        v["side_px"],
        v["machine"].as_str().unwrap_or(""),
        v["count"]
    );
    for r in v["runs"].as_array().into_iter().flatten() {
        t.push_str(&format!(
            "| {} | {:.2} | {:.0} |\n",
            r["run"].as_str().unwrap_or(""),
            r["seconds"].as_f64().unwrap_or(f64::NAN),
            r["peak_mib"].as_f64().unwrap_or(f64::NAN)
        ));
    }
    t
}
