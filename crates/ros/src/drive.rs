//! A drive read from a recording: battery readings and positions, two streams at their own
//! rates, joined on the messages' header stamps (when the sensor measured, not when the bag
//! received). Each battery reading gets the position linearly interpolated between the two
//! position messages around its stamp; readings before the first or after the last position
//! have no place and are dropped (and counted).
//!
//! The join streams: it holds only the readings and positions between the two topics' latest
//! stamps, whatever the recording's length.

use std::collections::VecDeque;
use std::path::PathBuf;

use crate::bag::{BagInfo, Recording};
use crate::error::RosError;
use crate::msgs::{self, MessageType};

/// Which topics to read; `None` picks the one topic of a matching type.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DriveTopics {
    /// The battery topic (`--power-topic`), a `sensor_msgs/msg/BatteryState`.
    pub power: Option<String>,
    /// The position topic (`--pose-topic`): odometry, a pose or a GPS fix.
    pub pose: Option<String>,
}

/// One battery reading with its interpolated position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveSample {
    /// Seconds since the first placed battery reading's stamp.
    pub time_s: f64,
    /// Metres in the pose topic's frame, or longitude for a GPS fix (degrees).
    pub x: f64,
    /// Metres in the pose topic's frame, or latitude for a GPS fix (degrees).
    pub y: f64,
    /// Battery voltage (V).
    pub voltage_v: f64,
    /// As logged: ROS's BatteryState counts discharge as negative.
    pub current_a: f64,
    /// 1-based number of the battery message on its topic.
    pub message: usize,
}

/// What the positions are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseUnits {
    /// Metres in the message's frame (odometry, poses).
    FrameMetres,
    /// WGS84 longitude (x) and latitude (y), degrees (a GPS fix).
    LonLat,
}

/// A topic chosen for the drive.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicChoice {
    /// The topic's name.
    pub topic: String,
    /// Its type, which decides how its messages are decoded.
    pub message_type: MessageType,
    /// Messages on it.
    pub messages: usize,
}

/// What the join did.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveReport {
    /// The recording read.
    pub path: PathBuf,
    /// The battery topic.
    pub power: TopicChoice,
    /// The position topic.
    pub pose: TopicChoice,
    /// What the samples' x and y are.
    pub units: PoseUnits,
    /// Samples handed on: battery readings with a position.
    pub samples: usize,
    /// Battery readings stamped before the first position, or after the last.
    pub before_first_pose: usize,
    /// Battery readings stamped after the last position, left unplaced at the end.
    pub after_last_pose: usize,
    /// Fixes without a position (status "no fix", or NaN).
    pub no_fix: usize,
    /// The first placed battery reading's header stamp (ns), time zero of the samples.
    pub origin_ns: i64,
}

/// The topics a drive is read from, chosen before reading.
#[derive(Debug, Clone, PartialEq)]
pub struct Drive {
    /// The battery topic.
    pub power: TopicChoice,
    /// The position topic.
    pub pose: TopicChoice,
    /// What its positions are: degrees for a GPS fix, else metres in the message's frame.
    pub units: PoseUnits,
}

/// Picks the battery and position topics of a listed recording: the ones named, or the only
/// one of a fitting type, refusing a topic without messages or not in CDR.
pub fn choose_drive(info: &BagInfo, topics: &DriveTopics) -> Result<Drive, RosError> {
    let power = choose(info, topics.power.as_deref(), false)?;
    let pose = choose(info, topics.pose.as_deref(), true)?;
    let units = if pose.message_type == MessageType::NavSatFix {
        PoseUnits::LonLat
    } else {
        PoseUnits::FrameMetres
    };
    Ok(Drive { power, pose, units })
}

