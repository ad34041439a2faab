//! The fuzzy support grid (FSG) of the paper, section III.A, eqs. (5) and (6)
//! after Oriolo, Ulivi and Vendittelli (IEEE Trans. SMC-B 28(3), 1998; the paper's ref. [8]).
//!
//! Every cell holds two independent memberships: in the set of empty cells E and in the set of
//! occupied cells O. From them, with the **standard complement** `¬a = 1 − a` and the **min
//! t-norm** for ∩ (§4.3; Oriolo et al. are believed to use it, and it is the only t-norm that
//! is idempotent, so that `A ∩ A = A`):
//! ```text
//! A = E ∩ O            μ_A = min(μ_E, μ_O)                 ambiguous          (5)
//! I = ¬E ∩ ¬O          μ_I = min(1 − μ_E, 1 − μ_O)         indeterminate      (5)
//! S = O² ∩ ¬A ∩ ¬I     μ_S = min(μ_O², 1 − μ_A, 1 − μ_I)   support            (6)
//! ```
//!
//! ## Per-reading memberships (§4.1, reconstructed; §14 item 1)
//! For a reading of corrected range r with deviation σ_r, along the beam (distance ρ from the
//! sensor):
//! * **Occupied** `μ_O = k_O g_O(ρ)`, `g_O = 1 − ((ρ − r)/Δ_O)²` for `|ρ − r| < Δ_O`, with
//!   `Δ_O = b σ_r + c/2` (b the σ band, c the cell size), over the beam's footprint: the arc of
//!   angular width `w` (default the angular step Δφ, so that the footprints of consecutive beams
//!   tile the scan) at each ρ. The footprint is sampled at half a cell.
//! * **Empty** `μ_E = k_E g_E(ρ_out)` on the cells the beam's centre line traverses (an
//!   Amanatides–Woo DDA), with ρ_out the distance at which the beam leaves the cell: the whole
//!   cell must lie in front of the hit. The empty region stops a stand-off `Δ_E` short of the hit,
//!   `Δ_E = (b σ_r + √2 c)/cos φ_i,max`: at an incidence up to φ_i,max (70°, §2.1) the beam passes
//!   within a cell diagonal of the surface over that distance, so nearer cells may contain the
//!   surface itself. Before the stand-off, `g_E` tapers quadratically to 0 over one cell (the
//!   shape of the reconstruction), and is 1 before that.
//! * Near the sensor consecutive beams are closer than a cell: beam i starts its empty ray at
//!   `0.7 c / (2^(tz(i)+1) Δφ)` (tz = trailing zeros of i), so that the active rays are never
//!   more than 0.7 cells apart; every cell between two of them is still crossed (a cell is at
//!   least c wide in every direction), with far fewer visits.
//! * **No return** (no echo / out of range): E only, up to `no_return_range_m` (a dark surface
//!   may not return at long range), with `g_E = 1` on the cells wholly inside it.
//! * Other invalid readings (dazzle, too close, not finite) carry no information.
//!
//! ## Aggregation (eq. (5), §4.2) and forgetting
//! * Readings of one pose: `O^k = max_i O_i^k` (the standard union). Near the sensor one cell is
//!   crossed by tens of beams of the same scan; those are not independent evidence, and a Dombi
//!   union would empty every cell near the robot at every scan. The per-pose memberships are
//!   held quantised to 1/255 (one byte each), so that the per-scan working set stays in cache,
//!   and their Dombi generators come from a table. `E^k` is then restricted to
//!   `E^k ∩ ¬O^k` (min t-norm): within one pose, a cell that a beam hits is not declared empty by a
//!   neighbouring beam that grazes its corner.
//! * Across poses: `O ← O ∪ O^k`, `E ← E ∪ E^k` with the **Dombi union** of parameter λ. It is
//!   computed exactly in its additive form: with `z(a) = (a/(1 − a))^λ`,
//!   `U_λ(a, b) = z⁻¹(z(a) + z(b))`, so each cell stores `z` and the union is a sum.
//!   Default λ = 1 (the value Oriolo et al. used is not verified, §4.2; at λ = 1, z is the odds,
//!   ten readings of 0.2 give 0.714, and the union needs no power function).
//! * **Forgetting.** A pure union never decreases a membership, so stale evidence would live for
//!   as long as the cell stays in the window. Every update multiplies the stored z of every cell
//!   by `decay` (evidence fades geometrically in the Dombi generator domain, the dual of the
//!   union: `decay = 1` is the paper's pure union). A wall seen at every scan settles at
//!   `z = z(k_O)/(1 − decay)`; a place a person left loses its O evidence while the beams that
//!   now pass through it pile up E, so it becomes ambiguous at once (low S) and empty after a few
//!   time constants. The decay is applied lazily through one global scale factor, so an update
//!   costs only the cells it touches.
//!
//! ## Locality
//! The window is square, `2 × half_extent_m` wide, centred on the sensor at every update, and
//! moves by whole cells. Storage is a ring buffer indexed by the world cell index modulo the
//! window size, so evidence keeps its world position without copying; the rows or columns that
//! enter the window are cleared. Nothing is allocated after construction.
//!
//! ## Speed
//! The rays are walked in window cell units, with the ring slots of every column and row from
//! two small tables. The bulk of each empty ray (the cells it leaves before the taper, all at
//! k_E) is walked column by column along its major axis, one or two cells per column, without
//! the per-cell axis choice of a DDA (an unpredictable branch); the taper is walked cell by
//! cell. The occupied footprints' radial profile is tabulated at construction. The
//! integration test `frontend_grid_reference` checks the whole update against a plain
//! implementation of the model above on random scans (equal to 1e-5 with the same 1/255
//! quantisation; the quantisation's own effect bounded).

use nalgebra::Vector2;
use std::f64::consts::SQRT_2;

use crate::geometry::Pose2;
use crate::sensor::scan::Scan;
use crate::ConfigError;

