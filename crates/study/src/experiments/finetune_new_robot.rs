//! The `finetune_new_robot` experiment.

use crate::models::Model;
use anyhow::Result;
use energymap_data::Sample;
use energymap_eval::MapMetrics;
use energymap_formats::io::write_png;
use energymap_model::{
    Backbone, EnergyNet, Example, FinetuneReport, LrDecay, Schedule, TrainConfig,
};
use energymap_plot::viz::{colour_map, side_by_side, stacked};
use energymap_plot::{titled, with_colour_bar};
use polars::prelude::*;
use serde_json::json;

use crate::context::*;
use crate::results::{FinetuneNewRobot, Outcome};

/// Sec. IV-F, Fig. 9: the garden and the Husky. The pretrained network applied directly, then
/// fine-tuned on the 4 labelled garden images; and a network trained from scratch on the same
/// images with the same budget.
pub fn finetune_new_robot(cx: &mut Context) -> Result<Outcome> {
    let t = cx.pretrained()?;
    let site = crate::context::garden(cx)?;
    let (cost, n_images) = (site.robot.untraversable_cost, site.images.len());
    let (test_samples, test) = cx.samples_and_examples("garden-test")?;
    let test = &test;
    // The new robot's own costs, batch norm frozen, steps chosen on held-out garden images
    // (see `finetune_options` for the options measured side by side).
    let plan = crate::context::plan(cx, site.seed);
    println!(
        "[finetune_new_robot] fine-tuning on {n_images} garden images, up to {} steps \
         (chosen on held-out images, {} folds)",
        plan.max_steps, plan.folds
    );
    let mut progress = step_progress(plan.max_steps);
    let adapted = cx.adapted_on(
        &site,
        Backbone::Scratch,
        test,
        Model::Finetuned,
        &mut progress,
    )?;
    let (tuned, report) = (adapted.net, adapted.report);
    if adapted.choice.kept_pretrained() {
        println!(
            "[finetune_new_robot] no step beat the pretrained network on held-out images: kept it"
        );
    }
    // The same fine-tuning of the network on the ImageNet-pretrained encoder.
    let lite_adapted = cx.adapted_on(
        &site,
        Backbone::EfficientNetLite0,
        test,
        Model::FinetunedLite,
        &mut progress,
    )?;
    let lite_report = &lite_adapted.report;
    let lite_seconds = lite_report.seconds + lite_adapted.choice.seconds;
    let scratch = train_from_scratch(cx, &site, test)?;
    let rows = conditions(
        n_images as u32,
        &report,
        &scratch,
        lite_report,
        lite_seconds,
    );
    write_table(cx, &rows)?;
    write_figure(cx, [&t.net, &tuned], test, &test_samples, cost)?;
    cx.finetuned = Some(tuned);
    println!(
        "[finetune_new_robot] error {:.2} % -> {:.2} % in {:.0} s ({} steps; {:.0} s with the held-out check); from scratch {:.2} %",
        100.0 * report.before.mare,
        100.0 * report.after.mare,
        report.seconds,
        report.steps,
        report.seconds + adapted.choice.seconds,
        100.0 * scratch.after.mare
    );
    println!(
        "[finetune_new_robot] on the pretrained encoder: {:.2} % -> {:.2} % ({} steps, {:.0} s with the check)",
        100.0 * lite_report.before.mare,
        100.0 * lite_report.after.mare,
        lite_report.steps,
        lite_seconds
    );
    Ok(Outcome::FinetuneNewRobot(FinetuneNewRobot {
        mare_before: report.before.mare,
        mare_after: report.after.mare,
        seconds: report.seconds + adapted.choice.seconds,
        steps: report.steps,
        scratch_mare: scratch.after.mare,
        lite_mare_before: Some(lite_report.before.mare),
        lite_mare_after: Some(lite_report.after.mare),
        lite_seconds: Some(lite_seconds),
    }))
}

/// The same images and budget from random weights: what the pretraining is worth.
fn train_from_scratch(cx: &Context, site: &Site, test: &[Example]) -> Result<FinetuneReport> {
    let source = site.source();
    let schedule = Schedule {
        steps: cx.profile.finetune_steps,
        steps_per_epoch: 10,
        checkpoint_every: 0,
        time_limit: None,
        seed: cx.seed ^ 0x6761,
        notes: json!({ "experiment": "finetune_new_robot", "robot": site.robot.name }),
        decay: LrDecay::Constant,
        stop: Default::default(),
    };
    // The same images and budget from random weights (a fair learning rate for a fresh net).
    println!("[finetune_new_robot] training from scratch on the same images and budget");
    let fresh = EnergyNet::new(&cx.profile.net, &cx.device, cx.seed ^ 0x5c)?;
    let (_, scratch) = energymap_model::finetune(
        fresh,
        &mut source.clone(),
        TrainConfig {
            learning_rate: cx.profile.learning_rate,
            batch_size: cx.profile.batch,
            ..TrainConfig::default()
        },
        &schedule,
        energymap_model::RunEnv {
            examples: test,
            untraversable_cost: site.robot.untraversable_cost,
            out_dir: None,
            device: &cx.device,
        },
        &mut step_progress(cx.profile.finetune_steps),
    )?;
    Ok(scratch)
}

