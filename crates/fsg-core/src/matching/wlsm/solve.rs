//! One Gauss–Newton pass (correspondences and their terms, §8.4–§8.8) and the analysis of the
//! information matrix: the step, the degeneracy, the covariance.

use nalgebra::{Matrix2, Matrix3, SymmetricEigen, Vector2, Vector3};

use crate::geometry::{rot2, wrap_angle};

use super::reference::segment_distance2;
use super::*;

/// Where Gauss–Newton stopped: the estimate, the last pass and its analysis.
pub(super) struct Solution {
    /// `(x, y, φ)` of the current scan in the reference's frame (m, m, rad).
    pub(super) x: Vector3<f64>,
    pub(super) acc: Accumulated,
    pub(super) analysis: Analysis,
    pub(super) iterations: u32,
    pub(super) converged: bool,
}

impl Matcher {
    /// Gauss–Newton from `x`, its association gate shrinking from
    /// [`WlsmConfig::gate_initial_m`] to [`WlsmConfig::gate_final_m`], until the step is small
    /// at the final gate or [`WlsmConfig::max_iterations`] passes are done.
    pub(super) fn solve(&mut self, mut x: Vector3<f64>) -> Result<Solution, MatchError> {
        let cfg = self.config;
        let mut gate = cfg.gate_initial_m;
        let mut converged = false;
        let mut iterations = 0;
        let mut acc = Accumulated::default();
        let mut final_iterations = 0;
        let mut last_analysis: Option<Analysis> = None;
        for it in 0..cfg.max_iterations {
            iterations = it + 1;
            let gate_final = gate <= cfg.gate_final_m;
            // Re-associating at every step can cycle (a pair hopping across the χ² gate or
            // between the two segments of a vertex): after a few steps at the final gate the
            // pairs are frozen, and Gauss–Newton converges on that fixed set.
            let frozen = final_iterations >= cfg.freeze_after;
            acc = self.accumulate(&x, gate, gate_final, frozen);
            if gate_final {
                final_iterations += 1;
            }
            // A coarse pass sees one point in `coarse_stride`.
            let seen = if gate_final {
                acc.pairs
            } else {
                acc.pairs * cfg.coarse_stride
            };
            if seen < cfg.min_pairs || acc.pairs < 3 {
                return Err(MatchError::NoOverlap {
                    pairs: acc.pairs,
                    required: cfg.min_pairs,
                });
            }
            let analysis = analyse(&acc, cfg.degeneracy_ratio).ok_or(MatchError::Diverged)?;
            let step = analysis.step(&acc.gradient);
            last_analysis = Some(analysis);
            if !(step.iter().all(|v| v.is_finite())) {
                return Err(MatchError::Diverged);
            }
            x += step;
            x[2] = wrap_angle(x[2]);
            let m2 = |v: &Vector3<f64>| (v.transpose() * acc.information * v)[0];
            let small = (step.fixed_rows::<2>(0).norm() < cfg.tolerance_translation_m
                && step[2].abs() < cfg.tolerance_rotation_rad)
                || m2(&step) < cfg.tolerance_mahalanobis * cfg.tolerance_mahalanobis;
            if gate_final && small {
                converged = true;
                break;
            }
            gate = (gate * cfg.gate_shrink).max(cfg.gate_final_m);
        }
        // The analysis of the last pass (the same `acc`): computed once.
        let analysis = last_analysis.ok_or(MatchError::Diverged)?;
        Ok(Solution {
            x,
            acc,
            analysis,
            iterations,
            converged,
        })
    }

