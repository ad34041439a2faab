//! The configuration of the correlative matcher and its validation.

use crate::ConfigError;

/// Configuration of the loop matcher.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct LoopMatcherConfig {
    /// Fine cell size of the likelihood field and of the translation search (m). Default 0.05 m:
    /// Olson's and Cartographer's indoor resolution; the refinement then recovers the sub-cell
    /// part.
    pub resolution_m: f64,
    /// Width σ of the Gaussian likelihood field (m). Default 0.1 m: two cells, so that the
    /// discretised search (half a cell in translation, one cell of rotation at the farthest
    /// point) still lands on the peak, and a few times the σ_r ≈ 1–2 cm of the LMS 200 points.
    pub sigma_m: f64,
    /// Half-width of the translation window around the guess, per axis (m). Default 1.5 m: the
    /// drift of the global level after a long loop in an office building.
    pub search_xy_m: f64,
    /// Half-width of the rotation window around the guess (rad). Default 20°: the heading drift after such a loop.
    pub search_phi_rad: f64,
    /// Capacity of the reference cloud (points). Default 20 000: a local map of a few metres of
    /// travel holds a few thousand points; this leaves room for dense ones.
    pub max_reference_points: usize,
    /// Capacity of the query cloud (points). Default 4 000. The search buffer holds the query's
    /// cells for every rotation, `max_query_points × (2⌈search_phi_rad extent_m /
    /// resolution_m⌉ + 1) × 4` bytes (4.5 MB with the defaults).
    pub max_query_points: usize,
    /// Half-size of the reference field around the reference origin (m); reference points beyond
    /// are ignored. Default 20 m: local maps of the LMS 200 (8 m range) a few metres across fit
    /// with room for the query's offset; 800 × 800 cells at the default resolution.
    pub extent_m: f64,
    /// Distance to the nearest reference point within which a query point counts as an inlier
    /// of the score (m). Default 0.1 m: a few σ_r of the points plus the half-cell of the
    /// nearest-point grid, well below the spacing of distinct walls.
    pub inlier_distance_m: f64,
    /// Advised acceptance threshold on [`LoopMatch::score`] for the caller. Default 0.9: in
    /// `tests/tests/loopclose_matching.rs` revisits of the same stretch score 0.99–1.0, while a
    /// query from another corridor of the same office (same widths, similar recesses) or from
    /// another world, forced into the window, still scores up to 0.8: self-similar indoor
    /// places explain most of each other's points. Partial overlaps score their overlap
    /// fraction (0.5–0.7 in the tests) and are rejected at this threshold: a missed closure
    /// costs less than a wrong one.
    pub min_score: f64,
    /// Gate of the refinement's associations (m): farther pairs are ignored. Default 0.25 m: the
    /// discrete optimum is within half a cell and one rotation step of the likelihood peak,
    /// so true pairs are within a few cm; 0.25 m keeps those of a σ-wide peak off by a cell.
    pub correspondence_m: f64,
    /// Radius of the neighbourhood of a reference point for its surface model (m). Default
    /// 0.15 m: a few beams of a wall at the LMS 200's angular step, short enough to keep
    /// corners apart.
    pub normal_radius_m: f64,
    /// Fewest points in each cloud (reference points inside the field; query points). Default
    /// 20: fewer cannot make a trustworthy loop closure.
    pub min_points: usize,
    /// Maximum Gauss–Newton iterations of the refinement. Default 30 (it converges in 5–10).
    pub max_iterations: usize,
    /// Ratio `λ_min/λ_max` of the scaled information (`(x, y, ρφ)`, all in metres) below which
    /// a direction counts as unobservable (dimensionless): the data claim nothing along it, the
    /// estimate keeps the search's optimum there and the covariance is the window's. Default 1e-3, as
    /// `WlsmConfig::degeneracy_ratio`: a standard deviation 30 times the best one. In a
    /// featureless corridor the noise of the estimated wall normals alone gives ratios near
    /// 1e-4 (normals of ±0.15 m of points with σ_r ≈ 4 mm tilt by ~0.01 rad).
    pub degeneracy_ratio: f64,
    /// Factor κ on the covariance of the data (dimensionless, ≥ 1): the information
    /// `s⁻² ΣHᵀWH` of independent pairs is optimistic, because query points pair with
    /// overlapping reference neighbourhoods (their anchors' and normals' errors are shared) and
    /// the residual σ is estimated. Default 2.4: the mean NEES / 3 measured once by Monte Carlo
    /// on rigid local maps of another world (`corridor-people`: 60 matches in 3 scenes, mean
    /// NEES 7.2, per scene 10.2 / 6.8 / 4.7; `tests/tests/loopclose_calibration.rs`, an ignored
    /// test) with the distortion term off, and checked, not re-tuned, by the NEES tests on the
    /// office (`tests/tests/loopclose_matching.rs`).
    pub covariance_inflation: f64,
    /// Typical displacement of the parts of a local map relative to its base (m, per axis): the
    /// local maps' own estimation error, which makes them non-rigid in a way the residuals
    /// cannot reveal (it is correlated over whole scans). Added for both maps,
    /// `2 diag(σ_m², σ_m², σ_θ²)`. Default 0 (rigid maps); the caller sets it from its local
    /// maps' covariance (e.g. half the final robot-pose covariance of a local map).
    pub map_sigma_m: f64,
    /// Typical rotation of the parts of a local map relative to its base (rad); see
    /// [`Self::map_sigma_m`]. Default 0.
    pub map_sigma_rad: f64,
    /// Standard deviation of a point of a rigid local map along its surface normal (m): the
    /// expected point-to-line residual σ without map distortion. A larger residual σ `s` is
    /// taken as distortion of the maps, and `s² − point_sigma_m²` is added to the covariance as
    /// a displacement of the query map (and `/ρ²` as its rotation, `ρ` the RMS range of the
    /// pairs). Default 0.004 m: σ_r of eq. (3) is 4.3–4.5 mm at 1–4 m, a little less along the
    /// normal of a wall seen obliquely; rigid simulated maps give `s` ≈ 3.5–4.5 mm. Set it
    /// large to turn the term off.
    pub point_sigma_m: f64,
}

