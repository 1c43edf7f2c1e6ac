//! The message types a drive is read from, decoded field by field from their CDR: only the
//! fields energymap uses are kept, the rest skipped in order.

use crate::cdr::{CdrError, CdrReader};

/// The types `ingest` reads, by their ROS 2 names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageType {
    /// `sensor_msgs/msg/BatteryState`: voltage and current.
    BatteryState,
    /// `nav_msgs/msg/Odometry`: a position in its frame (m).
    Odometry,
    /// `geometry_msgs/msg/PoseStamped`.
    PoseStamped,
    /// `geometry_msgs/msg/PoseWithCovarianceStamped`.
    PoseWithCovarianceStamped,
    /// `sensor_msgs/msg/NavSatFix`: WGS84 latitude and longitude.
    NavSatFix,
}

impl MessageType {
    /// Every type read: the battery, then the position types.
    pub const ALL: [MessageType; 5] = [
        MessageType::BatteryState,
        MessageType::Odometry,
        MessageType::PoseStamped,
        MessageType::PoseWithCovarianceStamped,
        MessageType::NavSatFix,
    ];

    /// The ROS 2 type name.
    pub fn name(self) -> &'static str {
        match self {
            MessageType::BatteryState => "sensor_msgs/msg/BatteryState",
            MessageType::Odometry => "nav_msgs/msg/Odometry",
            MessageType::PoseStamped => "geometry_msgs/msg/PoseStamped",
            MessageType::PoseWithCovarianceStamped => "geometry_msgs/msg/PoseWithCovarianceStamped",
            MessageType::NavSatFix => "sensor_msgs/msg/NavSatFix",
        }
    }

    /// The type of a topic's type name, also in the ROS 1 style without `/msg/`.
    pub fn of(name: &str) -> Option<Self> {
        let canonical = match name.split('/').collect::<Vec<_>>()[..] {
            [package, "msg", ty] => format!("{package}/msg/{ty}"),
            [package, ty] => format!("{package}/msg/{ty}"),
            _ => return None,
        };
        Self::ALL.into_iter().find(|t| t.name() == canonical)
    }

    /// A position type (everything but the battery).
    pub fn is_pose(self) -> bool {
        self != MessageType::BatteryState
    }
}

/// `builtin_interfaces/msg/Time` as nanoseconds.
pub type StampNs = i64;

/// A battery reading: volts and amperes as logged (ROS: current negative while discharging).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Power {
    /// The header stamp: when the driver measured, not when the bag received it.
    pub stamp_ns: StampNs,
    /// Battery voltage (V).
    pub voltage_v: f32,
    /// Current (A), negative while discharging; NaN where the driver does not measure it.
    pub current_a: f32,
}

/// A position: metres in the message's frame, or for a fix, x longitude and y latitude in
/// degrees; `None` for a fix without one (status -1 or NaN).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// The header stamp: when the sensor measured, not when the bag received it.
    pub stamp_ns: StampNs,
    /// (x, y) in metres, or (longitude, latitude) in degrees for a fix; `None` without a fix.
    pub xy: Option<(f64, f64)>,
}

/// Reads the header of any stamped message: its stamp, its frame (skipped).
fn header(r: &mut CdrReader) -> Result<StampNs, CdrError> {
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    r.string("header.frame_id")?;
    Ok(sec as i64 * 1_000_000_000 + nanosec as i64)
}

/// Decodes a `sensor_msgs/msg/BatteryState`.
pub fn power(data: &[u8]) -> Result<Power, CdrError> {
    let mut r = CdrReader::new(data)?;
    let stamp_ns = header(&mut r)?;
    let voltage_v = r.f32("voltage")?;
    r.f32("temperature")?;
    let current_a = r.f32("current")?;
    Ok(Power {
        stamp_ns,
        voltage_v,
        current_a,
    })
}

/// Decodes the position of any pose type.
pub fn position(ty: MessageType, data: &[u8]) -> Result<Position, CdrError> {
    let mut r = CdrReader::new(data)?;
    let stamp_ns = header(&mut r)?;
    let xy = match ty {
        MessageType::Odometry => {
            r.string("child_frame_id")?;
            Some((
                r.f64("pose.pose.position.x")?,
                r.f64("pose.pose.position.y")?,
            ))
        }
        MessageType::PoseStamped | MessageType::PoseWithCovarianceStamped => {
            Some((r.f64("pose.position.x")?, r.f64("pose.position.y")?))
        }
        MessageType::NavSatFix => {
            let status = r.i8("status.status")?;
            r.u16("status.service")?;
            let lat = r.f64("latitude")?;
            let lon = r.f64("longitude")?;
            (status >= 0 && lat.is_finite() && lon.is_finite()).then_some((lon, lat))
        }
        MessageType::BatteryState => None,
    };
    Ok(Position { stamp_ns, xy })
}

/// A `sensor_msgs/msg/BatteryState` in CDR, as a driver publishes it (the fields energymap
/// does not read at fixed values): for benchmarks and tests that need many recordings fast.
pub fn battery_cdr(stamp_ns: StampNs, voltage_v: f32, current_a: f32) -> Vec<u8> {
    let mut w = crate::cdr::CdrWriter::new();
    w.i32(stamp_ns.div_euclid(1_000_000_000) as i32);
    w.u32(stamp_ns.rem_euclid(1_000_000_000) as u32);
    w.string("battery");
    for v in [voltage_v, 25.0, current_a, 10.0, 20.0, 20.0, 0.5] {
        w.f32(v);
    }
    for b in [2, 1, 3, 1] {
        w.u8(b);
    }
    w.u32(0);
    w.u32(0);
    w.string("base");
    w.string("EM-1");
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_are_read_with_or_without_msg() {
        assert_eq!(
            MessageType::of("sensor_msgs/msg/BatteryState"),
            Some(MessageType::BatteryState)
        );
        assert_eq!(
            MessageType::of("nav_msgs/Odometry"),
            Some(MessageType::Odometry)
        );
        assert_eq!(MessageType::of("std_msgs/msg/String"), None);
        assert_eq!(MessageType::of(""), None);
    }
}
