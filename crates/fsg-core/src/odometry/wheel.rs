//! Differential-drive odometry (`docs/algorithms.md` §9): the increments of §9.1, the UMBmark
//! systematic errors E_d and E_b of §9.2, the wheel-space noise model of §9.3(a) with its
//! Jacobians F_p and F_Δ, and the robot-frame increment covariance of §9.3(b) that the EKF
//! prediction (§10.3) consumes.
//!
//! Conventions: the robot frame has x forward and y to the left; a positive Δθ turns
//! counter-clockwise, so the right wheel travels further (`Δθ = (Δs_R − Δs_L)/b`). Wheel travels
//! are in metres, angles in radians. Nothing here allocates.

use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector2};

use crate::geometry::{rot3, Pose2};
use crate::ConfigError;

/// Distances travelled by the two wheels over one interval (m), signed (negative backwards).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WheelTravel {
    /// Right wheel Δs_R (m).
    pub right: f64,
    /// Left wheel Δs_L (m).
    pub left: f64,
}

impl WheelTravel {
    /// The wheel travels of a motion of `ds` along the arc (m) and `dtheta` of rotation (rad)
    /// on a robot with wheelbase `b` (m): `Δs_R = Δs + bΔθ/2`, `Δs_L = Δs − bΔθ/2`.
    #[inline]
    pub fn from_arc(ds: f64, dtheta: f64, b: f64) -> Self {
        WheelTravel {
            right: ds + 0.5 * b * dtheta,
            left: ds - 0.5 * b * dtheta,
        }
    }

    /// Mean travel Δs = (Δs_R + Δs_L)/2 (m), §9.1.
    #[inline]
    pub fn ds(&self) -> f64 {
        0.5 * (self.right + self.left)
    }

    /// Rotation Δθ = (Δs_R − Δs_L)/b (rad) for wheelbase `b` (m), §9.1.
    #[inline]
    pub fn dtheta(&self, b: f64) -> f64 {
        (self.right - self.left) / b
    }
}

/// §9.1: the pose after moving from `pose` by `travel` on wheelbase `b` (m), with the midpoint
/// rule `x' = x + Δs cos(θ + Δθ/2)`, `y' = y + Δs sin(θ + Δθ/2)`, `θ' = θ + Δθ`.
#[inline]
pub fn integrate(pose: &Pose2, travel: &WheelTravel, b: f64) -> Pose2 {
    let ds = travel.ds();
    let dth = travel.dtheta(b);
    let (s, c) = (pose.phi + 0.5 * dth).sin_cos();
    Pose2::new(pose.x + ds * c, pose.y + ds * s, pose.phi + dth)
}

/// The increment of §9.1 in the frame of the previous pose (integration from θ = 0):
/// `u = (Δs cos(Δθ/2), Δs sin(Δθ/2), Δθ)`.
#[inline]
pub fn increment(travel: &WheelTravel, b: f64) -> Pose2 {
    integrate(&Pose2::IDENTITY, travel, b)
}

/// `F_p = ∂x'/∂x` of §9.3(a) at heading `theta` (rad).
#[inline]
pub fn jacobian_pose(theta: f64, travel: &WheelTravel, b: f64) -> Matrix3<f64> {
    let ds = travel.ds();
    let (s, c) = (theta + 0.5 * travel.dtheta(b)).sin_cos();
    Matrix3::new(1.0, 0.0, -ds * s, 0.0, 1.0, ds * c, 0.0, 0.0, 1.0)
}

/// `F_Δ = ∂x'/∂(Δs_R, Δs_L)` of §9.3(a) at heading `theta` (rad); rows x, y, θ (m/m, rad/m).
#[inline]
pub fn jacobian_wheels(theta: f64, travel: &WheelTravel, b: f64) -> Matrix3x2<f64> {
    let ds = travel.ds();
    let (s, c) = (theta + 0.5 * travel.dtheta(b)).sin_cos();
    let k = ds / (2.0 * b);
    Matrix3x2::new(
        0.5 * c - k * s,
        0.5 * c + k * s,
        0.5 * s + k * c,
        0.5 * s - k * c,
        1.0 / b,
        -1.0 / b,
    )
}

