//! SE(2) machinery: composition, inversion, their Jacobians, covariance compounding
//! (Smith, Self and Cheeseman 1990) and the SPmodel differential form (Tardós 1992).
//!
//! References are to `docs/algorithms.md` of the shared reference material, §3.
//! A location is `x = (x, y, φ)` in metres and radians; `x_AB` is frame B seen from frame A.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use std::f64::consts::PI;

/// Wraps an angle into (−π, π] (rad).
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let mut w = a.rem_euclid(2.0 * PI); // [0, 2π)
    if w > PI {
        w -= 2.0 * PI;
    }
    w
}

/// 2-D rotation matrix `R(φ)`.
#[inline]
pub fn rot2(phi: f64) -> Matrix2<f64> {
    let (s, c) = phi.sin_cos();
    Matrix2::new(c, -s, s, c)
}

/// `R3(φ) = blockdiag(R(φ), 1)`.
#[inline]
pub fn rot3(phi: f64) -> Matrix3<f64> {
    let (s, c) = phi.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// A rigid location in the plane: translation in metres, orientation in radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct Pose2 {
    /// x coordinate (m).
    pub x: f64,
    /// y coordinate (m).
    pub y: f64,
    /// Orientation (rad), kept in (−π, π].
    pub phi: f64,
}

impl Pose2 {
    /// The identity location.
    pub const IDENTITY: Pose2 = Pose2 {
        x: 0.0,
        y: 0.0,
        phi: 0.0,
    };

    /// A location with its angle wrapped into (−π, π].
    #[inline]
    pub fn new(x: f64, y: f64, phi: f64) -> Self {
        Pose2 {
            x,
            y,
            phi: wrap_angle(phi),
        }
    }

    /// From a vector `(x, y, φ)`.
    #[inline]
    pub fn from_vector(v: &Vector3<f64>) -> Self {
        Pose2::new(v[0], v[1], v[2])
    }

    /// As a vector `(x, y, φ)`.
    #[inline]
    pub fn to_vector(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, self.phi)
    }

    /// The translation part (m).
    #[inline]
    pub fn translation(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }

    /// Composition `x_ik = x_ij ⊕ x_jk` (§3.1).
    #[inline]
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let (s, c) = self.phi.sin_cos();
        Pose2::new(
            self.x + other.x * c - other.y * s,
            self.y + other.x * s + other.y * c,
            self.phi + other.phi,
        )
    }

    /// Inversion `⊖x_ij` (§3.1).
    #[inline]
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.phi.sin_cos();
        Pose2::new(-self.x * c - self.y * s, self.x * s - self.y * c, -self.phi)
    }

    /// `⊖self ⊕ other`: the location of `other` seen from `self`.
    #[inline]
    pub fn between(&self, other: &Pose2) -> Pose2 {
        self.inverse().compose(other)
    }

    /// Maps a point given in this frame into the parent frame.
    #[inline]
    pub fn transform_point(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (s, c) = self.phi.sin_cos();
        Vector2::new(self.x + p.x * c - p.y * s, self.y + p.x * s + p.y * c)
    }

    /// Maps a point given in the parent frame into this frame.
    #[inline]
    pub fn inverse_transform_point(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (s, c) = self.phi.sin_cos();
        let dx = p.x - self.x;
        let dy = p.y - self.y;
        Vector2::new(dx * c + dy * s, -dx * s + dy * c)
    }

    /// True when every component is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.phi.is_finite()
    }
}

/// `J1⊕(x_ij, x_jk) = ∂(x_ij ⊕ x_jk)/∂x_ij` (§3.1).
#[inline]
pub fn j1_compose(a: &Pose2, b: &Pose2) -> Matrix3<f64> {
    let ik = a.compose(b);
    Matrix3::new(1.0, 0.0, -(ik.y - a.y), 0.0, 1.0, ik.x - a.x, 0.0, 0.0, 1.0)
}

/// `J2⊕(x_ij, x_jk) = ∂(x_ij ⊕ x_jk)/∂x_jk = R3(φ_ij)` (§3.1).
#[inline]
pub fn j2_compose(a: &Pose2, _b: &Pose2) -> Matrix3<f64> {
    rot3(a.phi)
}

