//! `energymap suggest`: the next transects to drive and the route that drives them, chosen to
//! remove the most expected map error per metre (or joule) within the battery's budget.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use energymap_data::Measurements;
use energymap_formats::MeasurementsCsv;
use energymap_formats::io::OutputSet;
use energymap_geo::geojson::{LineFeature, feature_collection};
use energymap_geo::{Georef, MemoryCap, Orthophoto};
use energymap_grid::Grid;
use energymap_model::{TileOptions, UncertainRows};
use energymap_pipeline::{MapPredictor, UNetPredictor};
use energymap_suggest::{
    Belief, Budget, Per, Rule, SuggestOptions, Suggestion, colour_groups, suggest,
};
use serde_json::json;

use crate::args::CommonArgs;

#[derive(Args)]
pub struct SuggestArgs {
    /// The orthophoto (GeoTIFF, TIFF, PNG, JPEG): predicted from with --model, and the
    /// picture's background.
    #[arg(long)]
    image: PathBuf,
    /// Measurements so far (x_px,y_px,e_j_per_m), as `energymap ingest` writes: the map is
    /// predicted from them, and ground already measured is not proposed again.
    #[arg(long)]
    measurements: PathBuf,
    /// Checkpoint: the map and its uncertainty are predicted here (8 views per tile;
    /// calibrated intervals when the checkpoint was, by `energymap calibrate`).
    #[arg(long, required_unless_present = "prediction")]
    model: Option<PathBuf>,
    /// Instead of --model: a map `predict --uncertainty` wrote from these measurements, with
    /// its <stem>.e90 and <stem>.untraversable files beside it.
    #[arg(long, conflicts_with = "model")]
    prediction: Option<PathBuf>,
    /// Where the robot stands, X,Y: easting,northing in the orthophoto's CRS when it is
    /// georeferenced (unless --pixels), else column,row in pixels.
    #[arg(long, allow_hyphen_values = true, value_parser = crate::flags::point)]
    from: (f64, f64),
    /// --from is in pixels (column, row), even on a georeferenced orthophoto.
    #[arg(long)]
    pixels: bool,
    /// The budget in metres driven (travel and transects; no return).
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64, required_unless_present = "budget_j", conflicts_with = "budget_j")]
    budget_m: Option<f64>,
    /// The budget in joules, priced on the predicted map.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    budget_j: Option<f64>,
    /// Transects to propose at most (1 to 64).
    #[arg(long, default_value_t = 4, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=64))]
    count: usize,
    /// gain: the expected error removed over the transect and its neighbourhood per metre
    /// (or joule, --per) driven to and along it, greedy with a look-ahead; max-uncertainty:
    /// the transects of largest summed uncertainty, travel ignored; random: the reference's
    /// blind draw, on ground the map calls traversable.
    #[arg(long, value_enum, default_value_t = RuleArg::Gain)]
    rule: RuleArg,
    /// What --rule gain divides by.
    #[arg(long, value_enum, default_value_t = PerArg::Metre)]
    per: PerArg,
    /// --rule gain weighs each of this many best next transects with the best one after it
    /// (0: plain greedy).
    #[arg(long, default_value_t = 8, allow_negative_numbers = true, value_parser = crate::flags::int_in(0..=256))]
    lookahead: usize,
    /// Transect lengths to consider (px), comma-separated; the reference drives 60 to 120.
    #[arg(long, value_delimiter = ',', default_value = "60,90,120", value_parser = crate::flags::int_in(1..=100_000))]
    lengths: Vec<usize>,
    /// Candidate transects start every this many pixels.
    #[arg(long, default_value_t = 4, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=1024))]
    stride: usize,
    /// How far (px) a transect informs the map around it: half the side of the square whose
    /// expected error it halves.
    #[arg(long, default_value_t = 16, allow_negative_numbers = true, value_parser = crate::flags::int_in(0..=4096))]
    reach: usize,
    /// Colour clusters standing for the terrain classes (k-means of colour and predicted e):
    /// a transect on a class nobody measured informs all of it, so --rule gain spreads the
    /// transects over the classes. 0: the neighbourhood alone.
    #[arg(long, default_value_t = 8, allow_negative_numbers = true, value_parser = crate::flags::int_in(0..=256))]
    groups: usize,
    /// Ground sample distance (m/px) of a plain image (default 0.1); a georeferenced image
    /// states its own.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    gsd: Option<f64>,
    /// The most memory one decoding may take (MiB).
    #[arg(long, default_value_t = 2048, value_parser = clap::value_parser!(u64).range(1..))]
    max_memory_mib: u64,
    /// Transects CSV to write, in driving order (pixel frame; map coordinates too on a
    /// georeferenced orthophoto). Beside it: <stem>.route.csv (every cell driven),
    /// <stem>.png (the plan over the orthophoto) and, when georeferenced, <stem>.geojson
    /// (transects, route and waypoints in the orthophoto's CRS); all or none.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    common: CommonArgs,
}

