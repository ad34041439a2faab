//! The alternative odometry of the paper's section V (`docs/algorithms.md` §1, §8.9, §9.4):
//! the displacement between two consecutive EKF steps composed from WLSM matches of the scans
//! between them, with SPmodel compounding of the covariances,
//! `C_0k = J(⊖x̂_k−1,k) C_0,k−1 J(⊖x̂_k−1,k)ᵀ + Q_d,k` ([`compound_differential`]).
//!
//! # Scans, roles and the independence rule
//!
//! Every scan is pushed with its [`ScanRole`]. A [`ScanRole::Feature`] scan is the one the EKF
//! extracts segments from (one in about ten, §1): the paper forbids using it for matching, or
//! the prediction and the update would share data and the filter would count it twice. Its
//! ranges are **never read** here; only its time stamp is. It is never a keyframe.
//!
//! # Keyframes
//!
//! Each matching scan is matched with a **keyframe**, an earlier matching scan held as the
//! matcher's reference, not with the scan before it: chaining scan-to-scan adds one match's
//! error per scan, and at 5 Hz that random walk runs even while the robot stands still. The
//! pose of a scan relative to its keyframe is one match (its covariance is that match's, not a
//! chain's); only keyframe-to-keyframe links are compounded. The guess of a match is the
//! previous scan's pose relative to the keyframe moved by the wheel increment (or the constant
//! velocity).
//!
//! A scan's match leaves the keyframe criteria when it is not one plain, well-constrained
//! match (it failed, fell back to the wheels, was fused or degenerate: then the keyframe-relative
//! pose carries the wheels' or the guess's error along some direction), when it is farther
//! than [`AltOdomConfig::keyframe_translation_m`] or turned more than
//! [`AltOdomConfig::keyframe_rotation_rad`] from the keyframe, or when fewer than
//! [`AltOdomConfig::keyframe_min_overlap`] of its points found a partner. Then the **previous**
//! scan, whose match was still within the criteria, becomes the keyframe (its link is that good
//! match) and the scan is matched again with it; if it still leaves the criteria (or the
//! previous scan was the keyframe already), the scan itself becomes the keyframe.
//!
//! With [`AltOdomConfig::local_map`] (the default) the reference is a local map of two
//! keyframes: a keyframe replaced through a good match made with wheel odometry present stays in
//! the matcher's reference, at its pose in the new keyframe's frame (that match), so that a scan
//! that left the new keyframe's view of a place is still matched with the older one's.
//!
//! # Bridging the two ends of an interval (§14, open point 3)
//!
//! The EKF needs the displacement between the poses of two feature scans, `F_{k−1}` and `F_k`.
//! The feature scan `F_k` is skipped: the scan **before** it, `M_n`, and the scan **after** it,
//! `M'_1`, both have poses relative to the keyframe `K` (`M'_1` matched with `K`, or with the
//! re-keyed `M_n`), and no data of `F_k` enters, with or without wheel odometry. Then:
//!
//! * the increment `x = x_{M_n M'_1}` is split at the feature scan's time stamp,
//!   `τ = (t_F − t_{M_n}) / (t_{M'_1} − t_{M_n})`, by SE(2) interpolation at constant velocity
//!   (the geodesic `exp(τ log x)`): `x_{K F} = x_{K M_n} ⊕ exp(τ log x)`;
//! * its covariance is `(1−τ) Σ_{K M_n} + τ Σ_{K M'_1}` (both additive in K's frame), which is at
//!   least the covariance of the interpolated pose whatever the correlation of the two matches
//!   (by convexity), plus an interpolation term for the deviation from constant velocity over
//!   the scan period, from an RMS acceleration ([`AltOdomConfig::bridge_accel_m_s2`],
//!   [`AltOdomConfig::bridge_accel_rad_s2`]);
//! * interval k is the chain from `F_{k−1}` to `K` compounded with `x_{K F}`; interval k+1
//!   starts with `⊖x_{K F}`. The two share that error (they telescope), and the compounding
//!   treats all links as independent, which is conservative;
//! * when the match fails or is degenerate and wheel odometry is present, the wheel increment
//!   `M_n → F` is used instead of the interpolation.
//!
//! The price is one scan period of latency: interval k is complete only when `M'_1` arrives.
//! The alternatives were worse: wheel odometry for the two end increments (impossible
//! lidar-only, and the poorly modelled odometry is what WLSM is there to replace), or matching
//! against the feature scan (breaks the independence the paper insists on).
//!
//! # Sources of an increment
//!
//! A match is used when it converged, overlaps enough ([`AltOdomConfig::min_overlap`]), fits the
//! noise model ([`AltOdomConfig::max_mean_chi2`]) and is not degenerate. Otherwise the wheel
//! increment (with its covariance) replaces it ([`IncrementSource::Wheel`]); with
//! [`AltOdomConfig::fuse_degenerate`] (the default) a degenerate match is fused with the
//! wheel increment instead (§8.9, [`fuse`]): the match still measures the rotation and the
//! translation across the weak direction, the wheels the rest, and the fused covariance is never
//! above the wheels' in any direction (with wheels present no increment is less certain than
//! theirs). Lidar-only, after a good increment, a degenerate match is fused the same way with
//! the constant-increment guess, whose standard deviations are the jump gates (along the weak
//! direction the match kept its start, the guess, and its 1 m covariance floor there would let
//! the EKF's next pairing move the robot metres along a corridor); without a fresh increment it
//! is kept, its covariance large along the unobservable direction. A good
//! match is never fused with the wheels (fusion under the wheels' model took the Intel log
//! from 0.040 m to 4.0 m: `docs/tuning-frontend.md`). Lidar-only
//! (no wheel increment at all), a failed match falls back to the guess (constant velocity or
//! identity) with a large prior covariance ([`IncrementSource::Prior`]).
//!
//! # Lidar-only recovery
//!
//! Without wheels the guess is the last good increment repeated, and the jump gate compares
//! the match with it: a real acceleration, a dropped scan or a fast turn puts the guess off by
//! more than the gate (and beyond WLSM's basin), the good match is rejected, the prior's wrong
//! guess becomes the next keyframe, and the match after it, with no fresh velocity, is accepted
//! unchecked. With [`AltOdomConfig::lidar_only_recovery`] every match that fails, leaves the
//! gates, or follows a fallback is arbitrated by an exact correlative search of the scan
//! against the keyframe around the guess ([`crate::matching::correlative::LoopMatcher`], branch and bound
//! over a likelihood field): WLSM is run again from the search's optimum; if it ends in the
//! same minimum as the match from the guess, that match is kept (confirmed), if in another one
//! that agrees with the optimum, it replaces it (rematched); a match agrees with the optimum
//! when it is within two cells and 3° of it and consistent under both covariances. Only when
//! no match agrees does the increment fall back to the prior. The search decides nothing when
//! it is ambiguous (a degenerate scene, a score below [`AltOdomConfig::min_overlap`]) or when
//! the match is degenerate (along its weak direction a match keeps its start): then the old
//! rule applies. With wheel odometry, a match that leaves the gates around the wheels' guess
//! (translation, or more than 0.1 rad of rotation) or fails is arbitrated the same way, and the
//! recovered match replaces the wheels only when it also lies within the jump gate of the
//! last matched increment repeated: two confirmations (the search, the scan's own motion)
//! against the wheels' one, so that a wheel fault (sign, stuck encoders) is overridden while
//! a corridor's repeated doors cannot pull the scan a metre off the wheels. A recovered step off the guess by more than the jump gate may be the
//! correction of the previous pose rather than motion, so it sets no velocity; the next step,
//! from the corrected pose, does.
//!
//! Lidar-only after a fallback the guess is the last good increment, which no match has
//! confirmed since; when the scan's match from it falls back again, the scan is matched once
//! more from no motion (the start of plain scan-to-scan matching), so that a stale turn is not
//! repeated scan after scan while the robot drives on.
//!
//! # Conventions
//!
//! Wheel increments are `(x_{prev, this}, Σ)`: the pose of this scan's robot frame in the
//! previous scan's (whatever its role), with Σ **additive in the previous frame** (m², m·rad,
//! rad²), the convention of [`Match::covariance`]. Interval covariances are given both in SPmodel
//! differential form (§3.2, for the EKF prediction of §10.3) and additive.

use nalgebra::{Matrix3, Vector3};

use nalgebra::Vector2;

use crate::geometry::{
    additive_to_differential, compound, compound_differential, differential_to_additive,
    inverse_covariance, symmetrize3, wrap_angle, Pose2,
};
use crate::matching::correlative::{LoopMatcher, LoopMatcherConfig};
use crate::matching::wlsm::{se2_exp, se2_log, Match, MatchError, Matcher, WlsmConfig};
use crate::sensor::scan::Scan;
use crate::ConfigError;

/// Half-size of the recovery's likelihood field around the keyframe (m): the LMS 200's 8 m mode
/// with room for the window; farther keyframe points are left out of the search (not of WLSM).
const RECOVERY_EXTENT_M: f64 = 10.0;
/// Largest distance between a match and the recovery search's refined optimum for the two to
/// agree (m): two cells of the search's 5 cm grid. Two estimates of the same minimum agree to
/// about a centimetre; a distinct minimum of a scan is at least a wall spacing or a beam
/// spacing away.
const RECOVERY_AGREEMENT_M: f64 = 0.1;
/// Largest rotation between a match and the recovery's optimum for the two to agree (rad):
/// about 3°, twice the search's rotation step at the field's 10 m (`0.05 m / 10 m` per step
/// at the farthest point, 0.3°) many times over, and well below a false rotational minimum.
const RECOVERY_AGREEMENT_RAD: f64 = 0.05;
/// Largest distance between two WLSM matches of the same scan, from different starts, for them
/// to have converged to the same minimum (m): they stop within a few per cent of a standard
/// deviation (1–5 mm) of it, pair sets frozen apart can add a few millimetres.
const RECOVERY_SAME_MINIMUM_M: f64 = 0.01;
/// Largest rotation between two WLSM matches in the same minimum (rad), about 0.3°.
const RECOVERY_SAME_MINIMUM_RAD: f64 = 0.005;

