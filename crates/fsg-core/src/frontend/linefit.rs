//! Weighted total-least-squares line fit into an SPmodel segment (`docs/algorithms.md` §7).
//!
//! 1. Start: the unweighted TLS line of the points (smallest eigenvector of the scatter, §7.2).
//! 2. Refinement: the weighted TLS of §7.2 with the weights `w_k = 1/P_k` of §7.1 eq. (11),
//!    `P_k = nᵀ C_k n` (the point covariance projected on the line normal), iterated because
//!    `P_k` depends on the normal. The fixed point is the weighted ML line of Pfister et al.
//!    with `P_k` held at the estimate.
//! 3. The segment frame E of §7.3: x-axis along the line, y-axis back toward the sensor (free
//!    space on the left), origin at the weighted centroid along the line `s̄`. There the covariance
//!    of the perturbation `(d_y, d_φ)` is diagonal and exact to first order:
//!    `C_E = diag(1/Σ P_k⁻¹, 1/Σ (s_k − s̄)² P_k⁻¹)`.
//!
//! The "closed-form" covariance of `kam3k/laser_line_extraction` is deliberately not used: it is
//! the conditional covariance at the centroid mislabelled as that of (α, r) (§7.1, warning).
//!
//! Points and covariances are in one frame (the robot frame for an observation). Lines are
//! written `x cos α + y sin α = r`, with normal `n = (cos α, sin α)` and direction
//! `t = (−sin α, cos α)`.

use nalgebra::{Matrix2, Vector2};
use std::f64::consts::PI;

use crate::frontend::segment::Segment;
use crate::geometry::{wrap_angle, Pose2};
use crate::ConfigError;

/// Configuration of the weighted refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct FitConfig {
    /// Maximum reweighting iterations (count). Default 10: the normal moves by less than 1e-12 rad
    /// after 2–3 iterations on scanner data; 10 bounds the work on degenerate input.
    pub max_iterations: u32,
    /// Convergence tolerance on the change of α between iterations (rad). Default 1e-8: four
    /// orders of magnitude below the angular standard deviation of any segment of the LMS 200
    /// (3e-4 rad for a 3 m wall of 300 points at 2 m).
    pub tolerance_rad: f64,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            max_iterations: 10,
            tolerance_rad: 1e-8,
        }
    }
}

impl FitConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.max_iterations == 0 {
            return Err(ConfigError::new("fit.max_iterations", "must be ≥ 1"));
        }
        if !(self.tolerance_rad.is_finite() && self.tolerance_rad > 0.0) {
            return Err(ConfigError::new(
                "fit.tolerance_rad",
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// Why a set of points gives no line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitError {
    /// Fewer than two points, or point and covariance slices of different lengths.
    TooFewPoints,
    /// All points coincide, or a covariance is not positive along the normal.
    Degenerate,
    /// A point or covariance is not finite.
    NotFinite,
}

impl std::fmt::Display for FitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FitError::TooFewPoints => write!(f, "a line needs at least two points"),
            FitError::Degenerate => write!(f, "the points do not define a line"),
            FitError::NotFinite => write!(f, "a point or covariance is not finite"),
        }
    }
}

impl std::error::Error for FitError {}

/// A fitted line with the quantities of §7.3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// Normal angle α (rad), oriented so that the viewpoint is on the side `−n`.
    pub alpha: f64,
    /// Signed distance r of the line from the frame origin along n (m).
    pub r: f64,
    /// Weighted centroid along the line `s̄ = Σ s_k/P_k / Σ 1/P_k` (m), `s_k = t·p_k`.
    pub s_bar: f64,
    /// Information of d_y, `Σ 1/P_k` (m⁻²).
    pub info_y: f64,
    /// Information of d_φ, `Σ (s_k − s̄)²/P_k` (rad⁻²).
    pub info_phi: f64,
    /// Smallest `s_k − s̄` (m).
    pub s_min: f64,
    /// Largest `s_k − s̄` (m).
    pub s_max: f64,
    /// Number of points.
    pub points: usize,
}

impl LineFit {
    /// Unit normal n (dimensionless).
    #[inline]
    pub fn normal(&self) -> Vector2<f64> {
        Vector2::new(self.alpha.cos(), self.alpha.sin())
    }

