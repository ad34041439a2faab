//! Splitting a group of ordered points into straight pieces, and merging collinear neighbours
//! (`docs/algorithms.md` §6).
//!
//! * **IEPF** (§6.1, the paper's choice): the splitting line of a subset joins its end points;
//!   split at the farthest point if it is farther than `d_th`; the split point belongs to both
//!   halves.
//! * **Split-and-merge** (§6.2, the paper's baseline): the same recursion, but the splitting line
//!   is the TLS fit of the whole subset. When the farthest point is an end point it is detached.
//!
//! The threshold is physically grounded (§6.1, §14 item 10): `d_th = max(d_min, k σ_n)`, with
//! `σ_n² = nᵀ C_k n + σ_line²` the variance of the farthest point along the splitting line's
//! normal, from the point covariance of §2.4, plus that of the splitting line where it passes the
//! point (for IEPF's end-point line, the larger end-point variance). The default k = 4 is above
//! the largest of a few hundred normal deviations, so that noise alone rarely splits a wall.
//!
//! After splitting, adjacent pieces are merged when the χ² test on the difference of their
//! SPmodel lines passes (2 dof, probability `merge_probability`), and the union is re-fitted on
//! all its points (§6.1: re-fit, do not fuse the estimates); a merge is kept only when no point of
//! the union is farther than `d_th` from the re-fitted line, so that the union would not be split
//! again. Segments with fewer than `min_points` points or shorter than `min_length_m` are
//! rejected. The recursion runs on a stack sized at construction.

use nalgebra::{Matrix2, Vector2};

use crate::chi2::chi2_quantile;
use crate::frontend::linefit::{fit_line, normal_variance, FitConfig, LineFit};
use crate::geometry::wrap_angle;
use crate::ConfigError;

/// How a group is split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum SplitMethod {
    /// Iterative end-point fit (§6.1): the paper's method.
    #[default]
    Iepf,
    /// Split-and-merge with a TLS splitting line (§6.2): the paper's baseline.
    SplitAndMerge,
}

/// Configuration of splitting, merging and segment validation.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct SplitConfig {
    /// The recursion. Default IEPF, as the paper.
    pub method: SplitMethod,
    /// Split threshold in normal standard deviations of the farthest point, k (dimensionless).
    /// Default 4 (see the module docs).
    pub k_sigma: f64,
    /// Floor of the split threshold, d_min (m). Default 0.01 m: below a centimetre real walls are
    /// not flat (skirting boards, plaster), and the LMS 200 σ_r is 4–17 mm.
    pub min_distance_m: f64,
    /// Probability of the χ² merge gate (2 dof). Default 0.99: merging wrongly splits nothing
    /// afterwards, but the union check guards the geometry; 0.99 keeps a 1 % false split rate.
    pub merge_probability: f64,
    /// Smallest segment kept (points). Default 5, as the smallest cluster.
    pub min_points: usize,
    /// Shortest segment kept (m). Default 0.15 m: three cells of the default grid; shorter pieces
    /// are table legs and corners whose orientation is poorly defined.
    pub min_length_m: f64,
}

impl Default for SplitConfig {
    fn default() -> Self {
        SplitConfig {
            method: SplitMethod::Iepf,
            k_sigma: 4.0,
            min_distance_m: 0.01,
            merge_probability: 0.99,
            min_points: 5,
            min_length_m: 0.15,
        }
    }
}

impl SplitConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.k_sigma.is_finite() && self.k_sigma > 0.0) {
            return Err(ConfigError::new("split.k_sigma", "must be finite and > 0"));
        }
        if !(self.min_distance_m.is_finite() && self.min_distance_m >= 0.0) {
            return Err(ConfigError::new(
                "split.min_distance_m",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.merge_probability > 0.0 && self.merge_probability < 1.0) {
            return Err(ConfigError::new(
                "split.merge_probability",
                "must be in (0, 1)",
            ));
        }
        if self.min_points < 2 {
            return Err(ConfigError::new("split.min_points", "must be ≥ 2"));
        }
        if !(self.min_length_m.is_finite() && self.min_length_m >= 0.0) {
            return Err(ConfigError::new(
                "split.min_length_m",
                "must be finite and ≥ 0",
            ));
        }
        Ok(())
    }
}

/// A fitted piece: half-open index range into the point arrays and its line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece {
    /// First point index.
    pub start: u32,
    /// One past the last point index.
    pub end: u32,
    /// The weighted TLS line of the points.
    pub fit: LineFit,
}

