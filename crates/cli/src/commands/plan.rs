//! `energymap plan`: energy-optimal vs shortest path on an energy map.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use energymap_formats::io::{OutputSet, read_rgb};
use energymap_geo::geojson::{LineFeature, feature_collection};
use energymap_geo::{Georef, MemoryCap};
use energymap_grid::{EnergyMap, Grid};
use energymap_planner::{
    Algorithm, BlockedPolicy, CostMap, DEFAULT_LABEL_LIMIT, Path, PlanError, PlannedPath,
    Untraversable, savings_pct,
};
use energymap_plot::viz::{colour_map, value_range};
use serde_json::json;

#[derive(Args)]
pub struct PlanArgs {
    /// Energy map: single-band float GeoTIFF/TIFF or .npy, J/m; NaN (or the file's nodata
    /// value) marks untraversable pixels.
    #[arg(long)]
    map: PathBuf,
    /// Start as X,Y: on a georeferenced map, easting,northing in its CRS; otherwise x =
    /// column, y = row in pixels (see --pixels, --metres).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::flags::point)]
    from: (f64, f64),
    /// Goal as X,Y, like --from.
    #[arg(long, allow_hyphen_values = true, value_parser = crate::flags::point)]
    to: (f64, f64),
    /// --from and --to are in metres from the top-left corner (divided by the GSD).
    #[arg(long, conflicts_with = "pixels")]
    metres: bool,
    /// --from and --to are pixels (column, row), even on a georeferenced map.
    #[arg(long)]
    pixels: bool,
    /// Ground sample distance (m/px) of a map without georeferencing (default 0.1, as
    /// `predict` and `ingest` take a plain image); a georeferenced map states its own.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    gsd: Option<f64>,
    /// Waypoints are the fewest path vertices that keep the path within this distance (m) of
    /// the straight legs between them, no leg crossing an untraversable pixel; written to
    /// <out stem>.waypoints.csv (and the GeoJSON).
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true, value_parser = crate::flags::non_negative_f64)]
    waypoint_tolerance: f64,
    /// Values at or above this (J/m) are untraversable too.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f32)]
    threshold: Option<f32>,
    /// How untraversable pixels are treated.
    #[arg(long, value_enum, default_value_t = Blocked::Blocked)]
    untraversable: Blocked,
    /// Cost of untraversable pixels under --untraversable high-cost (J/m).
    #[arg(long, default_value_t = 250.0, allow_negative_numbers = true, value_parser = crate::flags::positive_f32)]
    high_cost: f32,
    /// Energy per 45 degrees of heading change (J); plans over (pixel, heading) states.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::non_negative_f64)]
    turn_cost: Option<f64>,
    /// Energy budget (J): plan the shortest path whose energy stays within it.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    budget: Option<f64>,
    /// Budget method: exact label setting, Lagrangian (LARAC, any size), or auto (exact up to
    /// 256x256, falling back to LARAC when the exact search grows too large).
    #[arg(long, value_enum, default_value_t = BudgetMethod::Auto)]
    budget_method: BudgetMethod,
    /// Search for the energy-optimal path: all three find the same optimal energy;
    /// bidirectional searches from both ends on two cores, the fastest on large maps.
    #[arg(long, value_enum, default_value_t = Search::Bidirectional)]
    algorithm: Search,
    /// Path CSV to write (x_m, y_m are pixel centres; x_map, y_map too on a georeferenced map);
    /// a PNG of both paths, the waypoints CSV and, on a georeferenced map, a GeoJSON of the
    /// paths and waypoints in its CRS are written beside it (all or none).
    #[arg(long)]
    out: PathBuf,
    /// Background image for the PNG (same size as the map); the colour map otherwise.
    #[arg(long)]
    image: Option<PathBuf>,
    /// The most memory reading the map may take (MiB).
    #[arg(long, default_value_t = 2048, value_parser = clap::value_parser!(u64).range(1..))]
    max_memory_mib: u64,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum Blocked {
    Blocked,
    HighCost,
}