    /// One pass at estimate `x`: new correspondences within `gate` (with the χ² gate when
    /// `chi2_active`), or, when `frozen`, the pairs of the previous pass kept as they are.
    pub(super) fn accumulate(
        &mut self,
        x: &Vector3<f64>,
        gate: f64,
        chi2_active: bool,
        frozen: bool,
    ) -> Accumulated {
        let r = rot2(x[2]);
        let t = Vector2::new(x[0], x[1]);
        let mut acc = Accumulated::default();
        if frozen {
            for j in 0..self.pairs.len() {
                let p = self.pairs[j];
                let i = p.current as usize;
                let k = p.segment as usize;
                let ru = r * self.cur_pts[i];
                let q = ru + t;
                let (_, s) =
                    segment_distance2(&q, &self.ref_pts[k], &self.seg_dir[k], self.seg_len[k]);
                if let Some(terms) = self.pair_terms(i, k, s, &r, &ru, &q) {
                    acc.add(&terms, &q);
                    self.pairs[j] = Pair {
                        s: s.clamp(0.0, 1.0),
                        distance: terms.dist2.sqrt(),
                        chi2: terms.chi2,
                        ..p
                    };
                }
            }
            return acc;
        }
        self.pairs.clear();
        let hint = std::cell::Cell::new(0);
        // Coarse to fine: every other point while the gate is still shrinking (the pose is only
        // being brought into the basin); all of them once it is final.
        let stride = if chi2_active {
            1
        } else {
            self.config.coarse_stride.max(1)
        };
        for i in (0..self.cur_pts.len()).step_by(stride) {
            let ru = r * self.cur_pts[i];
            let q = ru + t;
            let Some((k, s, _)) = self.closest_segment(&q, gate, &hint) else {
                continue;
            };
            // Beyond the end of a polyline: nothing there to pair with (§8.3).
            let starts = k == 0 || !self.joined[k - 1];
            let ends = k + 1 >= self.joined.len() || !self.joined[k + 1];
            if (s < 0.0 && starts) || (s > 1.0 && ends) {
                continue;
            }
            let Some(terms) = self.pair_terms(i, k, s, &r, &ru, &q) else {
                continue;
            };
            if chi2_active && terms.chi2 > self.chi2_gate {
                continue;
            }
            acc.add(&terms, &q);
            self.pairs.push(Pair {
                current: i as u32,
                segment: k as u32,
                s: s.clamp(0.0, 1.0),
                distance: terms.dist2.sqrt(),
                chi2: terms.chi2,
            });
        }
        acc
    }

    /// Information, gradient and χ² of current point `i` paired with reference segment `k` at
    /// foot fraction `s` (unclamped), with `ru = R(φ) ²u_i` and `q = ru + T`.
    #[inline]
    pub(super) fn pair_terms(
        &self,
        i: usize,
        k: usize,
        s: f64,
        r: &Matrix2<f64>,
        ru: &Vector2<f64>,
        q: &Vector2<f64>,
    ) -> Option<PairTerms> {
        let sc = s.clamp(0.0, 1.0);
        let sg = &self.seg_geom[k];
        let foot = sg.a + sg.dir * (sc * sg.len);
        let tan = self.seg_tangent[k];
        // ¹Q of the foot point, and ²Q rotated into frame 1 (§8.4).
        let qa = &self.ref_cov[k..k + 2];
        let q1 = qa[0] * ((1.0 - sc) * (1.0 - sc)) + qa[1] * (sc * sc);
        let q2 = r * self.cur_cov[i] * r.transpose();
        // ∂q/∂φ = J R u.
        let g = Vector2::new(-ru.y, ru.x);
        match self.config.model {
            CorrespondenceModel::PointToLine => {
                let nrm = Vector2::new(-tan.y, tan.x);
                let e = nrm.dot(&(foot - q));
                let var = (nrm.transpose() * (q1 + q2) * nrm)[0];
                if !(var > 0.0 && var.is_finite()) {
                    return None;
                }
                let w = 1.0 / var;
                let h = Vector3::new(nrm.x, nrm.y, nrm.dot(&g));
                Some(PairTerms {
                    information: h * h.transpose() * w,
                    gradient: h * (e * w),
                    chi2: e * e * w,
                    dist2: e * e,
                })
            }
            CorrespondenceModel::Uniform => {
                let len = sg.len;
                let eps = foot - q;
                let p = q1 + q2 + tan * tan.transpose() * (len * len / 12.0);
                let w = p.try_inverse()?;
                let chi2 = (eps.transpose() * w * eps)[0];
                if !chi2.is_finite() {
                    return None;
                }
                // H = [I₂ | g]: HᵀWH and HᵀWε written out.
                let wg = w * g;
                let mut info = Matrix3::zeros();
                info.fixed_view_mut::<2, 2>(0, 0).copy_from(&w);
                info.fixed_view_mut::<2, 1>(0, 2).copy_from(&wg);
                info.fixed_view_mut::<1, 2>(2, 0).copy_from(&wg.transpose());
                info[(2, 2)] = g.dot(&wg);
                let we = w * eps;
                Some(PairTerms {
                    information: info,
                    gradient: Vector3::new(we.x, we.y, g.dot(&we)),
                    chi2,
                    dist2: eps.norm_squared(),
                })
            }
        }
    }
}

