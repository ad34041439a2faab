//! WLSM: weighted least-squares scan matching with a full 3×3 displacement covariance
//! (Pfister, Kriechbaum, Roumeliotis and Burdick, ICRA 2002; `docs/algorithms.md` §8), the
//! "alternative odometry" sensor of the paper's section V.
//!
//! Scan 1 (the *reference*) was taken at pose 1, scan 2 (the *current* scan) at pose 2. The
//! unknown is `x_12 = (T, φ)`, the pose of frame 2 in frame 1 (§8.1). Every iteration
//!
//! 1. maps the current points into frame 1 with the estimate, `q_i = R(φ) ²u_i + T`;
//! 2. projects each `q_i` onto the reference **polyline**: consecutive valid reference points
//!    joined when their gap is below `g_max` (§8.3), found through an angular index of the
//!    reference points (no allocation, no tree);
//! 3. rejects the pair when the distance exceeds the current gate (which shrinks geometrically
//!    from `gate_initial_m` to `gate_final_m`), when the projection falls beyond the end of a
//!    polyline (no overlap there), or, once the gate is final, when its normalised residual is
//!    above the χ² gate;
//! 4. weights it by the inverse of its error covariance and takes one joint Gauss–Newton step in
//!    `(T_x, T_y, φ)` with `H_i = [I₂ | J R(φ) ²u_i]` (§8.5, joint form).
//!
//! At convergence the covariance is the inverse of the Fisher information of the same cost,
//! `Σ = (Σ H_iᵀ P_i⁻¹ H_i)⁻¹` (§8.6, full form: the T–φ correlation is kept), additive in frame 1.
//!
//! # Error model of a pair (§8.2, §8.4)
//!
//! `¹Q` is the covariance of the projected reference point, `(1−s)² Q_a + s² Q_b` for the foot at
//! fraction `s` of the segment `[a, b]`; `²Q` is `Beam::covariance` of the current point (the
//! same matrix as §8.2's `Q`). Two models are implemented ([`CorrespondenceModel`]):
//!
//! * [`CorrespondenceModel::PointToLine`] (the default): the residual is the signed distance
//!   along the segment normal `n`, with variance `nᵀ(¹Q + R ²Q Rᵀ)n`. This is the limit of §8.4's
//!   `P_i = ¹Q + C_i + R ²Q Rᵀ` for a tangent variance `σ_c² → ∞`: it claims no information along
//!   the surface, where a projection measures nothing. §8.8 found it the most consistent model.
//! * [`CorrespondenceModel::Uniform`]: Pfister's 2-D residual to the foot point with
//!   `C_i = (L²/12) t tᵀ` along the tangent `t` of a segment of length `L` (§8.4).
//!
//! # Honesty of the covariance (§8.8)
//!
//! Both raw covariances are optimistic: adjacent pairs share reference points (their errors are
//! correlated) and the polyline is itself noisy. The reported covariance is the raw one times a
//! **fixed** factor, [`WlsmConfig::covariance_inflation`]; its default was measured once by Monte
//! Carlo on a calibration room (see the field's doc) and is checked, not re-tuned, by the NEES
//! tests on other scenes. The raw matrix is reported as well.
//!
//! # Degeneracy
//!
//! The information matrix is analysed in scaled coordinates `(T_x, T_y, ρ φ)`, with `ρ` the RMS
//! distance of the paired points from the origin of frame 1, so that all three axes are in metres.
//! An eigenvalue below `degeneracy_ratio` times the largest one marks an unobservable direction
//! (a featureless corridor leaves the translation along it free): the Gauss–Newton step does not
//! move along it (the estimate keeps the initial guess there), the result is flagged, and the
//! covariance along it is at least `degenerate_sigma_m²`, never falsely confident.

mod config;
mod reference;
mod solve;
#[cfg(test)]
mod tests;

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use crate::chi2::chi2_quantile;
use crate::geometry::{symmetrize3, Pose2};
use crate::sensor::scan::Scan;
use crate::ConfigError;

pub use config::{CorrespondenceModel, WlsmConfig};

use reference::SegGeom;
use solve::Solution;

/// Why a match could not be computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MatchError {
    /// A scan has more beams than the matcher was built for.
    TooManyBeams {
        /// Beams in the scan.
        got: usize,
        /// Capacity of the matcher.
        capacity: usize,
    },
    /// Too few valid, finite points in a scan.
    TooFewPoints {
        /// Valid points of the reference scan (count).
        reference: usize,
        /// Valid points of the current scan (count).
        current: usize,
        /// Required (count).
        required: usize,
    },
    /// The initial guess is not finite.
    NonFiniteGuess,
    /// Too few pairs passed the gates: the scans do not overlap (under this guess).
    NoOverlap {
        /// Pairs accepted at the failing iteration (count).
        pairs: usize,
        /// Required (count).
        required: usize,
    },
    /// The iteration produced a non-finite estimate, or the information matrix vanished.
    Diverged,
    /// [`Matcher::match_to_reference`] was called before any reference was set.
    NoReference,
}

