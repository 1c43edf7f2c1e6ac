//! Where to drive next, measured: each test image starts from 2 transects (the reference's
//! draw), then gains 2 more per round chosen by one of four rules, and after every round the
//! network re-predicts its map from all the measurements so far and is scored. The rules:
//!
//! - `random`: straight 60-120 px transects drawn uniformly among those wholly on ground
//!   the map calls traversable (the reference's shape, placed blindly);
//! - `gp_variance`: the transects of largest summed GP posterior sd (the predecessor's rule);
//! - `network_uncertainty`: the transects of largest summed network uncertainty;
//! - `suggest`: `energymap suggest`'s rule, the expected error removed over the transect
//!   and its neighbourhood per metre driven to and along it, greedy with a one-step
//!   look-ahead.
//!
//! Every rule is routed by the same planner from where the robot stands, so the metres
//! driven count the travel between transects as well as the transects; the map is always
//! the network's, so the rules differ only in where they measure. Also: the uncertainty of
//! a planned path's energy (its 90 % half-widths summed along it, as errors of one terrain
//! class move together) and how often the true energy falls inside it.

use anyhow::{Context as _, Result};
use energymap_data::{
    Orientation, RobotProfile, Sample, SampleConfig, Transect, TransectConfig, TransectSet,
};
use energymap_eval::{Calibration, MetricsAccumulator, SpreadSource};
use energymap_gp_baseline::{GpError, ReconstructOptions, reconstruct};
use energymap_grid::{EnergyMap, Grid};
use energymap_model::{Backbone, EnergyNet, Example, UncertainMap, measured_example};
use energymap_pipeline::{fit_calibration, uncertain_pixels};
use energymap_planner::{Algorithm, BlockedPolicy, CostMap, Untraversable};
use energymap_plot::viz::side_by_side;
use energymap_plot::{LineChart, Series, line_chart};
use energymap_suggest::{
    Belief, Budget, Per, Rule, SuggestError, SuggestOptions, colour_groups, suggest,
};
use polars::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::context::Context;
use crate::experiments::uncertainty::{Sets, sites};
use crate::results::Outcome;

mod curves;
use curves::{RULES, RoundRow, SummaryRow, curve, summarise};

/// Transects each image starts with, and gains per round.
const START_TRANSECTS: usize = 2;
const PER_ROUND: usize = 2;
/// A rule that drives less per round than random gets up to this many times its rounds to
/// drive as far as random did.
const EXTRA_ROUNDS: usize = 3;
/// A start and a goal (pixels).
type Pair = ((usize, usize), (usize, usize));

/// Start-goal pairs planned per image to judge the maps by.
const PAIRS: usize = 4;

/// The `active_sampling` experiment: `tables/active_sampling.csv` (every rule, round and
/// site), `tables/active_sampling_summary.csv` (metres to reach random's final error),
/// `tables/path_energy_intervals.csv` and `figures/active_sampling.png`.
pub fn active_sampling(cx: &mut Context) -> Result<Outcome> {
    let (images, rounds) = (cx.profile.active_images, cx.profile.active_rounds);
    let net = cx.pretrained_on(Backbone::Scratch)?.net;
    let mut rows = Vec::new();
    let mut intervals = Vec::new();
    for sets in sites(cx)? {
        let cost = sets.robot.untraversable_cost;
        let (batch, views) = (cx.profile.batch, &SpreadSource::Views);
        let cal = uncertain_pixels(&net, &sets.calibrate.1, cost, batch, views, &cx.device)?;
        let calibration = fit_calibration(&cal, sets.site, SpreadSource::Views)?;
        let site = Site {
            sets: &sets,
            net: &net,
            calibration: &calibration,
        };
        for (k, sample) in spread_evenly(&sets.test.0, images).into_iter().enumerate() {
            let seed = energymap_data::image_seed(cx.seed ^ 0x6163_7469, k as u64, 0);
            // Random first: how far it drives is how far every other rule may drive.
            let mut distance = None;
            for rule in RULES {
                let run = site.drive_rounds(cx, (k, sample), rule, (rounds, distance), seed)?;
                if rule == "random" {
                    distance = run.rounds.last().map(|r| r.metres);
                }
                rows.extend(run.rounds);
                intervals.extend(run.paths);
            }
        }
    }
    let summary = summarise(&rows);
    write_tables(cx, &rows, &summary, &intervals)?;
    write_figure(cx, &rows)?;
    for s in &summary {
        println!(
            "[active_sampling] {}, {}: {:.2} % error after {:.0} m; random's final {:.2} % reached after {}",
            s.site,
            s.rule,
            s.final_mare_pct,
            s.final_metres,
            s.random_final_mare_pct,
            s.metres_to_random_final.map_or("never".into(), |m| format!(
                "{m:.0} m ({:.0} % of random's)",
                100.0 * m / s.random_final_metres
            )),
        );
    }
    Ok(Outcome::ActiveSampling(crate::results::ActiveSampling {
        rules: summary
            .iter()
            .map(|s| crate::results::ActiveRule {
                site: s.site.to_string(),
                rule: s.rule.to_string(),
                final_metres: s.final_metres,
                final_mare: s.final_mare_pct / 100.0,
                metres_to_random_final: s.metres_to_random_final,
                share_of_random_metres: s.metres_to_random_final.map(|m| m / s.random_final_metres),
            })
            .collect(),
        path_inside_90: path_coverage(&intervals),
    }))
}

