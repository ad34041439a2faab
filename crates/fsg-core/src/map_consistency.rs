//! A map-consistency score that needs no ground truth: how well the scans, placed at the final
//! poses of a run, agree with each other (`docs/accuracy.md`).
//!
//! The scans (keyframes: one whenever the sensor has moved [`ConsistencyConfig::keyframe_travel_m`]
//! or turned [`ConsistencyConfig::keyframe_turn_rad`] since the last one, so that a robot
//! standing still does not vote many times for the same cells) are cast as rays into a
//! hit/miss grid of cell size `a`. A beam of range `r` adds a hit to the cell of its end point
//! and a miss to every cell its ray crosses up to `r − δ` (the miss margin `δ` keeps the
//! range noise of one wall from counting against that wall). A cell `c` with `h_c` hits and
//! `m_c` misses is *crisp* when it is hit at least as often as it is seen through,
//! `h_c ≥ m_c`. The score is the share of end points that land in crisp cells,
//!
//! ```text
//!        Σ_c h_c · [h_c ≥ m_c]
//!   S = ───────────────────────  ∈ [0, 1]   (higher is better),
//!             Σ_c h_c
//! ```
//!
//! In a consistent map a wall is where every later ray stops; in a map with a doubled wall or a
//! crossed corridor the rays of one visit pass through the walls of another, whose cells turn
//! grey (`h_c < m_c`) and their hits stop counting. The mean entropy of the hit cells,
//! `H̄ = (1/|C|) Σ_{c: h_c > 0} H(h_c / (h_c + m_c))` in bits, is reported beside it as a
//! diagnostic only: a broken map spreads its hits over many cells hit once and never seen
//! through (entropy 0), so `H̄` does not rank runs the way `S` does.
//!
//! Only integer counts enter, so the score does not depend on the order in which cells are
//! visited; the same scans and poses give the same bits. The grid is sparse (tiles created
//! where rays go), so a run that drifted far costs memory only where it went. This runs once,
//! at the end of a run: it allocates (tiles), unlike the per-scan path of the pipeline.
//!
//! The same rays build the global occupancy grid ([`ConsistencyGrid::occupancy`],
//! `docs/occupancy.md`): beside `h_c` and `m_c` every cell counts the hits `s_c` of the beams
//! the support grid held as static and the misses `f_c` of the scans offered for the map. A
//! cell seen at all (`s_c + f_c ≥ 1`) is occupied when `s_c / (s_c + f_c) ≥ ρ`
//! ([`OccupancyConfig::occupied_ratio`]) and free otherwise; a cell no ray reached is unknown.
//! A person walking by is no static beam: their cells get no hit, only the misses of the rays
//! that later pass through, so they stay free.

use std::collections::BTreeMap;

use crate::pipeline::{Pipeline, ScanEstimate, StepOutput};
use crate::{ConfigError, Pose2};

/// Parameters of the consistency score.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct ConsistencyConfig {
    /// Cell size `a` (m). 5 cm: a few σ of an LMS 200 range, so a consistent wall is one or two
    /// cells thick while a wall doubled by 10 cm already shows.
    pub cell_m: f64,
    /// Beams longer than this are not used (m). 15 m: beyond it an LMS 200's footprint and a
    /// heading error of a tenth of a degree both exceed a cell, and no-return values are out.
    pub max_range_m: f64,
    /// Miss margin `δ` (m): a ray marks misses only up to `r − δ`. 10 cm: two cells, about
    /// 3σ of the range noise of the logs at hand.
    pub miss_margin_m: f64,
    /// Sensor travel between keyframes (m). 0.2 m: a new view of the walls, not the same view
    /// again while the robot waits.
    pub keyframe_travel_m: f64,
    /// Sensor turn between keyframes (rad). 10°: the same reason in rotation.
    pub keyframe_turn_rad: f64,
    /// Smallest bearing step between the beams used (rad); denser scans are thinned to it.
    /// 1°: the coarsest of the usual LMS 200 resolutions, so that logs of 0.5° and 1° scans
    /// give comparable scores.
    pub beam_spacing_rad: f64,
}