/// The Mahalanobis distance² of the difference between two segment lines, in the SPmodel form
/// (§12): the perturbation `(d_y, d_φ)` of `a`'s frame that puts it on `b`'s line, with
/// covariance `C_a + J C_b Jᵀ`, `J = [[1, −x_b],[0, 1]]` where `x_b` is the abscissa of `b`'s
/// origin in `a`'s frame (b's rotation about its own origin moves the crossing by `−x_b d_φ`).
pub fn line_difference_d2(a: &LineFit, b: &LineFit) -> f64 {
    let fa = a.frame();
    let fb = b.frame();
    let q = fa.inverse_transform_point(&fb.translation());
    let dphi = wrap_angle(fb.phi - fa.phi);
    let cross = q.y - q.x * dphi.tan();
    let j = Matrix2::new(1.0, -q.x, 0.0, 1.0);
    let c = a.covariance() + j * b.covariance() * j.transpose();
    let d = Vector2::new(cross, dphi);
    match c.try_inverse() {
        Some(ci) if dphi.abs() < 0.5 * std::f64::consts::PI => d.dot(&(ci * d)),
        _ => f64::INFINITY,
    }
}

/// Splits and merges groups of ordered points into fitted pieces, with buffers sized at
/// construction.
#[derive(Debug, Clone)]
pub struct Segmenter {
    config: SplitConfig,
    fit: FitConfig,
    gate: f64,
    stack: Vec<(u32, u32)>,
    pieces: Vec<(u32, u32)>,
    merged: Vec<Piece>,
}

