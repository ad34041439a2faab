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

/// A log replayed as `fsg-cli replay` does it (the default system, features every 10 scans, the
/// log prepared by `fsg_io::prepare` as the replay prepares it, final poses on the optimised
/// bases), with the robustness options of its `--faults`, `--drop-every` and
/// `--stamp-jitter-ms`, scored with the relations metric.
pub mod replay {
    use std::path::Path;

    use fsg_core::pipeline::{FeatureSchedule, PipelineConfig};
    use fsg_core::Pipeline;
    use fsg_io::faults::FaultPlan;
    use fsg_io::perturb::StampJitter;
    use fsg_io::prepare::{PrepareOptions, PreparedLog, ReadOptions};
    use fsg_io::rangemode;
    use fsg_io::record::StampedPose;
    use fsg_io::relations::{evaluate, read_relations, RelationsConfig, RelationsReport};
    use fsg_io::replay::RATE_PROBE_SCANS;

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
        let mut config = PipelineConfig::hierarchical();
        if let Some(n) = opts.every_scans {
            config.schedule = FeatureSchedule::EveryScans(n);
        }
        let options = PrepareOptions {
            read: ReadOptions {
                faults: opts.faults.clone(),
                drop_every: opts.drop_every,
                jitter: opts.jitter,
                ..ReadOptions::default()
            },
            ..PrepareOptions::inferred()
        };
        let mut prepared = PreparedLog::open(log, config, &options).expect("log opens");
        let mut p = Pipeline::new(prepared.config().clone()).expect("valid configuration");
        let mut estimates = Vec::new();
        let mut stamps = Vec::new();
        for s in prepared.by_ref().filter_map(Result::ok) {
            let (fed, s) = (s.fed_stamp, s.scan);
            stamps.push(s.stamp);
            if let Ok(out) = p.step_ranges(&s.ranges, s.angle_min, s.angle_increment, fed, s.odom) {
                estimates.extend(out.finished().copied());
            }
        }
        assert!(stamps.len() > RATE_PROBE_SCANS, "a log of some length");
        estimates.extend(p.finish().expect("the global level's last result"));
        let traj: Vec<StampedPose> = estimates
            .iter()
            .map(|e| StampedPose::new(stamps[e.index as usize], p.smoothed_pose(e)))
            .collect();
        let rel = read_relations(relations).expect("relations read");
        let relations = evaluate(&rel, &traj, &RelationsConfig::default()).expect("evaluates");
        Outcome {
            relations,
            range: prepared.preparation().range_mode.clone(),
            scans: stamps.len(),
        }
    }

    /// Several replays at once, one thread each ([`run`] for each `(log, options)`, all scored
    /// against `relations`), the outcomes in the order given: the replays are independent, and
    /// the machine's cores share them.
    pub fn run_all(relations: &Path, runs: &[(&Path, &Options)]) -> Vec<Outcome> {
        std::thread::scope(|s| {
            let handles: Vec<_> = runs
                .iter()
                .map(|&(log, opts)| s.spawn(move || run(log, relations, opts)))
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
                .collect()
        })
    }

    /// `name`'s log and relations under the shared data (`intel`, `aces`), when present.
    pub fn shared_log(name: &str) -> Option<(std::path::PathBuf, std::path::PathBuf)> {
        Some((
            crate::shared_data(&format!("{name}/{name}.clf.bz2"))?,
            crate::shared_data(&format!("{name}/{name}.relations"))?,
        ))
    }
}
