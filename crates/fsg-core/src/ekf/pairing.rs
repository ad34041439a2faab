//! The SPmodel pairing equation of an observed segment E with a map segment F (§10.4), the
//! overlap test of their extents, and the new-feature Jacobian (§10.7).
//!
//! With `x_FE = ⊖x_WF ⊕ x_WR ⊕ x_RE` the implicit measurement is `f = B x_FE = 0`,
//! `B = [[0,1,0],[0,0,1]]`: E's origin lies on F's line and both have the same direction.
//! Linearised about the estimates, `f ≈ h + H_R d_R + H_F p_F + G p_E`.

use nalgebra::{Matrix2, Matrix2x3, Vector2};

use crate::geometry::{rot3, spmodel_jacobian, Pose2};

/// One linearised pairing `f ≈ h + H_R d_R + H_F p_F + G p_E` (§10.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pairing {
    /// `h = B x̂_FE = (y_FE, φ_FE)` (m, rad; the angle wrapped into (−π, π]).
    pub h: Vector2<f64>,
    /// `H_R = B R3(φ̂_FE) J(x̂_ER)`, Jacobian with respect to the robot perturbation `d_R`
    /// (rows m, rad; columns m, m, rad).
    pub h_r: Matrix2x3<f64>,
    /// `H_F = −B R3(φ̂_FE) J(x̂_EF) Bᵀ`, Jacobian with respect to the map segment's `p_F = (d_y, d_φ)`.
    pub h_f: Matrix2<f64>,
    /// `G = B R3(φ̂_FE) Bᵀ`, Jacobian with respect to the observed segment's `p_E = (d_y, d_φ)`.
    pub g: Matrix2<f64>,
    /// `x̂_FE`, the observed segment's frame seen from the map segment's frame (m, rad).
    pub x_fe: Pose2,
}

/// Rows y and φ of a 3×3 matrix (`B M`).
#[inline]
fn rows_b(m: &nalgebra::Matrix3<f64>) -> Matrix2x3<f64> {
    m.fixed_view::<2, 3>(1, 0).into_owned()
}

/// Rows and columns y and φ of a 3×3 matrix (`B M Bᵀ`).
#[inline]
fn rows_cols_b(m: &nalgebra::Matrix3<f64>) -> Matrix2<f64> {
    m.fixed_view::<2, 2>(1, 1).into_owned()
}

/// The pairing of an observation `x_re` (robot frame) with a map segment `x_wf`, the robot being
/// at `x_wr` (§10.4, verified against finite differences in the tests, §13 check 4).
pub fn pairing(x_wr: &Pose2, x_wf: &Pose2, x_re: &Pose2) -> Pairing {
    let x_fe = x_wf.inverse().compose(x_wr).compose(x_re);
    let j_r = rot3(x_fe.phi);
    let h_r = rows_b(&(j_r * spmodel_jacobian(&x_re.inverse())));
    let h_f = -rows_cols_b(&(j_r * spmodel_jacobian(&x_fe.inverse())));
    let g = rows_cols_b(&j_r);
    Pairing {
        h: Vector2::new(x_fe.y, x_fe.phi),
        h_r,
        h_f,
        g,
        x_fe,
    }
}

/// The abscissae on F's x-axis of the observed endpoints `s_e_min`, `s_e_max` (on E's x-axis),
/// sorted: the x-component of `x_FE ⊕ (s, 0, 0)` (§10.8, step 1) (m).
#[inline]
pub fn endpoints_in_feature(x_fe: &Pose2, s_e_min: f64, s_e_max: f64) -> (f64, f64) {
    let c = x_fe.phi.cos();
    let a = x_fe.x + s_e_min * c;
    let b = x_fe.x + s_e_max * c;
    if a <= b {
        (a, b)
    } else {
        (b, a)
    }
}

