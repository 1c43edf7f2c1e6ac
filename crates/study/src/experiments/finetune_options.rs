//! `finetune_options`: why fine-tuning on 4 labelled images made the maps worse, measured. The
//! options side by side on the garden (Husky) and on the real Dubai imagery, every one from the
//! same pretrained network with the same images, steps and seeds; the test error every few
//! steps (a diagnostic curve: the study's own fine-tuning chooses its steps on held-out
//! images, never on the test); and the held-out check's choice.

use std::time::Instant;

use anyhow::{Context as _, Result};
use energymap_formats::io::write_png;
use energymap_model::{
    EnergyNet, Example, LrDecay, SceneSource, Schedule, TrainConfig, Trainable, Trainer, evaluate,
    run,
};
use energymap_plot::{LineChart, Series, line_chart};
use polars::prelude::*;
use serde_json::json;

use crate::context::*;
use crate::results::{FinetuneOptions, Outcome, SiteOptions};

/// One way of fine-tuning, as compared here.
pub struct Option_ {
    pub name: &'static str,
    pub train: TrainConfig,
    /// Steps of the step size's linear warm-up (0: the full step size from the first).
    pub warmup_steps: u64,
}

/// The options compared: the earlier step size without a warm-up, then the study's own.
pub fn options(cx: &Context) -> Vec<Option_> {
    let base = TrainConfig {
        learning_rate: EARLIER_STEP_SIZE,
        batch_size: cx.profile.batch,
        ..TrainConfig::default()
    };
    let frozen = TrainConfig {
        freeze_batch_norm: true,
        ..base.clone()
    };
    let option = |name, train| Option_ {
        name,
        train,
        warmup_steps: 0,
    };
    let planned = plan(cx, 0);
    vec![
        option("as before (batch statistics, all weights)", base.clone()),
        option("batch norm frozen", frozen.clone()),
        option(
            "batch norm frozen, decoder and head only",
            TrainConfig {
                trainable: Trainable::Decoder,
                ..frozen.clone()
            },
        ),
        option(
            "batch norm frozen, head only",
            TrainConfig {
                trainable: Trainable::Head,
                ..frozen.clone()
            },
        ),
        option(
            "batch norm frozen, pull 0.1 toward pretrained (L2-SP)",
            TrainConfig {
                pull_to_start: 0.1,
                ..frozen.clone()
            },
        ),
        option(
            "batch norm frozen, step size / 3",
            TrainConfig {
                learning_rate: EARLIER_STEP_SIZE / 3.0,
                ..frozen.clone()
            },
        ),
        Option_ {
            name: "batch norm frozen, step size / 3 after a warm-up (the study's)",
            train: planned.train,
            warmup_steps: planned.warmup_steps,
        },
    ]
}

/// The options on every site, one table (`tables/finetune_options.csv`) and one figure of
/// test error over the steps per site (`figures/finetune_options.png`).
pub fn finetune_options(cx: &mut Context) -> Result<Outcome> {
    let pretrained = cx.pretrained()?.net;
    let mut sites = vec![garden(cx)?];
    sites.extend(dubai(cx)?);
    let compared = options(cx);
    let mut rows = Vec::new();
    let mut charts = Vec::new();
    let (mut garden, mut dubai) = (None, None);
    for site in &sites {
        let (found, chart) = compare_on_site(cx, &pretrained, &compared, site, &mut rows)?;
        match site.key {
            "garden" => garden = Some(found),
            _ => dubai = Some(found),
        }
        charts.push(chart);
    }
    let mut df = frame(&rows)?;
    energymap_formats::table::write_csv(&cx.out.join("tables/finetune_options.csv"), &mut df)?;
    write_png(
        &cx.out.join("figures/finetune_options.png"),
        &energymap_plot::viz::side_by_side(&charts, 8),
    )?;
    let garden = garden.context("the garden site is always compared")?;
    Ok(Outcome::FinetuneOptions(FinetuneOptions { garden, dubai }))
}

