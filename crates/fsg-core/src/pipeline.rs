//! The paper's scheme tied together (`docs/algorithms.md` §1): one [`Pipeline::step`] per scan.
//!
//! * **Every scan** is corrected by the sensor model and added to the fuzzy support grid, at the
//!   best pose available: the last EKF pose compounded with the alternative odometry since.
//! * **Scans between two EKF steps** feed WLSM; their increments, composed, are the
//!   displacement of the EKF prediction ([`crate::odometry::altodom`]).
//! * **One scan in N** (N = 10 as in the paper, or by time or distance travelled) is the feature
//!   scan: its points with high support μ_S are clustered, split and fitted into segments that
//!   update the EKF. It is never matched (the independence rule).
//!
//! The alternative odometry bridges each feature scan by matching its two neighbours, so the
//! displacement to a feature scan is known one scan later: the EKF step of feature scan k runs
//! when scan k+1 arrives. A [`StepOutput`] therefore carries up to two finished scan estimates
//! (the feature scan, then the current one); [`Pipeline::finish`] closes a feature scan still
//! pending at the end of a log, so that every scan gets a pose and none is dropped.
//!
//! [`Mode::Baseline`] is the system the paper compares against: plain split-and-merge on the
//! raw scan and encoder odometry, no grid, no scan matching.
//!
//! After [`Pipeline::new`], a step allocates nothing.

use std::time::Instant;

use nalgebra::{Matrix3, Vector2};

use crate::ekf::{EkfConfig, EkfError, EkfSlam, UpdateReport};
use crate::frontend::grid::{FuzzyGrid, GridConfig, GridError};
use crate::frontend::segment::Segment;
use crate::frontend::{ExtractError, ExtractStats, Extractor, ExtractorConfig, SegmentBuffer};
use crate::geometry::{
    additive_to_differential, compound_differential, differential_to_additive, Pose2,
};
use crate::global::hierarchy::{CloseReport, HierarchyConfig, HierarchyError};
use crate::global::level::{GlobalLevel, HierarchyRef};
use crate::matching::wlsm::{se2_exp, se2_log, WlsmConfig};
use crate::odometry::altodom::{
    AltOdomConfig, AltOdomError, AltOdometry, IncrementSource, ScanRole,
};
use crate::odometry::wheel::{increment_from_poses, OdometryNoise};
use crate::sensor::scan::{Scan, ScanError};
use crate::sensor::{SensorConfig, SensorModel};
use crate::system::System;
use crate::ConfigError;

/// The estimator a configuration runs. With local maps on or off it makes the [`System`]
/// ([`PipelineConfig::system`]), the name by which a system is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Mode {
    /// The paper's: FSG-supported extraction and WLSM alternative odometry.
    #[default]
    Paper,
    /// The baseline of the paper's Figs. 6–8: split-and-merge on raw scans and wheel odometry.
    Baseline,
}

/// When a scan is a feature scan.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum FeatureSchedule {
    /// Every N-th scan (N ≥ 2, so that matching scans lie between feature scans). The paper
    /// extracts features "in average each ten FSG updating cycles".
    EveryScans(u32),
    /// The first scan at least this many seconds after the previous feature scan (s): for logs
    /// recorded at other rates than the paper's.
    Interval(f64),
    /// The first scan after the robot has travelled this far (m) or turned this much (rad)
    /// since the previous feature scan, by the odometry of the pipeline.
    Travel {
        /// Distance (m).
        metres: f64,
        /// Rotation (rad).
        radians: f64,
    },
}

impl Default for FeatureSchedule {
    fn default() -> Self {
        FeatureSchedule::EveryScans(10)
    }
}

/// Configuration of the whole pipeline: one struct per stage.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct PipelineConfig {
    /// The estimator: the paper's or the baseline's. With `hierarchy.enabled` it makes the
    /// system (`hierarchical` is `paper` with local maps). Default the paper's.
    pub mode: Mode,
    /// Sensor model (range mode, variant, noise). Defaults of the paper.
    pub sensor: SensorConfig,
    /// Location of the scanner in the robot frame, `x_RS` (m, rad). Default identity.
    pub mount: Pose2,
    /// Largest number of beams in a scan. Default 1081: the LMS 200's 721 interlaced values and
    /// the common 270° scanners of ROS logs fit.
    pub max_beams: usize,
    /// Largest number of segments extracted from one scan. Default 64; indoor LMS 200 scans
    /// give 5–30.
    pub max_segments: usize,
    /// Which scans are feature scans. Default every 10th, as in the paper.
    pub schedule: FeatureSchedule,
    /// Wheel-odometry noise, for the increments between the cumulative odometry poses given to
    /// [`Pipeline::step_words`] / [`Pipeline::step_ranges`].
    pub odometry: OdometryNoise,
    /// Fuzzy support grid (paper mode).
    pub grid: GridConfig,
    /// Segment extraction. [`PipelineConfig::baseline`] sets the baseline's.
    pub extractor: ExtractorConfig,
    /// WLSM matcher (paper mode).
    pub wlsm: WlsmConfig,
    /// Alternative odometry (paper mode).
    pub altodom: AltOdomConfig,
    /// Scan matching leaves out the beams whose end point falls in a cell that the support grid
    /// holds as empty with μ_E at least this (dimensionless; > 1 disables). The paper's FSG rejects
    /// dynamic objects from the features; the same grid keeps them out of WLSM (`algorithms.md`
    /// §4.4, item 3): a return from space seen free before comes from something that moved in.
    /// Without it, people walking along a corridor drag the matched translation with them (the
    /// `corridor-people` scenario: 1 m of drift over 23 m, against 1 cm without people).
    /// Default 0.5: half way to certainty; static surfaces never get empty evidence, because
    /// the grid's empty region stops short of every hit by its stand-off.
    pub free_space_veto: f64,
    /// EKF-SLAM.
    pub ekf: EkfConfig,
    /// Local maps under a global level (hierarchical SLAM). Default on: the default system is
    /// the hierarchical one.
    pub hierarchy: HierarchyConfig,
}