    /// Unit direction t = (−sin α, cos α), the x-axis of E.
    #[inline]
    pub fn direction(&self) -> Vector2<f64> {
        Vector2::new(-self.alpha.sin(), self.alpha.cos())
    }

    /// Location x_RE of the segment frame E: origin `m = r n + s̄ t`, orientation `α + π/2` (m, rad).
    #[inline]
    pub fn frame(&self) -> Pose2 {
        let m = self.normal() * self.r + self.direction() * self.s_bar;
        Pose2::new(m.x, m.y, wrap_angle(self.alpha + 0.5 * PI))
    }

    /// `C_E = diag(1/Σ P_k⁻¹, 1/Σ (s_k − s̄)² P_k⁻¹)`, covariance of `(d_y, d_φ)` (m², rad²), §7.3.
    #[inline]
    pub fn covariance(&self) -> Matrix2<f64> {
        Matrix2::new(1.0 / self.info_y, 0.0, 0.0, 1.0 / self.info_phi)
    }

    /// The SPmodel segment, with the beam bookkeeping of the caller.
    pub fn segment(&self, first_beam: u32, last_beam: u32) -> Segment {
        Segment {
            location: self.frame(),
            covariance: self.covariance(),
            s_min: self.s_min,
            s_max: self.s_max,
            points: self.points as u32,
            first_beam,
            last_beam,
        }
    }
}

/// `P_k = nᵀ C n`, the variance of a point along the normal n (m²), §7.1 eq. (11).
#[inline]
pub fn normal_variance(c: &Matrix2<f64>, n: &Vector2<f64>) -> f64 {
    (c * n).dot(n)
}