impl std::fmt::Display for MatchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MatchError::TooManyBeams { got, capacity } => {
                write!(
                    f,
                    "scan has {got} beams, the matcher was built for {capacity}"
                )
            }
            MatchError::TooFewPoints {
                reference,
                current,
                required,
            } => write!(
                f,
                "too few valid points (reference {reference}, current {current}, need {required})"
            ),
            MatchError::NonFiniteGuess => write!(f, "initial guess is not finite"),
            MatchError::NoOverlap { pairs, required } => {
                write!(f, "scans do not overlap: {pairs} pairs, need {required}")
            }
            MatchError::Diverged => write!(f, "scan matching diverged"),
            MatchError::NoReference => write!(f, "no reference scan set"),
        }
    }
}

impl std::error::Error for MatchError {}

/// The result of one match, with its diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// `x_12`: pose of the current scan's robot frame in the reference one (m, rad).
    pub displacement: Pose2,
    /// Covariance of `x_12`, additive in frame 1, inflated by the configured factor
    /// (m², m·rad, rad²). Convert with `geometry::additive_to_differential` for SPmodel use.
    pub covariance: Matrix3<f64>,
    /// The raw Fisher covariance `(Σ Hᵀ P⁻¹ H)⁻¹`, before inflation (m², m·rad, rad²).
    pub raw_covariance: Matrix3<f64>,
    /// Gauss–Newton iterations run (count).
    pub iterations: u32,
    /// Pairs used in the final iteration (count).
    pub pairs: usize,
    /// Valid points of the current scan (count); `pairs / current_points` is the overlap.
    pub current_points: usize,
    /// Mean normalised squared residual per degree of freedom of the final pairs
    /// (dimensionless; ≈ 1 when the noise model fits the data).
    pub mean_chi2: f64,
    /// RMS of the residual distances of the final pairs (m).
    pub residual_rms_m: f64,
    /// True when the step fell below the tolerances with the gate at its final value.
    pub converged: bool,
    /// True when a direction is unobservable (see the module docs).
    pub degenerate: bool,
    /// Unit eigenvector of the smallest eigenvalue of the information, in the scaled coordinates
    /// `(T_x, T_y, ρ φ)` (m, m, m): the least constrained direction.
    pub weakest_direction: Vector3<f64>,
    /// λ_min / λ_max of the scaled information (dimensionless; small means ill-conditioned).
    pub information_ratio: f64,
    /// ρ, the RMS distance of the paired points from the origin of frame 1 (m).
    pub rotation_scale_m: f64,
}

/// One accepted correspondence of the last iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    /// Index of the current point among the valid points of the current scan.
    pub current: u32,
    /// Index of the reference segment (its first vertex among the valid reference points).
    pub segment: u32,
    /// Position of the foot along the segment, in [0, 1] (dimensionless).
    pub s: f64,
    /// Distance from the mapped current point to the segment's line (m).
    pub distance: f64,
    /// Normalised squared residual (dimensionless).
    pub chi2: f64,
}

/// The WLSM matcher. Every buffer is sized at construction: matching allocates nothing.
#[derive(Debug, Clone)]
pub struct Matcher {
    config: WlsmConfig,
    chi2_gate: f64,
    capacity: usize,
    /// Points the reference can hold (several scans for a local map).
    ref_capacity: usize,
    // Reference, compacted to its valid points in beam order.
    ref_pts: Vec<Vector2<f64>>,
    ref_cov: Vec<Matrix2<f64>>,
    /// `joined[k]`: vertex k and k+1 form a segment.
    joined: Vec<bool>,
    /// Unit tangent and length of segment k (meaningful when `joined[k]`).
    seg_dir: Vec<Vector2<f64>>,
    seg_len: Vec<f64>,
    /// Surface tangent at segment k from a local total-least-squares fit (see `fit_tangents`).
    seg_tangent: Vec<Vector2<f64>>,
    /// The same segment data packed per segment for the correspondence search (one bounds
    /// check and one cache line per segment tested, instead of four).
    seg_geom: Vec<SegGeom>,
    /// Prefix sums over the vertices for the local fits: arc length, x, y, xx, xy, yy, tr Q.
    prefix: Vec<[f64; 7]>,
    /// Vertex indices sorted by their angle about the origin of frame 1, and those angles.
    order: Vec<u32>,
    sorted_angle: Vec<f64>,
    /// Angle of every vertex about the origin (rad), in vertex order.
    vertex_angle: Vec<f64>,
    /// Largest angle any segment subtends at the origin (rad).
    seg_span_max: f64,
    has_reference: bool,
    /// Time of every beam relative to its scan's stamp (s); empty: no motion correction.
    beam_times: Vec<f64>,
    // Current scan, compacted.
    cur_pts: Vec<Vector2<f64>>,
    cur_cov: Vec<Matrix2<f64>>,
    pairs: Vec<Pair>,
}