/// Reads `drive` from `bag` in one pass, handing each sample to `sink` in stamp order.
pub fn read_drive<E: From<RosError>>(
    bag: &Recording,
    drive: &Drive,
    mut sink: impl FnMut(DriveSample) -> Result<(), E>,
) -> Result<DriveReport, E> {
    let (power, pose) = (&drive.power, &drive.pose);
    let mut join = StampJoin::new(bag.path().to_path_buf(), &power.topic, &pose.topic);
    bag.for_each(|m| -> Result<(), E> {
        let bad = |index: usize, e: crate::cdr::CdrError| RosError::BadMessage {
            path: bag.path().to_path_buf(),
            topic: m.topic.to_string(),
            index,
            message: format!("{} does not decode: {e}", m.type_name),
        };
        if m.topic == power.topic {
            let index = join.power_count + 1;
            let p = msgs::power(m.data).map_err(|e| bad(index, e))?;
            join.power(p, &mut sink)
        } else if m.topic == pose.topic {
            let index = join.pose_count + 1;
            let p = msgs::position(pose.message_type, m.data).map_err(|e| bad(index, e))?;
            join.pose(p, &mut sink)
        } else {
            Ok(())
        }
    })?;
    Ok(DriveReport {
        path: bag.path().to_path_buf(),
        power: power.clone(),
        pose: pose.clone(),
        units: drive.units,
        samples: join.samples,
        before_first_pose: join.before,
        after_last_pose: join.pending.len(),
        no_fix: join.no_fix,
        origin_ns: join.origin_ns.unwrap_or(0),
    })
}

/// The topic named, or the only one of a fitting type.
fn choose(info: &BagInfo, named: Option<&str>, pose: bool) -> Result<TopicChoice, RosError> {
    let what = if pose { "position" } else { "battery" };
    let flag = if pose {
        "--pose-topic"
    } else {
        "--power-topic"
    };
    let fits = |ty: Option<MessageType>| ty.is_some_and(|t| t.is_pose() == pose);
    let wanted: Vec<String> = MessageType::ALL
        .into_iter()
        .filter(|t| t.is_pose() == pose)
        .map(|t| t.name().to_string())
        .collect();
    let candidates: Vec<_> = match named {
        Some(name) => {
            let Some(t) = info.topics.iter().find(|t| t.name == name) else {
                return Err(RosError::NoTopic {
                    path: info.path.clone(),
                    message: format!(
                        "{flag} {name}: no such topic (the recording has {})",
                        list(info.topics.iter().map(|t| t.name.clone()))
                    ),
                });
            };
            if !fits(MessageType::of(&t.type_name)) {
                return Err(RosError::Topic {
                    path: info.path.clone(),
                    topic: name.into(),
                    message: format!(
                        "{flag}: its type {} is not a {what} type ({})",
                        t.type_name,
                        wanted.join(", ")
                    ),
                });
            }
            vec![t]
        }
        None => info
            .topics
            .iter()
            .filter(|t| fits(MessageType::of(&t.type_name)))
            .collect(),
    };
    match candidates[..] {
        [t] => {
            if t.encoding != "cdr" {
                return Err(RosError::Topic {
                    path: info.path.clone(),
                    topic: t.name.clone(),
                    message: format!("its messages are '{}', not CDR", t.encoding),
                });
            }
            if t.count == 0 {
                return Err(RosError::Topic {
                    path: info.path.clone(),
                    topic: t.name.clone(),
                    message: "no messages recorded on it".into(),
                });
            }
            Ok(TopicChoice {
                topic: t.name.clone(),
                message_type: MessageType::of(&t.type_name).expect("fits"),
                messages: t.count as usize,
            })
        }
        [] => Err(RosError::NoTopic {
            path: info.path.clone(),
            message: format!(
                "no {what} topic: none of type {} (the recording has {})",
                wanted.join(", "),
                list(
                    info.topics
                        .iter()
                        .map(|t| format!("{} [{}]", t.name, t.type_name))
                )
            ),
        }),
        _ => Err(RosError::NoTopic {
            path: info.path.clone(),
            message: format!(
                "several {what} topics ({}): choose one with {flag}",
                list(candidates.iter().map(|t| t.name.clone()))
            ),
        }),
    }
}

fn list(items: impl Iterator<Item = String>) -> String {
    let v: Vec<String> = items.collect();
    if v.is_empty() {
        "no topics".into()
    } else {
        v.join(", ")
    }
}

/// The streaming join of battery readings to positions, fed message by message in the
/// recording's order (each topic's stamps strictly increasing, the two topics interleaved
/// however the bag received them).
pub struct StampJoin {
    path: PathBuf,
    power_topic: String,
    pose_topic: String,
    origin_ns: Option<i64>,
    /// Positions from the one before the oldest reading still to place, oldest first.
    poses: VecDeque<(i64, f64, f64)>,
    /// Readings stamped after the newest position, waiting for the next one.
    pending: VecDeque<(i64, f32, f32, usize)>,
    last_power_ns: Option<i64>,
    last_pose_ns: Option<i64>,
    power_count: usize,
    pose_count: usize,
    samples: usize,
    before: usize,
    no_fix: usize,
}

