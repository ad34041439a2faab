//! A log made ready for the pipeline: the one reader chain and the one set-up of a replay, used
//! by `fsg-cli replay`, Python's `read_scans`, `prepare_log` and `replay_log`, and the tests.
//!
//! The chain, [`LogScans`]: the reader the log's content needs ([`LogInput`]) →
//! [`Retime`] (the held odometry of CARMEN scans with acquisition stamps dropped, to be
//! interpolated at their stamps) → [`FaultInjector`] (wheel faults, for the robustness checks)
//! → [`OdomSync`] (each scan with its odometry) → [`DropEvery`] (thinning, for the stability
//! checks) → each scan with the time it is fed at ([`FedStamps`]: its stamp, with the optional
//! jitter, held at the latest so far when it goes back), and what was dropped or repaired
//! counted by kind ([`InputReport`]).
//!
//! The set-up, [`PreparedLog`]: the first [`HEAD_RECORDS`] records are read ahead to scale the
//! grid's evidence to the log's scan rate ([`scan_rate_hz`]), to infer the range mode and the
//! no-return value ([`crate::rangemode`]) and to measure the range noise ([`crate::noise`]);
//! the first scan's laser offset is the mount; every scan's no-return readings are marked as no
//! return.

use std::collections::VecDeque;
use std::path::Path;

use fsg_core::PipelineConfig;

use crate::faults::{FaultCounts, FaultInjector, FaultPlan};
use crate::input::{InputReport, LogInput};
use crate::noise::{self, NoiseInference};
use crate::perturb::{DropEvery, StampJitter};
use crate::rangemode::{self, RangeModeInference};
use crate::record::{LogReader, ScanRecord};
use crate::replay::{scan_rate_hz, FedStamps, OdomSync, RATE_PROBE_SCANS};
use crate::retime::{Retime, RetimeDecision};
use crate::{LogError, OpenOptions};

/// What the chain does besides reading: the perturbations of the robustness and stability
/// checks. The default reads the log as it is.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// Options of the format readers (topics of an MCAP log).
    pub open: OpenOptions,
    /// Wheel faults injected into the odometry (empty: none).
    pub faults: FaultPlan,
    /// Leave out every N-th scan (N ≥ 2; 0 or 1: none).
    pub drop_every: u64,
    /// Jitter of the stamps the estimator is fed (the outputs keep the logged stamps).
    pub jitter: Option<StampJitter>,
}

/// A scan of the chain and the time to feed it at.
#[derive(Debug, Clone, PartialEq)]
pub struct FedScan {
    /// The scan as logged, with its odometry.
    pub scan: ScanRecord,
    /// The time to give the estimator (s): the stamp (jittered when asked), held at the latest
    /// so far, so that it never goes back.
    pub fed_stamp: f64,
}

type Chain = DropEvery<OdomSync<FaultInjector<Retime<Box<dyn LogReader + Send>>>>>;

/// The scans of a log through the reader chain (see the module documentation).
pub struct LogScans {
    chain: Chain,
    jitter: Option<StampJitter>,
    fed: FedStamps,
    scans: u64,
    report: InputReport,
}

impl LogScans {
    /// The chain over an opened input.
    pub fn new(input: LogInput, options: &ReadOptions) -> Result<Self, LogError> {
        let reader = input.into_reader(&options.open)?;
        let injector = FaultInjector::new(Retime::new(reader), options.faults.clone());
        Ok(LogScans {
            chain: DropEvery::new(OdomSync::new(injector), options.drop_every),
            jitter: options.jitter,
            fed: FedStamps::new(),
            scans: 0,
            report: InputReport::default(),
        })
    }

    /// The chain over the log at `path` (a file, pipe or FIFO; the format from its content).
    pub fn open(path: &Path, options: &ReadOptions) -> Result<Self, LogError> {
        LogScans::new(LogInput::open(path)?, options)
    }