impl Default for ConsistencyConfig {
    fn default() -> Self {
        ConsistencyConfig {
            cell_m: 0.05,
            max_range_m: 15.0,
            miss_margin_m: 0.1,
            keyframe_travel_m: 0.2,
            keyframe_turn_rad: 10f64.to_radians(),
            beam_spacing_rad: 1f64.to_radians(),
        }
    }
}

impl ConsistencyConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if !(pos(self.cell_m) && self.cell_m >= 1e-3) {
            return Err(ConfigError::new("consistency.cell_m", "must be ≥ 1 mm"));
        }
        if !(pos(self.max_range_m) && self.max_range_m / self.cell_m <= 1e5) {
            return Err(ConfigError::new(
                "consistency.max_range_m",
                "must be > 0 and at most 1e5 cells",
            ));
        }
        if !nonneg(self.miss_margin_m) {
            return Err(ConfigError::new("consistency.miss_margin_m", "must be ≥ 0"));
        }
        if !nonneg(self.keyframe_travel_m) {
            return Err(ConfigError::new(
                "consistency.keyframe_travel_m",
                "must be ≥ 0",
            ));
        }
        if !nonneg(self.keyframe_turn_rad) {
            return Err(ConfigError::new(
                "consistency.keyframe_turn_rad",
                "must be ≥ 0",
            ));
        }
        if !nonneg(self.beam_spacing_rad) {
            return Err(ConfigError::new(
                "consistency.beam_spacing_rad",
                "must be ≥ 0",
            ));
        }
        Ok(())
    }
}

/// The score of a run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ConsistencyScore {
    /// The score `S`: share of end points in crisp cells (0..1; 0 without any hit).
    pub crisp_share: f64,
    /// Mean entropy `H̄` of the cells with a hit (bits, 0..1; lower is crisper).
    pub mean_entropy_bits: f64,
    /// Keyframes used.
    pub keyframes: usize,
    /// Scans offered.
    pub scans: usize,
    /// Rays cast (end points counted).
    pub rays: u64,
    /// Cells with at least one hit.
    pub hit_cells: u64,
}

/// Parameters of the global occupancy grid built on the same rays (`docs/occupancy.md`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct OccupancyConfig {
    /// Share `ρ` of static hits among a cell's observations above which it is occupied
    /// (dimensionless, in (0, 1]). 0.25, GMapping's `occ_thresh`: rays that graze a wall cross
    /// the corners of its cells, so a wall cell is seen through from shallow angles more often
    /// than it is hit; a quarter keeps such walls closed while a cell a person crossed (no static
    /// hit) is free.
    pub occupied_ratio: f64,
}

impl Default for OccupancyConfig {
    fn default() -> Self {
        OccupancyConfig {
            occupied_ratio: 0.25,
        }
    }
}

impl OccupancyConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.occupied_ratio > 0.0 && self.occupied_ratio <= 1.0) {
            return Err(ConfigError::new(
                "occupancy.occupied_ratio",
                "must be in (0, 1]",
            ));
        }
        Ok(())
    }
}

/// Value of an occupied cell in [`OccupancyGrid::data`] (`nav_msgs/OccupancyGrid`).
pub const OCCUPIED: i8 = 100;
/// Value of a free cell.
pub const FREE: i8 = 0;
/// Value of a cell no ray reached.
pub const UNKNOWN: i8 = -1;

/// A global occupancy grid in the convention of `nav_msgs/OccupancyGrid`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OccupancyGrid {
    /// World coordinates of the outer (lower-left) corner of cell (0, 0) (m).
    pub origin: [f64; 2],
    /// Cell size (m).
    pub resolution: f64,
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// Row-major from cell (0, 0), rows along +y: [`OCCUPIED`], [`FREE`] or [`UNKNOWN`].
    pub data: Vec<i8>,
}

impl OccupancyGrid {
    /// The value of cell `(col, row)` (row 0 at the lowest y); `None` outside.
    pub fn get(&self, col: u32, row: u32) -> Option<i8> {
        (col < self.width && row < self.height)
            .then(|| self.data[row as usize * self.width as usize + col as usize])
    }