/// Largest rotation between a match's increment since the previous scan and the guessed one
/// for a usable match (rad), the rotation part of the jump gate ([`AltOdomConfig::max_jump_m`]):
/// 0.1 rad (5.7°). Wheels do not err by that much in one scan period and a false rotational
/// minimum is farther off; a match beyond it goes to the recovery search, which keeps it when
/// the scan confirms it (a heading fault of the wheels).
const MAX_JUMP_RAD: f64 = 0.1;

/// What a pushed scan is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanRole {
    /// A scan between EKF steps: matched with its neighbours.
    Matching,
    /// The scan of an EKF step (feature extraction): never matched; ends an interval.
    Feature,
}

/// How the guess (and the lidar-only fallback) is formed without wheel odometry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum LidarOnlyGuess {
    /// The last good increment repeated once per scan period since the previous matching scan
    /// (twice across a feature scan), whatever the stamps say (default). A scanner sends its
    /// scans at a fixed period, while log stamps are often receive times with jitter: the
    /// Intel log has scans stamped 1 ms apart that were taken 0.2 s apart, and there a
    /// constant velocity times the stamp difference threw the guesses off (lidar-only relation
    /// error 27 m, against 0.9 m with this guess).
    #[default]
    ConstantIncrement,
    /// The last good increment's velocity times the time since the previous matching scan
    /// (for sources whose stamps are the acquisition times and whose period varies).
    ConstantVelocity,
    /// No motion.
    Identity,
}

/// Where an increment came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IncrementSource {
    /// A WLSM match.
    Wlsm,
    /// A WLSM match fused with the wheel increment (§8.9).
    Fused,
    /// The wheel increment (the match failed or was degenerate).
    Wheel,
    /// Lidar-only and the match failed: the guess with the prior covariance.
    Prior,
}

/// Configuration of the alternative odometry.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct AltOdomConfig {
    /// Fuse a degenerate match with the wheel increment (§8.9) instead of replacing it by the
    /// wheel increment. A degenerate match (a corridor) still measures the rotation and the
    /// translation across the weak direction, far better than the wheels. Default true, by
    /// measurement (`docs/wlsm.md`, degenerate fusion): with the fusion in gain form ([`fuse`]; the
    /// information form failed on the wheels' singular covariance and then used the
    /// degenerate match alone, which took the pipeline metres off on `featureless-corridor`)
    /// and the local map, the Intel log's all-relations error of the alternative odometry is
    /// 0.215 m, 1.09° (keyframe only, not fused: 0.345 m, 1.20°), and on `featureless-corridor`
    /// the heading RMS fell from 0.19° to 0.01° (translation RMS 3–10 mm → 5–16 mm).
    /// Lidar-only it fuses a degenerate match with the constant-increment guess after a good
    /// increment (module docs): Intel `--lidar-only` all relations 7.21 m → 0.121 m, ACES
    /// 2.93 m → 2.74 m, MIT CSAIL's consistency score 0.278 → 0.338 (`docs/tuning-frontend.md`).
    pub fuse_degenerate: bool,
    /// Smallest ratio of pairs to valid current points for a usable match (dimensionless).
    /// Default 0.3: below it most of the scan saw something the reference did not.
    pub min_overlap: f64,
    /// Largest mean χ² per degree of freedom of a usable match (dimensionless). Default 9: the
    /// χ² gate bounds a pair at 10.8, so a mean near it means the pairs are mostly wrong.
    pub max_mean_chi2: f64,
    /// Largest speed trusted for the motion correction of the scans (m/s); a faster velocity
    /// estimate (a failed match, a stamp glitch) is not used, so that one bad increment cannot
    /// distort the next scans. Default 3 m/s, above any indoor robot.
    pub deskew_max_speed_m_s: f64,
    /// Largest turn rate trusted for the motion correction (rad/s). Default π rad/s.
    pub deskew_max_rate_rad_s: f64,
    /// Guess without wheel odometry. Default constant velocity.
    pub lidar_only_guess: LidarOnlyGuess,
    /// Standard deviation of the lidar-only prior on each translation component (m).
    /// Default 0.5 m: the matcher's initial gate, beyond which a match cannot recover anyway.
    pub prior_sigma_m: f64,
    /// Standard deviation of the lidar-only prior on the rotation (rad). Default 0.35 rad (20°).
    pub prior_sigma_rad: f64,
    /// RMS linear acceleration of the robot (m/s²), for the error of the constant-velocity
    /// interpolation at a bridge: under a constant acceleration `a` the pose at the split,
    /// `t_a` after the start and `t_b` before the end, is off the interpolation by `a t_a t_b / 2`,
    /// which is the standard deviation added (per component). Default 0.1 m/s², a gently
    /// driven indoor robot: 2 mm at 5 Hz (t_a = t_b = 0.2 s), comparable to one WLSM increment.
    /// It makes the intervals conservative when the robot moves at constant velocity.
    pub bridge_accel_m_s2: f64,
    /// RMS angular acceleration (rad/s²), for the same term in rotation. Default 0.15 rad/s²:
    /// 0.003 rad (0.17°) at 5 Hz.
    pub bridge_accel_rad_s2: f64,
    /// Largest distance between a match's increment since the previous scan and the guessed
    /// one (wheel odometry, or the constant velocity lidar-only) for a usable match (m); a match
    /// beyond it is treated as failed. Default 0.05 m: the matcher starts from a 0.5 m gate and
    /// can converge, with a covariance of millimetres, to a false minimum along a repetitive
    /// structure; in the simulator's `poor-odometry-loop` matches slid 7 cm per scan along a
    /// wall and once 30 cm while turning in place, and with keyframes such a match is kept until
    /// the next keyframe (the pipeline's NEES rose from 5 to 500 on one seed; 0.1 m still let
    /// the 7 cm slides through). Wheels do not slip 5 cm in one scan period, and a constant
    /// velocity is not off by 5 cm after one period without an acceleration above 1.25 m/s²
    /// at 5 Hz (more at faster rates). Lidar-only it applies only after a good increment (a
    /// fresh velocity), so that a real acceleration cannot lock it out. It does not trust the
    /// wheels' covariance (a gate on it rejected good matches: `docs/tuning-frontend.md`).
    pub max_jump_m: f64,
    /// Probability of the cross-check at a re-keying (dimensionless, in [0, 1); 0 disables
    /// it): the scan's match with the old keyframe and its match with the new one must agree
    /// under their covariances, at this χ²₃ quantile. Default 0.9999 (χ² 21.1): the matcher's
    /// covariances are calibrated (NEES ≈ 3 in `wlsm_calibration`), so honest matches fail it
    /// once in 10⁴, while a false minimum in a repetitive room fails it by far (seen in the
    /// simulator's `poor-odometry-loop`: 7 cm off with a 2 mm standard deviation).
    pub cross_check_probability: f64,
    /// Distance from the keyframe beyond which a new keyframe is taken (m). Default 2 m, a
    /// safeguard only: the guess of a match is the previous scan's pose relative to the
    /// keyframe moved by one scan's motion, so it stays good at any distance, and what really
    /// limits the distance, the change of viewpoint (occlusions, surfaces seen by one scan
    /// only), is measured by [`AltOdomConfig::keyframe_min_overlap`]. Every keyframe link adds
    /// one match's error (and any bias of the matcher) to the chain, so keyframes should live
    /// as long as their matches are good; on the Intel log 0.5 m gave 2.4 keyframes per metre
    /// and four times the heading drift (`docs/wlsm.md`). At 0 every scan is a keyframe: plain
    /// scan-to-scan matching.
    pub keyframe_translation_m: f64,
    /// Rotation from the keyframe beyond which the matched scan becomes the next keyframe
    /// (rad). Default 0.35 rad (20°): a 180° field of view then still shares ≥ 89 % of its
    /// bearings with the keyframe's.
    pub keyframe_rotation_rad: f64,
    /// Smallest ratio of pairs to valid current points for keeping the keyframe
    /// (dimensionless). Default 0.6, twice [`AltOdomConfig::min_overlap`]: the keyframe is
    /// replaced while its matches are still good, long before they become unusable.
    pub keyframe_min_overlap: f64,
    /// Match against a local map of two keyframes: when a new keyframe is taken through a good
    /// match made with wheel odometry present, the keyframe it replaces stays in the matcher's
    /// reference at its pose relative to the new one (fixed capacity, two scans; segments it
    /// sees edge-on from the new keyframe are left out; `docs/wlsm.md` step 2). Default true, by
    /// measurement: on the Intel log it took the all-relations error of the alternative
    /// odometry from 0.308 m, 0.70° to 0.215 m, 1.09° (with [`AltOdomConfig::fuse_degenerate`])
    /// and the whole SLAM's from 1.84 m to 1.43 m. Lidar-only it is not used: there a wrong link
    /// is not caught by the jump gate after a failed match (Intel lidar-only 0.89 m → 1.93 m
    /// when it was). Cost: a second reference preparation per keyframe, twice the points to
    /// search.
    pub local_map: bool,
    /// Lidar-only recovery (module docs, `docs/wlsm.md`, lidar-only recovery): when a match cannot be
    /// trusted from its guess alone (it failed, left the usability or jump gates, or follows a
    /// fallback, so that the guess is no prediction), an exact correlative search of the scan
    /// against the keyframe over [`AltOdomConfig::recovery_search_m`] ×
    /// [`AltOdomConfig::recovery_search_rad`] around the guess
    /// ([`crate::matching::correlative::LoopMatcher`]) and WLSM from its optimum arbitrate; only when no
    /// match agrees with the optimum does the increment fall back to the prior. Default true,
    /// by measurement: on the Intel log lidar-only the whole system went from 4.39 m to
    /// 0.58–0.73 m (all relations; the single EKF map from 3.05 m to 1.45 m) and the alternative
    /// odometry alone from 0.89 m to 0.65 m, at about 1 ms per recovery (5 % of the scans).
    /// With wheel odometry the same search arbitrates a match that leaves the gates around the
    /// wheels' guess (the wheels may be at fault), and its match replaces the wheels only when
    /// it also follows the lidar's own last increment (`docs/tuning-frontend.md`).
    pub lidar_only_recovery: bool,
    /// Half-width of the recovery's translation window around the guess, per axis (m).
    /// Default 0.5 m, the prior's standard deviation [`AltOdomConfig::prior_sigma_m`]: the
    /// guess of one scan period's motion is not off by more at indoor speeds (≤ 1 m/s at 5 Hz is
    /// 0.2 m per scan, and a dropped scan doubles it).
    pub recovery_search_m: f64,
    /// Half-width of the recovery's rotation window (rad). Default 0.35 rad (20°), the prior's
    /// [`AltOdomConfig::prior_sigma_rad`].
    pub recovery_search_rad: f64,
}

