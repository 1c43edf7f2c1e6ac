//! Sec. V, Figs. 11 and 12: energy-optimal paths planned on the predicted map against the
//! shortest path, both judged on the true map by a traversal simulator (the robot's true e
//! plus its noise, logged at 20 Hz, the log integrated as a real one would be), over many
//! random start/goal pairs; and the regret against the path planned on the true map.

use anyhow::{Context as _, Result};
use energymap_data::RobotProfile;
use energymap_data::Sample;
use energymap_eval::{median, regret_pct};
use energymap_formats::io::write_png;
use energymap_grid::EnergyMap;
use energymap_pipeline::{draw_paths, drive};
use energymap_planner::{
    Algorithm, BlockedPolicy, CostMap, Path as GridPath, Untraversable, savings_pct,
};
use energymap_plot::viz::side_by_side;
use energymap_plot::{LineChart, Series, histogram, line_chart, titled};
use polars::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::context::{Context, predicted_maps, real_maps};
use crate::results::{Outcome, PathPlanning, PathsOnEncoder, RealPaths};
use energymap_model::Backbone;

/// One start/goal pair's result (energies from the traversal simulator on the true map).
struct PairResult {
    scene: String,
    image: usize,
    start: (usize, usize),
    goal: (usize, usize),
    optimal_length_m: f64,
    optimal_j: f64,
    shortest_length_m: f64,
    shortest_j: f64,
    best_j: f64,
    savings_pct: f64,
    /// What planning on the true map saves over the shortest path: the most any map can.
    possible_pct: f64,
    regret_pct: f64,
    /// Highest less lowest true e (J/m) on the traversable cells of the three paths: 0 where
    /// they cross ground of one cost, which a figure of e along the paths cannot show.
    true_e_spread: f64,
}

/// Pairs planned on the maps of the network on either encoder (pretrained on the cornfield,
/// fine-tuned on the garden and on the real site), from the same random draws per scene: a
/// draw whose endpoint one encoder's map blocks is skipped for that encoder alone, so the
/// pair sets differ only there.
pub fn path_planning(cx: &mut Context) -> Result<Outcome> {
    let mut results = Vec::new();
    let mut figures = Vec::new();
    let mut scenes: Vec<&str> = Vec::new();
    for encoder in [Backbone::Scratch, Backbone::EfficientNetLite0] {
        let sets = scene_sets(cx, encoder)?;
        scenes = sets.iter().map(|s| s.0).collect();
        for (scene, samples, maps, robot) in &sets {
            let figure = plan_scene(cx, encoder, scene, samples, maps, robot, &mut results)?;
            // The figures stay those of the scratch-encoder maps they always showed.
            if let (Backbone::Scratch, Some(img)) = (encoder, figure) {
                figures.push((format!("path_planning_{scene}"), img));
            }
        }
    }
    anyhow::ensure!(!results.is_empty(), "no start/goal pair could be planned");
    let encoders: Vec<&str> = results.iter().map(|(e, _)| e.name()).collect();
    let results: Vec<&PairResult> = results.iter().map(|(_, r)| r).collect();
    write_pairs_table(cx, &results, &encoders)?;
    // Summary per encoder and scene.
    let summary = Summary::of(&results, &encoders, &scenes);
    summary.write(cx)?;
    write_distribution(cx, &results, &encoders)?;
    for (name, img) in figures {
        write_png(&cx.out.join(format!("figures/{name}.png")), &img)?;
    }
    Ok(summary.outcome(&scenes))
}