impl Default for LoopMatcherConfig {
    fn default() -> Self {
        LoopMatcherConfig {
            resolution_m: 0.05,
            sigma_m: 0.1,
            search_xy_m: 1.5,
            search_phi_rad: 20f64.to_radians(),
            max_reference_points: 20_000,
            max_query_points: 4_000,
            extent_m: 20.0,
            inlier_distance_m: 0.1,
            min_score: 0.9,
            correspondence_m: 0.25,
            normal_radius_m: 0.15,
            min_points: 20,
            max_iterations: 30,
            degeneracy_ratio: 1e-3,
            covariance_inflation: 2.4,
            map_sigma_m: 0.0,
            map_sigma_rad: 0.0,
            point_sigma_m: 0.004,
        }
    }
}

/// Largest fine grid side (cells) plus window: the search stores cells as `i16`.
pub(super) const MAX_CELLS: f64 = 12_000.0;

impl LoopMatcherConfig {
    /// Checks every parameter's domain.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_search()?;
        self.validate_capacities()?;
        self.validate_scoring()?;
        self.validate_covariance()?;
        Ok(())
    }

    /// The field's resolution and extent, the likelihood's σ and the search window.
    fn validate_search(&self) -> Result<(), ConfigError> {
        let pos = |v: f64| v > 0.0 && v.is_finite();
        if !pos(self.resolution_m) {
            return Err(ConfigError::new(
                "loop.resolution_m",
                "must be finite and > 0",
            ));
        }
        if !pos(self.sigma_m) {
            return Err(ConfigError::new("loop.sigma_m", "must be finite and > 0"));
        }
        if !(self.search_xy_m >= 0.0 && self.search_xy_m.is_finite()) {
            return Err(ConfigError::new(
                "loop.search_xy_m",
                "must be finite and >= 0",
            ));
        }
        if !(self.search_phi_rad >= 0.0 && self.search_phi_rad <= std::f64::consts::PI) {
            return Err(ConfigError::new(
                "loop.search_phi_rad",
                "must be in [0, pi]",
            ));
        }
        if !pos(self.extent_m) {
            return Err(ConfigError::new("loop.extent_m", "must be finite and > 0"));
        }
        if 2.0 * self.extent_m / self.resolution_m > MAX_CELLS / 2.0
            || self.search_xy_m / self.resolution_m > MAX_CELLS / 4.0
        {
            return Err(ConfigError::new(
                "loop.extent_m",
                "the field (2 extent / resolution) must be at most 6000 cells and the window 3000",
            ));
        }
        Ok(())
    }

    /// The capacities of the reference and the query, and of the search buffer.
    fn validate_capacities(&self) -> Result<(), ConfigError> {
        if self.max_reference_points == 0 || self.max_reference_points > 10_000_000 {
            return Err(ConfigError::new(
                "loop.max_reference_points",
                "must be in 1..=10000000",
            ));
        }
        if self.max_query_points == 0 || self.max_query_points > 1_000_000 {
            return Err(ConfigError::new(
                "loop.max_query_points",
                "must be in 1..=1000000",
            ));
        }
        if rotation_capacity(self) * self.max_query_points > 100_000_000 {
            return Err(ConfigError::new(
                "loop.max_query_points",
                "query capacity times rotations of the window exceeds 1e8 (search buffer)",
            ));
        }
        Ok(())
    }

    /// The inlier distance and score, and the surface models of the refinement.
    fn validate_scoring(&self) -> Result<(), ConfigError> {
        let pos = |v: f64| v > 0.0 && v.is_finite();
        if !pos(self.inlier_distance_m) {
            return Err(ConfigError::new(
                "loop.inlier_distance_m",
                "must be finite and > 0",
            ));
        }
        if !(self.min_score >= 0.0 && self.min_score <= 1.0) {
            return Err(ConfigError::new("loop.min_score", "must be in [0, 1]"));
        }
        if !pos(self.correspondence_m) {
            return Err(ConfigError::new(
                "loop.correspondence_m",
                "must be finite and > 0",
            ));
        }
        if !pos(self.normal_radius_m) || self.normal_radius_m < self.resolution_m {
            return Err(ConfigError::new(
                "loop.normal_radius_m",
                "must be finite and >= resolution_m",
            ));
        }
        if self.min_points < 3 {
            return Err(ConfigError::new("loop.min_points", "must be >= 3"));
        }
        if !(self.degeneracy_ratio >= 0.0 && self.degeneracy_ratio < 1.0) {
            return Err(ConfigError::new(
                "loop.degeneracy_ratio",
                "must be in [0, 1)",
            ));
        }
        Ok(())
    }

    /// The covariance's inflation and map terms, and the refinement's iterations.
    fn validate_covariance(&self) -> Result<(), ConfigError> {
        if !(self.covariance_inflation >= 1.0 && self.covariance_inflation <= 1e6) {
            return Err(ConfigError::new(
                "loop.covariance_inflation",
                "must be in [1, 1e6]",
            ));
        }
        if !(self.map_sigma_m >= 0.0 && self.map_sigma_m.is_finite()) {
            return Err(ConfigError::new(
                "loop.map_sigma_m",
                "must be finite and >= 0",
            ));
        }
        if !(self.point_sigma_m >= 0.0 && self.point_sigma_m.is_finite()) {
            return Err(ConfigError::new(
                "loop.point_sigma_m",
                "must be finite and >= 0",
            ));
        }
        if !(self.map_sigma_rad >= 0.0 && self.map_sigma_rad.is_finite()) {
            return Err(ConfigError::new(
                "loop.map_sigma_rad",
                "must be finite and >= 0",
            ));
        }
        if self.max_iterations == 0 || self.max_iterations > 1000 {
            return Err(ConfigError::new(
                "loop.max_iterations",
                "must be in 1..=1000",
            ));
        }
        Ok(())
    }

    /// Search window in fine cells (half-width).
    pub(super) fn window_cells(&self) -> i32 {
        (self.search_xy_m / self.resolution_m).round() as i32
    }

    /// Number of pyramid levels: the top block spans about the window's half-width, so that the
    /// top level has 2–3 candidates per axis.
    pub(super) fn levels(&self) -> usize {
        let w = self.window_cells().max(1) as f64;
        (1 + w.log2().ceil() as usize).clamp(1, 8)
    }
}

/// Half the number of rotations at most: `d_max` is clamped to `extent_m`.
pub(super) fn rotation_half_capacity(c: &LoopMatcherConfig) -> usize {
    (c.search_phi_rad * c.extent_m / c.resolution_m).ceil() as usize
}

pub(super) fn rotation_capacity(c: &LoopMatcherConfig) -> usize {
    2 * rotation_half_capacity(c) + 1
}
