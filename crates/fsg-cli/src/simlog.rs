//! `fsg-cli sim SCENARIO out.mcap`: a simulator run as a ROS 2 MCAP log, with ground truth.
//!
//! | topic | type | frame | content |
//! | --- | --- | --- | --- |
//! | `/scan` | LaserScan | `laser` | every frame: the LMS words in metres; no echo and out of range `+Inf`, the other error codes `NaN` (REP 117, `formats.md` §5.2); `range_max` the range mode's largest valid range |
//! | `/odom` | Odometry | `odom` → `base_link` | the simulated wheel odometry (systematic and random errors), at each scan's stamp |
//! | `/tf` | TFMessage | | `odom → base_link`, the same pose |
//! | `/tf_static` | TFMessage | | `base_link → laser` (the scenario's mount), `world → odom` (identity: the simulator's odometry starts at the true start pose, in the world frame) |
//! | `/ground_truth/odom` | Odometry | `world` → `base_link` | the true pose at each scan's stamp |
//! | `/ground_truth/walls` | MarkerArray | `world` | the true walls, one LINE_LIST, at the first stamp |
//!
//! `scan_time` is the delivered scan period; `time_increment` 0 (interlaced scans have no single
//! one, `formats.md` §5.1). `fsg-cli replay out.mcap --range-mode 8m` (the presets' mode)
//! replays it.

use std::path::Path;

use fsg_core::sensor::RangeMode;
use fsg_core::Pose2;
use fsg_io::mcap::msgs::{
    Header, LaserScan, LineListMarker, MarkerArray, Odometry, Time, Transform,
};
use fsg_io::mcap::{McapWriter, WriterOptions};
use fsg_sim::{Frame, Simulator};
use nalgebra::Matrix3;

/// A word of the LMS in metres, REP 117 style for the error codes.
pub fn word_to_metres(mode: RangeMode, word: u16) -> f32 {
    match mode.classify(word) {
        Ok(v) => (f64::from(v) * mode.unit_mm() * 1e-3) as f32,
        Err(e) if e.is_no_return() => f32::INFINITY,
        Err(_) => f32::NAN,
    }
}

fn header(stamp: f64, frame: &str) -> Header {
    Header {
        stamp: Time::from_secs(stamp),
        frame_id: frame.to_owned(),
    }
}

fn odometry(stamp: f64, parent: &str, pose: Pose2) -> Odometry {
    Odometry {
        header: header(stamp, parent),
        child_frame_id: "base_link".into(),
        pose,
        covariance: Matrix3::zeros(),
        twist: [0.0; 3],
        twist_covariance: Matrix3::zeros(),
    }
}

/// What `sim` wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SimLogSummary {
    /// Scans written.
    pub scans: u64,
}

/// Writes `scans` frames (all with `None`) of `scenario` with `seed` to `out`.
pub fn write_sim_log(
    scenario: &str,
    seed: u64,
    scans: Option<u64>,
    out: &Path,
) -> anyhow::Result<SimLogSummary> {
    let sc = crate::demo::preset(scenario)?;
    let mode = sc.sensor.range_mode;
    let variant = sc.sensor.variant;
    let period = 1.0 / sc.effective_scan_rate_hz();
    let mut sim = Simulator::try_new(sc.clone(), seed)?;
    let e = |e: fsg_io::mcap::McapError| anyhow::Error::new(e).context(out.display().to_string());
    let mut w = McapWriter::create(out, &WriterOptions::default()).map_err(e)?;
    let mut frame = Frame::with_capacity(variant.beam_count());
    let mut n = 0u64;
    while scans.is_none_or(|max| n < max) && sim.next_frame(&mut frame) {
        let t = frame.stamp;
        if n == 0 {
            let static_tf = [
                Transform {
                    header: header(t, "base_link"),
                    child_frame_id: "laser".into(),
                    pose: sc.mount,
                },
                Transform {
                    header: header(t, "world"),
                    child_frame_id: "odom".into(),
                    pose: Pose2::IDENTITY,
                },
            ];
            w.write_tf(&static_tf, true).map_err(e)?;
            let walls = sc.world.walls.iter().map(|wall| (wall.a, wall.b)).collect();
            w.write_markers(
                "/ground_truth/walls",
                &MarkerArray {
                    header: header(t, "world"),
                    markers: vec![LineListMarker {
                        ns: "walls".into(),
                        id: 0,
                        delete_all: false,
                        width: 0.05,
                        color: [0.2, 0.2, 0.2, 1.0],
                        segments: walls,
                    }],
                },
            )
            .map_err(e)?;
        }
        let ranges: Vec<f32> = frame
            .words
            .iter()
            .map(|&wd| word_to_metres(mode, wd))
            .collect();
        let nb = ranges.len();
        let inc = variant.resolution.step_rad();
        w.write_scan(
            "/scan",
            &LaserScan {
                header: header(t, "laser"),
                angle_min: variant.angle_min_rad() as f32,
                angle_max: (variant.angle_min_rad() + nb.saturating_sub(1) as f64 * inc) as f32,
                angle_increment: inc as f32,
                time_increment: 0.0,
                scan_time: period as f32,
                range_min: 0.0,
                range_max: mode.max_range_m() as f32,
                ranges,
                intensities: Vec::new(),
            },
        )
        .map_err(e)?;
        // After the scan, at its stamp: a reader interpolating odometry finds exactly this pose.
        w.write_odometry("/odom", &odometry(t, "odom", frame.odometry))
            .map_err(e)?;
        w.write_tf(
            &[Transform {
                header: header(t, "odom"),
                child_frame_id: "base_link".into(),
                pose: frame.odometry,
            }],
            false,
        )
        .map_err(e)?;
        w.write_odometry("/ground_truth/odom", &odometry(t, "world", frame.true_pose))
            .map_err(e)?;
        n += 1;
    }
    w.finish().map_err(e)?;
    Ok(SimLogSummary { scans: n })
}