/// A scene's test images, the maps of the network on `encoder` and the robot measuring them.
type SceneSet = (&'static str, Vec<Sample>, Vec<EnergyMap>, RobotProfile);

/// The scenes planned on with `encoder`'s maps: the cornfield (pretrained), the garden and,
/// when the real imagery is there, the real site (both fine-tuned there).
fn scene_sets(cx: &mut Context, encoder: Backbone) -> Result<Vec<SceneSet>> {
    let pretrained = cx.pretrained_on(encoder)?.net;
    let garden = cx.garden_net_on(encoder)?;
    let mut sets = Vec::new();
    for (scene, split, net) in [
        ("cornfield", "cornfield-val", &pretrained),
        ("garden", "garden-test", &garden),
    ] {
        let (samples, maps) = predicted_maps(cx, split, net)?;
        sets.push((scene, samples, maps, cx.dataset.robot_of(split)?));
    }
    if let Some((samples, maps, robot)) = real_maps(cx, encoder)? {
        sets.push(("real", samples, maps, robot));
    }
    Ok(sets)
}

/// Draws pairs on one scene until the profile's count is planned (or too many draws failed),
/// into `results`; the pair the figure shows.
fn plan_scene(
    cx: &Context,
    encoder: Backbone,
    scene: &str,
    samples: &[Sample],
    maps: &[EnergyMap],
    robot: &RobotProfile,
    results: &mut Vec<(Backbone, PairResult)>,
) -> Result<Option<image::RgbImage>> {
    let gsd = cx.dataset.sample.logging.gsd_m as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(cx.seed ^ 0x7061_7468 ^ scene.len() as u64);
    let mut tries = 0;
    // The figure shows a pair whose paths cross ground of more than one cost (a pair on
    // uniform ground shows a flat line), and among those the one where the true map offers
    // most over the shortest path, then where the predicted map saves most.
    let mut best_figure: Option<((bool, f64, f64), image::RgbImage)> = None;
    let planned = |results: &Vec<(Backbone, PairResult)>| {
        results
            .iter()
            .filter(|(e, r)| r.scene == scene && *e == encoder)
            .count()
    };
    while planned(results) < cx.profile.path_pairs && tries < 50 * cx.profile.path_pairs {
        tries += 1;
        let k = rng.random_range(0..samples.len());
        let s = &samples[k];
        let Some(r) = plan_pair(scene, k, s, &maps[k], robot, gsd, &mut rng)? else {
            continue;
        };
        let (r, img) = r;
        let score = (r.true_e_spread > 1.0, r.possible_pct, r.savings_pct);
        if best_figure.as_ref().is_none_or(|(v, _)| score > *v) {
            best_figure = Some((score, img));
        }
        results.push((encoder, r));
    }
    Ok(best_figure.map(|(_, img)| img))
}

/// `tables/path_planning.csv`: every pair planned, with the encoder of its map.
fn write_pairs_table(cx: &Context, results: &[&PairResult], encoders: &[&str]) -> Result<()> {
    let col = |f: fn(&PairResult) -> f64| results.iter().map(|r| f(r)).collect::<Vec<f64>>();
    let mut df = df!(
        "encoder" => encoders.to_vec(),
        "scene" => results.iter().map(|r| r.scene.clone()).collect::<Vec<_>>(),
        "image" => results.iter().map(|r| r.image as u32).collect::<Vec<_>>(),
        "start_x" => results.iter().map(|r| r.start.0 as u32).collect::<Vec<_>>(),
        "start_y" => results.iter().map(|r| r.start.1 as u32).collect::<Vec<_>>(),
        "goal_x" => results.iter().map(|r| r.goal.0 as u32).collect::<Vec<_>>(),
        "goal_y" => results.iter().map(|r| r.goal.1 as u32).collect::<Vec<_>>(),
        "optimal_length_m" => col(|r| r.optimal_length_m),
        "optimal_energy_j" => col(|r| r.optimal_j),
        "shortest_length_m" => col(|r| r.shortest_length_m),
        "shortest_energy_j" => col(|r| r.shortest_j),
        "true_map_optimal_energy_j" => col(|r| r.best_j),
        "savings_pct" => col(|r| r.savings_pct),
        "true_map_savings_pct" => col(|r| r.possible_pct),
        "regret_pct" => col(|r| r.regret_pct),
    )?;
    energymap_formats::table::write_csv(&cx.out.join("tables/path_planning.csv"), &mut df)?;
    Ok(())
}

/// `figures/path_distribution.png`: the savings and regrets of the scratch encoder's pairs.
fn write_distribution(cx: &Context, results: &[&PairResult], encoders: &[&str]) -> Result<()> {
    let scratch: Vec<&PairResult> = results
        .iter()
        .zip(encoders)
        .filter(|(_, e)| **e == Backbone::Scratch.name())
        .map(|(r, _)| *r)
        .collect();
    let all_s: Vec<f64> = scratch.iter().map(|r| r.savings_pct).collect();
    let all_r: Vec<f64> = scratch.iter().map(|r| r.regret_pct).collect();
    write_png(
        &cx.out.join("figures/path_distribution.png"),
        &side_by_side(
            &[
                histogram(
                    "energy saved over the shortest path",
                    "savings (%)",
                    &all_s,
                    12,
                    560,
                    380,
                )?,
                histogram(
                    "regret against planning on the true map",
                    "regret (%)",
                    &all_r,
                    12,
                    560,
                    380,
                )?,
            ],
            8,
        ),
    )?;
    Ok(())
}

/// The summary table's columns, a row per encoder and scene.
#[derive(Default)]
struct Summary {
    encoder: Vec<Backbone>,
    scene: Vec<String>,
    pairs: Vec<u32>,
    savings: Vec<f64>,
    mean_savings: Vec<f64>,
    possible: Vec<f64>,
    regret: Vec<f64>,
}

impl Summary {
    /// A row per encoder and scene of `scenes`, then one over all its scenes.
    fn of(results: &[&PairResult], encoders: &[&str], scenes: &[&str]) -> Self {
        let mut summary = Summary::default();
        for encoder in [Backbone::Scratch, Backbone::EfficientNetLite0] {
            for scene in scenes.iter().copied().chain(["all"]) {
                let rs: Vec<&PairResult> = results
                    .iter()
                    .zip(encoders)
                    .filter(|(r, e)| **e == encoder.name() && (scene == "all" || r.scene == scene))
                    .map(|(r, _)| *r)
                    .collect();
                summary.push(encoder, scene, &rs);
            }
        }
        summary
    }

    fn push(&mut self, encoder: Backbone, scene: &str, rs: &[&PairResult]) {
        let of = |f: fn(&PairResult) -> f64| rs.iter().map(|r| f(r)).collect::<Vec<f64>>();
        let s = of(|r| r.savings_pct);
        self.encoder.push(encoder);
        self.scene.push(scene.to_string());
        self.pairs.push(rs.len() as u32);
        self.savings.push(median(&s).unwrap_or(f64::NAN));
        self.mean_savings
            .push(s.iter().sum::<f64>() / s.len().max(1) as f64);
        self.possible
            .push(median(&of(|r| r.possible_pct)).unwrap_or(f64::NAN));
        self.regret
            .push(median(&of(|r| r.regret_pct)).unwrap_or(f64::NAN));
    }

    fn index(&self, encoder: Backbone, scene: &str) -> Option<usize> {
        (0..self.scene.len()).find(|&i| self.encoder[i] == encoder && self.scene[i] == scene)
    }

    /// `tables/path_planning_summary.csv`.
    fn write(&self, cx: &Context) -> Result<()> {
        let mut df = df!(
            "encoder" => self.encoder.iter().map(|e| e.name()).collect::<Vec<_>>(),
            "scene" => self.scene.clone(), "pairs" => self.pairs.clone(),
            "median_savings_pct" => self.savings.clone(),
            "mean_savings_pct" => self.mean_savings.clone(),
            "median_true_map_savings_pct" => self.possible.clone(),
            "median_regret_pct" => self.regret.clone(),
        )?;
        energymap_formats::table::write_csv(
            &cx.out.join("tables/path_planning_summary.csv"),
            &mut df,
        )?;
        Ok(())
    }

    /// The log's line and the experiment's results (the real site's when `scenes` has it).
    fn outcome(&self, scenes: &[&str]) -> Outcome {
        let row = |encoder: Backbone, scene: &str| self.index(encoder, scene);
        // Every encoder has its "all" row, pushed by `Summary::of`.
        let all = row(Backbone::Scratch, "all").unwrap_or(0);
        let lite = row(Backbone::EfficientNetLite0, "all").unwrap_or(0);
        println!(
            "[path_planning] {} pairs: median savings {:.1} % (planning on the true map: {:.1} %), median regret {:.1} %; on the pretrained encoder's maps ({} pairs) savings {:.1} %, regret {:.1} %",
            self.pairs[all],
            self.savings[all],
            self.possible[all],
            self.regret[all],
            self.pairs[lite],
            self.savings[lite],
            self.regret[lite],
        );
        let real_of = |encoder| {
            row(encoder, "real")
                .filter(|_| scenes.contains(&"real"))
                .map(|i| RealPaths {
                    regret_pct_median: self.regret[i],
                    savings_pct_median: self.savings[i],
                })
        };
        Outcome::PathPlanning(PathPlanning {
            pairs: self.pairs[all] as usize,
            savings_pct_median: self.savings[all],
            regret_pct_median: self.regret[all],
            true_map_savings_pct_median: self.possible[all],
            real: real_of(Backbone::Scratch),
            lite: Some(PathsOnEncoder {
                pairs: self.pairs[lite] as usize,
                savings_pct_median: self.savings[lite],
                regret_pct_median: self.regret[lite],
                real: real_of(Backbone::EfficientNetLite0),
            }),
        })
    }
}

/// A judged pair and its figure.
type JudgedPair = (PairResult, image::RgbImage);

/// Plans one random pair on the predicted map, judges it on the sample's true map;
/// `None` when the draw is unusable (an endpoint blocked on either map, or no path). Also
/// draws the paths over the sample's image beside their profiles.
fn plan_pair(
    scene: &str,
    image: usize,
    sample: &Sample,
    pred: &EnergyMap,
    robot: &RobotProfile,
    gsd: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Option<JudgedPair>> {
    let truth = &sample.true_energy;
    let (w, h) = (truth.width(), truth.height());
    let blocked = Untraversable {
        nan: true,
        threshold: Some(robot.untraversable_cost),
        policy: BlockedPolicy::Blocked,
    };
    let true_map = CostMap::new(truth, gsd, blocked)?;
    let pred_map = CostMap::from_energy_map(pred, BlockedPolicy::Blocked)?;
    let pick = |rng: &mut ChaCha8Rng| (rng.random_range(0..w), rng.random_range(0..h));
    let (start, goal) = (pick(rng), pick(rng));
    let far = ((start.0 as f64 - goal.0 as f64).hypot(start.1 as f64 - goal.1 as f64))
        >= 0.5 * w.min(h) as f64;
    let ok = |m: &CostMap, p: (usize, usize)| m.traversable(p.0, p.1);
    if !far
        || !ok(&true_map, start)
        || !ok(&true_map, goal)
        || !ok(&pred_map, start)
        || !ok(&pred_map, goal)
    {
        return Ok(None);
    }
    let (Ok(optimal), Ok(shortest), Ok(best)) = (
        pred_map.energy_path(start, goal, Algorithm::AStar),
        pred_map.shortest_path(start, goal),
        true_map.energy_path(start, goal, Algorithm::AStar),
    ) else {
        return Ok(None);
    };
    // Judged on the true map: the robot pays 250 J/m where the prediction was wrong about
    // untraversable ground, as the reference prices it.
    let judge = |p: &GridPath, rng: &mut ChaCha8Rng| -> Result<(f64, f64)> {
        let d = drive(truth, &p.cells, robot, gsd, rng).context("simulated traversal")?;
        Ok((d.length_m, d.energy_j))
    };
    let (ol, oj) = judge(&optimal.path, rng)?;
    let (sl, sj) = judge(&shortest.path, rng)?;
    let (_, bj) = judge(&best.path, rng)?;
    let paths = [&optimal.path, &shortest.path, &best.path];
    let on_paths = paths.iter().flat_map(|p| p.cells.iter());
    let (lo, hi) = on_paths
        .map(|&(x, y)| *truth.get(x, y))
        .filter(|e| e.is_finite() && *e < robot.untraversable_cost)
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), e| {
            (a.min(e), b.max(e))
        });
    let figure = pair_figure(scene, sample, robot, gsd, blocked, paths)?;
    Ok(Some((
        PairResult {
            scene: scene.into(),
            image,
            start,
            goal,
            optimal_length_m: ol,
            optimal_j: oj,
            shortest_length_m: sl,
            shortest_j: sj,
            best_j: bj,
            savings_pct: savings_pct(sj, oj),
            possible_pct: savings_pct(sj, bj),
            regret_pct: regret_pct(bj, oj),
            true_e_spread: f64::from(hi - lo).max(0.0),
        },
        figure,
    )))
}

