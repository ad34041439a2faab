//! The configuration of the alternative odometry and its validation.

use crate::ConfigError;

use super::*;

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
