//! `energymap bag-info`: a ROS 2 recording's topics, types, counts and span.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use energymap_ros::{MessageType, Recording};
use serde_json::{Value, json};

#[derive(Args)]
pub struct BagInfoArgs {
    /// The recording: a rosbag2 folder, or one .mcap or .db3 file.
    bag: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &BagInfoArgs) -> Result<()> {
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