/// Per site, the share of planned paths whose true energy fell inside their 90 % interval.
fn path_coverage(paths: &[PathInterval]) -> Vec<(String, f64)> {
    let mut sites: Vec<&str> = paths.iter().map(|p| p.site).collect();
    sites.dedup();
    sites
        .into_iter()
        .map(|site| {
            let of: Vec<&PathInterval> = paths.iter().filter(|p| p.site == site).collect();
            let inside = of
                .iter()
                .filter(|p| (p.true_j - p.predicted_j).abs() <= p.half_width_j)
                .count();
            (site.to_string(), inside as f64 / of.len().max(1) as f64)
        })
        .collect()
}

/// One site's network and its calibration.
struct Site<'a> {
    sets: &'a Sets,
    net: &'a EnergyNet,
    calibration: &'a Calibration,
}

/// One rule's rounds on one image.
struct Run {
    rounds: Vec<RoundRow>,
    paths: Vec<PathInterval>,
}

/// A path planned on a predicted map: its predicted energy, the 90 % half-width, the truth.
#[derive(Debug, Clone, Copy)]
struct PathInterval {
    site: &'static str,
    rule: &'static str,
    predicted_j: f64,
    half_width_j: f64,
    true_j: f64,
}

impl Site<'_> {
    /// Measures `sample`'s scene along 2 transects, then `rounds` times along 2 more chosen
    /// by `rule`, scoring the network's map after each; with a `distance` (random's metres on
    /// this image), more rounds until the rule has driven as far, at most
    /// [`EXTRA_ROUNDS`] times as many, so that a rule driving less per round is compared at
    /// the distance random drove and not cut short.
    fn drive_rounds(
        &self,
        cx: &Context,
        (image, sample): (usize, &Sample),
        rule: &'static str,
        (rounds, distance): (usize, Option<f64>),
        seed: u64,
    ) -> Result<Run> {
        let most = if distance.is_some() {
            EXTRA_ROUNDS * rounds
        } else {
            rounds
        };
        let sets = self.sets;
        let config = &sets.sample;
        let measurable = sample.scene.classes.measurable_mask(&sample.scene.labels);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let start = TransectConfig {
            count: START_TRANSECTS..=START_TRANSECTS,
            ..config.transects.clone()
        };
        let first = TransectSet::sample(&measurable, &start, &mut rng);
        let pairs = draw_pairs(sample, sets.robot.untraversable_cost, &mut rng);
        let mut plan = first.transects.clone();
        let mut metres: f64 = plan.iter().map(|t| length_m(t, sets.gsd)).sum();
        let mut position = first
            .drives
            .last()
            .map(far_end)
            .context("no initial transect was driven")?;
        let mut run = Run {
            rounds: Vec::new(),
            paths: Vec::new(),
        };
        for round in 0..=most {
            let measured = measure(sample, &sets.robot, config, &plan, seed)?;
            let Some(ex) = measured_example(&measured)? else {
                break;
            };
            let cost = sets.robot.untraversable_cost;
            let m = self
                .net
                .predict_uncertain([&ex], cost, 1, &cx.device)?
                .remove(0);
            let mut row = RoundRow {
                site: sets.short,
                rule,
                image,
                round,
                transects: plan.len(),
                metres,
                rel_sum: 0.0,
                pixels: 0,
                regret_pct_sum: 0.0,
                pairs: 0,
            };
            self.score(sample, &ex, &m, &mut row)?;
            run.paths
                .extend(self.judge_paths(sample, &m, &pairs, &mut row, rule)?);
            run.rounds.push(row);
            let extra = round >= rounds;
            if round == most || (extra && distance.is_none_or(|d| metres >= d)) {
                break;
            }
            // A map that leaves no straight run on ground it calls traversable within reach
            // gets no new transects this round: the rule has nothing to propose, and past
            // its rounds it stops.
            let chosen = match self.choose(&measured, &m, rule, position, seed ^ round as u64) {
                Ok(chosen) => chosen,
                Err(e) if nothing_to_drive(&e) && extra => break,
                Err(e) if nothing_to_drive(&e) => continue,
                Err(e) => return Err(e),
            };
            let Some(last) = chosen.legs.last() else {
                if extra {
                    break;
                }
                continue;
            };
            position = last.exit();
            metres += chosen.metres;
            plan.extend(chosen.legs.iter().map(|l| l.transect));
        }
        Ok(run)
    }

    /// The next transects by `rule`, from `position`, on the map `m` of `measured`.
    fn choose(
        &self,
        measured: &Sample,
        m: &UncertainMap,
        rule: &str,
        position: (usize, usize),
        seed: u64,
    ) -> Result<energymap_suggest::Suggestion> {
        let cost = self.sets.robot.untraversable_cost;
        let called_traversable = |x: usize, y: usize| {
            *m.map.get(x, y) < cost
                && self.calibration.probability(*m.untraversable.get(x, y)) < 0.5
        };
        let (w, h) = (m.map.width(), m.map.height());
        let energy = Grid::from_fn(w, h, |x, y| {
            if called_traversable(x, y) {
                *m.map.get(x, y)
            } else {
                f32::NAN
            }
        });
        let transect_ok = Grid::from_fn(w, h, &called_traversable);
        let q50 = self.calibration.interval;
        let network_error = Grid::from_fn(w, h, |x, y| {
            if called_traversable(x, y) {
                q50.q50 * (m.spread.get(x, y).max(0.0) + q50.floor)
            } else {
                0.0
            }
        });
        let (expected_error, rule) = match rule {
            "random" => (network_error, Rule::Random { seed }),
            "gp_variance" => (gp_sd(measured, self.sets.gsd, seed)?, Rule::MaxUncertainty),
            "network_uncertainty" => (network_error, Rule::MaxUncertainty),
            _ => (
                network_error,
                Rule::Gain {
                    per: Per::Metre,
                    lookahead: 8,
                },
            ),
        };
        // `suggest` prices terrain as the network does, class by class: colour clusters of
        // the image and its map stand for the classes.
        let groups = matches!(rule, Rule::Gain { .. }).then(|| {
            let rgb = &measured.scene.rgb;
            let rgb = Grid::from_fn(m.map.width(), m.map.height(), |x, y| {
                rgb.get_pixel(x as u32, y as u32).0
            });
            colour_groups(&rgb, &m.map, GROUPS, seed)
        });
        let belief = Belief {
            energy: &energy,
            transect_ok: &transect_ok,
            expected_error: &expected_error,
            gsd_m: self.sets.gsd,
            groups: groups.as_ref(),
        };
        let options = SuggestOptions {
            count: PER_ROUND,
            lengths: vec![60, 90, 120],
            rule,
            ..SuggestOptions::default()
        };
        // The study measures the metres each rule spends; the budget does not bind.
        let budget = Budget::Metres(1e9);
        let start = nearest_traversable(&energy, position).unwrap_or(position);
        Ok(suggest(
            &belief,
            &measured.measurements.mask(),
            start,
            budget,
            &options,
        )?)
    }

    /// Adds the map's error on the evaluated pixels to `row`, against the robot's true map
    /// (untraversable ground at its fixed cost): the same truth for every rule and round,
    /// where the reference's truth (each class's E/L over what was driven) would move with
    /// the transects.
    fn score(
        &self,
        sample: &Sample,
        ex: &Example,
        m: &UncertainMap,
        row: &mut RoundRow,
    ) -> Result<()> {
        let cost = self.sets.robot.untraversable_cost;
        let evaluated = ex.truth(cost)?.evaluated;
        let truth = sample
            .true_energy
            .map(|&e| if e.is_finite() && e < cost { e } else { cost });
        let mut acc = MetricsAccumulator::default();
        let map = EnergyMap::new(m.map.clone(), self.sets.gsd)?;
        acc.add_map(&map, &truth, cost, Some(&evaluated))?;
        let metrics = acc.finish()?;
        let n = evaluated.as_slice().iter().filter(|&&e| e).count();
        row.rel_sum += metrics.mare * n as f64;
        row.pixels += n;
        Ok(())
    }

    /// Plans each pair on the map `m` and drives it on the truth: the regret against the true
    /// optimum into `row`, and the path energy's interval.
    fn judge_paths(
        &self,
        sample: &Sample,
        m: &UncertainMap,
        pairs: &[Pair],
        row: &mut RoundRow,
        rule: &'static str,
    ) -> Result<Vec<PathInterval>> {
        let (gsd, cost) = (self.sets.gsd, self.sets.robot.untraversable_cost);
        let open = Untraversable {
            nan: false,
            threshold: None,
            policy: BlockedPolicy::Blocked,
        };
        let priced = sample
            .true_energy
            .map(|&e| if e.is_finite() && e < cost { e } else { cost });
        let true_cost = CostMap::new(&priced, gsd, open)?;
        let predicted = CostMap::new(&m.map, gsd, open)?;
        let half = m.spread.map(|&s| self.calibration.half_width_90(s));
        let half_cost = CostMap::new(&half, gsd, open)?;
        let mut out = Vec::new();
        for &(start, goal) in pairs {
            let planned = predicted.energy_path(start, goal, Algorithm::AStar)?;
            let best = true_cost.energy_path(start, goal, Algorithm::AStar)?;
            let true_j = true_cost.evaluate(&planned.path)?.energy_j;
            row.regret_pct_sum += 100.0 * (true_j - best.stats.energy_j) / best.stats.energy_j;
            row.pairs += 1;
            out.push(PathInterval {
                site: self.sets.short,
                rule,
                predicted_j: planned.stats.energy_j,
                half_width_j: half_cost.evaluate(&planned.path)?.energy_j,
                true_j,
            });
        }
        Ok(out)
    }
}