    /// What was dropped or repaired so far, by kind.
    pub fn report(&self) -> &InputReport {
        &self.report
    }

    /// Whether the scans' odometry is re-timed, once the first scan was read.
    pub fn retime_decision(&self) -> Option<RetimeDecision> {
        self.injector().records().decision()
    }

    /// The wheel faults injected.
    pub fn faults(&self) -> &FaultPlan {
        self.injector().plan()
    }

    /// How many odometry poses each fault changed so far.
    pub fn fault_counts(&self) -> &FaultCounts {
        self.injector().counts()
    }

    /// Scans left out so far ([`ReadOptions::drop_every`]).
    pub fn dropped(&self) -> u64 {
        self.chain.dropped()
    }

    fn injector(&self) -> &FaultInjector<Retime<Box<dyn LogReader + Send>>> {
        self.chain.get_ref().get_ref()
    }

    /// The time the `k`-th scan (from 0), logged at `stamp` (s), is fed at before holding.
    fn perturbed(&self, k: u64, stamp: f64) -> f64 {
        self.jitter.map_or(stamp, |j| stamp + j.offset_s(k))
    }
}

impl Iterator for LogScans {
    type Item = Result<FedScan, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        Some(match self.chain.next()? {
            Ok(scan) => {
                self.report.scan_stamp(scan.stamp);
                let fed_stamp = self.fed.feed(self.perturbed(self.scans, scan.stamp));
                self.scans += 1;
                Ok(FedScan { scan, fed_stamp })
            }
            Err(e) => {
                self.report.error(&e);
                Err(e)
            }
        })
    }
}

/// Records read ahead by [`PreparedLog`]: enough for the scan-rate probe and the range-mode
/// inference (the range-noise probe uses fewer).
pub const HEAD_RECORDS: usize = if RATE_PROBE_SCANS > rangemode::PROBE_SCANS {
    RATE_PROBE_SCANS
} else {
    rangemode::PROBE_SCANS
};

/// How [`PreparedLog`] sets up the configuration.
#[derive(Debug, Clone, Default)]
pub struct PrepareOptions {
    /// The reader chain's.
    pub read: ReadOptions,
    /// Take the range mode the log's ranges say in place of the configuration's.
    pub infer_range_mode: bool,
    /// Scale σ_r (`sensor.sigma_r_scale`) to the range noise measured on the log's first scans.
    pub measure_range_noise: bool,
    /// Leave the odometry out: of the scans and of the range-noise probe's guesses.
    pub lidar_only: bool,
}

impl PrepareOptions {
    /// The set-up of a replay without a configuration file: range mode and range noise from the
    /// log.
    pub fn inferred() -> Self {
        PrepareOptions {
            infer_range_mode: true,
            measure_range_noise: true,
            ..PrepareOptions::default()
        }
    }
}

/// What the set-up found in the first records.
#[derive(Debug, Clone)]
pub struct Preparation {
    /// The log's scan rate (Hz; NaN when it cannot be told), to which the grid's per-update
    /// evidence was scaled.
    pub scan_rate_hz: f64,
    /// The range-mode inference (its no-return value is marked whatever the mode).
    pub range_mode: RangeModeInference,
    /// Whether the configuration took the inferred range mode.
    pub range_mode_inferred: bool,
    /// The range-noise measurement, when asked for.
    pub range_noise: Option<NoiseInference>,
    /// The longest valid range of the first scan (m), when the log has a scan.
    pub first_range_max: Option<f64>,
}

/// A scan made ready for the pipeline.
pub type PreparedScan = FedScan;

/// A log made ready for the pipeline (see the module documentation): its configuration, then
/// its scans with the no-return readings marked (and without odometry when lidar-only).
pub struct PreparedLog {
    scans: LogScans,
    head: VecDeque<Result<FedScan, LogError>>,
    config: PipelineConfig,
    found: Preparation,
    lidar_only: bool,
    no_returns: u64,
    has_scans: bool,
}

