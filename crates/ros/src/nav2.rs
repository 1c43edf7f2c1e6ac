//! Energy maps and paths as Nav2 reads them: a map_server map (YAML + PGM in `raw` mode, so a
//! cell's value is the cost itself), a `nav_msgs/msg/Path` in an MCAP file, and the waypoint
//! file the Nav2 RViz panel saves and loads.
//!
//! map_server's raw mode reads a pixel p as the occupancy value p when p <= 100 and unknown
//! otherwise. Traversable cells carry `round(99 e / e_top)`, so 0..99 keep the energy's
//! proportions (the quantisation step is e_top / 99, written in the YAML), 100 is occupied and
//! 255 unknown.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Cursor;

use crate::cdr::CdrWriter;
use crate::error::{Result, RosError};

/// Where the map lies in the Nav2 map frame (x right, y up): its lower-left corner and its
/// square cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapFrame {
    /// Side of a cell (m), positive.
    pub resolution_m: f64,
    /// Map-frame coordinates of the lower-left corner of the lower-left cell.
    pub origin: (f64, f64),
    /// Cells per row.
    pub width: usize,
    /// Rows of cells.
    pub height: usize,
}

impl MapFrame {
    /// The map-frame centre of image cell (column, row), rows counted from the top.
    pub fn centre(&self, col: f64, row: f64) -> (f64, f64) {
        (
            self.origin.0 + (col + 0.5) * self.resolution_m,
            self.origin.1 + (self.height as f64 - row - 0.5) * self.resolution_m,
        )
    }
}

/// What a NaN pixel of the energy map means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NanMeans {
    /// Untraversable (as `predict` writes it): occupied.
    Occupied,
    /// No data: unknown.
    Unknown,
}

/// How the energy becomes cell values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostScaling {
    /// The e (J/m) written as 99; higher costs are clipped to 99. `None`: the map's largest.
    pub top_j_per_m: Option<f32>,
    /// e at or above this is untraversable (occupied) too.
    pub threshold_j_per_m: Option<f32>,
    /// What a NaN cell becomes.
    pub nan: NanMeans,
}

/// A map ready to write: the PGM's bytes and the YAML that names it.
#[derive(Debug, Clone, PartialEq)]
pub struct Nav2Map {
    /// The binary 8-bit PGM (P5), one pixel per cell, top row first.
    pub pgm: Vec<u8>,
    /// map_server's YAML (`mode: raw`) naming the PGM, the scale in `energymap_*` keys.
    pub yaml: String,
    /// J/m per cell level: e is about level x this.
    pub j_per_m_per_level: f64,
    /// The e (J/m) written as 99: the one given, else the map's largest traversable e (1 when
    /// none is positive).
    pub top_j_per_m: f32,
    /// Cells written as occupied (100): at or above the threshold, or NaN read as occupied.
    pub occupied: usize,
    /// Cells written as unknown (255): NaN read as no data.
    pub unknown: usize,
}

/// Occupancy values of map_server's raw mode.
pub const OCCUPIED: u8 = 100;
/// Unknown in map_server's raw mode, as is any value above [`OCCUPIED`].
pub const UNKNOWN: u8 = 255;

