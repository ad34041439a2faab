//! Local surface models of the reference cloud and the Gauss–Newton refinement of a loop match.
//!
//! Every reference point gets a local model from its neighbours within `normal_radius_m`
//! (principal axes of their scatter): on a line-like neighbourhood the residual of a query point
//! is its distance along the line's normal `n` to the neighbourhood's centroid `c`
//! (`W = n nᵀ`, point-to-line, as §8.4's limit of an infinite tangent variance). Other
//! neighbourhoods (corners, pillars, isolated points) get no model.
//!
//! The unknown is the differential location `d` of the query frame (SPmodel, §3.2):
//! `x = x̂ ⊕ d`. A query point `p` maps to `x̂ ⊕ d ⊕ p ≈ x̂ p + R(φ̂)[I | J p] d` with
//! `J p = (−p_y, p_x)`, so the residual Jacobian is `H_i = R(φ̂) [I₂ | J p_i]` (2×3).

use nalgebra::{Matrix2, Matrix2x3, Matrix3, SymmetricEigen, Vector2, Vector3};

use crate::geometry::{j2_compose, rot2, symmetrize3, Pose2};

use super::*;

/// Neighbourhoods whose smaller principal variance is below this fraction of the larger one are
/// line-like. A straight wall over ±0.15 m (variance 7.5e-3 m² along it) has a ratio of 0.002
/// with σ = 4 mm across it, 0.013 with 1 cm (several scans of a distorted map); a right-angle
/// corner 0.3–1, and a wall end with a few points of the next wall in between. 0.03 keeps the
/// distorted walls; 0.1 let corner-tilted normals through, whose along-wall information biased
/// the matches (NEES ×1.5 on the calibration scenes).
pub(crate) const LINE_RATIO: f64 = 0.03;

/// Fewest neighbours (the point included) for a line model; fewer give no model.
pub(crate) const MIN_LINE_NEIGHBOURS: u32 = 4;

/// `H_i = R(φ) [I₂ | J p]` of a query point `p` (query frame) for the pose angle `phi`.
#[inline]
pub(crate) fn point_jacobian(phi: f64, p: &Vector2<f64>) -> Matrix2x3<f64> {
    let r = rot2(phi);
    let jp = r * Vector2::new(-p.y, p.x);
    Matrix2x3::new(r[(0, 0)], r[(0, 1)], jp.x, r[(1, 0)], r[(1, 1)], jp.y)
}

/// The surface model of a neighbourhood with centroid `mean` and scatter `s`, or `None` when it
/// is not line-like: `(centroid, n nᵀ)`.
pub(crate) fn line_model(
    mean: &Vector2<f64>,
    s: &Matrix2<f64>,
) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    let e = SymmetricEigen::new(*s);
    let (lo, hi) = if e.eigenvalues[0] <= e.eigenvalues[1] {
        (0, 1)
    } else {
        (1, 0)
    };
    let (l_lo, l_hi) = (e.eigenvalues[lo], e.eigenvalues[hi]);
    if l_hi.is_nan() || l_hi <= 0.0 || l_lo > LINE_RATIO * l_hi {
        return None;
    }
    let n: Vector2<f64> = e.eigenvectors.column(lo).into_owned();
    // Sign-free: n nᵀ does not depend on the eigenvector's sign (deterministic anyway).
    Some((*mean, n * n.transpose()))
}

/// Accumulated normal equations of one pass.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Normal {
    /// `Σ H_iᵀ W_i H_i`.
    pub h: Matrix3<f64>,
    /// `Σ H_iᵀ W_i e_i`.
    pub g: Vector3<f64>,
    /// `Σ e_iᵀ W_i e_i` (m²).
    pub cost: f64,
    /// Number of scalar residuals (rank of `W_i` summed).
    pub dof: usize,
    /// Paired query points.
    pub pairs: usize,
    /// `Σ |p_i|²` of the paired query points (m²), for the scale of the rotation.
    pub r2: f64,
}

impl Normal {
    pub(crate) fn zero() -> Normal {
        Normal {
            h: Matrix3::zeros(),
            g: Vector3::zeros(),
            cost: 0.0,
            dof: 0,
            pairs: 0,
            r2: 0.0,
        }
    }

    /// Adds the pair of query point `p` (query frame) mapped by `x` to `x p`, against a model
    /// `(anchor, w, rank)`.
    #[inline]
    pub(crate) fn add(
        &mut self,
        x: &Pose2,
        p: &Vector2<f64>,
        anchor: &Vector2<f64>,
        w: &Matrix2<f64>,
        rank: usize,
    ) {
        let e = x.transform_point(p) - anchor;
        let hj = point_jacobian(x.phi, p);
        let wh = w * hj;
        self.h += hj.transpose() * wh;
        self.g += wh.transpose() * e;
        self.cost += (e.transpose() * w * e)[0];
        self.dof += rank;
        self.pairs += 1;
        self.r2 += p.norm_squared();
    }

