//! The `real_imagery` experiment.

use crate::models::Model;
use std::time::Instant;

use anyhow::Result;
use energymap_grid::Grid;
use energymap_model::{Adapted, Backbone, EnergyNet, Trainable};

use crate::context::*;
use crate::results::{RealEncoder, RealImagery};

pub(crate) mod scale_change;
mod scores;

use scores::*;
pub(crate) use scores::{RealScores, wrong_traversability};

/// The pipeline on the real site held out from pretraining (tiles 5 and 6): the pretrained
/// network applied directly, fine-tuned on 4 of the site's images (Husky costs of its
/// classes.toml) by the held-out check, and the GP from the same transects, on the crops of
/// the site's other 14 images; where each one's error lies; a figure of a few crops. `None`
/// without the real imagery.
pub fn real_imagery(cx: &mut Context) -> Result<Option<RealImagery>> {
    let Some(site) = crate::context::dubai(cx)? else {
        return Ok(None);
    };
    let t = cx.pretrained()?;
    let test = &site.test;
    let plan = crate::context::plan(cx, site.seed);
    println!(
        "[real_imagery] {}: fine-tuning on {} images, testing on {} crops of {} px",
        site.name,
        site.images.len(),
        test.len(),
        site.sample.size
    );
    let mut progress = step_progress(plan.max_steps);
    let adapted = cx.adapted_on(&site, Backbone::Scratch, test, Model::Dubai, &mut progress)?;
    if adapted.choice.kept_pretrained() {
        println!("[real_imagery] no step beat the pretrained network on held-out images: kept it");
    }
    let cost = site.robot.untraversable_cost;
    let scratch = ScratchMaps::predict(cx, &site, &t.net, &adapted)?;
    let lite = LiteMaps::predict(cx, &site, &mut progress)?;
    let all_crops: Vec<usize> = (0..test.len()).collect();
    let rows = real_rows(&scratch, &lite, &all_crops);
    let mut scores = Vec::new();
    for row in &rows {
        scores.push(real_scores(&site, &row.maps, row.crops, cost)?);
    }
    write_real_tables(&cx.out, &rows, &scores)?;
    let s = &scratch;
    let maps = [&s.direct, &s.finetuned, &lite.direct, &lite.tuned, &s.gp];
    write_real_figure(&cx.out, &site, &s.gp_crops, maps, cost)?;
    print_real(
        &scores,
        (test.len(), s.gp_crops.len()),
        s.steps,
        s.tuned_seconds,
        s.gp_seconds,
    );
    let scale_change = crate::experiments::real_imagery::scale_change::scale_change(
        cx,
        &site,
        &cx.real.as_ref().map(|r| r.held_out().1).unwrap_or_default(),
        &[
            ("scratch encoder, applied directly", &t.net),
            ("scratch encoder, fine-tuned", &adapted.net),
            ("EfficientNet-Lite0, applied directly", &lite.pretrained),
            ("EfficientNet-Lite0, fine-tuned", &lite.adapted),
        ],
    )?;
    print_scale_change(&scale_change);
    print_lite(&scores, &lite);
    Ok(Some(real_result(
        &scores,
        (test.len(), s.gp_crops.len()),
        s,
        &lite,
        scale_change,
    )))
}

/// The scratch encoder's maps of the test crops, pretrained and fine-tuned, and the GP's, with
/// their wall times (s).
struct ScratchMaps {
    /// The crops the GP runs on: an even spread of the test crops.
    gp_crops: Vec<usize>,
    direct: Vec<Grid<f32>>,
    direct_seconds: f64,
    finetuned: Vec<Grid<f32>>,
    /// `gp[j]` is the GP's map of test crop `gp_crops[j]`.
    gp: Vec<Grid<f32>>,
    gp_seconds: f64,
    /// Averaged over the 8 turns and mirrorings, on the GP's crops.
    direct_averaged: Vec<Grid<f32>>,
    direct_averaged_seconds: f64,
    tuned_averaged: Vec<Grid<f32>>,
    tuned_averaged_seconds: f64,
    /// Fine-tuning steps taken.
    steps: u64,
    /// Fine-tuning's wall time, the held-out check included.
    tuned_seconds: f64,
}