/// The configuration of the default system, [`System::Hierarchical`].
impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig::for_system(System::default())
    }
}

impl PipelineConfig {
    /// The configuration of `system` with its defaults.
    ///
    /// * [`System::Paper`]: every stage's default, one EKF map.
    /// * [`System::Hierarchical`]: the paper's system in local maps under a global level
    ///   ([`crate::global::hierarchy`]), for logs of whole buildings, where one EKF map becomes
    ///   inconsistent (on the Intel log the relations error falls from 1.53 m to 0.034 m,
    ///   `docs/ekf.md`). The prediction-fault test is off ([`EkfConfig::fault_sigma_m`] = 0): it
    ///   was made for one map that must not freeze a WLSM jump into duplicated walls; in a 2 m
    ///   local map the jump is left behind with the map, while the test's widened prior finds
    ///   wrong pairings among the few features of a young map (Intel, relations under 10 s:
    ///   0.035 m with it, 0.020 m without; the simulator scenarios stay within 1 cm either way).
    /// * [`System::Baseline`]: split-and-merge on raw scans, wheel odometry, and the paper's
    ///   EKF, i.e. without the prediction-fault test. That test is not in the paper, and it
    ///   re-localises the robot at every step whose odometry error exceeds its gate: with it the
    ///   baseline's RMS error on `poor-odometry-loop` falls from 2.27 m to 0.004 m, and the
    ///   comparison of the paper's Figs. 7–8 would no longer be the paper's.
    pub fn for_system(system: System) -> Self {
        let paper = PipelineConfig {
            mode: Mode::Paper,
            sensor: SensorConfig::default(),
            mount: Pose2::IDENTITY,
            max_beams: 1081,
            max_segments: 64,
            schedule: FeatureSchedule::default(),
            odometry: OdometryNoise::default(),
            grid: GridConfig::default(),
            extractor: ExtractorConfig::default(),
            wlsm: WlsmConfig::default(),
            altodom: AltOdomConfig::default(),
            free_space_veto: 0.5,
            ekf: EkfConfig::default(),
            hierarchy: HierarchyConfig::default(),
        };
        let no_fault_test = EkfConfig {
            fault_sigma_m: 0.0,
            fault_sigma_rad: 0.0,
            ..EkfConfig::default()
        };
        match system {
            System::Paper => paper,
            System::Hierarchical => PipelineConfig {
                ekf: no_fault_test,
                hierarchy: HierarchyConfig {
                    enabled: true,
                    ..HierarchyConfig::default()
                },
                ..paper
            },
            System::Baseline => PipelineConfig {
                mode: Mode::Baseline,
                extractor: ExtractorConfig::baseline(),
                ekf: no_fault_test,
                ..paper
            },
        }
    }

    /// The system this configuration runs, by its estimator ([`PipelineConfig::mode`]) and
    /// whether it has local maps (`hierarchy.enabled`); the other fields are that system's
    /// parameters.
    pub fn system(&self) -> System {
        match (self.mode, self.hierarchy.enabled) {
            (Mode::Baseline, _) => System::Baseline,
            (Mode::Paper, true) => System::Hierarchical,
            (Mode::Paper, false) => System::Paper,
        }
    }

    /// [`PipelineConfig::for_system`] of [`System::Paper`].
    pub fn paper() -> Self {
        PipelineConfig::for_system(System::Paper)
    }

    /// [`PipelineConfig::for_system`] of [`System::Baseline`].
    pub fn baseline() -> Self {
        PipelineConfig::for_system(System::Baseline)
    }

    /// [`PipelineConfig::for_system`] of [`System::Hierarchical`], the default.
    pub fn hierarchical() -> Self {
        PipelineConfig::for_system(System::Hierarchical)
    }