/// Configuration of the fuzzy support grid.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct GridConfig {
    /// Cell size c (m). Default 0.05 m: an order of magnitude above σ_r of the LMS 200 (4–17 mm)
    /// and below the 0.5° beam spacing up to 5.7 m, so a wall makes a continuous chain of cells;
    /// 340 × 340 cells cover the 8 m mode.
    pub cell_size_m: f64,
    /// Half the side of the square window around the sensor (m). Default 8.5 m, at least the
    /// 8.18 m maximum range of the paper's 8 m mode; beyond the window the grid has no evidence
    /// and points there have zero support.
    pub half_extent_m: f64,
    /// Dombi union parameter λ (dimensionless, > 0). Default 1 (see the module docs).
    pub lambda: f64,
    /// Height k_O of one reading's occupancy (dimensionless, in (0, 1)). Default 0.2: one
    /// reading gives `μ_S ≤ 0.04`, and with the default decay about 16 consecutive hits are
    /// needed for `μ_S ≥ 0.6`. That is longer than a walking person's leg stays in one 5 cm cell
    /// (at most ~0.45 s, at the slow phase of the swing, in the simulator's gait model) and
    /// short enough for a wall to be supported half a second after it comes into view.
    pub k_occupied: f64,
    /// Height k_E of one reading's emptiness (dimensionless, in (0, 1)). Default 0.4: emptiness
    /// is seen by many beams and poses; k_E < k_O as in the reconstruction (§4.1).
    pub k_empty: f64,
    /// Band b of the range uncertainty in σ_r (dimensionless). Default 3, as the clustering.
    pub sigma_band: f64,
    /// Largest incidence of a valid reading, φ_i,max (deg), for the empty stand-off.
    /// Default 70°, the paper's value (§2.1).
    pub phi_i_max_deg: f64,
    /// Width of a beam's footprint as a multiple of the scan's angular step (dimensionless).
    /// Default 1: the footprints of consecutive beams tile the field of view.
    pub beam_width_factor: f64,
    /// Range up to which a no-return beam marks cells empty (m). Default 4 m: half the 8 m mode's
    /// range, where dark surfaces still return.
    pub no_return_range_m: f64,
    /// Factor applied to all evidence at every update (dimensionless, in (0, 1]). Default 0.98:
    /// a time constant of 50 updates, 1.3 s at the LMS 200's 37.5 Hz (0.5°). A wall seen at every
    /// scan settles at `z = z(k_O)/(1 − decay)` = 12.5 (μ_O = 0.93); a place a person left loses
    /// its support at once (its E rises) and its O falls below 0.5 after `ln z/−ln decay` ≈ 125
    /// updates (about 3 s). The evidence model is per update: at other scan rates scale both
    /// k_O and decay.
    pub decay: f64,
}

impl Default for GridConfig {
    fn default() -> Self {
        GridConfig {
            cell_size_m: 0.05,
            half_extent_m: 8.5,
            lambda: 1.0,
            k_occupied: 0.2,
            k_empty: 0.4,
            sigma_band: 3.0,
            phi_i_max_deg: 70.0,
            beam_width_factor: 1.0,
            no_return_range_m: 4.0,
            decay: 0.98,
        }
    }
}

/// Largest window side (cells), to bound the memory of a configuration.
pub const MAX_CELLS_PER_SIDE: usize = 4096;

/// The scan rate the default evidence parameters are set for (Hz): the LMS 200 at 0.5°.
pub const REFERENCE_RATE_HZ: f64 = 37.54;

impl GridConfig {
    /// The same evidence per second at another update rate `rate_hz` (Hz): the decay becomes
    /// `decay^(r₀/r)` (the same time constant) and each reading's Dombi generator is multiplied by
    /// `r₀/r` (the same evidence piled up per second), `r₀` = [`REFERENCE_RATE_HZ`]. A non-finite
    /// or non-positive rate returns the configuration unchanged.
    pub fn scaled_to_rate(&self, rate_hz: f64) -> GridConfig {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return *self;
        }
        let f = REFERENCE_RATE_HZ / rate_hz;
        let scale = |k: f64| {
            let z = (k / (1.0 - k)).powf(self.lambda) * f;
            let odds = z.powf(1.0 / self.lambda);
            (odds / (1.0 + odds)).min(0.999)
        };
        GridConfig {
            k_occupied: scale(self.k_occupied),
            k_empty: scale(self.k_empty),
            decay: self.decay.powf(f),
            ..*self
        }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.cell_size_m) {
            return Err(ConfigError::new(
                "grid.cell_size_m",
                "must be finite and > 0",
            ));
        }
        if !(pos(self.half_extent_m) && self.half_extent_m >= 2.0 * self.cell_size_m) {
            return Err(ConfigError::new(
                "grid.half_extent_m",
                "must be finite and ≥ two cells",
            ));
        }
        if self.cells_per_side() > MAX_CELLS_PER_SIDE {
            return Err(ConfigError::new(
                "grid.half_extent_m",
                "window larger than 4096 cells a side",
            ));
        }
        if !(pos(self.lambda) && self.lambda <= 100.0) {
            return Err(ConfigError::new("grid.lambda", "must be in (0, 100]"));
        }
        if !(self.k_occupied > 0.0 && self.k_occupied < 1.0) {
            return Err(ConfigError::new("grid.k_occupied", "must be in (0, 1)"));
        }
        if !(self.k_empty > 0.0 && self.k_empty < 1.0) {
            return Err(ConfigError::new("grid.k_empty", "must be in (0, 1)"));
        }
        if !(self.sigma_band.is_finite() && self.sigma_band >= 0.0) {
            return Err(ConfigError::new(
                "grid.sigma_band",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.phi_i_max_deg.is_finite()
            && self.phi_i_max_deg >= 0.0
            && self.phi_i_max_deg < 89.0)
        {
            return Err(ConfigError::new("grid.phi_i_max_deg", "must be in [0, 89)"));
        }
        if !(self.beam_width_factor.is_finite()
            && self.beam_width_factor >= 0.0
            && self.beam_width_factor <= 10.0)
        {
            return Err(ConfigError::new(
                "grid.beam_width_factor",
                "must be in [0, 10]",
            ));
        }
        if !(self.no_return_range_m.is_finite() && self.no_return_range_m >= 0.0) {
            return Err(ConfigError::new(
                "grid.no_return_range_m",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.decay > 0.0 && self.decay <= 1.0) {
            return Err(ConfigError::new("grid.decay", "must be in (0, 1]"));
        }
        Ok(())
    }

    /// Window side (cells).
    pub fn cells_per_side(&self) -> usize {
        (2.0 * self.half_extent_m / self.cell_size_m).ceil() as usize
    }
}

/// Why an update was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridError {
    /// The pose is not finite.
    NonFinitePose,
    /// The scan's mount or angular step is not finite.
    BadScan,
}

impl std::fmt::Display for GridError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GridError::NonFinitePose => write!(f, "the pose of the grid update is not finite"),
            GridError::BadScan => write!(f, "the scan's mount or angular step is not finite"),
        }
    }
}

impl std::error::Error for GridError {}

/// The memberships of one cell in the five sets (dimensionless, in [0, 1]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CellSets {
    /// μ_E, empty.
    pub empty: f64,
    /// μ_O, occupied.
    pub occupied: f64,
    /// μ_A = min(μ_E, μ_O), ambiguous.
    pub ambiguous: f64,
    /// μ_I = min(1 − μ_E, 1 − μ_O), indeterminate.
    pub indeterminate: f64,
    /// μ_S = min(μ_O², 1 − μ_A, 1 − μ_I), support, eq. (6).
    pub support: f64,
}

impl CellSets {
    /// The derived sets of eqs. (5), (6) from μ_E and μ_O.
    #[inline]
    pub fn from_memberships(empty: f64, occupied: f64) -> Self {
        let ambiguous = empty.min(occupied);
        let indeterminate = (1.0 - empty).min(1.0 - occupied);
        CellSets {
            empty,
            occupied,
            ambiguous,
            indeterminate,
            support: (occupied * occupied)
                .min(1.0 - ambiguous)
                .min(1.0 - indeterminate),
        }
    }
}