    /// The value of the cell holding world point `(x, y)` (m); [`UNKNOWN`] outside the grid.
    pub fn at(&self, x: f64, y: f64) -> i8 {
        let c = ((x - self.origin[0]) / self.resolution).floor();
        let r = ((y - self.origin[1]) / self.resolution).floor();
        if !(c >= 0.0 && r >= 0.0 && c < f64::from(self.width) && r < f64::from(self.height)) {
            return UNKNOWN;
        }
        self.get(c as u32, r as u32).unwrap_or(UNKNOWN)
    }
}

const TILE: i64 = 32;
const TILE_CELLS: usize = (TILE * TILE) as usize;

/// The hit/miss grid, fed one scan at a time ([`ConsistencyGrid::add_scan`]) and scored at the
/// end ([`ConsistencyGrid::score`]).
#[derive(Debug, Clone)]
pub struct ConsistencyGrid {
    config: ConsistencyConfig,
    index: BTreeMap<(i64, i64), usize>,
    /// Per tile: `[hits, misses, static hits, map misses]` of its cells, row-major.
    tiles: Vec<Vec<[u32; 4]>>,
    last_tile: Option<((i64, i64), usize)>,
    last_key: Option<Pose2>,
    keyframes: usize,
    scans: usize,
    rays: u64,
}

impl ConsistencyGrid {
    /// An empty grid.
    pub fn new(config: ConsistencyConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(ConsistencyGrid {
            config,
            index: BTreeMap::new(),
            tiles: Vec::new(),
            last_tile: None,
            last_key: None,
            keyframes: 0,
            scans: 0,
            rays: 0,
        })
    }

    /// The parameters.
    pub fn config(&self) -> &ConsistencyConfig {
        &self.config
    }

    fn cell(&mut self, cx: i64, cy: i64) -> &mut [u32; 4] {
        let key = (cx.div_euclid(TILE), cy.div_euclid(TILE));
        let t = match self.last_tile {
            Some((k, t)) if k == key => t,
            _ => {
                let n = self.tiles.len();
                let t = *self.index.entry(key).or_insert(n);
                if t == n {
                    self.tiles.push(vec![[0; 4]; TILE_CELLS]);
                }
                self.last_tile = Some((key, t));
                t
            }
        };
        let i = (cy.rem_euclid(TILE) * TILE + cx.rem_euclid(TILE)) as usize;
        &mut self.tiles[t][i]
    }

    /// Offers one scan: `sensor` is the sensor pose in W at the scan (the final robot pose ⊕
    /// the mount), `ranges` (m; NaN or non-finite for invalid beams) at bearings
    /// `angle_min + k·angle_increment` (rad). Returns whether the scan was used as a keyframe.
    /// Scans with a non-finite pose or bearings are ignored.
    pub fn add_scan(
        &mut self,
        sensor: &Pose2,
        angle_min: f64,
        angle_increment: f64,
        ranges: &[f32],
    ) -> bool {
        self.add_scan_for_map(sensor, angle_min, angle_increment, ranges, None)
    }

    /// [`ConsistencyGrid::add_scan`], the scan also offered for the occupancy grid when
    /// `static_beams` is given: a bitset (beam `k` is bit `k % 64` of word `k / 64`; beams past
    /// its end are not static) of the beams the support grid held as static. Every used beam
    /// adds its misses to the map; only the static ones add their hit. Without `static_beams`
    /// the scan enters the score alone. The score does not depend on `static_beams`.
    pub fn add_scan_for_map(
        &mut self,
        sensor: &Pose2,
        angle_min: f64,
        angle_increment: f64,
        ranges: &[f32],
        static_beams: Option<&[u64]>,
    ) -> bool {
        self.scans += 1;
        if !(sensor.is_finite() && angle_min.is_finite() && angle_increment.is_finite()) {
            return false;
        }
        if let Some(k) = &self.last_key {
            let d = k.between(sensor);
            let moved = d.translation().norm() >= self.config.keyframe_travel_m;
            let turned = crate::geometry::wrap_angle(d.phi).abs() >= self.config.keyframe_turn_rad;
            if !(moved || turned) {
                return false;
            }
        }
        self.last_key = Some(*sensor);
        self.keyframes += 1;
        let step = if angle_increment.abs() > 0.0 {
            ((self.config.beam_spacing_rad / angle_increment.abs()) - 1e-9)
                .ceil()
                .max(1.0) as usize
        } else {
            1
        };
        let a = self.config.cell_m;
        let (ox, oy) = (sensor.x / a, sensor.y / a);
        for (k, &r) in ranges.iter().enumerate().step_by(step) {
            let r = f64::from(r);
            if !(r.is_finite() && r > 0.0 && r <= self.config.max_range_m) {
                continue;
            }
            let bearing = sensor.phi + angle_min + k as f64 * angle_increment;
            let (s, c) = bearing.sin_cos();
            self.rays += 1;
            let map = static_beams.map(|b| b.get(k / 64).is_some_and(|w| (w >> (k % 64)) & 1 == 1));
            self.cast(
                ox,
                oy,
                c,
                s,
                r / a,
                (r - self.config.miss_margin_m) / a,
                map,
            );
        }
        true
    }