/// True when the interval `[a, b]` overlaps the extent `[s_min − τ, s_max + τ]` (§10.4) (m).
#[inline]
pub fn extents_overlap(a: f64, b: f64, s_min: f64, s_max: f64, tolerance: f64) -> bool {
    b >= s_min - tolerance && a <= s_max + tolerance
}

/// The new-feature Jacobian `A = B_E J(x̂_ER)` with `p_WE = A d_R + p_E` (§10.7, §13 check 6).
#[inline]
pub fn new_feature_jacobian(x_re: &Pose2) -> Matrix2x3<f64> {
    rows_b(&spmodel_jacobian(&x_re.inverse()))
}

/// The exact centering Jacobian of a segment, `∂p'/∂p = B R3(−p̂_φ) Bᵀ = diag(cos p̂_φ, 1)`
/// (§10.6, §13 check 5).
#[inline]
pub fn segment_centering_jacobian(p_phi: f64) -> Matrix2<f64> {
    Matrix2::new(p_phi.cos(), 0.0, 0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::wrap_angle;
    use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

    const STEP: f64 = 1e-7;

    /// Central differences of `f: R^N → R^M`, the last output component being an angle.
    fn numeric<const N: usize, const M: usize>(
        f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
        angle_row: Option<usize>,
    ) -> SMatrix<f64, M, N> {
        let mut j = SMatrix::<f64, M, N>::zeros();
        for k in 0..N {
            let mut p = SVector::<f64, N>::zeros();
            let mut m = SVector::<f64, N>::zeros();
            p[k] = STEP;
            m[k] = -STEP;
            let mut d = f(&p) - f(&m);
            if let Some(r) = angle_row {
                d[r] = wrap_angle(d[r]);
            }
            j.set_column(k, &(d / (2.0 * STEP)));
        }
        j
    }

    fn seg(p: &Vector2<f64>) -> Pose2 {
        Pose2::new(0.0, p[0], p[1])
    }

    fn cases() -> [(Pose2, Pose2, Pose2); 4] {
        [
            (
                Pose2::new(1.0, 2.0, 0.3),
                Pose2::new(2.5, 4.0, 0.5),
                Pose2::new(1.2, 1.9, 0.2),
            ),
            (
                Pose2::new(-3.0, 0.1, -2.9),
                Pose2::new(-1.0, -2.0, 1.9),
                Pose2::new(0.4, 2.4, -1.6),
            ),
            (
                Pose2::new(0.0, 0.0, 0.0),
                Pose2::new(3.0, 1.0, 3.1),
                Pose2::new(3.0, 1.0, 3.0),
            ),
            (
                Pose2::new(5.0, -4.0, 3.1),
                Pose2::new(5.5, -6.0, -0.1),
                Pose2::new(1.9, 0.6, 3.0),
            ),
        ]
    }

    #[test]
    fn pairing_jacobians_match_finite_differences() {
        // §13 check 4: f(p_F, d_R, p_E) = B (⊖(x̂_WF ⊕ Bᵀp_F) ⊕ (x̂_WR ⊕ d_R) ⊕ (x̂_RE ⊕ Bᵀp_E)).
        for (wr, wf, re) in cases() {
            let pr = pairing(&wr, &wf, &re);
            let f = |pf: &Vector2<f64>, dr: &Vector3<f64>, pe: &Vector2<f64>| {
                let x = wf
                    .compose(&seg(pf))
                    .inverse()
                    .compose(&wr.compose(&Pose2::from_vector(dr)))
                    .compose(&re.compose(&seg(pe)));
                Vector2::new(x.y, x.phi)
            };
            let z2 = Vector2::zeros();
            let z3 = Vector3::zeros();
            let nf = numeric(|p: &Vector2<f64>| f(p, &z3, &z2), Some(1));
            let nr = numeric(|d: &Vector3<f64>| f(&z2, d, &z2), Some(1));
            let ng = numeric(|p: &Vector2<f64>| f(&z2, &z3, p), Some(1));
            assert!((nf - pr.h_f).abs().max() < 1e-6, "H_F {nf} vs {}", pr.h_f);
            assert!((nr - pr.h_r).abs().max() < 1e-6, "H_R {nr} vs {}", pr.h_r);
            assert!((ng - pr.g).abs().max() < 1e-6, "G {ng} vs {}", pr.g);
            let h0 = f(&z2, &z3, &z2);
            assert!((h0 - pr.h).abs().max() < 1e-12);
        }
    }

    #[test]
    fn new_feature_jacobian_matches_finite_differences() {
        // §13 check 6: p_WE(d_R, p_E) = B(⊖x̂_WE ⊕ x̂_WR ⊕ d_R ⊕ x̂_RE ⊕ Bᵀp_E) has Jacobian [A, I].
        for (wr, _, re) in cases() {
            let we = wr.compose(&re);
            let f = |dr: &Vector3<f64>, pe: &Vector2<f64>| {
                let x = we
                    .inverse()
                    .compose(&wr.compose(&Pose2::from_vector(dr)))
                    .compose(&re.compose(&seg(pe)));
                Vector2::new(x.y, x.phi)
            };
            let nr = numeric(|d: &Vector3<f64>| f(d, &Vector2::zeros()), Some(1));
            let ne = numeric(|p: &Vector2<f64>| f(&Vector3::zeros(), p), Some(1));
            assert!((nr - new_feature_jacobian(&re)).abs().max() < 1e-6);
            assert!((ne - Matrix2::identity()).abs().max() < 1e-6);
        }
    }

    #[test]
    fn centering_jacobians_match_finite_differences() {
        // §13 check 5: p' = B[⊖(Bᵀp̂) ⊕ Bᵀp], and the robot's d' = ⊖d̂ ⊕ d.
        for p_hat in [
            Vector2::new(0.1, 0.2),
            Vector2::new(-0.3, -0.05),
            Vector2::new(0.0, 1.0),
        ] {
            let n = numeric(
                |dp: &Vector2<f64>| {
                    let x = seg(&p_hat).inverse().compose(&seg(&(p_hat + dp)));
                    Vector2::new(x.y, x.phi)
                },
                Some(1),
            );
            assert!((n - segment_centering_jacobian(p_hat[1])).abs().max() < 1e-6);
        }
        let d_hat = Pose2::new(0.2, -0.1, 0.4);
        let n = numeric(
            |dd: &Vector3<f64>| {
                d_hat
                    .inverse()
                    .compose(&Pose2::from_vector(&(d_hat.to_vector() + dd)))
                    .to_vector()
            },
            Some(2),
        );
        // To first order at d = d̂ the map d ↦ ⊖d̂ ⊕ d is J2⊕(⊖d̂, ·) = R3(−d̂_φ).
        let expect: Matrix3<f64> = rot3(-d_hat.phi);
        assert!((n - expect).abs().max() < 1e-6, "{n} vs {expect}");
    }

    #[test]
    fn overlap_and_endpoints() {
        let x_fe = Pose2::new(2.0, 0.01, 0.0);
        let (a, b) = endpoints_in_feature(&x_fe, -0.5, 0.5);
        assert!((a - 1.5).abs() < 1e-12 && (b - 2.5).abs() < 1e-12);
        assert!(extents_overlap(a, b, 0.0, 1.0, 0.6));
        assert!(!extents_overlap(a, b, 0.0, 1.0, 0.4));
        assert!(!extents_overlap(a, b, 3.0, 4.0, 0.4));
        assert!(extents_overlap(a, b, 2.0, 2.1, 0.0));
        // An anti-parallel E maps its endpoints in reverse order; they are sorted.
        let (a, b) = endpoints_in_feature(&Pose2::new(2.0, 0.0, 3.1), -0.5, 0.5);
        assert!(a < b);
    }
}
