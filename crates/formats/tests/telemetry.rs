//! Property tests of telemetry ingestion.

use std::path::Path;

use energymap_data::LogSample;
use energymap_formats::telemetry::{Telemetry, TelemetryConfig};
use proptest::prelude::*;

proptest! {
    #[test]
    fn constant_power_and_speed_give_power_over_speed(
        power in 20.0f64..2000.0,
        speed in 0.1f64..3.0,
        heading in 0.0f64..std::f64::consts::TAU,
        rate in 2.0f64..50.0,
        n in 3usize..200,
    ) {
        let gsd = 0.1;
        let (vx, vy) = (speed * heading.cos(), speed * heading.sin());
        let voltage = 24.0;
        let samples: Vec<LogSample> = (0..n)
            .map(|k| {
                let t = k as f64 / rate;
                LogSample { time_s: t, x_px: (50.0 + vx * t) / gsd, y_px: (50.0 + vy * t) / gsd, voltage_v: voltage, current_a: power / voltage }
            })
            .collect();
        let cfg = TelemetryConfig { gsd_m: gsd, ..Default::default() };
        let log = Telemetry::from_samples(Path::new("mem"), samples, &cfg).unwrap();
        let (segments, _) = log.segments().unwrap();
        for s in &segments {
            prop_assert!((s.e_j_per_m() - power / speed).abs() < 1e-6 * power / speed);
        }
        let (m, _) = log.to_measurements(2000, 2000).unwrap();
        for p in m.points() {
            prop_assert!((p.e as f64 - power / speed).abs() < 1e-3 * power / speed);
        }
    }
}