/// The Dombi union `U_λ(a, b) = 1 − 1/(1 + [(a/(1−a))^λ + (b/(1−b))^λ]^{1/λ})` (§4.2).
pub fn dombi_union(a: f64, b: f64, lambda: f64) -> f64 {
    if a >= 1.0 || b >= 1.0 {
        return 1.0;
    }
    let z = (a / (1.0 - a)).powf(lambda) + (b / (1.0 - b)).powf(lambda);
    1.0 - 1.0 / (1.0 + z.powf(1.0 / lambda))
}

/// The local fuzzy support grid. See the module documentation.
#[derive(Debug, Clone)]
pub struct FuzzyGrid {
    config: GridConfig,
    n: usize,
    cell: f64,
    inv_cell: f64,
    /// World cell index of the window's first column and row; `None` before the first update.
    origin: Option<[i64; 2]>,
    /// `origin mod n`: the ring slot of the window's first column and row.
    ring: [usize; 2],
    /// Stored Dombi generators `[E, O]` of every cell (interleaved: one cache line per cell
    /// visit); the true value is `stored × scale`.
    z: Vec<[f32; 2]>,
    scale: f64,
    /// Memberships `[E^k, O^k]` of the current pose, quantised to 1/255, and the cells they touch.
    pose: Vec<u16>,
    touched: Vec<u32>,
    touched_len: usize,
    lambda_is_one: bool,
    /// The Dombi generator of each quantised membership.
    lut: [f64; 256],
    /// Ring slot of each window column and of the start of each window row (see `Window`).
    col_slot: Vec<u32>,
    row_slot: Vec<u32>,
    /// The occupied footprints' radial samples, see `Window::profile`.
    profile: Vec<(f64, u8)>,
    updates: u64,
}

/// `⌊x⌋` for |x| < 2⁶³ without a libm call (the baseline x86-64 target has no rounding
/// instruction, and this runs for every footprint sample).
#[inline]
fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    i - i64::from((i as f64) > x)
}

/// `⌈x⌉` for 0 ≤ x < 2⁶³ (saturating; NaN and negative values give 0). Through i64: the
/// conversion to usize costs about twice as much on x86-64.
#[inline]
fn ceil_usize(x: f64) -> usize {
    let i = (x as i64).max(0);
    (i + i64::from((i as f64) < x)) as usize
}

/// Renormalise the lazy decay before the stored values grow past this factor.
const MIN_SCALE: f64 = 1e-20;