/// The scene measured along `plan` with the noise of `seed`: transects appended to a plan
/// keep the logs of the earlier ones.
fn measure(
    sample: &Sample,
    robot: &RobotProfile,
    config: &SampleConfig,
    plan: &[Transect],
    seed: u64,
) -> Result<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6d65_6173);
    Ok(Sample::measure_along(
        sample.scene.clone(),
        robot,
        config,
        plan.to_vec(),
        &mut rng,
    )?)
}

/// The GP's posterior standard deviation (J/m) from the measurements (0 where it cannot fit).
fn gp_sd(sample: &Sample, gsd: f64, seed: u64) -> Result<Grid<f32>> {
    let m = &sample.measurements;
    let options = ReconstructOptions {
        variance: true,
        seed,
        ..ReconstructOptions::default()
    };
    match reconstruct(m, gsd, &options) {
        Ok(r) => Ok(r
            .map
            .variance
            .map(|v| v.map(|&v| v.max(0.0).sqrt()))
            .unwrap_or_else(|| Grid::filled(m.width(), m.height(), 0.0))),
        Err(GpError::TooFewMeasurements(_)) => Ok(Grid::filled(m.width(), m.height(), 1.0)),
        Err(e) => Err(e.into()),
    }
}

/// Colour clusters standing for the terrain classes.
const GROUPS: usize = 8;

