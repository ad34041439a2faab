//! The stochastic map of SPmodel segments: EKF-SLAM of the paper's section IV (§10–§12).
//!
//! * [`StochasticMap`]: robot and segment locations in W (the initial robot frame) with the joint
//!   covariance of their SPmodel perturbations (§10.2), capacity fixed at construction.
//! * [`EkfSlam::predict`]: SPmodel motion model (§10.3).
//! * [`EkfSlam::update`]: pairing (§10.4), individual compatibility with the overlap test and
//!   JCBB (§11), the joint Joseph-form update with exact centering (§10.5, §10.6), endpoint
//!   extension (§10.8) and augmentation with the unmatched segments (§10.7).
//! * [`consistency`]: SPmodel NEES and NIS (§12).
//!
//! Nothing is allocated after construction: `P`, the gains, the IC table and the JCBB stacks are
//! sized by [`EkfConfig::capacity`] and [`EkfConfig::max_observations`].

pub mod consistency;
pub mod jcbb;
pub mod map;
pub mod pairing;
pub mod update;

pub use jcbb::{Association, Candidate};
pub use map::{FeatureStatus, MapFeature, StochasticMap};
pub use pairing::{pairing, Pairing};

use nalgebra::Matrix3;

use crate::chi2::Chi2Table;
use crate::frontend::segment::Segment;
use crate::geometry::Pose2;
use crate::ConfigError;

/// Optional validation of new features. **Not in the paper**, whose behaviour is [`Self::Off`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum FeatureValidation {
    /// Every unmatched observation becomes a confirmed feature for good (the paper).
    Off,
    /// New features enter as [`FeatureStatus::Tentative`]; they become confirmed after
    /// `confirm_after` pairings, and are removed from the state (marginalised) if still tentative
    /// more than `max_age` EKF updates after their creation. Meant to drop segments of dynamic
    /// objects or spurious extractions that are seen once.
    Tentative {
        /// Pairings needed for confirmation (≥ 1).
        confirm_after: u32,
        /// EKF updates a tentative feature may wait for its confirmation (≥ 1).
        max_age: u32,
    },
}