/// Every option on `site`, then the held-out check, their rows into `rows`: the site's
/// results and its chart of test error over the steps.
fn compare_on_site(
    cx: &mut Context,
    pretrained: &EnergyNet,
    compared: &[Option_],
    site: &Site,
    rows: &mut Vec<Row>,
) -> Result<(SiteOptions, image::RgbImage)> {
    // The curve's test set: a few dozen crops, so that looking every few steps stays cheap.
    let stride = site
        .test
        .len()
        .div_ceil(cx.profile.options_test_crops)
        .max(1);
    let test: Vec<Example> = site.test.iter().step_by(stride).cloned().collect();
    let cost = site.robot.untraversable_cost;
    let before = evaluate(pretrained, &test, cost, cx.profile.batch, &cx.device)?;
    let (series, as_before) =
        option_curves(cx, pretrained, compared, site, &test, before.mare, rows)?;
    let checked = check_on_site(cx, compared, site, &series, before.mare, rows)?;
    let found = SiteOptions {
        before: before.mare,
        as_before,
        planned: checked.planned_after,
        checked: checked.chosen,
        checked_steps: checked.steps,
    };
    let chart = line_chart(
        &LineChart {
            title: format!("{}: test error while fine-tuning", site.name),
            x_label: "fine-tuning step".into(),
            y_label: "mean absolute relative error (%)".into(),
            series,
            reference_lines: vec![(100.0 * before.mare, "pretrained, applied directly".into())],
            log_y: false,
        },
        720,
        440,
    )?;
    Ok((found, chart))
}

/// Each option's curve on `test` (`before`: the pretrained network's error there), a row
/// each into `rows`: the curves, and the error after the first option (as before).
fn option_curves(
    cx: &Context,
    pretrained: &EnergyNet,
    compared: &[Option_],
    site: &Site,
    test: &[Example],
    before: f64,
    rows: &mut Vec<Row>,
) -> Result<(Vec<Series>, f64)> {
    let steps = cx.profile.finetune_steps;
    let mut series = Vec::new();
    let mut as_before = f64::NAN;
    let source = site.source();
    for (k, option) in compared.iter().enumerate() {
        let (curve, seconds) = option_curve(cx, pretrained, option, source.clone(), test, before)?;
        let after = curve.last().map_or(f64::NAN, |p| p.1 / 100.0);
        let best = curve.iter().map(|p| p.1).fold(f64::INFINITY, f64::min) / 100.0;
        println!(
            "[finetune_options] {}: {} -> {:.2} % after {steps} steps (best {:.2} %), {:.0} s",
            site.name,
            option.name,
            100.0 * after,
            100.0 * best,
            seconds
        );
        rows.push(Row {
            site: site.name,
            option: option.name.to_string(),
            steps,
            seconds,
            before,
            after,
            best,
        });
        if k == 0 {
            as_before = after;
        }
        series.push(Series {
            name: option.name.to_string(),
            points: curve,
            markers: false,
        });
    }
    Ok((series, as_before))
}

/// What the held-out check chose on a site, and the test errors (fractions) of the plan's own
/// option there.
struct Checked {
    /// At the chosen step.
    chosen: f64,
    /// After all the steps.
    planned_after: f64,
    /// The steps chosen.
    steps: u64,
}

