//! Any log this crate reads (CARMEN above all) → a ROS 2 MCAP log (`fsg-cli convert`).
//!
//! | topic | type | content |
//! | --- | --- | --- |
//! | `/scan` | `sensor_msgs/msg/LaserScan`, frame `laser` | every scan: its own `angle_min`, `angle_increment`, `range_min` and, as `range_max`, the largest `f32` below the record's exclusive limit ([`LaserScan::from_record`]); ranges as logged |
//! | `/odom` | `nav_msgs/msg/Odometry`, `odom` → `base_link` | the odometry pose (below), twist `(tv, 0, rv)` when logged |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | `odom → base_link`, the same pose |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | `base_link → laser`: the first scan's laser offset |
//!
//! Odometry: when the scans carry their own (CARMEN `FLASER` `odom_x odom_y odom_theta`,
//! `ROBOTLASER1` `robot_pose`), each scan's pose is published at the scan's stamp, right after
//! the scan, and separate odometry records (`ODOM`) are left out: a reader that interpolates the
//! odometry at the scan stamps then finds exactly the logged pose. Otherwise (`RAWLASER` logs,
//! and logs whose scans carry a held copy of the latest odometry record with acquisition stamps,
//! [`crate::retime`]) the odometry records are published as they come. The choice is made on the
//! first scan.
//!
//! Stamps: `header.stamp` is the logged stamp (CARMEN `ipc_timestamp`, to the nanosecond);
//! `log_time` is made non-decreasing ([`WriterOptions::monotonic_log_time`]) so the file keeps
//! the log's order where its stamps go back.
//!
//! Bad records are skipped and counted; an error that ends the input (a truncated compressed
//! log) still leaves a complete, readable MCAP of what was read, and is returned in
//! [`ConvertSummary::fatal`].

use std::path::Path;

use fsg_core::Pose2;
use nalgebra::Matrix3;

use crate::mcap::msgs::{Header, LaserScan, Odometry, Time, Transform};
use crate::mcap::{McapError, McapWriter, WriterOptions};
use crate::record::{LogRecord, OdomRecord};
use crate::retime::Retime;
use crate::LogReader;

/// Names used in the converted file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConvertOptions {
    /// Scan topic. Default `/scan` (`formats.md` §4).
    pub scan_topic: String,
    /// Odometry topic. Default `/odom`.
    pub odom_topic: String,
    /// Frame of the scans. Default `laser`.
    pub laser_frame: String,
    /// Odometry frame. Default `odom` (REP 105).
    pub odom_frame: String,
    /// Robot frame. Default `base_link` (REP 105).
    pub base_frame: String,
    /// zstd chunks. Default true.
    pub zstd: bool,
}

impl Default for ConvertOptions {
    fn default() -> Self {
        ConvertOptions {
            scan_topic: "/scan".into(),
            odom_topic: "/odom".into(),
            laser_frame: "laser".into(),
            odom_frame: "odom".into(),
            base_frame: "base_link".into(),
            zstd: true,
        }
    }
}

/// What a conversion did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ConvertSummary {
    /// Scans written.
    pub scans: u64,
    /// Odometry messages written.
    pub odometry: u64,
    /// Odometry records left out because the scans carry their own.
    pub odometry_records_left_out: u64,
    /// The scans' own odometry was a held copy of the odometry records, dropped so that the
    /// records are published and interpolated at the scan stamps ([`crate::retime`]).
    pub odometry_retimed: bool,
    /// Records that did not read (skipped), and the first few of their errors.
    pub bad_records: u64,
    /// The first errors of bad records (at most 5).
    pub first_errors: Vec<String>,
    /// The error that ended the input early (truncated or corrupt file), if any.
    pub fatal: Option<String>,
}

fn header(stamp: f64, frame: &str) -> Header {
    Header {
        stamp: Time::from_secs(stamp),
        frame_id: frame.to_owned(),
    }
}

struct Out<'a> {
    w: McapWriter,
    o: &'a ConvertOptions,
    summary: ConvertSummary,
}

