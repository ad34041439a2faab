//! Diagnostic replay of a CARMEN log: per-EKF-step association statistics and the relations
//! metric, with a few EKF parameters from the environment (development tool).
use std::path::Path;

use fsg_core::pipeline::{FeatureSchedule, PipelineConfig};
use fsg_core::Pipeline;
use fsg_io::record::{LogRecord, StampedPose};

fn env_f(k: &str) -> Option<f64> {
    std::env::var(k).ok().and_then(|v| v.parse().ok())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let log = Path::new(&args[1]);
    let mut reader = fsg_io::open_log(log, &Default::default()).unwrap();
    let mut scans = Vec::new();
    for r in reader.by_ref() {
        if let Ok(LogRecord::Scan(s)) = r {
            scans.push(s);
        }
    }
    let mut config = PipelineConfig::paper();
    config.sensor.range_mode = fsg_core::sensor::RangeMode::Cm80;
    config.schedule = FeatureSchedule::EveryScans(env_f("EVERY").map_or(10, |v| v as u32));
    let stamps: Vec<f64> = scans.iter().take(50).map(|s| s.stamp).collect();
    let mut dt: Vec<f64> = stamps
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    dt.sort_by(f64::total_cmp);
    config.grid = config.grid.scaled_to_rate(1.0 / dt[dt.len() / 2]);
    config.mount = scans[0].laser_offset;
    if let Some(v) = env_f("IC") {
        config.ekf.ic_probability = v;
    }
    if let Some(v) = env_f("JC") {
        config.ekf.jc_probability = v;
    }
    if let Some(v) = env_f("OVL") {
        config.ekf.overlap_tolerance_m = v;
    }
    if let Some(v) = env_f("CAND") {
        config.ekf.max_candidates = v as usize;
    }
    if let Some(v) = env_f("AMB") {
        config.ekf.augment_ambiguous = v != 0.0;
    }
    if let Some(v) = env_f("PRUNE") {
        config.ekf.prune_missed_after = v as u32;
    }
    if let Some(v) = env_f("VIS") {
        config.ekf.visibility_range_m = v;
    }
    if let Some(v) = env_f("FM") {
        config.ekf.fault_sigma_m = v;
    }
    if let Some(v) = env_f("FR") {
        config.ekf.fault_sigma_rad = v;
    }
    let lidar_only = env_f("LIDAR").is_some();
    let verbose = env_f("VERBOSE").is_some();
    let mut p = Pipeline::new(config).unwrap();
    let mut traj = Vec::new();
    let (mut nobs, mut nic, mut nmatch, mut namb, mut nsteps, mut nis, mut nisdof) =
        (0usize, 0usize, 0usize, 0usize, 0usize, 0.0, 0usize);
    let mut with_cand = 0usize;
    let (mut nadded, mut npruned) = (0usize, 0usize);
    let mut corr: Vec<(f64, f64, f64, u64)> = Vec::new();
    let mut fed = f64::NEG_INFINITY;
    for s in &scans {
        let odo = if lidar_only { None } else { s.odom };
        fed = fed.max(s.stamp);
        let Ok(out) = p.step_ranges(&s.ranges, s.angle_min, s.angle_increment, fed, odo) else {
            continue;
        };
        for e in out.finished() {
            traj.push(StampedPose::new(scans[e.index as usize].stamp, e.pose));
        }
        if let Some(st) = out.ekf {
            let u = st.update;
            nsteps += 1;
            nobs += u.observations;
            nic += u.ic_candidates;
            nmatch += u.matched;
            namb += u.ambiguous;
            npruned += u.pruned;
            nadded += u.added;
            nis += u.nis;
            nisdof += u.nis_dof;
            let a = p.ekf().association();
            let wc = (0..u.observations)
                .filter(|&i| a.candidate_count(i) > 0)
                .count();
            with_cand += wc;
            let c = u.robot_correction;
            corr.push((
                c.translation().norm(),
                c.phi.abs(),
                u.correction_d2,
                st.index,
            ));
            if verbose {
                let c = p.ekf().map().robot_covariance();
                println!(
                    "step {} obs {} withcand {} ic {} match {} amb {} add {} map {} nis {:.2}/{} nodes {} sig {:.3} {:.3} {:.4}",
                    st.index, u.observations, wc, u.ic_candidates, u.matched, u.ambiguous, u.added,
                    u.map_size, u.nis, u.nis_dof, u.jcbb_nodes,
                    c[(0, 0)].sqrt(), c[(1, 1)].sqrt(), c[(2, 2)].sqrt()
                );
            }
        }
    }
    if let Some(e) = p.finish().expect("the global level's last result") {
        traj.push(StampedPose::new(scans[e.index as usize].stamp, e.pose));
    }
    if let Ok(dir) = std::env::var("DUMP") {
        use std::io::Write;
        let mut t = std::fs::File::create(format!("{dir}/traj.txt")).unwrap();
        for p in &traj {
            writeln!(t, "{} {} {} {}", p.stamp, p.pose.x, p.pose.y, p.pose.phi).unwrap();
        }
        let mut m = std::fs::File::create(format!("{dir}/map.txt")).unwrap();
        for f in p.ekf().map().features() {
            let a = f
                .location
                .transform_point(&nalgebra::Vector2::new(f.s_min, 0.0));
            let b = f
                .location
                .transform_point(&nalgebra::Vector2::new(f.s_max, 0.0));
            writeln!(m, "{} {} {} {} {}", a.x, a.y, b.x, b.y, f.matches).unwrap();
        }
    }
    {
        let pct = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            let n = v.len();
            format!(
                "p50 {:.4} p90 {:.4} p99 {:.4} max {:.4}",
                v[n / 2],
                v[n * 9 / 10],
                v[n * 99 / 100],
                v[n - 1]
            )
        };
        println!(
            "correction m: {}",
            pct(&mut corr.iter().map(|c| c.0).collect())
        );
        println!(
            "correction rad: {}",
            pct(&mut corr.iter().map(|c| c.1).collect())
        );
        println!(
            "correction d2: {}",
            pct(&mut corr.iter().map(|c| c.2).collect())
        );
        let above = corr.iter().filter(|c| c.2 > 11.345).count();
        println!("correction d2 > chi2_3(0.99): {above} of {}", corr.len());
        let mut big = corr.clone();
        big.sort_by(|a, b| b.0.total_cmp(&a.0));
        for c in big.iter().take(8) {
            println!(
                "  big correction at scan {}: {:.3} m {:.4} rad d2 {:.1}",
                c.3, c.0, c.1, c.2
            );
        }
    }
    let rel_path = log.with_file_name("intel.relations");
    let rel = fsg_io::relations::read_relations(&rel_path).unwrap();
    let rep = fsg_io::relations::evaluate(&rel, &traj, &Default::default()).unwrap();
    println!(
        "steps {nsteps} obs/step {:.2} withcand {:.3} ic/obs {:.2} matched {:.3} amb {:.3} nis/dof {:.3} map {}",
        nobs as f64 / nsteps as f64,
        with_cand as f64 / nobs as f64,
        nic as f64 / nobs as f64,
        nmatch as f64 / nobs as f64,
        namb as f64 / nobs as f64,
        nis / nisdof.max(1) as f64,
        p.ekf().map().len()
    );
    println!("added {nadded} pruned {npruned}");
    println!(
        "relations: {:.3} ± {:.3} m, {:.2} ± {:.2} deg",
        rep.translation_m.mean, rep.translation_m.std, rep.rotation_deg.mean, rep.rotation_deg.std
    );
}