/// Systematic odometry errors in the UMBmark parametrisation (§9.2).
///
/// The actual wheel diameters are `D_R = c_R D_n`, `D_L = c_L D_n` with
/// `c_R = 2/(1/E_d + 1)`, `c_L = 2/(E_d + 1)` (the mean diameter stays nominal), and the actual
/// wheelbase is `E_b b_n`. An encoder that counts the revolutions of a wheel of actual diameter D
/// but converts them with the nominal D_n reports `Δs/c` for an actual travel Δs.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct SystematicErrors {
    /// E_d = D_R/D_L, ratio of the actual wheel diameters (dimensionless). Default 1 (calibrated).
    pub e_d: f64,
    /// E_b = b_actual/b_nominal, ratio of the actual to the nominal wheelbase (dimensionless).
    /// Default 1 (calibrated).
    pub e_b: f64,
}

impl Default for SystematicErrors {
    fn default() -> Self {
        SystematicErrors { e_d: 1.0, e_b: 1.0 }
    }
}

impl SystematicErrors {
    /// Checks that both ratios are finite and positive.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.e_d.is_finite() && self.e_d > 0.0) {
            return Err(ConfigError::new("odometry.e_d", "must be finite and > 0"));
        }
        if !(self.e_b.is_finite() && self.e_b > 0.0) {
            return Err(ConfigError::new("odometry.e_b", "must be finite and > 0"));
        }
        Ok(())
    }

    /// `c_R = 2/(1/E_d + 1)` (dimensionless), §9.2.
    #[inline]
    pub fn c_r(&self) -> f64 {
        2.0 / (1.0 / self.e_d + 1.0)
    }

    /// `c_L = 2/(E_d + 1)` (dimensionless), §9.2.
    #[inline]
    pub fn c_l(&self) -> f64 {
        2.0 / (self.e_d + 1.0)
    }

    /// The travels the uncalibrated encoders report for the actual travels `actual` (m).
    #[inline]
    pub fn measured(&self, actual: &WheelTravel) -> WheelTravel {
        WheelTravel {
            right: actual.right / self.c_r(),
            left: actual.left / self.c_l(),
        }
    }

    /// The actual travels recovered from uncalibrated encoder travels (the UMBmark correction).
    #[inline]
    pub fn corrected(&self, measured: &WheelTravel) -> WheelTravel {
        WheelTravel {
            right: measured.right * self.c_r(),
            left: measured.left * self.c_l(),
        }
    }

    /// The actual wheelbase `E_b b_n` (m) for the nominal one `b_nominal` (m).
    #[inline]
    pub fn actual_wheelbase(&self, b_nominal: f64) -> f64 {
        self.e_b * b_nominal
    }

    /// UMBmark (§9.2): estimates E_d and E_b from the centres of gravity of the return-position
    /// errors of the clockwise and counter-clockwise runs (m), around an L×L square of side
    /// `side` (m) on a robot of nominal wheelbase `b_nominal` (m).
    ///
    /// Sign convention (§14 point 8, checked on the simulator in fsg-sim's tests): the robot
    /// starts at the origin heading along +x; the clockwise run turns right at every corner; an
    /// error is `ε = x_true − x_odometry` at the end of the run, in the start frame.
    pub fn from_umbmark(cw: Vector2<f64>, ccw: Vector2<f64>, side: f64, b_nominal: f64) -> Self {
        let alpha = (cw.x + ccw.x) / (-4.0 * side);
        let beta = (cw.x - ccw.x) / (-4.0 * side);
        let e_d = if beta.abs() < 1e-12 {
            1.0
        } else {
            let r = (side / 2.0) / (beta / 2.0).sin();
            (r + b_nominal / 2.0) / (r - b_nominal / 2.0)
        };
        let alpha_deg = alpha.to_degrees();
        SystematicErrors {
            e_d,
            e_b: 90.0 / (90.0 - alpha_deg),
        }
    }
}