#[derive(Clone, Copy, ValueEnum)]
enum BudgetMethod {
    Auto,
    Exact,
    Larac,
}

#[derive(Clone, Copy, ValueEnum)]
enum Search {
    Astar,
    Dijkstra,
    Bidirectional,
}

/// The graph of the map under the flags (NaN blocked, or driven at `--high-cost`), and the
/// map's values back for the picture. A map in the project's convention is an [`EnergyMap`],
/// refused with the pixel at fault when it holds a negative or infinite e; with
/// `--threshold`, a map from another tool that priced walls (perhaps as infinity) is read as
/// it stands, values at or above the threshold untraversable.
fn cost_map(a: &PlanArgs, grid: Grid<f32>, gsd: f64) -> Result<(CostMap, Grid<f32>)> {
    let policy = match a.untraversable {
        Blocked::Blocked => BlockedPolicy::Blocked,
        Blocked::HighCost => BlockedPolicy::HighCost(a.high_cost),
    };
    let context = || a.map.display().to_string();
    Ok(match a.threshold {
        None => {
            let energy_map = EnergyMap::new(grid, gsd).with_context(context)?;
            let map = CostMap::from_energy_map(&energy_map, policy).with_context(context)?;
            (map, energy_map.into_values())
        }
        Some(t) => {
            let untraversable = Untraversable {
                nan: true,
                threshold: Some(t),
                policy,
            };
            let map = CostMap::new(&grid, gsd, untraversable).with_context(context)?;
            (map, grid)
        }
    })
}