    /// Traverses the cells from `(ox, oy)` along the unit direction `(dx, dy)` (all in cells):
    /// a miss in every cell entered before `free` cells of travel, a hit in the cell at `len`.
    /// `map`: offered for the occupancy grid (the misses count there too), and whether the beam
    /// is static (its hit counts there too).
    #[allow(clippy::too_many_arguments)]
    fn cast(&mut self, ox: f64, oy: f64, dx: f64, dy: f64, len: f64, free: f64, map: Option<bool>) {
        let map_miss = u32::from(map.is_some());
        let (ex, ey) = (ox + dx * len, oy + dy * len);
        let (end_x, end_y) = (ex.floor() as i64, ey.floor() as i64);
        if free > 0.0 {
            // Amanatides & Woo: t is the travel (cells) at which the ray leaves the current
            // cell in x or y.
            let (mut cx, mut cy) = (ox.floor() as i64, oy.floor() as i64);
            let sx: i64 = if dx > 0.0 { 1 } else { -1 };
            let sy: i64 = if dy > 0.0 { 1 } else { -1 };
            let next = |o: f64, c: i64, d: f64, s: i64| -> (f64, f64) {
                if d == 0.0 {
                    (f64::INFINITY, f64::INFINITY)
                } else {
                    let edge = if s > 0 { (c + 1) as f64 } else { c as f64 };
                    ((edge - o) / d, 1.0 / d.abs())
                }
            };
            let (mut tx, ddx) = next(ox, cx, dx, sx);
            let (mut ty, ddy) = next(oy, cy, dy, sy);
            let mut t = 0.0;
            while t < free && (cx, cy) != (end_x, end_y) {
                let cell = self.cell(cx, cy);
                cell[1] = cell[1].saturating_add(1);
                cell[3] = cell[3].saturating_add(map_miss);
                if tx < ty {
                    t = tx;
                    tx += ddx;
                    cx += sx;
                } else {
                    t = ty;
                    ty += ddy;
                    cy += sy;
                }
            }
        }
        let c = self.cell(end_x, end_y);
        c[0] = c[0].saturating_add(1);
        c[2] = c[2].saturating_add(u32::from(map == Some(true)));
    }

    /// The global occupancy grid of what has been offered for the map (see the module docs),
    /// cropped to the cells some map ray reached; an empty grid (no cell) without any.
    pub fn occupancy(&self, config: &OccupancyConfig) -> Result<OccupancyGrid, ConfigError> {
        config.validate()?;
        let seen = |c: &[u32; 4]| c[2] > 0 || c[3] > 0;
        let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        for (&(tx, ty), &t) in &self.index {
            for (i, c) in self.tiles[t].iter().enumerate() {
                if seen(c) {
                    let (cx, cy) = (tx * TILE + i as i64 % TILE, ty * TILE + i as i64 / TILE);
                    x0 = x0.min(cx);
                    x1 = x1.max(cx);
                    y0 = y0.min(cy);
                    y1 = y1.max(cy);
                }
            }
        }
        let a = self.config.cell_m;
        if x0 > x1 {
            return Ok(OccupancyGrid {
                resolution: a,
                ..OccupancyGrid::default()
            });
        }
        let (w, h) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let mut data = vec![UNKNOWN; w * h];
        for (&(tx, ty), &t) in &self.index {
            for (i, c) in self.tiles[t].iter().enumerate() {
                if !seen(c) {
                    continue;
                }
                let (cx, cy) = (tx * TILE + i as i64 % TILE, ty * TILE + i as i64 / TILE);
                let (s, f) = (f64::from(c[2]), f64::from(c[3]));
                data[(cy - y0) as usize * w + (cx - x0) as usize] =
                    if s >= config.occupied_ratio * (s + f) {
                        OCCUPIED
                    } else {
                        FREE
                    };
            }
        }
        Ok(OccupancyGrid {
            origin: [x0 as f64 * a, y0 as f64 * a],
            resolution: a,
            width: w as u32,
            height: h as u32,
            data,
        })
    }

