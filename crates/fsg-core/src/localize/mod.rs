//! Localization on a saved map: the pose of every scan in the map frame W of an earlier
//! mapping run, without changing that map.
//!
//! # Model
//!
//! The map is the **map cloud** of the mapping run ([`MapCloudBuilder`]): the end points of
//! the beams the fuzzy support grid held as static, at the run's final (loop-corrected) poses,
//! one mean point per 2.5 cm cell. It is the reference of one correlative matcher
//! (`matching::correlative`, the loop matcher of the local maps) whose field covers the whole
//! map: a likelihood field with its max-pooled pyramid, exact branch and bound over a window,
//! Gauss–Newton point-to-line refinement against the lines of the cloud's neighbourhoods, and
//! the inlier score. The map is rasterised once, at construction; nothing is ever added to it,
//! so points that match nothing (a moved cupboard, people, unmapped rooms) are left unpaired
//! by the refinement's gates and only lower the score.
//!
//! Every scan:
//!
//! 1. **Prediction**: the last pose ⊕ the wheel increment since the previous scan (without
//!    odometry, the last motion again).
//! 2. **Free-space veto** (the pipeline's use of the FSG, eqs. 5–6): the localizer keeps its
//!    own support grid, updated with every scan at its localized pose; a scan point landing
//!    where it holds `μ_E ≥` [`LocalizerConfig::free_space_veto`] at the prediction is a
//!    person crossing seen-empty space and is left out.
//! 3. **Tracking**: the matcher's search in a small window around the prediction
//!    ([`LocalizerConfig::track_xy_m`], [`LocalizerConfig::track_phi_rad`]), then the
//!    refinement. A match scoring at least [`LocalizerConfig::track_min_score`] is the pose;
//!    otherwise the prediction is kept (coasting), and after
//!    [`LocalizerConfig::lost_after_s`] of failures in a row the robot is **lost**.
//! 4. **Global relocalization** (no pose yet, or lost): the same branch and bound over the
//!    whole map and every heading (Hess et al.'s search at map scale). A match scoring at least
//!    [`LocalizerConfig::relocalize_min_score`] is tracked for
//!    [`LocalizerConfig::confirm_scans`] more scans; when they all match the robot is
//!    **relocalized** from there on.
//!
//! Why the scan-to-cloud match rather than the EKF with the saved segments as known features:
//! the cloud holds every static surface the run saw (corners, short walls, pillars), where the
//! segment map holds only the lines that IEPF extracted; a match of 180–361 points against it
//! reaches a few millimetres in the simulator, while one EKF step with a handful of segments
//! is limited by the segments' own covariance; and a whole-map search needs no data
//! association. The segment map is still kept in the map folder with its covariances.
//!
//! Everything is allocated in [`Localizer::new`]; a step allocates nothing.

mod cloud;
mod config;
#[cfg(test)]
mod tests;

use nalgebra::{Matrix3, Vector2};

use crate::frontend::grid::FuzzyGrid;
use crate::geometry::Pose2;
use crate::matching::correlative::{LoopError, LoopMatch, LoopMatcher};
use crate::pipeline::PipelineConfig;
use crate::sensor::scan::{Scan, ScanError};
use crate::sensor::SensorModel;
use crate::ConfigError;

pub use cloud::MapCloudBuilder;
pub use config::{LocalizerConfig, MapCloudConfig};

/// Where the localizer stands at a scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LocalizeStatus {
    /// No pose: before the first relocalization, or after the tracking failed for
    /// [`LocalizerConfig::lost_after_s`] (a kidnapped robot), or while a global match waits for
    /// its confirmation.
    Lost,
    /// The pose follows the map (matched at this scan, or coasted on the prediction for less
    /// than [`LocalizerConfig::lost_after_s`]).
    Tracking,
    /// The scan at which a global match was confirmed: the pose is known again from here.
    Relocalized,
}

impl LocalizeStatus {
    /// `lost`, `tracking` or `relocalized`: the name in the outputs.
    pub fn name(self) -> &'static str {
        match self {
            LocalizeStatus::Lost => "lost",
            LocalizeStatus::Tracking => "tracking",
            LocalizeStatus::Relocalized => "relocalized",
        }
    }
}

