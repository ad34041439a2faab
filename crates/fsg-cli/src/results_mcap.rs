//! `results.mcap` of the results folder: a ros2-profile MCAP (`formats.md` §4) that Foxglove,
//! rosbags and evo open. Written from the run's results alone, so it is deterministic.
//!
//! | topic | type | frame | content |
//! | --- | --- | --- | --- |
//! | `/scan` | LaserScan | `laser` | every processed scan (ranges as the sensor model read them, bias-corrected; invalid NaN) |
//! | `/scan_filtered` | LaserScan | `laser` | feature scans: only the beams of the extracted segments, the others NaN |
//! | `/slam/pose` | Odometry | `map` → `base_link` | the estimate of every scan with its 3×3 covariance |
//! | `/odom` | Odometry | `odom` → `base_link` | the wheel odometry, when the input had some |
//! | `/slam/path` | Path | `map` | the whole trajectory, once, at the last stamp |
//! | `/map_segments` | MarkerArray | `map` | the final map, one LINE_LIST, at the last stamp |
//! | `/fsg` | OccupancyGrid | `map` | the support grid S: `round(100·μ_S)`, −1 without evidence, cropped to the cells with evidence; at the first EKF step at least [`crate::run::GRID_PERIOD_S`] after the previous one, and at the end (paper mode) |
//! | `/map` | OccupancyGrid | `map` | the global occupancy grid (`docs/occupancy.md`): 100 occupied, 0 free, −1 unknown, once at the last stamp |
//! | `/tf` | TFMessage | | `map → odom` and `odom → base_link` per scan (without odometry: `odom = map`, the estimate as `odom → base_link`) |
//! | `/tf_static` | TFMessage | | `base_link → laser` (the mount) |
//!
//! `scan_time` and `time_increment` are 0 (unknown; interlaced LMS scans have no single
//! `time_increment`, `formats.md` §5.1).

use anyhow::Context;
use std::path::Path;

use fsg_core::{Pose2, ScanEstimate};
use fsg_io::mcap::msgs::{
    Header, LaserScan, OccupancyGrid, Odometry, Path as PathMsg, Time, Transform,
};
use fsg_io::mcap::{McapWriter, WriterOptions};
use nalgebra::Matrix3;

use crate::run::{RunResult, ScanTrace};

pub fn header(stamp: f64, frame: &str) -> Header {
    Header {
        stamp: Time::from_secs(stamp),
        frame_id: frame.to_owned(),
    }
}

pub fn tf(stamp: f64, parent: &str, child: &str, pose: Pose2) -> Transform {
    Transform {
        header: header(stamp, parent),
        child_frame_id: child.to_owned(),
        pose,
    }
}

pub fn laser_scan(t: &ScanTrace, ranges: Vec<f32>) -> LaserScan {
    let n = ranges.len();
    LaserScan {
        header: header(t.stamp, "laser"),
        angle_min: t.angle_min as f32,
        angle_max: (t.angle_min + n.saturating_sub(1) as f64 * t.angle_increment) as f32,
        angle_increment: t.angle_increment as f32,
        time_increment: 0.0,
        scan_time: 0.0,
        range_min: 0.0,
        range_max: f32::MAX,
        ranges,
        intensities: Vec::new(),
    }
}

/// A snapshot of the support grid as `/fsg` carries it.
pub fn fsg_grid(g: &crate::run::GridSnapshot) -> OccupancyGrid {
    OccupancyGrid {
        header: header(g.stamp, "map"),
        resolution: g.resolution as f32,
        width: g.width,
        height: g.height,
        origin: Pose2::new(g.origin[0], g.origin[1], 0.0),
        data: g.data.clone(),
    }
}

fn write_grid(
    w: &mut McapWriter,
    g: &crate::run::GridSnapshot,
) -> Result<(), fsg_io::mcap::McapError> {
    w.write_grid("/fsg", &fsg_grid(g))
}