impl FuzzyGrid {
    /// A grid for a validated configuration; allocates all its memory here.
    pub fn new(config: GridConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let n = config.cells_per_side();
        let cells = n * n;
        let lambda_is_one = config.lambda == 1.0;
        let mut lut = [0.0; 256];
        for (q, z) in lut.iter_mut().enumerate().skip(1) {
            let mu = (q as f64 / 255.0).min(254.0 / 255.0);
            *z = (mu / (1.0 - mu)).powf(config.lambda);
        }
        Ok(FuzzyGrid {
            config,
            n,
            cell: config.cell_size_m,
            inv_cell: 1.0 / config.cell_size_m,
            origin: None,
            ring: [0; 2],
            z: vec![[0.0; 2]; cells],
            scale: 1.0,
            pose: vec![0; cells],
            // One spare entry: `mark` writes one past the touched cells.
            touched: vec![0; cells + 1],
            touched_len: 0,
            lambda_is_one,
            lut,
            col_slot: vec![0; n + 2],
            row_slot: vec![0; n + 2],
            profile: (0..(MAX_RADIAL + 1) * MAX_RADIAL)
                .map(|i| {
                    let (radial, j) = (i / MAX_RADIAL, i % MAX_RADIAL);
                    if j >= 1 && j < radial {
                        radial_sample(j, radial, config.k_occupied)
                    } else {
                        (0.0, 0)
                    }
                })
                .collect(),
            updates: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &GridConfig {
        &self.config
    }

    /// Number of updates so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        self.z.fill([0.0; 2]);
        self.scale = 1.0;
        self.origin = None;
    }

    /// The Dombi generator `z(μ) = (μ/(1 − μ))^λ`.
    #[cfg(test)]
    fn generator(&self, mu: f64) -> f64 {
        (mu / (1.0 - mu)).powf(self.config.lambda)
    }

    #[inline]
    fn membership(&self, stored: f32) -> f64 {
        let z = f64::from(stored) * self.scale;
        if z <= 0.0 {
            return 0.0;
        }
        let q = if self.lambda_is_one {
            z
        } else {
            z.powf(1.0 / self.config.lambda)
        };
        q / (1.0 + q)
    }

    #[inline]
    fn slot_of(&self, ix: i64, iy: i64) -> usize {
        let n = self.n as i64;
        (iy.rem_euclid(n) * n + ix.rem_euclid(n)) as usize
    }

    /// The window slot of a world point, if it is inside the window.
    #[inline]
    fn slot_at(&self, p: &Vector2<f64>) -> Option<usize> {
        let org = self.origin?;
        let (fx, fy) = (p.x * self.inv_cell, p.y * self.inv_cell);
        // Finite and far inside the i64 range (beyond ±1e15 cells it is outside any window).
        if !(fx.abs() < 1e15 && fy.abs() < 1e15) {
            return None;
        }
        let (ix, iy) = (floor_i64(fx), floor_i64(fy));
        let n = self.n as i64;
        if ix < org[0] || iy < org[1] || ix >= org[0] + n || iy >= org[1] + n {
            return None;
        }
        // Window-relative index plus the ring offset, without an integer division.
        let col = (ix - org[0]) as usize + self.ring[0];
        let row = (iy - org[1]) as usize + self.ring[1];
        let col = if col >= self.n { col - self.n } else { col };
        let row = if row >= self.n { row - self.n } else { row };
        Some(row * self.n + col)
    }

    fn set_origin(&mut self, org: [i64; 2]) {
        let n = self.n as i64;
        self.origin = Some(org);
        self.ring = [org[0].rem_euclid(n) as usize, org[1].rem_euclid(n) as usize];
    }

    /// The memberships of the cell holding world point `p`; a point outside the window has no
    /// evidence (μ_E = μ_O = 0, fully indeterminate).
    pub fn sets_at(&self, p: &Vector2<f64>) -> CellSets {
        match self.slot_at(p) {
            Some(s) => CellSets::from_memberships(
                self.membership(self.z[s][0]),
                self.membership(self.z[s][1]),
            ),
            None => CellSets::from_memberships(0.0, 0.0),
        }
    }

    /// μ_E of the cell holding world point `p` (dimensionless; 0 outside the window): the same
    /// as `sets_at(p).empty`, without computing the other sets.
    #[inline]
    pub fn empty_at(&self, p: &Vector2<f64>) -> f64 {
        self.slot_at(p)
            .map_or(0.0, |s| self.membership(self.z[s][0]))
    }

    /// μ_S of the cell holding world point `p` (dimensionless).
    #[inline]
    pub fn support_at(&self, p: &Vector2<f64>) -> f64 {
        self.sets_at(p).support
    }

    /// True when `μ_S ≥ tau` at world point `p` (the same as `support_at(p) >= tau`, with an
    /// early exit on `μ_O² < tau`, the common case for rejected points).
    #[inline]
    pub fn supports(&self, p: &Vector2<f64>, tau: f64) -> bool {
        let Some(s) = self.slot_at(p) else {
            return tau <= 0.0;
        };
        let o = self.membership(self.z[s][1]);
        if o * o < tau {
            return false;
        }
        CellSets::from_memberships(self.membership(self.z[s][0]), o).support >= tau
    }

    /// A read-only view of the window for output and plots.
    pub fn view(&self) -> GridView<'_> {
        GridView { grid: self }
    }

    /// Moves the window so that the sensor at `p` is in its central cell, clearing the rows and
    /// columns that enter it.
    fn recentre(&mut self, p: &Vector2<f64>) {
        let n = self.n as i64;
        let want = [
            (p.x * self.inv_cell).floor() as i64 - n / 2,
            (p.y * self.inv_cell).floor() as i64 - n / 2,
        ];
        let Some(org) = self.origin else {
            self.set_origin(want);
            return;
        };
        if (want[0] - org[0]).abs() >= n || (want[1] - org[1]).abs() >= n {
            self.z.fill([0.0; 2]);
            self.set_origin(want);
            return;
        }
        for axis in 0..2 {
            let d = want[axis] - org[axis];
            // World indices along `axis` that enter the window.
            let (lo, hi) = if d > 0 {
                (org[axis] + n, org[axis] + n + d)
            } else {
                (org[axis] + d, org[axis])
            };
            for w in lo..hi {
                let s = w.rem_euclid(n) as usize;
                if axis == 0 {
                    for row in 0..self.n {
                        self.z[row * self.n + s] = [0.0; 2];
                    }
                } else {
                    let r = s * self.n..(s + 1) * self.n;
                    self.z[r].fill([0.0; 2]);
                }
            }
        }
        self.set_origin(want);
    }

    /// One update, eq. (5): the readings of `scan`, taken with the robot at `pose_world`, are
    /// aggregated into `O^k`, `E^k` and united with the grid. Allocates nothing.
    pub fn update(&mut self, scan: &Scan, pose_world: &Pose2) -> Result<(), GridError> {
        if !pose_world.is_finite() {
            return Err(GridError::NonFinitePose);
        }
        if !(scan.mount.is_finite() && scan.angle_increment.is_finite()) {
            return Err(GridError::BadScan);
        }
        let sensor = pose_world.compose(&scan.mount);
        let o = sensor.translation();
        self.recentre(&o);
        // Forgetting: all stored evidence is multiplied by `decay` (lazily, by the scale).
        self.scale *= self.config.decay;
        if self.scale < MIN_SCALE {
            let s = self.scale as f32;
            self.z.iter_mut().for_each(|z| {
                z[0] *= s;
                z[1] *= s;
            });
            self.scale = 1.0;
        }
        let cfg = self.config;
        let c = self.cell;
        let cos_max = cfg.phi_i_max_deg.to_radians().cos();
        let width = cfg.beam_width_factor * scan.angle_increment.abs();
        // Near the sensor the beams are denser than the cells: beam i starts its empty ray at
        // `0.7 c/(2^(tz(i)+1) Δφ)` (tz: trailing zeros of i), so that the active beams are never
        // more than 0.7 cells apart. A cell (of width ≥ c in every direction) lying between two
        // of them is still crossed by one, with far fewer visits.
        let inc = scan.angle_increment.abs();
        let dense = if inc > 0.0 { 0.35 * c / inc } else { 0.0 };
        let step_cs = scan.angle_increment.sin_cos();
        // The ray walks run in window cell units: the sensor's position relative to the
        // window's lower-left corner (cells), so that no world index is formed per cell.
        let org = self.origin.unwrap_or([0, 0]);
        let n = self.n;
        for (i, (cs, rs)) in self
            .col_slot
            .iter_mut()
            .zip(self.row_slot.iter_mut())
            .enumerate()
        {
            let i = i.clamp(1, n) - 1;
            let (col, row) = (i + self.ring[0], i + self.ring[1]);
            *cs = (if col >= n { col - n } else { col }) as u32;
            *rs = ((if row >= n { row - n } else { row }) * n) as u32;
        }
        let win = Window {
            n,
            col_slot: &self.col_slot,
            row_slot: &self.row_slot,
            profile: &self.profile,
            cell: c,
            inv_cell: self.inv_cell,
            o: Vector2::new(
                o.x * self.inv_cell - org[0] as f64,
                o.y * self.inv_cell - org[1] as f64,
            ),
        };
        let mut marks = Marks {
            pose: &mut self.pose,
            touched: &mut self.touched,
            len: self.touched_len,
        };
        let k_e = cfg.k_empty;
        let k_o = cfg.k_occupied;
        let mut prev: Option<(f64, Vector2<f64>)> = None;
        for (i, beam) in scan.beams().iter().enumerate() {
            let start = dense / f64::from(1u32 << (i as u32).trailing_zeros().min(20));
            let theta = sensor.phi + beam.bearing;
            if !theta.is_finite() {
                continue;
            }
            // Consecutive beams are one angular step apart: rotate the previous direction
            // instead of a sine and cosine per beam (drift ~1e-16 per step).
            let u = match prev {
                Some((pt, pu)) if (beam.bearing - pt - scan.angle_increment).abs() < 1e-12 => {
                    Vector2::new(
                        pu.x * step_cs.1 - pu.y * step_cs.0,
                        pu.x * step_cs.0 + pu.y * step_cs.1,
                    )
                }
                _ => Vector2::new(theta.cos(), theta.sin()),
            };
            prev = Some((beam.bearing, u));
            match beam.status {
                Ok(()) => {
                    let r = beam.range;
                    let band = cfg.sigma_band * beam.sigma_r;
                    let stand_off = (band + SQRT_2 * c) / cos_max;
                    cast_empty(&mut marks, &win, &u, start, r - stand_off, c, k_e);
                    cast_occupied(&mut marks, &win, &u, r, band + 0.5 * c, width, k_o);
                }
                Err(e) if e.is_no_return() => {
                    cast_empty(&mut marks, &win, &u, start, cfg.no_return_range_m, 0.0, k_e);
                }
                Err(_) => {}
            }
        }
        self.touched_len = marks.len;
        self.aggregate();
        self.updates += 1;
        Ok(())
    }

    /// `O ← O ∪ O^k`, `E ← E ∪ (E^k ∩ ¬O^k)`, in the Dombi generator domain, over the cells
    /// the pose touched; clears the per-pose memberships.
    #[inline(never)]
    fn aggregate(&mut self) {
        // The generators of this update, in the stored (lazily decayed) unit.
        let inv_scale = 1.0 / self.scale;
        let mut lut = [0.0f32; 256];
        for (s, &z) in lut.iter_mut().zip(&self.lut) {
            *s = (z * inv_scale) as f32;
        }
        for &slot in &self.touched[..self.touched_len] {
            let slot = slot as usize;
            let v = std::mem::take(&mut self.pose[slot]);
            let (e, o) = ((v & 0xff) as u8, (v >> 8) as u8);
            let e = e.min(255 - o);
            let z = &mut self.z[slot];
            z[0] += lut[e as usize];
            z[1] += lut[o as usize];
        }
        self.touched_len = 0;
    }
}

/// The window's geometry for one update, in cell units.
struct Window<'a> {
    /// Cells per side.
    n: usize,
    /// Ring slot of window column `i`, and of the start of window row `i` (`row slot × n`), at
    /// entry `i + 1` for `i < n`; entries 0 and `n + 1` repeat their neighbours (guards against
    /// a rounding at the border).
    col_slot: &'a [u32],
    row_slot: &'a [u32],
    /// Cell size (m) and its inverse (1/m).
    cell: f64,
    inv_cell: f64,
    /// The sensor, relative to the window's lower-left corner (cells).
    o: Vector2<f64>,
    /// `radial_sample(j, radial)` at `radial × MAX_RADIAL + j`, for radial ≤ `MAX_RADIAL`.
    profile: &'a [(f64, u8)],
}