/// Configuration of the EKF stage.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct EkfConfig {
    /// Maximum number of map features. `P` takes `(3 + 2·capacity)²` f64 (32 MB at 1000); 1000
    /// covers the paper's maps (a few hundred segments) and the benchmark range.
    pub capacity: usize,
    /// Maximum number of observed segments per update. An IEPF scan of an indoor scene gives
    /// 5–30 segments; 64 leaves room.
    pub max_observations: usize,
    /// Probability of the individual-compatibility χ²₂ gate. The paper gives none; 0.99 is the
    /// value of the Zaragoza JCBB code (`savechi2.m`, §11).
    pub ic_probability: f64,
    /// Probability of the joint-compatibility χ²_{2p} gate; 0.99 as for IC.
    pub jc_probability: f64,
    /// Tolerance τ of the extent overlap test (m): an observation must reach within τ of F's
    /// extent. 0.5 m covers the new wall seen between two EKF steps (10 scans at ≤ 0.5 m/s
    /// at 5 Hz is ≤ 1 m of travel, about half of it newly visible ahead).
    pub overlap_tolerance_m: f64,
    /// Pairs whose relative orientation `|φ_FE|` exceeds this (rad) are incompatible without a
    /// Mahalanobis test: segments keep free space on their left, so an anti-parallel pair is the
    /// other face of a wall. π/4 is far beyond any heading error the filter can linearise.
    pub max_relative_angle_rad: f64,
    /// IC candidates kept per observation, the smallest `D²` first. Bounds memory and the
    /// JCBB branching factor; 8 is far above the 1–3 of a well-localised robot.
    pub max_candidates: usize,
    /// JCBB node budget per update (see [`jcbb`]): a hard bound on the search work, reached only
    /// in pathological, highly ambiguous scenes; the best hypothesis found so far is then used.
    pub jcbb_node_budget: u64,
    /// Feature validation policy; [`FeatureValidation::Off`] (the paper) by default.
    pub validation: FeatureValidation,
    /// Whether an observation that is individually compatible with some feature but left
    /// unpaired by JCBB ("ambiguous", e.g. a joint-gate tail event) becomes a new feature. The
    /// paper adds every unmatched observation, so `true` by default; `false` avoids the
    /// duplicate of a known wall that such an observation creates.
    pub augment_ambiguous: bool,
    /// Prediction-fault test (**not in the paper**): standard deviation σ_m (m) of the
    /// translation of a fault of the predicted displacement (a scan-matching increment
    /// converged to a wrong minimum, a wheel slip); with [`Self::fault_sigma_rad`] σ_rad. Both
    /// 0: no test. Otherwise each update also associates under the hypothesis "the prediction
    /// carries the extra noise `Q_f = diag(σ_m², σ_m², σ_rad²)`" (in the robot frame, added
    /// to `P_RR`); if that pairs at least
    /// [`Self::fault_min_gain`] more observations jointly compatibly than the nominal
    /// association, the fault is accepted: `Q_f` stays in `P` and the update uses the larger
    /// hypothesis. Without it a jump of a few σ of the prediction puts every re-observed wall
    /// outside its gate, the walls are duplicated and the error is frozen into the map. On the
    /// simulator's `poor-odometry-loop` WLSM occasionally jumps 1–7 cm in one increment (a
    /// turn on the spot, a corridor) against a claimed σ of millimetres; this is what drove its
    /// pose NEES. Default 0.05 m with 0.02 rad: measured on that scenario, seeds 1–6 (mean
    /// pose NEES 5.07 → 2.93) and confirmed on seeds 7–12 (29.1 → 2.68, RMS error 17 → 5 mm);
    /// 0.1 m with 0.03 rad let one wrong pairing through in 6 runs. With the keyframe
    /// alternative odometry and its jump gate (which remove most of those jumps upstream) the
    /// test still brings the NEES from 5.08 to 3.56, and Intel from 1.40 m to 0.83 m; on
    /// `corridor-people` it costs 3 mm of RMS error (0.007 → 0.010 m, seeds 1–3).
    pub fault_sigma_m: f64,
    /// Standard deviation σ_rad (rad) of the heading of a prediction fault (see
    /// [`Self::fault_sigma_m`]).
    pub fault_sigma_rad: f64,
    /// Extra pairings (count, ≥ 1) the fault hypothesis needs to be accepted. It must also be
    /// jointly compatible under the widened prior, which is the real test. Default 1: with 2 the
    /// test missed the faults seen by only three or four segments (seeds 1–6 above: NEES 18).
    pub fault_min_gain: usize,
    /// Map hygiene (**not in the paper**): a feature never re-observed (no pairing since its
    /// creation) that was in view at this many EKF updates is removed from the state
    /// (marginalised, exact for a Gaussian); 0 turns it off. In view: its midpoint closer than
    /// [`Self::visibility_range_m`], in front of the robot (the scanner's 180° field) and the
    /// robot on its free side. Occlusion is not modelled, which is why the count must be
    /// several updates and only never-confirmed features qualify. Such features are the
    /// clutter and the spurious or duplicated segments that every update pays O(n²) for and
    /// that wait to be paired wrongly. Default 3: on the Intel log (one map) better relations
    /// in every paired run (1.84 → 1.25 m with the other defaults), while the simulator's
    /// claims and pose NEES are unchanged; 10 misses helped less (1.01 m), and occlusion makes
    /// 1 or 2 risky (docs/ekf.md).
    pub prune_missed_after: u32,
    /// Range (m) within which a feature counts as in view for [`Self::prune_missed_after`].
    /// 4 m: indoors most walls seen by the line extractor are closer, and the extraction of
    /// farther walls is sparse (few points per segment at 1° beams).
    pub visibility_range_m: f64,
}