/// The non-systematic odometry noise of §9.3(a): independent wheel errors with variances
/// proportional to the distance each wheel travels, `Σ_Δ = diag(k_R |Δs_R|, k_L |Δs_L|)`
/// (Chong & Kleeman 1997).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct OdometryNoise {
    /// k_R: variance of the right wheel's travel per metre travelled (m²/m = m). Default 1e-4 m,
    /// i.e. σ = 1 cm after 1 m: a conservative value for a research platform on indoor floors
    /// (the paper gives none).
    pub k_r: f64,
    /// k_L: as `k_r`, for the left wheel (m). Default 1e-4 m.
    pub k_l: f64,
    /// Nominal wheelbase b_n (m), used to turn a pose increment into wheel travels. Default 0.5 m,
    /// of the order of the paper's Labmate platform; set it to the robot's.
    pub wheelbase_m: f64,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        OdometryNoise {
            k_r: 1e-4,
            k_l: 1e-4,
            wheelbase_m: 0.5,
        }
    }
}

impl OdometryNoise {
    /// Checks that the coefficients are finite and non-negative and the wheelbase positive.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.k_r.is_finite() && self.k_r >= 0.0) {
            return Err(ConfigError::new("odometry.k_r", "must be finite and ≥ 0"));
        }
        if !(self.k_l.is_finite() && self.k_l >= 0.0) {
            return Err(ConfigError::new("odometry.k_l", "must be finite and ≥ 0"));
        }
        if !(self.wheelbase_m.is_finite() && self.wheelbase_m > 0.0) {
            return Err(ConfigError::new(
                "odometry.wheelbase_m",
                "must be finite and > 0",
            ));
        }
        Ok(())
    }

    /// `Σ_Δ = diag(k_R |Δs_R|, k_L |Δs_L|)` (m²).
    #[inline]
    pub fn wheel_covariance(&self, travel: &WheelTravel) -> Matrix2<f64> {
        Matrix2::new(
            self.k_r * travel.right.abs(),
            0.0,
            0.0,
            self.k_l * travel.left.abs(),
        )
    }

    /// §9.3(a): propagates the pose covariance `sigma_p` (additive, world frame; m², m·rad,
    /// rad²) through one step from `pose`: `Σ_p' = F_p Σ_p F_pᵀ + F_Δ Σ_Δ F_Δᵀ`.
    pub fn propagate(
        &self,
        pose: &Pose2,
        sigma_p: &Matrix3<f64>,
        travel: &WheelTravel,
    ) -> (Pose2, Matrix3<f64>) {
        let b = self.wheelbase_m;
        let fp = jacobian_pose(pose.phi, travel, b);
        let fd = jacobian_wheels(pose.phi, travel, b);
        let c = fp * sigma_p * fp.transpose() + fd * self.wheel_covariance(travel) * fd.transpose();
        (integrate(pose, travel, b), c)
    }

    /// §9.3(b): the covariance `Σ_u = F_Δ(θ=0) Σ_Δ F_Δ(θ=0)ᵀ` of the increment `u` of
    /// [`increment`], **additive in the frame of the previous pose** R_{k−1} (m², m·rad, rad²).
    /// This is the `C_k−1,k` of Smith–Self–Cheeseman compounding ([`crate::geometry::compound`]).
    #[inline]
    pub fn increment_covariance(&self, travel: &WheelTravel) -> Matrix3<f64> {
        let fd = jacobian_wheels(0.0, travel, self.wheelbase_m);
        fd * self.wheel_covariance(travel) * fd.transpose()
    }

    /// The SPmodel differential covariance of the increment, `Q_d = R3(−Δθ) Σ_u R3(−Δθ)ᵀ`
    /// (§9.3(b), §10.3): the noise `d_odo` in the frame of the new pose R_k.
    #[inline]
    pub fn differential_covariance(&self, travel: &WheelTravel) -> Matrix3<f64> {
        let r = rot3(-travel.dtheta(self.wheelbase_m));
        r * self.increment_covariance(travel) * r.transpose()
    }

    /// The wheel travels that produce `inc` (an increment in the frame of the previous pose) on
    /// the nominal wheelbase: `Δθ = φ`, `Δs = x cos(Δθ/2) + y sin(Δθ/2)` (the projection of the
    /// translation on the arc's chord direction, so a backward motion gives a negative Δs and a
    /// lateral component that no arc explains is dropped).
    #[inline]
    pub fn travel_of_increment(&self, inc: &Pose2) -> WheelTravel {
        let dth = inc.phi;
        let (s, c) = (0.5 * dth).sin_cos();
        WheelTravel::from_arc(inc.x * c + inc.y * s, dth, self.wheelbase_m)
    }
}