impl Window<'_> {
    /// Distance along direction `u` from the sensor to the window's border (m).
    #[inline]
    fn exit_distance(&self, u: &Vector2<f64>) -> f64 {
        let side = self.n as f64;
        let mut t = f64::INFINITY;
        for k in 0..2 {
            if u[k] > 0.0 {
                t = t.min((side - self.o[k]) * self.cell / u[k]);
            } else if u[k] < 0.0 {
                t = t.min(-self.o[k] * self.cell / u[k]);
            }
        }
        t
    }

    /// Ring slot of the window cell (`col`, `row`), both `≤ n`.
    #[inline(always)]
    fn slot(&self, col: usize, row: usize) -> usize {
        (self.col_slot[col + 1] + self.row_slot[row + 1]) as usize
    }
}

/// The per-pose memberships `[E^k, O^k]` (quantised to 1/255) and the list of cells they touch.
struct Marks<'a> {
    /// `E^k | O^k << 8` per cell.
    pose: &'a mut [u16],
    touched: &'a mut [u32],
    len: usize,
}

impl Marks<'_> {
    /// `X^k ← max(X^k, q)` for set `set` (0 = E, 1 = O) of cell `slot`, `q > 0`. Branch-free:
    /// whether a cell is touched for the first time in this pose is unpredictable near the
    /// sensor, so the slot is always written at the end of the touched list, which only grows
    /// on a first touch (the list has one spare entry).
    #[inline(always)]
    fn mark(&mut self, slot: usize, set: usize, q: u8) {
        let cell = &mut self.pose[slot];
        let v = *cell;
        let shift = 8 * set as u32;
        let old = ((v >> shift) & 0xff) as u8;
        *cell = (v & !(0xff << shift)) | (u16::from(old.max(q)) << shift);
        self.touched[self.len] = slot as u32;
        self.len += usize::from(v == 0);
    }
}

/// A membership quantised to 1/255 (at most 254/255, so that its generator is finite).
#[inline(always)]
fn quantise(mu: f64) -> u8 {
    (mu * 255.0 + 0.5).clamp(0.0, 254.0) as u8
}

/// The bulk of an empty ray, column by column (see [`cast_empty`]).
struct Bulk<'a> {
    /// Ring slots along the minor axis, guarded (index = minor cell + 1).
    minor: &'a [u32],
    q_full: u8,
    /// Guarded minor index at the current column's entry.
    a: usize,
    /// Minor coordinate at the current column's exit, plus one, in 2⁻⁴⁰ cell.
    n_fix: i64,
    /// Its change per column.
    step: i64,
}

impl Bulk<'_> {
    /// Marks the one or two cells of each column whose major ring slot `majors` yields;
    /// returns the new touched count.
    #[inline(always)]
    fn run<'m>(self, majors: impl Iterator<Item = &'m u32>, marks: &mut Marks<'_>) -> usize {
        let Bulk {
            minor,
            q_full,
            a,
            mut n_fix,
            step,
        } = self;
        let guard = minor.len() - 1;
        // Local copies: the touched count stays in a register (a panic cannot observe it).
        let pose = &mut *marks.pose;
        let touched = &mut *marks.touched;
        let mut len = marks.len;
        let mut ma = minor[a];
        for &base in majors {
            let mb = minor[((n_fix >> 40) as usize).min(guard)];
            let mut mark = |m: u32| {
                // A bulk cell is left before the taper: its E^k is k_E, the largest any
                // reading gives, so the max is a store.
                let slot = (base + m) as usize;
                let v = pose[slot];
                pose[slot] = (v & 0xff00) | u16::from(q_full);
                touched[len] = slot as u32;
                len += usize::from(v == 0);
            };
            mark(ma);
            if mb != ma {
                mark(mb);
            }
            ma = mb;
            n_fix += step;
        }
        len
    }
}