impl ScratchMaps {
    /// Predicts in the study's order: both networks on every crop, the GP, then the averaging.
    fn predict(
        cx: &Context,
        site: &crate::context::Site,
        pretrained: &EnergyNet,
        adapted: &Adapted,
    ) -> Result<Self> {
        let test = &site.test;
        let started = Instant::now();
        let direct = cx.predict(pretrained, test, f32::NAN)?;
        let direct_seconds = started.elapsed().as_secs_f64();
        let finetuned = cx.predict(&adapted.net, test, f32::NAN)?;
        // The GP fits its hyperparameters per crop (about a second each here): it runs on an
        // even spread of the crops, and the networks are scored on those too, like for like.
        let every = test.len().div_ceil(cx.profile.gp_test_crops.max(1)).max(1);
        let gp_crops: Vec<usize> = (0..test.len()).step_by(every).collect();
        let started = Instant::now();
        let gsd = site.sample.logging.gsd_m as f64;
        let gp = gp_crops
            .iter()
            .map(|&k| gp_map(&site.samples[k].measurements, gsd, cx.seed))
            .collect::<Result<Vec<_>>>()?;
        let gp_seconds = started.elapsed().as_secs_f64();
        // Test-time averaging over the 8 turns and mirrorings, on the GP's crops (8 passes each).
        let averaged = |net: &EnergyNet| -> Result<(Vec<Grid<f32>>, f64)> {
            let started = Instant::now();
            let crops = gp_crops.iter().map(|&k| &test[k]);
            let maps = net.predict_batched(crops, f32::NAN, cx.profile.batch, true, &cx.device)?;
            Ok((maps, started.elapsed().as_secs_f64()))
        };
        let (direct_averaged, direct_averaged_seconds) = averaged(pretrained)?;
        let (tuned_averaged, tuned_averaged_seconds) = averaged(&adapted.net)?;
        Ok(Self {
            gp_crops,
            direct,
            direct_seconds,
            finetuned,
            gp,
            gp_seconds,
            direct_averaged,
            direct_averaged_seconds,
            tuned_averaged,
            tuned_averaged_seconds,
            steps: adapted.report.steps,
            tuned_seconds: adapted.report.seconds + adapted.choice.seconds,
        })
    }
}

/// The same on the ImageNet-pretrained encoder: its networks, their maps of every test crop
/// and their wall times (s).
struct LiteMaps {
    pretrained: EnergyNet,
    adapted: EnergyNet,
    direct: Vec<Grid<f32>>,
    direct_seconds: f64,
    /// The network after its first pretraining phase alone, applied directly.
    frozen_direct: Vec<Grid<f32>>,
    /// That network's row in the table, named for what learned in the phase.
    first_phase_method: &'static str,
    tuned: Vec<Grid<f32>>,
    /// Fine-tuning steps taken.
    steps: u64,
    /// Fine-tuning's wall time, the held-out check included.
    tuned_seconds: f64,
}

impl LiteMaps {
    /// Its own held-out check and fine-tuning, then the predictions.
    fn predict(
        cx: &mut Context,
        site: &crate::context::Site,
        progress: &mut dyn FnMut(energymap_model::Progress),
    ) -> Result<Self> {
        let test = &site.test;
        let lite = cx.pretrained_on(Backbone::EfficientNetLite0)?;
        let lite_adapted = cx.adapted_on(
            site,
            Backbone::EfficientNetLite0,
            test,
            Model::DubaiLite,
            progress,
        )?;
        let started = Instant::now();
        let direct = cx.predict(&lite.net, test, f32::NAN)?;
        let direct_seconds = started.elapsed().as_secs_f64();
        let frozen = cx.lite_frozen()?;
        let frozen_direct = cx.predict(&frozen.net, test, f32::NAN)?;
        let first_phase_method = match cx.profile.lite_trainable {
            Trainable::All => {
                "pretrained encoder, first phase alone (every weight learning), applied directly"
            }
            Trainable::Decoder => {
                "pretrained encoder, first phase alone (encoder frozen), applied directly"
            }
            Trainable::Head => {
                "pretrained encoder, first phase alone (the head alone), applied directly"
            }
        };
        let tuned = cx.predict(&lite_adapted.net, test, f32::NAN)?;
        let lr = &lite_adapted.report;
        Ok(Self {
            steps: lr.steps,
            tuned_seconds: lr.seconds + lite_adapted.choice.seconds,
            pretrained: lite.net,
            adapted: lite_adapted.net,
            direct,
            direct_seconds,
            frozen_direct,
            first_phase_method,
            tuned,
        })
    }
}