impl Default for AltOdomConfig {
    fn default() -> Self {
        AltOdomConfig {
            fuse_degenerate: true,
            min_overlap: 0.3,
            max_mean_chi2: 9.0,
            deskew_max_speed_m_s: 3.0,
            deskew_max_rate_rad_s: std::f64::consts::PI,
            lidar_only_guess: LidarOnlyGuess::ConstantIncrement,
            prior_sigma_m: 0.5,
            prior_sigma_rad: 0.35,
            bridge_accel_m_s2: 0.1,
            bridge_accel_rad_s2: 0.15,
            max_jump_m: 0.05,
            cross_check_probability: 0.9999,
            keyframe_translation_m: 2.0,
            keyframe_rotation_rad: 0.35,
            keyframe_min_overlap: 0.6,
            local_map: true,
            lidar_only_recovery: true,
            recovery_search_m: 0.5,
            recovery_search_rad: 0.35,
        }
    }
}

impl AltOdomConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.min_overlap.is_finite() && (0.0..=1.0).contains(&self.min_overlap)) {
            return Err(ConfigError::new("altodom.min_overlap", "must be in [0, 1]"));
        }
        if !(self.cross_check_probability >= 0.0 && self.cross_check_probability < 1.0) {
            return Err(ConfigError::new(
                "altodom.cross_check_probability",
                "must be in [0, 1)",
            ));
        }
        if !(self.max_mean_chi2.is_finite() && self.max_mean_chi2 > 0.0) {
            return Err(ConfigError::new(
                "altodom.max_mean_chi2",
                "must be finite and > 0",
            ));
        }
        for (v, name) in [
            (self.prior_sigma_m, "altodom.prior_sigma_m"),
            (self.prior_sigma_rad, "altodom.prior_sigma_rad"),
            (self.deskew_max_speed_m_s, "altodom.deskew_max_speed_m_s"),
            (self.deskew_max_rate_rad_s, "altodom.deskew_max_rate_rad_s"),
            (self.max_jump_m, "altodom.max_jump_m"),
            (self.recovery_search_m, "altodom.recovery_search_m"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::new(name, "must be finite and > 0"));
            }
        }
        if !(self.keyframe_min_overlap.is_finite()
            && (0.0..=1.0).contains(&self.keyframe_min_overlap))
        {
            return Err(ConfigError::new(
                "altodom.keyframe_min_overlap",
                "must be in [0, 1]",
            ));
        }
        for (v, name) in [
            (self.bridge_accel_m_s2, "altodom.bridge_accel_m_s2"),
            (self.bridge_accel_rad_s2, "altodom.bridge_accel_rad_s2"),
            (
                self.keyframe_translation_m,
                "altodom.keyframe_translation_m",
            ),
            (self.keyframe_rotation_rad, "altodom.keyframe_rotation_rad"),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError::new(name, "must be finite and ≥ 0"));
            }
        }
        if !(self.recovery_search_rad > 0.0 && self.recovery_search_rad <= std::f64::consts::PI) {
            return Err(ConfigError::new(
                "altodom.recovery_search_rad",
                "must be in (0, π]",
            ));
        }
        if self.recovery_search_m > RECOVERY_EXTENT_M / 2.0 {
            return Err(ConfigError::new(
                "altodom.recovery_search_m",
                "must be at most half the recovery field (5 m)",
            ));
        }
        Ok(())
    }
}

/// Why a scan could not be taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AltOdomError {
    /// Two feature scans without a matching scan between them: the first interval cannot be
    /// bridged. The scan was ignored.
    ConsecutiveFeatureScans,
    /// The scan's time stamp is not finite (s).
    BadStamp {
        /// The stamp (s).
        stamp: f64,
    },
    /// The wheel increment is not finite.
    BadWheelIncrement,
    /// The scan does not fit the matcher.
    TooManyBeams {
        /// Beams in the scan.
        got: usize,
        /// Capacity.
        capacity: usize,
    },
}

impl std::fmt::Display for AltOdomError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AltOdomError::ConsecutiveFeatureScans => {
                write!(f, "two feature scans with no matching scan between them")
            }
            AltOdomError::BadStamp { stamp } => write!(f, "bad scan time stamp {stamp}"),
            AltOdomError::BadWheelIncrement => write!(f, "wheel increment is not finite"),
            AltOdomError::TooManyBeams { got, capacity } => {
                write!(f, "scan has {got} beams, capacity {capacity}")
            }
        }
    }
}

impl std::error::Error for AltOdomError {}

/// The composed displacement between two EKF steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// `x_{F_{k−1} F_k}`: the pose of the feature scan's robot frame in the previous one's, or
    /// in the first scan's frame for the first interval (m, m, rad).
    pub displacement: Pose2,
    /// SPmodel differential covariance of the displacement, in the frame of `F_k`
    /// (m², m·rad, rad²): the `Q_d` of the EKF prediction (§10.3).
    pub covariance: Matrix3<f64>,
    /// The same covariance, additive in the frame of `F_{k−1}` (m², m·rad, rad²).
    pub additive_covariance: Matrix3<f64>,
    /// Time stamp of the start of the interval (s).
    pub start_stamp: f64,
    /// Time stamp of the feature scan that ends it (s).
    pub end_stamp: f64,
    /// Increments (or parts of a bridge) composed (count).
    pub increments: u32,
    /// Of which WLSM matches (count).
    pub wlsm: u32,
    /// Of which fused matches (count).
    pub fused: u32,
    /// Of which wheel-odometry fallbacks (count).
    pub wheel: u32,
    /// Of which lidar-only prior fallbacks (count).
    pub prior: u32,
}

/// What one pushed scan did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Source of the increment this scan closed; `None` for a feature scan or the first scan.
    pub source: Option<IncrementSource>,
    /// The increment since the previous matching scan (pose, additive covariance in that
    /// scan's frame). For a match, the difference of two keyframe-relative poses, with their
    /// covariances compounded as if independent (conservative: they share the keyframe's
    /// noise); for a fallback, the fallback increment and its covariance.
    pub increment: Option<(Pose2, Matrix3<f64>)>,
    /// The match, when one was attempted and succeeded (its diagnostics).
    pub matched: Option<Match>,
    /// The error, when the match was attempted and failed.
    pub match_error: Option<MatchError>,
    /// An interval completed by this scan (the bridge over a feature scan).
    pub interval: Option<Interval>,
    /// This scan became the keyframe (the reference of the following matches).
    pub new_keyframe: bool,
}

/// A wheel increment accumulated over several scans (additive covariance in its start frame).
#[derive(Debug, Clone, Copy)]
struct Wheel {
    pose: Pose2,
    cov: Matrix3<f64>,
    present: bool,
}

impl Wheel {
    const NONE: Wheel = Wheel {
        pose: Pose2::IDENTITY,
        cov: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        present: false,
    };

    fn push(&mut self, w: Option<(Pose2, Matrix3<f64>)>) {
        match w {
            Some((p, c)) => {
                let (pose, cov) = compound(&self.pose, &self.cov, &p, &c);
                *self = Wheel {
                    pose,
                    cov,
                    present: true,
                };
            }
            // A missing increment makes the whole accumulation unusable.
            None => self.present = false,
        }
    }
}

/// A feature scan waiting for the next matching scan to bridge it.
#[derive(Debug, Clone, Copy)]
struct Pending {
    stamp: f64,
    /// Wheel odometry from the reference to the feature scan.
    before: Wheel,
}

/// The interval being built: composed from its anchor (the last feature scan) to the reference.
#[derive(Debug, Clone, Copy)]
struct Chain {
    pose: Pose2,
    cov_d: Matrix3<f64>,
    start_stamp: f64,
    counts: [u32; 4],
    increments: u32,
}

impl Chain {
    fn new(start_stamp: f64) -> Self {
        Chain {
            pose: Pose2::IDENTITY,
            cov_d: Matrix3::zeros(),
            start_stamp,
            counts: [0; 4],
            increments: 0,
        }
    }

    /// Appends a link with additive covariance `sigma` in the chain's end frame.
    fn push(&mut self, x: &Pose2, sigma: &Matrix3<f64>) {
        let q = additive_to_differential(x.phi, sigma);
        let (pose, mut cov) = compound_differential(&self.pose, &self.cov_d, x, &q);
        symmetrize3(&mut cov);
        self.pose = pose;
        self.cov_d = cov;
    }

    /// Counts a scan's increment, by source, in the interval.
    fn count(&mut self, source: IncrementSource) {
        self.increments += 1;
        self.counts[source as usize] += 1;
    }