/// The result of one scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalizeEstimate {
    /// Index of the scan (0-based, every input scan counts).
    pub index: u64,
    /// Stamp of the scan (s).
    pub stamp: f64,
    /// Lost, tracking or relocalized.
    pub status: LocalizeStatus,
    /// The robot pose `x_WR` in the map frame (m, rad); `None` when lost.
    pub pose: Option<Pose2>,
    /// Differential covariance of `pose` (m², m·rad, rad², SPmodel: the true pose is
    /// `pose ⊕ d`, `d ~ N(0, C)` in the robot frame); the matcher's for a matched scan, zero
    /// when lost.
    pub covariance: Matrix3<f64>,
    /// Whether the scan was matched against the map (false when coasting or lost).
    pub matched: bool,
    /// Score of the scan's match (fraction of its points within the inlier distance of a
    /// map point, in [0, 1]); 0 without a match.
    pub score: f64,
    /// Scan points offered to the matcher.
    pub points: usize,
    /// Scan points left out by the free-space veto.
    pub vetoed: usize,
}

/// Why a localizer could not be built or a scan not be used.
#[derive(Debug, Clone, PartialEq)]
pub enum LocalizeError {
    /// A parameter out of its domain.
    Config(ConfigError),
    /// The map cloud has fewer points than the matcher needs (`matcher.min_points`).
    MapTooSmall {
        /// Points in the map.
        points: usize,
    },
    /// The map is too large for the matcher's field at its resolution (6000 cells a side).
    MapTooLarge {
        /// Larger side of the map's bounding box with the margin (m).
        side_m: f64,
    },
    /// A map point is NaN or infinite.
    NotFinite,
    /// The scan could not be converted.
    Scan(ScanError),
    /// A stamp that is not finite or goes back (s).
    BadStamp(f64),
}

impl std::fmt::Display for LocalizeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LocalizeError::Config(e) => write!(f, "{e}"),
            LocalizeError::MapTooSmall { points } => {
                write!(f, "the map has {points} points, too few to match against")
            }
            LocalizeError::MapTooLarge { side_m } => write!(
                f,
                "the map ({side_m:.1} m across) is too large for the matcher's field at its \
                 resolution"
            ),
            LocalizeError::NotFinite => write!(f, "a map point is not finite"),
            LocalizeError::Scan(e) => write!(f, "scan: {e:?}"),
            LocalizeError::BadStamp(s) => write!(f, "stamp {s} is not finite or goes back"),
        }
    }
}

impl std::error::Error for LocalizeError {}

impl From<ConfigError> for LocalizeError {
    fn from(e: ConfigError) -> Self {
        LocalizeError::Config(e)
    }
}

/// Counters of a localization run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LocalizeCounts {
    /// Scans stepped.
    pub scans: u64,
    /// Scans matched against the map while tracking.
    pub matched: u64,
    /// Scans without a pose.
    pub lost_scans: u64,
    /// Times the tracking was declared lost.
    pub losses: u64,
    /// Confirmed global matches.
    pub relocalizations: u64,
    /// Global searches run.
    pub searches: u64,
}

/// The localizer (see the module docs).
#[derive(Debug, Clone)]
pub struct Localizer {
    config: LocalizerConfig,
    matcher: LoopMatcher,
    model: SensorModel,
    mount: Pose2,
    scan: Scan,
    query: Vec<Vector2<f64>>,
    grid: FuzzyGrid,
    /// Centre of the matcher's field in W (m): the map is shifted by `−centre`.
    centre: Vector2<f64>,
    /// The pose `x_WR` being tracked or confirmed.
    pose: Option<Pose2>,
    /// `Some(n)` while a global match is being confirmed: `n` tracking matches so far.
    confirming: Option<u32>,
    failing_since: Option<f64>,
    last_search: Option<f64>,
    last_odometry: Option<Pose2>,
    last_motion: Pose2,
    last_stamp: Option<f64>,
    counts: LocalizeCounts,
}

