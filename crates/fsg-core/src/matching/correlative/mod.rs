//! Loop-closure matching between local maps for hierarchical SLAM (Estrada, Neira and Tardós,
//! T-RO 2005): find `x_ref_query`, the base of a newly closed local map seen from the base of an
//! older one, from their point clouds and a rough guess from the global level.
//!
//! # Algorithm
//!
//! 1. **Reference** ([`LoopMatcher::set_reference`]): the reference points (base frame of the
//!    older map, m) are rasterised into a grid of `resolution_m` cells over
//!    `[−extent_m, extent_m)²`: every cell keeps its nearest reference point (within
//!    `max(correspondence_m, 3 sigma_m)`) and a likelihood `255 exp(−d²/2σ²)` of the distance
//!    `d` to it (Olson, "Real-time correlative scan matching", ICRA 2009, §III). Above it a
//!    pyramid of max-pooled grids: level `k` holds the maximum over the `2^k × 2^k` block of
//!    cells starting at each cell (Hess, Kohler, Rapp and Andor, ICRA 2016, §V-B). Every
//!    reference point also gets a local surface model: a line through its neighbourhood's
//!    centroid when the neighbourhood is line-like, none otherwise (see `refine`).
//! 2. **Search** ([`LoopMatcher::match_points`]): an exhaustive correlative search over the
//!    window `guess ⊕ (±search_xy_m, ±search_phi_rad)`, the translations on the fine grid and the
//!    rotations at the step `δθ = resolution_m / d_max` (`d_max` the largest query range; the
//!    farthest point then moves by at most one cell per step, Hess et al. eq. (7)), solved exactly
//!    by depth-first branch and bound over the pyramid: the score of a block of translations at
//!    level `k`, `Σ_i M_k(cell_i + offset)`, bounds the score of every translation in it
//!    (Hess et al. §V-A). The result is the best discrete pose of the likelihood-field score.
//! 3. **Refinement**: Gauss–Newton on the point-to-line residuals of the query points against
//!    the reference lines (associations by the nearest-point grid within `correspondence_m`,
//!    then residuals beyond `max(3 s, 2.5 cm)` dropped, `s` the residual σ of the previous
//!    pass), from the discrete optimum, to sub-cell accuracy. Corners and isolated points get
//!    no model: a point-to-point pair on a sampled surface claims information along it (the
//!    samples of the two clouds differ), which biased the matches in the tests.
//! 4. **Covariance**: `C = (κ⁻¹ s⁻² Σ H_iᵀ W_i H_i + Λ_w)⁻¹ + C_distortion`, differential.
//!    * `s²` the residual variance of the final pairs and κ = `covariance_inflation` the
//!      measured optimism of treating the pairs as independent;
//!    * `Λ_w` the information of the search window (variance `a²/3` of a uniform over a
//!      half-width `a`), centred on the search's optimum: the search located the match to
//!      within the window. Along unobservable directions the information of the data is removed
//!      (`degeneracy_ratio`, in scaled coordinates `(x, y, ρφ)`): in a featureless corridor the
//!      estimate along it stays the search's and its covariance is the window's;
//!    * `C_distortion`: the local maps are not rigid (their scans carry pose errors correlated
//!      over whole scans, which no count of pairs averages away): the excess residual variance
//!      `s² − point_sigma_m²` as a displacement `diag(v, v, v/ρ²)` of the query map, plus the
//!      caller's `2 diag(map_sigma_m², map_sigma_m², map_sigma_rad²)`.
//!
//!    The covariance is **differential** (SPmodel, §3.2): the true `x_ref_query` is
//!    `pose ⊕ d`, `d ~ N(0, C)`, `d` in the query frame.
//! 5. **Score**: the fraction of query points within `inlier_distance_m` of a reference point at
//!    the refined pose, in [0, 1]; the caller rejects closures below
//!    [`LoopMatcherConfig::min_score`].
//!
//! Everything is allocated in [`LoopMatcher::new`]; `set_reference` and `match_points`
//! allocate nothing.

mod field;
mod refine;

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use crate::geometry::{j2_compose, symmetrize3, Pose2};
use crate::ConfigError;
use field::Field;
use refine::{line_model, Normal, MIN_LINE_NEIGHBOURS};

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
const MAX_CELLS: f64 = 12_000.0;

