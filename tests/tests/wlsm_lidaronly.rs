//! Lidar-only alternative odometry on the real Intel log, with the pipeline's schedule (a
//! feature scan, never read, every tenth scan): where and why the lidar-only chain jumps.
//! The log's wheel odometry is used only to judge each increment (locally it is good to a few
//! centimetres and degrees per scan), never as an input.

use fsg_core::matching::wlsm::WlsmConfig;
use fsg_core::odometry::altodom::{AltOdomConfig, AltOdometry, ScanRole};
use fsg_core::sensor::{BiasCorrection, RangeMode};
use fsg_core::{Pose2, Scan, SensorConfig, SensorModel};
use fsg_io::carmen::{CarmenConfig, CarmenReader};
use fsg_io::record::{LogRecord, StampedPose};
use fsg_io::relations::{evaluate, read_relations, RelationsConfig, RelationsReport};

/// One lidar-only pass; `verbose` prints every increment far from the wheel odometry's.
fn run(config: AltOdomConfig, verbose: bool) -> Option<RelationsReport> {
    let (Some(log), Some(rel)) = (
        fsg_tests::shared_data("intel/intel.clf.bz2"),
        fsg_tests::shared_data("intel/intel.relations"),
    ) else {
        return None;
    };
    let relations = read_relations(&rel).unwrap();
    let sensor = SensorModel::new(SensorConfig {
        range_mode: RangeMode::Cm80,
        bias: BiasCorrection::None,
        ..Default::default()
    })
    .unwrap();
    let mut alt = AltOdometry::new(config, WlsmConfig::default(), 361).unwrap();
    let mut scan = Scan::with_capacity(361);
    let mut est = Vec::new();
    let mut index = 0usize;
    let mut sources = [0usize; 4];
    // Last matching scan: its odometry and estimated pose.
    let mut last: Option<(Pose2, Pose2)> = None;
    let mut bad = 0usize;
    for rec in CarmenReader::open(&log, CarmenConfig::default()).unwrap() {
        let Ok(LogRecord::Scan(s)) = rec else {
            continue;
        };
        let Some(odom) = s.odom else {
            continue;
        };
        scan.fill_from_ranges(
            &sensor,
            &s.laser_offset,
            &s.ranges,
            s.angle_min,
            s.angle_increment,
            s.stamp,
        )
        .unwrap();
        let role = if index > 0 && index % 10 == 0 {
            ScanRole::Feature
        } else {
            ScanRole::Matching
        };
        index += 1;
        let before = alt.recoveries();
        let r = alt.push(&scan, role, None).unwrap();
        let after = alt.recoveries();
        let rec = [
            after.confirmed - before.confirmed,
            after.rematched - before.rematched,
            after.rejected - before.rejected,
            after.undecided - before.undecided,
        ];
        if role == ScanRole::Feature {
            continue;
        }
        if let Some(src) = r.source {
            sources[src as usize] += 1;
        }
        let pose = alt.pose();
        if let Some((o0, p0)) = last {
            let truth = o0.between(&odom);
            let step = p0.between(&pose);
            let dt = (truth.translation() - step.translation()).norm();
            let dr = fsg_core::geometry::wrap_angle(truth.phi - step.phi);
            if verbose && (dt > 0.05 || dr.abs() > 0.05) {
                bad += 1;
                let m = r.matched;
                println!(
                    "scan {:5} src {:?} kf {} odo ({:.3},{:.3},{:.1}°) est ({:.3},{:.3},{:.1}°) \
                     | rec {:?} match {}",
                    index - 1,
                    r.source,
                    r.new_keyframe,
                    truth.x,
                    truth.y,
                    truth.phi.to_degrees(),
                    step.x,
                    step.y,
                    step.phi.to_degrees(),
                    rec,
                    match (m, r.match_error) {
                        (Some(m), _) => format!(
                            "conv {} deg {} pairs {}/{} chi2 {:.2} it {}",
                            m.converged,
                            m.degenerate,
                            m.pairs,
                            m.current_points,
                            m.mean_chi2,
                            m.iterations
                        ),
                        (None, Some(e)) => format!("error {e:?}"),
                        _ => "none".into(),
                    }
                );
            }
        }
        last = Some((odom, pose));
        est.push(StampedPose::new(s.stamp, pose));
    }
    let report = evaluate(&relations, &est, &RelationsConfig::default()).unwrap();
    println!(
        "lidar-only, feature every 10th: {report}; sources wlsm/fused/wheel/prior {sources:?}; \
         {bad} increments off the odometry by > 5 cm or 2.9°; keyframes {}; recoveries {:?}",
        alt.keyframes(),
        alt.recoveries()
    );
    Some(report)
}

/// Diagnostic listing; run by hand with `--ignored --nocapture`.
#[test]
#[ignore = "diagnostic listing, one Intel pass"]
fn intel_lidar_only_jumps() {
    run(AltOdomConfig::default(), true);
}