#[derive(Clone, Copy, ValueEnum)]
enum RuleArg {
    Gain,
    MaxUncertainty,
    Random,
}

#[derive(Clone, Copy, ValueEnum)]
enum PerArg {
    Metre,
    Joule,
}

/// The files one suggestion writes.
struct Outputs {
    csv: PathBuf,
    route: PathBuf,
    png: PathBuf,
    geojson: PathBuf,
}

pub fn run(a: &SuggestArgs, quiet: bool) -> Result<()> {
    let outputs = Outputs {
        csv: a.out.clone(),
        route: a.out.with_extension("route.csv"),
        png: crate::outputs::picture_beside(&a.out, "transects CSV")?,
        geojson: a.out.with_extension("geojson"),
    };
    OutputSet::check(&[&outputs.csv, &outputs.route, &outputs.png, &outputs.geojson])?;
    let cap = MemoryCap::mib(a.max_memory_mib);
    let mut ortho = Orthophoto::open(&a.image, cap)?;
    let (w, h) = ortho.size();
    let georef = ortho.georef().cloned();
    let (gsd, _) = crate::gsd::resolve(a.gsd, georef.as_ref(), &a.image, (w, h))?;
    let measurements = Measurements::read_csv(&a.measurements, w, h)?;
    if measurements.is_empty() {
        bail!(
            "{}: no measurements; the map to improve is predicted from at least one",
            a.measurements.display()
        );
    }
    let start = start_pixel(a, georef.as_ref(), (w, h))?;
    let belief = match &a.prediction {
        Some(map) => read_prediction(map, (w, h), cap)?,
        None => predict(a, &mut ortho, &measurements, gsd, quiet)?,
    };
    let measured = measurements.mask();
    let (energy, transect_ok) = belief.drivable(&measured);
    let background = ortho.window(0, 0, w, h)?;
    let groups = (a.groups > 0).then(|| {
        let rgb = Grid::from_fn(w, h, |x, y| background.get_pixel(x as u32, y as u32).0);
        colour_groups(&rgb, &belief.map, a.groups, a.common.seed)
    });
    let b = Belief {
        energy: &energy,
        transect_ok: &transect_ok,
        expected_error: &belief.half_width,
        gsd_m: gsd,
        groups: groups.as_ref(),
    };
    let options = SuggestOptions {
        count: a.count,
        lengths: a.lengths.clone(),
        stride_px: a.stride,
        reach_px: a.reach,
        rule: match a.rule {
            RuleArg::Gain => Rule::Gain {
                per: match a.per {
                    PerArg::Metre => Per::Metre,
                    PerArg::Joule => Per::Joule,
                },
                lookahead: a.lookahead,
            },
            RuleArg::MaxUncertainty => Rule::MaxUncertainty,
            RuleArg::Random => Rule::Random {
                seed: a.common.seed,
            },
        },
        ..SuggestOptions::default()
    };
    let budget = match (a.budget_m, a.budget_j) {
        (Some(m), _) => Budget::Metres(m),
        (None, Some(j)) => Budget::Joules(j),
        (None, None) => bail!("give the budget: --budget-m or --budget-j"),
    };
    let plan = suggest(&b, &measured, start, budget, &options)
        .with_context(|| format!("suggesting from {} px", fmt_px(start)))?;
    let frame = Frame {
        gsd,
        georef: georef.as_ref(),
    };
    let mut set = OutputSet::new();
    set.add_text(&outputs.csv, &transects_csv(&frame, &plan))?;
    set.add_text(&outputs.route, &route_csv(&frame, &plan))?;
    set.add_png(
        &outputs.png,
        &picture(background, &measurements, start, &plan),
    )?;
    if let Some(g) = frame.georef {
        let fc = geojson_of(g, start, &plan);
        set.add_text(&outputs.geojson, &format!("{fc:#}\n"))?;
    }
    set.commit()?;
    report(a, &outputs, &plan, belief.calibrated, georef.is_some());
    Ok(())
}

/// The map, its uncertainty and its traversability, as the suggestion reads them.
struct Predicted {
    /// e (J/m), NaN where untraversable.
    map: Grid<f32>,
    /// Half-width of the 90 % interval of e (J/m).
    half_width: Grid<f32>,
    /// Probability of being untraversable.
    untraversable: Grid<f32>,
    /// Whether the network's checkpoint was calibrated; `None` for a prediction read from
    /// files, which does not say.
    calibrated: Option<bool>,
}

