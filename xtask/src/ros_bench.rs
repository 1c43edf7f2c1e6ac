//! `cargo xtask ros-bench`: the ROS 2 figures, each beside a peer in the same run.
//!
//! - Ingest: an hour-long 50 Hz recording (BatteryState + Odometry, zstd chunks, 180,000
//!   messages each) through `energymap ingest --bag`, against the same drive as a CSV through
//!   `ingest --telemetry`; and a 10-minute one, so the peak memory of the two lengths shows
//!   whether it depends on the length.
//! - Shards: `predict` of a large orthophoto in one process, against N `predict --shard I/N`
//!   processes at once on the same cores plus `mosaic`, which must give the same bits.
//!
//! Writes experiments/results/ros_bench.json and the table in docs/ros.md.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Result, bail};
use energymap_geo::MapLayout;
use energymap_model::{EnergyNet, UNetConfig};
use serde_json::{Value, json};

use crate::process::{energymap_binary, timed};

#[derive(clap::Args)]
pub struct Args {
    /// Recording lengths (minutes) to ingest.
    #[arg(long, value_delimiter = ',', default_value = "10,60")]
    minutes: Vec<u64>,
    /// Side of the square orthophoto the shards predict (px).
    #[arg(long, default_value_t = 8192)]
    side: usize,
    /// Width of the (untrained) U-Net the shards run: time does not depend on the weights.
    #[arg(long, default_value_t = 4)]
    width: usize,
    /// Processes to shard over.
    #[arg(long, default_value_t = 4)]
    shards: usize,
    /// Skip the shard runs (the ingest figures only).
    #[arg(long)]
    no_shards: bool,
    /// Working folder (recordings and maps; removed afterwards).
    #[arg(long, default_value = "target/ros-bench")]
    work: PathBuf,
}

const BEGIN: &str = "<!-- ros table: cargo xtask ros-bench -->";
const END: &str = "<!-- end of ros table -->";
/// The ingest image: 1,024 px square at 0.1 m/px; the drive mows it in 8 m rows.
const SIDE: usize = 1024;
const GSD: f64 = 0.1;

pub fn run(args: &Args, root: &Path) -> Result<()> {
    let work = root.join(&args.work);
    std::fs::create_dir_all(&work)?;
    let bin = energymap_binary(root)?;
    let mut figures = BTreeMap::new();
    figures.insert("machine".to_string(), json!(crate::bench::machine_line()));
    let image = work.join("site.png");
    image::RgbImage::from_fn(SIDE as u32, SIDE as u32, |x, y| {
        image::Rgb([(x % 256) as u8, (y % 256) as u8, 90])
    })
    .save(&image)?;
    let mut ingest = Vec::new();
    for &m in &args.minutes {
        let (bag, csv) = write_drive(root, &work, m)?;
        let gsd = GSD.to_string();
        let common = ["--image", &image.display().to_string(), "--gsd", &gsd, "-q"];
        let bag_out = work.join(format!("bag_{m}.csv"));
        let b = timed(
            &bin,
            &[
                &[
                    "ingest",
                    "--bag",
                    &bag.display().to_string(),
                    "--out",
                    &bag_out.display().to_string(),
                ][..],
                &common,
            ]
            .concat(),
        )?;
        let csv_out = work.join(format!("csv_{m}.csv"));
        let c = timed(
            &bin,
            &[
                &[
                    "ingest",
                    "--telemetry",
                    &csv.display().to_string(),
                    "--time-unit",
                    "ns",
                    "--current-sign",
                    "draw-negative",
                    "--out",
                    &csv_out.display().to_string(),
                ][..],
                &common,
            ]
            .concat(),
        )?;
        if std::fs::read(&bag_out)? != std::fs::read(&csv_out)? {
            bail!("{m} min: the bag and the CSV gave different measurements");
        }
        println!(
            "{m} min ({} messages, {:.1} MiB): bag {:.2} s, {:.0} MiB peak; CSV {:.2} s, {:.0} MiB peak",
            2 * m * 60 * 50,
            std::fs::metadata(&bag)?.len() as f64 / (1 << 20) as f64,
            b.0,
            b.1,
            c.0,
            c.1
        );
        ingest.push(json!({
            "minutes": m, "messages": 2 * m * 60 * 50,
            "bag_bytes": std::fs::metadata(&bag)?.len(), "csv_bytes": std::fs::metadata(&csv)?.len(),
            "bag_s": b.0, "bag_peak_mib": b.1, "csv_s": c.0, "csv_peak_mib": c.1,
        }));
    }
    figures.insert("ingest".into(), json!(ingest));
    if !args.no_shards {
        figures.insert("shards".into(), shards(args, &bin, &work)?);
    }
    let _ = std::fs::remove_dir_all(&work);
    let value = json!(figures);
    let text = serde_json::to_string_pretty(&value)?;
    energymap_formats::io::write_text(&root.join("experiments/results/ros_bench.json"), &text)?;
    crate::bench::replace_between(&root.join("docs/ros.md"), BEGIN, END, &table(&value))?;
    println!("wrote experiments/results/ros_bench.json and the table in docs/ros.md");
    Ok(())
}