impl Default for EkfConfig {
    fn default() -> Self {
        EkfConfig {
            capacity: 1000,
            max_observations: 64,
            ic_probability: 0.99,
            jc_probability: 0.99,
            overlap_tolerance_m: 0.5,
            max_relative_angle_rad: std::f64::consts::FRAC_PI_4,
            max_candidates: 8,
            jcbb_node_budget: 20_000,
            validation: FeatureValidation::Off,
            augment_ambiguous: true,
            fault_sigma_m: 0.05,
            fault_sigma_rad: 0.02,
            fault_min_gain: 1,
            prune_missed_after: 3,
            visibility_range_m: 4.0,
        }
    }
}

impl EkfConfig {
    /// Checks every parameter's domain.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let prob = |p: f64| p > 0.0 && p < 1.0;
        if self.capacity == 0 || self.capacity > 100_000 {
            return Err(ConfigError::new("ekf.capacity", "must be in 1..=100000"));
        }
        if self.max_observations == 0 || self.max_observations > 1024 {
            return Err(ConfigError::new(
                "ekf.max_observations",
                "must be in 1..=1024",
            ));
        }
        if !prob(self.ic_probability) {
            return Err(ConfigError::new("ekf.ic_probability", "must be in (0, 1)"));
        }
        if !prob(self.jc_probability) {
            return Err(ConfigError::new("ekf.jc_probability", "must be in (0, 1)"));
        }
        if !(self.overlap_tolerance_m >= 0.0 && self.overlap_tolerance_m.is_finite()) {
            return Err(ConfigError::new(
                "ekf.overlap_tolerance_m",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.max_relative_angle_rad > 0.0
            && self.max_relative_angle_rad < std::f64::consts::FRAC_PI_2)
        {
            return Err(ConfigError::new(
                "ekf.max_relative_angle_rad",
                "must be in (0, π/2)",
            ));
        }
        if self.max_candidates == 0 || self.max_candidates > 64 {
            return Err(ConfigError::new("ekf.max_candidates", "must be in 1..=64"));
        }
        if self.jcbb_node_budget == 0 {
            return Err(ConfigError::new("ekf.jcbb_node_budget", "must be ≥ 1"));
        }
        for (v, name) in [
            (self.fault_sigma_m, "ekf.fault_sigma_m"),
            (self.fault_sigma_rad, "ekf.fault_sigma_rad"),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError::new(name, "must be finite and ≥ 0"));
            }
        }
        if !(self.visibility_range_m > 0.0 && self.visibility_range_m.is_finite()) {
            return Err(ConfigError::new(
                "ekf.visibility_range_m",
                "must be finite and > 0",
            ));
        }
        if self.fault_min_gain == 0 {
            return Err(ConfigError::new("ekf.fault_min_gain", "must be ≥ 1"));
        }
        if let FeatureValidation::Tentative {
            confirm_after,
            max_age,
        } = self.validation
        {
            if confirm_after == 0 || max_age == 0 {
                return Err(ConfigError::new(
                    "ekf.validation",
                    "confirm_after and max_age must be ≥ 1",
                ));
            }
        }
        Ok(())
    }
}

/// Bad input to [`EkfSlam::predict`] or [`EkfSlam::update`]; the state is unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EkfError {
    /// A displacement or covariance is non-finite, or a covariance has a negative variance.
    InvalidMotion,
    /// Observation `index` is non-finite, has a non-positive-definite covariance or `s_min > s_max`.
    InvalidObservation {
        /// Index in the slice given to `update`.
        index: usize,
    },
    /// More observations than [`EkfConfig::max_observations`].
    TooManyObservations {
        /// Number given.
        given: usize,
        /// The configured maximum.
        max: usize,
    },
    /// The joint innovation covariance was not positive definite (round-off on a degenerate
    /// state); the update was skipped.
    NumericalFailure,
}

impl std::fmt::Display for EkfError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EkfError::InvalidMotion => write!(f, "invalid displacement or covariance"),
            EkfError::InvalidObservation { index } => write!(f, "invalid observation {index}"),
            EkfError::TooManyObservations { given, max } => {
                write!(f, "{given} observations exceed the maximum {max}")
            }
            EkfError::NumericalFailure => write!(f, "innovation covariance not positive definite"),
        }
    }
}