/// The held-out check, as the study's fine-tuning runs it on `site`, scored on the curve of
/// the plan's own option among `series`; its row into `rows`.
fn check_on_site(
    cx: &mut Context,
    compared: &[Option_],
    site: &Site,
    series: &[Series],
    before: f64,
    rows: &mut Vec<Row>,
) -> Result<Checked> {
    // The held-out check, as the study's fine-tuning runs it on this site (the same seed:
    // the very choice `finetune_new_robot` and `real_imagery` make, run once).
    let plan = plan(cx, site.seed);
    let (choice, reused) =
        cx.held_out_check(site, &plan, energymap_model::Backbone::Scratch, &mut |_| {})?;
    // The test error of the plan's own option at the chosen step (same images and steps;
    // the check itself never sees the test).
    let planned = compared
        .iter()
        .position(|o| o.train == plan.train && o.warmup_steps == plan.warmup_steps);
    let planned_curve = planned.and_then(|i| series.get(i)).map(|s| &s.points);
    let chosen = planned_curve
        .and_then(|c| c.iter().find(|p| p.0 as u64 == choice.steps))
        .map_or(f64::NAN, |p| p.1 / 100.0);
    let planned_after = planned_curve
        .and_then(|c| c.last())
        .map_or(f64::NAN, |p| p.1 / 100.0);
    println!(
        "[finetune_options] {}: the held-out check ({} folds; held-out error by step {}) chose {} steps ({}), test {:.2} %, in {:.0} s{}",
        site.name,
        plan.folds,
        choice
            .curve
            .iter()
            .map(|(s, e)| format!("{s}: {:.2} %", 100.0 * e))
            .collect::<Vec<_>>()
            .join(", "),
        choice.steps,
        if choice.kept_pretrained() {
            "kept the pretrained network"
        } else {
            "fine-tunes"
        },
        100.0 * chosen,
        choice.seconds,
        if reused {
            " (run once, for the study's own fine-tuning)"
        } else {
            ""
        }
    );
    rows.push(Row {
        site: site.name,
        option: format!(
            "held-out check ({} folds) over \"{}\"",
            plan.folds,
            planned.map_or("?", |i| compared[i].name)
        ),
        steps: choice.steps,
        seconds: choice.seconds,
        before,
        after: chosen,
        best: chosen,
    });
    Ok(Checked {
        chosen,
        planned_after,
        steps: choice.steps,
    })
}

/// One option's test-error curve (step, %) from the pretrained network (`before`, its error)
/// over the profile's fine-tuning steps, and its wall time.
pub(crate) fn option_curve(
    cx: &Context,
    pretrained: &energymap_model::EnergyNet,
    option: &Option_,
    mut source: SceneSource,
    test: &[Example],
    before: f64,
) -> Result<(Vec<(f64, f64)>, f64)> {
    let (steps, every) = (
        cx.profile.finetune_steps,
        (cx.profile.finetune_steps / 4).max(1),
    );
    let site_cost = source.robot.untraversable_cost;
    let t = Instant::now();
    let mut trainer = Trainer::new(pretrained.clone(), option.train.clone(), &cx.device);
    let schedule = Schedule {
        steps,
        steps_per_epoch: every,
        checkpoint_every: 0,
        time_limit: None,
        seed: cx.seed ^ 0x6f70,
        notes: json!({}),
        decay: LrDecay::Warmup {
            steps: option.warmup_steps,
        },
        stop: Default::default(),
    };
    let records = run(
        &mut trainer,
        &mut source,
        &schedule,
        energymap_model::RunEnv {
            examples: test,
            untraversable_cost: site_cost,
            out_dir: None,
            device: &cx.device,
        },
        &mut |_| {},
    )?;
    let seconds = t.elapsed().as_secs_f64();
    let curve: Vec<(f64, f64)> = std::iter::once((0.0, 100.0 * before))
        .chain(
            records
                .iter()
                .filter_map(|r| r.val.map(|v| (r.step as f64, 100.0 * v.mare))),
        )
        .collect();
    Ok((curve, seconds))
}

/// One row of `tables/finetune_options.csv`.
pub(crate) struct Row {
    pub(crate) site: &'static str,
    pub(crate) option: String,
    pub(crate) steps: u64,
    pub(crate) seconds: f64,
    pub(crate) before: f64,
    pub(crate) after: f64,
    pub(crate) best: f64,
}

pub(crate) fn frame(rows: &[Row]) -> Result<DataFrame> {
    let col = |f: fn(&Row) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    Ok(df!(
        "site" => rows.iter().map(|r| r.site).collect::<Vec<_>>(),
        "option" => rows.iter().map(|r| r.option.as_str()).collect::<Vec<_>>(),
        "steps" => rows.iter().map(|r| r.steps).collect::<Vec<_>>(),
        "seconds" => col(|r| r.seconds),
        "mare_before" => col(|r| r.before),
        "mare_after" => col(|r| r.after),
        "mare_best_on_the_way" => col(|r| r.best),
    )?)
}