    /// The score of what has been offered.
    pub fn score(&self) -> ConsistencyScore {
        let (mut hits, mut crisp, mut cells) = (0u64, 0u64, 0u64);
        let mut entropy = 0.0;
        // Tiles in key order: the float sum below is the same for the same scans.
        for &t in self.index.values() {
            for &[h, m, _, _] in &self.tiles[t] {
                if h == 0 {
                    continue;
                }
                hits += u64::from(h);
                cells += 1;
                if h >= m {
                    crisp += u64::from(h);
                }
                let p = f64::from(h) / (f64::from(h) + f64::from(m));
                entropy += binary_entropy(p);
            }
        }
        ConsistencyScore {
            crisp_share: if hits > 0 {
                crisp as f64 / hits as f64
            } else {
                0.0
            },
            mean_entropy_bits: if cells > 0 {
                entropy / cells as f64
            } else {
                0.0
            },
            keyframes: self.keyframes,
            scans: self.scans,
            rays: self.rays,
            hit_cells: cells,
        }
    }
}

/// The static beams of the scan `pipeline` has just stepped, as a bitset (beam `k` is bit
/// `k % 64` of word `k / 64`) in `bits` (resized): the valid beams whose end point, at the pose
/// the support grid was last updated with ([`Pipeline::grid_pose`]), lies in a cell of support
/// `μ_S ≥` the extractor's support threshold, the test the extractor applies. Without any grid
/// update (baseline mode) every valid beam is static. Meaningful only after a scan that the
/// grid took at once (one that has its estimate in the step's output: not a feature scan,
/// which waits in the pipeline for its bridge).
pub fn static_beams(pipeline: &Pipeline, bits: &mut Vec<u64>) {
    let beams = pipeline.last_scan().beams();
    let grid = pipeline.grid();
    let pose = pipeline.grid_pose();
    let tau = pipeline.config().extractor.support_threshold;
    let no_grid = grid.updates() == 0;
    bits.clear();
    bits.resize(beams.len().div_ceil(64), 0);
    for (k, b) in beams.iter().enumerate() {
        if b.is_valid() && (no_grid || grid.supports(&pose.transform_point(&b.point), tau)) {
            bits[k / 64] |= 1 << (k % 64);
        }
    }
}

/// One scan kept by a [`MapRecorder`].
#[derive(Debug, Clone)]
struct RecordedScan {
    estimate: ScanEstimate,
    angle_min: f64,
    angle_increment: f64,
    ranges: Vec<f32>,
    static_beams: Vec<u64>,
}

/// Keeps, scan after scan, what the occupancy grid of a run needs (the ranges, the static
/// beams, the estimate for its final pose) beside a [`Pipeline`]; outside the pipeline, so it
/// allocates (about 4 bytes a beam). Only the scans the grid took at once are kept (all but the
/// feature scans).
#[derive(Debug, Clone, Default)]
pub struct MapRecorder {
    scans: Vec<RecordedScan>,
}

impl MapRecorder {
    /// An empty recorder.
    pub fn new() -> Self {
        MapRecorder::default()
    }

    /// Scans kept.
    pub fn len(&self) -> usize {
        self.scans.len()
    }

    /// True before any scan was kept.
    pub fn is_empty(&self) -> bool {
        self.scans.is_empty()
    }

    /// Forgets every scan.
    pub fn clear(&mut self) {
        self.scans.clear();
    }