/// The contribution of one pair to the normal equations.
pub(super) struct PairTerms {
    pub(super) information: Matrix3<f64>,
    pub(super) gradient: Vector3<f64>,
    pub(super) chi2: f64,
    pub(super) dist2: f64,
}

/// Normal equations and statistics of one pass.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Accumulated {
    pub(super) information: Matrix3<f64>,
    pub(super) gradient: Vector3<f64>,
    pub(super) pairs: usize,
    pub(super) chi2: f64,
    pub(super) dist2: f64,
    pub(super) radius2: f64,
}

impl Accumulated {
    #[inline]
    pub(super) fn add(&mut self, t: &PairTerms, q: &Vector2<f64>) {
        self.information += t.information;
        self.gradient += t.gradient;
        self.pairs += 1;
        self.chi2 += t.chi2;
        self.dist2 += t.dist2;
        self.radius2 += q.norm_squared();
    }
}

/// Eigen-analysis of the information in scaled coordinates.
pub(super) struct Analysis {
    /// Scaled information `D Λ D`, `D = diag(1, 1, 1/ρ)`, as eigenvalues and eigenvectors.
    pub(super) values: Vector3<f64>,
    pub(super) vectors: Matrix3<f64>,
    /// Eigenvalues at or above this are observable.
    pub(super) floor: f64,
    pub(super) scale: f64,
    pub(super) degenerate: bool,
    pub(super) weakest: Vector3<f64>,
    pub(super) ratio: f64,
}

pub(super) fn analyse(acc: &Accumulated, degeneracy_ratio: f64) -> Option<Analysis> {
    let scale = (acc.radius2 / acc.pairs.max(1) as f64).sqrt().max(1e-3);
    let d = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1.0 / scale));
    let scaled = d * acc.information * d;
    if !scaled.iter().all(|v| v.is_finite()) {
        return None;
    }
    let eig = SymmetricEigen::new(scaled);
    let (mut imin, mut imax) = (0, 0);
    for i in 1..3 {
        if eig.eigenvalues[i] < eig.eigenvalues[imin] {
            imin = i;
        }
        if eig.eigenvalues[i] > eig.eigenvalues[imax] {
            imax = i;
        }
    }
    let lmax = eig.eigenvalues[imax];
    if !(lmax > 0.0 && lmax.is_finite()) {
        return None;
    }
    let lmin = eig.eigenvalues[imin];
    let floor = degeneracy_ratio * lmax;
    let mut weakest: Vector3<f64> = eig.eigenvectors.column(imin).into();
    // A deterministic sign: largest component positive.
    let big = weakest.iamax();
    if weakest[big] < 0.0 {
        weakest = -weakest;
    }
    Some(Analysis {
        values: eig.eigenvalues,
        vectors: eig.eigenvectors,
        floor,
        scale,
        degenerate: lmin < floor,
        weakest,
        ratio: lmin.max(0.0) / lmax,
    })
}

impl Analysis {
    pub(super) fn unscale(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1.0 / self.scale))
    }

    /// Gauss–Newton step `Λ⁻¹ g` restricted to the observable eigen-directions.
    pub(super) fn step(&self, gradient: &Vector3<f64>) -> Vector3<f64> {
        let d = self.unscale();
        let g = d * gradient;
        let mut s = Vector3::zeros();
        for i in 0..3 {
            let l = self.values[i];
            if l >= self.floor {
                let v = self.vectors.column(i);
                s += v * (v.dot(&g) / l);
            }
        }
        d * s
    }

    /// `Λ⁻¹`, with at least `sigma²` (scaled m²) along unobservable eigen-directions.
    pub(super) fn covariance(&self, sigma: f64) -> Matrix3<f64> {
        let d = self.unscale();
        let mut c = Matrix3::zeros();
        for i in 0..3 {
            let l = self.values[i];
            let var = if l >= self.floor {
                1.0 / l
            } else {
                (1.0 / l.max(1e-300)).max(sigma * sigma)
            };
            let var = var.min(1e12);
            let v = self.vectors.column(i);
            c += v * v.transpose() * var;
        }
        d * c * d
    }
}