impl LoopMatcherConfig {
    /// Checks every parameter's domain.
    pub fn validate(&self) -> Result<(), ConfigError> {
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
    fn window_cells(&self) -> i32 {
        (self.search_xy_m / self.resolution_m).round() as i32
    }

    /// Number of pyramid levels: the top block spans about the window's half-width, so that the
    /// top level has 2–3 candidates per axis.
    fn levels(&self) -> usize {
        let w = self.window_cells().max(1) as f64;
        (1 + w.log2().ceil() as usize).clamp(1, 8)
    }
}

/// Half the number of rotations at most: `d_max` is clamped to `extent_m`.
fn rotation_half_capacity(c: &LoopMatcherConfig) -> usize {
    (c.search_phi_rad * c.extent_m / c.resolution_m).ceil() as usize
}

fn rotation_capacity(c: &LoopMatcherConfig) -> usize {
    2 * rotation_half_capacity(c) + 1
}

/// A loop-closure match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopMatch {
    /// `x_ref_query`: the query frame seen from the reference frame (m, rad).
    pub pose: Pose2,
    /// Differential covariance of `pose` (m², m·rad, rad²): the true location is `pose ⊕ d`
    /// with `d` in the query frame (SPmodel, §3.2).
    pub covariance: Matrix3<f64>,
    /// Fraction of the query points within `inlier_distance_m` of a reference point at `pose`,
    /// in [0, 1].
    pub score: f64,
    /// Number of those inlier query points.
    pub inliers: usize,
    /// Normalised likelihood-field score of the best discrete pose of the search, in [0, 1]
    /// (Olson's correlation score: mean of `exp(−d²/2σ²)` over the query points).
    pub likelihood: f64,
    /// Standard deviation of one residual at `pose`, estimated from the refinement (m).
    pub residual_sigma_m: f64,
    /// Gauss–Newton iterations of the refinement.
    pub iterations: usize,
    /// Number of unobservable directions found (0 normally; 1 in a featureless corridor): the
    /// covariance along them is the search window's.
    pub degenerate: usize,
}

/// Why a match failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopError {
    /// Fewer points than `min_points` (the reference: inside the field).
    TooFewPoints,
    /// More points than the configured capacity (`max_reference_points`,
    /// `max_query_points`).
    TooManyPoints,
    /// A point or the guess is NaN or infinite.
    NotFinite,
    /// `match_points` before a successful `set_reference`.
    NoReference,
    /// No query point lands near the reference anywhere in the window.
    NoOverlap,
    /// The search's best pose lies on the border of the window (translation or rotation): the
    /// score still rises outward, so the window holds no peak, only the slope of one outside
    /// it or of a look-alike place (a corridor's next door).
    WindowEdge,
    /// The refinement left the search's optimum by more than `correspondence_m` at the query
    /// points (translation plus rotation at their RMS range): it slid into another minimum,
    /// as along a corridor, and the search's evidence no longer backs the pose.
    Unstable,
}

impl std::fmt::Display for LoopError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LoopError::TooFewPoints => write!(f, "too few usable points (min_points)"),
            LoopError::TooManyPoints => write!(f, "more points than the configured capacity"),
            LoopError::NotFinite => write!(f, "a point or the guess is not finite"),
            LoopError::NoReference => write!(f, "no reference cloud set"),
            LoopError::NoOverlap => {
                write!(f, "the query does not overlap the reference in the window")
            }
            LoopError::WindowEdge => write!(f, "the best match lies on the search window's border"),
            LoopError::Unstable => {
                write!(
                    f,
                    "the refinement left the search's optimum (another minimum)"
                )
            }
        }
    }
}

impl std::error::Error for LoopError {}

/// A node of the branch and bound: a block of `2^level` translations at one rotation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Candidate {
    score: u32,
    rot: u32,
    ix: i32,
    iy: i32,
}

/// Best first; ties by rotation then offsets (deterministic).
fn by_score(a: &Candidate, b: &Candidate) -> std::cmp::Ordering {
    b.score
        .cmp(&a.score)
        .then(a.rot.cmp(&b.rot))
        .then(a.ix.cmp(&b.ix))
        .then(a.iy.cmp(&b.iy))
}

