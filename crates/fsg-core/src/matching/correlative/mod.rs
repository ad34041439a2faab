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

mod config;
mod field;
mod refine;
mod search;
#[cfg(test)]
mod tests;

use nalgebra::{Matrix2, Matrix3, Vector2};

use crate::geometry::Pose2;
use crate::ConfigError;
use field::Field;
use refine::{line_model, MIN_LINE_NEIGHBOURS};

pub use config::LoopMatcherConfig;

use config::rotation_capacity;
use search::Candidate;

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