impl Predicted {
    /// The energy the robot drives on (NaN where it cannot: ground the map leaves unpriced or
    /// calls untraversable, unless the robot measured it there) and where a transect may
    /// lie: ground the map prices and calls traversable.
    fn drivable(&self, measured: &Grid<bool>) -> (Grid<f32>, Grid<bool>) {
        let (w, h) = (self.map.width(), self.map.height());
        let called = |x, y| self.map.get(x, y).is_finite() && *self.untraversable.get(x, y) < 0.5;
        let driven = |x, y| called(x, y) || (*measured.get(x, y) && self.map.get(x, y).is_finite());
        let energy = Grid::from_fn(w, h, |x, y| {
            if driven(x, y) {
                *self.map.get(x, y)
            } else {
                f32::NAN
            }
        });
        (energy, Grid::from_fn(w, h, called))
    }
}

/// The network's map and uncertainty of the orthophoto, streamed tile row by tile row.
fn predict(
    a: &SuggestArgs,
    ortho: &mut Orthophoto,
    measurements: &Measurements,
    gsd: f64,
    quiet: bool,
) -> Result<Predicted> {
    let model = a
        .model
        .as_deref()
        .context("--model or --prediction is needed")?;
    let device = energymap_model::device(&a.common.device)?;
    let mut unet = UNetPredictor::load(model, &device, f32::NAN)?;
    unet.tiles = TileOptions {
        untraversable_cost: f32::NAN,
        ..TileOptions::default()
    };
    let (w, h) = ortho.size();
    let bar = energymap_pipeline::Bar::new(0, "tiles", quiet);
    let read = Box::new(|x0, y0, w, h| Ok(ortho.window(x0, y0, w, h)?));
    let progress = Box::new(|done: usize, _| bar.set(done as u64, String::new));
    let mut streamed = unet.stream_uncertain_from((w, h), measurements, gsd, 0, read, progress)?;
    bar.set_length(streamed.work as u64);
    let (mut map, mut half, mut p) = (
        vec![0.0f32; w * h],
        vec![0.0f32; w * h],
        vec![0.0f32; w * h],
    );
    let mut y0 = 0;
    while y0 < h {
        let rows = y0 * w..(y0 + 256).min(h) * w;
        let u = UncertainRows {
            spread: &mut half[rows.clone()],
            untraversable: &mut p[rows.clone()],
        };
        (streamed.fill)(y0, &mut map[rows], Some(u))?;
        y0 = (y0 + 256).min(h);
    }
    drop(streamed);
    bar.finish();
    let calibration = unet.calibration().cloned();
    crate::maps::calibrate_rows(calibration.as_ref(), &mut half, &mut p);
    let grid = |v| Grid::from_vec(w, h, v).context("one value per pixel");
    Ok(Predicted {
        map: grid(map)?,
        half_width: grid(half)?,
        untraversable: grid(p)?,
        calibrated: Some(calibration.is_some()),
    })
}

/// A map `predict --uncertainty` wrote, with its half-widths and probabilities beside it.
fn read_prediction(path: &Path, (w, h): (usize, usize), cap: MemoryCap) -> Result<Predicted> {
    let unc = crate::maps::UncertaintyOut::named(path);
    let read = |p: &Path, what: &str| -> Result<Grid<f32>> {
        if !p.is_file() {
            bail!(
                "{}: no {what} beside --prediction {}; write the map with `energymap predict --uncertainty`",
                p.display(),
                path.display()
            );
        }
        let g = crate::maps::read(p, cap)?.map;
        if (g.width(), g.height()) != (w, h) {
            bail!(
                "{}: {}x{} px, but the orthophoto is {w}x{h}",
                p.display(),
                g.width(),
                g.height()
            );
        }
        Ok(g)
    };
    let map = read(path, "map")?;
    let half_width = read(&unc.half_width, "90 % half-width map (.e90)")?;
    let untraversable = read(&unc.untraversable, "untraversable probability map")?;
    if let Some((x, y, _)) = half_width.iter_xy().find(|(_, _, v)| v.is_nan()) {
        bail!("{}: NaN at pixel ({x}, {y})", unc.half_width.display());
    }
    Ok(Predicted {
        map,
        half_width,
        untraversable,
        calibrated: None,
    })
}

