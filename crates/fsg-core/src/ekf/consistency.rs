//! Consistency measures with SPmodel-specific errors (§12).
//!
//! The covariance is over local-frame perturbations, so the error is expressed in the same way:
//! robot `e_R = ⊖x̂_WR ⊕ x_WR^true`; segment `e_F = B_F(⊖x̂_WF ⊕ x_WF^true)` with the true line's
//! origin placed where it crosses the y-axis of x̂_WF (so the dropped `d_x` is zero).

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use super::map::StochasticMap;
use crate::chi2::chi2_quantile;
use crate::geometry::{wrap_angle, Pose2};

/// Robot error `e_R = ⊖x̂ ⊕ x_true` in the estimate's frame (m, m, rad).
pub fn robot_error(estimate: &Pose2, truth: &Pose2) -> Vector3<f64> {
    estimate.between(truth).to_vector()
}

/// Segment error `e_F = (y, φ)` of the true line (given by any frame `truth` on it with x along
/// it) relative to the estimate: `y` where the true line crosses the estimate's y-axis (m), and
/// `wrap(φ_true − φ̂)` (rad). A true line parallel to the estimate's y-axis gives infinities.
pub fn segment_error(estimate: &Pose2, truth: &Pose2) -> Vector2<f64> {
    let rel = estimate.between(truth);
    let t = rel.phi.tan();
    Vector2::new(rel.y - rel.x * t, wrap_angle(rel.phi))
}

/// `eᵀ P⁻¹ e` for a 3-vector; `None` when `p` is singular.
pub fn nees3(e: &Vector3<f64>, p: &Matrix3<f64>) -> Option<f64> {
    p.cholesky().map(|c| e.dot(&c.solve(e)))
}

/// `eᵀ P⁻¹ e` for a 2-vector; `None` when `p` is singular.
pub fn nees2(e: &Vector2<f64>, p: &Matrix2<f64>) -> Option<f64> {
    p.cholesky().map(|c| e.dot(&c.solve(e)))
}

/// Robot NEES of `map` against the true robot location (3 dof).
pub fn robot_nees(map: &StochasticMap, truth: &Pose2) -> Option<f64> {
    nees3(&robot_error(&map.robot(), truth), &map.robot_covariance())
}

/// NEES of feature `j` of `map` against a frame `truth` on the true line (2 dof).
pub fn feature_nees(map: &StochasticMap, j: usize, truth: &Pose2) -> Option<f64> {
    nees2(
        &segment_error(&map.feature(j).location, truth),
        &map.feature_covariance(j),
    )
}

/// Two-sided acceptance interval of the mean of `runs` NEES values of `dof` degrees of freedom:
/// `[χ²_{N·d}((1−p)/2)/N, χ²_{N·d}((1+p)/2)/N]` (§12). For a time average of one run's NIS use
/// `runs` = number of steps and `dof` = the per-step dof.
pub fn mean_nees_interval(runs: usize, dof: usize, p: f64) -> (f64, f64) {
    let nd = (runs * dof) as u32;
    let n = runs as f64;
    (
        chi2_quantile(0.5 * (1.0 - p), nd) / n,
        chi2_quantile(0.5 * (1.0 + p), nd) / n,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_error_is_the_perturbation() {
        // A truth built as x̂ ⊕ (dx, p_y, p_φ) for any dx gives back (p_y', p_φ) with the origin
        // moved to the crossing: p_y' = p_y − dx tan p_φ.
        let est = Pose2::new(2.0, -1.0, 2.5);
        for (dx, py, pphi) in [(0.0, 0.1, 0.02), (3.0, -0.05, -0.01), (-2.0, 0.0, 0.3)] {
            let truth = est.compose(&Pose2::new(dx, py, pphi));
            let e = segment_error(&est, &truth);
            let expect = py - dx * f64::tan(pphi);
            assert!((e[0] - expect).abs() < 1e-12, "{e} {expect}");
            assert!((e[1] - pphi).abs() < 1e-12);
            // Moving the truth frame along its own line does not change the error.
            let e2 = segment_error(&est, &truth.compose(&Pose2::new(1.7, 0.0, 0.0)));
            assert!((e2 - e).norm() < 1e-12);
        }
    }

    #[test]
    fn interval_matches_the_table() {
        let (lo, hi) = mean_nees_interval(50, 3, 0.95);
        assert!((lo - 2.360).abs() < 2e-3 && (hi - 3.716).abs() < 2e-3);
        let (lo, hi) = mean_nees_interval(10, 2, 0.95);
        assert!((lo - 0.959).abs() < 2e-3 && (hi - 3.417).abs() < 2e-3);
    }
}