/// What a log gives: two cumulative odometry poses `prev`, `cur` (in the odometry frame) turned
/// into the increment `⊖prev ⊕ cur` (in the frame of `prev`) and its covariance `Σ_u` of
/// [`OdometryNoise::increment_covariance`], additive in the frame of `prev` (m², m·rad, rad²).
///
/// The EKF prediction in SPmodel form needs `Q_d = R3(−Δφ) Σ_u R3(−Δφ)ᵀ`
/// ([`crate::geometry::additive_to_differential`] with the increment's φ).
#[inline]
pub fn increment_from_poses(
    prev: &Pose2,
    cur: &Pose2,
    noise: &OdometryNoise,
) -> (Pose2, Matrix3<f64>) {
    let inc = prev.between(cur);
    let travel = noise.travel_of_increment(&inc);
    (inc, noise.increment_covariance(&travel))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{compound, wrap_angle};
    use nalgebra::Vector3;

    const H: f64 = 1e-7;

    fn travels() -> [WheelTravel; 5] {
        [
            WheelTravel {
                right: 0.31,
                left: 0.27,
            },
            WheelTravel {
                right: 0.2,
                left: -0.2,
            },
            WheelTravel {
                right: -0.15,
                left: -0.1,
            },
            WheelTravel {
                right: 0.5,
                left: 0.5,
            },
            WheelTravel {
                right: 0.013,
                left: 0.0131,
            },
        ]
    }

    #[test]
    fn jacobians_match_central_differences() {
        let b = 0.47;
        for theta in [0.0, 0.8, -2.5, 3.1] {
            for t in travels() {
                let pose = Pose2::new(1.2, -0.4, theta);
                let f = |p: &Pose2, t: &WheelTravel| integrate(p, t, b).to_vector();
                let mut fp = Matrix3::zeros();
                for k in 0..3 {
                    let mut plus = pose.to_vector();
                    let mut minus = plus;
                    plus[k] += H;
                    minus[k] -= H;
                    let mut d =
                        f(&Pose2::from_vector(&plus), &t) - f(&Pose2::from_vector(&minus), &t);
                    d[2] = wrap_angle(d[2]);
                    fp.set_column(k, &(d / (2.0 * H)));
                }
                assert!(
                    (fp - jacobian_pose(theta, &t, b)).abs().max() < 1e-6,
                    "F_p {t:?}"
                );
                let mut fd = Matrix3x2::zeros();
                for k in 0..2 {
                    let (mut tp, mut tm) = (t, t);
                    if k == 0 {
                        tp.right += H;
                        tm.right -= H;
                    } else {
                        tp.left += H;
                        tm.left -= H;
                    }
                    let mut d = f(&pose, &tp) - f(&pose, &tm);
                    d[2] = wrap_angle(d[2]);
                    fd.set_column(k, &(d / (2.0 * H)));
                }
                assert!(
                    (fd - jacobian_wheels(theta, &t, b)).abs().max() < 1e-6,
                    "F_Δ {t:?}"
                );
            }
        }
    }

    #[test]
    fn increment_composes_to_the_integrated_pose() {
        let b = 0.5;
        let pose = Pose2::new(3.0, 1.0, 2.0);
        for t in travels() {
            let a = integrate(&pose, &t, b);
            let c = pose.compose(&increment(&t, b));
            assert!((a.to_vector() - c.to_vector()).norm() < 1e-12);
            // Turning left makes the right wheel travel further.
            assert_eq!(t.dtheta(b) > 0.0, t.right > t.left);
        }
    }

    #[test]
    fn increment_covariance_compounds_like_the_world_frame_propagation() {
        // F_p Σ F_pᵀ + F_Δ Σ_Δ F_Δᵀ at heading θ equals SSC compounding of Σ with the
        // robot-frame Σ_u: the two forms of §9.3 are the same model.
        let noise = OdometryNoise {
            k_r: 2e-4,
            k_l: 1e-4,
            wheelbase_m: 0.45,
        };
        let pose = Pose2::new(0.5, -1.0, 0.9);
        let sigma = Matrix3::new(
            0.01, 0.001, 0.0005, 0.001, 0.02, -0.001, 0.0005, -0.001, 0.004,
        );
        for t in travels() {
            let (p1, c1) = noise.propagate(&pose, &sigma, &t);
            let inc = increment(&t, noise.wheelbase_m);
            let (p2, c2) = compound(&pose, &sigma, &inc, &noise.increment_covariance(&t));
            assert!((p1.to_vector() - p2.to_vector()).norm() < 1e-12);
            assert!((c1 - c2).abs().max() < 1e-12, "{c1} {c2}");
        }
    }

    #[test]
    fn increment_from_poses_recovers_the_wheel_travels() {
        let noise = OdometryNoise::default();
        let prev = Pose2::new(2.0, 3.0, -1.0);
        for t in travels() {
            let cur = integrate(&prev, &t, noise.wheelbase_m);
            let (inc, cov) = increment_from_poses(&prev, &cur, &noise);
            let back = noise.travel_of_increment(&inc);
            assert!((back.right - t.right).abs() < 1e-12 && (back.left - t.left).abs() < 1e-12);
            assert!((cov - noise.increment_covariance(&t)).abs().max() < 1e-18);
        }
        // Standing still: no noise.
        let (_, cov) = increment_from_poses(&prev, &prev, &noise);
        assert_eq!(cov, Matrix3::zeros());
    }

    #[test]
    fn increment_covariance_matches_monte_carlo() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let noise = OdometryNoise {
            k_r: 4e-4,
            k_l: 2e-4,
            wheelbase_m: 0.5,
        };
        let t = WheelTravel {
            right: 0.4,
            left: 0.25,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let nr = Normal::new(0.0, (noise.k_r * t.right).sqrt()).unwrap();
        let nl = Normal::new(0.0, (noise.k_l * t.left).sqrt()).unwrap();
        let n = 200_000;
        let mean = increment(&t, 0.5).to_vector();
        let mut c = Matrix3::zeros();
        for _ in 0..n {
            let s = WheelTravel {
                right: t.right + nr.sample(&mut rng),
                left: t.left + nl.sample(&mut rng),
            };
            let d: Vector3<f64> = increment(&s, 0.5).to_vector() - mean;
            c += d * d.transpose();
        }
        c /= n as f64;
        let m = noise.increment_covariance(&t);
        for i in 0..3 {
            let rel = (c[(i, i)] - m[(i, i)]).abs() / m[(i, i)];
            assert!(rel < 0.03, "axis {i}: {} vs {}", c[(i, i)], m[(i, i)]);
        }
    }

    #[test]
    fn systematic_errors_keep_the_mean_diameter() {
        let e = SystematicErrors {
            e_d: 1.02,
            e_b: 1.05,
        };
        assert!((e.c_r() / e.c_l() - 1.02).abs() < 1e-12);
        assert!((e.c_r() + e.c_l() - 2.0).abs() < 1e-12);
        let t = WheelTravel {
            right: 1.0,
            left: 0.8,
        };
        let back = e.corrected(&e.measured(&t));
        assert!((back.right - 1.0).abs() < 1e-15 && (back.left - 0.8).abs() < 1e-15);
        assert!(SystematicErrors { e_d: 0.0, e_b: 1.0 }.validate().is_err());
        assert!(OdometryNoise {
            wheelbase_m: f64::NAN,
            ..OdometryNoise::default()
        }
        .validate()
        .is_err());
    }
}