/// The start pixel: map coordinates on a georeferenced orthophoto (unless --pixels).
fn start_pixel(
    a: &SuggestArgs,
    georef: Option<&Georef>,
    (w, h): (usize, usize),
) -> Result<(usize, usize)> {
    let (x, y) = a.from;
    if let Some(g) = georef.filter(|_| !a.pixels) {
        return g.pixel_of(x, y, w, h).ok_or_else(|| {
            let (x0, y0, x1, y1) = g.extent(w, h);
            anyhow::anyhow!(
                "--from {x},{y} is outside the orthophoto, which spans {x0:.2}..{x1:.2} by \
                 {y0:.2}..{y1:.2} in {}; for pixel coordinates add --pixels",
                g.crs.name()
            )
        });
    }
    if !(x.is_finite()
        && y.is_finite()
        && (0.0..w as f64).contains(&x)
        && (0.0..h as f64).contains(&y))
    {
        bail!("--from {x},{y} is outside the {w}x{h} px orthophoto");
    }
    Ok((x.floor() as usize, y.floor() as usize))
}

/// Where cells lie: metres from the top-left corner, and map coordinates when placed.
struct Frame<'a> {
    gsd: f64,
    georef: Option<&'a Georef>,
}

impl Frame<'_> {
    fn map_xy(&self, (x, y): (usize, usize)) -> Option<(f64, f64)> {
        self.georef.map(|g| g.centre_of(x, y))
    }
}

/// One row per transect, in driving order: where it starts and ends as driven, and what
/// reaching and driving it costs.
fn transects_csv(frame: &Frame, plan: &Suggestion) -> String {
    let placed = frame.georef.is_some();
    let mut csv = String::from(
        "order,orientation,x0_px,y0_px,x1_px,y1_px,length_px,transect_m,transect_j,travel_m,travel_j,expected_error_removed_pct",
    );
    csv.push_str(if placed {
        ",x0_map,y0_map,x1_map,y1_map\n"
    } else {
        "\n"
    });
    let total = plan.expected_error_before.max(f64::MIN_POSITIVE);
    for leg in &plan.legs {
        let driven = leg.driven();
        let (a, b) = (driven[0], driven[driven.len() - 1]);
        let _ = write!(
            csv,
            "{},{},{},{},{},{},{},{:.3},{:.1},{:.3},{:.1},{:.3}",
            leg.order + 1,
            match leg.transect.orientation {
                energymap_data::Orientation::Horizontal => "horizontal",
                energymap_data::Orientation::Vertical => "vertical",
            },
            a.0,
            a.1,
            b.0,
            b.1,
            leg.transect.length,
            leg.transect_m,
            leg.transect_j,
            leg.travel_m,
            leg.travel_j,
            100.0 * leg.gain / total
        );
        if let (Some(p), Some(q)) = (frame.map_xy(a), frame.map_xy(b)) {
            let _ = write!(csv, ",{:.3},{:.3},{:.3},{:.3}", p.0, p.1, q.0, q.1);
        }
        csv.push('\n');
    }
    csv
}

/// Every cell of the route in order, marked as travel or as a transect.
fn route_csv(frame: &Frame, plan: &Suggestion) -> String {
    let mut csv = String::from("index,leg,driving,x_px,y_px,x_m,y_m");
    csv.push_str(if frame.georef.is_some() {
        ",x_map,y_map\n"
    } else {
        "\n"
    });
    let mut index = 0;
    for leg in &plan.legs {
        let driven = leg.driven();
        let approach = &leg.approach[..leg.approach.len().saturating_sub(1)];
        let cells = approach
            .iter()
            .map(|&c| (c, "travel"))
            .chain(driven.iter().map(|&c| (c, "transect")));
        for ((x, y), kind) in cells {
            let (xm, ym) = ((x as f64 + 0.5) * frame.gsd, (y as f64 + 0.5) * frame.gsd);
            let _ = write!(
                csv,
                "{index},{},{kind},{x},{y},{xm:.3},{ym:.3}",
                leg.order + 1
            );
            if let Some((mx, my)) = frame.map_xy((x, y)) {
                let _ = write!(csv, ",{mx:.3},{my:.3}");
            }
            csv.push('\n');
            index += 1;
        }
    }
    csv
}

