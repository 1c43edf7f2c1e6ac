//! `energymap ingest`: telemetry logs, or a ROS 2 recording, turned into a measurements CSV
//! for an image, with a picture of them over it.

use std::path::{Path, PathBuf};

use anyhow::Context;
use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use energymap_data::LogSample;
use energymap_data::Measurements;
use energymap_formats::io::OutputSet;
use energymap_formats::telemetry::StreamedDrive;
use energymap_formats::telemetry::{
    CurrentSign, IngestReport, PositionUnit, Telemetry, TelemetryColumns, TelemetryConfig,
};
use energymap_formats::{MeasurementsCsv, TimeUnit};
use energymap_geo::Georef;
use energymap_plot::viz::{overlay_measurements, value_range};
use energymap_ros::{DriveTopics, PoseUnits, Recording, choose_drive, read_drive};
use serde_json::{Value, json};

use crate::outputs::{path_json, picture_beside};

#[derive(Args)]
#[command(group(clap::ArgGroup::new("log").required(true).args(["telemetry", "bag"])))]
pub struct IngestArgs {
    /// Telemetry log, CSV or Parquet: one continuous drive. Repeat for several drives (each
    /// its own log, so no segment joins the end of one to the start of the next).
    #[arg(long, num_args = 1..)]
    telemetry: Vec<PathBuf>,
    /// A ROS 2 recording instead: a rosbag2 folder, or one .mcap or .db3 file. Times are the
    /// messages' header stamps (when the sensor measured), not the bag's receive times.
    #[arg(long, conflicts_with = "telemetry")]
    pub bag: Option<PathBuf>,
    /// The sensor_msgs/BatteryState topic, where the recording has several.
    #[arg(long, requires = "bag")]
    pub power_topic: Option<String>,
    /// The position topic (Odometry, PoseStamped, PoseWithCovarianceStamped or NavSatFix),
    /// where the recording has several.
    #[arg(long, requires = "bag")]
    pub pose_topic: Option<String>,
    /// The image the measurements belong to (GeoTIFF, TIFF, PNG, JPEG; a world file and .prj
    /// beside it place it too).
    #[arg(long)]
    image: PathBuf,
    /// Ground sample distance of a plain image (m/px; default 0.1); a georeferenced image
    /// states its own.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    gsd: Option<f64>,
    /// The logged positions: metres or pixels in the image frame (x right, y down, origin
    /// top-left); map: easting, northing in the georeferenced image's CRS; lonlat: WGS84
    /// degrees, x longitude and y latitude, projected into that CRS.
    #[arg(long, value_enum, default_value_t = Units::Metres)]
    pub units: Units,
    /// The sign of the logged current while the motors draw power (many battery managers log
    /// discharge as negative). Default: draw-positive for logs, draw-negative for bags, as
    /// sensor_msgs/BatteryState defines it.
    #[arg(long, value_enum)]
    current_sign: Option<CurrentSignArg>,
    /// The most memory decoding the image may take (MiB).
    #[arg(long, default_value_t = 2048, value_parser = clap::value_parser!(u64).range(1..))]
    max_memory_mib: u64,
    /// Unit of the time column; a log whose samples then lie implausibly far apart (more
    /// than a minute) or close (under 10 us) is refused as having the wrong unit.
    #[arg(long, value_enum, default_value_t = TimeUnitArg::S, conflicts_with = "bag")]
    time_unit: TimeUnitArg,
    /// Measurements CSV to write; a PNG with the same stem is written beside it (both or
    /// neither).
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value = "time", conflicts_with = "bag")]
    time_col: String,
    #[arg(long, default_value = "x", conflicts_with = "bag")]
    x_col: String,
    #[arg(long, default_value = "y", conflicts_with = "bag")]
    y_col: String,
    #[arg(long, default_value = "voltage", conflicts_with = "bag")]
    voltage_col: String,
    #[arg(long, default_value = "current", conflicts_with = "bag")]
    current_col: String,
    /// Drop segments where the robot did not move instead of failing on them.
    #[arg(long)]
    allow_stationary: bool,
    /// Print the ingestion report as one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Units {
    Metres,
    Pixels,
    Map,
    Lonlat,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum CurrentSignArg {
    DrawPositive,
    DrawNegative,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum TimeUnitArg {
    S,
    Ms,
    Us,
    Ns,
}

pub fn run(a: &IngestArgs) -> Result<()> {
    let png = picture_beside(&a.out, "measurements CSV")?;
    let cap = energymap_geo::MemoryCap::mib(a.max_memory_mib);
    let mut ortho = energymap_geo::Orthophoto::open(&a.image, cap)?;
    let (w, h) = ortho.size();
    let georef = ortho.georef().cloned();
    if in_crs(a.units) && georef.is_none() {
        bail!(
            "--units {}: {} has no georeferencing (GeoTIFF tags or a world file), so positions \
             in map coordinates cannot be placed on it",
            if a.units == Units::Map {
                "map"
            } else {
                "lonlat"
            },
            a.image.display()
        );
    }
    let (gsd, gsd_source) = crate::gsd::resolve(a.gsd, georef.as_ref(), &a.image, (w, h))?;
    let (measurements, report, bag) = measure(a, georef.as_ref(), gsd, (w, h))?;
    let range = write_outputs(a, &mut ortho, &measurements, &png)?;
    print_report(
        a,
        &Ingested {
            report,
            bag,
            png,
            range,
            gsd,
            gsd_source,
        },
    )
}

/// Whether the logged positions are map coordinates (or longitude/latitude), which only a
/// georeferenced image can place.
fn in_crs(units: Units) -> bool {
    matches!(units, Units::Map | Units::Lonlat)
}

/// Every log's measurements on the `(w, h)` image at `gsd` m/px, their reports summed (and
/// the recording's summary, from a bag). Refused when no position falls inside the image, so
/// nothing is written for a drive placed wrongly.
fn measure(
    a: &IngestArgs,
    georef: Option<&Georef>,
    gsd: f64,
    (w, h): (usize, usize),
) -> Result<(Measurements, IngestReport, Option<Value>)> {
    let config = telemetry_config(a, gsd);
    let projector = match (georef, a.units) {
        (Some(g), Units::Lonlat) => Some(energymap_geo::Projector::from_wgs84(&g.crs)?),
        _ => None,
    };
    // Map coordinates or longitude/latitude to the image's pixels.
    let from_crs = |x: f64, y: f64| -> std::result::Result<(f64, f64), String> {
        let g = georef.ok_or("the image has no georeferencing")?;
        let (mx, my) = match &projector {
            Some(p) => p.project(x, y).map_err(|e| e.to_string())?,
            None => (x, y),
        };
        g.transform
            .invert(mx, my)
            .ok_or_else(|| "the image's transform cannot be inverted".to_string())
    };
    let mut points = Vec::new();
    let mut report = IngestReport::default();
    let mut bag_report = None;
    if let Some(bag) = &a.bag {
        let place = |x: f64, y: f64| match a.units {
            Units::Map | Units::Lonlat => from_crs(x, y),
            Units::Pixels => Ok((x, y)),
            // As a CSV log in metres is read: times the pixels per metre.
            Units::Metres => Ok((x * (1.0 / gsd), y * (1.0 / gsd))),
        };
        let (m, r, b) = measure_bag(a, bag, &config, (w, h), &place)?;
        points.extend_from_slice(m.points());
        report = r;
        bag_report = Some(b);
    }
    for path in &a.telemetry {
        let mut log = Telemetry::read(path, &config)?;
        if in_crs(a.units) {
            log.reproject(from_crs)?;
        }
        let (m, r) = log.to_measurements(w, h)?;
        points.extend_from_slice(m.points());
        report.samples += r.samples;
        report.segments += r.segments;
        report.stationary_segments += r.stationary_segments;
        report.distance_m += r.distance_m;
        report.energy_j += r.energy_j;
        report.outside_m += r.outside_m;
    }
    // Pixels driven twice merge into their length-weighted mean.
    let measurements = Measurements::new(w, h, points)?;
    report.measured_pixels = measurements.len();
    if measurements.is_empty() {
        return Err(nothing_inside(a, georef, gsd, (w, h)));
    }
    Ok((measurements, report, bag_report))
}

/// The error for logs that miss the image: the image's size and scale, and where a placed
/// image lies, so the user can see which of --gsd and --units is wrong.
fn nothing_inside(
    a: &IngestArgs,
    georef: Option<&Georef>,
    gsd: f64,
    (w, h): (usize, usize),
) -> anyhow::Error {
    anyhow::anyhow!(
        "{}: no logged position falls inside {} ({w}x{h} px at {gsd} m/px{}); check --gsd \
         and --units",
        a.telemetry
            .iter()
            .chain(&a.bag)
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        a.image.display(),
        match georef {
            Some(g) => {
                let (x0, y0, x1, y1) = g.extent(w, h);
                format!(
                    ", spanning {x0:.1}..{x1:.1} by {y0:.1}..{y1:.1} in {}",
                    g.crs.name()
                )
            }
            None => String::new(),
        }
    )
}

/// Writes the CSV and the picture of it over the image (both or neither), and returns the
/// range of e (J/m) the picture's colours span.
fn write_outputs(
    a: &IngestArgs,
    ortho: &mut energymap_geo::Orthophoto,
    measurements: &Measurements,
    png: &Path,
) -> Result<(f32, f32)> {
    // The picture of an orthophoto too large to hold is a shrunk copy, measurements with it.
    let (image, step) = ortho.preview(PICTURE_SIDE)?;
    let shown = if step == 1 {
        measurements.clone()
    } else {
        let (pw, ph) = (image.width() as usize, image.height() as usize);
        let points = measurements
            .points()
            .iter()
            .map(|p| energymap_data::Measurement {
                x: (p.x / step).min(pw - 1),
                y: (p.y / step).min(ph - 1),
                ..*p
            })
            .collect();
        Measurements::new(pw, ph, points)?
    };
    // Not empty (checked by `measure`), so the range exists.
    let (lo, hi) = value_range(measurements.points().iter().map(|p| p.e)).unwrap_or((0.0, 1.0));
    let dot = (image.width().max(image.height()) / 256).clamp(1, 8);
    let mut outputs = OutputSet::new();
    outputs.add(&a.out, |w| measurements.write_csv_to(w, &a.out))?;
    outputs.add_png(png, &overlay_measurements(&image, &shown, lo, hi, dot))?;
    outputs.commit()?;
    Ok((lo, hi))
}

/// What an ingestion read and wrote, for its report.
struct Ingested {
    report: IngestReport,
    /// The recording's summary, when the drive came from a bag.
    bag: Option<Value>,
    png: PathBuf,
    /// The range of e (J/m) the picture's colours span.
    range: (f32, f32),
    gsd: f64,
    gsd_source: crate::gsd::Source,
}

/// The report: one JSON object under --json, else a few lines for a person.
fn print_report(a: &IngestArgs, o: &Ingested) -> Result<()> {
    let report = &o.report;
    let (lo, hi) = o.range;
    if a.json {
        let mut v = serde_json::to_value(report)?;
        v["measurements_csv"] = path_json(&a.out);
        v["overlay_png"] = path_json(&o.png);
        v["e_min_j_per_m"] = lo.into();
        v["e_max_j_per_m"] = hi.into();
        v["gsd_m"] = o.gsd.into();
        v["gsd_source"] = o.gsd_source.name().into();
        if let Some(b) = &o.bag {
            v["bag"] = b.clone();
        }
        println!("{v}");
    } else {
        if let Some(b) = &o.bag {
            println!("{}", describe_bag(b));
        }
        println!(
            "{} samples, {} segments ({} stationary dropped), {:.2} m, {:.1} J, {} pixels measured{}",
            report.samples,
            report.segments,
            report.stationary_segments,
            report.distance_m,
            report.energy_j,
            report.measured_pixels,
            if report.outside_m > 0.0 {
                format!(", {:.2} m outside the image", report.outside_m)
            } else {
                String::new()
            }
        );
        println!(
            "wrote {} and {}{}",
            a.out.display(),
            o.png.display(),
            crate::gsd::note(o.gsd_source)
        );
    }
    Ok(())
}

/// How `ingest` reads the logs: the flags' columns and units, at `gsd_m` metres per pixel.
fn telemetry_config(a: &IngestArgs, gsd_m: f64) -> TelemetryConfig {
    TelemetryConfig {
        columns: TelemetryColumns {
            time: a.time_col.clone(),
            x: a.x_col.clone(),
            y: a.y_col.clone(),
            voltage: a.voltage_col.clone(),
            current: a.current_col.clone(),
        },
        unit: match a.units {
            Units::Metres => PositionUnit::Metres,
            // Map coordinates are read as logged and placed below.
            Units::Pixels | Units::Map | Units::Lonlat => PositionUnit::Pixels,
        },
        time_unit: match a.time_unit {
            TimeUnitArg::S => TimeUnit::S,
            TimeUnitArg::Ms => TimeUnit::Ms,
            TimeUnitArg::Us => TimeUnit::Us,
            TimeUnitArg::Ns => TimeUnit::Ns,
        },
        current_sign: match (a.current_sign, &a.bag) {
            (Some(CurrentSignArg::DrawPositive), _) | (None, None) => CurrentSign::DrawPositive,
            (Some(CurrentSignArg::DrawNegative), _) | (None, Some(_)) => CurrentSign::DrawNegative,
        },
        gsd_m,
        skip_stationary: a.allow_stationary,
    }
}

/// The longest side of `ingest`'s picture (px): larger orthophotos are shown shrunk.
const PICTURE_SIDE: usize = 8192;

/// The measurements of the drive recorded in `bag`: battery readings joined to positions on
/// their header stamps, each position placed by `place` (logged units -> image pixels), then
/// measured as a CSV log of the same samples would be. Streams: memory holds the image's
/// planes, not the recording.
fn measure_bag(
    a: &IngestArgs,
    bag: &Path,
    config: &TelemetryConfig,
    (w, h): (usize, usize),
    place: &dyn Fn(f64, f64) -> std::result::Result<(f64, f64), String>,
) -> Result<(Measurements, IngestReport, Value)> {
    let recording = Recording::open(bag)?;
    let info = recording.info()?;
    let topics = DriveTopics {
        power: a.power_topic.clone(),
        pose: a.pose_topic.clone(),
    };
    let drive = choose_drive(&info, &topics)?;
    match (drive.units, a.units) {
        (PoseUnits::LonLat, Units::Lonlat)
        | (PoseUnits::FrameMetres, Units::Metres | Units::Pixels | Units::Map) => {}
        (PoseUnits::LonLat, _) => bail!(
            "{}: the position topic {} is a GPS fix (longitude, latitude): add --units lonlat",
            bag.display(),
            drive.pose.topic
        ),
        (PoseUnits::FrameMetres, Units::Lonlat) => bail!(
            "--units lonlat: the position topic {} ({}) logs metres in its frame, not \
             longitude and latitude: use --units map (the image's CRS) or metres",
            drive.pose.topic,
            drive.pose.message_type.name()
        ),
    }
    let mut streamed = StreamedDrive::new(bag, w, h, config)?;
    let sign = config.current_sign;
    let report = read_drive(&recording, &drive, |s| -> Result<()> {
        let (x_px, y_px) = place(s.x, s.y).map_err(|message| energymap_formats::Error::BadRow {
            path: bag.to_path_buf(),
            row: s.message,
            message,
        })?;
        streamed.push(
            s.message,
            LogSample {
                time_s: s.time_s,
                x_px,
                y_px,
                voltage_v: s.voltage_v,
                current_a: s.current_a * sign.factor(),
            },
        )?;
        Ok(())
    })
    .with_context(|| {
        format!(
            "reading {} (rows are messages on {})",
            bag.display(),
            drive.power.topic
        )
    })?;
    let (m, ingest) = streamed
        .finish()
        .with_context(|| format!("the drive in {}", bag.display()))?;
    let summary = json!({
        "path": bag.display().to_string(),
        "storage": recording.storage().name(),
        "power_topic": report.power.topic,
        "power_type": report.power.message_type.name(),
        "power_messages": report.power.messages,
        "pose_topic": report.pose.topic,
        "pose_type": report.pose.message_type.name(),
        "pose_messages": report.pose.messages,
        "times": "header stamps",
        "origin_ns": report.origin_ns,
        "samples": report.samples,
        "before_first_pose": report.before_first_pose,
        "after_last_pose": report.after_last_pose,
        "fixes_without_position": report.no_fix,
    });
    Ok((m, ingest, summary))
}

/// One line on what `measure_bag` read.
fn describe_bag(b: &Value) -> String {
    let dropped =
        b["before_first_pose"].as_u64().unwrap_or(0) + b["after_last_pose"].as_u64().unwrap_or(0);
    let no_fix = b["fixes_without_position"].as_u64().unwrap_or(0);
    format!(
        "{} ({}, {} messages) joined with {} ({}, {} messages) on header stamps, not receive times: \
         {} samples{}{}",
        b["power_topic"].as_str().unwrap_or(""),
        b["power_type"].as_str().unwrap_or(""),
        b["power_messages"],
        b["pose_topic"].as_str().unwrap_or(""),
        b["pose_type"].as_str().unwrap_or(""),
        b["pose_messages"],
        b["samples"],
        if dropped > 0 {
            format!(", {dropped} battery readings outside the positions' time span dropped")
        } else {
            String::new()
        },
        if no_fix > 0 {
            format!(", {no_fix} fixes without a position skipped")
        } else {
            String::new()
        }
    )
}
