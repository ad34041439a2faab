//! The format-independent records every log reader yields, and the [`LogReader`] trait.
//!
//! A log is a time-ordered stream of [`LogRecord`]s: laser scans ([`ScanRecord`]) and odometry
//! poses ([`OdomRecord`]), with stamps in seconds. The CARMEN reader ([`crate::carmen`]) and the
//! MCAP reader ([`crate::mcap`]) both implement [`LogReader`], so the CLI and the Python
//! bindings replay either through the same loop:
//!
//! ```no_run
//! use fsg_io::{open_log, LogRecord, OpenOptions};
//! let mut log = open_log("intel.clf.bz2".as_ref(), &OpenOptions::default()).unwrap();
//! for rec in &mut log {
//!     match rec {
//!         Ok(LogRecord::Scan(s)) => println!("scan at {} s with {} beams", s.stamp, s.ranges.len()),
//!         Ok(LogRecord::Odometry(o)) => println!("odometry at {} s", o.stamp),
//!         Err(e) => eprintln!("skipped: {e}"), // malformed record; reading goes on
//!     }
//! }
//! println!("{}", log.summary());
//! ```
//!
//! Errors are per record: a malformed line or message is reported with its position and the
//! reader carries on with the next one. An error that ends the stream (a truncated compressed
//! file, an unreadable MCAP chunk) is reported once, after every record that could be read.

use std::collections::BTreeMap;
use std::fmt;

use fsg_core::Pose2;
use nalgebra::Matrix3;

/// A pose with its time stamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StampedPose {
    /// Time stamp (s), in the time base of the log (CARMEN: `ipc_timestamp`).
    pub stamp: f64,
    /// The pose (m, m, rad).
    pub pose: Pose2,
}

impl StampedPose {
    /// A stamped pose.
    pub fn new(stamp: f64, pose: Pose2) -> Self {
        StampedPose { stamp, pose }
    }
}

/// Which sensor of the log a scan comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ScanSource {
    /// CARMEN `FLASER` (old-style front laser).
    FrontLaser,
    /// CARMEN `RLASER` (old-style rear laser).
    RearLaser,
    /// CARMEN `ROBOTLASERk` (new style, with laser and robot pose); `k` as in the message name.
    RobotLaser(u8),
    /// CARMEN `RAWLASERk` (new style, no pose); `k` as in the message name.
    RawLaser(u8),
    /// An MCAP channel, by its channel id.
    McapChannel(u16),
}

/// One laser scan as logged: raw ranges, angles, and the poses the log attaches to it.
///
/// Ranges are kept as logged. Readings that are not ranges (the LMS 200 error codes that
/// classic CARMEN logs carry as 81.83 / 81.91 m, a writer's cap, ROS `±Inf`/`NaN`) are **not**
/// removed here: a reading is invalid when it is not finite, below [`ScanRecord::range_min`]
/// or at or above [`ScanRecord::range_max`] (REP 117 semantics; [`ScanRecord::is_valid_range`]).
/// For the LMS 200 uncertainty model, pass the ranges to `fsg_core::Scan::fill_from_ranges`
/// with a `SensorModel` in the scanner's range mode (`RangeMode::Cm80` for the classic CARMEN
/// logs, whose code 1FF7h reads 81.83 m).
#[derive(Debug, Clone, PartialEq)]
pub struct ScanRecord {
    /// Time of the scan (s): CARMEN `ipc_timestamp`, MCAP/ROS `header.stamp`. Ground-truth
    /// relation files refer to scans by this stamp.
    pub stamp: f64,
    /// Secondary time (s): CARMEN `logger_timestamp` (seconds since the logger started), MCAP
    /// `log_time`; `None` when the log has none (CARMEN integer timestamp style).
    pub logger_stamp: Option<f64>,
    /// Which sensor produced the scan.
    pub source: ScanSource,
    /// Bearing of the first beam in the laser frame (rad, counter-clockwise, 0 along +x).
    pub angle_min: f64,
    /// Angle between consecutive beams (rad); beam `i` is at `angle_min + i·angle_increment`.
    pub angle_increment: f64,
    /// Smallest valid range (m); readings below it are invalid.
    pub range_min: f64,
    /// Readings at or above this value are not ranges (m). CARMEN `ROBOTLASER1`: its
    /// `maximum_range` field; `FLASER`: [`crate::carmen::CarmenConfig::old_style_range_max_m`].
    pub range_max: f64,
    /// Raw ranges (m), in angular order.
    pub ranges: Vec<f32>,
    /// Intensities / remissions (device units); empty when the log has none.
    pub intensities: Vec<f32>,
    /// Location of the laser in the robot frame `x_RL` (m, m, rad): CARMEN `ROBOTLASER1`
    /// `robot_pose ⊖ laser_pose` rotated into the robot, `FLASER`/`RLASER` the
    /// `robot_front/rearlaser_offset` parameter (x only), MCAP the `/tf_static` transform
    /// when known; identity otherwise.
    pub laser_offset: Pose2,
    /// The robot's odometry pose at the scan (m, m, rad), when the log attaches one
    /// (CARMEN `FLASER` `odom_x odom_y odom_theta`, `ROBOTLASER1` `robot_pose`).
    pub odom: Option<Pose2>,
    /// The pose the log writes beside the scan (m, m, rad): CARMEN `FLASER` `x y theta`
    /// (the laser pose; equal to the odometry in raw logs, a corrected pose in corrected
    /// logs), `ROBOTLASER1` `laser_pose`. `None` when absent.
    pub logged_pose: Option<Pose2>,
}

