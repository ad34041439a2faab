//! The interval between two EKF steps: the wheel increments held, the chain of keyframe links
//! compounded, the bridge over the feature scan, and the fusion of two estimates of one increment.

use nalgebra::{Matrix3, Vector3};

use crate::geometry::{
    additive_to_differential, compound, compound_differential, differential_to_additive,
    symmetrize3, wrap_angle, Pose2,
};
use crate::matching::wlsm::{se2_exp, se2_log, Match, MatchError};

use super::*;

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

impl StepReport {
    /// A scan that closed nothing (a feature scan held for the next matching scan).
    pub(super) const NONE: StepReport = StepReport {
        source: None,
        increment: None,
        matched: None,
        match_error: None,
        interval: None,
        new_keyframe: false,
    };
}

/// A wheel increment accumulated over several scans (additive covariance in its start frame).
#[derive(Debug, Clone, Copy)]
pub(super) struct Wheel {
    pub(super) pose: Pose2,
    pub(super) cov: Matrix3<f64>,
    pub(super) present: bool,
}

impl Wheel {
    pub(super) const NONE: Wheel = Wheel {
        pose: Pose2::IDENTITY,
        cov: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        present: false,
    };

    pub(super) fn push(&mut self, w: Option<(Pose2, Matrix3<f64>)>) {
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
pub(super) struct Pending {
    pub(super) stamp: f64,
    /// Wheel odometry from the reference to the feature scan.
    pub(super) before: Wheel,
}

/// The interval being built: composed from its anchor (the last feature scan) to the reference.
#[derive(Debug, Clone, Copy)]
pub(super) struct Chain {
    pub(super) pose: Pose2,
    pub(super) cov_d: Matrix3<f64>,
    pub(super) start_stamp: f64,
    pub(super) counts: [u32; 4],
    pub(super) increments: u32,
}

impl Chain {
    pub(super) fn new(start_stamp: f64) -> Self {
        Chain {
            pose: Pose2::IDENTITY,
            cov_d: Matrix3::zeros(),
            start_stamp,
            counts: [0; 4],
            increments: 0,
        }
    }

    /// Appends a link with additive covariance `sigma` in the chain's end frame.
    pub(super) fn push(&mut self, x: &Pose2, sigma: &Matrix3<f64>) {
        let q = additive_to_differential(x.phi, sigma);
        let (pose, mut cov) = compound_differential(&self.pose, &self.cov_d, x, &q);
        symmetrize3(&mut cov);
        self.pose = pose;
        self.cov_d = cov;
    }

    /// Counts a scan's increment, by source, in the interval.
    pub(super) fn count(&mut self, source: IncrementSource) {
        self.increments += 1;
        self.counts[source as usize] += 1;
    }

    pub(super) fn finish(&self, end_stamp: f64) -> Interval {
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
pub(super) fn bridge_split(before: &Wheel, after: &Wheel, t_before: f64, dt: f64) -> f64 {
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
pub(super) const BRIDGE_STAMP_TOLERANCE: f64 = 0.25;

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