/// Beam times of an LMS 200 scan relative to its stamp (s), for [`Matcher::set_beam_times`],
/// written into `out` (cleared first; one entry per beam of `variant`). The mirror turns once
/// per 13.32 ms; at a resolution of 1/R degrees the scan takes R revolutions, beam `i` (LMS
/// angle `a_i`, 0…180° from the right) in revolution `i mod R`, at `(i mod R + a_i/360°)·13.32 ms`
/// after the scan start (`lms200-protocol.md` §7.2, §8.1). The stamp is taken as the midpoint of
/// the first and last beam instants (the simulator's convention); a driver that stamps
/// differently must shift the times by the difference.
pub fn lms200_beam_times(variant: crate::sensor::Variant, out: &mut Vec<f64>) {
    use crate::sensor::MIRROR_PERIOD_S;
    out.clear();
    let r = variant.resolution.revolutions() as usize;
    let n = variant.beam_count();
    let t = |i: usize| {
        let lms_deg = variant.bearing_rad(i).to_degrees() + 90.0;
        (i % r) as f64 * MIRROR_PERIOD_S + lms_deg / 360.0 * MIRROR_PERIOD_S
    };
    let (mut first, mut last) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..n {
        first = first.min(t(i));
        last = last.max(t(i));
    }
    let mid = 0.5 * (first + last);
    out.extend((0..n).map(|i| t(i) - mid));
}

/// SE(2) exponential of a twist `(v_x, v_y, ω)` (m, m, rad): the pose reached by moving
/// with that constant body velocity for unit time.
pub fn se2_exp(u: &Vector3<f64>) -> Pose2 {
    let th = u[2];
    let (a, b) = if th.abs() < 1e-9 {
        (1.0 - th * th / 6.0, th / 2.0)
    } else {
        (th.sin() / th, (1.0 - th.cos()) / th)
    };
    Pose2::new(a * u[0] - b * u[1], b * u[0] + a * u[1], th)
}

/// SE(2) logarithm: the twist `(v_x, v_y, ω)` whose exponential is `x`.
pub fn se2_log(x: &Pose2) -> Vector3<f64> {
    let th = x.phi;
    let (a, b) = if th.abs() < 1e-9 {
        (1.0 - th * th / 6.0, th / 2.0)
    } else {
        (th.sin() / th, (1.0 - th.cos()) / th)
    };
    // V = [[a, −b], [b, a]]; V⁻¹ = [[a, b], [−b, a]] / (a² + b²).
    let vinv = Matrix2::new(a, b, -b, a) / (a * a + b * b);
    let u = vinv * Vector2::new(x.x, x.y);
    Vector3::new(u.x, u.y, th)
}
impl Matcher {
    /// A matcher for scans of at most `capacity` beams.
    pub fn new(config: WlsmConfig, capacity: usize) -> Result<Self, ConfigError> {
        Self::with_reference_capacity(config, capacity, capacity)
    }

