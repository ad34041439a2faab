//! The full SLAM of the paper's system on the real Intel Research Lab log
//! (`../shared/data/intel`), evaluated with the Kümmerle et al. (2009) relations metric
//! (`fsg_io::relations`), as `fsg-cli replay` runs it: LMS in the cm mode, features every
//! 10th scan, the grid scaled to the log's scan rate, the laser offset as mount.
//!
//! The system is the hierarchical one (`PipelineConfig::hierarchical`, fsg-cli's default): local
//! EKF maps under a pose graph with loop closing; each scan's final pose is its local pose on its
//! map's base as the graph has it at the end. The whole log takes about 12 s in release.
//! Skips cleanly without the shared data.

use fsg_core::pipeline::{FeatureSchedule, PipelineConfig};
use fsg_core::sensor::RangeMode;
use fsg_core::Pipeline;
use fsg_io::carmen::{CarmenConfig, CarmenReader};
use fsg_io::record::{LogRecord, ScanRecord, StampedPose};
use fsg_io::relations::{evaluate, read_relations, RelationsConfig, RelationsReport};

/// Runs the log; `None` without the shared data.
fn run_intel() -> Option<(RelationsReport, usize)> {
    let log = fsg_tests::shared_data("intel/intel.clf.bz2")?;
    let rel = fsg_tests::shared_data("intel/intel.relations")?;
    let scans: Vec<ScanRecord> = CarmenReader::open(&log, CarmenConfig::default())
        .unwrap()
        .filter_map(|r| match r {
            Ok(LogRecord::Scan(s)) => Some(s),
            _ => None,
        })
        .collect();
    let mut config = PipelineConfig::hierarchical();
    config.sensor.range_mode = RangeMode::Cm80;
    config.schedule = FeatureSchedule::EveryScans(10);
    config.mount = scans[0].laser_offset;
    // The scan rate from the median period of the first 50 scans (fsg-cli's rule).
    let mut dt: Vec<f64> = scans[..50]
        .windows(2)
        .map(|w| w[1].stamp - w[0].stamp)
        .filter(|d| *d > 0.0)
        .collect();
    dt.sort_by(f64::total_cmp);
    config.grid = config.grid.scaled_to_rate(1.0 / dt[dt.len() / 2]);
    let mut p = Pipeline::new(config).unwrap();
    let mut estimates = Vec::with_capacity(scans.len());
    let mut fed = f64::NEG_INFINITY;
    for s in &scans {
        // Stamps that go back are fed as the last one (fsg-cli's rule); poses keep their own.
        fed = fed.max(s.stamp);
        if let Ok(out) = p.step_ranges(&s.ranges, s.angle_min, s.angle_increment, fed, s.odom) {
            estimates.extend(out.finished().copied());
        }
    }
    estimates.extend(p.finish().unwrap());
    let traj: Vec<StampedPose> = estimates
        .iter()
        .map(|e| StampedPose::new(scans[e.index as usize].stamp, p.smoothed_pose(e)))
        .collect();
    let relations = read_relations(&rel).unwrap();
    let report = evaluate(&relations, &traj, &RelationsConfig::default()).unwrap();
    Some((report, p.hierarchy().map_or(1, |h| h.maps())))
}

/// Better than the published RBPF figure (about 0.070 m) on all relations. Measured
/// 0.037 ± 0.051 m, 0.63 ± 0.98° (one EKF map: 1.53 m; graph mapping 0.031 ± 0.026 m).
#[test]
fn intel_full_slam_beats_rbpf() {
    let Some((r, map)) = run_intel() else { return };
    eprintln!(
        "Intel: {:.3} ± {:.3} m, {:.2} ± {:.2}° over {} relations; {map} local maps",
        r.translation_m.mean,
        r.translation_m.std,
        r.rotation_deg.mean,
        r.rotation_deg.std,
        r.errors.len()
    );
    assert!(r.unmatched.is_empty(), "every relation finds its scans");
    assert!(r.translation_m.mean < 0.070, "{}", r.translation_m.mean);
    assert!(r.rotation_deg.mean < 1.3, "{}", r.rotation_deg.mean);
}