/// The map_server map of `values` (row-major, top row first), the YAML naming `image_file`.
pub fn nav2_map(
    values: &[f32],
    frame: &MapFrame,
    image_file: &str,
    scaling: &CostScaling,
) -> Result<Nav2Map> {
    let export = |message: String| RosError::Export {
        what: "Nav2 map".into(),
        message,
    };
    let (w, h) = (frame.width, frame.height);
    if w == 0 || h == 0 || values.len() != w * h {
        return Err(export(format!("{} values for a {w}x{h} map", values.len())));
    }
    if !(frame.resolution_m.is_finite() && frame.resolution_m > 0.0) {
        return Err(export(format!(
            "resolution {} m is not positive",
            frame.resolution_m
        )));
    }
    let blocked = |v: f32| scaling.threshold_j_per_m.is_some_and(|t| v >= t);
    if let Some((i, v)) = values
        .iter()
        .enumerate()
        .find(|&(_, &v)| !(v.is_nan() || blocked(v) || (v.is_finite() && v >= 0.0)))
    {
        return Err(export(format!(
            "pixel ({}, {}) holds e = {v}, not a finite non-negative J/m (give a threshold to \
             read it as untraversable)",
            i % w,
            i / w
        )));
    }
    let top = match scaling.top_j_per_m {
        Some(t) if t.is_finite() && t > 0.0 => t,
        Some(t) => return Err(export(format!("top cost {t} J/m is not positive"))),
        None => values
            .iter()
            .copied()
            .filter(|&v| v.is_finite() && !blocked(v))
            .fold(0.0f32, f32::max),
    };
    let top = if top > 0.0 { top } else { 1.0 };
    let (mut occupied, mut unknown) = (0, 0);
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.extend(values.iter().map(|&v| {
        if v.is_nan() {
            match scaling.nan {
                NanMeans::Occupied => {
                    occupied += 1;
                    OCCUPIED
                }
                NanMeans::Unknown => {
                    unknown += 1;
                    UNKNOWN
                }
            }
        } else if blocked(v) {
            occupied += 1;
            OCCUPIED
        } else {
            (99.0 * v as f64 / top as f64).round().clamp(0.0, 99.0) as u8
        }
    }));
    let level = top as f64 / 99.0;
    let mut yaml = String::new();
    let _ = writeln!(
        yaml,
        "# Energy cost map for Nav2's map_server, written by energymap.\n\
         # mode raw: a cell's value is the pixel's: 0..99 = round(99 * e / {top}) for e in J/m\n\
         # (one level = {level:.6} J/m; costs above {top} J/m are written as 99), 100 = occupied\n\
         # (untraversable), 255 = unknown. Static layer: trinary_costmap false keeps the levels."
    );
    let _ = writeln!(yaml, "image: {image_file}");
    let _ = writeln!(yaml, "mode: raw");
    let _ = writeln!(yaml, "resolution: {}", frame.resolution_m);
    let _ = writeln!(
        yaml,
        "origin: [{}, {}, 0.0]",
        frame.origin.0, frame.origin.1
    );
    let _ = writeln!(yaml, "negate: 0");
    let _ = writeln!(yaml, "occupied_thresh: 0.65");
    let _ = writeln!(yaml, "free_thresh: 0.25");
    let _ = writeln!(yaml, "energymap_cost_top_j_per_m: {top}");
    let _ = writeln!(yaml, "energymap_j_per_m_per_level: {level}");
    Ok(Nav2Map {
        pgm,
        yaml,
        j_per_m_per_level: level,
        top_j_per_m: top,
        occupied,
        unknown,
    })
}

/// A pose in the map frame: position (m) and heading (rad, from x towards y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose2 {
    /// Map-frame x (m).
    pub x: f64,
    /// Map-frame y (m).
    pub y: f64,
    /// Heading (rad), anticlockwise from x; written as a quaternion about z.
    pub yaw: f64,
}

/// Poses along `points`, each facing the next (the last keeps the heading it arrived with).
pub fn poses_along(points: &[(f64, f64)]) -> Vec<Pose2> {
    let mut yaw = 0.0;
    (0..points.len())
        .map(|i| {
            if let Some(next) = points.get(i + 1) {
                let (dx, dy) = (next.0 - points[i].0, next.1 - points[i].1);
                if dx != 0.0 || dy != 0.0 {
                    yaw = dy.atan2(dx);
                }
            }
            Pose2 {
                x: points[i].0,
                y: points[i].1,
                yaw,
            }
        })
        .collect()
}

/// The waypoint file of the Nav2 RViz panel ("Save WPs" / "Load WPs"): `waypoints:` then
/// `waypointN: {pose: [x, y, z], orientation: [x, y, z, w]}`.
pub fn waypoints_yaml(poses: &[Pose2]) -> String {
    let mut yaml = String::from("waypoints:\n");
    for (i, p) in poses.iter().enumerate() {
        let (qz, qw) = ((p.yaw / 2.0).sin(), (p.yaw / 2.0).cos());
        let _ = writeln!(
            yaml,
            "  waypoint{i}:\n    pose: [{}, {}, 0.0]\n    orientation: [0.0, 0.0, {qz}, {qw}]",
            p.x, p.y
        );
    }
    yaml
}

/// The ROS 2 definition of `nav_msgs/msg/Path` with its dependencies, as rosbag2 stores it
/// (`ros2msg` schema encoding).
const PATH_SCHEMA: &str = "\
std_msgs/Header header
geometry_msgs/PoseStamped[] poses

================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id

================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec

================================================================================
MSG: geometry_msgs/PoseStamped
std_msgs/Header header
Pose pose

================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation

================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z

================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
";

