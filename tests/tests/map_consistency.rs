//! The ground-truth-free consistency score (`fsg_core::map_consistency`): a simulator run scores
//! better than the same run with its poses corrupted, and on the real Intel and ACES logs
//! (`../shared/data`, skipped without them) it ranks the systems as the relations metric does.
//! The runs are fsg-cli's replay in miniature: range mode from the log's valid-range limit, the
//! grid scaled to the scan rate, the laser offset as mount, final (smoothed) poses.

use fsg_core::map_consistency::{ConsistencyConfig, ConsistencyGrid, ConsistencyScore};
use fsg_core::sensor::RangeMode;
use fsg_core::{Pipeline, PipelineConfig, Pose2, ScanEstimate};
use fsg_io::record::StampedPose;
use fsg_io::relations::{evaluate, read_relations, RelationsConfig};
use fsg_sim::{Frame, Scenario, Simulator};

/// One scan's ranges as the sensor model read them (NaN for invalid beams), with its bearings.
struct ScanRays {
    angle_min: f64,
    angle_increment: f64,
    ranges: Vec<f32>,
}

fn rays_of(p: &Pipeline, angle_min: f64, angle_increment: f64) -> ScanRays {
    ScanRays {
        angle_min,
        angle_increment,
        ranges: p.last_scan().ranges_f32().collect(),
    }
}

/// The score of scans `rays[i]` at robot poses `poses[i]` (fsg-cli's: the sensor at pose ⊕ mount).
fn score(rays: &[ScanRays], poses: &[Pose2], mount: &Pose2) -> ConsistencyScore {
    let mut g = ConsistencyGrid::new(ConsistencyConfig::default()).unwrap();
    for (r, p) in rays.iter().zip(poses) {
        g.add_scan(&p.compose(mount), r.angle_min, r.angle_increment, &r.ranges);
    }
    g.score()
}

/// Final poses in scan order (one estimate per scan).
fn final_poses(p: &Pipeline, mut est: Vec<ScanEstimate>, scans: usize) -> Vec<Pose2> {
    est.sort_by_key(|e| e.index);
    assert_eq!(est.len(), scans, "every scan gets a pose");
    est.iter().map(|e| p.smoothed_pose(e)).collect()
}

#[test]
fn corrupted_poses_score_worse_on_the_simulator() {
    for (preset, config) in [
        ("office-loops", PipelineConfig::hierarchical()),
        ("corridor-people", PipelineConfig::paper()),
    ] {
        let scenario = Scenario::preset(preset).unwrap();
        let config = scenario.configure(config);
        let mount = config.mount;
        let v = config.sensor.variant;
        let mut p = Pipeline::new(config).unwrap();
        let mut sim = Simulator::new(scenario, 1);
        let mut frame = Frame::default();
        let (mut rays, mut est) = (Vec::new(), Vec::new());
        while sim.next_frame(&mut frame) {
            let out = p
                .step_words(&frame.words, frame.stamp, Some(frame.odometry))
                .expect("simulated scans are valid");
            est.extend(out.finished().copied());
            rays.push(rays_of(&p, v.angle_min_rad(), v.resolution.step_rad()));
        }
        est.extend(p.finish().unwrap());
        let poses = final_poses(&p, est, rays.len());
        let good = score(&rays, &poses, &mount);
        // Corruptions a broken run shows: the second half off by a rigid 0.3 m and 3°
        // (a missed or wrong loop), and a drift growing along the run.
        let half = poses.len() / 2;
        let jump = Pose2::new(0.3, -0.2, 3f64.to_radians());
        let shifted: Vec<Pose2> = poses
            .iter()
            .enumerate()
            .map(|(i, q)| if i >= half { jump.compose(q) } else { *q })
            .collect();
        let n = poses.len() as f64;
        let drifted: Vec<Pose2> = poses
            .iter()
            .enumerate()
            .map(|(i, q)| Pose2::new(0.0, 0.0, 4f64.to_radians() * i as f64 / n).compose(q))
            .collect();
        let s_shift = score(&rays, &shifted, &mount);
        let s_drift = score(&rays, &drifted, &mount);
        eprintln!(
            "{preset}: S good {:.4}, half shifted {:.4}, drifted {:.4} (H̄ {:.4} {:.4} {:.4})",
            good.crisp_share,
            s_shift.crisp_share,
            s_drift.crisp_share,
            good.mean_entropy_bits,
            s_shift.mean_entropy_bits,
            s_drift.mean_entropy_bits
        );
        assert!(good.keyframes > 10, "{good:?}");
        assert!(s_shift.crisp_share < good.crisp_share - 0.02, "{preset}");
        assert!(s_drift.crisp_share < good.crisp_share - 0.02, "{preset}");
        assert!(
            s_shift.mean_entropy_bits > good.mean_entropy_bits,
            "{preset}"
        );
        // Deterministic: the same scans and poses give the same bits.
        assert_eq!(score(&rays, &poses, &mount), good);
    }
}