/// Weighted scatter: weighted centroid, `Σw` and `(S_xx, S_yy, S_xy)`, in one pass (moments
/// about the first point, which keeps the cancellation small for points a few metres apart).
#[inline]
fn scatter<W: FnMut(usize) -> f64>(
    points: &[Vector2<f64>],
    mut w: W,
) -> (Vector2<f64>, f64, f64, f64, f64) {
    let o = points[0];
    let (mut sw, mut sx, mut sy, mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (k, p) in points.iter().enumerate() {
        let wk = w(k);
        let (dx, dy) = (p.x - o.x, p.y - o.y);
        sw += wk;
        sx += wk * dx;
        sy += wk * dy;
        sxx += wk * dx * dx;
        syy += wk * dy * dy;
        sxy += wk * dx * dy;
    }
    let (mx, my) = (sx / sw, sy / sw);
    (
        Vector2::new(o.x + mx, o.y + my),
        sw,
        sxx - sw * mx * mx,
        syy - sw * my * my,
        sxy - sw * mx * my,
    )
}

/// Weighted TLS line in the Cartesian closed form of §7.2:
/// `α = ½ atan2(−2 S_xy, S_yy − S_xx)`, `r = x̄ cos α + ȳ sin α`. Returns `(α, r)`.
pub fn tls_cartesian(points: &[Vector2<f64>], weights: &[f64]) -> (f64, f64) {
    let (c, _, sxx, syy, sxy) = scatter(points, |k| weights[k]);
    let alpha = 0.5 * (-2.0 * sxy).atan2(syy - sxx);
    (alpha, c.x * alpha.cos() + c.y * alpha.sin())
}

/// Weighted TLS line in the polar closed form of Arras and Siegwart (§7.2), from polar points
/// `(ρ_i, θ_i)` about the frame origin. Returns `(α, r)` with `r ≥ 0`. O(n²); for tests.
pub fn tls_polar(rho: &[f64], theta: &[f64], weights: &[f64]) -> (f64, f64) {
    let sw: f64 = weights.iter().sum();
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..rho.len() {
        num += weights[i] * rho[i] * rho[i] * (2.0 * theta[i]).sin();
        den += weights[i] * rho[i] * rho[i] * (2.0 * theta[i]).cos();
    }
    let (mut n2, mut d2) = (0.0, 0.0);
    for i in 0..rho.len() {
        for j in 0..rho.len() {
            let wij = weights[i] * weights[j] * rho[i] * rho[j];
            n2 += wij * theta[i].cos() * theta[j].sin();
            d2 += wij * (theta[i] + theta[j]).cos();
        }
    }
    let mut alpha = 0.5 * (num - 2.0 / sw * n2).atan2(den - d2 / sw) + 0.5 * PI;
    let mut r = 0.0;
    for i in 0..rho.len() {
        r += weights[i] * rho[i] * (theta[i] - alpha).cos();
    }
    r /= sw;
    if r < 0.0 {
        r = -r;
        alpha += PI;
    }
    (wrap_angle(alpha), r)
}

/// Weighted TLS line as the eigenvector of the smallest eigenvalue of the weighted scatter
/// matrix (§7.2). Returns `(α, r)`.
pub fn tls_eigen(points: &[Vector2<f64>], weights: &[f64]) -> (f64, f64) {
    let (c, _, sxx, syy, sxy) = scatter(points, |k| weights[k]);
    let eig = Matrix2::new(sxx, sxy, sxy, syy).symmetric_eigen();
    let k = if eig.eigenvalues[0] <= eig.eigenvalues[1] {
        0
    } else {
        1
    };
    let n = eig.eigenvectors.column(k);
    let alpha = n[1].atan2(n[0]);
    (alpha, c.x * alpha.cos() + c.y * alpha.sin())
}

/// The joint covariance of `(α, r)` from the information `F = Σ (1/P_k) [[s_k², −s_k], [−s_k, 1]]`
/// (§7.1, "use the joint form"; `s_k = t·p_k`), order (α, r) (rad², rad·m, m²).
pub fn joint_alpha_r_covariance(
    points: &[Vector2<f64>],
    covariances: &[Matrix2<f64>],
    alpha: f64,
) -> Option<Matrix2<f64>> {
    let n = Vector2::new(alpha.cos(), alpha.sin());
    let t = Vector2::new(-alpha.sin(), alpha.cos());
    let mut f = Matrix2::zeros();
    for (p, c) in points.iter().zip(covariances) {
        let w = 1.0 / normal_variance(c, &n);
        let s = t.dot(p);
        f += Matrix2::new(s * s, -s, -s, 1.0) * w;
    }
    f.try_inverse()
}

/// The normal angle α of the weighted TLS line: the unweighted fit, then the weights
/// `w_k = 1/P_k(α)` iterated to their fixed point (§7.2).
fn refined_normal(
    points: &[Vector2<f64>],
    covariances: &[Matrix2<f64>],
    config: &FitConfig,
) -> Result<f64, FitError> {
    // Start: unweighted TLS (§7.2, all weights 1).
    let (c0, _, sxx, syy, sxy) = scatter(points, |_| 1.0);
    if !(c0.x.is_finite() && c0.y.is_finite() && sxx.is_finite() && syy.is_finite()) {
        return Err(FitError::NotFinite);
    }
    if sxx + syy <= 0.0 {
        return Err(FitError::Degenerate);
    }
    let mut alpha = 0.5 * (-2.0 * sxy).atan2(syy - sxx);
    // Refinement: weighted TLS with w_k = 1/P_k(α), iterated to its fixed point.
    for _ in 0..config.max_iterations {
        let n = Vector2::new(alpha.cos(), alpha.sin());
        let mut bad = false;
        let (_, _, sxx, syy, sxy) = scatter(points, |k| {
            let pk = normal_variance(&covariances[k], &n);
            if !(pk > 0.0 && pk.is_finite()) {
                bad = true;
                return 0.0;
            }
            1.0 / pk
        });
        if bad {
            return Err(
                if covariances.iter().all(|c| c.iter().all(|v| v.is_finite())) {
                    FitError::Degenerate
                } else {
                    FitError::NotFinite
                },
            );
        }
        let mut next = 0.5 * (-2.0 * sxy).atan2(syy - sxx);
        // The normal is defined modulo π: keep the representative nearest the current one.
        let d = wrap_angle(next - alpha);
        if d > 0.5 * PI {
            next -= PI;
        } else if d < -0.5 * PI {
            next += PI;
        }
        let step = wrap_angle(next - alpha).abs();
        alpha = next;
        if step < config.tolerance_rad {
            break;
        }
    }
    Ok(alpha)
}

/// Fits the weighted TLS line of `points` (with covariances `covariances`, same frame) and the
/// §7.3 quantities. `viewpoint` is the sensor position in that frame: the line is oriented so
/// that it lies on the free (left) side of E.
pub fn fit_line(
    points: &[Vector2<f64>],
    covariances: &[Matrix2<f64>],
    viewpoint: &Vector2<f64>,
    config: &FitConfig,
) -> Result<LineFit, FitError> {
    let np = points.len();
    if np < 2 || covariances.len() != np {
        return Err(FitError::TooFewPoints);
    }
    let mut alpha = refined_normal(points, covariances, config)?;
    // One pass at the final normal: information, centroid, and the abscissae s_k = t·p_k
    // (about the first point, for precision).
    let n = Vector2::new(alpha.cos(), alpha.sin());
    let t = Vector2::new(-n.y, n.x);
    let o = points[0];
    let (mut sw, mut cen, mut ws, mut wss) = (0.0, Vector2::zeros(), 0.0, 0.0);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (p, c) in points.iter().zip(covariances) {
        let w = 1.0 / normal_variance(c, &n);
        let d = p - o;
        let sk = t.dot(&d);
        sw += w;
        cen += d * w;
        ws += w * sk;
        wss += w * sk * sk;
        lo = lo.min(sk);
        hi = hi.max(sk);
    }
    let rel = ws / sw;
    let info_phi = wss - sw * rel * rel;
    let mut r = n.dot(&(o + cen / sw));
    let mut s_bar = t.dot(&o) + rel;
    let (mut s_min, mut s_max) = (lo - rel, hi - rel);
    // Orientation: the sensor sees the line from its free side, which is −n. Flipping n also
    // flips t, hence the abscissae.
    if n.dot(viewpoint) > r {
        alpha += PI;
        r = -r;
        s_bar = -s_bar;
        (s_min, s_max) = (-s_max, -s_min);
    }
    let alpha = wrap_angle(alpha);
    if !(info_phi > 0.0 && info_phi.is_finite() && sw.is_finite()) {
        return Err(FitError::Degenerate);
    }
    Ok(LineFit {
        alpha,
        r,
        s_bar,
        info_y: sw,
        info_phi,
        s_min,
        s_max,
        points: np,
    })
}

/// The SPmodel error of an estimated segment frame `estimate` against a true line through `a`
/// and `b` (same frame), as in §12: `(y where the true line crosses E's y-axis, wrap(φ_true − φ̂))`,
/// with the true direction taken within ±90° of E's x-axis (m, rad). `None` when the true line is
/// parallel to E's y-axis.
pub fn spmodel_line_error(
    estimate: &Pose2,
    a: &Vector2<f64>,
    b: &Vector2<f64>,
) -> Option<Vector2<f64>> {
    let pa = estimate.inverse_transform_point(a);
    let pb = estimate.inverse_transform_point(b);
    let mut d = pb - pa;
    if d.x < 0.0 {
        d = -d;
    }
    if d.x.abs() < 1e-12 * d.norm() {
        return None;
    }
    let y0 = pa.y - pa.x * d.y / d.x;
    Some(Vector2::new(y0, d.y.atan2(d.x)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::point_covariance;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    const SIGMA_PHI: f64 = 1.4486e-4;

    /// The §7.1 wall test: a wall at 3 m, 40 points 1.5–4 m along it from the foot.
    fn wall_truth() -> (f64, f64, Vec<(f64, f64)>) {
        let (alpha, r) = (0.3f64, 3.0);
        let n = Vector2::new(alpha.cos(), alpha.sin());
        let t = Vector2::new(-alpha.sin(), alpha.cos());
        let polar = (0..40)
            .map(|i| {
                let s = 1.5 + 2.5 * i as f64 / 39.0;
                let p = n * r + t * s;
                (p.norm(), p.y.atan2(p.x))
            })
            .collect();
        (alpha, r, polar)
    }

    fn sigma_r(rho: f64) -> f64 {
        crate::sensor::sigma_r_mm(rho * 1e3) * 1e-3
    }

    fn noisy(polar: &[(f64, f64)], rng: &mut ChaCha8Rng) -> (Vec<Vector2<f64>>, Vec<Matrix2<f64>>) {
        let unit = Normal::new(0.0, 1.0).unwrap();
        polar
            .iter()
            .map(|&(rho, th)| {
                let sr = sigma_r(rho);
                let rr = rho + sr * unit.sample(rng);
                let tt = th + SIGMA_PHI * unit.sample(rng);
                (
                    Vector2::new(rr * tt.cos(), rr * tt.sin()),
                    point_covariance(rr, tt, sr, SIGMA_PHI),
                )
            })
            .unzip()
    }

    #[test]
    fn polar_cartesian_and_eigen_fits_agree() {
        // Check 9 of §13.
        let (_, _, polar) = wall_truth();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (pts, _) = noisy(&polar, &mut rng);
        let w: Vec<f64> = polar
            .iter()
            .map(|&(rho, _)| 1.0 / sigma_r(rho).powi(2))
            .collect();
        let rho: Vec<f64> = pts.iter().map(|p| p.norm()).collect();
        let th: Vec<f64> = pts.iter().map(|p| p.y.atan2(p.x)).collect();
        let (ap, rp) = tls_polar(&rho, &th, &w);
        let norm = |(a, r): (f64, f64)| {
            if r < 0.0 {
                (wrap_angle(a + PI), -r)
            } else {
                (wrap_angle(a), r)
            }
        };
        let (ac, rc) = norm(tls_cartesian(&pts, &w));
        let (ae, re) = norm(tls_eigen(&pts, &w));
        assert!(
            (ap - ac).abs() < 1e-9 && (rp - rc).abs() < 1e-9,
            "{ap} {ac} {rp} {rc}"
        );
        assert!(
            (ae - ac).abs() < 1e-9 && (re - rc).abs() < 1e-9,
            "{ae} {ac} {re} {rc}"
        );
    }

    #[test]
    fn exact_points_give_the_line_and_its_frame() {
        let (alpha, r, polar) = wall_truth();
        let pts: Vec<Vector2<f64>> = polar
            .iter()
            .map(|&(rho, th)| Vector2::new(rho * th.cos(), rho * th.sin()))
            .collect();
        let covs: Vec<Matrix2<f64>> = polar
            .iter()
            .map(|&(rho, th)| point_covariance(rho, th, sigma_r(rho), SIGMA_PHI))
            .collect();
        let f = fit_line(&pts, &covs, &Vector2::zeros(), &FitConfig::default()).unwrap();
        assert!((f.alpha - alpha).abs() < 1e-12 && (f.r - r).abs() < 1e-12);
        let e = f.frame();
        // Free side on the left: the sensor (origin) has a positive y in E.
        assert!(e.inverse_transform_point(&Vector2::zeros()).y > 2.9);
        for p in &pts {
            assert!(e.inverse_transform_point(p).y.abs() < 1e-12);
        }
        assert!(f.s_min < 0.0 && f.s_max > 0.0);
        assert!((f.s_max - f.s_min - 2.5).abs() < 1e-9);
        // Seen from beyond the line, the orientation flips.
        let g = fit_line(
            &pts,
            &covs,
            &(Vector2::new(alpha.cos(), alpha.sin()) * 6.0),
            &FitConfig::default(),
        )
        .unwrap();
        assert!((wrap_angle(g.alpha - alpha - PI)).abs() < 1e-12 && (g.r + r).abs() < 1e-12);
        assert_eq!(
            fit_line(
                &pts[..1],
                &covs[..1],
                &Vector2::zeros(),
                &FitConfig::default()
            ),
            Err(FitError::TooFewPoints)
        );
        let same = [pts[0]; 3];
        assert_eq!(
            fit_line(&same, &covs[..3], &Vector2::zeros(), &FitConfig::default()),
            Err(FitError::Degenerate)
        );
        let mut nan = pts.clone();
        nan[3].x = f64::NAN;
        assert_eq!(
            fit_line(&nan, &covs, &Vector2::zeros(), &FitConfig::default()),
            Err(FitError::NotFinite)
        );
    }

    #[test]
    fn centroid_covariance_equals_the_mapped_joint_covariance() {
        // Check 11 of §13: C_E = M Cov(α, r) Mᵀ with d_φ = δα, d_y = s̄ δα − δr.
        let (_, _, polar) = wall_truth();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (pts, covs) = noisy(&polar, &mut rng);
        let f = fit_line(&pts, &covs, &Vector2::zeros(), &FitConfig::default()).unwrap();
        let j = joint_alpha_r_covariance(&pts, &covs, f.alpha).unwrap();
        let m = Matrix2::new(f.s_bar, -1.0, 1.0, 0.0);
        let mapped = m * j * m.transpose();
        let ce = f.covariance();
        let scale = ce.abs().max();
        assert!((mapped - ce).abs().max() < 1e-9 * scale, "{mapped} vs {ce}");
        assert!(mapped[(0, 1)].abs() < 1e-9 * (ce[(0, 0)] * ce[(1, 1)]).sqrt());
    }

    #[test]
    fn monte_carlo_covariance_matches_the_centroid_form() {
        // Check 10 of §13: sample covariance of (d_y, d_φ) against the true line vs C_E, and of
        // (α, r) vs the joint information inverse.
        let (alpha, r, polar) = wall_truth();
        let n = Vector2::new(alpha.cos(), alpha.sin());
        let t = Vector2::new(-alpha.sin(), alpha.cos());
        let (a, b) = (n * r + t * -10.0, n * r + t * 10.0);
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let runs = 4000;
        let (mut se, mut sar) = (Matrix2::zeros(), Matrix2::zeros());
        let (mut ce_mean, mut nees) = (Matrix2::zeros(), 0.0);
        let mut jmean = Matrix2::zeros();
        for _ in 0..runs {
            let (pts, covs) = noisy(&polar, &mut rng);
            let f = fit_line(&pts, &covs, &Vector2::zeros(), &FitConfig::default()).unwrap();
            let e = spmodel_line_error(&f.frame(), &a, &b).unwrap();
            se += e * e.transpose();
            ce_mean += f.covariance();
            nees += e.dot(&(f.covariance().try_inverse().unwrap() * e));
            let d = Vector2::new(wrap_angle(f.alpha - alpha), f.r - r);
            sar += d * d.transpose();
            jmean += joint_alpha_r_covariance(&pts, &covs, f.alpha).unwrap();
        }
        let k = runs as f64;
        let (se, ce, sar, jm) = (se / k, ce_mean / k, sar / k, jmean / k);
        for i in 0..2 {
            let ratio = se[(i, i)] / ce[(i, i)];
            assert!(
                (ratio - 1.0).abs() < 0.08,
                "C_E diag {i}: MC/model = {ratio}"
            );
            let ratio = sar[(i, i)] / jm[(i, i)];
            assert!(
                (ratio - 1.0).abs() < 0.08,
                "(α,r) diag {i}: MC/model = {ratio}"
            );
        }
        // Diagonal in the centroid frame: the sample correlation is small.
        assert!(se[(0, 1)].abs() / (se[(0, 0)] * se[(1, 1)]).sqrt() < 0.06);
        // Strongly correlated about the origin, with the sign the joint form gives (+ here).
        assert!(sar[(0, 1)] > 0.0 && jm[(0, 1)] > 0.0);
        // NEES mean inside the 95 % band for N = 4000, d = 2 (≈ 2 ± 0.06).
        let nees = nees / k;
        assert!((nees - 2.0).abs() < 0.1, "mean NEES {nees}");
    }

    #[test]
    fn refinement_weights_far_points_less() {
        // Points with a much larger covariance must pull the line less than in the unweighted fit.
        let mut pts = Vec::new();
        let mut covs = Vec::new();
        for i in 0..20 {
            let x = i as f64 * 0.1;
            let bad = i % 5 == 0;
            pts.push(Vector2::new(x, 2.0 + if bad { 0.02 } else { 0.0 }));
            let s = if bad { 0.05 } else { 0.002 };
            covs.push(Matrix2::new(s * s, 0.0, 0.0, s * s));
        }
        let f = fit_line(&pts, &covs, &Vector2::zeros(), &FitConfig::default()).unwrap();
        assert!((f.r - 2.0).abs() < 2e-4, "weighted r {}", f.r);
        let (_, ru) = tls_cartesian(&pts, &[1.0; 20]);
        assert!((ru.abs() - 2.0).abs() > 3e-3);
    }
}
