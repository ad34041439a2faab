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

mod cast;
mod config;
#[cfg(test)]
mod tests;

use nalgebra::Vector2;
use std::f64::consts::SQRT_2;

use crate::geometry::Pose2;
use crate::sensor::scan::Scan;
use crate::ConfigError;

pub use config::{GridConfig, MAX_CELLS_PER_SIDE, REFERENCE_RATE_HZ};

use cast::{cast_empty, cast_occupied, radial_sample, Marks, Window, MAX_RADIAL};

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
        self.recentre(&sensor.translation());
        self.forget();
        self.ring_slots();
        self.cast_scan(scan, &sensor);
        self.aggregate();
        self.updates += 1;
        Ok(())
    }

    /// Forgetting: all stored evidence is multiplied by `decay` (lazily, by the scale).
    fn forget(&mut self) {
        self.scale *= self.config.decay;
        if self.scale < MIN_SCALE {
            let s = self.scale as f32;
            self.z.iter_mut().for_each(|z| {
                z[0] *= s;
                z[1] *= s;
            });
            self.scale = 1.0;
        }
    }

    /// The slot of every window column and row (rows as slot offsets) under the ring buffer's
    /// current offsets.
    fn ring_slots(&mut self) {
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
    }

    /// The memberships `E^k`, `O^k` of the readings of `scan`, taken by the sensor at `sensor`,
    /// marked in the per-pose buffers.
    fn cast_scan(&mut self, scan: &Scan, sensor: &Pose2) {
        let o = sensor.translation();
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