/// The table's rows: pretrained, fine-tuned and from scratch, then the pretrained encoder's
/// two (`n_images`: the garden images learnt from).
fn conditions(
    n_images: u32,
    report: &FinetuneReport,
    scratch: &FinetuneReport,
    lite_report: &FinetuneReport,
    lite_seconds: f64,
) -> [Condition; 5] {
    [
        Condition::new(
            "pretrained (cornfield, Rover), applied directly",
            0u32,
            0.0,
            0u64,
            report.before,
        ),
        Condition::new(
            "fine-tuned on the garden images",
            n_images,
            report.seconds,
            report.steps,
            report.after,
        ),
        Condition::new(
            "trained from scratch on the garden images",
            n_images,
            scratch.seconds,
            scratch.steps,
            scratch.after,
        ),
        Condition::new(
            "pretrained encoder (EfficientNet-Lite0), applied directly",
            0u32,
            0.0,
            0u64,
            lite_report.before,
        ),
        Condition::new(
            "pretrained encoder (EfficientNet-Lite0), fine-tuned on the garden images",
            n_images,
            lite_seconds,
            lite_report.steps,
            lite_report.after,
        ),
    ]
}

/// `tables/finetune_new_robot.csv`.
fn write_table(cx: &Context, rows: &[Condition]) -> Result<()> {
    let mut df = df!(
        "condition" => rows.iter().map(|r| r.name).collect::<Vec<_>>(),
        "images" => rows.iter().map(|r| r.images).collect::<Vec<_>>(),
        "seconds" => rows.iter().map(|r| r.seconds).collect::<Vec<_>>(),
        "steps" => rows.iter().map(|r| r.steps).collect::<Vec<_>>(),
        "mae_j_per_m" => rows.iter().map(|r| r.metrics.mae_j_per_m).collect::<Vec<_>>(),
        "rmse_j_per_m" => rows.iter().map(|r| r.metrics.rmse_j_per_m).collect::<Vec<_>>(),
        "mare" => rows.iter().map(|r| r.metrics.mare).collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/finetune_new_robot.csv"), &mut df)?;
    Ok(())
}

/// `figures/finetune_new_robot.png`: image | truth | pretrained | fine-tuned, on the first
/// two test images.
fn write_figure(
    cx: &Context,
    [pretrained, tuned]: [&EnergyNet; 2],
    test: &[Example],
    test_samples: &[Sample],
    cost: f32,
) -> Result<()> {
    let k = test.len().min(2);
    let before = cx.predict(pretrained, &test[..k], cost)?;
    let after = cx.predict(tuned, &test[..k], cost)?;
    let mut figure = Vec::new();
    for i in 0..k {
        let truth = test[i].truth(cost)?.map;
        let (lo, hi) = (100.0, 250.0);
        figure.push(side_by_side(
            &[
                titled(&test_samples[i].scene.rgb, "garden image")?,
                titled(&colour_map(&truth, lo, hi), "ground truth")?,
                titled(&colour_map(&before[i], lo, hi), "pretrained")?,
                titled(
                    &with_colour_bar(&colour_map(&after[i], lo, hi), lo, hi, "e (J/m)")?,
                    "fine-tuned",
                )?,
            ],
            8,
        ));
    }
    write_png(
        &cx.out.join("figures/finetune_new_robot.png"),
        &stacked(&figure, 8),
    )?;
    Ok(())
}

/// One row of `finetune_new_robot`'s table: a network, what it learnt the garden from, and its
/// error on the garden test images.
struct Condition {
    name: &'static str,
    /// Garden images it was fine-tuned or trained on (0: applied directly).
    images: u32,
    seconds: f64,
    steps: u64,
    metrics: MapMetrics,
}

impl Condition {
    fn new(name: &'static str, images: u32, seconds: f64, steps: u64, metrics: MapMetrics) -> Self {
        Self {
            name,
            images,
            seconds,
            steps,
            metrics,
        }
    }
}
