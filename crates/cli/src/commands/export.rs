//! `energymap export nav2`: an energy map as a Nav2 map_server map, and a planned path as a
//! `nav_msgs/msg/Path` in MCAP and as the Nav2 RViz panel's waypoint file.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use energymap_formats::io::OutputSet;
use energymap_formats::table::{f64_column, read_table};
use energymap_geo::{Georef, MemoryCap};
use energymap_ros::nav2::{self, CostScaling, MapFrame, NanMeans};
use serde_json::json;

#[derive(Args)]
pub struct ExportArgs {
    #[command(subcommand)]
    target: Target,
}

#[derive(Subcommand)]
enum Target {
    /// A Nav2 map_server map (<out>.yaml + <out>.pgm, raw mode: cell = round(99 e / top),
    /// 100 untraversable, 255 unknown); with --path also <out>.path.mcap (nav_msgs/Path on
    /// --topic) and <out>.waypoints.yaml (the plan's waypoints).
    Nav2(Nav2Args),
}

#[derive(Args)]
struct Nav2Args {
    /// Energy map (.tif/.tiff or .npy, J/m, NaN untraversable), as `predict` writes.
    #[arg(long)]
    map: PathBuf,
    /// Output prefix: writes <out>.yaml and <out>.pgm (and the path files), all or none.
    #[arg(long)]
    out: PathBuf,
    /// A path CSV from `energymap plan` on this map (x_px, y_px columns); its waypoints CSV
    /// beside it (<stem>.waypoints.csv) gives the waypoint file.
    #[arg(long)]
    path: Option<PathBuf>,
    /// The J/m written as cost 99 (higher costs are clipped to it); default: the map's
    /// largest traversable value.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f32)]
    top_cost: Option<f32>,
    /// Values at or above this (J/m) are untraversable (occupied) too.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f32)]
    threshold: Option<f32>,
    /// What NaN pixels are: untraversable (occupied), as `predict` writes them, or no data
    /// (unknown).
    #[arg(long, value_enum, default_value_t = NanArg::Occupied)]
    nan: NanArg,
    /// Cell size (m) of a map without georeferencing (default 0.1, as `predict` takes a plain
    /// image); a georeferenced map states its own.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    gsd: Option<f64>,
    /// The map frame's name in the path's headers.
    #[arg(long, default_value = "map")]
    frame_id: String,
    /// The path's topic in the MCAP file (Nav2's planner publishes on /plan).
    #[arg(long, default_value = "/plan")]
    topic: String,
    /// The most memory reading the map may take (MiB).
    #[arg(long, default_value_t = 2048, value_parser = clap::value_parser!(u64).range(1..))]
    max_memory_mib: u64,
    /// Print what was written as one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum NanArg {
    Occupied,
    Unknown,
}

pub fn run(a: &ExportArgs, quiet: bool) -> Result<()> {
    match &a.target {
        Target::Nav2(n) => nav2_export(n, quiet),
    }
}