    /// The information and gradient without their unobservable directions: in the scaled
    /// coordinates `(x, y, ρφ)` (`ρ` the RMS range of the paired points, so all three are in
    /// metres), eigen-directions of `h` with an eigenvalue below `ratio` times the largest carry
    /// no information (Zhang, Kaess and Singh, ICRA 2016: their apparent information comes from
    /// the noise of the estimated normals, not from the scene). Returns the cleaned `(h, g)` and
    /// the number of directions removed, and the projection `P` with `g_clean = P g` (for the
    /// gradients of parts of the pairs).
    pub(crate) fn observable(
        &self,
        ratio: f64,
    ) -> (Matrix3<f64>, Vector3<f64>, usize, Matrix3<f64>) {
        let rho = (self.r2 / self.pairs.max(1) as f64).sqrt().max(1e-3);
        let s = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1.0 / rho));
        let si = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, rho));
        let hs = s * self.h * s;
        let e = SymmetricEigen::new(hs);
        let max = e.eigenvalues.max();
        let mut keep = Vector3::zeros();
        let mut removed = 0;
        for k in 0..3 {
            if e.eigenvalues[k] >= ratio * max && max > 0.0 {
                keep[k] = 1.0;
            } else {
                removed += 1;
            }
        }
        if removed == 0 {
            return (self.h, self.g, 0, Matrix3::identity());
        }
        let v = e.eigenvectors;
        let lam = Matrix3::from_diagonal(&e.eigenvalues.component_mul(&keep));
        let proj = v * Matrix3::from_diagonal(&keep) * v.transpose();
        let pg = si * proj * s;
        (si * v * lam * v.transpose() * si, pg * self.g, removed, pg)
    }
}

impl LoopMatcher {
    /// Normal equations of the pairs at `x`: pairs within `correspondence_m` of their nearest
    /// reference point whose residual `√(eᵀWe)` is at most [`RESIDUAL_GATE`]` × s` (`s` the
    /// residual σ of the previous pass): query points on surfaces the reference never saw pair
    /// with whatever lies near, and must not pull the estimate.
    pub(super) fn normal(&self, query: &[Vector2<f64>], x: &Pose2, s: f64) -> Normal {
        let mut acc = Normal::zero();
        for p in query {
            if let Some(k) = self.pair(x, p, s) {
                let rank = self.ref_rank[k] as usize;
                acc.add(x, p, &self.ref_anchor[k], &self.ref_w[k], rank);
            }
        }
        acc
    }

    /// The reference model paired with query point `p` at `x` (see [`Self::normal`]).
    #[inline]
    pub(super) fn pair(&self, x: &Pose2, p: &Vector2<f64>, s: f64) -> Option<usize> {
        let gate2 = self.config.correspondence_m * self.config.correspondence_m;
        let w = x.transform_point(p);
        let k = self.field.nearest_at(&w)?;
        if self.ref_rank[k] == 0 || (w - self.ref_points[k]).norm_squared() > gate2 {
            return None;
        }
        let e = w - self.ref_anchor[k];
        ((e.transpose() * self.ref_w[k] * e)[0] <= (RESIDUAL_GATE * s).max(GATE_FLOOR).powi(2))
            .then_some(k)
    }

    /// Information of the window term at `x` (in the differential coordinates of `x`), and its
    /// gradient: `v = ⊖x₀ ⊕ x` for the search's optimum `x₀`, `∂v/∂d = J2⊕(v, 0) = R3(φ_v)`.
    pub(super) fn prior(&self, x0: &Pose2, x: &Pose2) -> (Matrix3<f64>, Vector3<f64>) {
        let v = x0.between(x);
        let j = j2_compose(&v, &Pose2::IDENTITY);
        let a2 = (self.run_xy_m.max(self.config.resolution_m)).powi(2) / 3.0;
        let b2 = (self.run_phi_rad.max(1e-3)).powi(2) / 3.0;
        let lambda = Matrix3::from_diagonal(&Vector3::new(1.0 / a2, 1.0 / a2, 1.0 / b2));
        (
            j.transpose() * lambda * j,
            j.transpose() * lambda * v.to_vector(),
        )
    }