impl ScanRecord {
    /// Bearing of beam `i` (rad).
    #[inline]
    pub fn bearing(&self, i: usize) -> f64 {
        self.angle_min + i as f64 * self.angle_increment
    }

    /// True when `r` (m) is a range under this scan's limits: finite, `≥ range_min` and
    /// `< range_max`.
    #[inline]
    pub fn is_valid_range(&self, r: f32) -> bool {
        let r = f64::from(r);
        r.is_finite() && r >= self.range_min && r < self.range_max
    }

    /// Number of valid ranges under [`ScanRecord::is_valid_range`].
    pub fn valid_count(&self) -> usize {
        self.ranges
            .iter()
            .filter(|&&r| self.is_valid_range(r))
            .count()
    }
}

/// One odometry pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdomRecord {
    /// Time (s), in the time base of the scans' [`ScanRecord::stamp`].
    pub stamp: f64,
    /// Secondary time (s): CARMEN `logger_timestamp`, MCAP `log_time`; `None` when absent.
    pub logger_stamp: Option<f64>,
    /// The robot's pose in the odometry frame (m, m, rad).
    pub pose: Pose2,
    /// Translational velocity (m/s), when logged.
    pub tv: Option<f64>,
    /// Rotational velocity (rad/s), when logged.
    pub rv: Option<f64>,
    /// Covariance of `(x, y, θ)` (m², m·rad, rad²), additive in the odometry frame, when logged
    /// (ROS `nav_msgs/Odometry`); `None` for CARMEN.
    pub covariance: Option<Matrix3<f64>>,
}

/// A record of a log.
#[derive(Debug, Clone, PartialEq)]
pub enum LogRecord {
    /// A laser scan.
    Scan(ScanRecord),
    /// An odometry pose.
    Odometry(OdomRecord),
}

impl LogRecord {
    /// The record's time stamp (s).
    pub fn stamp(&self) -> f64 {
        match self {
            LogRecord::Scan(s) => s.stamp,
            LogRecord::Odometry(o) => o.stamp,
        }
    }
}

/// What a reader has seen so far.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadSummary {
    /// Scans yielded.
    pub scans: u64,
    /// Odometry records yielded.
    pub odometry: u64,
    /// Records (lines, messages) that gave an error.
    pub errors: u64,
    /// Records skipped because the reader does not use them, by message type or topic
    /// (CARMEN `PARAM`, `SYNC`, `TRUEPOS`, unknown types; MCAP unselected topics).
    pub skipped: BTreeMap<String, u64>,
    /// Free-form notes on what the reader detected (timestamp style, selected topics).
    pub notes: Vec<String>,
}

impl ReadSummary {
    /// Counts one skipped record of `kind`.
    pub(crate) fn skip(&mut self, kind: &str) {
        if let Some(n) = self.skipped.get_mut(kind) {
            *n += 1;
        } else {
            self.skipped.insert(kind.to_owned(), 1);
        }
    }
}

impl fmt::Display for ReadSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} scans, {} odometry, {} errors",
            self.scans, self.odometry, self.errors
        )?;
        if !self.skipped.is_empty() {
            write!(f, "; skipped:")?;
            for (k, n) in &self.skipped {
                write!(f, " {k}×{n}")?;
            }
        }
        for n in &self.notes {
            write!(f, "; {n}")?;
        }
        Ok(())
    }
}

/// A log reader: records (or per-record errors) in log order, and what it saw.
///
/// `Box<dyn LogReader>` and `&mut dyn LogReader` are iterators of
/// `Result<LogRecord, LogError>`; an `Err` item is one bad record, and reading goes on.
pub trait LogReader {
    /// The next record, an error for one bad record, or `None` at the end of the log.
    fn next_record(&mut self) -> Option<Result<LogRecord, crate::LogError>>;

    /// Counts and notes so far (complete once the reader is exhausted).
    fn summary(&self) -> ReadSummary;
}

impl Iterator for dyn LogReader + '_ {
    type Item = Result<LogRecord, crate::LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_record()
    }
}

impl Iterator for dyn LogReader + Send + '_ {
    type Item = Result<LogRecord, crate::LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_record()
    }
}

/// Records for the unit tests of the stages that rework a log's records.
#[cfg(test)]
pub(crate) mod fixtures {
    use super::*;

    /// A one-beam scan at `t` (s) with its own odometry `odom`.
    pub fn scan(t: f64, odom: Option<Pose2>) -> LogRecord {
        LogRecord::Scan(ScanRecord {
            stamp: t,
            logger_stamp: None,
            source: ScanSource::McapChannel(0),
            angle_min: 0.0,
            angle_increment: 0.01,
            range_min: 0.0,
            range_max: 8.0,
            ranges: vec![1.0],
            intensities: Vec::new(),
            laser_offset: Pose2::IDENTITY,
            odom,
            logged_pose: None,
        })
    }

    /// An odometry record of pose `p` at `t` (s), no velocities.
    pub fn odometry(t: f64, p: Pose2) -> LogRecord {
        LogRecord::Odometry(OdomRecord {
            stamp: t,
            logger_stamp: None,
            pose: p,
            tv: None,
            rv: None,
            covariance: None,
        })
    }
}