/// The loop-closure matcher (see the module docs).
#[derive(Debug, Clone)]
pub struct LoopMatcher {
    config: LoopMatcherConfig,
    field: Field,
    window: i32,
    /// The window of the current match (≤ the configured one): half-widths in fine cells, in
    /// metres and in radians.
    run_cells: i32,
    run_xy_m: f64,
    run_phi_rad: f64,
    /// Reference points inside the field (m).
    ref_points: Vec<Vector2<f64>>,
    /// Anchor of each reference point's model: the neighbourhood centroid of a line, the point
    /// itself otherwise (m).
    ref_anchor: Vec<Vector2<f64>>,
    /// Weight of each model (`n nᵀ` or `I`).
    ref_w: Vec<Matrix2<f64>>,
    /// Rank of each weight (1 line, 2 point, 0 no model).
    ref_rank: Vec<u8>,
    /// Buckets of side `normal_radius_m` for the neighbourhoods: start offsets (`nb² + 1`) and
    /// the point indices sorted by bucket.
    bucket_start: Vec<u32>,
    bucket_items: Vec<u32>,
    nb: usize,
    /// For every rotation of the search (`max_query_points` slots each), the distinct padded
    /// fine cells of the query points that some translation of the window brings into the
    /// field, as indices into the stored pyramid grids at offset (−window, −window)...
    cell_index: Vec<u32>,
    /// ... the number of query points in each (split at `u16::MAX`) ...
    cell_count: Vec<u16>,
    /// ... and the number of distinct cells of each rotation.
    rot_len: Vec<u32>,
    /// Per stored pyramid cell, 1 + the position of its entry in the rotation being built, or
    /// 0 (all 0 between rotations).
    mark: Vec<u32>,
    /// Top-level candidates of the branch and bound.
    top: Vec<Candidate>,
    has_reference: bool,
}

