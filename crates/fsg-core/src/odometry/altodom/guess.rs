//! The guess of a match and the fallback increment: the wheels, or the lidar's own prediction
//! (constant increment or velocity) with its prior.

use nalgebra::{Matrix3, Vector3};

use crate::geometry::{compound, Pose2};
use crate::matching::wlsm::{se2_exp, se2_log};

use super::*;

impl AltOdometry {
    /// Whether the guess is a prediction: wheel odometry, or a constant velocity (increment)
    /// estimated by the previous scan's match.
    pub(super) fn predicted(&self, wheel: &Wheel) -> bool {
        wheel.present
            || (self.velocity_fresh
                && match self.config.lidar_only_guess {
                    LidarOnlyGuess::ConstantIncrement => self.last_step.is_some(),
                    LidarOnlyGuess::ConstantVelocity => self.velocity.is_some(),
                    LidarOnlyGuess::Identity => false,
                })
    }

    /// The body velocity of increment `x` over `dt`, or zero when it is not plausible.
    pub(super) fn twist(&self, x: &Pose2, dt: f64) -> Vector3<f64> {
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

    pub(super) fn lidar_guess(&self, dt: f64) -> Pose2 {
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
    pub(super) fn motion_prior(&self) -> Matrix3<f64> {
        let t = self.config.max_jump_m;
        Matrix3::from_diagonal(&Vector3::new(t * t, t * t, MAX_JUMP_RAD * MAX_JUMP_RAD))
    }

    pub(super) fn prior(&self) -> Matrix3<f64> {
        let (t, r) = (self.config.prior_sigma_m, self.config.prior_sigma_rad);
        Matrix3::from_diagonal(&Vector3::new(t * t, t * t, r * r))
    }

    /// The fallback increment since the last matching scan: wheel, or the lidar-only prior.
    pub(super) fn fallback_with(
        &self,
        wheel: &Wheel,
        dt: f64,
    ) -> (Pose2, Matrix3<f64>, IncrementSource) {
        if wheel.present {
            (wheel.pose, wheel.cov, IncrementSource::Wheel)
        } else {
            (self.lidar_guess(dt), self.prior(), IncrementSource::Prior)
        }
    }

    /// The fallback as a pose in the keyframe's frame.
    pub(super) fn fallback_relative(
        &self,
        wheel: &Wheel,
        dt: f64,
    ) -> (Pose2, Matrix3<f64>, IncrementSource) {
        let (x, c, src) = self.fallback_with(wheel, dt);
        let (p, cp) = compound(&self.rel, &self.rel_cov, &x, &c);
        (p, cp, src)
    }
}