    fn finish(&self, end_stamp: f64) -> Interval {
        Interval {
            displacement: self.pose,
            covariance: self.cov_d,
            additive_covariance: differential_to_additive(self.pose.phi, &self.cov_d),
            start_stamp: self.start_stamp,
            end_stamp,
            increments: self.increments,
            wlsm: self.counts[IncrementSource::Wlsm as usize],
            fused: self.counts[IncrementSource::Fused as usize],
            wheel: self.counts[IncrementSource::Wheel as usize],
            prior: self.counts[IncrementSource::Prior as usize],
        }
    }
}

/// Where the feature scan lies on the step `M_n → M'_1` across it (0 at `M_n`, 1 at `M'_1`):
/// the stamps' share `t_before / dt` (0.5 without a positive dt), unless the wheels' share of the
/// motion (both wheel increments there, the robot moving) differs from it by more than
/// [`BRIDGE_STAMP_TOLERANCE`]: then the stamps are wrong and the wheels' share is used. Log
/// stamps are bunched now and then (the Intel log has scans 1 ms apart that were taken 0.2 s
/// apart); the odometry recorded with each scan is not: the stamp split alone put the feature
/// scans' poses 3.6 cm off on Intel against 1.5 cm for the matched scans
/// (docs/tuning-frontend.md). The wheels' share is a ratio, so a wheel scale or sign fault does
/// not change it; stuck wheels leave the stamps' share.
fn bridge_split(before: &Wheel, after: &Wheel, t_before: f64, dt: f64) -> f64 {
    let stamps = if dt > 0.0 {
        (t_before / dt).clamp(0.0, 1.0)
    } else {
        0.5
    };
    // Motion measure of an increment: translation plus rotation at a 1 m lever arm (m).
    let amount = |w: &Wheel| w.pose.translation().norm() + w.pose.phi.abs();
    if before.present && after.present {
        let (a, b) = (amount(before), amount(after));
        if a + b > 1e-6 {
            let wheels = (a / (a + b)).clamp(0.0, 1.0);
            if (wheels - stamps).abs() > BRIDGE_STAMP_TOLERANCE {
                return wheels;
            }
        }
    }
    stamps
}

/// Largest difference between the stamps' and the wheels' split of a bridge for the stamps to be
/// trusted (dimensionless share of the step): 0.25. The wheels' share errs by their relative
/// error over one scan period (a few per cent; 10 % under a scale fault, which cancels in the
/// ratio), a bunched stamp by a large part of the step.
const BRIDGE_STAMP_TOLERANCE: f64 = 0.25;

/// `exp(τ log x)`: the pose a fraction τ along the constant-velocity path to `x`.
pub fn interpolate(x: &Pose2, tau: f64) -> Pose2 {
    se2_exp(&(se2_log(x) * tau))
}

/// Information-weighted fusion of two estimates of the same increment, both with additive
/// covariances in the same frame (§8.9): `Q = (Q_o⁻¹ + Q_s⁻¹)⁻¹`,
/// `x = x_o + Q Q_s⁻¹ (x_s − x_o)` with the angle difference wrapped.
///
/// Computed in the equivalent gain form, `K = Q_o (Q_o + Q_s)⁻¹`, `x = x_o + K (x_s − x_o)`,
/// `Q = (I − K) Q_o (I − K)ᵀ + K Q_s Kᵀ` (Joseph form, symmetric and positive semi-definite),
/// which needs only the sum to be invertible: a wheel increment's covariance is singular (two
/// wheels, three pose components; zero while standing still), and the information form then
/// failed and the degenerate match was used alone, with its 1 m floor along the corridor
/// (σ_x = 3.2 m over the first Intel interval). With `Q_o` singular the result keeps the
/// wheels' estimate along their exact directions. Whatever `Q_s`, `Q ≤ Q_o` and `Q ≤ Q_s`: a
/// fused increment is never less certain than either estimate. `None` when the sum is
/// singular or the result is not finite.
pub fn fuse(
    xo: &Pose2,
    qo: &Matrix3<f64>,
    xs: &Pose2,
    qs: &Matrix3<f64>,
) -> Option<(Pose2, Matrix3<f64>)> {
    let s_inv = (qo + qs).try_inverse()?;
    let k = qo * s_inv;
    let i_k = Matrix3::identity() - k;
    let mut q = i_k * qo * i_k.transpose() + k * qs * k.transpose();
    symmetrize3(&mut q);
    let d = Vector3::new(xs.x - xo.x, xs.y - xo.y, wrap_angle(xs.phi - xo.phi));
    let dx = k * d;
    let x = Pose2::new(xo.x + dx[0], xo.y + dx[1], wrap_angle(xo.phi + dx[2]));
    (x.is_finite() && q.iter().all(|v| v.is_finite())).then_some((x, q))
}

/// One match of a scan with the keyframe, classified.
#[derive(Debug, Clone, Copy)]
struct Attempt {
    /// Pose of the scan in the keyframe's frame (m, m, rad).
    pose: Pose2,
    /// Its additive covariance in the keyframe's frame (m², m·rad, rad²).
    cov: Matrix3<f64>,
    source: IncrementSource,
    /// Pairs per valid current point (dimensionless); 1 without a match.
    overlap: f64,
    degenerate: bool,
    matched: Option<Match>,
    error: Option<MatchError>,
    /// A recovery moved the match off the guess by more than the jump gate.
    jumped: bool,
}

/// The alternative odometry: a WLSM matcher, the keyframe it holds as reference, and the
/// interval being built.
#[derive(Debug, Clone)]
pub struct AltOdometry {
    config: AltOdomConfig,
    matcher: Matcher,
    /// From the interval's anchor (the last feature scan) to the keyframe.
    chain: Chain,
    /// A keyframe is set in the matcher.
    has_keyframe: bool,
    /// Pose of the last matching scan in the keyframe's frame, and its additive covariance
    /// there (m², m·rad, rad²): one match, not a chain.
    rel: Pose2,
    rel_cov: Matrix3<f64>,
    /// Time stamp of the last matching scan (s).
    prev_stamp: f64,
    last_stamp: Option<f64>,
    /// The first scan seen was a feature scan and no matching scan followed yet.
    anchored_at_feature: bool,
    pending: Option<Pending>,
    /// Wheel odometry since the last matching scan (or since the pending feature scan).
    wheel: Wheel,
    /// Velocity of the last good increment, as a twist per second.
    velocity: Option<Vector3<f64>>,
    /// The last increment was a match (the velocity is current).
    velocity_fresh: bool,
    /// The last increment was a recovery's jump off the guess (its step set no velocity).
    after_jump: bool,
    /// The last good increment per scan period (the constant-increment guess).
    last_step: Option<Pose2>,
    /// Pose of the keyframe in the frame of the first scan (dead reckoning).
    keyframe_pose: Pose2,
    /// Keyframes taken so far (count).
    keyframes: u64,
    /// Of which re-keyed to the previous scan (count).
    rekeyed: u64,
    /// Re-keyings whose two matches disagreed (count).
    disagreements: u64,
    /// χ²₃ quantile of the re-keying cross-check (∞ when disabled).
    cross_gate: f64,
    /// A copy of the last matching scan (capacity fixed at construction), its motion-correction
    /// twist, and whether it is the keyframe.
    prev_scan: Scan,
    prev_twist: Vector3<f64>,
    prev_is_keyframe: bool,
    /// [`AltOdomConfig::local_map`]: the keyframe (a copy, with its motion-correction twist),
    /// and the one before it with its pose in the keyframe's frame, when it is in the reference.
    local_map: bool,
    kf_scan: Scan,
    kf_twist: Vector3<f64>,
    old_kf: Scan,
    old_kf_twist: Vector3<f64>,
    old_kf_pose: Pose2,
    has_old_kf: bool,
    /// [`AltOdomConfig::lidar_only_recovery`]: the correlative matcher, whether its reference is
    /// the current keyframe (set lazily, at the first recovery against it), and the point
    /// buffers (robot frame, m; capacities fixed at construction).
    recovery: Option<LoopMatcher>,
    recovery_ref: Option<bool>,
    ref_points: Vec<Vector2<f64>>,
    query_points: Vec<Vector2<f64>>,
    recoveries: RecoveryCounts,
}

/// Outcomes of the lidar-only recovery ([`AltOdomConfig::lidar_only_recovery`]) so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecoveryCounts {
    /// The match from the guess agreed with the correlative search and was kept (count).
    pub confirmed: u64,
    /// The match from the search's optimum replaced it (count).
    pub rematched: u64,
    /// Neither agreed: the increment fell back to the prior (count).
    pub rejected: u64,
    /// The search could not decide (too few points, no overlap, a degenerate scene, or a
    /// score below [`AltOdomConfig::min_overlap`]): the old rule applied (count).
    pub undecided: u64,
}

/// The verdict of a recovery (a short-lived value on the stack: the size of `Match` is fine).
#[allow(clippy::large_enum_variant)]
enum Recovery {
    /// A match consistent with the correlative search's optimum.
    Agree(Match),
    /// No match agrees with the search's optimum.
    Reject,
    /// The search cannot decide.
    Undecided,
}