/// Whether `e` says there is no transect to drive (none on traversable ground, or none
/// reachable), rather than a fault.
fn nothing_to_drive(e: &anyhow::Error) -> bool {
    matches!(
        e.downcast_ref::<SuggestError>(),
        Some(SuggestError::NoCandidates { .. } | SuggestError::Unreachable { .. })
    )
}

/// `n` items spread evenly over `items` (all when fewer).
fn spread_evenly<T>(items: &[T], n: usize) -> Vec<&T> {
    let every = items.len().div_ceil(n.max(1)).max(1);
    items.iter().step_by(every).take(n).collect()
}

/// `PAIRS` start-goal pairs on truly traversable ground, at least half the image apart.
fn draw_pairs(
    sample: &Sample,
    cost: f32,
    rng: &mut ChaCha8Rng,
) -> Vec<((usize, usize), (usize, usize))> {
    let truth = &sample.true_energy;
    let (w, h) = (truth.width(), truth.height());
    let ok = |p: (usize, usize)| truth.get(p.0, p.1).is_finite() && *truth.get(p.0, p.1) < cost;
    let mut pairs = Vec::new();
    for _ in 0..200 * PAIRS {
        if pairs.len() == PAIRS {
            break;
        }
        let pick = |rng: &mut ChaCha8Rng| (rng.random_range(0..w), rng.random_range(0..h));
        let (a, b) = (pick(rng), pick(rng));
        let far = (a.0 as f64 - b.0 as f64).hypot(a.1 as f64 - b.1 as f64) >= 0.5 * w.min(h) as f64;
        if far && ok(a) && ok(b) {
            pairs.push((a, b));
        }
    }
    pairs
}