/// `J⊖(x_ij) = ∂(⊖x_ij)/∂x_ij` (§3.1).
#[inline]
pub fn j_inverse(a: &Pose2) -> Matrix3<f64> {
    let (s, c) = a.phi.sin_cos();
    let ji = a.inverse();
    Matrix3::new(-c, -s, ji.y, s, -c, -ji.x, 0.0, 0.0, -1.0)
}

/// First-order covariance of `a ⊕ b` for independent `a` and `b`, with additive (parent-frame)
/// covariances (§3.1, §9.4).
pub fn compound(
    a: &Pose2,
    ca: &Matrix3<f64>,
    b: &Pose2,
    cb: &Matrix3<f64>,
) -> (Pose2, Matrix3<f64>) {
    let j1 = j1_compose(a, b);
    let j2 = j2_compose(a, b);
    (
        a.compose(b),
        j1 * ca * j1.transpose() + j2 * cb * j2.transpose(),
    )
}

/// Additive covariance of `⊖a` (§3.1).
pub fn inverse_covariance(a: &Pose2, ca: &Matrix3<f64>) -> Matrix3<f64> {
    let j = j_inverse(a);
    j * ca * j.transpose()
}

/// The SPmodel Jacobian `J(x_AB)`: moves a differential location from frame B to frame A,
/// `d_A = J(x_AB) d_B` (§3.2).
#[inline]
pub fn spmodel_jacobian(x_ab: &Pose2) -> Matrix3<f64> {
    let (s, c) = x_ab.phi.sin_cos();
    Matrix3::new(c, -s, x_ab.y, s, c, -x_ab.x, 0.0, 0.0, 1.0)
}

/// An additive covariance Σ of a location with orientation `phi` as an SPmodel differential
/// covariance: `C_d = R3(−φ) Σ R3(−φ)ᵀ` (§3.2).
#[inline]
pub fn additive_to_differential(phi: f64, sigma: &Matrix3<f64>) -> Matrix3<f64> {
    let r = rot3(-phi);
    r * sigma * r.transpose()
}

/// An SPmodel differential covariance of a location with orientation `phi` as an additive one
/// in the parent frame: `Σ = R3(φ) C_d R3(φ)ᵀ` (§3.2).
#[inline]
pub fn differential_to_additive(phi: f64, c_d: &Matrix3<f64>) -> Matrix3<f64> {
    let r = rot3(phi);
    r * c_d * r.transpose()
}

/// SPmodel compounding of a chain of increments (§9.4): given `x_0,k−1` with differential
/// covariance `c_prev` and the increment `x_k−1,k` with differential covariance `q`, returns
/// `x_0k` and `C_0k = J(⊖x_k−1,k) C_0,k−1 J(⊖x_k−1,k)ᵀ + Q`.
pub fn compound_differential(
    x_prev: &Pose2,
    c_prev: &Matrix3<f64>,
    step: &Pose2,
    q: &Matrix3<f64>,
) -> (Pose2, Matrix3<f64>) {
    let f = spmodel_jacobian(&step.inverse());
    (x_prev.compose(step), f * c_prev * f.transpose() + q)
}