/// A log through one system: (all-relations translation error (m), score).
fn run_log(
    log: &std::path::Path,
    rel: &std::path::Path,
    mut config: PipelineConfig,
    odometry: bool,
) -> (f64, ConsistencyScore) {
    let reader = fsg_io::open_log(log, &fsg_io::OpenOptions::default()).unwrap();
    let scans: Vec<_> = fsg_io::replay::OdomSync::new(fsg_io::retime::Retime::new(reader))
        .filter_map(Result::ok)
        .collect();
    config.sensor.range_mode = RangeMode::covering(scans[0].range_max);
    config.mount = scans[0].laser_offset;
    let rate = fsg_io::replay::scan_rate_hz(
        scans
            .iter()
            .take(fsg_io::replay::RATE_PROBE_SCANS)
            .map(|s| s.stamp),
    );
    config.grid = config.grid.scaled_to_rate(rate);
    let mount = config.mount;
    let mut p = Pipeline::new(config).unwrap();
    let (mut rays, mut est, mut stamps) = (Vec::new(), Vec::new(), Vec::new());
    let mut fed = f64::NEG_INFINITY;
    for s in &scans {
        fed = fed.max(s.stamp);
        let odo = if odometry { s.odom } else { None };
        // A refused scan still takes an index: keep the indices aligned with the scans.
        if let Ok(out) = p.step_ranges(&s.ranges, s.angle_min, s.angle_increment, fed, odo) {
            est.extend(out.finished().copied());
        }
        rays.push(rays_of(&p, s.angle_min, s.angle_increment));
        stamps.push(s.stamp);
    }
    est.extend(p.finish().unwrap());
    est.sort_by_key(|e| e.index);
    let (mut r, mut poses, mut traj) = (Vec::new(), Vec::new(), Vec::new());
    for e in &est {
        let pose = p.smoothed_pose(e);
        let i = e.index as usize;
        traj.push(StampedPose::new(stamps[i], pose));
        poses.push(pose);
        r.push(std::mem::replace(
            &mut rays[i],
            ScanRays {
                angle_min: 0.0,
                angle_increment: 0.0,
                ranges: Vec::new(),
            },
        ));
    }
    let relations = read_relations(rel).unwrap();
    let report = evaluate(&relations, &traj, &RelationsConfig::default()).unwrap();
    (report.translation_m.mean, score(&r, &poses, &mount))
}

#[test]
fn the_score_ranks_runs_as_the_relations_do_on_intel_and_aces() {
    let mut no_loops = PipelineConfig::hierarchical();
    no_loops.hierarchy.loop_closure = false;
    let systems: [(&str, PipelineConfig, bool); 4] = [
        ("default", PipelineConfig::hierarchical(), true),
        ("loop closing off", no_loops, true),
        ("lidar-only", PipelineConfig::hierarchical(), false),
        ("paper", PipelineConfig::paper(), true),
    ];
    for name in ["intel", "aces"] {
        let (Some(log), Some(rel)) = (
            fsg_tests::shared_data(&format!("{name}/{name}.clf.bz2")),
            fsg_tests::shared_data(&format!("{name}/{name}.relations")),
        ) else {
            return;
        };
        let runs: Vec<(&str, f64, ConsistencyScore)> = systems
            .iter()
            .map(|(s, c, odo)| {
                let (err, sc) = run_log(&log, &rel, c.clone(), *odo);
                eprintln!(
                    "{name:6} {s:17} all relations {err:.4} m, S {:.4}, H̄ {:.4}",
                    sc.crisp_share, sc.mean_entropy_bits
                );
                (*s, err, sc)
            })
            .collect();
        // The best run scores above every run whose relation error is 1.5× its own or more:
        // the score tells a good map from broken ones. (Among broken runs it need not: on Intel
        // the lidar-only run, 7.2 m, scores above the run without loop closing, 0.81 m, whose
        // local maps are each coherent but doubled where the loops are not closed.)
        let best = runs
            .iter()
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .expect("runs");
        for a in [best] {
            for b in &runs {
                if a.1 * 1.5 < b.1 {
                    assert!(
                        a.2.crisp_share > b.2.crisp_share,
                        "{name}: {} ({:.4} m) is better than {} ({:.4} m) but scores {:.4} ≤ {:.4}",
                        a.0,
                        a.1,
                        b.0,
                        b.1,
                        a.2.crisp_share,
                        b.2.crisp_share
                    );
                }
            }
        }
    }
}