impl LoopMatcher {
    /// A matcher with every buffer allocated. With the defaults about 22 MB: the nearest-point
    /// grid with its squared distances (800² × 12 B), six pyramid levels with their zero
    /// border (951² B each), the marks of the query cells' deduplication (951² × 4 B), the
    /// query cells of 281 rotations (281 × 4000 × 6 B) and the reference models
    /// (20 000 × 65 B).
    pub fn new(config: LoopMatcherConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let levels = config.levels();
        let window = config.window_cells();
        // Kept cells are within the window of the grid and offsets within the window: 2 windows.
        let field = Field::new(
            config.resolution_m,
            config.extent_m,
            levels,
            2 * window as usize,
        );
        let cells = field.wb * field.wb;
        let nb = (2.0 * config.extent_m / config.normal_radius_m).ceil() as usize;
        let top_axis = (2 * window as usize) / (1usize << (levels - 1)) + 1;
        let n_rot = rotation_capacity(&config);
        Ok(LoopMatcher {
            field,
            window,
            run_cells: window,
            run_xy_m: config.search_xy_m,
            run_phi_rad: config.search_phi_rad,
            ref_points: Vec::with_capacity(config.max_reference_points),
            ref_anchor: Vec::with_capacity(config.max_reference_points),
            ref_w: Vec::with_capacity(config.max_reference_points),
            ref_rank: Vec::with_capacity(config.max_reference_points),
            bucket_start: vec![0; nb * nb + 1],
            bucket_items: vec![0; config.max_reference_points],
            nb,
            cell_index: vec![0; n_rot * config.max_query_points],
            cell_count: vec![0; n_rot * config.max_query_points],
            rot_len: vec![0; n_rot],
            mark: vec![0; cells],
            top: Vec::with_capacity(n_rot * top_axis * top_axis),
            has_reference: false,
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LoopMatcherConfig {
        &self.config
    }

    /// Sets the reference cloud (points in the reference base frame, m). Points outside the
    /// field (`|x|, |y| ≥ extent_m`) are ignored.
    pub fn set_reference(&mut self, points: &[Vector2<f64>]) -> Result<(), LoopError> {
        self.has_reference = false;
        if points.len() > self.config.max_reference_points {
            return Err(LoopError::TooManyPoints);
        }
        if points.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return Err(LoopError::NotFinite);
        }
        self.ref_points.clear();
        for p in points {
            if self.field.contains(p) {
                self.ref_points.push(*p);
            }
        }
        if self.ref_points.len() < self.config.min_points {
            return Err(LoopError::TooFewPoints);
        }
        let radius = self.config.correspondence_m.max(3.0 * self.config.sigma_m);
        self.field
            .rasterise(&self.ref_points, radius, self.config.sigma_m);
        self.build_models();
        self.has_reference = true;
        Ok(())
    }

    fn bucket_of(&self, p: &Vector2<f64>) -> (usize, usize) {
        let b = self.config.normal_radius_m;
        let e = self.config.extent_m;
        let i = (((p.x + e) / b).floor().max(0.0) as usize).min(self.nb - 1);
        let j = (((p.y + e) / b).floor().max(0.0) as usize).min(self.nb - 1);
        (i, j)
    }

    /// Surface models of the reference points from their neighbourhoods (counting sort into
    /// buckets of side `normal_radius_m`, then the 3 × 3 buckets around each point).
    fn build_models(&mut self) {
        let nb = self.nb;
        self.bucket_start.fill(0);
        for k in 0..self.ref_points.len() {
            let (i, j) = self.bucket_of(&self.ref_points[k]);
            self.bucket_start[j * nb + i + 1] += 1;
        }
        for b in 0..nb * nb {
            self.bucket_start[b + 1] += self.bucket_start[b];
        }
        // Fill using bucket_start as a running cursor, then shift back.
        for k in 0..self.ref_points.len() {
            let (i, j) = self.bucket_of(&self.ref_points[k]);
            let slot = &mut self.bucket_start[j * nb + i];
            self.bucket_items[*slot as usize] = k as u32;
            *slot += 1;
        }
        for b in (1..=nb * nb).rev() {
            self.bucket_start[b] = self.bucket_start[b - 1];
        }
        self.bucket_start[0] = 0;

        let r2 = self.config.normal_radius_m * self.config.normal_radius_m;
        self.ref_anchor.clear();
        self.ref_w.clear();
        self.ref_rank.clear();
        for k in 0..self.ref_points.len() {
            let p = self.ref_points[k];
            let (bi, bj) = self.bucket_of(&p);
            let (mut n, mut sum, mut sq) = (0u32, Vector2::zeros(), Matrix2::zeros());
            for j in bj.saturating_sub(1)..=(bj + 1).min(nb - 1) {
                for i in bi.saturating_sub(1)..=(bi + 1).min(nb - 1) {
                    let b = j * nb + i;
                    for &q in &self.bucket_items
                        [self.bucket_start[b] as usize..self.bucket_start[b + 1] as usize]
                    {
                        let d = self.ref_points[q as usize] - p;
                        if d.norm_squared() <= r2 {
                            n += 1;
                            sum += d;
                            sq += d * d.transpose();
                        }
                    }
                }
            }
            // Too few neighbours: an isolated return (a wall at grazing incidence, far away)
            // defines no surface, and a point-to-point pair on it would claim information
            // along the wall. It stays in the likelihood field but pairs with nothing.
            if n < MIN_LINE_NEIGHBOURS {
                self.ref_anchor.push(p);
                self.ref_w.push(Matrix2::zeros());
                self.ref_rank.push(0);
                continue;
            }
            let mean = sum / n as f64;
            let scatter = sq / n as f64 - mean * mean.transpose();
            match line_model(&(p + mean), &scatter) {
                Some((anchor, w)) => {
                    self.ref_anchor.push(anchor);
                    self.ref_w.push(w);
                    self.ref_rank.push(1);
                }
                None => {
                    self.ref_anchor.push(p);
                    self.ref_w.push(Matrix2::zeros());
                    self.ref_rank.push(0);
                }
            }
        }
    }

    /// Matches a query cloud (points in the query base frame, m) against the reference, from
    /// `guess` of `x_ref_query`.
    pub fn match_points(
        &mut self,
        query: &[Vector2<f64>],
        guess: &Pose2,
    ) -> Result<LoopMatch, LoopError> {
        let (xy, phi) = (self.config.search_xy_m, self.config.search_phi_rad);
        self.match_points_within(query, guess, xy, phi)
    }

    /// [`Self::match_points`] within a window of half-widths `search_xy_m` (m, per axis) and
    /// `search_phi_rad` (rad) around the guess, each clamped to the configured one (the buffers'
    /// capacity) and to at least one cell / zero. The search stays exact; the window term of the
    /// covariance is this window's.
    pub fn match_points_within(
        &mut self,
        query: &[Vector2<f64>],
        guess: &Pose2,
        search_xy_m: f64,
        search_phi_rad: f64,
    ) -> Result<LoopMatch, LoopError> {
        if !(search_xy_m.is_finite() && search_phi_rad.is_finite()) {
            return Err(LoopError::NotFinite);
        }
        let res = self.config.resolution_m;
        self.run_cells = ((search_xy_m / res).round() as i32).clamp(1, self.window.max(1));
        self.run_xy_m = (self.run_cells as f64 * res).min(self.config.search_xy_m);
        if self.run_cells == self.window {
            self.run_xy_m = self.config.search_xy_m;
        }
        self.run_phi_rad = search_phi_rad.clamp(0.0, self.config.search_phi_rad);
        if !self.has_reference {
            return Err(LoopError::NoReference);
        }
        if query.len() > self.config.max_query_points {
            return Err(LoopError::TooManyPoints);
        }
        if !guess.is_finite() || query.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return Err(LoopError::NotFinite);
        }
        if query.len() < self.config.min_points {
            return Err(LoopError::TooFewPoints);
        }
        let guess = Pose2::new(guess.x, guess.y, guess.phi);
        let (discrete, best, edge) = self.search(query, &guess).ok_or(LoopError::NoOverlap)?;
        if edge {
            return Err(LoopError::WindowEdge);
        }
        let (pose, covariance, sigma, iterations, degenerate, rho) =
            self.refine(query, &discrete).ok_or(LoopError::NoOverlap)?;
        let moved = discrete.between(&pose);
        if moved.x.hypot(moved.y) + moved.phi.abs() * rho > self.config.correspondence_m {
            return Err(LoopError::Unstable);
        }
        let inliers = self.inliers(query, &pose);
        Ok(LoopMatch {
            pose,
            covariance,
            score: inliers as f64 / query.len() as f64,
            inliers,
            likelihood: best as f64 / (255.0 * query.len() as f64),
            residual_sigma_m: sigma,
            iterations,
            degenerate,
        })
    }

    /// The branch-and-bound correlative search: the best discrete pose, its score (sum of
    /// 0..=255 likelihoods) and whether it lies on the window's border, or `None` when nothing
    /// scores.
    fn search(&mut self, query: &[Vector2<f64>], guess: &Pose2) -> Option<(Pose2, u32, bool)> {
        let res = self.config.resolution_m;
        let ext = self.config.extent_m;
        let d_max = query
            .iter()
            .map(|p| p.norm())
            .fold(0.0f64, f64::max)
            .clamp(res, ext);
        let phi_w = self.run_phi_rad;
        let n_half =
            ((phi_w * d_max / res).ceil() as usize).min(rotation_half_capacity(&self.config));
        let step = if n_half > 0 {
            phi_w / n_half as f64
        } else {
            0.0
        };
        let n_rot = 2 * n_half + 1;
        let pad = self.field.pad as i64;
        // A padded cell c scores for some offset of the window [−w, w] iff −w ≤ c < wp + w;
        // the others add 0 to every score and are left out.
        let (lo, hi) = (
            -self.window as i64,
            self.field.wp as i64 + self.window as i64,
        );
        // Stored index of padded cell (x, y) at offset (−w, −w): the border is 2w.
        let (wb, w) = (self.field.wb, self.window as usize);
        let cap = self.config.max_query_points;
        for r in 0..n_rot {
            let phi = guess.phi + (r as f64 - n_half as f64) * step;
            let x = Pose2 {
                x: guess.x,
                y: guess.y,
                phi,
            };
            let index = &mut self.cell_index[r * cap..(r + 1) * cap];
            let count = &mut self.cell_count[r * cap..(r + 1) * cap];
            let mut len = 0usize;
            for p in query {
                let t = x.transform_point(p);
                let ci = floor_i64((t.x + ext) / res).saturating_add(pad);
                let cj = floor_i64((t.y + ext) / res).saturating_add(pad);
                if !(ci >= lo && ci < hi && cj >= lo && cj < hi) {
                    continue;
                }
                // In [0, wb): ci + w ≥ 0 and ci + w < wp + 2w.
                let k = (cj + w as i64) as usize * wb + (ci + w as i64) as usize;
                // Points sharing a cell add the same likelihood to every score (integers: the
                // sums are exact in any order): one entry with a count.
                let m = &mut self.mark[k];
                if *m != 0 && count[*m as usize - 1] < u16::MAX {
                    count[*m as usize - 1] += 1;
                } else {
                    index[len] = k as u32;
                    count[len] = 1;
                    len += 1;
                    *m = len as u32;
                }
            }
            for &k in &index[..len] {
                self.mark[k as usize] = 0;
            }
            self.rot_len[r] = len as u32;
        }
        let levels = self.field.pyramid.len();
        let top_level = levels - 1;
        let d = 1i32 << top_level;
        let w = self.run_cells;
        self.top.clear();
        for r in 0..n_rot {
            let mut ix = -w;
            while ix <= w {
                let mut iy = -w;
                while iy <= w {
                    let score = self.score(top_level, r, ix, iy);
                    self.top.push(Candidate {
                        score,
                        rot: r as u32,
                        ix,
                        iy,
                    });
                    iy += d;
                }
                ix += d;
            }
        }
        self.top.sort_unstable_by(by_score);
        let mut best: Option<Candidate> = None;
        for k in 0..self.top.len() {
            let c = self.top[k];
            if c.score == 0 || best.is_some_and(|b| c.score <= b.score) {
                break;
            }
            self.branch(top_level, c, &mut best);
        }
        let b = best?;
        let phi = guess.phi + (b.rot as f64 - n_half as f64) * step;
        let edge = b.ix.abs() == w
            || b.iy.abs() == w
            || (n_half > 0 && (b.rot == 0 || b.rot as usize == n_rot - 1));
        Some((
            Pose2::new(
                guess.x + b.ix as f64 * res,
                guess.y + b.iy as f64 * res,
                phi,
            ),
            b.score,
            edge,
        ))
    }

    /// Depth-first branch and bound below candidate `c` of `level`.
    fn branch(&self, level: usize, c: Candidate, best: &mut Option<Candidate>) {
        if level == 0 {
            if best.is_none_or(|b| c.score > b.score) {
                *best = Some(c);
            }
            return;
        }
        let h = 1i32 << (level - 1);
        let mut kids = [c; 4];
        let mut n = 0;
        for (ax, ay) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let (ix, iy) = (c.ix + ax * h, c.iy + ay * h);
            if ix > self.run_cells || iy > self.run_cells {
                continue;
            }
            kids[n] = Candidate {
                score: self.score(level - 1, c.rot as usize, ix, iy),
                rot: c.rot,
                ix,
                iy,
            };
            n += 1;
        }
        let kids = &mut kids[..n];
        kids.sort_unstable_by(by_score);
        for k in kids.iter() {
            if k.score == 0 || best.is_some_and(|b| k.score <= b.score) {
                break;
            }
            self.branch(level - 1, *k, best);
        }
    }

