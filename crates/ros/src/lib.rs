//! ROS 2 interoperability without ROS installed: rosbag2 recordings read in either storage
//! (MCAP, the default since Iron, and sqlite3), the CDR messages a field robot logs decoded
//! (battery, odometry, GPS and poses), and energy maps and paths written as Nav2 reads them.
//!
//! A recording streams past once per pass, whatever its length: memory holds one MCAP chunk or
//! one sqlite row at a time.
//!
//! ```no_run
//! use energymap_ros::{DriveTopics, Recording, choose_drive, read_drive};
//!
//! let bag = Recording::open("field_run".as_ref())?;
//! let drive = choose_drive(&bag.info()?, &DriveTopics::default())?;
//! let report = read_drive(&bag, &drive, |s| -> Result<(), energymap_ros::RosError> {
//!     println!("{:.3} s at ({}, {}): {} W", s.time_s, s.x, s.y, s.voltage_v * s.current_a);
//!     Ok(())
//! })?;
//! println!("{} samples from {} and {}", report.samples, report.power.topic, report.pose.topic);
//! # Ok::<(), energymap_ros::RosError>(())
//! ```

pub mod bag;
pub mod cdr;
pub mod drive;
pub mod error;
pub mod msgs;
pub mod nav2;

pub use bag::{BagInfo, Recording, Storage, TopicInfo};
pub use drive::{
    Drive, DriveReport, DriveSample, DriveTopics, PoseUnits, StampJoin, TopicChoice, choose_drive,
    read_drive,
};
pub use error::{Result, RosError};
pub use msgs::MessageType;