impl Segmenter {
    /// A segmenter for groups of at most `max_points` points.
    pub fn new(
        config: SplitConfig,
        fit: FitConfig,
        max_points: usize,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        fit.validate()?;
        let cap = 2 * max_points.max(1) + 2;
        Ok(Segmenter {
            config,
            fit,
            gate: chi2_quantile(config.merge_probability, 2),
            stack: Vec::with_capacity(cap),
            pieces: Vec::with_capacity(cap),
            merged: Vec::with_capacity(cap),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SplitConfig {
        &self.config
    }

    /// The χ² merge gate (dimensionless).
    pub fn gate(&self) -> f64 {
        self.gate
    }

    /// `d_th = max(d_min, k √(P_k + P_line))`: the point's normal variance plus that of the
    /// splitting line where it passes the point (m).
    #[inline]
    fn threshold(&self, c: &Matrix2<f64>, n: &Vector2<f64>, line_variance: f64) -> f64 {
        (self.config.k_sigma * (normal_variance(c, n).max(0.0) + line_variance).sqrt())
            .max(self.config.min_distance_m)
    }

    /// The splitting line `(n, r)`, `n·p = r`, of the inclusive range `[ia, ib]`: through its
    /// end points (IEPF) or the TLS fit of its points (split-and-merge); `None` when the end
    /// points coincide.
    fn splitting_line(
        method: SplitMethod,
        pts: &[Vector2<f64>],
        ia: usize,
        ib: usize,
    ) -> Option<(Vector2<f64>, f64)> {
        match method {
            SplitMethod::Iepf => {
                let d = pts[ib] - pts[ia];
                let l = d.norm();
                if l > 0.0 {
                    let n = Vector2::new(-d.y, d.x) / l;
                    Some((n, n.dot(&pts[ia])))
                } else {
                    None
                }
            }
            SplitMethod::SplitAndMerge => {
                let sub = &pts[ia..=ib];
                let k = sub.len() as f64;
                let c = sub.iter().sum::<Vector2<f64>>() / k;
                let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
                for p in sub {
                    let d = p - c;
                    sxx += d.x * d.x;
                    syy += d.y * d.y;
                    sxy += d.x * d.y;
                }
                let al = 0.5 * (-2.0 * sxy).atan2(syy - sxx);
                let n = Vector2::new(al.cos(), al.sin());
                Some((n, n.dot(&c)))
            }
        }
    }

    /// The splitting recursion on the inclusive range `[a, b]`; pieces (inclusive) in order.
    fn split(&mut self, pts: &[Vector2<f64>], covs: &[Matrix2<f64>], a: u32, b: u32) {
        self.stack.clear();
        self.pieces.clear();
        self.stack.push((a, b));
        while let Some((a, b)) = self.stack.pop() {
            let (ia, ib) = (a as usize, b as usize);
            if ib < ia + 2 {
                self.pieces.push((a, b));
                continue;
            }
            let line = Self::splitting_line(self.config.method, pts, ia, ib);
            let Some((n, r)) = line else {
                self.pieces.push((a, b));
                continue;
            };
            // The line's own variance where it passes a point: through two end points
            // (IEPF), at most the larger end-point variance; a TLS fit of m points (SaM), about
            // the mean point variance over m, which is negligible here.
            let line_var = match self.config.method {
                SplitMethod::Iepf => {
                    normal_variance(&covs[ia], &n).max(normal_variance(&covs[ib], &n))
                }
                SplitMethod::SplitAndMerge => 0.0,
            };
            // Farthest interior point; for split-and-merge an end point beyond the threshold
            // is detached when no interior point is.
            let (mut kstar, mut dstar) = (ia + 1, -1.0);
            for (k, p) in pts.iter().enumerate().take(ib).skip(ia + 1) {
                let d = (n.dot(p) - r).abs();
                if d > dstar {
                    dstar = d;
                    kstar = k;
                }
            }
            if dstar > self.threshold(&covs[kstar], &n, line_var) {
                let k = kstar as u32;
                // Push the right part first so that the left is processed (and emitted) first.
                self.stack.push((k, b));
                self.stack.push((a, k));
                continue;
            }
            let far =
                |k: usize| (n.dot(&pts[k]) - r).abs() > self.threshold(&covs[k], &n, line_var);
            if self.config.method == SplitMethod::SplitAndMerge && far(ia) {
                self.stack.push((a + 1, b));
                self.stack.push((a, a));
            } else if self.config.method == SplitMethod::SplitAndMerge && far(ib) {
                self.stack.push((b, b));
                self.stack.push((a, b - 1));
            } else {
                self.pieces.push((a, b));
            }
        }
    }

    fn union_is_straight(
        &self,
        pts: &[Vector2<f64>],
        covs: &[Matrix2<f64>],
        fit: &LineFit,
        a: usize,
        b: usize,
    ) -> bool {
        let n = fit.normal();
        let line_var = 1.0 / fit.info_y;
        (a..b).all(|k| (n.dot(&pts[k]) - fit.r).abs() <= self.threshold(&covs[k], &n, line_var))
    }

    /// A split point shared by two adjacent pieces stays only in the one whose line (fitted
    /// without it) it is nearer to, in normal standard deviations; the other is re-fitted.
    /// At a corner the farthest point is the sample nearest the corner, which lies on one wall
    /// only, and in a short piece it would be a leverage point.
    fn resolve_shared_points(
        &mut self,
        pts: &[Vector2<f64>],
        covs: &[Matrix2<f64>],
        viewpoint: &Vector2<f64>,
    ) {
        for i in 1..self.merged.len() {
            let (a, b) = (self.merged[i - 1], self.merged[i]);
            if b.start + 1 != a.end || a.end < a.start + 3 || b.end < b.start + 3 {
                continue;
            }
            let k = b.start as usize;
            let (a0, b1) = (a.start as usize, b.end as usize);
            let fa = fit_line(&pts[a0..k], &covs[a0..k], viewpoint, &self.fit);
            let fb = fit_line(&pts[k + 1..b1], &covs[k + 1..b1], viewpoint, &self.fit);
            let (Ok(fa), Ok(fb)) = (fa, fb) else { continue };
            let dist = |f: &LineFit| {
                let n = f.normal();
                (n.dot(&pts[k]) - f.r).abs() / normal_variance(&covs[k], &n).max(1e-30).sqrt()
            };
            if dist(&fa) <= dist(&fb) {
                self.merged[i] = Piece {
                    start: b.start + 1,
                    end: b.end,
                    fit: fb,
                };
            } else {
                self.merged[i - 1] = Piece {
                    start: a.start,
                    end: a.end - 1,
                    fit: fa,
                };
            }
        }
    }

    fn emit(&self, piece: Piece, out: &mut Vec<Piece>) -> bool {
        let n = (piece.end - piece.start) as usize;
        if n < self.config.min_points
            || piece.fit.s_max - piece.fit.s_min < self.config.min_length_m
        {
            return true;
        }
        if out.len() < out.capacity() {
            out.push(piece);
            true
        } else {
            false
        }
    }

    /// The union of the neighbouring pieces `cur` and `next`, when their lines agree within the
    /// gate and the union's fit is straight.
    fn merged_piece(
        &self,
        pts: &[Vector2<f64>],
        covs: &[Matrix2<f64>],
        viewpoint: &Vector2<f64>,
        cur: &Piece,
        next: &Piece,
    ) -> Option<Piece> {
        let mut merged = None;
        // The test compares independent estimates: a split point shared by both
        // pieces is left out of the second one.
        let shared = next.start + 1 == cur.end;
        let test = if shared && next.end >= next.start + 3 {
            let (ta, tb) = (next.start as usize + 1, next.end as usize);
            fit_line(&pts[ta..tb], &covs[ta..tb], viewpoint, &self.fit).ok()
        } else {
            Some(next.fit)
        };
        let d2 = test.map_or(f64::INFINITY, |t| line_difference_d2(&cur.fit, &t));
        if d2 <= self.gate {
            let (ua, ub) = (cur.start as usize, next.end as usize);
            if let Ok(fit) = fit_line(&pts[ua..ub], &covs[ua..ub], viewpoint, &self.fit) {
                if self.union_is_straight(pts, covs, &fit, ua, ub) {
                    merged = Some(Piece {
                        start: cur.start,
                        end: next.end,
                        fit,
                    });
                }
            }
        }
        merged
    }

    /// Splits the group `[start, end)` of `pts`/`covs`, merges collinear neighbours, and appends
    /// the accepted pieces to `out` without growing it beyond its capacity. `viewpoint` is the
    /// sensor position in the frame of the points. Returns the number of accepted pieces that did
    /// not fit in `out`.
    pub fn segment(
        &mut self,
        pts: &[Vector2<f64>],
        covs: &[Matrix2<f64>],
        viewpoint: &Vector2<f64>,
        start: u32,
        end: u32,
        out: &mut Vec<Piece>,
    ) -> usize {
        if end <= start + 1 {
            return 0;
        }
        self.split(pts, covs, start, end - 1);
        self.merged.clear();
        let mut current: Option<Piece> = None;
        for i in 0..self.pieces.len() {
            let (a, b) = self.pieces[i];
            let (ia, ib) = (a as usize, b as usize + 1);
            let next = if ib >= ia + 2 {
                fit_line(&pts[ia..ib], &covs[ia..ib], viewpoint, &self.fit)
                    .ok()
                    .map(|fit| Piece {
                        start: a,
                        end: b + 1,
                        fit,
                    })
            } else {
                None
            };
            let Some(next) = next else {
                // An isolated point (detached by split-and-merge) or a degenerate piece: the
                // neighbours on either side are no longer adjacent.
                if let Some(c) = current.take() {
                    self.merged.push(c);
                }
                continue;
            };
            current = match current.take() {
                None => Some(next),
                Some(cur) => match self.merged_piece(pts, covs, viewpoint, &cur, &next) {
                    Some(m) => Some(m),
                    None => {
                        self.merged.push(cur);
                        Some(next)
                    }
                },
            };
        }
        if let Some(c) = current {
            self.merged.push(c);
        }
        self.resolve_shared_points(pts, covs, viewpoint);
        let mut lost = 0;
        for i in 0..self.merged.len() {
            lost += usize::from(!self.emit(self.merged[i], out));
        }
        lost
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::point_covariance;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// An L-shaped corner of two walls seen from the origin, with range noise.
    fn corner(rng: &mut ChaCha8Rng) -> (Vec<Vector2<f64>>, Vec<Matrix2<f64>>) {
        let unit = Normal::new(0.0, 1.0).unwrap();
        let mut pts = Vec::new();
        let mut covs = Vec::new();
        for i in 0..120 {
            let th = (-30.0 + i as f64 * 0.5f64).to_radians();
            // Wall 1: x = 3 (for y ≤ 1); wall 2: y = 1 (for x ≤ 3).
            let r1 = 3.0 / th.cos();
            let r2 = if th > 0.0 {
                1.0 / th.sin()
            } else {
                f64::INFINITY
            };
            let r = r1.min(r2);
            let sr = 0.005;
            let rr = r + sr * unit.sample(rng);
            pts.push(Vector2::new(rr * th.cos(), rr * th.sin()));
            covs.push(point_covariance(rr, th, sr, 1.4486e-4));
        }
        (pts, covs)
    }

    #[test]
    fn a_corner_gives_two_segments_with_both_methods() {
        for method in [SplitMethod::Iepf, SplitMethod::SplitAndMerge] {
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let (pts, covs) = corner(&mut rng);
            let cfg = SplitConfig {
                method,
                ..SplitConfig::default()
            };
            let mut s = Segmenter::new(cfg, FitConfig::default(), pts.len()).unwrap();
            let mut out = Vec::with_capacity(8);
            s.segment(
                &pts,
                &covs,
                &Vector2::zeros(),
                0,
                pts.len() as u32,
                &mut out,
            );
            assert_eq!(out.len(), 2, "{method:?}: {out:?}");
            let a0 = out[0].fit.alpha;
            let a1 = out[1].fit.alpha;
            // Wall 1 normal (1, 0) at r = 3; wall 2 normal (0, 1) at r = 1.
            assert!(
                a0.abs() < 0.01 && (out[0].fit.r - 3.0).abs() < 0.01,
                "{method:?} {:?}",
                out[0].fit
            );
            assert!(
                (a1 - std::f64::consts::FRAC_PI_2).abs() < 0.02
                    && (out[1].fit.r - 1.0).abs() < 0.01
            );
            assert!(out[0].end as usize >= out[1].start as usize);
        }
    }

    #[test]
    fn a_long_straight_wall_is_one_segment() {
        // Over many noisy walls, the IEPF over-splits sometimes; the χ² merge must undo it.
        let unit = Normal::new(0.0, 1.0).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut s = Segmenter::new(SplitConfig::default(), FitConfig::default(), 400).unwrap();
        let mut out = Vec::with_capacity(8);
        let mut single = 0;
        for _ in 0..200 {
            let mut pts = Vec::new();
            let mut covs = Vec::new();
            for i in 0..300 {
                let th = (-60.0 + i as f64 * 0.4f64).to_radians();
                let r = 2.0 / th.cos();
                let sr = crate::sensor::sigma_r_mm(r * 1e3) * 1e-3;
                let rr = r + sr * unit.sample(&mut rng);
                pts.push(Vector2::new(rr * th.cos(), rr * th.sin()));
                covs.push(point_covariance(rr, th, sr, 1.4486e-4));
            }
            out.clear();
            s.segment(&pts, &covs, &Vector2::zeros(), 0, 300, &mut out);
            single += usize::from(out.len() == 1 && out[0].end - out[0].start == 300);
        }
        assert!(single >= 196, "{single}/200 walls in one piece");
    }

    #[test]
    fn short_and_sparse_pieces_are_rejected() {
        let pts: Vec<Vector2<f64>> = (0..4).map(|i| Vector2::new(2.0, i as f64 * 0.1)).collect();
        let covs = vec![Matrix2::identity() * 1e-5; 4];
        let mut s = Segmenter::new(SplitConfig::default(), FitConfig::default(), 4).unwrap();
        let mut out = Vec::with_capacity(4);
        s.segment(&pts, &covs, &Vector2::zeros(), 0, 4, &mut out);
        assert!(out.is_empty());
        let pts: Vec<Vector2<f64>> = (0..8).map(|i| Vector2::new(2.0, i as f64 * 0.01)).collect();
        let covs = vec![Matrix2::identity() * 1e-6; 8];
        s.segment(&pts, &covs, &Vector2::zeros(), 0, 8, &mut out);
        assert!(out.is_empty(), "7 cm is below the minimum length");
    }

    #[test]
    fn difference_of_a_line_with_itself_is_zero_and_grows_with_offset() {
        let mk = |off: f64, ang: f64| {
            let pts: Vec<Vector2<f64>> = (0..20)
                .map(|i| {
                    let x = i as f64 * 0.05;
                    Vector2::new(x, 2.0 + off + x * ang)
                })
                .collect();
            let covs = vec![Matrix2::identity() * 2.5e-5; 20];
            fit_line(&pts, &covs, &Vector2::zeros(), &FitConfig::default()).unwrap()
        };
        let a = mk(0.0, 0.0);
        assert!(line_difference_d2(&a, &a) < 1e-18);
        let b = mk(0.01, 0.0);
        let c = mk(0.05, 0.0);
        assert!(line_difference_d2(&a, &b) < line_difference_d2(&a, &c));
        assert!(line_difference_d2(&a, &mk(0.0, 0.2)) > 100.0);
    }
}
