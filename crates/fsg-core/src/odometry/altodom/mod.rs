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

mod attempt;
mod config;
mod guess;
mod interval;
mod keyframe;
mod recovery;
#[cfg(test)]
mod tests;

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::geometry::{
    additive_to_differential, compound, compound_differential, inverse_covariance, symmetrize3,
    Pose2,
};
use crate::matching::correlative::{LoopMatcher, LoopMatcherConfig};
use crate::matching::wlsm::{Matcher, WlsmConfig};
use crate::sensor::scan::Scan;
use crate::ConfigError;

pub use config::{AltOdomConfig, LidarOnlyGuess};
pub use interval::{fuse, interpolate, Interval, StepReport};
pub use recovery::RecoveryCounts;

use attempt::Attempt;
use interval::{bridge_split, Chain, Pending, Wheel};
use recovery::RECOVERY_EXTENT_M;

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
        self.check_input(scan, wheel)?;
        let mut report = StepReport::NONE;
        if role == ScanRole::Feature {
            self.hold_feature_scan(scan.stamp, wheel)?;
            return Ok(report);
        }
        self.wheel.push(wheel);
        self.last_stamp = Some(scan.stamp);
        if !self.has_keyframe {
            self.take_first_keyframe(scan, &mut report)?;
            return Ok(report);
        }

        let dt = scan.stamp - self.prev_stamp;
        let total_wheel = self.wheel_since_match();
        let attempt = self.match_scan(scan, &total_wheel, dt)?;
        report.matched = attempt.matched;
        report.match_error = attempt.error;
        // The increment since the last matching scan.
        let step = self.rel.between(&attempt.pose);
        let step_twist = self.update_motion(&attempt, &step, dt);
        report.source = Some(attempt.source);
        report.increment = Some(self.increment(&attempt, &total_wheel, dt));
        if let Some(p) = self.pending.take() {
            report.interval = Some(self.close_interval(p, &attempt, &step, dt));
        }
        self.chain.count(attempt.source);
        report.new_keyframe = self.advance(scan, &attempt, &step_twist, &total_wheel)?;
        Ok(report)
    }

    /// A finite stamp, a finite wheel increment, and a scan that fits the matcher.
    fn check_input(
        &self,
        scan: &Scan,
        wheel: Option<(Pose2, Matrix3<f64>)>,
    ) -> Result<(), AltOdomError> {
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
        Ok(())
    }

    /// A feature scan is held until the next matching scan bridges it, or anchors the first
    /// interval when it is the very first scan.
    fn hold_feature_scan(
        &mut self,
        stamp: f64,
        wheel: Option<(Pose2, Matrix3<f64>)>,
    ) -> Result<(), AltOdomError> {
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
            return Ok(());
        }
        self.wheel.push(wheel);
        self.pending = Some(Pending {
            stamp,
            before: self.wheel,
        });
        self.wheel = Wheel::NONE;
        self.wheel.present = true;
        Ok(())
    }

    /// The first matching scan becomes the keyframe.
    fn take_first_keyframe(
        &mut self,
        scan: &Scan,
        report: &mut StepReport,
    ) -> Result<(), AltOdomError> {
        let stamp = scan.stamp;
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
        Ok(())
    }

    /// The wheel increment since the last matching scan (across a pending feature scan, too).
    fn wheel_since_match(&self) -> Wheel {
        match &self.pending {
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
        }
    }

    /// Matches `scan` with the keyframe from the guess (the wheels', else the lidar's own); a
    /// failed stale lidar-only guess is retried from no motion, and a match out of the keyframe
    /// criteria is redone against the previous scan as the new keyframe.
    fn match_scan(
        &mut self,
        scan: &Scan,
        total_wheel: &Wheel,
        dt: f64,
    ) -> Result<Attempt, AltOdomError> {
        let step_guess = if total_wheel.present {
            total_wheel.pose
        } else {
            self.lidar_guess(dt)
        };
        let mut step_guess = step_guess;
        let mut twist = self.twist(&step_guess, dt);
        let mut attempt = self.attempt(scan, total_wheel, &step_guess, &twist, dt);
        if attempt.source == IncrementSource::Prior
            && !self.velocity_fresh
            && step_guess != Pose2::IDENTITY
        {
            // Lidar-only after a fallback the guess is a stale increment that no match has
            // confirmed since; repeated over failed scans it spins the robot (ACES: 12 scans
            // of 24° each while the robot drove straight). The scan is matched from no motion
            // before it falls back again (module docs).
            let identity = Pose2::IDENTITY;
            let second = self.attempt(scan, total_wheel, &identity, &Vector3::zeros(), dt);
            if second.source != IncrementSource::Prior {
                attempt = second;
                step_guess = Pose2::IDENTITY;
                twist = Vector3::zeros();
            }
        }
        if self.needs_keyframe(&attempt) && !self.prev_is_keyframe {
            attempt = self.rekey(scan, total_wheel, attempt, &step_guess, &twist, dt)?;
        }
        Ok(attempt)
    }

    /// Keeps the velocity and the constant increment of a matched `step`, unless it is a
    /// recovery's correction; returns the step's motion-correction twist.
    fn update_motion(&mut self, attempt: &Attempt, step: &Pose2, dt: f64) -> Vector3<f64> {
        let matched = matches!(
            attempt.source,
            IncrementSource::Wlsm | IncrementSource::Fused
        );
        // Only a plausible velocity is kept: real logs bunch their stamps (the Intel log has
        // scans 1 ms apart that were taken 0.2 s apart), and a velocity from such a dt would
        // throw the next lidar-only guess metres off.
        let step_twist = self.twist(step, dt);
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
            self.last_step = Some(interpolate(step, 1.0 / periods));
        }
        step_twist
    }

    /// The increment since the last matching scan with its additive covariance in that scan's
    /// frame: from the match, or the fallback's.
    fn increment(&self, attempt: &Attempt, total_wheel: &Wheel, dt: f64) -> (Pose2, Matrix3<f64>) {
        let matched = matches!(
            attempt.source,
            IncrementSource::Wlsm | IncrementSource::Fused
        );
        if matched {
            // Both ends relative to the keyframe, taken as independent (conservative: they
            // share the keyframe's noise).
            let inv = self.rel.inverse();
            compound(
                &inv,
                &inverse_covariance(&self.rel, &self.rel_cov),
                &attempt.pose,
                &attempt.cov,
            )
        } else {
            let (x, c, _) = self.fallback_with(total_wheel, dt);
            (x, c)
        }
    }

    /// Closes the interval at the pending feature scan `p`, bridged on `step` (module docs);
    /// the next interval starts at the feature scan.
    fn close_interval(&mut self, p: Pending, attempt: &Attempt, step: &Pose2, dt: f64) -> Interval {
        let (sk, src) = (attempt.cov, attempt.source);
        // The bridge over the feature scan (module docs): its pose in the keyframe's frame.
        let (kf, ckf) = if src == IncrementSource::Wheel && p.before.present && self.wheel.present {
            compound(&self.rel, &self.rel_cov, &p.before.pose, &p.before.cov)
        } else {
            let tau = bridge_split(&p.before, &self.wheel, p.stamp - self.prev_stamp, dt);
            let a = interpolate(step, tau);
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
        let interval = closing.finish(p.stamp);
        // The next interval starts at the feature scan: its first link is ⊖x_KF.
        self.chain = Chain::new(p.stamp);
        self.chain
            .push(&kf.inverse(), &inverse_covariance(&kf, &ckf));
        interval
    }

    /// The scan becomes the previous matching scan, and the keyframe when its match leaves the
    /// keyframe criteria (returns whether it did).
    fn advance(
        &mut self,
        scan: &Scan,
        attempt: &Attempt,
        step_twist: &Vector3<f64>,
        total_wheel: &Wheel,
    ) -> Result<bool, AltOdomError> {
        let (k, sk, src) = (attempt.pose, attempt.cov, attempt.source);
        let switch = self.needs_keyframe(attempt);
        self.prev_stamp = scan.stamp;
        self.prev_scan.copy_from(scan);
        self.prev_twist = *step_twist;
        self.prev_is_keyframe = switch;
        if switch {
            self.chain.push(&k, &sk);
            self.keyframe_pose = self.keyframe_pose.compose(&k);
            // The link must be a good match checked against the wheels (module docs).
            let good = src == IncrementSource::Wlsm && !attempt.degenerate && total_wheel.present;
            self.set_keyframe(scan, step_twist, good.then_some(k))?;
        } else {
            self.rel = k;
            self.rel_cov = sk;
            self.wheel = Wheel::NONE;
            self.wheel.present = true;
        }
        Ok(switch)
    }
}