    /// A matcher for scans of at most `capacity` beams whose reference holds up to
    /// `reference_capacity` points (≥ `capacity`; [`Matcher::add_to_reference_moving`]).
    pub fn with_reference_capacity(
        config: WlsmConfig,
        capacity: usize,
        reference_capacity: usize,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        let rc = reference_capacity.max(capacity);
        if capacity == 0 {
            return Err(ConfigError::new("wlsm.capacity", "must be ≥ 1"));
        }
        let chi2_gate = if config.chi2_gate_probability > 0.0 {
            chi2_quantile(config.chi2_gate_probability, config.model.dof())
        } else {
            f64::INFINITY
        };
        Ok(Matcher {
            config,
            chi2_gate,
            capacity,
            ref_capacity: rc,
            ref_pts: Vec::with_capacity(rc),
            ref_cov: Vec::with_capacity(rc),
            joined: Vec::with_capacity(rc),
            seg_dir: Vec::with_capacity(rc),
            seg_len: Vec::with_capacity(rc),
            seg_tangent: Vec::with_capacity(rc),
            seg_geom: Vec::with_capacity(rc),
            prefix: Vec::with_capacity(rc + 1),
            order: Vec::with_capacity(rc),
            sorted_angle: Vec::with_capacity(rc),
            vertex_angle: Vec::with_capacity(rc),
            seg_span_max: 0.0,
            has_reference: false,
            beam_times: Vec::with_capacity(capacity),
            cur_pts: Vec::with_capacity(capacity),
            cur_cov: Vec::with_capacity(capacity),
            pairs: Vec::with_capacity(capacity),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &WlsmConfig {
        &self.config
    }

    /// The largest scan (beams) the matcher accepts.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The pairs accepted in the last iteration of the last match.
    pub fn pairs(&self) -> &[Pair] {
        &self.pairs
    }

    /// Valid reference points of the current reference (robot frame of scan 1, m).
    pub fn reference_points(&self) -> &[Vector2<f64>] {
        &self.ref_pts
    }

    /// Matches `current` against `reference`: `set_reference` then `match_to_reference`.
    pub fn match_scans(
        &mut self,
        reference: &Scan,
        current: &Scan,
        initial_guess: &Pose2,
    ) -> Result<Match, MatchError> {
        self.set_reference(reference)?;
        self.match_to_reference(current, initial_guess)
    }

    /// True when a reference scan is set.
    pub fn has_reference(&self) -> bool {
        self.has_reference
    }

    /// Forgets the reference.
    pub fn clear_reference(&mut self) {
        self.has_reference = false;
    }

    /// Matches `current` against the reference set last, starting from `initial_guess` (the
    /// prior estimate of `x_12`).
    pub fn match_to_reference(
        &mut self,
        current: &Scan,
        initial_guess: &Pose2,
    ) -> Result<Match, MatchError> {
        self.match_to_reference_moving(current, initial_guess, &Vector3::zeros())
    }

    /// [`Matcher::match_to_reference`] for a current scan taken while the robot moved with
    /// `twist` (m/s, m/s, rad/s, robot frame); see [`Matcher::set_beam_times`].
    pub fn match_to_reference_moving(
        &mut self,
        current: &Scan,
        initial_guess: &Pose2,
        twist: &Vector3<f64>,
    ) -> Result<Match, MatchError> {
        self.load_current(current, initial_guess, twist)?;
        let x = Vector3::new(initial_guess.x, initial_guess.y, initial_guess.phi);
        let solution = self.solve(x)?;
        self.finish(solution)
    }

    /// Checks the inputs and takes the current scan's valid points, corrected for the motion
    /// during the sweep; too few points (or reference segments) to match is an error.
    fn load_current(
        &mut self,
        current: &Scan,
        initial_guess: &Pose2,
        twist: &Vector3<f64>,
    ) -> Result<(), MatchError> {
        if !twist.iter().all(|v| v.is_finite()) {
            return Err(MatchError::NonFiniteGuess);
        }
        if !self.has_reference {
            return Err(MatchError::NoReference);
        }
        if current.len() > self.capacity {
            return Err(MatchError::TooManyBeams {
                got: current.len(),
                capacity: self.capacity,
            });
        }
        let still = Vector3::zeros();
        let twist = self.correction_twist(current, twist, &still);
        if !initial_guess.is_finite() {
            return Err(MatchError::NonFiniteGuess);
        }
        self.cur_pts.clear();
        self.cur_cov.clear();
        for (i, b) in current.beams().iter().enumerate() {
            if b.is_valid()
                && b.point.x.is_finite()
                && b.point.y.is_finite()
                && b.covariance.iter().all(|v| v.is_finite())
            {
                let p = self.deskew(i, &b.point, twist);
                self.cur_pts.push(p);
                self.cur_cov.push(b.covariance);
            }
        }
        let cfg = self.config;
        let segments = self.joined.iter().filter(|&&j| j).count();
        if self.ref_pts.len() < cfg.min_points
            || self.cur_pts.len() < cfg.min_points
            || segments < 2
        {
            return Err(MatchError::TooFewPoints {
                reference: self.ref_pts.len(),
                current: self.cur_pts.len(),
                required: cfg.min_points,
            });
        }
        Ok(())
    }

    /// The match at the solution: its covariance and its diagnostics.
    fn finish(&self, solution: Solution) -> Result<Match, MatchError> {
        let cfg = self.config;
        let Solution {
            x,
            acc,
            analysis,
            iterations,
            converged,
        } = solution;
        let mut raw = analysis.covariance(cfg.degenerate_sigma_m);
        symmetrize3(&mut raw);
        if !raw.iter().all(|v| v.is_finite()) || !x.iter().all(|v| v.is_finite()) {
            return Err(MatchError::Diverged);
        }
        let dof = f64::from(cfg.model.dof());
        let n = acc.pairs as f64;
        Ok(Match {
            displacement: Pose2::new(x[0], x[1], x[2]),
            covariance: raw * cfg.covariance_inflation,
            raw_covariance: raw,
            iterations,
            pairs: acc.pairs,
            current_points: self.cur_pts.len(),
            mean_chi2: acc.chi2 / (n * dof),
            residual_rms_m: (acc.dist2 / n).sqrt(),
            converged,
            degenerate: analysis.degenerate,
            weakest_direction: analysis.weakest,
            information_ratio: analysis.ratio,
            rotation_scale_m: analysis.scale,
        })
    }
}