/// The table's rows, in the order [`print_real`], [`print_lite`] and [`real_result`] read
/// them.
fn real_rows<'a>(
    s: &'a ScratchMaps,
    lite: &'a LiteMaps,
    all_crops: &'a [usize],
) -> [ScoredMaps<'a>; 12] {
    fn on<'a>(maps: &'a [Grid<f32>], crops: &[usize]) -> Vec<&'a Grid<f32>> {
        crops.iter().map(|&k| &maps[k]).collect()
    }
    let gp_crops = &s.gp_crops[..];
    let tuned = "fine-tuned on 4 images of the site";
    let (lite_name, lite_tuned_name) = (
        "pretrained encoder (EfficientNet-Lite0), applied directly",
        "pretrained encoder (EfficientNet-Lite0), fine-tuned on 4 images",
    );
    [
        ScoredMaps::new(
            "pretrained, applied directly",
            "all",
            s.direct.iter().collect(),
            all_crops,
            0,
            s.direct_seconds,
        ),
        ScoredMaps::new(
            tuned,
            "all",
            s.finetuned.iter().collect(),
            all_crops,
            s.steps,
            s.tuned_seconds,
        ),
        ScoredMaps::new(
            "pretrained, applied directly",
            "the GP's",
            on(&s.direct, gp_crops),
            gp_crops,
            0,
            s.direct_seconds,
        ),
        ScoredMaps::new(
            tuned,
            "the GP's",
            on(&s.finetuned, gp_crops),
            gp_crops,
            s.steps,
            s.tuned_seconds,
        ),
        ScoredMaps::new(
            "GP from the same transects",
            "the GP's",
            s.gp.iter().collect(),
            gp_crops,
            0,
            s.gp_seconds,
        ),
        ScoredMaps::new(
            "pretrained, averaged over 8 turns and mirrorings",
            "the GP's",
            s.direct_averaged.iter().collect(),
            gp_crops,
            0,
            s.direct_averaged_seconds,
        ),
        ScoredMaps::new(
            "fine-tuned, averaged over 8 turns and mirrorings",
            "the GP's",
            s.tuned_averaged.iter().collect(),
            gp_crops,
            s.steps,
            s.tuned_seconds + s.tuned_averaged_seconds,
        ),
        ScoredMaps::new(
            lite_name,
            "all",
            lite.direct.iter().collect(),
            all_crops,
            0,
            lite.direct_seconds,
        ),
        ScoredMaps::new(
            lite_tuned_name,
            "all",
            lite.tuned.iter().collect(),
            all_crops,
            lite.steps,
            lite.tuned_seconds,
        ),
        ScoredMaps::new(
            lite_name,
            "the GP's",
            on(&lite.direct, gp_crops),
            gp_crops,
            0,
            lite.direct_seconds,
        ),
        ScoredMaps::new(
            lite_tuned_name,
            "the GP's",
            on(&lite.tuned, gp_crops),
            gp_crops,
            lite.steps,
            lite.tuned_seconds,
        ),
        ScoredMaps::new(
            lite.first_phase_method,
            "all",
            lite.frozen_direct.iter().collect(),
            all_crops,
            0,
            lite.direct_seconds,
        ),
    ]
}

/// The share of the error that wrong traversability makes, either way.
fn wrong_traversability_error(s: &RealScores) -> f64 {
    s.parts.missed_untraversable.error_share + s.parts.false_untraversable.error_share
}

/// The pretrained-encoder line of the log (`scores` in [`real_rows`]'s order).
fn print_lite(scores: &[RealScores], lite: &LiteMaps) {
    let [d, f, ld, lf, ldg, lfg, fd] = [0, 1, 7, 8, 9, 10, 11].map(|i| &scores[i]);
    let wrong_pixels = wrong_traversability;
    println!(
        "[real_imagery] on the pretrained encoder: applied directly {:.2} % (first phase alone {:.2} %, traversability wrong on {:.1} % of pixels), fine-tuned {:.2} % ({} steps, {:.0} s); on the GP's crops {:.2} %, {:.2} %; traversability wrong on {:.1} % / {:.1} % of pixels (scratch encoder {:.1} % / {:.1} %)",
        100.0 * ld.all.mare,
        100.0 * fd.all.mare,
        100.0 * wrong_pixels(fd),
        100.0 * lf.all.mare,
        lite.steps,
        lite.tuned_seconds,
        100.0 * ldg.all.mare,
        100.0 * lfg.all.mare,
        100.0 * wrong_pixels(ld),
        100.0 * wrong_pixels(lf),
        100.0 * wrong_pixels(d),
        100.0 * wrong_pixels(f),
    );
}

