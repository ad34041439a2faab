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

use std::f64::consts::PI;

use nalgebra::{Matrix2, Matrix3, SymmetricEigen, Vector2, Vector3};

use crate::chi2::chi2_quantile;
use crate::geometry::{rot2, symmetrize3, wrap_angle, Pose2};
use crate::sensor::scan::Scan;
use crate::ConfigError;

/// How the error of a correspondence is modelled (§8.4, §8.8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum CorrespondenceModel {
    /// Point-to-line: the residual along the segment normal only (tangent variance → ∞).
    #[default]
    PointToLine,
    /// Pfister's 2-D residual to the projected point, with a uniform correspondence error of
    /// variance `L²/12` along the tangent of a segment of length `L`.
    Uniform,
}

impl CorrespondenceModel {
    /// Degrees of freedom of one residual.
    #[inline]
    fn dof(self) -> u32 {
        match self {
            CorrespondenceModel::PointToLine => 1,
            CorrespondenceModel::Uniform => 2,
        }
    }
}

/// Configuration of the WLSM matcher.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct WlsmConfig {
    /// Correspondence-error model. Default: point-to-line, the most consistent in §8.8.
    pub model: CorrespondenceModel,
    /// Maximum number of Gauss–Newton iterations. Default 40: §8.7 reports convergence in 5–20
    /// iterations; the gate schedule needs about 8 of them to reach its final value.
    pub max_iterations: u32,
    /// Convergence threshold on the translation step (m). Default 1e-6 m (microslam, §8.5),
    /// far below the sensor noise.
    pub tolerance_translation_m: f64,
    /// Convergence threshold on the rotation step (rad). Default 1e-6 rad (microslam, §8.5).
    pub tolerance_rotation_rad: f64,
    /// Convergence threshold on the Mahalanobis length of the step, `√(Δᵀ Λ Δ)` (in standard
    /// deviations of the estimate; dimensionless). Default 0.01: a step of 1 % of the estimate's
    /// own uncertainty changes nothing statistically.
    pub tolerance_mahalanobis: f64,
    /// Iterations at the final gate after which the pairs are frozen (count). Default 5:
    /// re-association has settled by then in simulation; freezing ends the limit cycles that a
    /// pair hopping across the χ² gate or between the segments of a vertex can cause.
    pub freeze_after: u32,
    /// Correspondence gate at the first iteration (m). Default 0.5 m: above the error of a
    /// wheel-odometry or constant-velocity guess between two scans at ≥ 5 Hz.
    pub gate_initial_m: f64,
    /// Final correspondence gate (m). Default 0.1 m: twenty times the LMS 200 range σ (eq. 3),
    /// still excluding most points of other surfaces.
    pub gate_final_m: f64,
    /// Factor by which the gate shrinks per iteration, in (0, 1]. Default 0.7 (from 0.5 m to
    /// 0.1 m in 5 iterations), the "shrinking gate" of §8.3.
    pub gate_shrink: f64,
    /// Use every n-th current point while the gate is still shrinking (count, ≥ 1). Default 2:
    /// those iterations only bring the pose into the basin of convergence, and halve their cost;
    /// the final iterations and the covariance use every point.
    pub coarse_stride: usize,
    /// Probability of the χ² gate on the normalised residual of a pair, applied once the gate is
    /// final; 0 disables it. Default 0.999: rejects mixed pixels and moving objects while losing
    /// 0.1 % of good pairs.
    pub chi2_gate_probability: f64,
    /// Absolute part of the largest gap between consecutive reference points joined into a
    /// polyline segment (m). Default 0.1 m: no door or person fits through it.
    pub gap_absolute_m: f64,
    /// Range-proportional part of the gap, in units of the point spacing `r δθ` of a surface
    /// seen head-on (dimensionless). Default 5: surfaces up to about 78° of incidence stay joined.
    pub gap_relative: f64,
    /// Arc length of the reference polyline over which the surface tangent of a segment is
    /// fitted (m); 0 uses the segment itself. Default 0.3 m: with the LMS 200's 5 mm noise the
    /// tangent is then good to about 1° at 1 m range, and a corner is still resolved (the window
    /// shrinks where the points do not fit one line).
    pub tangent_window_m: f64,
    /// Smallest number of valid points in either scan (count). Default 20.
    pub min_points: usize,
    /// Smallest number of accepted pairs (count); fewer means no overlap. Default 20: three
    /// parameters need a comfortable redundancy for the χ² diagnostics to mean something.
    pub min_pairs: usize,
    /// Fixed factor applied to the raw Fisher covariance (dimensionless, ≥ 1). Default 1.3 for
    /// point-to-line, measured once by Monte Carlo with the LMS 200 model, 361 beams: the raw
    /// average NEES (ideal 3) was 4.14 and 3.93 on §8.8's calibration room (8 × 6 m, a pillar,
    /// an oblique wall; displacement (0.35 m, 0.12 m, 6°); 2 × 400 runs, `wlsm_calibration`),
    /// 4.0 on the synthetic office (50 runs) and 3.6 on the simulator's office-loops
    /// (150 matches): optimistic by 1.2–1.37, because adjacent pairs share reference points and
    /// the closest of many noisy segments is picked. 1.3 is the mean of those ratios. The
    /// Uniform model measured 11 to over 10³ on the calibration room (its linear convergence
    /// along the surfaces often stops early); it is not recommended.
    pub covariance_inflation: f64,
    /// Ratio λ_min/λ_max of the scaled information below which a direction counts as
    /// unobservable (dimensionless). Default 1e-3: a standard deviation 30 times the best one.
    pub degeneracy_ratio: f64,
    /// Smallest standard deviation reported along an unobservable direction (m, in the scaled
    /// coordinates of the module docs). Default 1 m: ten times a typical inter-scan motion, so
    /// that any fusion prefers other information along it.
    pub degenerate_sigma_m: f64,
}