/// A number as a person would write it back: 1e30, not thirty-one digits.
fn short(v: f64) -> String {
    if v != 0.0 && !(1e-4..1e7).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

pub fn run(a: &PlanArgs) -> Result<()> {
    let png = crate::outputs::picture_beside(&a.out, "path CSV")?;
    let waypoints_csv = a.out.with_extension("waypoints.csv");
    let geojson = a.out.with_extension("geojson");
    OutputSet::check(&[&a.out, &png, &waypoints_csv, &geojson])?;
    if a.budget.is_some() && a.turn_cost.is_some() {
        bail!("--budget and --turn-cost cannot be combined yet");
    }
    let placed = crate::maps::read(&a.map, MemoryCap::mib(a.max_memory_mib))?;
    let (grid, georef) = (placed.map, placed.georef);
    let (gsd, gsd_source) = crate::gsd::resolve(
        a.gsd,
        georef.as_ref(),
        &a.map,
        (grid.width(), grid.height()),
    )?;
    // Every input is checked before the search, and the search before anything is written.
    let background = a
        .image
        .as_deref()
        .map(|p| background(p, &grid))
        .transpose()?;
    let (map, grid) = cost_map(a, grid, gsd)?;
    let in_map = georef.as_ref().filter(|_| !a.pixels && !a.metres);
    let to_px = |p, flag| to_pixel(a, &map, in_map, gsd, p, flag);
    let (start, goal) = (to_px(a.from, "--from")?, to_px(a.to, "--to")?);
    let algorithm = match a.algorithm {
        Search::Astar => Algorithm::AStar,
        Search::Dijkstra => Algorithm::Dijkstra,
        Search::Bidirectional => Algorithm::Bidirectional,
    };
    // The baseline and the planned path are independent searches: one core each.
    let mut summary = json!({});
    let (shortest, planned) = std::thread::scope(|scope| {
        let shortest = scope.spawn(|| map.shortest_path(start, goal));
        let planned = search(a, &map, (start, goal), algorithm, &mut summary);
        let shortest = shortest
            .join()
            .map_err(|_| anyhow::anyhow!("the shortest-path search panicked"));
        (shortest, planned)
    });
    let (shortest, (planned, turn)) = (shortest??, planned?);
    let (energy, shortest_energy) = match turn {
        Some(turn) => {
            let with_turns = map.evaluate_with_turns(&planned.path, turn)?;
            let short_turns = map.evaluate_with_turns(&shortest.path, turn)?;
            summary["turn_energy_j"] = json!(with_turns.turn_energy_j);
            summary["shortest_turn_energy_j"] = json!(short_turns.turn_energy_j);
            // Both paths are judged with their turns, the cost the search minimised.
            (with_turns.energy_j, short_turns.energy_j)
        }
        None => (planned.stats.energy_j, shortest.stats.energy_j),
    };
    let compared = Compared {
        length_m: planned.stats.length_m,
        energy_j: energy,
        shortest_length_m: shortest.stats.length_m,
        shortest_energy_j: shortest_energy,
        savings_pct: savings_pct(shortest_energy, energy),
    };
    summary["length_m"] = json!(compared.length_m);
    summary["energy_j"] = json!(compared.energy_j);
    summary["shortest_length_m"] = json!(compared.shortest_length_m);
    summary["shortest_energy_j"] = json!(compared.shortest_energy_j);
    summary["savings_pct"] = json!(compared.savings_pct);
    summary["path_csv"] = json!(a.out.display().to_string());
    summary["gsd_m"] = json!(gsd);
    summary["gsd_source"] = json!(gsd_source.name());
    let frame = Frame {
        gsd,
        georef: georef.as_ref(),
    };
    let waypoints: Vec<(usize, usize)> = map
        .waypoints(&planned.path, a.waypoint_tolerance)
        .into_iter()
        .map(|i| planned.path.cells[i])
        .collect();
    summary["waypoints"] = json!(waypoints.len());
    summary["waypoints_csv"] = json!(waypoints_csv.display().to_string());

    let mut outputs = OutputSet::new();
    outputs.add_text(&a.out, &path_csv(&frame, &map, &planned.path)?)?;
    outputs.add_text(&waypoints_csv, &waypoint_csv(&frame, &waypoints))?;
    if let Some(g) = frame.georef {
        let paths = (&planned.path, &shortest.path);
        let fc = geojson_of(a, g, paths, &waypoints, &compared);
        outputs.add_text(&geojson, &format!("{fc:#}\n"))?;
        summary["geojson"] = json!(geojson.display().to_string());
        summary["crs"] = json!(g.crs.name());
    }
    let img = picture(background, &grid, &shortest.path, &planned.path);
    outputs.add_png(&png, &img)?;
    outputs.commit()?;
    summary["picture_png"] = json!(png.display().to_string());
    if a.json {
        println!("{summary}");
    } else {
        print_text(a, &compared, &summary, &png, gsd_source);
    }
    Ok(())
}

/// The planned and the shortest path's figures, as reported: with --turn-cost, each path's
/// energy includes its turns.
struct Compared {
    length_m: f64,
    energy_j: f64,
    shortest_length_m: f64,
    shortest_energy_j: f64,
    savings_pct: f64,
}

/// Both paths and the waypoints in the map's CRS, for GIS tools.
fn geojson_of(
    a: &PlanArgs,
    g: &Georef,
    (planned, shortest): (&Path, &Path),
    waypoints: &[(usize, usize)],
    c: &Compared,
) -> serde_json::Value {
    let centres = |cells: &[(usize, usize)]| -> Vec<(f64, f64)> {
        cells.iter().map(|&(x, y)| g.centre_of(x, y)).collect()
    };
    let (planned_xy, shortest_xy, waypoint_xy) = (
        centres(&planned.cells),
        centres(&shortest.cells),
        centres(waypoints),
    );
    feature_collection(
        &g.crs,
        &[
            LineFeature {
                name: "energy-optimal",
                points: &planned_xy,
                properties: json!({
                    "length_m": c.length_m,
                    "energy_j": c.energy_j,
                    "savings_pct": c.savings_pct,
                }),
            },
            LineFeature {
                name: "shortest",
                points: &shortest_xy,
                properties: json!({
                    "length_m": c.shortest_length_m,
                    "energy_j": c.shortest_energy_j,
                }),
            },
        ],
        &[LineFeature {
            name: "waypoints",
            points: &waypoint_xy,
            properties: json!({ "tolerance_m": a.waypoint_tolerance }),
        }],
    )
}

/// The summary for a person: both paths, the budget's method and gap when one was given,
/// and what was written.
fn print_text(
    a: &PlanArgs,
    c: &Compared,
    summary: &serde_json::Value,
    png: &std::path::Path,
    gsd_source: crate::gsd::Source,
) {
    let label = if a.budget.is_some() {
        "within budget: "
    } else {
        "energy-optimal:"
    };
    let turns = if a.turn_cost.is_some() {
        " (with turns)"
    } else {
        ""
    };
    println!(
        "{label} {:.2} m, {:.1} J{turns}\nshortest:       {:.2} m, {:.1} J{turns}\nsavings:        {:.1} % energy",
        c.length_m, c.energy_j, c.shortest_length_m, c.shortest_energy_j, c.savings_pct,
    );
    if let Some(gap) = summary.get("optimality_gap").and_then(|g| g.as_f64()) {
        println!(
            "budget:         {} J ({}, gap {:.2} %)",
            a.budget.unwrap_or(0.0),
            summary["budget_method"].as_str().unwrap_or(""),
            100.0 * gap
        );
    }
    println!(
        "wrote {} and {}{}",
        a.out.display(),
        png.display(),
        crate::gsd::note(gsd_source)
    );
}

/// Where path cells lie: metres from the top-left corner, and map coordinates when placed.
struct Frame<'a> {
    gsd: f64,
    georef: Option<&'a Georef>,
}