impl std::error::Error for EkfError {}

/// Diagnostics of one EKF update.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateReport {
    /// Observed segments given.
    pub observations: usize,
    /// Observations paired with a map feature.
    pub matched: usize,
    /// `matched / observations` (0 with no observation).
    pub matching_ratio: f64,
    /// Individually compatible (observation, feature) pairs kept for JCBB.
    pub ic_candidates: usize,
    /// Unpaired observations that had individually compatible candidates.
    pub ambiguous: usize,
    /// Features added from unmatched observations.
    pub added: usize,
    /// Unmatched observations not added because the map is full (capacity overflow).
    pub rejected_capacity: usize,
    /// True when the prediction-fault hypothesis was accepted ([`EkfConfig::fault_sigma_m`]).
    pub prediction_fault: bool,
    /// Features removed by the validation policy or by map hygiene
    /// ([`EkfConfig::prune_missed_after`]).
    pub pruned: usize,
    /// Map size after the update.
    pub map_size: usize,
    /// Normalised innovation squared of the joint pairing (dimensionless).
    pub nis: f64,
    /// Degrees of freedom of `nis` (`2 · matched`).
    pub nis_dof: usize,
    /// The correction of the robot estimate by this update, `d̂_R` in the predicted robot frame
    /// (m, m, rad); identity without pairings.
    pub robot_correction: Pose2,
    /// Squared Mahalanobis distance of that correction under the prior robot covariance
    /// (including an accepted fault's noise), `d̂_Rᵀ P_RR⁻¹ d̂_R` (dimensionless; 0 without
    /// pairings). Below χ²₃ for a correction the prior finds plausible.
    pub correction_d2: f64,
    /// JCBB nodes explored.
    pub jcbb_nodes: u64,
    /// True when JCBB stopped on its node budget.
    pub jcbb_budget_exhausted: bool,
}

/// EKF-SLAM with a stochastic map of SPmodel segments.
#[derive(Debug, Clone)]
pub struct EkfSlam {
    config: EkfConfig,
    map: StochasticMap,
    assoc: Association,
    buffers: update::UpdateBuffers,
    pairs: Vec<Candidate>,
    pair_obs: Vec<usize>,
    ic_chi2: f64,
    jc_chi2: Chi2Table,
    steps: u64,
}

impl EkfSlam {
    /// A filter with the robot at the origin of W with zero uncertainty (W is the initial pose).
    pub fn new(config: EkfConfig) -> Result<Self, ConfigError> {
        Self::with_initial_pose(config, Pose2::IDENTITY, &Matrix3::zeros())
    }