/// The pair's figure: the `[optimal, shortest, best]` paths over the sample's image, beside
/// the true e along each (untraversable ground priced as the judge prices it, `blocked`
/// otherwise).
fn pair_figure(
    scene: &str,
    sample: &Sample,
    robot: &RobotProfile,
    gsd: f64,
    blocked: Untraversable,
    [optimal, shortest, best]: [&GridPath; 3],
) -> Result<image::RgbImage> {
    let (truth, rgb) = (&sample.true_energy, &sample.scene.rgb);
    let mut img = rgb.clone();
    let paths = [
        (shortest.cells.as_slice(), [255, 255, 255]),
        (best.cells.as_slice(), [0, 200, 255]),
        (optimal.cells.as_slice(), [230, 20, 20]),
    ];
    // Each path outlined in black first, so white and cyan show on light ground too.
    for &(cells, _) in &paths {
        draw_paths(&mut img, &[(cells, [0, 0, 0])], 1);
    }
    draw_paths(&mut img, &paths, 0);
    let img = image::imageops::resize(
        &img,
        img.width() * 2,
        img.height() * 2,
        image::imageops::FilterType::Nearest,
    );
    // The true map priced as the judge prices it, so every path has a profile.
    let priced = CostMap::new(
        truth,
        gsd,
        Untraversable {
            policy: BlockedPolicy::HighCost(robot.untraversable_cost),
            ..blocked
        },
    )?;
    let profile = |p: &GridPath, name: &str| -> Result<Series> {
        Ok(Series {
            name: name.into(),
            points: priced
                .profile(p)?
                .iter()
                .map(|q| (q.distance_m, q.e_j_per_m))
                .collect(),
            markers: false,
        })
    };
    let chart = LineChart {
        title: format!("true e along the paths ({scene})"),
        x_label: "distance from the start (m)".into(),
        y_label: "e (J/m)".into(),
        series: vec![
            profile(optimal, "energy-optimal on the predicted map")?,
            profile(shortest, "shortest")?,
            profile(best, "energy-optimal on the true map")?,
        ],
        reference_lines: vec![],
        log_y: false,
    };
    Ok(side_by_side(
        &[
            titled(&img, "red: on prediction, white: shortest, cyan: on truth")?,
            line_chart(&chart, 720, img.height().max(360))?,
        ],
        8,
    ))
}