fn nav2_export(a: &Nav2Args, quiet: bool) -> Result<()> {
    let with = |ext: &str| -> PathBuf {
        let mut name = a.out.as_os_str().to_owned();
        name.push(ext);
        PathBuf::from(name)
    };
    let (yaml, pgm) = (with(".yaml"), with(".pgm"));
    let (mcap, waypoints) = (with(".path.mcap"), with(".waypoints.yaml"));
    let mut outputs: Vec<&Path> = vec![&yaml, &pgm];
    if a.path.is_some() {
        outputs.extend([mcap.as_path(), waypoints.as_path()]);
    }
    OutputSet::check(&outputs)?;
    let placed = crate::maps::read(&a.map, MemoryCap::mib(a.max_memory_mib))?;
    let (w, h) = (placed.map.width(), placed.map.height());
    let (gsd, _) = crate::gsd::resolve(a.gsd, placed.georef.as_ref(), &a.map, (w, h))?;
    let frame = map_frame(&a.map, placed.georef.as_ref(), gsd, (w, h))?;
    let scaling = CostScaling {
        top_j_per_m: a.top_cost,
        threshold_j_per_m: a.threshold,
        nan: match a.nan {
            NanArg::Occupied => NanMeans::Occupied,
            NanArg::Unknown => NanMeans::Unknown,
        },
    };
    let image_name = pgm
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let map = nav2::nav2_map(placed.map.as_slice(), &frame, &image_name, &scaling)
        .with_context(|| a.map.display().to_string())?;
    let mut set = OutputSet::new();
    set.add_text(&yaml, &map.yaml)?;
    set.add_bytes(&pgm, &map.pgm)?;
    let mut summary = json!({
        "map_yaml": yaml.display().to_string(),
        "map_pgm": pgm.display().to_string(),
        "width": w,
        "height": h,
        "resolution_m": frame.resolution_m,
        "origin": [frame.origin.0, frame.origin.1, 0.0],
        "top_j_per_m": map.top_j_per_m,
        "j_per_m_per_level": map.j_per_m_per_level,
        "occupied_cells": map.occupied,
        "unknown_cells": map.unknown,
    });
    if let Some(path_csv) = &a.path {
        let cells = path_cells(path_csv, (w, h))?;
        let poses = nav2::poses_along(&centres(&frame, &cells));
        let waypoint_csv = path_csv.with_extension("waypoints.csv");
        let marks = path_cells(&waypoint_csv, (w, h)).with_context(|| {
            format!(
                "the waypoints of {} (written beside it by `energymap plan`)",
                path_csv.display()
            )
        })?;
        let marks = nav2::poses_along(&centres(&frame, &marks));
        set.add_bytes(&mcap, &nav2::path_mcap(&poses, &a.frame_id, &a.topic, 0)?)?;
        set.add_text(&waypoints, &nav2::waypoints_yaml(&marks))?;
        summary["path_mcap"] = json!(mcap.display().to_string());
        summary["waypoints_yaml"] = json!(waypoints.display().to_string());
        summary["poses"] = json!(poses.len());
        summary["waypoints"] = json!(marks.len());
    }
    set.commit()?;
    if a.json {
        println!("{summary}");
    } else if !quiet {
        println!(
            "{w}x{h} cells at {} m, cost = round(99 e / {} J/m), {} occupied, {} unknown",
            frame.resolution_m, map.top_j_per_m, map.occupied, map.unknown
        );
        println!("wrote {} and {}", yaml.display(), pgm.display());
        if a.path.is_some() {
            println!("wrote {} and {}", mcap.display(), waypoints.display());
        }
    }
    Ok(())
}

/// Where the map lies in the Nav2 frame: a north-up georeferenced map at its CRS
/// coordinates (Nav2's map frame x east, y north), a plain one with its lower-left corner at
/// the origin.
fn map_frame(
    path: &Path,
    georef: Option<&Georef>,
    gsd: f64,
    (w, h): (usize, usize),
) -> Result<MapFrame> {
    let Some(g) = georef else {
        return Ok(MapFrame {
            resolution_m: gsd,
            origin: (0.0, 0.0),
            width: w,
            height: h,
        });
    };
    let t = g.transform.0;
    if t[2] != 0.0 || t[4] != 0.0 || t[5] >= 0.0 {
        bail!(
            "{}: the map is rotated or not north-up; Nav2 maps are axis-aligned (warp it \
             north-up first, e.g. with gdalwarp)",
            path.display()
        );
    }
    if ((t[1] + t[5]).abs()) > 1e-9 * t[1].abs() {
        bail!(
            "{}: its pixels are {} x {} map units, not square as a Nav2 map's cells are",
            path.display(),
            t[1],
            -t[5]
        );
    }
    Ok(MapFrame {
        resolution_m: t[1],
        origin: (t[0], t[3] + h as f64 * t[5]),
        width: w,
        height: h,
    })
}

/// The cells (x_px, y_px) of a path or waypoint CSV, each inside the map.
fn path_cells(csv: &Path, (w, h): (usize, usize)) -> Result<Vec<(f64, f64)>> {
    let df = read_table(csv)?;
    let xs = f64_column(&df, "x_px", csv)?;
    let ys = f64_column(&df, "y_px", csv)?;
    if xs.is_empty() {
        bail!("{}: the path has no cells", csv.display());
    }
    for (k, (&x, &y)) in xs.iter().zip(&ys).enumerate() {
        if !(x >= 0.0 && y >= 0.0 && x < w as f64 && y < h as f64) {
            bail!(
                "{}: row {}: cell ({x}, {y}) lies outside the {w}x{h} map; was the path planned \
                 on this map?",
                csv.display(),
                k + 1
            );
        }
    }
    Ok(xs.into_iter().zip(ys).collect())
}

fn centres(frame: &MapFrame, cells: &[(f64, f64)]) -> Vec<(f64, f64)> {
    cells.iter().map(|&(c, r)| frame.centre(c, r)).collect()
}
