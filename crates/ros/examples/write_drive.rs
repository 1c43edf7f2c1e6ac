//! An hour-style robot drive written twice, as a rosbag2 MCAP recording (BatteryState and
//! Odometry, zstd chunks) and as the telemetry CSV `energymap ingest --telemetry` reads, so
//! `cargo xtask ros-bench` can time `ingest --bag` against `ingest --telemetry` on the same
//! drive. An example rather than xtask code, so that `cargo xtask reproduce` does not build
//! the MCAP and SQLite crates a first run never uses.
//!
//! `cargo run -p energymap-ros --example write_drive -- MINUTES OUT.mcap OUT.csv`

use std::collections::BTreeMap;
use std::error::Error;
use std::io::Cursor;
use std::path::Path;

use energymap_ros::cdr::CdrWriter;
use energymap_ros::msgs;

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [minutes, bag, csv] = args.as_slice() else {
        return Err("usage: write_drive MINUTES OUT.mcap OUT.csv".into());
    };
    let minutes: u64 = minutes
        .parse()
        .map_err(|e| format!("MINUTES {minutes:?}: {e}"))?;
    write_drive(minutes, Path::new(bag), Path::new(csv))
}

/// An hour-style drive of `minutes` at 50 Hz as an MCAP recording (zstd chunks, odometry 5 ms
/// after each battery reading) and as the CSV `ingest --telemetry` reads.
fn write_drive(minutes: u64, bag: &Path, csv_path: &Path) -> Result<(), Box<dyn Error>> {
    let n = (minutes * 60 * 50) as usize;
    let t0: i64 = 1_734_500_000_000_000_000;
    let step: i64 = 20_000_000;
    let pos = |k: usize| -> (f64, f64) {
        // Mowing rows of 90 m, 8 m apart, at 0.3 m/s; a U-turn is a straight 8 m step.
        let s = 0.3 * k as f64 / 50.0;
        let lap = 98.0;
        let (row, along) = ((s / lap).floor(), s % lap);
        let y = 5.0 + 8.0 * (row % 12.0);
        if along < 90.0 {
            let x = if row as i64 % 2 == 0 {
                5.0 + along
            } else {
                95.0 - along
            };
            (x, y)
        } else {
            let x = if row as i64 % 2 == 0 { 95.0 } else { 5.0 };
            (x, y + along - 90.0)
        }
    };
    let mut writer = mcap::Writer::with_options(
        Cursor::new(Vec::new()),
        mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(mcap::Compression::Zstd)),
    )?;
    let battery_schema = writer.add_schema("sensor_msgs/msg/BatteryState", "ros2msg", b"")?;
    let odom_schema = writer.add_schema("nav_msgs/msg/Odometry", "ros2msg", b"")?;
    let battery = writer.add_channel(battery_schema, "/battery", "cdr", &BTreeMap::new())?;
    let odom = writer.add_channel(odom_schema, "/odom", "cdr", &BTreeMap::new())?;
    let mut csv = String::with_capacity(n * 60);
    csv.push_str("time,x,y,voltage,current\n");
    let stamp = |w: &mut CdrWriter, t: i64, frame: &str| {
        w.i32(t.div_euclid(1_000_000_000) as i32);
        w.u32(t.rem_euclid(1_000_000_000) as u32);
        w.string(frame);
    };
    for k in 0..n {
        let t = t0 + k as i64 * step;
        let (x, y) = pos(k);
        let e = 150.0 + 50.0 * (x / 7.0).sin() * (y / 11.0).cos();
        let volts = (24.0 + 0.2 * (k as f64 / 7.0).sin()) as f32;
        let amps = (-(e * 0.3) / volts as f64) as f32;
        let battery_msg = msgs::battery_cdr(t, volts, amps);
        let header = |channel_id, sequence, time: i64| mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: time as u64,
            publish_time: time as u64,
        };
        writer.write_to_known_channel(&header(battery, k as u32, t + 3_000_000), &battery_msg)?;
        // Odometry stamped at the same instant, received 5 ms later.
        let mut w = CdrWriter::new();
        stamp(&mut w, t, "odom");
        w.string("base_link");
        for v in [x, y, 0.0, 0.0, 0.0, 0.0, 1.0] {
            w.f64(v);
        }
        for _ in 0..(36 + 6 + 36) {
            w.f64(0.0);
        }
        writer.write_to_known_channel(&header(odom, k as u32, t + 5_000_000), &w.finish())?;
        csv.push_str(&format!(
            "{},{x:?},{y:?},{:?},{:?}\n",
            t - t0,
            volts as f64,
            amps as f64
        ));
    }
    writer.finish()?;
    std::fs::write(bag, writer.into_inner().into_inner())?;
    std::fs::write(csv_path, csv)?;
    Ok(())
}