    /// `Σ_i M_level(cell_i + (ix, iy))` over the query points at rotation `rot`, for
    /// `|ix|, |iy| ≤ window` (`M` is 0 outside the grid).
    #[inline]
    fn score(&self, level: usize, rot: usize, ix: i32, iy: i32) -> u32 {
        let g = &self.field.pyramid[level];
        let cap = self.config.max_query_points;
        let len = self.rot_len[rot] as usize;
        let index = &self.cell_index[rot * cap..rot * cap + len];
        let count = &self.cell_count[rot * cap..rot * cap + len];
        // The entries are at offset (−w, −w): shift by (ix + w, iy + w) ≥ 0.
        let w = self.window;
        let off = ((iy + w) as usize * self.field.wb + (ix + w) as usize) as u32;
        let mut s = 0u32;
        for (&k, &m) in index.iter().zip(count) {
            s += g[(k + off) as usize] as u32 * m as u32;
        }
        s
    }

    /// Normal equations of the pairs at `x`: pairs within `correspondence_m` of their nearest
    /// reference point whose residual `√(eᵀWe)` is at most [`RESIDUAL_GATE`]` × s` (`s` the
    /// residual σ of the previous pass): query points on surfaces the reference never saw pair
    /// with whatever lies near, and must not pull the estimate.
    fn normal(&self, query: &[Vector2<f64>], x: &Pose2, s: f64) -> Normal {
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
    fn pair(&self, x: &Pose2, p: &Vector2<f64>, s: f64) -> Option<usize> {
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
    fn prior(&self, x0: &Pose2, x: &Pose2) -> (Matrix3<f64>, Vector3<f64>) {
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
    fn refine(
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
    fn inliers(&self, query: &[Vector2<f64>], x: &Pose2) -> usize {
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

/// `⌊v⌋` of a finite `v`, saturated to the `i64` range: `f64::floor` is a libm call on
/// baseline x86-64, and this runs for every query point at every rotation of the search.
#[inline]
fn floor_i64(v: f64) -> i64 {
    let t = v as i64;
    // `t` truncates toward zero: one less for a negative non-integer.
    t.saturating_sub(((t as f64) > v) as i64)
}

/// Floor of the residual σ (m): the LMS 200's range resolution in millimetre mode; below it the
/// estimated residual variance says more about rounding than about the map.
pub const SIGMA_FLOOR_M: f64 = 0.001;

/// Gate of a pair's residual in units of the residual σ (3σ: a Gaussian keeps 99.7 %).
pub const RESIDUAL_GATE: f64 = 3.0;

/// Floor of the residual gate (m): with a gate of a few σ only, a weakly constrained direction
/// (a few walls across it) is trapped where its pairs agree, the disagreeing ones gated out.
/// 2.5 cm: several σ_r, half a cell.
const GATE_FLOOR: f64 = 0.025;

#[cfg(test)]
mod tests {
    use super::*;

    /// Points every 2 cm along the walls of a 6 × 4 m room with a box and a partition (m).
    fn room() -> Vec<Vector2<f64>> {
        let walls = [
            ((-3.0, -2.0), (3.0, -2.0)),
            ((3.0, -2.0), (3.0, 2.0)),
            ((3.0, 2.0), (-3.0, 2.0)),
            ((-3.0, 2.0), (-3.0, -2.0)),
            ((0.5, 0.5), (1.3, 0.5)),
            ((1.3, 0.5), (1.3, 1.0)),
            ((-1.5, -2.0), (-1.5, -0.8)),
        ];
        let mut v = Vec::new();
        for ((ax, ay), (bx, by)) in walls {
            let (a, b) = (Vector2::new(ax, ay), Vector2::new(bx, by));
            let n = ((b - a).norm() / 0.02) as usize;
            v.extend((0..n).map(|i| a + (b - a) * (i as f64 / n as f64)));
        }
        v
    }

    #[test]
    fn a_narrower_window_at_run_time_matches_a_matcher_built_with_it() {
        let narrow = LoopMatcherConfig {
            extent_m: 8.0,
            search_xy_m: 0.5,
            search_phi_rad: 0.2,
            max_reference_points: 2000,
            max_query_points: 2000,
            ..LoopMatcherConfig::default()
        };
        let wide = LoopMatcherConfig {
            search_xy_m: 3.0,
            search_phi_rad: 0.6,
            ..narrow
        };
        let r = room();
        let truth = Pose2::new(0.3, -0.2, 0.1);
        let q: Vec<_> = r
            .iter()
            .step_by(3)
            .map(|p| truth.inverse_transform_point(p))
            .collect();
        let (mut a, mut b) = (
            LoopMatcher::new(narrow).unwrap(),
            LoopMatcher::new(wide).unwrap(),
        );
        a.set_reference(&r).unwrap();
        b.set_reference(&r).unwrap();
        for guess in [Pose2::new(0.5, -0.1, 0.0), Pose2::new(0.1, 0.1, 0.2)] {
            let x = a.match_points(&q, &guess).unwrap();
            let y = b.match_points_within(&q, &guess, 0.5, 0.2).unwrap();
            assert!(
                x.pose.between(&y.pose).to_vector().norm() < 1e-9,
                "{x:?} {y:?}"
            );
            assert!((x.covariance - y.covariance).norm() < 1e-12);
            // The full window of the wide matcher finds the same place.
            let z = b.match_points(&q, &guess).unwrap();
            assert!(truth.between(&z.pose).to_vector().norm() < 0.02, "{z:?}");
        }
        assert_eq!(
            b.match_points_within(&q, &Pose2::IDENTITY, f64::NAN, 0.1),
            Err(LoopError::NotFinite)
        );
    }

    #[test]
    fn branch_and_bound_finds_the_exhaustive_optimum() {
        let config = LoopMatcherConfig {
            extent_m: 5.0,
            search_xy_m: 0.4,
            search_phi_rad: 0.15,
            max_reference_points: 2000,
            max_query_points: 2000,
            ..LoopMatcherConfig::default()
        };
        let mut m = LoopMatcher::new(config).unwrap();
        let r = room();
        m.set_reference(&r).unwrap();
        let truth = Pose2::new(0.3, -0.2, 0.1);
        // Every third reference point seen from the query frame.
        let q: Vec<_> = r
            .iter()
            .step_by(3)
            .map(|p| truth.inverse_transform_point(p))
            .collect();
        for guess in [
            Pose2::new(0.5, -0.1, 0.0),
            Pose2::new(0.1, 0.1, 0.2),
            Pose2::new(-1.0, 1.0, 1.0),
        ] {
            let (_, best, _) = m.search(&q, &guess).unwrap();
            // The same rotations as the search, every translation of the window.
            let d_max = q.iter().map(|p| p.norm()).fold(0.0f64, f64::max);
            let n_half = (config.search_phi_rad * d_max / config.resolution_m).ceil() as usize;
            // The plain definition: every query point's padded fine cell, 0 outside the grid.
            let w = m.window as i64;
            let step = config.search_phi_rad / n_half as f64;
            let (res, ext, pad) = (config.resolution_m, config.extent_m, m.field.pad as i64);
            let mut brute = 0;
            for rot in 0..2 * n_half + 1 {
                let x = Pose2::new(
                    guess.x,
                    guess.y,
                    guess.phi + (rot as f64 - n_half as f64) * step,
                );
                let cells: Vec<(i64, i64)> = q
                    .iter()
                    .map(|p| {
                        let t = x.transform_point(p);
                        (
                            ((t.x + ext) / res).floor() as i64 + pad,
                            ((t.y + ext) / res).floor() as i64 + pad,
                        )
                    })
                    .collect();
                for ix in -w..=w {
                    for iy in -w..=w {
                        let s: u32 = cells
                            .iter()
                            .map(|&(ci, cj)| m.field.level_at(0, ci + ix, cj + iy) as u32)
                            .sum();
                        // The deduplicated score at the same offset is the same sum.
                        assert_eq!(m.score(0, rot, ix as i32, iy as i32), s);
                        brute = brute.max(s);
                    }
                }
            }
            assert_eq!(best, brute, "guess {guess:?}");
        }
        // And the match itself lands on the truth.
        let res = m.match_points(&q, &Pose2::new(0.5, -0.1, 0.0)).unwrap();
        let e = res.pose.between(&truth);
        assert!(e.translation().norm() < 1e-3 && e.phi.abs() < 1e-4, "{e:?}");
        assert!(res.score > 0.99 && res.degenerate == 0);
    }

    #[test]
    fn integer_floor_is_the_floor() {
        for v in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999,
            -2.999,
            1e15 + 0.5,
            -1e15 - 0.5,
            4.5e15,
            -4.5e15,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN,
        ] {
            let f = v.floor();
            let want = if f >= i64::MAX as f64 {
                i64::MAX
            } else if f <= i64::MIN as f64 {
                i64::MIN
            } else {
                f as i64
            };
            assert_eq!(floor_i64(v), want, "{v}");
        }
    }

    #[test]
    fn unobservable_directions_are_removed_from_the_information() {
        // Pairs on two walls along x only: x is unobservable.
        let mut acc = Normal::zero();
        let w = Matrix2::new(0.0, 0.0, 0.0, 1.0);
        for i in 0..50 {
            let p = Vector2::new(-2.0 + 0.08 * i as f64, if i % 2 == 0 { 1.0 } else { -1.0 });
            acc.add(&Pose2::IDENTITY, &p, &(p + Vector2::new(0.0, 0.001)), &w, 1);
        }
        // A tiny spurious x component, as noisy normals give.
        acc.h[(0, 0)] += 1e-6 * acc.h[(1, 1)];
        let (h, g, removed, pg) = acc.observable(1e-3);
        assert_eq!(removed, 1);
        assert!(h[(0, 0)].abs() < 1e-9 * acc.h[(1, 1)] && (g[0]).abs() < 1e-12);
        // The observable part is kept: y and φ information, and the projection is idempotent.
        assert!((h[(1, 1)] - acc.h[(1, 1)]).abs() < 1e-6 * acc.h[(1, 1)]);
        assert!(((pg * pg) - pg).norm() < 1e-9);
    }
}
