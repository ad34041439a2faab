//! Functions shared by the workspace integration tests.

#![deny(missing_docs)]

use std::path::PathBuf;

/// The repository root (the parent of this `tests/` package).
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

pub use fsg_testkit::{allocations, shared_data, CountingAllocator};

/// A log replayed as `fsg-cli replay` does it (hierarchical system, features every 10 scans,
/// grid scaled to the scan rate of the first 50 scans, range mode and no-return value inferred
/// from the first scans, the laser offset as mount, non-decreasing fed stamps, final poses on
/// the optimised bases), with the robustness options of its `--faults`, `--drop-every` and
/// `--stamp-jitter-ms`, scored with the relations metric.
pub mod replay {
    use std::path::Path;

    use fsg_core::pipeline::{FeatureSchedule, PipelineConfig};
    use fsg_core::Pipeline;
    use fsg_io::faults::{FaultInjector, FaultPlan};
    use fsg_io::perturb::{DropEvery, StampJitter};
    use fsg_io::rangemode;
    use fsg_io::record::StampedPose;
    use fsg_io::relations::{evaluate, read_relations, RelationsConfig, RelationsReport};
    use fsg_io::replay::{scan_rate_hz, OdomSync, RATE_PROBE_SCANS};
    use fsg_io::retime::Retime;
    use fsg_io::{open_log, OpenOptions};

    /// What to change in a replay.
    #[derive(Debug, Clone, Default)]
    pub struct Options {
        /// Wheel faults (empty: none).
        pub faults: FaultPlan,
        /// Drop every N-th scan (0: none).
        pub drop_every: u64,
        /// Stamp jitter fed to the estimator.
        pub jitter: Option<StampJitter>,
        /// Features every N scans instead of the default.
        pub every_scans: Option<u32>,
    }

    /// The outcome of a replay.
    #[derive(Debug)]
    pub struct Outcome {
        /// Relation errors of the estimate.
        pub relations: RelationsReport,
        /// What the range-mode inference found.
        pub range: rangemode::RangeModeInference,
        /// Scans fed to the estimator.
        pub scans: usize,
    }

    /// Replays `log` (CARMEN or MCAP) and scores it against `relations`.
    pub fn run(log: &Path, relations: &Path, opts: &Options) -> Outcome {
        let mut reader = open_log(log, &OpenOptions::default()).expect("log opens");
        let injector = FaultInjector::new(Retime::new(reader.by_ref()), opts.faults.clone());
        let scans: Vec<_> = DropEvery::new(OdomSync::new(injector), opts.drop_every)
            .filter_map(Result::ok)
            .collect();
        assert!(scans.len() > RATE_PROBE_SCANS, "a log of some length");
        let fed_at = |k: usize, t: f64| opts.jitter.map_or(t, |j| t + j.offset_s(k as u64));
        let mut config = PipelineConfig::hierarchical();
        if let Some(n) = opts.every_scans {
            config.schedule = FeatureSchedule::EveryScans(n);
        }
        let rate = scan_rate_hz(
            scans[..RATE_PROBE_SCANS]
                .iter()
                .enumerate()
                .map(|(k, s)| fed_at(k, s.stamp)),
        );
        config.grid = config.grid.scaled_to_rate(rate);
        let range = rangemode::infer(scans.iter().take(rangemode::PROBE_SCANS));
        config.sensor.range_mode = range.mode;
        config.mount = scans[0].laser_offset;
        config.sensor.sigma_r_scale = fsg_io::noise::infer(
            scans.iter(),
            &config.sensor,
            &config.wlsm,
            range.no_return,
            true,
        )
        .scale;
        let mut p = Pipeline::new(config).expect("valid configuration");
        let mut estimates = Vec::with_capacity(scans.len());
        let mut fed = f64::NEG_INFINITY;
        let mut ranges = Vec::new();
        for (k, s) in scans.iter().enumerate() {
            ranges.clone_from(&s.ranges);
            if let Some(nr) = range.no_return {
                nr.apply(&mut ranges, range.mode);
            }
            fed = fed.max(fed_at(k, s.stamp));
            if let Ok(out) = p.step_ranges(&ranges, s.angle_min, s.angle_increment, fed, s.odom) {
                estimates.extend(out.finished().copied());
            }
        }
        estimates.extend(p.finish());
        let traj: Vec<StampedPose> = estimates
            .iter()
            .map(|e| StampedPose::new(scans[e.index as usize].stamp, p.smoothed_pose(e)))
            .collect();
        let rel = read_relations(relations).expect("relations read");
        let relations = evaluate(&rel, &traj, &RelationsConfig::default()).expect("evaluates");
        Outcome {
            relations,
            range,
            scans: scans.len(),
        }
    }

    /// `name`'s log and relations under the shared data (`intel`, `aces`), when present.
    pub fn shared_log(name: &str) -> Option<(std::path::PathBuf, std::path::PathBuf)> {
        Some((
            crate::shared_data(&format!("{name}/{name}.clf.bz2"))?,
            crate::shared_data(&format!("{name}/{name}.relations"))?,
        ))
    }
}