/// Writes `results.mcap` into `path`.
pub fn write_results_mcap(
    path: &Path,
    r: &RunResult,
    map: &fsg_core::map_consistency::OccupancyGrid,
) -> anyhow::Result<()> {
    let e = |e: fsg_io::mcap::McapError| anyhow::Error::new(e).context(path.display().to_string());
    let mut w = McapWriter::create(path, &WriterOptions::default()).map_err(e)?;
    // The estimates and the scans are both in scan order: read side by side.
    let mut estimates = r.by_index.iter().peekable();
    let back = |what: &str| format!("the run's {what} could not be read back");
    let first = r.scans.first_stamp().unwrap_or(0.0);
    w.write_tf(&[tf(first, "base_link", "laser", r.mount)], true)
        .map_err(e)?;
    let mut grids = r.grids.iter().peekable();
    for t in r.scans.iter() {
        let t = &t.with_context(|| back("scans"))?;
        while let Some(g) = grids.next_if(|g| g.as_ref().map_or(true, |g| g.scan <= t.index)) {
            write_grid(&mut w, &g.with_context(|| back("grid snapshots"))?).map_err(e)?;
        }
        let mut est: Option<ScanEstimate> = None;
        while let Some(x) = estimates.next_if(|x| x.as_ref().map_or(true, |x| x.index <= t.index)) {
            let x = x.with_context(|| back("estimates"))?;
            // An estimate of a scan not in the scan log is not drawn (as before).
            est = (x.index == t.index).then_some(x);
        }
        if let Some(est) = est {
            let (map_odom, odom_base) = match t.odometry {
                Some(o) => (est.pose.compose(&o.inverse()), o),
                None => (Pose2::IDENTITY, est.pose),
            };
            w.write_tf(
                &[
                    tf(t.stamp, "map", "odom", map_odom),
                    tf(t.stamp, "odom", "base_link", odom_base),
                ],
                false,
            )
            .map_err(e)?;
            w.write_odometry(
                "/slam/pose",
                &Odometry {
                    header: header(t.stamp, "map"),
                    child_frame_id: "base_link".into(),
                    pose: est.pose,
                    covariance: est.covariance,
                    twist: [0.0; 3],
                    twist_covariance: Matrix3::zeros(),
                },
            )
            .map_err(e)?;
        }
        if let Some(o) = t.odometry {
            w.write_odometry(
                "/odom",
                &Odometry {
                    header: header(t.stamp, "odom"),
                    child_frame_id: "base_link".into(),
                    pose: o,
                    covariance: Matrix3::zeros(),
                    twist: [0.0; 3],
                    twist_covariance: Matrix3::zeros(),
                },
            )
            .map_err(e)?;
        }
        w.write_scan("/scan", &laser_scan(t, t.ranges.clone()))
            .map_err(e)?;
        if let Some(kept) = &t.kept {
            let mut ranges = vec![f32::NAN; t.ranges.len()];
            for &b in kept {
                if let Some(x) = ranges.get_mut(b as usize) {
                    *x = t.ranges[b as usize];
                }
            }
            w.write_scan("/scan_filtered", &laser_scan(t, ranges))
                .map_err(e)?;
        }
    }
    for g in grids {
        write_grid(&mut w, &g.with_context(|| back("grid snapshots"))?).map_err(e)?;
    }
    let last = r.scans.last_stamp().unwrap_or(0.0);
    w.write_path(
        "/slam/path",
        &PathMsg {
            header: header(last, "map"),
            poses: crate::output::trajectory(r)?,
        },
    )
    .map_err(e)?;
    w.write_markers(
        "/map_segments",
        &crate::view::markers(last, r.map.iter().copied()),
    )
    .map_err(e)?;
    w.write_grid(
        "/map",
        &OccupancyGrid {
            header: header(last, "map"),
            resolution: map.resolution as f32,
            width: map.width,
            height: map.height,
            origin: Pose2::new(map.origin[0], map.origin[1], 0.0),
            data: map.data.clone(),
        },
    )
    .map_err(e)?;
    w.finish().map_err(e)
}