    /// Keeps the scan `pipeline` has just stepped with `out`, when `out` has its estimate.
    pub fn record(&mut self, pipeline: &Pipeline, out: &StepOutput) {
        let index = pipeline.scans().wrapping_sub(1);
        let Some(e) = out.finished().find(|e| e.index == index) else {
            return;
        };
        let scan = pipeline.last_scan();
        let mut bits = Vec::new();
        static_beams(pipeline, &mut bits);
        let ranges = scan.ranges_f32().collect();
        let first = scan.beams().first().map_or(0.0, |b| b.bearing);
        self.scans.push(RecordedScan {
            estimate: *e,
            angle_min: first,
            angle_increment: scan.angle_increment,
            ranges,
            static_beams: bits,
        });
    }

    /// The occupancy grid of the kept scans, each cast from its final pose
    /// ([`Pipeline::smoothed_pose`]) ⊕ the mount.
    pub fn occupancy(
        &self,
        pipeline: &Pipeline,
        consistency: &ConsistencyConfig,
        config: &OccupancyConfig,
    ) -> Result<OccupancyGrid, ConfigError> {
        let mut grid = ConsistencyGrid::new(*consistency)?;
        let mount = pipeline.config().mount;
        for s in &self.scans {
            let sensor = pipeline.smoothed_pose(&s.estimate).compose(&mount);
            grid.add_scan_for_map(
                &sensor,
                s.angle_min,
                s.angle_increment,
                &s.ranges,
                Some(&s.static_beams),
            );
        }
        grid.occupancy(config)
    }
}

impl MapRecorder {
    /// The map cloud of the kept scans (`crate::localize`), each at its final pose
    /// ([`Pipeline::smoothed_pose`]) ⊕ the mount: the reference of a later localization.
    pub fn cloud(
        &self,
        pipeline: &Pipeline,
        config: &crate::localize::MapCloudConfig,
    ) -> Result<Vec<nalgebra::Vector2<f64>>, ConfigError> {
        let mut b = crate::localize::MapCloudBuilder::new(*config)?;
        let mount = pipeline.config().mount;
        for s in &self.scans {
            let sensor = pipeline.smoothed_pose(&s.estimate).compose(&mount);
            b.add_scan(
                &sensor,
                s.angle_min,
                s.angle_increment,
                &s.ranges,
                &s.static_beams,
            );
        }
        Ok(b.cloud())
    }
}