/// The experiment's results from `scores` (in [`real_rows`]'s order); `crops`: test crops and
/// the GP's.
fn real_result(
    scores: &[RealScores],
    crops: (usize, usize),
    s: &ScratchMaps,
    lite: &LiteMaps,
    scale_change: Vec<crate::results::ScaleChange>,
) -> RealImagery {
    let [d, f, dg, fg, g, da, fa, ld, lf, ldg, lfg, fd] =
        [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11].map(|i| &scores[i]);
    let wrong = wrong_traversability_error;
    let wrong_pixels = wrong_traversability;
    RealImagery {
        test_crops: crops.0,
        gp_crops: crops.1,
        mare_before: d.all.mare,
        mare_after: f.all.mare,
        mare_before_gp_crops: dg.all.mare,
        mare_after_gp_crops: fg.all.mare,
        mare_gp: g.all.mare,
        mare_before_averaged_gp_crops: da.all.mare,
        mare_after_averaged_gp_crops: fa.all.mare,
        mare_traversable_before: d.traversable.mare,
        mare_traversable_after: f.traversable.mare,
        mare_traversable_after_gp_crops: fg.traversable.mare,
        mare_traversable_gp: g.traversable.mare,
        finetune_steps: s.steps,
        finetune_seconds: s.tuned_seconds,
        error_share_traversability_before: wrong(d),
        error_share_traversability_after: wrong(f),
        error_share_boundary_after: f.parts.boundary.error_share,
        error_share_interior_after: f.parts.interior.error_share,
        measured_blocked_before: d.measured_blocked,
        measured_blocked_after: f.measured_blocked,
        wrong_traversability_pixels_before: Some(wrong_pixels(d)),
        wrong_traversability_pixels_after: Some(wrong_pixels(f)),
        lite: Some(RealEncoder {
            mare_before: ld.all.mare,
            mare_after: lf.all.mare,
            mare_before_gp_crops: ldg.all.mare,
            mare_after_gp_crops: lfg.all.mare,
            finetune_steps: lite.steps,
            finetune_seconds: lite.tuned_seconds,
            error_share_traversability_before: wrong(ld),
            error_share_traversability_after: wrong(lf),
            wrong_traversability_pixels_before: wrong_pixels(ld),
            wrong_traversability_pixels_after: wrong_pixels(lf),
            frozen_mare_before: Some(fd.all.mare),
            frozen_wrong_traversability_pixels_before: Some(wrong_pixels(fd)),
        }),
        scale_change,
    }
}

/// The scale-change lines of the log: each network's error at each factor.
pub(crate) fn print_scale_change(rows: &[crate::results::ScaleChange]) {
    for name in crate::experiments::real_imagery::scale_change::networks(rows) {
        let errors: Vec<String> = rows
            .iter()
            .filter(|r| r.network == name)
            .map(|r| format!("{:.2}x {:.2} %", r.factor, 100.0 * r.mare))
            .collect();
        println!(
            "[real_imagery] at another scale, {name}: {}",
            errors.join(", ")
        );
    }
}

/// The real-imagery line of the log: errors by method and crop set, and where they lie.
pub(crate) fn print_real(
    scores: &[RealScores],
    crops: (usize, usize),
    steps: u64,
    tuned_seconds: f64,
    gp_seconds: f64,
) {
    let [d, f, dg, fg, g] = [&scores[0], &scores[1], &scores[2], &scores[3], &scores[4]];
    println!(
        "[real_imagery] error on {} crops: applied directly {:.2} %, fine-tuned {:.2} % ({} steps, {:.0} s); on the GP's {}: {:.2} %, {:.2} %, GP {:.2} % ({:.0} s), averaged over 8 views {:.2} %, {:.2} %; traversability wrong on {:.1} % / {:.1} % of pixels, {:.1} % / {:.1} % of the measured ones called untraversable",
        crops.0,
        100.0 * d.all.mare,
        100.0 * f.all.mare,
        steps,
        tuned_seconds,
        crops.1,
        100.0 * dg.all.mare,
        100.0 * fg.all.mare,
        100.0 * g.all.mare,
        gp_seconds,
        100.0 * scores[5].all.mare,
        100.0 * scores[6].all.mare,
        100.0 * d.parts.missed_untraversable.pixel_share
            + 100.0 * d.parts.false_untraversable.pixel_share,
        100.0 * f.parts.missed_untraversable.pixel_share
            + 100.0 * f.parts.false_untraversable.pixel_share,
        100.0 * d.measured_blocked,
        100.0 * f.measured_blocked,
    );
}