/// The empty part of a beam along unit `u` from the sensor, between `start` and `end` (m):
/// the cells the centre line crosses (Amanatides–Woo); cells the line leaves at
/// `ρ_out ≤ end − taper` get k_E, then a quadratic taper to 0 at `end`.
///
/// The bulk of the ray (every cell left before `end − taper`) is walked one column (or row,
/// along the ray's major axis) at a time: the line crosses one or two cells of each, found from
/// the minor coordinate at the column's two sides, without a per-cell choice of the axis to
/// step (which is unpredictable, so a branch per cell). Both cells are marked (the same one
/// twice when the line stays in one row: the marking is idempotent). The rest of the ray, where
/// the taper needs each cell's exit distance, is walked cell by cell.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn cast_empty(
    marks: &mut Marks<'_>,
    win: &Window<'_>,
    u: &Vector2<f64>,
    start: f64,
    end: f64,
    taper: f64,
    k_e: f64,
) {
    let limit = end.min(win.exit_distance(u) * (1.0 - 1e-12));
    if limit.is_nan() || limit <= start {
        return;
    }
    let c = win.cell;
    let last = (win.n - 1) as f64;
    // The start point, inside the window (cells).
    let p0 = win.o + u * (start * win.inv_cell);
    let p0 = Vector2::new(p0.x.clamp(0.0, last), p0.y.clamp(0.0, last));
    let q_full = quantise(k_e);
    let full = (end - taper).min(limit);
    // The major axis (k = 0 for x) and the minor one.
    let k = usize::from(u.y.abs() > u.x.abs());
    let (um, un) = (u[k], u[1 - k]);
    let (pm, pn) = (p0[k], p0[1 - k]);
    let (major_slot, minor_slot) = if k == 0 {
        (win.col_slot, win.row_slot)
    } else {
        (win.row_slot, win.col_slot)
    };
    let fwd = um > 0.0;
    // Current column (major index), the distance at which the line leaves it (m) and the minor
    // coordinate there (cells); the steps of both per column.
    let mut im = pm as i64 as usize;
    let side = if fwd { im as f64 + 1.0 } else { im as f64 };
    let dt = c / um.abs();
    let dn = un / um.abs();
    let t_exit0 = start + (side - pm).abs() * c / um.abs();
    // Columns left before `full`, within the window.
    let room = if fwd { win.n - im } else { im + 1 };
    let cols = if t_exit0 <= full {
        ((((full - t_exit0) / dt) as i64).max(0) as usize + 1).min(room)
    } else {
        0
    };
    // The minor coordinate in fixed point (2⁻⁴⁰ cell; exact to 1e-9 cell over the longest
    // ray), plus one so that a rounding just below the window's border stays non-negative.
    const ONE: f64 = (1u64 << 40) as f64;
    let step = (dn * ONE) as i64;
    let mut n_fix = ((pn + 1.0) * ONE) as i64;
    let guard = win.n + 1;
    let a = ((n_fix >> 40) as usize).min(guard);
    n_fix += (((side - pm).abs() * dn) * ONE) as i64;
    let minor = &minor_slot[..=guard];
    let walk = Bulk {
        minor,
        q_full,
        a,
        n_fix,
        step,
    };
    marks.len = if fwd {
        walk.run(major_slot[im + 1..im + 1 + cols].iter(), marks)
    } else {
        walk.run(major_slot[im + 2 - cols..im + 2].iter().rev(), marks)
    };
    im = if fwd {
        im + cols
    } else {
        im.wrapping_sub(cols)
    };
    if cols == room {
        // The line left the window (only at a rounding: `full ≤ limit`).
        return;
    }
    let (t_in, n_in) = if cols == 0 {
        (start, pn)
    } else {
        let m = (cols - 1) as f64;
        (t_exit0 + m * dt, pn + ((side - pm).abs() + m) * dn)
    };
    // The tail: cell by cell from the current column's entry.
    let mut cell = [0usize; 2];
    cell[k] = im;
    cell[1 - k] = n_in.clamp(0.0, last) as i64 as usize;
    let p = if t_in == start {
        p0
    } else {
        win.o + u * (t_in * win.inv_cell)
    };
    walk_tail(marks, win, u, &p, cell, t_in, limit, end, taper, k_e);
}

/// The Amanatides–Woo walk of the empty ray from cell `cell`, entered at `p` (cells) at
/// distance `t_in` (m), up to `limit`, with the taper over the last `taper` before `end`.
#[allow(clippy::too_many_arguments)]
fn walk_tail(
    marks: &mut Marks<'_>,
    win: &Window<'_>,
    u: &Vector2<f64>,
    p: &Vector2<f64>,
    cell: [usize; 2],
    t_in: f64,
    limit: f64,
    end: f64,
    taper: f64,
    k_e: f64,
) {
    let c = win.cell;
    let axis = |u: f64, p: f64, i: usize| -> (f64, f64) {
        if u > 0.0 {
            (c / u, t_in + ((i + 1) as f64 - p) * c / u)
        } else if u < 0.0 {
            (-c / u, t_in + (i as f64 - p) * c / u)
        } else {
            (f64::INFINITY, f64::INFINITY)
        }
    };
    let (tdx, mut tmx) = axis(u.x, p.x, cell[0]);
    let (tdy, mut tmy) = axis(u.y, p.y, cell[1]);
    let (mut ix, mut iy) = (cell[0], cell[1]);
    let q_full = quantise(k_e);
    let full = end - taper;
    let mut t = t_in;
    while t < limit && ix < win.n && iy < win.n {
        let t_out = tmx.min(tmy);
        let q = if t_out <= full {
            q_full
        } else if t_out < end {
            let x = (end - t_out) / taper;
            quantise(k_e * x * x)
        } else {
            0
        };
        if q > 0 {
            marks.mark(win.slot(ix, iy), 0, q);
        }
        if tmx < tmy {
            ix = if u.x > 0.0 {
                ix + 1
            } else {
                ix.wrapping_sub(1)
            };
            tmx += tdx;
        } else {
            iy = if u.y > 0.0 {
                iy + 1
            } else {
                iy.wrapping_sub(1)
            };
            tmy += tdy;
        }
        t = t_out;
    }
}

/// The occupied footprint of a hit at range `r` (m) along unit `u` from the sensor: the arc of
/// angular width `width` (rad), `|ρ − r| < half_width` (m), sampled at half a cell.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn cast_occupied(
    marks: &mut Marks<'_>,
    win: &Window<'_>,
    u: &Vector2<f64>,
    r: f64,
    half_width: f64,
    width: f64,
    k_o: f64,
) {
    let h = 0.5 * win.cell;
    let radial = ceil_usize(2.0 * half_width / h).max(1) + 1;
    let lateral = ceil_usize(r * width / h).clamp(1, 64);
    let normal = Vector2::new(-u.y, u.x);
    let side = win.n as f64;
    let (rc, hc) = (r * win.inv_cell, half_width * win.inv_cell);
    // A local copy: the touched count stays in a register (a panic cannot observe it).
    let mut local = Marks {
        pose: &mut *marks.pose,
        touched: &mut *marks.touched,
        len: marks.len,
    };
    let profile = if radial <= MAX_RADIAL {
        &win.profile[radial * MAX_RADIAL + 1..radial * MAX_RADIAL + radial]
    } else {
        &[]
    };
    for l in 0..lateral {
        // The footprint's directions, by a rotation of u through the small angle δ
        // (|δ| ≤ w/2; the series is exact to 1e-15 for w below a degree).
        let d = if lateral == 1 {
            0.0
        } else {
            width * ((l as f64 + 0.5) / lateral as f64 - 0.5)
        };
        let (s, cs) = (
            d - d * d * d / 6.0,
            1.0 - 0.5 * d * d + d * d * d * d / 24.0,
        );
        let dir = u * cs + normal * s;
        let mut sample = |x: f64, q: u8| {
            // Window cell units; NaN fails the test.
            let p = win.o + dir * (rc + hc * x);
            if q > 0 && p.x >= 0.0 && p.y >= 0.0 && p.x < side && p.y < side {
                // Through i64: a cheaper conversion than to usize on x86-64, and exact here.
                local.mark(win.slot(p.x as i64 as usize, p.y as i64 as usize), 1, q);
            }
        };
        if radial <= MAX_RADIAL {
            profile.iter().for_each(|&(x, q)| sample(x, q));
        } else {
            for j in 1..radial {
                let (x, q) = radial_sample(j, radial, k_o);
                sample(x, q);
            }
        }
    }
    marks.len = local.len;
}