    /// Checks every stage's parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.sensor.validate()?;
        if !self.mount.is_finite() {
            return Err(ConfigError::new("pipeline.mount", "must be finite"));
        }
        if self.max_beams == 0 || self.max_beams > 1 << 16 {
            return Err(ConfigError::new(
                "pipeline.max_beams",
                "must be in 1..=65536",
            ));
        }
        if self.max_segments == 0 {
            return Err(ConfigError::new("pipeline.max_segments", "must be ≥ 1"));
        }
        match self.schedule {
            FeatureSchedule::EveryScans(n) if n < 2 => {
                return Err(ConfigError::new(
                    "pipeline.schedule",
                    "every N scans needs N ≥ 2",
                ))
            }
            FeatureSchedule::Interval(s) if !(s.is_finite() && s > 0.0) => {
                return Err(ConfigError::new(
                    "pipeline.schedule",
                    "interval must be > 0 s",
                ))
            }
            FeatureSchedule::Travel { metres, radians }
                if !(metres.is_finite()
                    && radians.is_finite()
                    && metres > 0.0
                    && radians > 0.0) =>
            {
                return Err(ConfigError::new(
                    "pipeline.schedule",
                    "travel thresholds must be > 0",
                ))
            }
            _ => {}
        }
        self.odometry.validate()?;
        self.grid.validate()?;
        self.extractor.validate()?;
        self.wlsm.validate()?;
        self.altodom.validate()?;
        if !(self.free_space_veto.is_finite() && self.free_space_veto > 0.0) {
            return Err(ConfigError::new(
                "pipeline.free_space_veto",
                "must be finite and > 0 (above 1 disables it)",
            ));
        }
        self.ekf.validate()?;
        if self.hierarchy.enabled {
            self.hierarchy.validate()?;
        }
        if self.mode == Mode::Baseline && self.hierarchy.enabled {
            return Err(ConfigError::new(
                "hierarchy.enabled",
                "the baseline is the paper's one-map comparison: no local maps",
            ));
        }
        if self.mode == Mode::Baseline && self.extractor.use_support {
            return Err(ConfigError::new(
                "extractor.use_support",
                "the baseline extracts from raw scans: no grid",
            ));
        }
        Ok(())
    }
}

/// Why a step failed. The pipeline stays usable: the scan is skipped with its reason.
#[derive(Debug, Clone, PartialEq)]
pub enum PipelineError {
    /// The scan could not be converted.
    Scan(ScanError),
    /// The time stamp is not finite, or earlier than the previous scan's (s).
    BadStamp(f64),
    /// The odometry pose is not finite.
    BadOdometry,
    /// The baseline needs wheel odometry with every scan.
    OdometryRequired,
    /// The alternative odometry refused the scan.
    AltOdom(AltOdomError),
    /// The grid refused the scan.
    Grid(GridError),
    /// Extraction failed.
    Extract(ExtractError),
    /// The EKF failed.
    Ekf(EkfError),
    /// The global level failed.
    Hierarchy(HierarchyError),
}

impl std::fmt::Display for PipelineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The inner error is the source, not repeated here.
        f.write_str(match self {
            PipelineError::Scan(_) => "the scan cannot be converted",
            PipelineError::BadStamp(t) => {
                return write!(f, "scan time stamp {t} is not finite or goes back")
            }
            PipelineError::BadOdometry => "odometry pose is not finite",
            PipelineError::OdometryRequired => {
                "the baseline mode needs wheel odometry with every scan"
            }
            PipelineError::AltOdom(_) => "the alternative odometry refused the scan",
            PipelineError::Grid(_) => "the support grid refused the scan",
            PipelineError::Extract(_) => "segment extraction failed",
            PipelineError::Ekf(_) => "the EKF step failed",
            PipelineError::Hierarchy(_) => "the global level (local maps, pose graph) failed",
        })
    }
}

impl std::error::Error for PipelineError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            PipelineError::Scan(e) => Some(e),
            PipelineError::AltOdom(e) => Some(e),
            PipelineError::Grid(e) => Some(e),
            PipelineError::Extract(e) => Some(e),
            PipelineError::Ekf(e) => Some(e),
            PipelineError::Hierarchy(e) => Some(e),
            PipelineError::BadStamp(_)
            | PipelineError::BadOdometry
            | PipelineError::OdometryRequired => None,
        }
    }
}

/// The estimate of the robot at one scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanEstimate {
    /// Index of the scan in the input, from 0.
    pub index: u64,
    /// The scan's own time stamp (s).
    pub stamp: f64,
    /// True for a feature scan (an EKF step).
    pub feature: bool,
    /// Robot pose in W, the frame of the initial pose (m, m, rad).
    pub pose: Pose2,
    /// Covariance of the pose, additive in W (m², m·rad, rad²). With local maps
    /// ([`HierarchyConfig::enabled`]): the uncertainty in the local map compounded with its
    /// base's in W as the global level had it when the map was started
    /// ([`Hierarchy::base_covariance`]).
    pub covariance: Matrix3<f64>,
    /// The local map the scan belongs to (0 with the paper's single map).
    pub local_map: u32,
    /// The pose in that local map's base frame (m, m, rad); equal to `pose` with one map. The
    /// final estimate of the scan is the map's base, as the global level has it at the end,
    /// compounded with this and its share of the correction at the map's end
    /// ([`Pipeline::smoothed_pose`]).
    pub local_pose: Pose2,
}