/// The transects, the whole route and the waypoints (each transect's entry and exit, in
/// order) in the orthophoto's CRS.
fn geojson_of(g: &Georef, start: (usize, usize), plan: &Suggestion) -> serde_json::Value {
    let centres = |cells: &[(usize, usize)]| -> Vec<(f64, f64)> {
        cells.iter().map(|&(x, y)| g.centre_of(x, y)).collect()
    };
    let transects: Vec<(Vec<(f64, f64)>, &energymap_suggest::Leg)> = plan
        .legs
        .iter()
        .map(|l| {
            let d = l.driven();
            (centres(&[d[0], d[d.len() - 1]]), l)
        })
        .collect();
    let names: Vec<String> = transects
        .iter()
        .map(|(_, l)| format!("transect {}", l.order + 1))
        .collect();
    let route = centres(&plan.route());
    let mut waypoints = vec![start];
    for l in &plan.legs {
        let d = l.driven();
        waypoints.extend([d[0], d[d.len() - 1]]);
    }
    let waypoints = centres(&waypoints);
    let mut lines: Vec<LineFeature> = transects
        .iter()
        .zip(&names)
        .map(|((points, l), name)| LineFeature {
            name,
            points,
            properties: json!({
                "order": l.order + 1,
                "length_m": l.transect_m,
                "energy_j": l.transect_j,
                "travel_m": l.travel_m,
                "travel_j": l.travel_j,
            }),
        })
        .collect();
    lines.push(LineFeature {
        name: "route",
        points: &route,
        properties: json!({ "length_m": plan.metres, "energy_j": plan.joules }),
    });
    feature_collection(
        &g.crs,
        &lines,
        &[LineFeature {
            name: "waypoints",
            points: &waypoints,
            properties: json!({ "order": "start, then each transect's entry and exit" }),
        }],
    )
}

/// The plan over the orthophoto: measurements so far in blue, travel in white, the proposed
/// transects in red, the start in yellow.
fn picture(
    mut img: image::RgbImage,
    measurements: &Measurements,
    start: (usize, usize),
    plan: &Suggestion,
) -> image::RgbImage {
    let radius = (img.width().max(img.height()) / 400) as usize;
    let measured: Vec<(usize, usize)> = measurements.points().iter().map(|m| (m.x, m.y)).collect();
    let travel: Vec<(usize, usize)> = plan
        .legs
        .iter()
        .flat_map(|l| l.approach.iter().copied())
        .collect();
    let transects: Vec<(usize, usize)> = plan.legs.iter().flat_map(|l| l.driven()).collect();
    energymap_pipeline::draw_paths(
        &mut img,
        &[
            (measured.as_slice(), [40, 90, 255]),
            (travel.as_slice(), [255, 255, 255]),
            (transects.as_slice(), [230, 30, 30]),
            (&[start][..], [255, 220, 0]),
        ],
        radius,
    );
    energymap_pipeline::draw_paths(&mut img, &[(&[start][..], [255, 220, 0])], radius + 3);
    img
}

fn fmt_px((x, y): (usize, usize)) -> String {
    format!("({x}, {y})")
}

fn report(a: &SuggestArgs, o: &Outputs, plan: &Suggestion, calibrated: Option<bool>, placed: bool) {
    let removed = 100.0 * (plan.expected_error_before - plan.expected_error_after)
        / plan.expected_error_before.max(f64::MIN_POSITIVE);
    if a.common.json {
        println!(
            "{}",
            json!({
                "transects": plan.legs.len(),
                "metres": plan.metres,
                "joules": plan.joules,
                "expected_error_removed_pct": removed,
                "calibrated": calibrated,
                "csv": o.csv.display().to_string(),
                "route_csv": o.route.display().to_string(),
                "png": o.png.display().to_string(),
                "geojson": placed.then(|| o.geojson.display().to_string()),
                "legs": plan.legs.iter().map(|l| {
                    let d = l.driven();
                    json!({
                        "order": l.order + 1, "from_px": d[0], "to_px": d[d.len() - 1],
                        "length_px": l.transect.length, "travel_m": l.travel_m,
                        "transect_m": l.transect_m, "travel_j": l.travel_j, "transect_j": l.transect_j,
                    })
                }).collect::<Vec<_>>(),
            })
        );
        return;
    }
    println!(
        "{} transects, {:.1} m and {:.0} J driven in all; they remove {:.1} % of the map's expected error{}",
        plan.legs.len(),
        plan.metres,
        plan.joules,
        removed,
        if calibrated == Some(false) {
            " (uncertainty not calibrated: see `energymap calibrate`)"
        } else {
            ""
        }
    );
    for l in &plan.legs {
        let d = l.driven();
        println!(
            "  {}. drive {:.1} m to {}, then {:.1} m to {}",
            l.order + 1,
            l.travel_m,
            fmt_px(d[0]),
            l.transect_m,
            fmt_px(d[d.len() - 1])
        );
    }
    let geo = if placed {
        format!(", {}", o.geojson.display())
    } else {
        String::new()
    };
    println!(
        "wrote {}, {}, {}{geo}",
        o.csv.display(),
        o.route.display(),
        o.png.display()
    );
}