impl Default for WlsmConfig {
    fn default() -> Self {
        WlsmConfig {
            model: CorrespondenceModel::PointToLine,
            max_iterations: 40,
            tolerance_translation_m: 1e-6,
            tolerance_rotation_rad: 1e-6,
            tolerance_mahalanobis: 0.01,
            freeze_after: 5,
            gate_initial_m: 0.5,
            gate_final_m: 0.1,
            gate_shrink: 0.7,
            coarse_stride: 2,
            chi2_gate_probability: 0.999,
            gap_absolute_m: 0.1,
            gap_relative: 5.0,
            tangent_window_m: 0.3,
            min_points: 20,
            min_pairs: 20,
            covariance_inflation: 1.3,
            degeneracy_ratio: 1e-3,
            degenerate_sigma_m: 1.0,
        }
    }
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

impl WlsmConfig {
    /// Checks that every parameter is in its domain.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.max_iterations == 0 {
            return Err(ConfigError::new("wlsm.max_iterations", "must be ≥ 1"));
        }
        if !positive(self.tolerance_translation_m) {
            return Err(ConfigError::new(
                "wlsm.tolerance_translation_m",
                "must be finite and > 0",
            ));
        }
        if !positive(self.tolerance_rotation_rad) {
            return Err(ConfigError::new(
                "wlsm.tolerance_rotation_rad",
                "must be finite and > 0",
            ));
        }
        if !positive(self.tolerance_mahalanobis) {
            return Err(ConfigError::new(
                "wlsm.tolerance_mahalanobis",
                "must be finite and > 0",
            ));
        }
        if !positive(self.gate_final_m) {
            return Err(ConfigError::new(
                "wlsm.gate_final_m",
                "must be finite and > 0",
            ));
        }
        if !(positive(self.gate_initial_m) && self.gate_initial_m >= self.gate_final_m) {
            return Err(ConfigError::new(
                "wlsm.gate_initial_m",
                "must be finite and ≥ gate_final_m",
            ));
        }
        if !(self.gate_shrink > 0.0 && self.gate_shrink <= 1.0) {
            return Err(ConfigError::new("wlsm.gate_shrink", "must be in (0, 1]"));
        }
        if self.coarse_stride == 0 {
            return Err(ConfigError::new("wlsm.coarse_stride", "must be ≥ 1"));
        }
        if !(self.chi2_gate_probability >= 0.0 && self.chi2_gate_probability < 1.0) {
            return Err(ConfigError::new(
                "wlsm.chi2_gate_probability",
                "must be in [0, 1)",
            ));
        }
        if !(self.gap_absolute_m.is_finite() && self.gap_absolute_m >= 0.0) {
            return Err(ConfigError::new(
                "wlsm.gap_absolute_m",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.gap_relative.is_finite() && self.gap_relative >= 0.0) {
            return Err(ConfigError::new(
                "wlsm.gap_relative",
                "must be finite and ≥ 0",
            ));
        }
        if self.gap_absolute_m == 0.0 && self.gap_relative == 0.0 {
            return Err(ConfigError::new(
                "wlsm.gap_absolute_m",
                "both gap terms are zero: no polyline",
            ));
        }
        if !(self.tangent_window_m.is_finite() && self.tangent_window_m >= 0.0) {
            return Err(ConfigError::new(
                "wlsm.tangent_window_m",
                "must be finite and ≥ 0",
            ));
        }
        if self.min_points < 3 {
            return Err(ConfigError::new("wlsm.min_points", "must be ≥ 3"));
        }
        if self.min_pairs < 3 {
            return Err(ConfigError::new(
                "wlsm.min_pairs",
                "must be ≥ 3 (three unknowns)",
            ));
        }
        if !(self.covariance_inflation.is_finite() && self.covariance_inflation >= 1.0) {
            return Err(ConfigError::new(
                "wlsm.covariance_inflation",
                "must be finite and ≥ 1",
            ));
        }
        if !(self.degeneracy_ratio.is_finite()
            && self.degeneracy_ratio > 0.0
            && self.degeneracy_ratio < 1.0)
        {
            return Err(ConfigError::new(
                "wlsm.degeneracy_ratio",
                "must be in (0, 1)",
            ));
        }
        if !positive(self.degenerate_sigma_m) {
            return Err(ConfigError::new(
                "wlsm.degenerate_sigma_m",
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}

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

/// Largest error of [`fast_atan2`] (rad), with a tenfold margin over the measured 1e-5 rad
/// (`fast_atan2_is_accurate` test).
const FAST_ATAN2_ERROR: f64 = 1e-4;

/// `atan2(y, x)` (rad) by a degree-11 odd polynomial on [0, 1] and the octant symmetries: five
/// times cheaper than libm's; its error bound enters the search's angular margins.
#[inline]
fn fast_atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den, swap) = if ay > ax {
        (ax, ay, true)
    } else {
        (ay, ax, false)
    };
    if den == 0.0 {
        return 0.0;
    }
    let t = num / den;
    let t2 = t * t;
    let mut a = t
        * (0.999_977_26
            + t2 * (-0.332_623_47
                + t2 * (0.193_543_46
                    + t2 * (-0.116_432_87 + t2 * (0.052_653_32 + t2 * -0.011_721_20)))));
    if swap {
        a = 0.5 * PI - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 {
        -a
    } else {
        a
    }
}

/// Squared distance of `q` to the segment from `a` along unit `t` with length `len`, and the
/// unclamped fraction of the foot.
#[inline]
fn segment_distance2(q: &Vector2<f64>, a: &Vector2<f64>, t: &Vector2<f64>, len: f64) -> (f64, f64) {
    let d = q - a;
    let along = d.dot(t);
    let s = along / len;
    let sc = s.clamp(0.0, 1.0) * len;
    let e = d - t * sc;
    (e.norm_squared(), s)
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

    /// Prepares `reference` as scan 1: its polyline (§8.3) and angular index. It stays the
    /// reference for every following [`Matcher::match_to_reference`] until replaced.
    pub fn set_reference(&mut self, reference: &Scan) -> Result<(), MatchError> {
        self.set_reference_moving(reference, &Vector3::zeros())
    }

    /// Sets the time of every beam relative to its scan's stamp (s), for the motion correction
    /// of [`Matcher::set_reference_moving`] and [`Matcher::match_to_reference_moving`]: a
    /// scanner that sweeps its beams over tens of milliseconds (the LMS 200 takes two mirror
    /// revolutions, 26.6 ms, at 0.5°) sees each beam from a different pose while the robot
    /// moves, and uncorrected scans bias the matched rotation (in the simulator by 7 % of the
    /// turn). An empty slice turns the correction off (the default), and so does a scan whose beam
    /// count differs from the slice's.
    pub fn set_beam_times(&mut self, offsets: &[f64]) -> Result<(), MatchError> {
        if offsets.len() > self.capacity {
            return Err(MatchError::TooManyBeams {
                got: offsets.len(),
                capacity: self.capacity,
            });
        }
        if !offsets.iter().all(|t| t.is_finite()) {
            return Err(MatchError::NonFiniteGuess);
        }
        self.beam_times.clear();
        self.beam_times.extend_from_slice(offsets);
        Ok(())
    }

    /// The twist to correct `scan` with: none when the beam times set are for another beam
    /// count (a 180-beam 1° log replayed with the 361-beam timing of the 0.5° mode would move
    /// every other beam by half a sweep's motion).
    #[inline]
    fn correction_twist<'a>(
        &self,
        scan: &Scan,
        twist: &'a Vector3<f64>,
        still: &'a Vector3<f64>,
    ) -> &'a Vector3<f64> {
        if self.beam_times.len() == scan.len() {
            twist
        } else {
            still
        }
    }

    /// The point of beam `i` in the robot frame at the scan's stamp, for a robot moving with
    /// `twist` (m/s, m/s, rad/s, in its own frame): `exp(τ_i ξ) ⊕ p`.
    #[inline]
    fn deskew(&self, i: usize, p: &Vector2<f64>, twist: &Vector3<f64>) -> Vector2<f64> {
        match self.beam_times.get(i) {
            Some(&tau) if tau != 0.0 && twist.iter().any(|&v| v != 0.0) => {
                se2_exp(&(twist * tau)).transform_point(p)
            }
            _ => *p,
        }
    }

    /// [`Matcher::set_reference`] for a scan taken while the robot moved with `twist`
    /// (m/s, m/s, rad/s, robot frame); see [`Matcher::set_beam_times`].
    pub fn set_reference_moving(
        &mut self,
        reference: &Scan,
        twist: &Vector3<f64>,
    ) -> Result<(), MatchError> {
        self.has_reference = false;
        if !twist.iter().all(|v| v.is_finite()) {
            return Err(MatchError::NonFiniteGuess);
        }
        if reference.len() > self.capacity {
            return Err(MatchError::TooManyBeams {
                got: reference.len(),
                capacity: self.capacity,
            });
        }
        let still = Vector3::zeros();
        let twist = self.correction_twist(reference, twist, &still);
        self.ref_pts.clear();
        self.ref_cov.clear();
        self.joined.clear();
        self.seg_dir.clear();
        self.seg_len.clear();
        // The index (tangents, packed segments, angular order) is rebuilt from scratch.
        self.append_polyline(reference, twist, None);
        self.index_reference();
        self.has_reference = true;
        Ok(())
    }

    /// Appends the valid points of `reference` (motion-corrected with `twist`, then moved by
    /// `pose` into the reference frame when given) as new polylines; no segment joins them to
    /// the points already there.
    fn append_polyline(&mut self, reference: &Scan, twist: &Vector3<f64>, pose: Option<&Pose2>) {
        let step = if reference.angle_increment.is_finite() {
            reference.angle_increment.abs()
        } else {
            0.0
        };
        // (beam index, range) of the last kept vertex.
        let mut last: Option<(usize, f64)> = None;
        for (i, b) in reference.beams().iter().enumerate() {
            if !(b.is_valid()
                && b.point.x.is_finite()
                && b.point.y.is_finite()
                && b.range.is_finite())
            {
                continue;
            }
            if !(b.covariance.iter().all(|v| v.is_finite())) {
                continue;
            }
            if let Some((li, lr)) = last {
                let k = self.ref_pts.len() - 1;
                let d = self.place(i, &b.point, twist, pose) - self.ref_pts[k];
                let len = d.norm();
                let skipped = (i - li) as f64;
                let gap = self.config.gap_absolute_m
                    + self.config.gap_relative * lr.min(b.range) * step * skipped;
                // At most one invalid beam may lie in between; a longer dropout breaks the polyline.
                if i - li <= 2 && len <= gap && len > 1e-9 {
                    self.joined[k] = true;
                    self.seg_dir[k] = d / len;
                    self.seg_len[k] = len;
                }
            }
            self.ref_pts.push(self.place(i, &b.point, twist, pose));
            self.ref_cov.push(match pose {
                Some(x) => {
                    let r = rot2(x.phi);
                    r * b.covariance * r.transpose()
                }
                None => b.covariance,
            });
            self.joined.push(false);
            self.seg_dir.push(Vector2::zeros());
            self.seg_len.push(0.0);
            last = Some((i, b.range));
        }
    }

    /// Point of beam `i`, motion-corrected, in the reference frame.
    #[inline]
    fn place(
        &self,
        i: usize,
        p: &Vector2<f64>,
        twist: &Vector3<f64>,
        pose: Option<&Pose2>,
    ) -> Vector2<f64> {
        let q = self.deskew(i, p, twist);
        match pose {
            Some(x) => x.transform_point(&q),
            None => q,
        }
    }

    /// The angular index, the surface tangents and the packed segments of the reference points.
    fn index_reference(&mut self) {
        self.seg_tangent.clear();
        self.seg_geom.clear();
        self.prefix.clear();
        self.order.clear();
        self.sorted_angle.clear();
        self.vertex_angle.clear();
        self.seg_span_max = 0.0;
        let n = self.ref_pts.len();
        for k in 0..n {
            let p = self.ref_pts[k];
            self.order.push(k as u32);
            self.vertex_angle.push(fast_atan2(p.y, p.x));
        }
        {
            let ang = &self.vertex_angle;
            self.order.sort_unstable_by(|&a, &b| {
                ang[a as usize].total_cmp(&ang[b as usize]).then(a.cmp(&b))
            });
        }
        for &k in &self.order {
            self.sorted_angle.push(self.vertex_angle[k as usize]);
        }
        for k in 0..n.saturating_sub(1) {
            if self.joined[k] {
                let span = wrap_angle(self.vertex_angle[k + 1] - self.vertex_angle[k]).abs();
                self.seg_span_max = self.seg_span_max.max(span);
            }
        }
        self.fit_tangents();
        for k in 0..n {
            self.seg_geom.push(SegGeom {
                a: self.ref_pts[k],
                dir: self.seg_dir[k],
                len: self.seg_len[k],
                joined: self.joined[k],
            });
        }
    }

    /// Adds `scan`, taken at `pose` in the reference's frame (m, m, rad) while moving with
    /// `twist`, to the reference set last: a local map of several scans (their points are
    /// matched as if exact relative to each other). Needs room for its points in the reference
    /// capacity ([`Matcher::with_reference_capacity`]).
    pub fn add_to_reference_moving(
        &mut self,
        scan: &Scan,
        pose: &Pose2,
        twist: &Vector3<f64>,
    ) -> Result<(), MatchError> {
        if !self.has_reference {
            return Err(MatchError::NoReference);
        }
        if !(twist.iter().all(|v| v.is_finite()) && pose.is_finite()) {
            return Err(MatchError::NonFiniteGuess);
        }
        if scan.len() > self.capacity || self.ref_pts.len() + scan.len() > self.ref_capacity {
            return Err(MatchError::TooManyBeams {
                got: self.ref_pts.len() + scan.len(),
                capacity: self.ref_capacity,
            });
        }
        let still = Vector3::zeros();
        let twist = self.correction_twist(scan, twist, &still);
        let (first, span0) = (self.ref_pts.len(), self.seg_span_max);
        self.append_polyline(scan, twist, Some(pose));
        // A segment of the added scan that subtends a wider angle at this frame's origin than
        // any of the first scan's is seen edge-on from here (or passes next to the origin):
        // it is left out, since the search's stopping bound grows with the widest segment and
        // one such segment would make every query walk far (it doubled the pipeline's cost).
        for k in first..self.ref_pts.len().saturating_sub(1) {
            if self.joined[k] {
                let (a, b) = (self.ref_pts[k], self.ref_pts[k + 1]);
                let span = wrap_angle(fast_atan2(b.y, b.x) - fast_atan2(a.y, a.x)).abs();
                if span > span0 {
                    self.joined[k] = false;
                }
            }
        }
        self.index_reference();
        Ok(())
    }

    /// The surface tangent of every segment from a total-least-squares line through the
    /// vertices within `tangent_window_m` of arc length around it (same polyline only). Two
    /// neighbouring points a centimetre apart with millimetres of noise give a tangent that is
    /// off by tens of degrees, which would invent information along the surface (a corridor
    /// would look constrained along its axis); the local fit averages that out. Near a corner
    /// the window is halved until the fit residual is compatible with the point noise, so the
    /// fit does not straddle two walls.
    fn fit_tangents(&mut self) {
        let n = self.ref_pts.len();
        let mut acc = [0.0f64; 7];
        self.prefix.push(acc);
        for j in 0..n {
            let p = self.ref_pts[j];
            if j > 0 && self.joined[j - 1] {
                acc[0] += self.seg_len[j - 1];
            }
            acc[1] += p.x;
            acc[2] += p.y;
            acc[3] += p.x * p.x;
            acc[4] += p.x * p.y;
            acc[5] += p.y * p.y;
            acc[6] += self.ref_cov[j].trace();
            self.prefix.push(acc);
        }
        let window = self.config.tangent_window_m;
        let mut c0 = 0; // first vertex of the current polyline
        let mut c1 = 0; // its last vertex (valid once c1 > k)
        for k in 0..n {
            if k > 0 && !self.joined[k - 1] {
                c0 = k;
            }
            let seg = self.seg_dir[k];
            self.seg_tangent.push(seg);
            if !self.joined[k] || window <= 0.0 {
                continue;
            }
            // Last vertex of this polyline, found once per polyline.
            if c1 <= k {
                c1 = k + 1;
                while c1 + 1 < n && self.joined[c1] {
                    c1 += 1;
                }
            }
            // Arc length of vertex j: prefix[j + 1][0].
            let arc = |j: usize| self.prefix[j + 1][0];
            let mid = 0.5 * (arc(k) + arc(k + 1));
            let mut half = 0.5 * window;
            while half > 0.0 {
                // lo: first vertex of [c0, k] with arc ≥ mid − half; hi: last of [k+1, c1] ≤ mid + half.
                // Arc lengths are non-decreasing along a polyline: binary searches.
                let arcs = &self.prefix[c0 + 1..=c1 + 1];
                let lo = c0 + arcs[..=k - c0].partition_point(|p| p[0] < mid - half);
                let hi = k + arcs[k + 1 - c0..].partition_point(|p| p[0] <= mid + half);
                let (lo, hi) = (lo.min(k), hi.max(k + 1));
                let m = (hi - lo + 1) as f64;
                if m < 3.0 {
                    break;
                }
                let (a, b) = (self.prefix[hi + 1], self.prefix[lo]);
                let d = |i: usize| a[i] - b[i];
                let (mx, my) = (d(1) / m, d(2) / m);
                let sxx = d(3) / m - mx * mx;
                let sxy = d(4) / m - mx * my;
                let syy = d(5) / m - my * my;
                let noise = d(6) / m;
                // Principal axis of the scatter [[sxx, sxy], [sxy, syy]], without trigonometry.
                let root = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
                let (lmax, lmin) = (0.5 * (sxx + syy) + root, 0.5 * (sxx + syy) - root);
                if lmin <= 3.0 * noise {
                    let (u, w) = (Vector2::new(sxy, lmax - sxx), Vector2::new(lmax - syy, sxy));
                    let v = if u.norm_squared() >= w.norm_squared() {
                        u
                    } else {
                        w
                    };
                    let len = v.norm();
                    if len > 0.0 {
                        let t = v / len;
                        self.seg_tangent[k] = if t.dot(&seg) < 0.0 { -t } else { t };
                    }
                    break;
                }
                half *= 0.5;
            }
        }
    }

    /// Closest reference segment to `q` within `gate` (m): (segment, unclamped s, distance²).
    ///
    /// Two walkers leave the bearing of `q` in the angular index, one each way, and stop when no
    /// vertex further out can be closer than the best so far: a vertex at angular distance δ
    /// from `q` (about the origin) is at least `|q| sin δ` away (`|q|` beyond 90°). Every segment
    /// not yet tested has both endpoints beyond the walkers (its vertices' segments are tested
    /// when a vertex is visited), so the bound covers it once δ exceeds the largest angle a
    /// segment subtends.
    fn closest_segment(
        &self,
        q: &Vector2<f64>,
        gate: f64,
        hint: &std::cell::Cell<usize>,
    ) -> Option<(usize, f64, f64)> {
        let n = self.order.len();
        if n == 0 {
            return None;
        }
        let rho2 = q.norm_squared();
        let alpha = fast_atan2(q.y, q.x);
        let mut best: Option<(usize, f64, f64)> = None;
        let mut best_d2 = gate * gate;
        let span = self.seg_span_max;
        let segs = &self.seg_geom[..n];
        let visit = |idx: usize, best: &mut Option<(usize, f64, f64)>, best_d2: &mut f64| {
            let v = self.order[idx] as usize;
            // The segments on both sides of vertex v.
            let k0 = v.saturating_sub(1);
            for (k, g) in segs[k0..=v].iter().enumerate().map(|(j, g)| (k0 + j, g)) {
                if !g.joined {
                    continue;
                }
                let (d2, s) = segment_distance2(q, &g.a, &g.dir, g.len);
                if d2 < *best_d2 || (d2 == *best_d2 && best.is_some_and(|b| k < b.0)) {
                    *best_d2 = d2;
                    *best = Some((k, s, d2));
                }
            }
        };
        let done = |idx: usize, best_d2: f64| {
            // True angular distance ≥ the approximate one less both angles' errors.
            let d = wrap_angle(self.sorted_angle[idx] - alpha).abs() - 2.0 * FAST_ATAN2_ERROR;
            if d < span {
                return false;
            }
            // sin d ≥ d − d³/6 on [0, π/2].
            let lb2 = if d >= 0.5 * PI {
                rho2
            } else {
                rho2 * (d - d * d * d / 6.0).powi(2)
            };
            lb2 >= best_d2
        };
        // Where alpha falls in the index: a short walk from the previous query's position (the
        // current points come in bearing order), else a binary search.
        let mut start = hint.get().min(n);
        let sa = &self.sorted_angle;
        let mut steps = 0;
        loop {
            if start > 0 && sa[start - 1] >= alpha {
                start -= 1;
            } else if start < n && sa[start] < alpha {
                start += 1;
            } else {
                break;
            }
            steps += 1;
            if steps > 8 {
                start = sa.partition_point(|&a| a < alpha);
                break;
            }
        }
        hint.set(start);
        // The walkers' indices, wrapped around the index without a division per step.
        let mut right = if start == n { 0 } else { start };
        let mut left = if start == 0 { n - 1 } else { start - 1 };
        let (mut right_open, mut left_open) = (true, true);
        let mut visited = 0;
        while visited < n && (right_open || left_open) {
            if right_open {
                if done(right, best_d2) {
                    right_open = false;
                } else {
                    visit(right, &mut best, &mut best_d2);
                    right = if right + 1 == n { 0 } else { right + 1 };
                    visited += 1;
                }
            }
            if left_open && visited < n {
                if done(left, best_d2) {
                    left_open = false;
                } else {
                    visit(left, &mut best, &mut best_d2);
                    left = if left == 0 { n - 1 } else { left - 1 };
                    visited += 1;
                }
            }
        }
        best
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

        let mut x = Vector3::new(initial_guess.x, initial_guess.y, initial_guess.phi);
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

    /// One pass at estimate `x`: new correspondences within `gate` (with the χ² gate when
    /// `chi2_active`), or, when `frozen`, the pairs of the previous pass kept as they are.
    fn accumulate(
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
    fn pair_terms(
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

/// Vertex `k` and segment `k` (from vertex k to k + 1) of the reference, packed.
#[derive(Debug, Clone, Copy)]
struct SegGeom {
    a: Vector2<f64>,
    dir: Vector2<f64>,
    len: f64,
    joined: bool,
}

/// The contribution of one pair to the normal equations.
struct PairTerms {
    information: Matrix3<f64>,
    gradient: Vector3<f64>,
    chi2: f64,
    dist2: f64,
}

/// Normal equations and statistics of one pass.
#[derive(Debug, Clone, Copy, Default)]
struct Accumulated {
    information: Matrix3<f64>,
    gradient: Vector3<f64>,
    pairs: usize,
    chi2: f64,
    dist2: f64,
    radius2: f64,
}

impl Accumulated {
    #[inline]
    fn add(&mut self, t: &PairTerms, q: &Vector2<f64>) {
        self.information += t.information;
        self.gradient += t.gradient;
        self.pairs += 1;
        self.chi2 += t.chi2;
        self.dist2 += t.dist2;
        self.radius2 += q.norm_squared();
    }
}

/// Eigen-analysis of the information in scaled coordinates.
struct Analysis {
    /// Scaled information `D Λ D`, `D = diag(1, 1, 1/ρ)`, as eigenvalues and eigenvectors.
    values: Vector3<f64>,
    vectors: Matrix3<f64>,
    /// Eigenvalues at or above this are observable.
    floor: f64,
    scale: f64,
    degenerate: bool,
    weakest: Vector3<f64>,
    ratio: f64,
}

fn analyse(acc: &Accumulated, degeneracy_ratio: f64) -> Option<Analysis> {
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
    fn unscale(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1.0 / self.scale))
    }

    /// Gauss–Newton step `Λ⁻¹ g` restricted to the observable eigen-directions.
    fn step(&self, gradient: &Vector3<f64>) -> Vector3<f64> {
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
    fn covariance(&self, sigma: f64) -> Matrix3<f64> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_validation_catches_bad_values() {
        assert!(WlsmConfig::default().validate().is_ok());
        let bad = [
            WlsmConfig {
                max_iterations: 0,
                ..Default::default()
            },
            WlsmConfig {
                gate_final_m: f64::NAN,
                ..Default::default()
            },
            WlsmConfig {
                gate_initial_m: 0.01,
                ..Default::default()
            },
            WlsmConfig {
                gate_shrink: 1.5,
                ..Default::default()
            },
            WlsmConfig {
                chi2_gate_probability: 1.0,
                ..Default::default()
            },
            WlsmConfig {
                covariance_inflation: 0.5,
                ..Default::default()
            },
            WlsmConfig {
                degeneracy_ratio: 0.0,
                ..Default::default()
            },
            WlsmConfig {
                min_pairs: 2,
                ..Default::default()
            },
        ];
        for c in bad {
            assert!(c.validate().is_err(), "{c:?}");
            assert!(Matcher::new(c, 10).is_err());
        }
        assert!(Matcher::new(WlsmConfig::default(), 0).is_err());
    }

    #[test]
    fn fast_atan2_is_accurate() {
        let mut worst: f64 = 0.0;
        for i in 0..20000 {
            let a = -PI + 2.0 * PI * (i as f64 + 0.5) / 20000.0;
            for r in [1e-3, 1.0, 30.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                worst = worst.max(wrap_angle(fast_atan2(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst < 0.1 * FAST_ATAN2_ERROR, "worst error {worst}");
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
        assert!((fast_atan2(0.0, -1.0) - PI).abs() < 1e-12);
        assert!((fast_atan2(1.0, 0.0) - 0.5 * PI).abs() < 1e-5);
    }

    #[test]
    fn segment_distance_is_the_point_to_segment_distance() {
        let a = Vector2::new(1.0, 0.0);
        let t = Vector2::new(0.0, 1.0);
        let (d2, s) = segment_distance2(&Vector2::new(1.5, 0.5), &a, &t, 2.0);
        assert!((d2 - 0.25).abs() < 1e-12 && (s - 0.25).abs() < 1e-12);
        let (d2, s) = segment_distance2(&Vector2::new(1.0, 3.0), &a, &t, 2.0);
        assert!((d2 - 1.0).abs() < 1e-12 && (s - 1.5).abs() < 1e-12);
    }

    #[test]
    fn step_and_covariance_invert_a_regular_information() {
        let m = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let acc = Accumulated {
            information: m,
            gradient: Vector3::new(1.0, -2.0, 0.5),
            pairs: 10,
            radius2: 40.0,
            ..Default::default()
        };
        let a = analyse(&acc, 1e-6).unwrap();
        assert!(!a.degenerate);
        let inv = m.try_inverse().unwrap();
        assert!((a.covariance(1.0) - inv).norm() < 1e-10);
        assert!((a.step(&acc.gradient) - inv * acc.gradient).norm() < 1e-10);
    }

    #[test]
    fn a_null_direction_is_flagged_and_left_alone() {
        // No information along x at all.
        let m = Matrix3::new(0.0, 0.0, 0.0, 0.0, 3.0, 0.2, 0.0, 0.2, 2.0);
        let acc = Accumulated {
            information: m,
            gradient: Vector3::new(1.0, -2.0, 0.5),
            pairs: 10,
            radius2: 10.0,
            ..Default::default()
        };
        let a = analyse(&acc, 1e-3).unwrap();
        assert!(a.degenerate);
        assert!(a.weakest[0] > 0.999);
        assert!(a.step(&acc.gradient)[0].abs() < 1e-12);
        let c = a.covariance(1.0);
        assert!(c[(0, 0)] >= 1.0);
        assert!(c.iter().all(|v| v.is_finite()));
    }
}