/// `H(p) = −p log₂ p − (1 − p) log₂(1 − p)` (bits), 0 at 0 and 1.
fn binary_entropy(p: f64) -> f64 {
    let term = |q: f64| if q > 0.0 { -q * q.log2() } else { 0.0 };
    term(p) + term(1.0 - p)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square room of side `2·half` seen from `pose` by a 360-beam scan, ranges exact.
    fn room_scan(pose: &Pose2, half: f64) -> Vec<f32> {
        (0..360)
            .map(|k| {
                let b = pose.phi + (k as f64).to_radians();
                let (s, c) = b.sin_cos();
                let tx = if c > 0.0 {
                    (half - pose.x) / c
                } else if c < 0.0 {
                    (-half - pose.x) / c
                } else {
                    f64::INFINITY
                };
                let ty = if s > 0.0 {
                    (half - pose.y) / s
                } else if s < 0.0 {
                    (-half - pose.y) / s
                } else {
                    f64::INFINITY
                };
                tx.min(ty) as f32
            })
            .collect()
    }

    fn score_of(poses: &[Pose2], believed: &[Pose2]) -> ConsistencyScore {
        let mut g = ConsistencyGrid::new(ConsistencyConfig::default()).unwrap();
        for (p, b) in poses.iter().zip(believed) {
            g.add_scan(b, 0.0, 1f64.to_radians(), &room_scan(p, 3.0));
        }
        g.score()
    }

    #[test]
    fn consistent_room_is_crisp_and_a_shifted_visit_is_not() {
        let poses: Vec<Pose2> = (0..20)
            .map(|i| Pose2::new(-1.5 + 0.15 * i as f64, 0.3 * (i as f64 * 0.7).sin(), 0.1))
            .collect();
        let good = score_of(&poses, &poses);
        assert!(good.crisp_share > 0.95, "{good:?}");
        // The second half believed 0.3 m off: its walls are doubled.
        let mut bad = poses.clone();
        for p in bad.iter_mut().skip(10) {
            p.x += 0.3;
        }
        let broken = score_of(&poses, &bad);
        assert!(
            broken.crisp_share < good.crisp_share - 0.1,
            "{good:?} {broken:?}"
        );
        assert!(broken.mean_entropy_bits > good.mean_entropy_bits);
    }

    #[test]
    fn occupancy_has_the_walls_and_not_what_was_not_static() {
        let mut g = ConsistencyGrid::new(ConsistencyConfig::default()).unwrap();
        let poses: Vec<Pose2> = (0..20)
            .map(|i| Pose2::new(-1.5 + 0.15 * i as f64, 0.2, 0.0))
            .collect();
        for (i, p) in poses.iter().enumerate() {
            let mut ranges = room_scan(p, 3.0);
            let mut bits = vec![u64::MAX; ranges.len().div_ceil(64)];
            // A person at 1 m ahead in the first scans, not static.
            if i < 5 {
                ranges[..5].fill(1.0);
                bits[0] &= !0b1_1111;
            }
            g.add_scan_for_map(p, 0.0, 1f64.to_radians(), &ranges, Some(&bits));
        }
        let score = g.score();
        let occ = g.occupancy(&OccupancyConfig::default()).unwrap();
        assert!((occ.resolution - 0.05).abs() < 1e-12);
        // On the wall line, either cell beside it (the end points fall on the line).
        let walls = [
            (3.0, 0.5, 1.0, 0.0),
            (-3.0, -1.0, -1.0, 0.0),
            (0.3, 3.0, 0.0, 1.0),
        ];
        for (x, y, dx, dy) in walls {
            let near = [-0.01, 0.01].map(|e| occ.at(x + e * dx, y + e * dy));
            assert!(near.contains(&OCCUPIED), "wall at {x} {y}: {near:?}");
        }
        for (x, y) in [(0.0, 0.0), (1.0, 1.0), (-1.0, 0.2), (-0.5, 0.2)] {
            assert_eq!(occ.at(x, y), FREE, "inside at {x} {y}");
        }
        assert_eq!(occ.at(10.0, 0.0), UNKNOWN);
        // The score is that of the same scans offered without the map.
        let mut plain = ConsistencyGrid::new(ConsistencyConfig::default()).unwrap();
        for (i, p) in poses.iter().enumerate() {
            let mut ranges = room_scan(p, 3.0);
            if i < 5 {
                ranges[..5].fill(1.0);
            }
            plain.add_scan(p, 0.0, 1f64.to_radians(), &ranges);
        }
        assert_eq!(plain.score(), score);
        assert!(plain
            .occupancy(&OccupancyConfig::default())
            .unwrap()
            .data
            .is_empty());
        assert!(OccupancyConfig {
            occupied_ratio: 0.0
        }
        .validate()
        .is_err());
    }

    #[test]
    fn keyframes_skip_a_robot_standing_still() {
        let poses = vec![Pose2::new(0.0, 0.0, 0.0); 5];
        let s = score_of(&poses, &poses);
        assert_eq!((s.scans, s.keyframes), (5, 1));
    }

    #[test]
    fn invalid_input_is_ignored_and_config_checked() {
        let mut g = ConsistencyGrid::new(ConsistencyConfig::default()).unwrap();
        assert!(!g.add_scan(&Pose2::new(f64::NAN, 0.0, 0.0), 0.0, 0.01, &[1.0]));
        assert!(g.add_scan(&Pose2::IDENTITY, 0.0, 0.01, &[f32::NAN, -1.0, 1e9, 0.0]));
        assert_eq!(
            g.score(),
            ConsistencyScore {
                keyframes: 1,
                scans: 2,
                ..ConsistencyScore::default()
            }
        );
        let bad = ConsistencyConfig {
            cell_m: 0.0,
            ..ConsistencyConfig::default()
        };
        assert!(ConsistencyGrid::new(bad).is_err());
    }
}
