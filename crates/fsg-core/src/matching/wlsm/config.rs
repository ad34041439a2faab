//! The configuration of the matcher and its validation.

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
    pub(super) fn dof(self) -> u32 {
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

pub(super) fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

impl WlsmConfig {
    /// Checks that every parameter is in its domain.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_convergence()?;
        self.validate_gates()?;
        self.validate_polyline()?;
        self.validate_counts_and_covariance()?;
        Ok(())
    }

    /// The iteration count and the convergence tolerances.
    fn validate_convergence(&self) -> Result<(), ConfigError> {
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
        Ok(())
    }

    /// The association gates and the coarse passes.
    fn validate_gates(&self) -> Result<(), ConfigError> {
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
        Ok(())
    }

    /// The polyline of the reference: its gaps and the tangent window.
    fn validate_polyline(&self) -> Result<(), ConfigError> {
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
        Ok(())
    }

    /// The least points and pairs, and the covariance's inflation and degeneracy floor.
    fn validate_counts_and_covariance(&self) -> Result<(), ConfigError> {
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