impl Out<'_> {
    fn odometry(
        &mut self,
        stamp: f64,
        pose: Pose2,
        tv: Option<f64>,
        rv: Option<f64>,
        cov: Option<Matrix3<f64>>,
    ) -> Result<(), McapError> {
        let o = self.o;
        self.w.write_odometry(
            &o.odom_topic,
            &Odometry {
                header: header(stamp, &o.odom_frame),
                child_frame_id: o.base_frame.clone(),
                pose,
                covariance: cov.unwrap_or_else(Matrix3::zeros),
                twist: [tv.unwrap_or(0.0), 0.0, rv.unwrap_or(0.0)],
                twist_covariance: Matrix3::zeros(),
            },
        )?;
        self.w.write_tf(
            &[Transform {
                header: header(stamp, &o.odom_frame),
                child_frame_id: o.base_frame.clone(),
                pose,
            }],
            false,
        )?;
        self.summary.odometry += 1;
        Ok(())
    }
}

/// Converts every record of `reader` into a ROS 2 MCAP file at `out` (module docs). Errors
/// are those of writing; input errors are in the summary.
pub fn convert_to_mcap(
    reader: &mut (dyn LogReader + Send),
    out: &Path,
    options: &ConvertOptions,
) -> Result<ConvertSummary, McapError> {
    let w = McapWriter::create(
        out,
        &WriterOptions {
            zstd: options.zstd,
            monotonic_log_time: true,
            ..WriterOptions::default()
        },
    )?;
    let mut out = Out {
        w,
        o: options,
        summary: ConvertSummary::default(),
    };
    // Odometry records seen before the first scan, and whether scans carry their own.
    let mut early: Vec<OdomRecord> = Vec::new();
    let mut scan_odometry: Option<bool> = None;
    // Held odometry is dropped where the scans are to get it at their stamps, so that the
    // odometry records are published and a replay of the file interpolates them the same way.
    let mut records = Retime::new(std::iter::from_fn(|| reader.next_record()));
    for rec in records.by_ref() {
        match rec {
            Err(e) => {
                if e.ends_input() {
                    out.summary.fatal = Some(e.to_string());
                    break;
                }
                out.summary.bad_records += 1;
                if out.summary.first_errors.len() < 5 {
                    out.summary.first_errors.push(e.to_string());
                }
            }
            Ok(LogRecord::Odometry(o)) => match scan_odometry {
                None => early.push(o),
                Some(true) => out.summary.odometry_records_left_out += 1,
                Some(false) => out.odometry(o.stamp, o.pose, o.tv, o.rv, o.covariance)?,
            },
            Ok(LogRecord::Scan(s)) => {
                if scan_odometry.is_none() {
                    let own = s.odom.is_some();
                    scan_odometry = Some(own);
                    out.w.write_tf(
                        &[Transform {
                            header: header(s.stamp, &options.base_frame),
                            child_frame_id: options.laser_frame.clone(),
                            pose: s.laser_offset,
                        }],
                        true,
                    )?;
                    for o in std::mem::take(&mut early) {
                        if own {
                            out.summary.odometry_records_left_out += 1;
                        } else {
                            out.odometry(o.stamp, o.pose, o.tv, o.rv, o.covariance)?;
                        }
                    }
                }
                out.w.write_scan(
                    &options.scan_topic,
                    &LaserScan::from_record(&s, &options.laser_frame),
                )?;
                out.summary.scans += 1;
                if scan_odometry == Some(true) {
                    if let Some(p) = s.odom {
                        out.odometry(s.stamp, p, None, None, None)?;
                    }
                }
            }
        }
    }
    out.summary.odometry_retimed = records.decision().is_some_and(|d| d.retimed);
    // A log of odometry alone.
    for o in early {
        out.odometry(o.stamp, o.pose, o.tv, o.rv, o.covariance)?;
    }
    let Out { w, summary, .. } = out;
    w.finish()?;
    Ok(summary)
}
