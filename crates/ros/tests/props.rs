//! Property tests of the parsers and the join: no input makes them panic, a truncated message
//! or file is an error, and the join hands on exactly the readings inside the positions' span,
//! in order, at the interpolated position, however the two topics interleave.

use std::path::PathBuf;

use energymap_ros::msgs::{self, MessageType, Position, Power};
use energymap_ros::nav2::{Pose2, path_mcap};
use energymap_ros::{Recording, RosError, StampJoin};
use proptest::prelude::*;

/// A `sensor_msgs/msg/BatteryState` as ROS 2 serialises it.
fn battery(sec: i32, nanosec: u32, volts: f32, amps: f32) -> Vec<u8> {
    msgs::battery_cdr(sec as i64 * 1_000_000_000 + nanosec as i64, volts, amps)
}

/// Errors of the tests' own sink: there are none.
struct Never;
impl From<RosError> for Never {
    fn from(e: RosError) -> Self {
        panic!("unexpected error: {e}")
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn any_bytes_decode_or_fail_without_panicking(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        let _ = msgs::power(&bytes);
        for ty in MessageType::ALL {
            let _ = msgs::position(ty, &bytes);
        }
    }

    #[test]
    fn a_battery_reading_round_trips_and_every_truncation_fails(
        sec in 0i32..2_000_000_000, nanosec in 0u32..1_000_000_000, volts in 0f32..60.0, amps in -40f32..40.0,
    ) {
        let full = battery(sec, nanosec, volts, amps);
        let p = msgs::power(&full).unwrap();
        prop_assert_eq!(p, Power { stamp_ns: sec as i64 * 1_000_000_000 + nanosec as i64, voltage_v: volts, current_a: amps });
        // Everything up to the current is needed; the rest (charge .. serial) is not read.
        let needed = 4 + 4 + 4 + 4 + 8 + 12;
        for cut in 0..needed {
            prop_assert!(msgs::power(&full[..cut]).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn a_truncated_or_damaged_mcap_is_an_error_not_a_panic(cut in 0usize..2000, flip in 0usize..2000, byte in any::<u8>()) {
        let poses: Vec<Pose2> = (0..20).map(|k| Pose2 { x: k as f64, y: 0.0, yaw: 0.0 }).collect();
        let whole = path_mcap(&poses, "map", "/plan", 5).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let damaged = {
            let mut b = whole.clone();
            let i = flip % b.len();
            b[i] = byte;
            b
        };
        for (name, bytes) in [("cut.mcap", &whole[..cut.min(whole.len() - 1)]), ("flip.mcap", &damaged[..])] {
            let path: PathBuf = dir.path().join(name);
            std::fs::write(&path, bytes).unwrap();
            if let Ok(bag) = Recording::open(&path) {
                let _ = bag.info();
                let _ = bag.for_each(|m| -> Result<(), RosError> { let _ = msgs::position(MessageType::PoseStamped, m.data); Ok(()) });
            }
        }
        let path = dir.path().join("cut.mcap");
        prop_assert!(Recording::open(&path).and_then(|b| b.info()).is_err(), "a cut file must not read as whole");
    }

    #[test]
    fn the_join_places_exactly_the_readings_inside_the_positions_span(
        power_gaps in proptest::collection::vec(1i64..50, 1..60),
        pose_gaps in proptest::collection::vec(1i64..80, 1..40),
        power_start in 0i64..200,
        pose_start in 0i64..200,
        order in proptest::collection::vec(any::<bool>(), 200),
    ) {
        let stamps = |start: i64, gaps: &[i64]| -> Vec<i64> {
            gaps.iter().scan(start, |t, g| { *t += g; Some(*t) }).collect()
        };
        let power = stamps(power_start, &power_gaps);
        let poses = stamps(pose_start, &pose_gaps);
        let x_of = |t: i64| (t as f64) * 0.5 + 3.0;
        let mut join = StampJoin::new("bag".into(), "/battery", "/odom");
        let mut got = Vec::new();
        let mut sink = |s: energymap_ros::DriveSample| -> Result<(), Never> { got.push(s); Ok(()) };
        // Interleave the two streams in an arbitrary order, each in its own order.
        let (mut i, mut j, mut k) = (0, 0, 0);
        while i < power.len() || j < poses.len() {
            let take_power = j == poses.len() || (i < power.len() && order[k % order.len()]);
            k += 1;
            if take_power {
                join.power(Power { stamp_ns: power[i], voltage_v: 24.0, current_a: i as f32 }, &mut sink).ok();
                i += 1;
            } else {
                join.pose(Position { stamp_ns: poses[j], xy: Some((x_of(poses[j]), 1.0)) }, &mut sink).ok();
                j += 1;
            }
        }
        let (first, last) = (poses[0], *poses.last().unwrap());
        let inside: Vec<(usize, i64)> = power.iter().copied().enumerate().filter(|&(_, t)| t >= first && t <= last).collect();
        prop_assert_eq!(got.len(), inside.len());
        let (samples, before, after) = join.counts();
        prop_assert_eq!(samples, inside.len());
        prop_assert_eq!(before, power.iter().filter(|&&t| t < first).count());
        prop_assert_eq!(after, power.iter().filter(|&&t| t > last).count());
        for (s, &(idx, t)) in got.iter().zip(&inside) {
            prop_assert_eq!(s.current_a, idx as f64);
            // x is linear in t, so the interpolation is exact to rounding.
            prop_assert!((s.x - x_of(t)).abs() < 1e-9, "t {t}: x {} vs {}", s.x, x_of(t));
            prop_assert_eq!(s.time_s, (t - inside[0].1) as f64 * 1e-9);
        }
    }
}