/// An hour-style drive of `minutes` at 50 Hz as an MCAP recording and as a telemetry CSV,
/// written by the ROS crate's `write_drive` example (same profile and target folder).
fn write_drive(root: &Path, work: &Path, minutes: u64) -> Result<(PathBuf, PathBuf)> {
    let bag = work.join(format!("drive_{minutes}.mcap"));
    let csv = work.join(format!("drive_{minutes}.csv"));
    crate::process::status(
        Command::new(env!("CARGO"))
            .args([
                "run",
                "-q",
                "-p",
                "energymap-ros",
                "--example",
                "write_drive",
                "--",
            ])
            .arg(minutes.to_string())
            .args([&bag, &csv])
            .current_dir(root),
    )?;
    Ok((bag, csv))
}

/// One `predict` against `shards` concurrent `predict --shard` processes and a mosaic.
fn shards(args: &Args, bin: &Path, work: &Path) -> Result<Value> {
    let side = args.side;
    let ortho = work.join("ortho.tif");
    energymap_geo::write_rgb(
        std::io::BufWriter::new(std::fs::File::create(&ortho)?),
        &ortho,
        (side, side),
        &MapLayout::placed(None),
        &mut |y0, rows: &mut [u8]| {
            for (i, px) in rows.chunks_mut(3).enumerate() {
                let (x, y) = (i % side, y0 + i / side);
                px.copy_from_slice(&[(x % 251) as u8, (y % 241) as u8, ((x ^ y) % 256) as u8]);
            }
            Ok::<(), anyhow::Error>(())
        },
    )?;
    let device = energymap_model::device("cpu")?;
    let config = UNetConfig {
        base_width: args.width,
        ..UNetConfig::default()
    };
    let model = work.join("net").join(energymap_model::WEIGHTS_FILE);
    std::fs::create_dir_all(model.parent().unwrap_or(work))?;
    EnergyNet::new(&config, &device, 0)?.save(&model, 0, json!({ "bench": "ros-bench" }))?;
    let m = work.join("m.csv");
    std::fs::write(
        &m,
        "x_px,y_px,e_j_per_m\n10,10,150\n500,700,180\n2000,40,220\n",
    )?;
    let predict = |out: &Path| -> Vec<String> {
        [
            "predict",
            "--model",
            &model.display().to_string(),
            "--image",
            &ortho.display().to_string(),
            "--measurements",
            &m.display().to_string(),
            "--out",
            &out.display().to_string(),
            "-q",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let single = work.join("single.tif");
    let t = Instant::now();
    run_ok(bin, &predict(&single))?;
    let single_s = t.elapsed().as_secs_f64();
    let n = args.shards;
    let pieces: Vec<PathBuf> = (0..n).map(|i| work.join(format!("piece{i}.tif"))).collect();
    let t = Instant::now();
    let children: Vec<_> = pieces
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut a = predict(p);
            a.extend(["--shard".to_string(), format!("{i}/{n}")]);
            Command::new(bin).args(&a).spawn()
        })
        .collect::<std::io::Result<_>>()?;
    for mut c in children {
        if !c.wait()?.success() {
            bail!("a shard failed");
        }
    }
    let shards_s = t.elapsed().as_secs_f64();
    let joined = work.join("joined.tif");
    let t = Instant::now();
    let mut a = vec![
        "mosaic".to_string(),
        "-q".into(),
        "--out".into(),
        joined.display().to_string(),
    ];
    a.extend(pieces.iter().map(|p| p.display().to_string()));
    run_ok(bin, &a)?;
    let mosaic_s = t.elapsed().as_secs_f64();
    let cap = energymap_geo::MemoryCap::mib(8192);
    let (s, j) = (
        energymap_geo::read_map(&single, cap)?,
        energymap_geo::read_map(&joined, cap)?,
    );
    let same = s
        .map
        .as_slice()
        .iter()
        .zip(j.map.as_slice())
        .all(|(a, b)| a.to_bits() == b.to_bits());
    if !same {
        bail!("the mosaic differs from the single run");
    }
    let ratio = (shards_s + mosaic_s) / single_s;
    println!(
        "{side} px, {n} shards: single {single_s:.1} s; shards {shards_s:.1} s + mosaic {mosaic_s:.1} s = {ratio:.3}x, bit-identical"
    );
    Ok(json!({
        "side_px": side, "width": args.width, "shards": n, "single_s": single_s,
        "shards_s": shards_s, "mosaic_s": mosaic_s, "ratio": ratio, "bit_identical": same,
    }))
}