impl StampJoin {
    /// A join for the recording at `path` (named in errors) of the two topics.
    pub fn new(path: PathBuf, power_topic: &str, pose_topic: &str) -> Self {
        Self {
            path,
            power_topic: power_topic.into(),
            pose_topic: pose_topic.into(),
            origin_ns: None,
            poses: VecDeque::new(),
            pending: VecDeque::new(),
            last_power_ns: None,
            last_pose_ns: None,
            power_count: 0,
            pose_count: 0,
            samples: 0,
            before: 0,
            no_fix: 0,
        }
    }

    fn backwards(&self, topic: &str, index: usize, from: i64, to: i64) -> RosError {
        RosError::ClockBackwards {
            path: self.path.clone(),
            topic: topic.into(),
            index,
            from_s: from as f64 * 1e-9,
            to_s: to as f64 * 1e-9,
        }
    }

    /// The next battery reading.
    pub fn power<E: From<RosError>>(
        &mut self,
        p: msgs::Power,
        sink: &mut impl FnMut(DriveSample) -> Result<(), E>,
    ) -> Result<(), E> {
        self.power_count += 1;
        if let Some(last) = self.last_power_ns
            && p.stamp_ns <= last
        {
            let topic = self.power_topic.clone();
            return Err(self
                .backwards(&topic, self.power_count, last, p.stamp_ns)
                .into());
        }
        self.last_power_ns = Some(p.stamp_ns);
        let reading = (p.stamp_ns, p.voltage_v, p.current_a, self.power_count);
        match self.poses.back() {
            Some(&(t, _, _)) if self.pending.is_empty() && p.stamp_ns <= t => {
                self.place(reading, sink)
            }
            _ => {
                self.pending.push_back(reading);
                Ok(())
            }
        }
    }

    /// The next position.
    pub fn pose<E: From<RosError>>(
        &mut self,
        p: msgs::Position,
        sink: &mut impl FnMut(DriveSample) -> Result<(), E>,
    ) -> Result<(), E> {
        self.pose_count += 1;
        let Some((x, y)) = p.xy else {
            self.no_fix += 1;
            return Ok(());
        };
        if let Some(last) = self.last_pose_ns
            && p.stamp_ns <= last
        {
            let topic = self.pose_topic.clone();
            return Err(self
                .backwards(&topic, self.pose_count, last, p.stamp_ns)
                .into());
        }
        self.last_pose_ns = Some(p.stamp_ns);
        self.poses.push_back((p.stamp_ns, x, y));
        while let Some(&reading) = self.pending.front() {
            if reading.0 > p.stamp_ns {
                break;
            }
            self.pending.pop_front();
            self.place(reading, sink)?;
        }
        Ok(())
    }

    /// Samples handed on, and readings before the first position and (so far) after the last.
    pub fn counts(&self) -> (usize, usize, usize) {
        (self.samples, self.before, self.pending.len())
    }

    /// Hands on a reading stamped no later than the newest position.
    fn place<E: From<RosError>>(
        &mut self,
        (t, voltage, current, message): (i64, f32, f32, usize),
        sink: &mut impl FnMut(DriveSample) -> Result<(), E>,
    ) -> Result<(), E> {
        // The first position after t, or at it.
        let k = self.poses.partition_point(|&(pt, _, _)| pt < t);
        let (x, y) = match (k.checked_sub(1).map(|i| self.poses[i]), self.poses.get(k)) {
            (_, Some(&(t1, x1, y1))) if t1 == t => (x1, y1),
            (Some((t0, x0, y0)), Some(&(t1, x1, y1))) => {
                let f = (t - t0) as f64 / (t1 - t0) as f64;
                (x0 + (x1 - x0) * f, y0 + (y1 - y0) * f)
            }
            _ => {
                self.before += 1;
                return Ok(());
            }
        };
        // Readings only move forward: positions before this one's left neighbour are done.
        self.poses.drain(..k.saturating_sub(1));
        self.samples += 1;
        let origin = *self.origin_ns.get_or_insert(t);
        sink(DriveSample {
            time_s: (t - origin) as f64 * 1e-9,
            x,
            y,
            voltage_v: voltage as f64,
            current_a: current as f64,
            message,
        })
    }
}