/// One `nav_msgs/msg/Path` message in CDR.
pub fn path_cdr(poses: &[Pose2], frame_id: &str, stamp_ns: i64) -> Vec<u8> {
    let (sec, nanosec) = (
        stamp_ns.div_euclid(1_000_000_000) as i32,
        stamp_ns.rem_euclid(1_000_000_000) as u32,
    );
    let mut w = CdrWriter::new();
    let header = |w: &mut CdrWriter| {
        w.i32(sec);
        w.u32(nanosec);
        w.string(frame_id);
    };
    header(&mut w);
    w.u32(poses.len() as u32);
    for p in poses {
        header(&mut w);
        for v in [
            p.x,
            p.y,
            0.0,
            0.0,
            0.0,
            (p.yaw / 2.0).sin(),
            (p.yaw / 2.0).cos(),
        ] {
            w.f64(v);
        }
    }
    w.finish()
}

/// An MCAP file (ROS 2 profile) holding the path as one message on `topic`.
pub fn path_mcap(poses: &[Pose2], frame_id: &str, topic: &str, stamp_ns: i64) -> Result<Vec<u8>> {
    let mcap = |e: mcap::McapError| RosError::Export {
        what: "path MCAP".into(),
        message: e.to_string(),
    };
    let options = mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("energymap ", env!("CARGO_PKG_VERSION")));
    let mut writer = mcap::Writer::with_options(Cursor::new(Vec::new()), options).map_err(mcap)?;
    let schema = writer
        .add_schema("nav_msgs/msg/Path", "ros2msg", PATH_SCHEMA.as_bytes())
        .map_err(mcap)?;
    let channel = writer
        .add_channel(schema, topic, "cdr", &BTreeMap::new())
        .map_err(mcap)?;
    let time = stamp_ns.max(0) as u64;
    writer
        .write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: 1,
                log_time: time,
                publish_time: time,
            },
            &path_cdr(poses, frame_id, stamp_ns),
        )
        .map_err(mcap)?;
    writer.finish().map_err(mcap)?;
    Ok(writer.into_inner().into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(w: usize, h: usize) -> MapFrame {
        MapFrame {
            resolution_m: 0.5,
            origin: (100.0, 200.0),
            width: w,
            height: h,
        }
    }

    #[test]
    fn cells_are_proportional_to_energy_walls_occupied_and_gaps_unknown() {
        let scaling = CostScaling {
            top_j_per_m: Some(198.0),
            threshold_j_per_m: Some(1000.0),
            nan: NanMeans::Occupied,
        };
        let m = nav2_map(
            &[0.0, 99.0, 198.0, 500.0, f32::NAN, 2000.0],
            &frame(3, 2),
            "m.pgm",
            &scaling,
        )
        .unwrap();
        let header = b"P5\n3 2\n255\n".len();
        assert_eq!(&m.pgm[header..], &[0, 50, 99, 99, OCCUPIED, OCCUPIED]);
        assert_eq!(m.occupied, 2);
        let unknown = CostScaling {
            nan: NanMeans::Unknown,
            ..scaling
        };
        let m = nav2_map(&[1.0, f32::NAN], &frame(2, 1), "m.pgm", &unknown).unwrap();
        assert_eq!(m.pgm.last(), Some(&UNKNOWN));
        assert!(m.yaml.contains("mode: raw") && m.yaml.contains("origin: [100, 200, 0.0]"));
    }

    #[test]
    fn bad_values_are_refused_by_pixel() {
        let s = CostScaling {
            top_j_per_m: None,
            threshold_j_per_m: None,
            nan: NanMeans::Occupied,
        };
        let e = nav2_map(&[1.0, -3.0], &frame(2, 1), "m.pgm", &s).unwrap_err();
        assert!(e.to_string().contains("pixel (1, 0)"), "{e}");
        assert!(nav2_map(&[1.0], &frame(2, 1), "m.pgm", &s).is_err());
    }

    #[test]
    fn the_map_frame_counts_rows_up_from_the_lower_left_corner() {
        let f = frame(4, 2);
        assert_eq!(f.centre(0.0, 1.0), (100.25, 200.25));
        assert_eq!(f.centre(3.0, 0.0), (101.75, 200.75));
    }

    #[test]
    fn poses_face_the_next_point() {
        let p = poses_along(&[(0.0, 0.0), (0.0, 1.0), (0.0, 1.0)]);
        assert!((p[0].yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(p[2].yaw, p[1].yaw);
        assert!(waypoints_yaml(&p).starts_with("waypoints:\n  waypoint0:\n    pose: [0, 0, 0.0]"));
    }
}