/// Radial sample `j` of `radial` of a footprint: `x = (ρ − r)/Δ_O` and the quantised
/// `k_O g_O = k_O (1 − x²)`.
#[inline(always)]
fn radial_sample(j: usize, radial: usize, k_o: f64) -> (f64, u8) {
    let x = 2.0 * j as f64 * (1.0 / radial as f64) - 1.0;
    (x, quantise(k_o * (1.0 - x * x)))
}

/// Largest footprint sampling with a precomputed radial profile (samples per footprint depth).
const MAX_RADIAL: usize = 32;

/// A read-only view of the grid's window, cell by cell, for output and plots. Columns run
/// along world x, rows along world y, from the window's lower-left corner.
#[derive(Debug, Clone, Copy)]
pub struct GridView<'a> {
    grid: &'a FuzzyGrid,
}

impl GridView<'_> {
    /// Cells per side of the window.
    pub fn cells_per_side(&self) -> usize {
        self.grid.n
    }

    /// Cell size (m).
    pub fn cell_size(&self) -> f64 {
        self.grid.cell
    }

    /// World coordinates of the window's lower-left corner (m); `None` before the first update.
    pub fn origin(&self) -> Option<Vector2<f64>> {
        self.grid
            .origin
            .map(|o| Vector2::new(o[0] as f64 * self.grid.cell, o[1] as f64 * self.grid.cell))
    }

    /// World coordinates of the centre of cell (`col`, `row`) (m).
    pub fn cell_center(&self, col: usize, row: usize) -> Option<Vector2<f64>> {
        let o = self.origin()?;
        Some(o + Vector2::new(col as f64 + 0.5, row as f64 + 0.5) * self.grid.cell)
    }

    /// The sets of cell (`col`, `row`); `None` outside the window or before the first update.
    pub fn sets(&self, col: usize, row: usize) -> Option<CellSets> {
        let org = self.grid.origin?;
        if col >= self.grid.n || row >= self.grid.n {
            return None;
        }
        let s = self.grid.slot_of(org[0] + col as i64, org[1] + row as i64);
        Some(CellSets::from_memberships(
            self.grid.membership(self.grid.z[s][0]),
            self.grid.membership(self.grid.z[s][1]),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::SensorModel;

    #[test]
    fn dombi_union_matches_the_table() {
        // Check 16 of §13.
        let table = [
            (0.5, [0.6316, 0.8, 0.8043, 0.8571]),
            (1.0, [0.4615, 0.6667, 0.7209, 0.75]),
            (2.0, [0.3774, 0.5858, 0.7012, 0.6796]),
            (5.0, [0.3299, 0.5346, 0.7, 0.6328]),
            (50.0, [0.3029, 0.5035, 0.7, 0.6033]),
        ];
        let pairs = [(0.3, 0.3), (0.5, 0.5), (0.2, 0.7), (0.6, 0.6)];
        for (lambda, want) in table {
            for (k, &(a, b)) in pairs.iter().enumerate() {
                assert!(
                    (dombi_union(a, b, lambda) - want[k]).abs() < 6e-5,
                    "λ={lambda} {a} {b}"
                );
            }
        }
        for lambda in [0.5, 1.0, 3.0] {
            assert!((dombi_union(0.37, 0.0, lambda) - 0.37).abs() < 1e-12);
            assert_eq!(dombi_union(0.37, 1.0, lambda), 1.0);
        }
        for (lambda, want) in [(0.5, 0.9615), (1.0, 0.7143), (2.0, 0.4415)] {
            let mut a = 0.0;
            for _ in 0..10 {
                a = dombi_union(a, 0.2, lambda);
            }
            assert!((a - want).abs() < 6e-5, "{lambda}: {a}");
        }
    }

    #[test]
    fn the_additive_form_is_the_dombi_union() {
        for lambda in [0.5, 1.0, 2.5] {
            let g = FuzzyGrid::new(GridConfig {
                lambda,
                decay: 1.0,
                ..GridConfig::default()
            })
            .unwrap();
            let (a, b) = (0.3, 0.65);
            let z = g.generator(a) + g.generator(b);
            let q = z.powf(1.0 / lambda);
            assert!((q / (1.0 + q) - dombi_union(a, b, lambda)).abs() < 1e-12);
        }
    }

    #[test]
    fn fast_floor_and_ceil_agree_with_libm() {
        for x in [
            -3.5, -3.0, -2.999, -0.2, -0.0, 0.0, 0.2, 1.0, 1.5, 7.9999, 123456.7,
        ] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
            if x >= 0.0 {
                assert_eq!(ceil_usize(x), x.ceil() as usize, "{x}");
            }
        }
    }

    #[test]
    fn derived_sets_follow_eqs_5_and_6() {
        let s = CellSets::from_memberships(0.2, 0.9);
        assert!((s.ambiguous - 0.2).abs() < 1e-15);
        assert!((s.indeterminate - 0.1).abs() < 1e-15);
        assert!((s.support - 0.8).abs() < 1e-15);
        assert_eq!(CellSets::from_memberships(0.0, 0.0).support, 0.0);
        assert!(CellSets::from_memberships(0.9, 0.9).support < 0.11);
    }

    /// A scan of a wall y = `wall_y` (world) from `pose`, 361 beams over 180°.
    fn wall_scan(model: &SensorModel, pose: &Pose2, wall_y: f64, scan: &mut Scan) {
        let mut ranges = [f64::INFINITY; 361];
        for (i, r) in ranges.iter_mut().enumerate() {
            let th = pose.phi - std::f64::consts::FRAC_PI_2 + (i as f64 * 0.5).to_radians();
            let s = th.sin();
            if s > 1e-9 {
                let d = (wall_y - pose.y) / s;
                if d < 8.0 {
                    *r = d;
                }
            }
        }
        scan.fill_from_ranges(
            model,
            &Pose2::IDENTITY,
            &ranges,
            -std::f64::consts::FRAC_PI_2,
            0.5f64.to_radians(),
            0.0,
        )
        .unwrap();
    }

    #[test]
    fn a_wall_seen_from_several_poses_is_supported_and_the_free_space_is_empty() {
        let model = SensorModel::default();
        let mut grid = FuzzyGrid::new(GridConfig::default()).unwrap();
        let mut scan = Scan::with_capacity(361);
        for k in 0..40 {
            let pose = Pose2::new(0.01 * k as f64, 0.0, std::f64::consts::FRAC_PI_2);
            wall_scan(&model, &pose, 2.0, &mut scan);
            grid.update(&scan, &pose).unwrap();
        }
        for x in [-2.0, -1.0, 0.0, 0.5, 1.0, 2.0] {
            let s = grid.sets_at(&Vector2::new(x, 2.0 - 0.003));
            assert!(s.support > 0.7, "wall at x={x}: {s:?}");
            let f = grid.sets_at(&Vector2::new(x * 0.5, 1.0));
            assert!(f.empty > 0.85 && f.support < 0.01, "free at x={x}: {f:?}");
        }
        // Behind the wall nothing is known.
        assert!(grid.sets_at(&Vector2::new(0.0, 2.5)).indeterminate > 0.99);
        // Outside the window, no evidence.
        assert_eq!(grid.support_at(&Vector2::new(100.0, 0.0)), 0.0);
        // The fast tests agree with the full computation everywhere.
        for i in 0..400 {
            let p = Vector2::new(-3.0 + 0.015 * i as f64, 0.5 + 0.004 * i as f64);
            assert_eq!(grid.empty_at(&p), grid.sets_at(&p).empty, "{p}");
        }
        assert_eq!(grid.empty_at(&Vector2::new(100.0, 0.0)), 0.0);
        for i in 0..400 {
            let p = Vector2::new(-3.0 + 0.015 * i as f64, 1.9 + 0.0005 * i as f64);
            for tau in [0.0, 0.3, 0.6, 0.9] {
                assert_eq!(
                    grid.supports(&p, tau),
                    grid.support_at(&p) >= tau,
                    "{p} {tau}"
                );
            }
        }
    }

    #[test]
    fn one_scan_marks_every_cell_in_front_of_a_wall_empty() {
        // The multi-resolution start of the empty rays leaves no hole: one scan of a wall 3 m
        // ahead marks every cell wholly inside the field of view, short of the stand-off, empty.
        let model = SensorModel::default();
        let mut grid = FuzzyGrid::new(GridConfig {
            decay: 1.0,
            ..GridConfig::default()
        })
        .unwrap();
        let mut scan = Scan::with_capacity(361);
        let pose = Pose2::new(0.013, -0.007, std::f64::consts::FRAC_PI_2);
        wall_scan(&model, &pose, 3.0, &mut scan);
        grid.update(&scan, &pose).unwrap();
        let c = 0.05;
        let mut checked = 0;
        for i in -50..50 {
            for j in 0..60 {
                let centre = Vector2::new((i as f64 + 0.5) * c, (j as f64 + 0.5) * c);
                let d = centre - pose.translation();
                // On beams that reach the wall within 8 m (the others carry no reading here),
                // beyond the first cell, and short of the empty region's end (3 m minus the
                // stand-off and the taper).
                if d.y < 0.45 * d.norm() || d.norm() < 2.0 * c || centre.y > 3.0 - 0.25 - 2.0 * c {
                    continue;
                }
                checked += 1;
                assert!(grid.sets_at(&centre).empty > 0.3, "hole at {centre}");
            }
        }
        assert!(checked > 4000, "{checked}");
    }

    #[test]
    fn evidence_keeps_its_world_position_while_the_window_moves() {
        let model = SensorModel::default();
        let cfg = GridConfig {
            half_extent_m: 3.0,
            decay: 1.0,
            ..GridConfig::default()
        };
        let mut grid = FuzzyGrid::new(cfg).unwrap();
        let mut scan = Scan::with_capacity(361);
        let pose = Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        for _ in 0..20 {
            wall_scan(&model, &pose, 2.0, &mut scan);
            grid.update(&scan, &pose).unwrap();
        }
        let p = Vector2::new(0.4, 2.0 - 0.003);
        let before = grid.sets_at(&p);
        assert!(before.support > 0.5);
        // Readings that carry no information (not finite) move the window without evidence.
        let nothing = [f64::NAN; 361];
        scan.fill_from_ranges(&model, &Pose2::IDENTITY, &nothing, -1.5, 0.01, 0.0)
            .unwrap();
        for k in 1..=20 {
            let moved = Pose2::new(0.037 * k as f64, -0.021 * k as f64, 0.3);
            grid.update(&scan, &moved).unwrap();
            assert_eq!(grid.sets_at(&p), before, "step {k}");
        }
        // The point leaves the window: when it comes back, the cell was cleared.
        grid.update(&scan, &Pose2::new(10.0, 0.0, 0.0)).unwrap();
        assert_eq!(grid.sets_at(&p).occupied, 0.0);
        grid.update(&scan, &pose).unwrap();
        assert_eq!(grid.sets_at(&p).occupied, 0.0);
        // And a window shifted by less than its side clears exactly the cells that entered.
        for _ in 0..5 {
            wall_scan(&model, &pose, 2.0, &mut scan);
            grid.update(&scan, &pose).unwrap();
        }
        scan.fill_from_ranges(&model, &Pose2::IDENTITY, &nothing, -1.5, 0.01, 0.0)
            .unwrap();
        let v = grid.sets_at(&p);
        grid.update(&scan, &Pose2::new(2.0, 0.0, 0.0)).unwrap();
        assert_eq!(grid.sets_at(&p), v, "still inside the window");
        grid.update(&scan, &Pose2::new(3.6, 0.0, 0.0)).unwrap();
        assert_eq!(grid.sets_at(&p).occupied, 0.0, "left the window");
        grid.update(&scan, &Pose2::new(2.0, 0.0, 0.0)).unwrap();
        assert_eq!(grid.sets_at(&p).occupied, 0.0, "re-entered cleared");
        let view = grid.view();
        assert_eq!(view.cells_per_side(), 120);
        let c = view.cell_center(60, 60).unwrap();
        assert!((c - Vector2::new(2.025, 0.025)).norm() < 1e-9, "{c}");
        assert!(view.sets(120, 0).is_none());
    }

    #[test]
    fn rate_scaling_keeps_the_evidence_per_second() {
        let d = GridConfig::default();
        let same = d.scaled_to_rate(REFERENCE_RATE_HZ);
        assert!(
            (same.k_occupied - d.k_occupied).abs() < 1e-12 && (same.decay - d.decay).abs() < 1e-12
        );
        let slow = d.scaled_to_rate(REFERENCE_RATE_HZ / 4.0);
        // Four times fewer updates: each carries four times the generator, and decays as much
        // as four reference updates.
        let z = |k: f64| k / (1.0 - k);
        assert!((z(slow.k_occupied) - 4.0 * z(d.k_occupied)).abs() < 1e-9);
        assert!((slow.decay - d.decay.powi(4)).abs() < 1e-12);
        assert!(slow.validate().is_ok());
        assert_eq!(d.scaled_to_rate(f64::NAN), d);
    }

    #[test]
    fn bad_input_is_rejected() {
        assert!(FuzzyGrid::new(GridConfig {
            cell_size_m: 0.0,
            ..GridConfig::default()
        })
        .is_err());
        assert!(FuzzyGrid::new(GridConfig {
            decay: 1.5,
            ..GridConfig::default()
        })
        .is_err());
        assert!(FuzzyGrid::new(GridConfig {
            k_empty: 1.0,
            ..GridConfig::default()
        })
        .is_err());
        assert!(FuzzyGrid::new(GridConfig {
            half_extent_m: 1e6,
            ..GridConfig::default()
        })
        .is_err());
        let mut g = FuzzyGrid::new(GridConfig::default()).unwrap();
        let scan = Scan::with_capacity(4);
        assert_eq!(
            g.update(&scan, &Pose2::new(f64::NAN, 0.0, 0.0)),
            Err(GridError::NonFinitePose)
        );
    }
}