/// A transect's length on the ground (m).
fn length_m(t: &Transect, gsd: f64) -> f64 {
    t.length.saturating_sub(1) as f64 * gsd
}

/// The last pixel of a driven piece.
fn far_end(t: &Transect) -> (usize, usize) {
    let n = t.length.saturating_sub(1);
    match t.orientation {
        Orientation::Horizontal => (t.x + n, t.y),
        Orientation::Vertical => (t.x, t.y + n),
    }
}

/// The traversable pixel of `energy` nearest to `p` (the robot stands on measured ground,
/// which the map may still call blocked beside it).
fn nearest_traversable(energy: &Grid<f32>, p: (usize, usize)) -> Option<(usize, usize)> {
    energy
        .iter_xy()
        .filter(|(_, _, e)| e.is_finite())
        .min_by_key(|&(x, y, _)| (x.abs_diff(p.0).pow(2) + y.abs_diff(p.1).pow(2), y, x))
        .map(|(x, y, _)| (x, y))
}

fn write_tables(
    cx: &Context,
    rows: &[RoundRow],
    summary: &[SummaryRow],
    paths: &[PathInterval],
) -> Result<()> {
    let mut df = df!(
        "site" => rows.iter().map(|r| r.site).collect::<Vec<_>>(),
        "rule" => rows.iter().map(|r| r.rule).collect::<Vec<_>>(),
        "image" => rows.iter().map(|r| r.image as u64).collect::<Vec<_>>(),
        "round" => rows.iter().map(|r| r.round as u64).collect::<Vec<_>>(),
        "transects" => rows.iter().map(|r| r.transects as u64).collect::<Vec<_>>(),
        "metres" => rows.iter().map(|r| r.metres).collect::<Vec<_>>(),
        "mare_pct" => rows.iter().map(|r| 100.0 * r.rel_sum / r.pixels.max(1) as f64).collect::<Vec<_>>(),
        "regret_pct" => rows.iter().map(|r| r.regret_pct_sum / r.pairs.max(1) as f64).collect::<Vec<_>>(),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/active_sampling.csv"), &mut df)?;
    let mut df = df!(
        "site" => summary.iter().map(|s| s.site).collect::<Vec<_>>(),
        "rule" => summary.iter().map(|s| s.rule).collect::<Vec<_>>(),
        "final_metres" => summary.iter().map(|s| s.final_metres).collect::<Vec<_>>(),
        "final_mare_pct" => summary.iter().map(|s| s.final_mare_pct).collect::<Vec<_>>(),
        "random_final_mare_pct" => summary.iter().map(|s| s.random_final_mare_pct).collect::<Vec<_>>(),
        "metres_to_random_final" => summary.iter().map(|s| s.metres_to_random_final).collect::<Vec<_>>(),
        "share_of_random_metres" => summary.iter().map(|s| s.metres_to_random_final.map(|m| m / s.random_final_metres)).collect::<Vec<_>>(),
    )?;
    let path = cx.out.join("tables/active_sampling_summary.csv");
    energymap_formats::table::write_csv(&path, &mut df)?;
    let mut groups: Vec<(&str, &str)> = paths.iter().map(|p| (p.site, p.rule)).collect();
    groups.dedup();
    groups.sort_by_key(|&(s, r)| (s, RULES.iter().position(|&x| x == r)));
    groups.dedup();
    let of = |g: &(&str, &str)| {
        paths
            .iter()
            .filter(|p| (p.site, p.rule) == *g)
            .collect::<Vec<_>>()
    };
    let mean = |g: &(&str, &str), f: &dyn Fn(&PathInterval) -> f64| {
        let of = of(g);
        100.0 * of.iter().map(|p| f(p)).sum::<f64>() / of.len().max(1) as f64
    };
    let inside =
        |p: &PathInterval| f64::from(u8::from((p.true_j - p.predicted_j).abs() <= p.half_width_j));
    let mut df = df!(
        "site" => groups.iter().map(|g| g.0).collect::<Vec<_>>(),
        "rule" => groups.iter().map(|g| g.1).collect::<Vec<_>>(),
        "paths" => groups.iter().map(|g| of(g).len() as u64).collect::<Vec<_>>(),
        "inside_90_pct" => groups.iter().map(|g| mean(g, &inside)).collect::<Vec<_>>(),
        "mean_half_width_pct" => groups.iter().map(|g| mean(g, &|p| p.half_width_j / p.predicted_j.max(1e-9))).collect::<Vec<_>>(),
        "mean_abs_error_pct" => groups.iter().map(|g| mean(g, &|p| (p.true_j - p.predicted_j).abs() / p.true_j.max(1e-9))).collect::<Vec<_>>(),
    )?;
    let path = cx.out.join("tables/path_energy_intervals.csv");
    energymap_formats::table::write_csv(&path, &mut df)?;
    Ok(())
}

/// Per site: map error and path regret against metres driven, one line per rule.
fn write_figure(cx: &Context, rows: &[RoundRow]) -> Result<()> {
    let mut sites: Vec<&'static str> = rows.iter().map(|r| r.site).collect();
    sites.dedup();
    let mut panels = Vec::new();
    for site in sites {
        let chart = |title: &str, y_label: &str, pick: fn(&(f64, f64, f64)) -> f64| {
            line_chart(
                &LineChart {
                    title: format!("{title} ({site})"),
                    x_label: "metres driven (transects and travel)".into(),
                    y_label: y_label.into(),
                    series: RULES
                        .iter()
                        .map(|rule| Series {
                            name: rule.replace('_', " "),
                            points: curve(rows, site, rule)
                                .iter()
                                .map(|p| (p.0, pick(p)))
                                .collect(),
                            markers: false,
                        })
                        .collect(),
                    reference_lines: Vec::new(),
                    log_y: false,
                },
                520,
                320,
            )
        };
        let error = chart("map error", "mean absolute relative error (%)", |p| p.1)?;
        let regret = chart("path regret", "energy above the true optimum (%)", |p| p.2)?;
        panels.push(side_by_side(&[error, regret], 8));
    }
    let figure = energymap_plot::viz::stacked(&panels, 8);
    energymap_formats::io::write_png(&cx.out.join("figures/active_sampling.png"), &figure)?;
    Ok(())
}