impl Frame<'_> {
    fn header(&self) -> &'static str {
        if self.georef.is_some() {
            ",x_map,y_map"
        } else {
            ""
        }
    }

    /// `x_px,y_px,x_m,y_m[,x_map,y_map]` of a cell's centre.
    fn columns(&self, (x, y): (usize, usize)) -> String {
        let mut s = format!(
            "{x},{y},{},{}",
            (x as f64 + 0.5) * self.gsd,
            (y as f64 + 0.5) * self.gsd
        );
        if let Some(g) = self.georef {
            let (mx, my) = g.centre_of(x, y);
            let _ = write!(s, ",{mx:.3},{my:.3}");
        }
        s
    }
}

fn path_csv(frame: &Frame, map: &CostMap, path: &Path) -> Result<String> {
    let mut csv = format!(
        "x_px,y_px,x_m,y_m{},e_j_per_m,cumulative_j\n",
        frame.header()
    );
    for (&cell, p) in path.cells.iter().zip(map.profile(path)?) {
        let _ = writeln!(
            csv,
            "{},{},{}",
            frame.columns(cell),
            p.e_j_per_m,
            p.cumulative_j
        );
    }
    Ok(csv)
}

fn waypoint_csv(frame: &Frame, waypoints: &[(usize, usize)]) -> String {
    let mut csv = format!("index,x_px,y_px,x_m,y_m{}\n", frame.header());
    for (i, &cell) in waypoints.iter().enumerate() {
        let _ = writeln!(csv, "{i},{}", frame.columns(cell));
    }
    csv
}

/// The `--image` the paths are drawn over; it must have the map's size.
fn background(p: &std::path::Path, grid: &Grid<f32>) -> Result<image::RgbImage> {
    let img = read_rgb(p)?;
    if (img.width() as usize, img.height() as usize) != (grid.width(), grid.height()) {
        bail!(
            "--image {}: image is {}x{} but the map is {}x{}",
            p.display(),
            img.width(),
            img.height(),
            grid.width(),
            grid.height()
        );
    }
    Ok(img)
}