/// Symmetrises a covariance in place: `(C + Cᵀ)/2`. Guards against round-off drift.
#[inline]
pub fn symmetrize3(c: &mut Matrix3<f64>) {
    let t = c.transpose();
    *c = (*c + t) * 0.5;
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 1e-7;

    fn numeric<F: Fn(&Vector3<f64>) -> Vector3<f64>>(f: F, at: &Vector3<f64>) -> Matrix3<f64> {
        let mut j = Matrix3::zeros();
        for k in 0..3 {
            let mut p = *at;
            let mut m = *at;
            p[k] += H;
            m[k] -= H;
            let d = f(&p) - f(&m);
            let mut col = d / (2.0 * H);
            col[2] = wrap_angle(d[2]) / (2.0 * H);
            j.set_column(k, &col);
        }
        j
    }

    fn samples() -> [(Pose2, Pose2); 4] {
        [
            (Pose2::new(1.0, 2.0, 0.3), Pose2::new(-0.5, 0.7, 1.2)),
            (Pose2::new(-3.0, 0.1, -2.9), Pose2::new(2.0, -1.0, 3.0)),
            (Pose2::new(0.0, 0.0, 0.0), Pose2::new(0.4, 0.0, 0.0)),
            (Pose2::new(5.0, -4.0, 3.1), Pose2::new(0.1, 0.2, -3.1)),
        ]
    }

    #[test]
    fn wrap_is_in_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(7.0) - (7.0 - 2.0 * PI)).abs() < 1e-12);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn inverse_composes_to_identity() {
        for (a, b) in samples() {
            let i = a.compose(&a.inverse());
            assert!(i.x.abs() < 1e-12 && i.y.abs() < 1e-12 && i.phi.abs() < 1e-12);
            let back = a.compose(&b).compose(&b.inverse());
            assert!((back.to_vector() - a.to_vector()).norm() < 1e-12);
            let p = Vector2::new(0.3, -1.7);
            let q = a.inverse_transform_point(&a.transform_point(&p));
            assert!((p - q).norm() < 1e-12);
        }
    }

    #[test]
    fn composition_jacobians_match_finite_differences() {
        for (a, b) in samples() {
            let n1 = numeric(|v| a_compose(&Pose2::from_vector(v), &b), &a.to_vector());
            let n2 = numeric(|v| a_compose(&a, &Pose2::from_vector(v)), &b.to_vector());
            assert!(
                (n1 - j1_compose(&a, &b)).abs().max() < 1e-6,
                "J1 {a:?} {b:?}"
            );
            assert!(
                (n2 - j2_compose(&a, &b)).abs().max() < 1e-6,
                "J2 {a:?} {b:?}"
            );
            let ni = numeric(
                |v| Pose2::from_vector(v).inverse().to_vector(),
                &a.to_vector(),
            );
            assert!((ni - j_inverse(&a)).abs().max() < 1e-6, "J⊖ {a:?}");
        }
    }

    fn a_compose(a: &Pose2, b: &Pose2) -> Vector3<f64> {
        a.compose(b).to_vector()
    }

    #[test]
    fn spmodel_jacobian_moves_differentials() {
        // J(⊖x_AB) is the Jacobian of ⊖x_AB ⊕ d ⊕ x_AB at d = 0 (§13 check 2).
        for (a, _) in samples() {
            let n = numeric(
                |d| {
                    a.inverse()
                        .compose(&Pose2::from_vector(d))
                        .compose(&a)
                        .to_vector()
                },
                &Vector3::zeros(),
            );
            assert!((n - spmodel_jacobian(&a.inverse())).abs().max() < 1e-6);
        }
    }

    #[test]
    fn differential_is_rotated_additive_to_first_order() {
        // x̂ ⊕ d ≈ x̂ + R3(φ̂) d (§13 check 3).
        for (a, _) in samples() {
            let n = numeric(
                |d| a.compose(&Pose2::from_vector(d)).to_vector(),
                &Vector3::zeros(),
            );
            assert!((n - rot3(a.phi)).abs().max() < 1e-6);
            let sigma = Matrix3::new(0.04, 0.01, 0.002, 0.01, 0.09, -0.003, 0.002, -0.003, 0.01);
            let back = differential_to_additive(a.phi, &additive_to_differential(a.phi, &sigma));
            assert!((back - sigma).abs().max() < 1e-15);
        }
    }

    #[test]
    fn differential_compounding_matches_additive_compounding() {
        let (a, b) = samples()[0];
        let ca = Matrix3::new(0.01, 0.002, 0.001, 0.002, 0.02, 0.0, 0.001, 0.0, 0.003);
        let cb = Matrix3::new(0.005, 0.0, 0.0, 0.0, 0.004, 0.001, 0.0, 0.001, 0.002);
        let (ab, cab) = compound(&a, &ca, &b, &cb);
        // b's additive covariance is in frame a; its differential lives in frame b.
        let (ab2, dab) = compound_differential(
            &a,
            &additive_to_differential(a.phi, &ca),
            &b,
            &additive_to_differential(b.phi, &cb),
        );
        assert_eq!(ab, ab2);
        let back = differential_to_additive(ab.phi, &dab);
        assert!((back - cab).abs().max() < 1e-12, "{back} vs {cab}");
    }
}