impl Localizer {
    /// A localizer on the map cloud `map` (points in W, m), with the sensor model, mount,
    /// beam capacity and support-grid parameters of `pipeline` (those the mapping or the
    /// replay set up for the scanner).
    pub fn new(
        config: LocalizerConfig,
        pipeline: &PipelineConfig,
        map: &[Vector2<f64>],
    ) -> Result<Self, LocalizeError> {
        config.validate()?;
        pipeline.validate()?;
        if map.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return Err(LocalizeError::NotFinite);
        }
        if map.len() < config.matcher.min_points.max(3) {
            return Err(LocalizeError::MapTooSmall { points: map.len() });
        }
        let (mut lo, mut hi) = (map[0], map[0]);
        for p in map {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let centre = (lo + hi) / 2.0;
        let half = ((hi - lo) / 2.0).max();
        let mut mc = config.matcher;
        let res = mc.resolution_m;
        mc.extent_m = half + config.map_margin_m + res;
        // The robot is inside the map's bounding box: every place of it is in the window.
        mc.search_xy_m = half + 2.0 * res;
        mc.search_phi_rad = std::f64::consts::PI;
        mc.max_reference_points = map.len();
        mc.max_query_points = pipeline.max_beams;
        if 2.0 * mc.extent_m / res > 6000.0 {
            return Err(LocalizeError::MapTooLarge {
                side_m: 2.0 * mc.extent_m,
            });
        }
        let mut matcher = LoopMatcher::new(mc)?;
        let shifted: Vec<Vector2<f64>> = map.iter().map(|p| p - centre).collect();
        matcher.set_reference(&shifted).map_err(|e| match e {
            LoopError::NotFinite => LocalizeError::NotFinite,
            _ => LocalizeError::MapTooSmall { points: map.len() },
        })?;
        Ok(Localizer {
            matcher,
            model: SensorModel::new(pipeline.sensor)?,
            mount: pipeline.mount,
            scan: Scan::with_capacity(pipeline.max_beams),
            query: Vec::with_capacity(pipeline.max_beams),
            grid: FuzzyGrid::new(pipeline.grid)?,
            centre,
            pose: None,
            confirming: None,
            failing_since: None,
            last_search: None,
            last_odometry: None,
            last_motion: Pose2::IDENTITY,
            last_stamp: None,
            counts: LocalizeCounts::default(),
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LocalizerConfig {
        &self.config
    }

    /// The counters so far.
    pub fn counts(&self) -> LocalizeCounts {
        self.counts
    }

    /// The pose being tracked (`x_WR`, m, rad), if any.
    pub fn pose(&self) -> Option<Pose2> {
        self.pose.filter(|_| self.confirming.is_none())
    }

    /// Starts tracking from a known pose `x_WR` (m, rad) instead of searching the whole map.
    pub fn set_pose(&mut self, pose: Pose2) {
        self.pose = pose.is_finite().then_some(pose);
        self.confirming = None;
        self.failing_since = None;
        self.last_motion = Pose2::IDENTITY;
        self.grid.clear();
    }

    /// One scan of LMS 200 value words in the configured range mode and variant;
    /// `odometry` the cumulative wheel-odometry pose at the scan, if any.
    pub fn step_words(
        &mut self,
        words: &[u16],
        stamp: f64,
        odometry: Option<Pose2>,
    ) -> Result<LocalizeEstimate, LocalizeError> {
        self.check_stamp(stamp)?;
        self.scan
            .fill_from_words(&self.model, &self.mount, words, stamp)
            .map_err(LocalizeError::Scan)?;
        Ok(self.process(stamp, odometry))
    }

    /// One scan of ranges (m; NaN, ±inf and values at or above the range mode's error codes
    /// are invalid) at bearings `angle_min + i·angle_increment` (rad).
    pub fn step_ranges<T: Copy + Into<f64>>(
        &mut self,
        ranges: &[T],
        angle_min: f64,
        angle_increment: f64,
        stamp: f64,
        odometry: Option<Pose2>,
    ) -> Result<LocalizeEstimate, LocalizeError> {
        self.check_stamp(stamp)?;
        self.scan
            .fill_from_ranges(
                &self.model,
                &self.mount,
                ranges,
                angle_min,
                angle_increment,
                stamp,
            )
            .map_err(LocalizeError::Scan)?;
        Ok(self.process(stamp, odometry))
    }

    fn check_stamp(&self, stamp: f64) -> Result<(), LocalizeError> {
        if !stamp.is_finite() || self.last_stamp.is_some_and(|t| stamp < t) {
            return Err(LocalizeError::BadStamp(stamp));
        }
        Ok(())
    }

    /// The scan's points (robot frame) into the query, without those the free-space veto
    /// removes at `at` (when given); returns the number vetoed.
    fn fill_query(&mut self, at: Option<&Pose2>) -> usize {
        self.query.clear();
        let veto = self.config.free_space_veto;
        let use_grid = at.is_some() && veto <= 1.0 && self.grid.updates() > 0;
        let mut vetoed = 0;
        for b in self.scan.beams() {
            if !b.is_valid() || b.range > self.config.max_range_m {
                continue;
            }
            if use_grid {
                let w = at.expect("checked").transform_point(&b.point);
                if self.grid.empty_at(&w) >= veto {
                    vetoed += 1;
                    continue;
                }
            }
            self.query.push(b.point);
        }
        vetoed
    }

    fn to_matcher(&self, x: &Pose2) -> Pose2 {
        Pose2::new(x.x - self.centre.x, x.y - self.centre.y, x.phi)
    }

    fn to_world(&self, x: &Pose2) -> Pose2 {
        Pose2::new(x.x + self.centre.x, x.y + self.centre.y, x.phi)
    }

    fn track(&mut self, prediction: &Pose2) -> Option<LoopMatch> {
        let guess = self.to_matcher(prediction);
        let (xy, phi) = (self.config.track_xy_m, self.config.track_phi_rad);
        let m = self
            .matcher
            .match_points_within(&self.query, &guess, xy, phi)
            .ok()?;
        (m.score >= self.config.track_min_score).then_some(m)
    }

    /// The whole-map search. A best heading on the border of ±π (the same rotation seen from
    /// both sides) is searched again from a guess turned by a quarter.
    fn search(&mut self) -> Option<LoopMatch> {
        self.counts.searches += 1;
        let mut guess = Pose2::IDENTITY;
        let mut r = self.matcher.match_points(&self.query, &guess);
        if r == Err(LoopError::WindowEdge) {
            guess.phi = std::f64::consts::FRAC_PI_2;
            r = self.matcher.match_points(&self.query, &guess);
        }
        r.ok()
            .filter(|m| m.score >= self.config.relocalize_min_score)
    }

    fn process(&mut self, stamp: f64, odometry: Option<Pose2>) -> LocalizeEstimate {
        let index = self.counts.scans;
        self.counts.scans += 1;
        self.last_stamp = Some(stamp);
        let increment = match (self.last_odometry, odometry) {
            (Some(a), Some(b)) => Some(a.between(&b)),
            _ => None,
        };
        if odometry.is_some() {
            self.last_odometry = odometry;
        }
        let motion = match (increment, odometry) {
            (Some(i), _) => i,
            (None, Some(_)) => Pose2::IDENTITY,
            (None, None) => self.last_motion,
        };
        let mut out = LocalizeEstimate {
            index,
            stamp,
            status: LocalizeStatus::Lost,
            pose: None,
            covariance: Matrix3::zeros(),
            matched: false,
            score: 0.0,
            points: 0,
            vetoed: 0,
        };
        match self.pose {
            Some(pose) => {
                let prediction = pose.compose(&motion);
                out.vetoed = self.fill_query(Some(&prediction));
                out.points = self.query.len();
                match self.track(&prediction) {
                    Some(m) => self.matched(m, &pose, &mut out),
                    None => self.failed(prediction, stamp, &mut out),
                }
            }
            None => {
                let due = self
                    .last_search
                    .is_none_or(|t| stamp - t >= self.config.search_every_s);
                if due {
                    self.last_search = Some(stamp);
                    out.vetoed = self.fill_query(None);
                    out.points = self.query.len();
                    if let Some(m) = self.search() {
                        out.score = m.score;
                        self.pose = Some(self.to_world(&m.pose));
                        self.last_motion = Pose2::IDENTITY;
                        self.failing_since = None;
                        self.grid.clear();
                        self.confirming = Some(0);
                        if self.config.confirm_scans == 0 {
                            self.confirmed(&m, &mut out);
                        }
                    }
                }
            }
        }
        if out.pose.is_none() {
            self.counts.lost_scans += 1;
        }
        out
    }

    /// A tracking match `m` from the previous pose `pose`.
    fn matched(&mut self, m: LoopMatch, pose: &Pose2, out: &mut LocalizeEstimate) {
        let x = self.to_world(&m.pose);
        self.last_motion = pose.between(&x);
        self.pose = Some(x);
        self.failing_since = None;
        // The grid is the localizer's own, at the matched poses; a scan it refuses (its
        // window) leaves it as it is.
        let _ = self.grid.update(&self.scan, &x);
        out.matched = true;
        out.score = m.score;
        match self.confirming {
            Some(n) if n + 1 >= self.config.confirm_scans => self.confirmed(&m, out),
            Some(n) => self.confirming = Some(n + 1),
            None => {
                self.counts.matched += 1;
                out.status = LocalizeStatus::Tracking;
                out.pose = Some(x);
                out.covariance = m.covariance;
            }
        }
    }

    fn confirmed(&mut self, m: &LoopMatch, out: &mut LocalizeEstimate) {
        self.confirming = None;
        self.counts.relocalizations += 1;
        out.status = LocalizeStatus::Relocalized;
        out.pose = self.pose;
        out.covariance = m.covariance;
    }

    /// No acceptable tracking match: coast on the prediction, or declare the robot lost.
    fn failed(&mut self, prediction: Pose2, stamp: f64, out: &mut LocalizeEstimate) {
        if self.confirming.is_some() {
            // The global match was a look-alike: search again.
            self.confirming = None;
            self.pose = None;
            return;
        }
        let since = *self.failing_since.get_or_insert(stamp);
        if stamp - since >= self.config.lost_after_s {
            self.pose = None;
            self.failing_since = None;
            self.last_search = None;
            self.grid.clear();
            self.counts.losses += 1;
            return;
        }
        self.pose = Some(prediction);
        out.status = LocalizeStatus::Tracking;
        out.pose = Some(prediction);
    }
}