impl AltOdometry {
    /// A new alternative odometry for scans of at most `capacity` beams.
    pub fn new(
        config: AltOdomConfig,
        wlsm: WlsmConfig,
        capacity: usize,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        let local_map = config.local_map;
        Ok(AltOdometry {
            config,
            matcher: Matcher::with_reference_capacity(
                wlsm,
                capacity,
                if local_map { 2 * capacity } else { capacity },
            )?,
            local_map,
            kf_scan: Scan::with_capacity(capacity),
            kf_twist: Vector3::zeros(),
            old_kf: Scan::with_capacity(capacity),
            old_kf_twist: Vector3::zeros(),
            old_kf_pose: Pose2::IDENTITY,
            has_old_kf: false,
            recovery: if config.lidar_only_recovery {
                Some(LoopMatcher::new(LoopMatcherConfig {
                    search_xy_m: config.recovery_search_m,
                    search_phi_rad: config.recovery_search_rad,
                    max_reference_points: capacity.max(1),
                    max_query_points: capacity.max(1),
                    extent_m: RECOVERY_EXTENT_M,
                    ..LoopMatcherConfig::default()
                })?)
            } else {
                None
            },
            recovery_ref: None,
            ref_points: Vec::with_capacity(capacity),
            query_points: Vec::with_capacity(capacity),
            recoveries: RecoveryCounts::default(),
            chain: Chain::new(0.0),
            has_keyframe: false,
            rel: Pose2::IDENTITY,
            rel_cov: Matrix3::zeros(),
            prev_stamp: 0.0,
            last_stamp: None,
            anchored_at_feature: false,
            pending: None,
            wheel: Wheel::NONE,
            velocity: None,
            velocity_fresh: false,
            after_jump: false,
            last_step: None,
            keyframe_pose: Pose2::IDENTITY,
            keyframes: 0,
            rekeyed: 0,
            disagreements: 0,
            cross_gate: if config.cross_check_probability > 0.0 {
                crate::chi2::chi2_quantile(config.cross_check_probability, 3)
            } else {
                f64::INFINITY
            },
            prev_scan: Scan::with_capacity(capacity),
            prev_twist: Vector3::zeros(),
            prev_is_keyframe: true,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &AltOdomConfig {
        &self.config
    }

    /// The matcher (its diagnostics, its pairs).
    pub fn matcher(&self) -> &Matcher {
        &self.matcher
    }

    /// Dead-reckoned pose of the last matching scan in the frame of the first scan (m, m, rad).
    pub fn pose(&self) -> Pose2 {
        self.keyframe_pose.compose(&self.rel)
    }

    /// Keyframes taken so far (count); with every scan a keyframe, the matching scans.
    pub fn keyframes(&self) -> u64 {
        self.keyframes
    }

    /// Keyframes that were the previous scan, taken when a match went out of the keyframe
    /// criteria (count).
    pub fn rekeyed(&self) -> u64 {
        self.rekeyed
    }

    /// Re-keyings whose two matches of the scan disagreed, one being a false minimum (count).
    pub fn disagreements(&self) -> u64 {
        self.disagreements
    }

    /// Outcomes of the lidar-only recovery so far.
    pub fn recoveries(&self) -> RecoveryCounts {
        self.recoveries
    }

    /// Beam times relative to the scan stamp (s), to correct the scans for the robot's motion
    /// during the sweep ([`Matcher::set_beam_times`]); the velocity used is the guess's (for the
    /// scan being matched) and the accepted increment's (for the scan as the next keyframe).
    pub fn set_beam_times(&mut self, offsets: &[f64]) -> Result<(), AltOdomError> {
        self.matcher
            .set_beam_times(offsets)
            .map_err(|_| AltOdomError::TooManyBeams {
                got: offsets.len(),
                capacity: self.matcher.capacity(),
            })
    }

    /// The displacement composed so far in the current interval, from its start to the last
    /// matching scan, with its SPmodel differential covariance: the chain to the keyframe
    /// compounded with the last scan's pose relative to it.
    pub fn partial(&self) -> (Pose2, Matrix3<f64>) {
        let q = additive_to_differential(self.rel.phi, &self.rel_cov);
        let (pose, mut cov) =
            compound_differential(&self.chain.pose, &self.chain.cov_d, &self.rel, &q);
        symmetrize3(&mut cov);
        (pose, cov)
    }

    /// Takes the next scan. `wheel` is the wheel-odometry increment from the previously pushed
    /// scan (whatever its role) to this one, with its additive covariance in the previous
    /// frame; `None` for lidar-only operation.
    pub fn push(
        &mut self,
        scan: &Scan,
        role: ScanRole,
        wheel: Option<(Pose2, Matrix3<f64>)>,
    ) -> Result<StepReport, AltOdomError> {
        let stamp = scan.stamp;
        // Real logs have stamps that step back now and then (the Intel log's ipc times do): they
        // are accepted; only the time-based parts (constant velocity, bridge split) need dt > 0.
        if !stamp.is_finite() {
            return Err(AltOdomError::BadStamp { stamp });
        }
        if let Some((p, c)) = wheel {
            if !(p.is_finite() && c.iter().all(|v| v.is_finite())) {
                return Err(AltOdomError::BadWheelIncrement);
            }
        }
        if scan.len() > self.matcher.capacity() {
            return Err(AltOdomError::TooManyBeams {
                got: scan.len(),
                capacity: self.matcher.capacity(),
            });
        }
        let mut report = StepReport {
            source: None,
            increment: None,
            matched: None,
            match_error: None,
            interval: None,
            new_keyframe: false,
        };
        if role == ScanRole::Feature {
            if self.pending.is_some() {
                return Err(AltOdomError::ConsecutiveFeatureScans);
            }
            self.last_stamp = Some(stamp);
            if !self.has_keyframe && self.chain.increments == 0 {
                // The very first scan is a feature scan: it anchors the first interval.
                self.chain = Chain::new(stamp);
                self.anchored_at_feature = true;
                self.wheel = Wheel::NONE;
                self.wheel.present = true;
                return Ok(report);
            }
            self.wheel.push(wheel);
            self.pending = Some(Pending {
                stamp,
                before: self.wheel,
            });
            self.wheel = Wheel::NONE;
            self.wheel.present = true;
            return Ok(report);
        }

        self.wheel.push(wheel);
        self.last_stamp = Some(stamp);
        if !self.has_keyframe {
            // First matching scan: it becomes the keyframe.
            if self.anchored_at_feature {
                // From the anchoring feature scan to here no match is allowed: wheel, or prior.
                let w = self.wheel;
                let (x, c, src) = self.fallback_with(&w, 0.0);
                self.chain.push(&x, &c);
                self.chain.count(src);
                self.keyframe_pose = self.keyframe_pose.compose(&x);
                report.source = Some(src);
                report.increment = Some((x, c));
            } else {
                self.chain = Chain::new(stamp);
            }
            self.prev_stamp = stamp;
            self.prev_scan.copy_from(scan);
            self.prev_twist = Vector3::zeros();
            self.prev_is_keyframe = true;
            self.set_keyframe(scan, &Vector3::zeros(), None)?;
            report.new_keyframe = true;
            return Ok(report);
        };

        let dt = stamp - self.prev_stamp;
        // The wheel increment since the last matching scan (across a pending feature scan, too).
        let total_wheel = match &self.pending {
            Some(p) if p.before.present && self.wheel.present => {
                let (pose, cov) = compound(
                    &p.before.pose,
                    &p.before.cov,
                    &self.wheel.pose,
                    &self.wheel.cov,
                );
                Wheel {
                    pose,
                    cov,
                    present: true,
                }
            }
            Some(_) => Wheel::NONE,
            None => self.wheel,
        };
        let step_guess = if total_wheel.present {
            total_wheel.pose
        } else {
            self.lidar_guess(dt)
        };
        let mut step_guess = step_guess;
        let mut twist = self.twist(&step_guess, dt);
        let mut attempt = self.attempt(scan, &total_wheel, &step_guess, &twist, dt);
        if attempt.source == IncrementSource::Prior
            && !self.velocity_fresh
            && step_guess != Pose2::IDENTITY
        {
            // Lidar-only after a fallback the guess is a stale increment that no match has
            // confirmed since; repeated over failed scans it spins the robot (ACES: 12 scans
            // of 24° each while the robot drove straight). The scan is matched from no motion
            // before it falls back again (module docs).
            let identity = Pose2::IDENTITY;
            let second = self.attempt(scan, &total_wheel, &identity, &Vector3::zeros(), dt);
            if second.source != IncrementSource::Prior {
                attempt = second;
                step_guess = Pose2::IDENTITY;
                twist = Vector3::zeros();
            }
        }
        if self.needs_keyframe(&attempt) && !self.prev_is_keyframe {
            // The match to the keyframe is out of its criteria: the previous scan, which was
            // still within them, becomes the keyframe (its pose relative to the old one is
            // that good match), and this scan is matched to it afresh. Matching this scan
            // would otherwise bake its own, worse match into the chain.
            let wheel_since_prev = self.wheel;
            let (old_rel, old_cov) = (self.rel, self.rel_cov);
            let first = attempt;
            self.chain.push(&self.rel, &self.rel_cov);
            self.keyframe_pose = self.keyframe_pose.compose(&self.rel);
            let prev_twist = self.prev_twist;
            let link = total_wheel.present.then_some(self.rel);
            let prev = std::mem::replace(&mut self.prev_scan, Scan::with_capacity(0));
            let set = self.set_keyframe(&prev, &prev_twist, link);
            self.prev_scan = prev;
            set?;
            // set_keyframe forgot the wheel since the previous scan; it is still needed.
            self.wheel = wheel_since_prev;
            self.rekeyed += 1;
            attempt = self.attempt(scan, &total_wheel, &step_guess, &twist, dt);
            self.cross_check(&first, &mut attempt, &old_rel, &old_cov, &step_guess);
        }
        report.matched = attempt.matched;
        report.match_error = attempt.error;
        let (k, sk, src) = (attempt.pose, attempt.cov, attempt.source);
        // The increment since the last matching scan.
        let step = self.rel.between(&k);
        let matched = matches!(src, IncrementSource::Wlsm | IncrementSource::Fused);
        // Only a plausible velocity is kept: real logs bunch their stamps (the Intel log has
        // scans 1 ms apart that were taken 0.2 s apart), and a velocity from such a dt would
        // throw the next lidar-only guess metres off.
        let step_twist = self.twist(&step, dt);
        // A recovery that moved the scan off the guess corrected the previous pose, or the
        // velocity changed: one step cannot tell, so it sets no velocity, and the next step,
        // from the corrected pose, is verified by a recovery again and sets it.
        let correction = attempt.jumped && !self.after_jump;
        self.after_jump = correction;
        let matched_velocity = matched && !correction;
        if matched_velocity && dt > 0.0 && step_twist != Vector3::zeros() {
            self.velocity = Some(step_twist);
        }
        self.velocity_fresh = matched_velocity;
        if matched_velocity {
            // Per scan period: a step across a feature scan spans two.
            let periods = if self.pending.is_some() { 2.0 } else { 1.0 };
            self.last_step = Some(interpolate(&step, 1.0 / periods));
        }
        report.source = Some(src);
        report.increment = Some(if matched {
            // Both ends relative to the keyframe, taken as independent (conservative: they
            // share the keyframe's noise).
            let inv = self.rel.inverse();
            compound(&inv, &inverse_covariance(&self.rel, &self.rel_cov), &k, &sk)
        } else {
            let (x, c, _) = self.fallback_with(&total_wheel, dt);
            (x, c)
        });

        if let Some(p) = self.pending.take() {
            // The bridge over the feature scan (module docs): its pose in the keyframe's frame.
            let (kf, ckf) =
                if src == IncrementSource::Wheel && p.before.present && self.wheel.present {
                    compound(&self.rel, &self.rel_cov, &p.before.pose, &p.before.cov)
                } else {
                    let tau = bridge_split(&p.before, &self.wheel, p.stamp - self.prev_stamp, dt);
                    let a = interpolate(&step, tau);
                    // a t_a t_b / 2 with t_a = τ dt, t_b = (1 − τ) dt.
                    let kk = 0.5 * tau * (1.0 - tau) * dt * dt;
                    let st = kk * self.config.bridge_accel_m_s2;
                    let sr = kk * self.config.bridge_accel_rad_s2;
                    let bridge = Matrix3::from_diagonal(&Vector3::new(st * st, st * st, sr * sr));
                    // Between the two ends' covariances; the bridge term is isotropic in
                    // translation, so it needs no rotation.
                    (
                        self.rel.compose(&a),
                        self.rel_cov * (1.0 - tau) + sk * tau + bridge,
                    )
                };
            let mut closing = self.chain;
            closing.push(&kf, &ckf);
            closing.count(src);
            report.interval = Some(closing.finish(p.stamp));
            // The next interval starts at the feature scan: its first link is ⊖x_KF.
            self.chain = Chain::new(p.stamp);
            self.chain
                .push(&kf.inverse(), &inverse_covariance(&kf, &ckf));
        }
        self.chain.count(src);

        let switch = self.needs_keyframe(&attempt);
        self.prev_stamp = stamp;
        self.prev_scan.copy_from(scan);
        self.prev_twist = step_twist;
        self.prev_is_keyframe = switch;
        if switch {
            self.chain.push(&k, &sk);
            self.keyframe_pose = self.keyframe_pose.compose(&k);
            // The link must be a good match checked against the wheels (module docs).
            let good = src == IncrementSource::Wlsm && !attempt.degenerate && total_wheel.present;
            self.set_keyframe(scan, &step_twist, good.then_some(k))?;
            report.new_keyframe = true;
        } else {
            self.rel = k;
            self.rel_cov = sk;
            self.wheel = Wheel::NONE;
            self.wheel.present = true;
        }
        Ok(report)
    }

    /// Matches `scan` with the keyframe, from the guess `rel ⊕ step_guess`, and classifies the
    /// result: its pose in the keyframe's frame, the additive covariance there, the source.
    fn attempt(
        &mut self,
        scan: &Scan,
        total_wheel: &Wheel,
        step_guess: &Pose2,
        twist: &Vector3<f64>,
        dt: f64,
    ) -> Attempt {
        let guess = self.rel.compose(step_guess);
        let result = self.matcher.match_to_reference_moving(scan, &guess, twist);
        let mut out = Attempt {
            pose: Pose2::IDENTITY,
            cov: Matrix3::zeros(),
            source: IncrementSource::Prior,
            overlap: 1.0,
            degenerate: false,
            matched: None,
            error: None,
            jumped: false,
        };
        let (k, sk, src) = match result {
            Ok(m) => {
                out.matched = Some(m);
                out.degenerate = m.degenerate;
                out.overlap = m.pairs as f64 / (m.current_points.max(1)) as f64;
                let fits = self.fits(&m);
                let usable = fits && self.plausible_jump(&m, total_wheel, step_guess);
                let verdict = if usable && self.predicted(total_wheel) {
                    Recovery::Undecided
                } else {
                    // The match cannot be trusted from its guess alone: lidar-only without a
                    // prediction, or it leaves the gates around the wheels' guess (the wheels
                    // may be the ones at fault: the search decides).
                    self.recover(scan, &guess, twist, fits.then_some(&m))
                };
                let verdict = self.against_wheels(verdict, total_wheel);
                // The wheels may have seeded the matcher into a wrong basin, or be at fault
                // themselves: the match from the lidar's own prediction competes.
                let verdict = match verdict {
                    Recovery::Agree(_) => verdict,
                    _ if usable => verdict,
                    _ => match self.lidar_seeded(scan, total_wheel, step_guess, twist) {
                        Some(r) if !fits || self.beats(&r, &m) => Recovery::Agree(r),
                        _ => verdict,
                    },
                };
                if let Recovery::Agree(r) = verdict {
                    out.jumped = !total_wheel.present && self.jumps(&r, &guess);
                    out.matched = Some(r);
                    out.degenerate = r.degenerate;
                    out.overlap = r.pairs as f64 / (r.current_points.max(1)) as f64;
                    (r.displacement, r.covariance, IncrementSource::Wlsm)
                } else if matches!(verdict, Recovery::Reject) || !usable {
                    self.fallback_relative(total_wheel, dt)
                } else if total_wheel.present && m.degenerate && self.config.fuse_degenerate {
                    // The wheel's prediction of this scan in the keyframe's frame, treated as
                    // independent of the match (it shares the previous match's error: the
                    // fusion is then slightly over-confident, unless the previous scan is the
                    // keyframe, as it is after any fused increment).
                    let (wp, wc) = compound(
                        &self.rel,
                        &self.rel_cov,
                        &total_wheel.pose,
                        &total_wheel.cov,
                    );
                    match fuse(&wp, &wc, &m.displacement, &m.covariance) {
                        Some((x, c)) => (x, c, IncrementSource::Fused),
                        // Never the degenerate match alone: its covariance is the 1 m floor
                        // along the weak direction, far above the wheels'.
                        None if m.degenerate => (wp, wc, IncrementSource::Wheel),
                        None => (m.displacement, m.covariance, IncrementSource::Wlsm),
                    }
                } else if m.degenerate && total_wheel.present {
                    let (p, c) = compound(
                        &self.rel,
                        &self.rel_cov,
                        &total_wheel.pose,
                        &total_wheel.cov,
                    );
                    (p, c, IncrementSource::Wheel)
                } else if m.degenerate && self.config.fuse_degenerate && self.predicted(total_wheel)
                {
                    // Lidar-only, the constant-increment guess stands in for the wheels: along
                    // the weak direction the match kept its start anyway, and the guess is good
                    // to the jump gate, not to the match's 1 m floor.
                    let (gp, gc) =
                        compound(&self.rel, &self.rel_cov, step_guess, &self.motion_prior());
                    match fuse(&gp, &gc, &m.displacement, &m.covariance) {
                        Some((x, c)) => (x, c, IncrementSource::Fused),
                        None => (m.displacement, m.covariance, IncrementSource::Wlsm),
                    }
                } else {
                    (m.displacement, m.covariance, IncrementSource::Wlsm)
                }
            }
            Err(e) => {
                out.error = Some(e);
                let verdict = self.recover(scan, &guess, twist, None);
                let verdict = match self.against_wheels(verdict, total_wheel) {
                    Recovery::Agree(r) => Recovery::Agree(r),
                    v => match self.lidar_seeded(scan, total_wheel, step_guess, twist) {
                        Some(r) => Recovery::Agree(r),
                        None => v,
                    },
                };
                match verdict {
                    Recovery::Agree(r) => {
                        out.jumped = !total_wheel.present && self.jumps(&r, &guess);
                        out.matched = Some(r);
                        out.error = None;
                        out.degenerate = r.degenerate;
                        out.overlap = r.pairs as f64 / (r.current_points.max(1)) as f64;
                        (r.displacement, r.covariance, IncrementSource::Wlsm)
                    }
                    _ => self.fallback_relative(total_wheel, dt),
                }
            }
        };
        out.pose = k;
        out.cov = sk;
        out.source = src;
        out
    }

    /// Whether the scan of `attempt` must become the keyframe: after any increment that is not
    /// one plain, well-constrained match (a fallback, a fused or a degenerate match carry the
    /// wheel's or the guess's error along some direction, and the next matches would re-use it
    /// as if measured), or when it is too far from the keyframe or overlaps it too little.
    fn needs_keyframe(&self, attempt: &Attempt) -> bool {
        attempt.source != IncrementSource::Wlsm
            || attempt.degenerate
            || attempt.pose.translation().norm() > self.config.keyframe_translation_m
            || attempt.pose.phi.abs() > self.config.keyframe_rotation_rad
            || attempt.overlap < self.config.keyframe_min_overlap
    }

    /// Makes `scan` the keyframe (the matcher's reference).
    fn set_keyframe(
        &mut self,
        scan: &Scan,
        twist: &Vector3<f64>,
        link: Option<Pose2>,
    ) -> Result<(), AltOdomError> {
        // Local map: the keyframe being replaced stays in the reference, at its pose in the new
        // keyframe's frame, when the link to the new one is a good match.
        self.has_old_kf = false;
        if self.local_map {
            if let Some(l) = link {
                std::mem::swap(&mut self.old_kf, &mut self.kf_scan);
                self.old_kf_twist = self.kf_twist;
                self.old_kf_pose = l.inverse();
                self.has_old_kf = true;
            }
        }
        if self.local_map || self.recovery.is_some() {
            self.kf_scan.copy_from(scan);
            self.kf_twist = *twist;
        }
        self.recovery_ref = None;
        self.anchored_at_feature = false;
        self.wheel = Wheel::NONE;
        self.wheel.present = true;
        self.rel = Pose2::IDENTITY;
        self.rel_cov = Matrix3::zeros();
        self.has_keyframe = true;
        self.keyframes += 1;
        let set = self.matcher.set_reference_moving(scan, twist);
        if set.is_ok() && self.has_old_kf {
            // Room was reserved at construction; a failure leaves the single-scan reference.
            let _ = self.matcher.add_to_reference_moving(
                &self.old_kf,
                &self.old_kf_pose,
                &self.old_kf_twist,
            );
        }
        match set {
            Ok(()) => Ok(()),
            Err(MatchError::TooManyBeams { got, capacity }) => {
                Err(AltOdomError::TooManyBeams { got, capacity })
            }
            // Other errors cannot happen in set_reference; a bad keyframe then fails its
            // match, and the next scan replaces it.
            Err(_) => Ok(()),
        }
    }

    /// After a re-keying, the scan has two estimates: `first`, its match with the old keyframe
    /// (usable, but out of the keyframe criteria), and `second`, its match with the previous
    /// scan (the new keyframe, at `old_rel` with covariance `old_cov` in the old one's frame).
    /// Both are calibrated matches of the same scan, so they must agree within their
    /// covariances (χ²₃ at [`AltOdomConfig::cross_check_probability`]); when they do not, one is
    /// a false minimum (a repetitive room), and the one whose increment is nearer the guessed
    /// one is kept. A false minimum would otherwise become a keyframe and stay in the chain.
    fn cross_check(
        &mut self,
        first: &Attempt,
        second: &mut Attempt,
        old_rel: &Pose2,
        old_cov: &Matrix3<f64>,
        step_guess: &Pose2,
    ) {
        let usable = |a: &Attempt| a.source == IncrementSource::Wlsm && !a.degenerate;
        if !(usable(first) && usable(second)) || self.cross_gate.is_infinite() {
            return;
        }
        let (via, via_cov) = compound(old_rel, old_cov, &second.pose, &second.cov);
        let d = Vector3::new(
            via.x - first.pose.x,
            via.y - first.pose.y,
            wrap_angle(via.phi - first.pose.phi),
        );
        let agree = match (via_cov + first.cov).try_inverse() {
            Some(inv) => (d.transpose() * inv * d)[0] <= self.cross_gate,
            None => true,
        };
        if agree {
            return;
        }
        self.disagreements += 1;
        let guess = old_rel.compose(step_guess);
        let miss = |p: &Pose2| (p.translation() - guess.translation()).norm();
        if miss(&first.pose) < miss(&via) {
            // The old keyframe's match, moved into the new keyframe's frame.
            let inv = old_rel.inverse();
            let (pose, cov) = compound(
                &inv,
                &inverse_covariance(old_rel, old_cov),
                &first.pose,
                &first.cov,
            );
            second.pose = pose;
            second.cov = cov;
            second.matched = first.matched;
            second.overlap = first.overlap;
        }
    }

    /// Whether a match converged, overlaps enough and fits the noise model.
    fn fits(&self, m: &Match) -> bool {
        m.converged
            && m.pairs as f64 / (m.current_points.max(1)) as f64 >= self.config.min_overlap
            && m.mean_chi2 <= self.config.max_mean_chi2
    }

    /// Whether the guess is a prediction: wheel odometry, or a constant velocity (increment)
    /// estimated by the previous scan's match.
    fn predicted(&self, wheel: &Wheel) -> bool {
        wheel.present
            || (self.velocity_fresh
                && match self.config.lidar_only_guess {
                    LidarOnlyGuess::ConstantIncrement => self.last_step.is_some(),
                    LidarOnlyGuess::ConstantVelocity => self.velocity.is_some(),
                    LidarOnlyGuess::Identity => false,
                })
    }

    /// The lidar-only recovery ([`AltOdomConfig::lidar_only_recovery`]): an exact correlative
    /// search of `scan` against the keyframe around `guess` (both in the keyframe's frame),
    /// refined; `first`, the match from the guess when it fits, is kept if it agrees with the
    /// search's optimum, else WLSM is run from that optimum and kept if it fits and agrees.
    fn recover(
        &mut self,
        scan: &Scan,
        guess: &Pose2,
        twist: &Vector3<f64>,
        first: Option<&Match>,
    ) -> Recovery {
        let verdict = self.recover_inner(scan, guess, twist, first);
        let c = &mut self.recoveries;
        match &verdict {
            Recovery::Agree(m) if first.is_some_and(|f| f == m) => c.confirmed += 1,
            Recovery::Agree(_) => c.rematched += 1,
            Recovery::Reject => c.rejected += 1,
            Recovery::Undecided => c.undecided += 1,
        }
        verdict
    }

    fn recover_inner(
        &mut self,
        scan: &Scan,
        guess: &Pose2,
        twist: &Vector3<f64>,
        first: Option<&Match>,
    ) -> Recovery {
        if first.is_some_and(|m| m.degenerate) {
            // Along its weak direction a degenerate match keeps its start: neither it nor a
            // match from the optimum measures the motion there.
            return Recovery::Undecided;
        }
        let Some(search) = self.recovery.as_mut() else {
            return Recovery::Undecided;
        };
        if self.recovery_ref.is_none() {
            // Capacities: the keyframe and the scan hold at most `capacity` beams.
            self.ref_points.clear();
            self.ref_points.extend(
                self.kf_scan
                    .beams()
                    .iter()
                    .filter(|b| b.is_valid())
                    .map(|b| b.point),
            );
            self.recovery_ref = Some(search.set_reference(&self.ref_points).is_ok());
        }
        if self.recovery_ref != Some(true) {
            return Recovery::Undecided;
        }
        self.query_points.clear();
        self.query_points.extend(
            scan.beams()
                .iter()
                .filter(|b| b.is_valid())
                .map(|b| b.point),
        );
        let found = match search.match_points(&self.query_points, guess) {
            Ok(f) if f.degenerate == 0 && f.score >= self.config.min_overlap => f,
            _ => return Recovery::Undecided,
        };
        // A match agrees with the search's optimum when it is within two cells and 3° of it
        // and consistent with it under both covariances (the search's, differential in the
        // scan's frame, made additive in the keyframe's like the matches'), at the χ²₃ gate of
        // the re-keying cross-check.
        let found_cov = differential_to_additive(found.pose.phi, &found.covariance);
        let gate = if self.cross_gate.is_finite() {
            self.cross_gate
        } else {
            crate::chi2::chi2_quantile(0.9999, 3)
        };
        let agrees = |m: &Match| {
            let x = &m.displacement;
            let d = Vector3::new(
                x.x - found.pose.x,
                x.y - found.pose.y,
                wrap_angle(x.phi - found.pose.phi),
            );
            let consistent = match (found_cov + m.covariance).try_inverse() {
                Some(inv) => (d.transpose() * inv * d)[0] <= gate,
                None => false,
            };
            d.fixed_rows::<2>(0).norm() <= RECOVERY_AGREEMENT_M
                && d[2].abs() <= RECOVERY_AGREEMENT_RAD
                && consistent
        };
        // WLSM from the search's optimum: the minimum of the scan's cost in the optimum's basin.
        // It replaces the match from the guess unless both ended in the same minimum (two WLSM
        // runs that do agree to millimetres; the search alone only to its resolution).
        let same = |a: &Pose2, b: &Pose2| {
            (a.translation() - b.translation()).norm() <= RECOVERY_SAME_MINIMUM_M
                && wrap_angle(a.phi - b.phi).abs() <= RECOVERY_SAME_MINIMUM_RAD
        };
        let fresh = self
            .matcher
            .match_to_reference_moving(scan, &found.pose, twist)
            .ok()
            .filter(|r| !r.degenerate);
        match (fresh, first) {
            (Some(r), Some(m)) if self.fits(&r) && agrees(&r) => {
                if same(&r.displacement, &m.displacement) {
                    Recovery::Agree(*m)
                } else {
                    Recovery::Agree(r)
                }
            }
            (Some(r), None) if self.fits(&r) && agrees(&r) => Recovery::Agree(r),
            // WLSM failed from the optimum: the match from the guess stands if the search
            // confirms it.
            (_, Some(m)) if agrees(m) => Recovery::Agree(*m),
            _ => Recovery::Reject,
        }
    }

    /// Whether match `m` is off `guess` (both in the keyframe's frame) by more than the jump gate.
    fn jumps(&self, m: &Match, guess: &Pose2) -> bool {
        (m.displacement.translation() - guess.translation()).norm() > self.config.max_jump_m
    }

    /// The jump gate ([`AltOdomConfig::max_jump_m`]): the match's increment since the previous
    /// scan must lie within `max_jump_m` of the guessed increment, when the guess is a
    /// prediction (wheel odometry, or a constant velocity already estimated).
    fn plausible_jump(&self, m: &Match, wheel: &Wheel, step_guess: &Pose2) -> bool {
        if !self.predicted(wheel) {
            return true;
        }
        let step = self.rel.between(&m.displacement);
        (step.translation() - step_guess.translation()).norm() <= self.config.max_jump_m
            && (!wheel.present || wrap_angle(step.phi - step_guess.phi).abs() <= MAX_JUMP_RAD)
    }

    /// With wheel odometry, a match the recovery search accepted against the wheels' guess
    /// replaces the wheels only when it also lies within the jump gate of the lidar's own
    /// prediction, the last matched increment repeated (per scan period): the scan then has two
    /// independent confirmations (the search's optimum and the continuity of its own motion)
    /// against one (the wheels). Without that, a corridor's repeated doors give the search
    /// optima a metre off that WLSM confirms (seen on ACES), and the wheels are kept.
    fn against_wheels(&self, verdict: Recovery, wheel: &Wheel) -> Recovery {
        let Recovery::Agree(r) = verdict else {
            return verdict;
        };
        if !wheel.present {
            return Recovery::Agree(r);
        }
        let Some(last) = self.last_step else {
            return Recovery::Reject;
        };
        let periods = if self.pending.is_some() { 2.0 } else { 1.0 };
        let predicted = interpolate(&last, periods);
        let step = self.rel.between(&r.displacement);
        let near = (step.translation() - predicted.translation()).norm() <= self.config.max_jump_m
            && wrap_angle(step.phi - predicted.phi).abs() <= MAX_JUMP_RAD;
        if near {
            Recovery::Agree(r)
        } else {
            Recovery::Reject
        }
    }

    /// With wheel odometry whose guess `step_guess` leaves the jump gates of the lidar's own
    /// prediction (the last matched increment repeated per scan period), the match from that
    /// prediction, when it fits, is well constrained and stays within the gates of it: a
    /// second, wheel-free seed of the matcher. A wheel fault (a heading step, reversed or stuck
    /// encoders) then cannot put the matcher into a wrong basin and make the wheels win.
    fn lidar_seeded(
        &mut self,
        scan: &Scan,
        wheel: &Wheel,
        step_guess: &Pose2,
        twist: &Vector3<f64>,
    ) -> Option<Match> {
        if !wheel.present || !self.velocity_fresh {
            return None;
        }
        let last = self.last_step?;
        let periods = if self.pending.is_some() { 2.0 } else { 1.0 };
        let predicted = interpolate(&last, periods);
        let near = |a: &Pose2, b: &Pose2| {
            (a.translation() - b.translation()).norm() <= self.config.max_jump_m
                && wrap_angle(a.phi - b.phi).abs() <= MAX_JUMP_RAD
        };
        if near(&predicted, step_guess) {
            // The same seed as the wheels', up to the gates.
            return None;
        }
        let guess = self.rel.compose(&predicted);
        let r = self
            .matcher
            .match_to_reference_moving(scan, &guess, twist)
            .ok()?;
        let step = self.rel.between(&r.displacement);
        (self.fits(&r) && !r.degenerate && near(&step, &predicted)).then_some(r)
    }

    /// Whether match `r` (from the lidar's prediction) is to be preferred to `m` (from the
    /// wheels' guess): both ended in the same minimum, or `r` pairs more of the scan's points
    /// with a mean χ² no worse.
    fn beats(&self, r: &Match, m: &Match) -> bool {
        let same = (r.displacement.translation() - m.displacement.translation()).norm()
            <= RECOVERY_SAME_MINIMUM_M
            && wrap_angle(r.displacement.phi - m.displacement.phi).abs()
                <= RECOVERY_SAME_MINIMUM_RAD;
        same || (m.degenerate || (r.pairs > m.pairs && r.mean_chi2 <= m.mean_chi2))
    }

    /// The body velocity of increment `x` over `dt`, or zero when it is not plausible.
    fn twist(&self, x: &Pose2, dt: f64) -> Vector3<f64> {
        if dt <= 0.0 {
            return Vector3::zeros();
        }
        let v = se2_log(x) / dt;
        let plausible = v.fixed_rows::<2>(0).norm() <= self.config.deskew_max_speed_m_s
            && v[2].abs() <= self.config.deskew_max_rate_rad_s;
        if plausible {
            v
        } else {
            Vector3::zeros()
        }
    }

    fn lidar_guess(&self, dt: f64) -> Pose2 {
        match (self.config.lidar_only_guess, self.velocity, self.last_step) {
            (LidarOnlyGuess::ConstantIncrement, _, Some(s)) => {
                // One period per scan since the previous matching scan.
                let periods = if self.pending.is_some() { 2.0 } else { 1.0 };
                interpolate(&s, periods)
            }
            (LidarOnlyGuess::ConstantVelocity, Some(v), _) if dt > 0.0 => se2_exp(&(v * dt)),
            _ => Pose2::IDENTITY,
        }
    }

    /// Covariance of the lidar-only guess after a good increment (m², rad²): the jump gates
    /// ([`AltOdomConfig::max_jump_m`], `MAX_JUMP_RAD`) as one standard deviation, since a
    /// constant increment is not off by more in one scan period without an acceleration the
    /// gates already reject.
    fn motion_prior(&self) -> Matrix3<f64> {
        let t = self.config.max_jump_m;
        Matrix3::from_diagonal(&Vector3::new(t * t, t * t, MAX_JUMP_RAD * MAX_JUMP_RAD))
    }

    fn prior(&self) -> Matrix3<f64> {
        let (t, r) = (self.config.prior_sigma_m, self.config.prior_sigma_rad);
        Matrix3::from_diagonal(&Vector3::new(t * t, t * t, r * r))
    }

    /// The fallback increment since the last matching scan: wheel, or the lidar-only prior.
    fn fallback_with(&self, wheel: &Wheel, dt: f64) -> (Pose2, Matrix3<f64>, IncrementSource) {
        if wheel.present {
            (wheel.pose, wheel.cov, IncrementSource::Wheel)
        } else {
            (self.lidar_guess(dt), self.prior(), IncrementSource::Prior)
        }
    }

    /// The fallback as a pose in the keyframe's frame.
    fn fallback_relative(&self, wheel: &Wheel, dt: f64) -> (Pose2, Matrix3<f64>, IncrementSource) {
        let (x, c, src) = self.fallback_with(wheel, dt);
        let (p, cp) = compound(&self.rel, &self.rel_cov, &x, &c);
        (p, cp, src)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_follows_the_constant_velocity_arc() {
        let x = Pose2::new(0.4, 0.1, 0.3);
        let h = interpolate(&x, 0.5);
        // Two halves compose to the whole.
        let w = h.compose(&h);
        assert!(
            (w.x - x.x).abs() < 1e-12 && (w.y - x.y).abs() < 1e-12 && (w.phi - x.phi).abs() < 1e-12
        );
        assert_eq!(interpolate(&x, 0.0), Pose2::new(0.0, 0.0, 0.0));
        let one = interpolate(&x, 1.0);
        assert!((one.x - x.x).abs() < 1e-12 && (one.y - x.y).abs() < 1e-12);
        let tiny = Pose2::new(0.1, 0.0, 1e-12);
        assert!((interpolate(&tiny, 0.25).x - 0.025).abs() < 1e-12);
    }

    #[test]
    fn fusion_weights_by_information() {
        let xo = Pose2::new(1.0, 0.0, 0.0);
        let xs = Pose2::new(1.2, 0.0, 0.0);
        let q = Matrix3::identity() * 0.01;
        let (x, c) = fuse(&xo, &q, &xs, &(q * 3.0)).unwrap();
        // Weights 3:1 towards the more precise one.
        assert!((x.x - 1.05).abs() < 1e-12);
        assert!((c[(0, 0)] - 0.0075).abs() < 1e-12);
        // Angles are fused across ±π.
        let (x, _) = fuse(
            &Pose2::new(0.0, 0.0, 3.1),
            &q,
            &Pose2::new(0.0, 0.0, -3.1),
            &q,
        )
        .unwrap();
        assert!(x.phi.abs() > 3.1);
        // A zero (standing still) or singular wheel covariance is kept as is: the fusion is
        // never less certain than the wheels (it failed and fell back to the match alone).
        let (x, c) = fuse(&xo, &Matrix3::zeros(), &xs, &q).unwrap();
        assert_eq!(x, xo);
        assert!(c.iter().all(|v| v.abs() < 1e-18));
        let rank2 = Matrix3::from_diagonal(&Vector3::new(0.01, 0.0, 0.001));
        let wide = Matrix3::from_diagonal(&Vector3::new(1.0, 1e-4, 1e-4));
        let (x, c) = fuse(&xo, &rank2, &Pose2::new(1.3, 0.02, 0.01), &wide).unwrap();
        assert!(c[(0, 0)] <= 0.01 && c[(1, 1)] == 0.0 && c[(2, 2)] <= 1e-4);
        assert_eq!(x.y, 0.0);
        // Equal to the information form when both are invertible.
        let qs = Matrix3::new(
            0.02, 0.003, 0.001, 0.003, 0.01, -0.002, 0.001, -0.002, 0.005,
        );
        let (_, c) = fuse(&xo, &q, &xs, &qs).unwrap();
        let info = (q.try_inverse().unwrap() + qs.try_inverse().unwrap())
            .try_inverse()
            .unwrap();
        assert!((c - info).norm() < 1e-15);
        assert!(fuse(&xo, &Matrix3::zeros(), &xs, &Matrix3::zeros()).is_none());
    }

    #[test]
    fn config_validation() {
        assert!(AltOdomConfig::default().validate().is_ok());
        for c in [
            AltOdomConfig {
                min_overlap: 1.5,
                ..Default::default()
            },
            AltOdomConfig {
                prior_sigma_m: 0.0,
                ..Default::default()
            },
            AltOdomConfig {
                bridge_accel_rad_s2: f64::NAN,
                ..Default::default()
            },
            AltOdomConfig {
                recovery_search_m: 0.0,
                ..Default::default()
            },
            AltOdomConfig {
                recovery_search_m: 6.0,
                ..Default::default()
            },
            AltOdomConfig {
                recovery_search_rad: f64::NAN,
                ..Default::default()
            },
        ] {
            assert!(c.validate().is_err());
        }
    }
}