impl PreparedLog {
    /// Prepares `config` for the log of `input`: the grid's evidence scaled to its scan rate,
    /// its range mode (with [`PrepareOptions::infer_range_mode`]), σ_r scaled to its range
    /// noise (with [`PrepareOptions::measure_range_noise`]), the mount its first scan's laser
    /// offset. Reads the first records ahead; an error among them comes out in its turn.
    pub fn new(
        input: LogInput,
        mut config: PipelineConfig,
        options: &PrepareOptions,
    ) -> Result<Self, LogError> {
        let mut scans = LogScans::new(input, &options.read)?;
        let mut head: VecDeque<_> = scans.by_ref().take(HEAD_RECORDS).collect();
        let probe: Vec<&ScanRecord> = head
            .iter()
            .filter_map(|r| r.as_ref().ok())
            .map(|s| &s.scan)
            .collect();
        let rate = scan_rate_hz(
            probe
                .iter()
                .take(RATE_PROBE_SCANS)
                .enumerate()
                .map(|(k, s)| scans.perturbed(k as u64, s.stamp)),
        );
        config.grid = config.grid.scaled_to_rate(rate);
        let inference = rangemode::infer(probe.iter().copied().take(rangemode::PROBE_SCANS));
        let first_range_max = probe.first().map(|s| s.range_max);
        let range_mode_inferred = options.infer_range_mode && first_range_max.is_some();
        if range_mode_inferred {
            config.sensor.range_mode = inference.mode;
        }
        let range_noise = options.measure_range_noise.then(|| {
            noise::infer(
                probe.iter().copied(),
                &config.sensor,
                &config.wlsm,
                inference.no_return,
                !options.lidar_only,
            )
        });
        if let Some(n) = &range_noise {
            config.sensor.sigma_r_scale = n.scale;
        }
        // The mount is the first scan's laser offset, however far it is.
        if probe.is_empty() {
            for r in scans.by_ref() {
                let found = r.is_ok();
                head.push_back(r);
                if found {
                    break;
                }
            }
        }
        let first = head.iter().find_map(|r| r.as_ref().ok());
        if let Some(first) = first {
            config.mount = first.scan.laser_offset;
        }
        let has_scans = first.is_some();
        Ok(PreparedLog {
            scans,
            head,
            config,
            found: Preparation {
                scan_rate_hz: rate,
                range_mode: inference,
                range_mode_inferred,
                range_noise,
                first_range_max,
            },
            lidar_only: options.lidar_only,
            no_returns: 0,
            has_scans,
        })
    }

    /// [`PreparedLog::new`] for the log at `path`.
    pub fn open(
        path: &Path,
        config: PipelineConfig,
        options: &PrepareOptions,
    ) -> Result<Self, LogError> {
        PreparedLog::new(LogInput::open(path)?, config, options)
    }

    /// The configuration to build the pipeline with.
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    /// What the set-up found.
    pub fn preparation(&self) -> &Preparation {
        &self.found
    }

    /// The reader chain: its input report, re-timing decision, faults and dropped scans.
    pub fn scans(&self) -> &LogScans {
        &self.scans
    }

    /// Whether the log has a scan that reads (known once prepared).
    pub fn has_scans(&self) -> bool {
        self.has_scans
    }

    /// No-return readings marked so far (beams).
    pub fn no_returns_marked(&self) -> u64 {
        self.no_returns
    }
}

impl Iterator for PreparedLog {
    type Item = Result<PreparedScan, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        let r = match self.head.pop_front() {
            Some(r) => r,
            None => self.scans.next()?,
        };
        Some(r.map(|mut s| {
            if let Some(nr) = self.found.range_mode.no_return {
                self.no_returns +=
                    nr.apply(&mut s.scan.ranges, self.config.sensor.range_mode) as u64;
            }
            if self.lidar_only {
                s.scan.odom = None;
            }
            s
        }))
    }
}