    /// A filter with the robot at `pose` with the differential covariance `cov`
    /// (m², m·rad, rad²).
    pub fn with_initial_pose(
        config: EkfConfig,
        pose: Pose2,
        cov: &Matrix3<f64>,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        if !pose.is_finite() || cov.iter().any(|v| !v.is_finite()) {
            return Err(ConfigError::new("ekf.initial_pose", "must be finite"));
        }
        let n = 3 + 2 * config.capacity;
        let ic_chi2 = crate::chi2::chi2_quantile(config.ic_probability, 2);
        let jc_chi2 = Chi2Table::new(config.jc_probability, 2 * config.max_observations as u32);
        Ok(EkfSlam {
            map: StochasticMap::new(config.capacity, pose, cov),
            assoc: Association::new(
                config.max_observations,
                config.max_candidates,
                config.jcbb_node_budget,
            ),
            buffers: update::UpdateBuffers::new(n, config.max_observations),
            pairs: Vec::with_capacity(config.max_observations),
            pair_obs: Vec::with_capacity(config.max_observations),
            ic_chi2,
            jc_chi2,
            steps: 0,
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EkfConfig {
        &self.config
    }

    /// The stochastic map.
    pub fn map(&self) -> &StochasticMap {
        &self.map
    }

    /// The robot location estimate `x̂_WR` (m, rad).
    pub fn robot(&self) -> Pose2 {
        self.map.robot()
    }

    /// The association of the last update (or [`Self::associate`] call).
    pub fn association(&self) -> &Association {
        &self.assoc
    }

    /// Starts a new local map ([`StochasticMap::restart`]): the robot's pose now becomes the base
    /// of an empty map, with zero uncertainty. Call it after reading the closed map's robot
    /// estimate and covariance, which are the relative location of the new base in the old one.
    pub fn start_local_map(&mut self) {
        self.map.restart();
    }

    /// Number of updates performed.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Prediction with the displacement `u` (robot frame at the previous step, m, rad) and its
    /// SPmodel differential covariance `q_d` (§10.3). For an additive covariance Σ of `u` in the
    /// previous robot frame use `q_d = geometry::additive_to_differential(u.phi, Σ)` (§3.2).
    pub fn predict(&mut self, u: &Pose2, q_d: &Matrix3<f64>) -> Result<(), EkfError> {
        if !u.is_finite() || q_d.iter().any(|v| !v.is_finite()) || (0..3).any(|i| q_d[(i, i)] < 0.0)
        {
            return Err(EkfError::InvalidMotion);
        }
        let mut q = *q_d;
        crate::geometry::symmetrize3(&mut q);
        self.map.predict(u, &q);
        Ok(())
    }

    fn check_observations(&self, obs: &[Segment]) -> Result<(), EkfError> {
        if obs.len() > self.config.max_observations {
            return Err(EkfError::TooManyObservations {
                given: obs.len(),
                max: self.config.max_observations,
            });
        }
        for (index, o) in obs.iter().enumerate() {
            let c = &o.covariance;
            let ok = o.location.is_finite()
                && o.s_min.is_finite()
                && o.s_max.is_finite()
                && o.s_min <= o.s_max
                && c.iter().all(|v| v.is_finite())
                && c[(0, 0)] > 0.0
                && c[(0, 0)] * c[(1, 1)] - c[(0, 1)] * c[(1, 0)] > 0.0;
            if !ok {
                return Err(EkfError::InvalidObservation { index });
            }
        }
        Ok(())
    }

    /// Individual compatibility and JCBB for `obs` (robot frame) against the current map,
    /// without changing the state; read the result with [`Self::association`].
    pub fn associate(&mut self, obs: &[Segment]) -> Result<&Association, EkfError> {
        self.check_observations(obs)?;
        self.associate_unchecked(obs);
        Ok(&self.assoc)
    }

    fn associate_unchecked(&mut self, obs: &[Segment]) {
        let map = &self.map;
        let robot = map.robot();
        let prr = map.robot_covariance();
        self.assoc.reset(obs.len());
        for (i, o) in obs.iter().enumerate() {
            for (j, f) in map.features().iter().enumerate() {
                let pr = pairing(&robot, &f.location, &o.location);
                if pr.h[1].abs() > self.config.max_relative_angle_rad {
                    continue;
                }
                let (a, b) = pairing::endpoints_in_feature(&pr.x_fe, o.s_min, o.s_max);
                if !pairing::extents_overlap(
                    a,
                    b,
                    f.s_min,
                    f.s_max,
                    self.config.overlap_tolerance_m,
                ) {
                    continue;
                }
                let k = map::feature_index(j);
                let prf: nalgebra::Matrix3x2<f64> = map.block(0, k);
                let pff: nalgebra::Matrix2<f64> = map.block(k, k);
                let hph = pr.h_r * prr * pr.h_r.transpose()
                    + pr.h_r * prf * pr.h_f.transpose()
                    + pr.h_f * prf.transpose() * pr.h_r.transpose()
                    + pr.h_f * pff * pr.h_f.transpose();
                let r = pr.g * o.covariance * pr.g.transpose();
                let s = hph + r;
                let Some(inv) = s.try_inverse() else { continue };
                let d2 = (pr.h.transpose() * inv * pr.h)[0];
                if d2 < self.ic_chi2 {
                    self.assoc.offer(
                        i,
                        Candidate {
                            feature: j,
                            d2,
                            pairing: pr,
                            s,
                            r,
                        },
                    );
                }
            }
        }
        self.assoc.search(&self.map, &self.jc_chi2);
    }

    /// One EKF update with the observed segments `obs` (robot frame, e.g. from §7.3): data
    /// association, joint update with centering, endpoint extension, augmentation, and the
    /// optional validation policy. O(n² m). On `Err` the state is unchanged.
    pub fn update(&mut self, obs: &[Segment]) -> Result<UpdateReport, EkfError> {
        self.check_observations(obs)?;
        self.update_checked(obs)
    }

    /// Association with the prediction-fault test of [`EkfConfig::fault_sigma_m`]. Returns
    /// the robot covariance to restore if the update fails and whether the fault was accepted.
    fn associate_with_fault_test(&mut self, obs: &[Segment]) -> (Matrix3<f64>, bool) {
        let saved = self.map.robot_covariance();
        self.associate_unchecked(obs);
        let (sm, sr) = (self.config.fault_sigma_m, self.config.fault_sigma_rad);
        if sm == 0.0 && sr == 0.0 {
            return (saved, false);
        }
        let nominal = self.assoc.pairings();
        if nominal + self.config.fault_min_gain > obs.len() {
            return (saved, false);
        }
        let q = Matrix3::from_diagonal(&nalgebra::Vector3::new(sm * sm, sm * sm, sr * sr));
        self.map.set_robot_covariance(&(saved + q));
        self.associate_unchecked(obs);
        if self.assoc.pairings() >= nominal + self.config.fault_min_gain {
            return (saved, true);
        }
        self.map.set_robot_covariance(&saved);
        self.associate_unchecked(obs);
        (saved, false)
    }

    /// Whether feature `f` is in view of the robot at `robot` (see
    /// [`EkfConfig::prune_missed_after`]).
    pub fn in_view(&self, robot: &Pose2, f: &MapFeature) -> bool {
        let mid = 0.5 * (f.s_min + f.s_max);
        let (s, c) = f.location.phi.sin_cos();
        let (mx, my) = (f.location.x + mid * c, f.location.y + mid * s);
        let m_r = robot.inverse_transform_point(&nalgebra::Vector2::new(mx, my));
        let r_f = f.location.inverse().compose(robot);
        m_r.x > 0.0 && m_r.norm() < self.config.visibility_range_m && r_f.y > 0.0
    }

    /// Counts a miss for every never re-observed feature in view and not paired by update
    /// `step`, and marginalises those at [`EkfConfig::prune_missed_after`] misses. Returns how
    /// many were removed. O(n) plus O(n) per removal.
    fn prune_missed(&mut self, step: u64) -> usize {
        let limit = self.config.prune_missed_after;
        if limit == 0 {
            return 0;
        }
        let robot = self.map.robot();
        let mut pruned = 0;
        for j in (0..self.map.len()).rev() {
            let f = *self.map.feature(j);
            if f.matches > 0 || f.created_step == step || !self.in_view(&robot, &f) {
                continue;
            }
            let missed = f.missed + 1;
            if missed >= limit {
                self.map.remove_feature(j);
                pruned += 1;
            } else {
                self.map.features_mut()[j].missed = missed;
            }
        }
        pruned
    }

    fn update_checked(&mut self, obs: &[Segment]) -> Result<UpdateReport, EkfError> {
        let (saved, fault) = self.associate_with_fault_test(obs);
        let prior = self.map.robot_covariance();
        self.pairs.clear();
        self.pair_obs.clear();
        let mut ic = 0;
        for i in 0..obs.len() {
            ic += self.assoc.candidate_count(i);
            if let Some(c) = self.assoc.paired_candidate(i) {
                self.pairs.push(*c);
                self.pair_obs.push(i);
            }
        }
        let ju = match update::joint_update(&mut self.map, &mut self.buffers, &self.pairs) {
            Ok(ju) => ju,
            Err(_) => {
                self.map.set_robot_covariance(&saved);
                return Err(EkfError::NumericalFailure);
            }
        };
        self.steps += 1;
        let step = self.steps;
        self.extend_matched(obs, step);
        let (added, rejected, ambiguous) = self.augment_unmatched(obs, step);
        // Map hygiene: count the misses of never re-observed features in view, drop them.
        let mut pruned = self.prune_missed(step);
        // Validation policy: marginalise tentative features that were not confirmed in time.
        pruned += self.drop_unconfirmed(step);
        let matched = self.pairs.len();
        Ok(UpdateReport {
            observations: obs.len(),
            matched,
            matching_ratio: if obs.is_empty() {
                0.0
            } else {
                matched as f64 / obs.len() as f64
            },
            ic_candidates: ic,
            ambiguous,
            added,
            rejected_capacity: rejected,
            prediction_fault: fault,
            pruned,
            map_size: self.map.len(),
            nis: ju.nis,
            nis_dof: ju.dof,
            robot_correction: ju.robot_correction,
            correction_d2: prior.try_inverse().map_or(0.0, |inv| {
                let d = ju.robot_correction.to_vector();
                (d.transpose() * inv * d)[0]
            }),
            jcbb_nodes: self.assoc.nodes(),
            jcbb_budget_exhausted: self.assoc.budget_exhausted(),
        })
    }

    /// Endpoint extension (§10.8) of the matched features, with the updated and centred
    /// estimates; their match counts, and confirmation under the validation policy.
    fn extend_matched(&mut self, obs: &[Segment], step: u64) {
        let robot = self.map.robot();
        for (c, &i) in self.pairs.iter().zip(&self.pair_obs) {
            let o = &obs[i];
            let x_fe = self.map.features()[c.feature]
                .location
                .inverse()
                .compose(&robot)
                .compose(&o.location);
            let (a, b) = pairing::endpoints_in_feature(&x_fe, o.s_min, o.s_max);
            let f = &self.map.features()[c.feature];
            let (lo, hi) = (f.s_min.min(a), f.s_max.max(b));
            let f = &mut self.map.features_mut()[c.feature];
            f.s_min = lo;
            f.s_max = hi;
            if f.last_matched_step != step {
                f.matches += 1;
                f.last_matched_step = step;
            }
            if let FeatureValidation::Tentative { confirm_after, .. } = self.config.validation {
                if f.matches >= confirm_after {
                    f.status = FeatureStatus::Confirmed;
                }
            }
        }
    }

    /// Augmentation with the unmatched observations (§10.7): (added, rejected for capacity,
    /// ambiguous) counts.
    fn augment_unmatched(&mut self, obs: &[Segment], step: u64) -> (usize, usize, usize) {
        let status = match self.config.validation {
            FeatureValidation::Off => FeatureStatus::Confirmed,
            FeatureValidation::Tentative { .. } => FeatureStatus::Tentative,
        };
        let (mut added, mut rejected, mut ambiguous) = (0, 0, 0);
        for (i, o) in obs.iter().enumerate() {
            if self.assoc.paired_feature(i).is_some() {
                continue;
            }
            if self.assoc.candidate_count(i) > 0 {
                ambiguous += 1;
                if !self.config.augment_ambiguous {
                    continue;
                }
            }
            match self.map.augment(o, step, status) {
                Some(_) => added += 1,
                None => rejected += 1,
            }
        }
        (added, rejected, ambiguous)
    }

    /// Validation policy: tentative features not confirmed in time are marginalised (count).
    fn drop_unconfirmed(&mut self, step: u64) -> usize {
        let mut dropped = 0;
        if let FeatureValidation::Tentative { max_age, .. } = self.config.validation {
            for j in (0..self.map.len()).rev() {
                let f = self.map.feature(j);
                if f.status == FeatureStatus::Tentative
                    && step - f.created_step > u64::from(max_age)
                {
                    self.map.remove_feature(j);
                    dropped += 1;
                }
            }
        }
        dropped
    }
}

#[cfg(test)]
mod tests;