    /// Gauss–Newton from `start`: the pose, its differential covariance, the residual σ, the
    /// iterations, the unobservable directions and the pairs' RMS range (m), or `None` without
    /// enough pairs.
    #[allow(clippy::type_complexity)]
    pub(super) fn refine(
        &self,
        query: &[Vector2<f64>],
        start: &Pose2,
    ) -> Option<(Pose2, Matrix3<f64>, f64, usize, usize, f64)> {
        let mut x = *start;
        let mut iterations = 0;
        // The first pass admits every pair within the association gate.
        let mut s = self.config.correspondence_m;
        for it in 0..self.config.max_iterations {
            let acc = self.normal(query, &x, s);
            if acc.dof <= 3 {
                return None;
            }
            // A 3σ-truncated Gaussian underestimates σ by 1.4 %: no correction.
            let s2 = (acc.cost / (acc.dof - 3) as f64).max(SIGMA_FLOOR_M * SIGMA_FLOOR_M);
            let (hp, gp) = self.prior(start, &x);
            let (h, g, _, _) = acc.observable(self.config.degeneracy_ratio);
            let hi = (h / s2 + hp).try_inverse()?;
            let d = -(hi * (g / s2 + gp));
            iterations = it + 1;
            x = x.compose(&Pose2::from_vector(&d));
            let s_new = s2.sqrt();
            let settled = (s_new - s).abs() < 0.01 * s;
            s = s_new;
            if settled && d.x.abs() < 1e-7 && d.y.abs() < 1e-7 && d.z.abs() < 1e-8 {
                break;
            }
        }
        // The covariance at the final pose, from one more pass.
        let acc = self.normal(query, &x, s);
        if acc.dof <= 3 {
            return None;
        }
        let s2 = (acc.cost / (acc.dof - 3) as f64).max(SIGMA_FLOOR_M * SIGMA_FLOOR_M);
        let (hp, _) = self.prior(start, &x);
        let (h, _, degenerate, _) = acc.observable(self.config.degeneracy_ratio);
        // The data's information deflated by the measured optimism of the independent-pairs
        // model; the window term as modelled; the local maps' own distortion added.
        let kappa = self.config.covariance_inflation;
        let mut cov = (h / (kappa * s2) + hp).try_inverse()?;
        let (sm, sr) = (self.config.map_sigma_m, self.config.map_sigma_rad);
        cov += Matrix3::from_diagonal(&Vector3::new(sm * sm, sm * sm, sr * sr)) * 2.0;
        // Residuals wider than the points' own noise reveal distorted maps: the excess
        // variance, as a displacement of the query map as a whole (one independent part per
        // map: conservative) and as a rotation at the pairs' RMS range.
        let excess = (s2 - self.config.point_sigma_m.powi(2)).max(0.0);
        let rho2 = (acc.r2 / acc.pairs.max(1) as f64).max(1e-6);
        cov += Matrix3::from_diagonal(&Vector3::new(excess, excess, excess / rho2));
        symmetrize3(&mut cov);
        Some((x, cov, s2.sqrt(), iterations, degenerate, rho2.sqrt()))
    }

    /// Query points within `inlier_distance_m` of their cell's nearest reference point at `x`.
    pub(super) fn inliers(&self, query: &[Vector2<f64>], x: &Pose2) -> usize {
        let d2 = self.config.inlier_distance_m * self.config.inlier_distance_m;
        query
            .iter()
            .filter(|p| {
                let w = x.transform_point(p);
                self.field
                    .nearest_at(&w)
                    .is_some_and(|k| (w - self.ref_points[k]).norm_squared() <= d2)
            })
            .count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_jacobian_matches_central_differences() {
        let x = Pose2::new(1.3, -0.4, 2.1);
        let p = Vector2::new(3.2, -1.7);
        let h = point_jacobian(x.phi, &p);
        let eps = 1e-6;
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = eps;
            let plus = x.compose(&Pose2::from_vector(&d)).transform_point(&p);
            let minus = x.compose(&Pose2::from_vector(&(-d))).transform_point(&p);
            let num = (plus - minus) / (2.0 * eps);
            for r in 0..2 {
                assert!(
                    (num[r] - h[(r, k)]).abs() < 1e-8,
                    "{k} {r}: {} vs {}",
                    num[r],
                    h[(r, k)]
                );
            }
        }
    }

    #[test]
    fn line_model_of_a_wall_and_none_of_a_corner() {
        let mut s = Matrix2::zeros();
        let mut m = Vector2::zeros();
        let pts: Vec<Vector2<f64>> = (0..11)
            .map(|i| Vector2::new(i as f64 * 0.03, 0.5 + 0.001 * ((i * 7) % 3) as f64))
            .collect();
        for p in &pts {
            m += p;
        }
        m /= pts.len() as f64;
        for p in &pts {
            s += (p - m) * (p - m).transpose();
        }
        let (_, w) = line_model(&m, &s).expect("a wall is line-like");
        assert!((w[(1, 1)] - 1.0).abs() < 1e-3 && w[(0, 0)] < 1e-3);
        // An L: as many points along x as along y.
        let mut s = Matrix2::zeros();
        let mut m = Vector2::zeros();
        let pts: Vec<Vector2<f64>> = (0..11)
            .map(|i| Vector2::new(i as f64 * 0.03, 0.0))
            .chain((1..11).map(|i| Vector2::new(0.0, i as f64 * 0.03)))
            .collect();
        for p in &pts {
            m += p;
        }
        m /= pts.len() as f64;
        for p in &pts {
            s += (p - m) * (p - m).transpose();
        }
        assert!(line_model(&m, &s).is_none());
    }
}