/// What the EKF step of a feature scan did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfStep {
    /// Index of the feature scan.
    pub index: u64,
    /// Time stamp of the feature scan (s).
    pub stamp: f64,
    /// Extraction statistics.
    pub extraction: ExtractStats,
    /// Data association and update (observations, matched, ratio, map size, NIS, …).
    pub update: UpdateReport,
    /// Wall-clock time of prediction + association + update (s): the paper's Fig. 8B. Not part
    /// of the estimate, so outputs stay bit-identical.
    pub estimation_time_s: f64,
    /// Number of the interval's increments from WLSM (paper mode).
    pub wlsm_increments: u32,
    /// Number of the interval's increments from wheel odometry or the prior.
    pub fallback_increments: u32,
    /// True when the local map was closed after this step (hierarchical SLAM); the global
    /// level's report on it comes with [`StepOutput::closed_map`].
    pub closed_map: bool,
}

/// The result of one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOutput {
    /// Scans whose estimate became final with this step, in scan order (at most two).
    finished: [Option<ScanEstimate>; 2],
    /// The EKF step, when a feature scan was processed.
    pub ekf: Option<EkfStep>,
    /// Source of the increment that reached the current scan (paper mode).
    pub increment_source: Option<IncrementSource>,
    /// The global level's work on a closed local map (loop search, optimisation), taken at
    /// this step: at the closing itself, or [`HierarchyConfig::result_delay_s`] later with the
    /// worker thread ([`crate::global::level`]). [`CloseReport::scan`] names the closing step.
    pub closed_map: Option<CloseReport>,
}

impl StepOutput {
    /// The scans whose estimate became final, in scan order.
    pub fn finished(&self) -> impl Iterator<Item = &ScanEstimate> {
        self.finished.iter().flatten()
    }

    fn push(&mut self, e: ScanEstimate) {
        let slot = if self.finished[0].is_none() { 0 } else { 1 };
        self.finished[slot] = Some(e);
    }
}

/// A feature scan waiting for the bridge over it (paper mode).
#[derive(Debug, Clone, Copy)]
struct PendingFeature {
    index: u64,
    stamp: f64,
}

/// The whole pipeline.
#[derive(Debug, Clone)]
pub struct Pipeline {
    config: PipelineConfig,
    model: SensorModel,
    scan: Scan,
    feature_scan: Scan,
    /// The current scan without the beams that end in free space, for scan matching.
    match_scan: Scan,
    grid: FuzzyGrid,
    extractor: Extractor,
    segments: SegmentBuffer,
    altodom: AltOdometry,
    ekf: EkfSlam,
    /// Next scan index.
    index: u64,
    last_stamp: Option<f64>,
    last_odometry: Option<Pose2>,
    pending: Option<PendingFeature>,
    /// Scans since the last feature scan, and its stamp (schedule).
    since_feature: u32,
    last_feature_stamp: f64,
    /// Baseline: wheel chain since the last EKF step (pose, differential covariance).
    wheel_chain: (Pose2, Matrix3<f64>),
    /// Travel schedule: motion since the last feature scan, by the best increments (m, rad).
    travel: (f64, f64),
    /// Pose of the previous scan in W (for the travel schedule and the free-space veto).
    last_pose: Pose2,
    /// Motion between the two previous scans (the free-space veto's guess without odometry).
    last_step: Pose2,
    /// Local maps and the global level, when on.
    hierarchy: Option<GlobalLevel>,
    /// Base of the current local map in the frame of the grid: the sequential edges compounded
    /// (the grid needs poses without the jumps of loop closures). Identity with one map.
    chain_base: Pose2,
    /// Travel in the current local map (m).
    map_travel: f64,
    /// Angle turned in the current local map (rad), `Σ|Δφ|`.
    map_turn: f64,
    /// Index of the scan that closed each local map (its last scan; the next map starts after
    /// it), for [`Pipeline::smoothed_pose`].
    map_ends: Vec<u64>,
}

