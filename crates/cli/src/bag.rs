//! ROS 2 recordings: `energymap bag-info`, and the drive `ingest --bag` reads from one.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use energymap_data::Measurements;
use energymap_formats::telemetry::{IngestReport, Sample, StreamedDrive, TelemetryConfig};
use energymap_ros::{DriveTopics, MessageType, PoseUnits, Recording, choose_drive, read_drive};
use serde_json::{Value, json};

use crate::commands::{IngestArgs, Units};

#[derive(Args)]
pub struct BagInfoArgs {
    /// The recording: a rosbag2 folder, or one .mcap or .db3 file.
    bag: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

pub fn info(a: &BagInfoArgs) -> Result<()> {
    let bag = Recording::open(&a.bag)?;
    let info = bag.info()?;
    let span_s = match (info.start_ns, info.end_ns) {
        (Some(s), Some(e)) => (e - s) as f64 * 1e-9,
        _ => 0.0,
    };
    let role = |ty: &str| match MessageType::of(ty) {
        Some(MessageType::BatteryState) => "power",
        Some(_) => "position",
        None => "",
    };
    if a.json {
        let topics: Vec<Value> = info
            .topics
            .iter()
            .map(|t| {
                json!({
                    "name": t.name, "type": t.type_name, "count": t.count,
                    "serialization_format": t.encoding, "energymap_reads_as": role(&t.type_name),
                })
            })
            .collect();
        println!(
            "{}",
            json!({
                "path": info.path.display().to_string(),
                "storage": info.storage.name(),
                "files": info.files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
                "bytes": info.bytes,
                "messages": info.messages,
                "start_ns": info.start_ns,
                "end_ns": info.end_ns,
                "duration_s": span_s,
                "topics": topics,
            })
        );
        return Ok(());
    }
    let files: Vec<String> = info
        .files
        .iter()
        .map(|f| {
            f.file_name()
                .map_or_else(|| f.display().to_string(), |n| n.to_string_lossy().into())
        })
        .collect();
    println!("Files:             {}", files.join(", "));
    println!("Bag size:          {}", bytes(info.bytes));
    println!("Storage id:        {}", info.storage.name());
    println!("Duration:          {span_s:.9}s (receive times)");
    if let (Some(s), Some(e)) = (info.start_ns, info.end_ns) {
        println!("Start:             {:.9} s", s as f64 * 1e-9);
        println!("End:               {:.9} s", e as f64 * 1e-9);
    }
    println!("Messages:          {}", info.messages);
    let width = info.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
    for (k, t) in info.topics.iter().enumerate() {
        let lead = if k == 0 {
            "Topic information: "
        } else {
            "                   "
        };
        let reads = match role(&t.type_name) {
            "" => String::new(),
            r => format!(" | energymap: {r}"),
        };
        println!(
            "{lead}Topic: {:<width$} | Type: {} | Count: {} | Serialization Format: {}{reads}",
            t.name, t.type_name, t.count, t.encoding
        );
    }
    Ok(())
}

fn bytes(n: u64) -> String {
    match n {
        n if n >= 1 << 30 => format!("{:.1} GiB", n as f64 / (1u64 << 30) as f64),
        n if n >= 1 << 20 => format!("{:.1} MiB", n as f64 / (1u64 << 20) as f64),
        n if n >= 1 << 10 => format!("{:.1} KiB", n as f64 / 1024.0),
        n => format!("{n} B"),
    }
}

/// The measurements of the drive recorded in `bag`: battery readings joined to positions on
/// their header stamps, each position placed by `place` (logged units -> image pixels), then
/// measured as a CSV log of the same samples would be. Streams: memory holds the image's
/// planes, not the recording.
pub fn measure(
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
        let (x_px, y_px) = place(s.x, s.y).map_err(|message| energymap_data::Error::BadRow {
            path: bag.to_path_buf(),
            row: s.message,
            message,
        })?;
        streamed.push(
            s.message,
            Sample {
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

/// One line on what `measure` read.
pub fn describe(b: &Value) -> String {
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