/// Both paths over the colour map (or the given image): shortest in white, energy-optimal in
/// red.
fn picture(
    background: Option<image::RgbImage>,
    grid: &Grid<f32>,
    shortest: &Path,
    planned: &Path,
) -> image::RgbImage {
    let mut img = match background {
        Some(img) => img,
        None => {
            let (lo, hi) = value_range(grid.as_slice().iter().copied()).unwrap_or((0.0, 1.0));
            colour_map(grid, lo, hi)
        }
    };
    let radius = grid.width().max(grid.height()) / 400;
    let paths = [
        (shortest.cells.as_slice(), [255, 255, 255]),
        (planned.cells.as_slice(), [230, 30, 30]),
    ];
    energymap_pipeline::draw_paths(&mut img, &paths, radius);
    img
}

/// The pixel of an endpoint flag's coordinates: map coordinates on a placed map (unless
/// --pixels or --metres), else pixels or metres from the top-left corner.
fn to_pixel(
    a: &PlanArgs,
    map: &CostMap,
    in_map: Option<&Georef>,
    gsd: f64,
    p: (f64, f64),
    flag: &str,
) -> Result<(usize, usize)> {
    let (w, h) = (map.width() as f64, map.height() as f64);
    if let Some(g) = in_map {
        return g
            .pixel_of(p.0, p.1, map.width(), map.height())
            .ok_or_else(|| {
                let (x0, y0, x1, y1) = g.extent(map.width(), map.height());
                anyhow::anyhow!(
                    "{flag} {},{} is outside the map, which spans {x0:.2}..{x1:.2} by \
                 {y0:.2}..{y1:.2} in {}; for pixel coordinates add --pixels",
                    short(p.0),
                    short(p.1),
                    g.crs.name()
                )
            });
    }
    let k = if a.metres { 1.0 / gsd } else { 1.0 };
    let (x, y) = (p.0 * k, p.1 * k);
    if !(x.is_finite() && y.is_finite() && (0.0..w).contains(&x) && (0.0..h).contains(&y)) {
        let unit = if a.metres { " m" } else { "" };
        bail!(
            "{flag} {},{}{unit} is outside the {}x{} px map{}",
            short(p.0),
            short(p.1),
            map.width(),
            map.height(),
            if a.metres {
                format!(" ({:.1} x {:.1} m at {} m/px)", w * gsd, h * gsd, gsd)
            } else {
                String::new()
            }
        );
    }
    Ok((x.floor() as usize, y.floor() as usize))
}

/// The planned path by the flags' method (within a budget, with turns, or energy-optimal),
/// its method's numbers added to `summary`; with turns, the turn cost, by which both paths
/// are then judged.
fn search(
    a: &PlanArgs,
    map: &CostMap,
    (start, goal): ((usize, usize), (usize, usize)),
    algorithm: Algorithm,
    summary: &mut serde_json::Value,
) -> Result<(PlannedPath, Option<f64>)> {
    Ok(match (a.budget, a.turn_cost) {
        (Some(budget), _) => {
            let exact = match a.budget_method {
                BudgetMethod::Exact => true,
                BudgetMethod::Larac => false,
                BudgetMethod::Auto => map.width() * map.height() <= 256 * 256,
            };
            let auto = matches!(a.budget_method, BudgetMethod::Auto);
            let (b, method) = if exact {
                match map.shortest_within_budget_exact(start, goal, budget, DEFAULT_LABEL_LIMIT) {
                    // Auto falls back to the Lagrangian method when the exact search grows too large.
                    Err(PlanError::LabelLimit { .. }) if auto => (
                        map.shortest_within_budget_larac(start, goal, budget)?,
                        "larac",
                    ),
                    other => (other?, "exact"),
                }
            } else {
                (
                    map.shortest_within_budget_larac(start, goal, budget)?,
                    "larac",
                )
            };
            summary["budget_j"] = json!(budget);
            summary["budget_method"] = json!(method);
            summary["lower_bound_m"] = json!(b.lower_bound_m);
            summary["optimality_gap"] = json!(b.gap);
            (b.planned, None)
        }
        (None, Some(turn)) => {
            summary["turn_cost_j"] = json!(turn);
            (map.energy_path_with_turns(start, goal, turn)?, Some(turn))
        }
        (None, None) => (map.energy_path(start, goal, algorithm)?, None),
    })
}