impl Pipeline {
    /// A pipeline for a validated configuration; every buffer is allocated here.
    pub fn new(config: PipelineConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let model = SensorModel::new(config.sensor)?;
        let mut altodom = AltOdometry::new(config.altodom, config.wlsm, config.max_beams)?;
        // The LMS 200 sweeps its beams over R mirror revolutions: correct the scans for the
        // robot's motion during the sweep (crate::matching::wlsm::lms200_beam_times).
        let mut times = Vec::new();
        crate::matching::wlsm::lms200_beam_times(config.sensor.variant, &mut times);
        if times.len() <= config.max_beams {
            altodom.set_beam_times(&times).map_err(|_| {
                ConfigError::new("pipeline.max_beams", "below the sensor's beam count")
            })?;
        }
        Ok(Pipeline {
            model,
            scan: Scan::with_capacity(config.max_beams),
            feature_scan: Scan::with_capacity(config.max_beams),
            match_scan: Scan::with_capacity(config.max_beams),
            grid: FuzzyGrid::new(config.grid)?,
            extractor: Extractor::new(config.extractor, config.max_beams)?,
            segments: SegmentBuffer::with_capacity(config.max_segments),
            altodom,
            ekf: EkfSlam::new(config.ekf.clone())?,
            index: 0,
            last_stamp: None,
            last_odometry: None,
            pending: None,
            since_feature: 0,
            last_feature_stamp: f64::NEG_INFINITY,
            wheel_chain: (Pose2::IDENTITY, Matrix3::zeros()),
            travel: (0.0, 0.0),
            last_pose: Pose2::IDENTITY,
            last_step: Pose2::IDENTITY,
            hierarchy: if config.hierarchy.enabled {
                Some(GlobalLevel::new(config.hierarchy.clone())?)
            } else {
                None
            },
            chain_base: Pose2::IDENTITY,
            map_travel: 0.0,
            map_turn: 0.0,
            map_ends: Vec::with_capacity(config.hierarchy.graph.max_nodes),
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    /// The sensor model.
    pub fn sensor_model(&self) -> &SensorModel {
        &self.model
    }

    /// The EKF (its map, its robot estimate).
    pub fn ekf(&self) -> &EkfSlam {
        &self.ekf
    }

    /// The local maps and the global level, when on ([`HierarchyConfig::enabled`]), once its
    /// worker has done what it was given (this waits for it). It may be ahead of the bases the
    /// scans are placed on ([`Self::global_level`]) until the result is taken.
    pub fn hierarchy(&self) -> Option<HierarchyRef<'_>> {
        self.hierarchy.as_ref().map(GlobalLevel::hierarchy)
    }

    /// The scan thread's side of the global level, when on: the bases the scans are placed on,
    /// the closed maps' features, the reports of the closings.
    pub fn global_level(&self) -> Option<&GlobalLevel> {
        self.hierarchy.as_ref()
    }

    /// The final pose of a scan estimate: its local pose on its map's base as the global level
    /// has it now (the estimate's own pose with one map). In a closed map the optimum moves the
    /// next base off the end its sequential edge measured, `x_{B_i B_i+1} = C ⊕ z_i`; when that
    /// residual is within the edge's χ² gate, the scan at fraction `u` of the map's scans gets
    /// the part `exp(u log C)` of the correction, so that the trajectory is continuous at the
    /// map boundary (as a pose graph with a node per scan spreads an edge's residual over a
    /// chain of like increments) instead of jumping by the residual at the next base (Intel
    /// within 10 s: 0.0175 → 0.0168 m, `docs/tuning-loops.md`). The map being built is placed
    /// rigidly on its base.
    pub fn smoothed_pose(&self, e: &ScanEstimate) -> Pose2 {
        let Some(h) = &self.hierarchy else {
            return e.pose;
        };
        let i = e.local_map as usize;
        let (Some(z), Some(&end)) = (h.sequential_end(i), self.map_ends.get(i)) else {
            return h.to_world(i, &e.local_pose);
        };
        // A residual beyond the edge's covariance is a slip somewhere in the map, not an
        // error spread over it: the map stays rigid, the slip at its end.
        if !h.sequential_within_gate(i) {
            return h.to_world(i, &e.local_pose);
        }
        // The map runs from the scan that closed the previous one (its base) to `end`.
        let start = if i == 0 { 0 } else { self.map_ends[i - 1] };
        let u = if end > start {
            (e.index.saturating_sub(start) as f64 / (end - start) as f64).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let (base, next) = (h.base(i), h.base(i + 1));
        // A base the optimum has not moved off its chain: nothing to spread (and bit for bit the
        // rigid pose, whatever the rounding of a null correction).
        if base.compose(&z) == next {
            return h.to_world(i, &e.local_pose);
        }
        let correction = base.between(&next).compose(&z.inverse());
        let part = se2_exp(&(se2_log(&correction) * u));
        base.compose(&part.compose(&e.local_pose))
    }

    /// The map in W with the covariances of its segments: with local maps, every map's
    /// features on its base as the global level has it now (the current map's are the EKF's),
    /// map after map; with one map, the EKF's. No allocation.
    pub fn world_map(&self) -> impl Iterator<Item = Segment> + '_ {
        let map = self.ekf.map();
        let maps = self.hierarchy.as_ref().map_or(1, |h| h.maps());
        (0..maps).flat_map(move |i| {
            let (base, closed, current) = match &self.hierarchy {
                Some(h) if i != h.current() => (Some(h.base(i)), h.map_segments(i), 0),
                Some(h) => (Some(h.base(i)), &[][..], map.len()),
                None => (None, &[][..], map.len()),
            };
            closed
                .iter()
                .copied()
                .chain((0..current).map(move |j| map.feature_segment(j)))
                .map(move |s| base.map_or(s, |b| s.transformed(&b)))
        })
    }

    /// The support grid (paper mode).
    pub fn grid(&self) -> &FuzzyGrid {
        &self.grid
    }

    /// The robot pose the support grid was last updated with, in the grid's frame (the local
    /// maps' sequential chain; W with one map): after a matching scan, that scan's.
    pub fn grid_pose(&self) -> Pose2 {
        self.last_pose
    }

    /// The scan of the last step, converted (a feature scan too, which waits for its bridge).
    pub fn last_scan(&self) -> &Scan {
        match &self.pending {
            // A feature scan is swapped aside at once; the step's own buffer then holds an
            // older one.
            Some(p) if p.index + 1 == self.index => &self.feature_scan,
            _ => &self.scan,
        }
    }

    /// The segments of the last feature scan, in its robot frame.
    pub fn last_segments(&self) -> &SegmentBuffer {
        &self.segments
    }

    /// The extractor (beams of the last segments, for plots).
    pub fn extractor(&self) -> &Extractor {
        &self.extractor
    }

    /// Number of scans taken so far.
    pub fn scans(&self) -> u64 {
        self.index
    }

    /// One step with LMS 200 value words in the configured range mode and variant.
    /// `odometry` is the cumulative wheel-odometry pose at the scan (odometry frame), if any.
    pub fn step_words(
        &mut self,
        words: &[u16],
        stamp: f64,
        odometry: Option<Pose2>,
    ) -> Result<StepOutput, PipelineError> {
        self.step_with(stamp, odometry, |scan, model, mount| {
            scan.fill_from_words(model, mount, words, stamp)
        })
    }

    /// One step with ranges in metres (a log): NaN, ±inf and values at or above the range
    /// mode's error codes are invalid beams. Bearings `angle_min + i·angle_increment` (rad).
    pub fn step_ranges<T: Copy + Into<f64>>(
        &mut self,
        ranges: &[T],
        angle_min: f64,
        angle_increment: f64,
        stamp: f64,
        odometry: Option<Pose2>,
    ) -> Result<StepOutput, PipelineError> {
        self.step_with(stamp, odometry, |scan, model, mount| {
            scan.fill_from_ranges(model, mount, ranges, angle_min, angle_increment, stamp)
        })
    }

    /// Checks the stamp, fills the scan buffer with `fill`, and processes it. Every input scan
    /// gets an index, refused or not.
    fn step_with(
        &mut self,
        stamp: f64,
        odometry: Option<Pose2>,
        fill: impl FnOnce(&mut Scan, &SensorModel, &Pose2) -> Result<(), ScanError>,
    ) -> Result<StepOutput, PipelineError> {
        let r = self.check_stamp(stamp).and_then(|()| {
            fill(&mut self.scan, &self.model, &self.config.mount).map_err(PipelineError::Scan)?;
            self.process(odometry)
        });
        self.index += 1;
        r
    }

    /// Closes a feature scan still waiting for its bridge at the end of the input, with the
    /// prediction alone (no later scan exists to match across it): its pose is the last pose
    /// compounded with the interval so far, and its segments are not used. Returns its estimate.
    /// The global level's last result is taken first, so that [`Self::smoothed_pose`] gives
    /// the final poses (its report is the last of [`GlobalLevel::reports`]). The worker thread
    /// computed that result after the last closing's step, so no step reports its error: it is
    /// returned here, with the feature scan still pending: a second call gives its estimate.
    pub fn finish(&mut self) -> Result<Option<ScanEstimate>, PipelineError> {
        if let Some(h) = self.hierarchy.as_mut() {
            h.take().map_err(PipelineError::Hierarchy)?;
        }
        let Some(p) = self.pending.take() else {
            return Ok(None);
        };
        let (local, cov) = self.local_estimate();
        Ok(Some(self.estimate(p.index, p.stamp, true, local, &cov)))
    }

    fn check_stamp(&self, stamp: f64) -> Result<(), PipelineError> {
        if !stamp.is_finite() || self.last_stamp.is_some_and(|t| stamp < t) {
            return Err(PipelineError::BadStamp(stamp));
        }
        Ok(())
    }

    /// The wheel increment since the previous scan, from cumulative odometry poses.
    fn wheel_increment(
        &mut self,
        odometry: Option<Pose2>,
    ) -> Result<Option<(Pose2, Matrix3<f64>)>, PipelineError> {
        let Some(odo) = odometry else {
            self.last_odometry = None;
            return Ok(None);
        };
        if !odo.is_finite() {
            return Err(PipelineError::BadOdometry);
        }
        let inc = self
            .last_odometry
            .map(|prev| increment_from_poses(&prev, &odo, &self.config.odometry));
        self.last_odometry = Some(odo);
        Ok(inc)
    }

    fn role(&self, stamp: f64) -> ScanRole {
        if self.index == 0 {
            // W is the first pose; the grid has no evidence yet, so the first scan only seeds it.
            return ScanRole::Matching;
        }
        let due = match self.config.schedule {
            FeatureSchedule::EveryScans(n) => self.since_feature + 1 >= n,
            FeatureSchedule::Interval(s) => stamp - self.last_feature_stamp >= s,
            FeatureSchedule::Travel { metres, radians } => {
                self.travel.0 >= metres || self.travel.1 >= radians
            }
        };
        // Two feature scans in a row would leave no matching scan to bridge the first.
        if due && self.pending.is_none() {
            ScanRole::Feature
        } else {
            ScanRole::Matching
        }
    }

    fn process(&mut self, odometry: Option<Pose2>) -> Result<StepOutput, PipelineError> {
        let stamp = self.scan.stamp;
        let wheel = self.wheel_increment(odometry)?;
        let role = self.role(stamp);
        // The global level's result, when due at this scan: before the scan is placed.
        let taken = match self.hierarchy.as_mut() {
            Some(h) => h.poll(stamp).map_err(PipelineError::Hierarchy)?,
            None => None,
        };
        let mut out = match self.config.mode {
            Mode::Paper => self.process_paper(role, wheel)?,
            Mode::Baseline => self.process_baseline(role, wheel)?,
        };
        out.closed_map = out.closed_map.or(taken);
        self.last_stamp = Some(stamp);
        if role == ScanRole::Feature {
            self.since_feature = 0;
            self.last_feature_stamp = stamp;
            self.travel = (0.0, 0.0);
        } else {
            self.since_feature += 1;
        }
        Ok(out)
    }

    /// Pose and differential covariance of the robot now, in the current local map (W with one
    /// map): the EKF pose compounded with the motion since the last EKF step (§9.4, SPmodel form).
    fn local_estimate(&self) -> (Pose2, Matrix3<f64>) {
        let (partial, partial_cov) = match self.config.mode {
            Mode::Paper => self.altodom.partial(),
            Mode::Baseline => self.wheel_chain,
        };
        let robot = self.ekf.robot();
        let p_rr = self.ekf.map().robot_covariance();
        compound_differential(&robot, &p_rr, &partial, &partial_cov)
    }

    /// The estimate of a scan from its pose in the current local map (`cov_d` differential).
    fn estimate(
        &self,
        index: u64,
        stamp: f64,
        feature: bool,
        local: Pose2,
        cov_d: &Matrix3<f64>,
    ) -> ScanEstimate {
        let (map, pose, cov_d) = match &self.hierarchy {
            Some(h) => {
                let base = h.base(h.current());
                let (pose, cov) = compound_differential(&base, &h.base_covariance(), &local, cov_d);
                (h.current(), pose, cov)
            }
            None => (0, local, *cov_d),
        };
        ScanEstimate {
            index,
            stamp,
            feature,
            pose,
            covariance: differential_to_additive(pose.phi, &cov_d),
            local_map: map as u32,
            local_pose: local,
        }
    }

    /// The local maps (hierarchical SLAM), when on: adds the scan's points to the current
    /// map and closes it when due. Returns whether it was closed, and a result of the global
    /// level taken meanwhile.
    fn grow_local_map(
        &mut self,
        index: u64,
        grid_pose: Option<Pose2>,
    ) -> Result<(bool, Option<CloseReport>), PipelineError> {
        let Some(h) = self.hierarchy.as_mut() else {
            return Ok((false, None));
        };
        let local = self.ekf.robot();
        let scan = match self.config.mode {
            Mode::Paper => &self.feature_scan,
            Mode::Baseline => &self.scan,
        };
        // In paper mode only the points the grid supports: no people in the loop closures.
        let (grid, tau) = (&self.grid, self.config.extractor.support_threshold);
        let supported =
            |p: &Vector2<f64>| grid_pose.is_none_or(|g| grid.supports(&g.transform_point(p), tau));
        h.add_points(
            &local,
            scan.beams()
                .iter()
                .filter(|b| b.is_valid() && supported(&b.point))
                .map(|b| b.point),
        );
        if !h.due(self.map_travel, self.ekf.map().len()) {
            return Ok((false, None));
        }
        let map = self.ekf.map();
        // The rotation-scale error of the front end, which the matches' covariance lacks.
        let mut covariance = map.robot_covariance();
        covariance[(2, 2)] += (h.config().turn_scale_sigma * self.map_turn).powi(2);
        let stamp = scan.stamp;
        let (closed, taken) = h.close(
            index,
            stamp,
            &local,
            &covariance,
            (0..map.len()).map(|j| map.feature_segment(j)),
        );
        if closed {
            if self.map_ends.len() < self.map_ends.capacity() {
                self.map_ends.push(index);
            }
            self.chain_base = self.chain_base.compose(&local);
            self.ekf.start_local_map();
            self.map_travel = 0.0;
            self.map_turn = 0.0;
        }
        let taken = taken.map_err(PipelineError::Hierarchy)?;
        Ok((closed, taken))
    }

    fn note_motion(&mut self, pose: &Pose2) {
        let d = self.last_pose.between(pose);
        self.last_step = d;
        self.map_travel += d.translation().norm();
        self.map_turn += d.phi.abs();
        self.travel.0 += d.translation().norm();
        self.travel.1 += d.phi.abs();
        self.last_pose = *pose;
    }

    /// Leaves out of matching the beams that end in cells the grid holds as empty: returns
    /// true when some were, with `match_scan` then a copy of the scan without them (the copy is
    /// made only then). The scan is placed at the previous scan's pose moved by the wheel
    /// increment, or by the last motion when there is no odometry: the grid's stand-off in front
    /// of surfaces (decimetres) is far larger than the error of that guess.
    fn veto_free_space(&mut self, wheel: Option<Pose2>) -> bool {
        if self.config.free_space_veto > 1.0 || self.grid.updates() == 0 {
            return false;
        }
        let pose = self.last_pose.compose(&wheel.unwrap_or(self.last_step));
        let mut vetoed = false;
        for (i, b) in self.scan.beams().iter().enumerate() {
            if b.is_valid()
                && self.grid.empty_at(&pose.transform_point(&b.point))
                    >= self.config.free_space_veto
            {
                if !vetoed {
                    self.match_scan.copy_from(&self.scan);
                    vetoed = true;
                }
                self.match_scan
                    .invalidate(i, crate::sensor::InvalidReading::InFreeSpace);
            }
        }
        vetoed
    }

    fn process_paper(
        &mut self,
        role: ScanRole,
        wheel: Option<(Pose2, Matrix3<f64>)>,
    ) -> Result<StepOutput, PipelineError> {
        let mut out = StepOutput::default();
        let vetoed = self.veto_free_space(wheel.map(|w| w.0));
        let matched = if vetoed { &self.match_scan } else { &self.scan };
        let report = self
            .altodom
            .push(matched, role, wheel)
            .map_err(PipelineError::AltOdom)?;
        out.increment_source = report.source;
        if role == ScanRole::Feature {
            // Kept until the bridge over it is known (next scan).
            std::mem::swap(&mut self.scan, &mut self.feature_scan);
            self.pending = Some(PendingFeature {
                index: self.index,
                stamp: self.feature_scan.stamp,
            });
            return Ok(out);
        }
        if let Some(interval) = report.interval {
            let p = self
                .pending
                .take()
                .expect("an interval closes only at a pending feature scan");
            let t0 = Instant::now();
            self.ekf
                .predict(&interval.displacement, &interval.covariance)
                .map_err(PipelineError::Ekf)?;
            let pose = self.chain_base.compose(&self.ekf.robot());
            self.grid
                .update(&self.feature_scan, &pose)
                .map_err(PipelineError::Grid)?;
            let extraction = self
                .extractor
                .extract(
                    &self.feature_scan,
                    Some((&self.grid, &pose)),
                    &mut self.segments,
                )
                .map_err(PipelineError::Extract)?;
            let update = self
                .ekf
                .update(self.segments.as_slice())
                .map_err(PipelineError::Ekf)?;
            let estimation_time_s = t0.elapsed().as_secs_f64();
            let estimate = self.estimate(
                p.index,
                p.stamp,
                true,
                self.ekf.robot(),
                &self.ekf.map().robot_covariance(),
            );
            out.push(estimate);
            let (closed_map, taken) = self.grow_local_map(p.index, Some(pose))?;
            out.closed_map = taken;
            out.ekf = Some(EkfStep {
                index: p.index,
                stamp: p.stamp,
                extraction,
                update,
                estimation_time_s,
                wlsm_increments: interval.wlsm + interval.fused,
                fallback_increments: interval.wheel + interval.prior,
                closed_map,
            });
        }
        let (local, cov) = self.local_estimate();
        let pose = self.chain_base.compose(&local);
        self.grid
            .update(&self.scan, &pose)
            .map_err(PipelineError::Grid)?;
        self.note_motion(&pose);
        out.push(self.estimate(self.index, self.scan.stamp, false, local, &cov));
        Ok(out)
    }

    fn process_baseline(
        &mut self,
        role: ScanRole,
        wheel: Option<(Pose2, Matrix3<f64>)>,
    ) -> Result<StepOutput, PipelineError> {
        let mut out = StepOutput::default();
        match wheel {
            Some((inc, sigma)) => {
                let q = additive_to_differential(inc.phi, &sigma);
                let (chain, chain_cov) = self.wheel_chain;
                self.wheel_chain = compound_differential(&chain, &chain_cov, &inc, &q);
            }
            // The first scan has no increment; later scans must have one.
            None if self.index == 0 => {}
            None => return Err(PipelineError::OdometryRequired),
        }
        let feature = role == ScanRole::Feature;
        if feature {
            let t0 = Instant::now();
            let (u, q) = self.wheel_chain;
            self.ekf.predict(&u, &q).map_err(PipelineError::Ekf)?;
            self.wheel_chain = (Pose2::IDENTITY, Matrix3::zeros());
            let extraction = self
                .extractor
                .extract(&self.scan, None, &mut self.segments)
                .map_err(PipelineError::Extract)?;
            let update = self
                .ekf
                .update(self.segments.as_slice())
                .map_err(PipelineError::Ekf)?;
            let estimation_time_s = t0.elapsed().as_secs_f64();
            // The scan's estimate belongs to the map it updated, closed or not.
            let (local, cov) = self.local_estimate();
            let estimate = self.estimate(self.index, self.scan.stamp, true, local, &cov);
            let chain_pose = self.chain_base.compose(&local);
            let (closed_map, taken) = self.grow_local_map(self.index, None)?;
            out.closed_map = taken;
            out.ekf = Some(EkfStep {
                index: self.index,
                stamp: self.scan.stamp,
                extraction,
                update,
                estimation_time_s,
                wlsm_increments: 0,
                fallback_increments: self.since_feature + 1,
                closed_map,
            });
            self.note_motion(&chain_pose);
            out.push(estimate);
            return Ok(out);
        }
        let (local, cov) = self.local_estimate();
        self.note_motion(&self.chain_base.compose(&local));
        out.push(self.estimate(self.index, self.scan.stamp, feature, local, &cov));
        Ok(out)
    }
}