fn run_ok(bin: &Path, args: &[String]) -> Result<()> {
    let out = Command::new(bin).args(args).output()?;
    if !out.status.success() {
        bail!(
            "energymap {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(())
}

/// The docs table of the figures.
fn table(v: &Value) -> String {
    let mut t = format!(
        "Measured by `cargo xtask ros-bench` on {} (wall time and peak resident memory by GNU \
         time, one run each):\n\n| recording | messages | bag ingest | peak | CSV ingest (peer) | peak | bag / CSV |\n|---|---|---|---|---|---|---|\n",
        v["machine"].as_str().unwrap_or("this machine")
    );
    for r in v["ingest"].as_array().into_iter().flatten() {
        let (b, c) = (
            r["bag_s"].as_f64().unwrap_or(0.0),
            r["csv_s"].as_f64().unwrap_or(1.0),
        );
        t.push_str(&format!(
            "| {} min, 50 Hz | {} | {:.2} s | {:.0} MiB | {:.2} s | {:.0} MiB | {:.2}x |\n",
            r["minutes"],
            r["messages"],
            b,
            r["bag_peak_mib"].as_f64().unwrap_or(0.0),
            c,
            r["csv_peak_mib"].as_f64().unwrap_or(0.0),
            b / c
        ));
    }
    if let Some(s) = v.get("shards") {
        t.push_str(&format!(
            "\n| orthophoto | single `predict` | {} shards at once + `mosaic` | ratio | same bits |\n|---|---|---|---|---|\n| {} px square, width-{} U-Net | {:.1} s | {:.1} s + {:.1} s | {:.3}x | {} |\n",
            s["shards"], s["side_px"], s["width"], s["single_s"].as_f64().unwrap_or(0.0),
            s["shards_s"].as_f64().unwrap_or(0.0), s["mosaic_s"].as_f64().unwrap_or(0.0),
            s["ratio"].as_f64().unwrap_or(0.0), s["bit_identical"]
        ));
    }
    t
}
