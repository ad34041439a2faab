//! Grid-assisted segment extraction, the paper's section III.B (`docs/algorithms.md` §1, §5–§7):
//! keep the valid points of a scan whose FSG cell has `μ_S ≥ τ_S`, group them with
//! RANGECLUSTERING, drop small groups, split each group with IEPF, merge collinear neighbours
//! with a χ² test, and fit each piece into an SPmodel segment relative to the robot frame.
//!
//! The baseline of the paper's Fig. 5 and 6 (`ExtractorConfig::baseline`) is the same pipeline
//! with the FSG filter off and split-and-merge (§6.2) instead of IEPF. It keeps the same
//! breakpoint detector so that the comparison isolates the FSG.
//!
//! The FSG itself (`crate::frontend::grid::FuzzyGrid`) is updated by the caller at every scan; the
//! extractor only reads it. All buffers are sized at construction for a maximum number of beams.

use nalgebra::{Matrix2, Vector2};

use crate::frontend::cluster::{ClusterConfig, RangeClustering, RangePoint};
use crate::frontend::grid::FuzzyGrid;
use crate::frontend::iepf::{Piece, Segmenter, SplitConfig, SplitMethod};
use crate::frontend::linefit::FitConfig;
use crate::frontend::segment::Segment;
use crate::geometry::Pose2;
use crate::sensor::scan::Scan;
use crate::ConfigError;

/// Configuration of the extractor.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct ExtractorConfig {
    /// Keep only points in cells of high support (the paper's method). Default true.
    pub use_support: bool,
    /// Support threshold τ_S (dimensionless). Default 0.6: with the default grid one reading
    /// gives μ_S ≤ 0.04 and about 16 consecutive hits are needed, while the emptiness must stay
    /// below 0.4 (μ_S ≤ 1 − μ_A); a wall seen at every scan settles near 0.86.
    pub support_threshold: f64,
    /// RANGECLUSTERING.
    pub cluster: ClusterConfig,
    /// Splitting, merging and validation.
    pub split: SplitConfig,
    /// The weighted line fit.
    pub fit: FitConfig,
}

impl Default for ExtractorConfig {
    fn default() -> Self {
        ExtractorConfig {
            use_support: true,
            support_threshold: 0.6,
            cluster: ClusterConfig::default(),
            split: SplitConfig::default(),
            fit: FitConfig::default(),
        }
    }
}

impl ExtractorConfig {
    /// The paper's baseline: no FSG filter, split-and-merge (§6.2), everything else default.
    pub fn baseline() -> Self {
        ExtractorConfig {
            use_support: false,
            split: SplitConfig {
                method: SplitMethod::SplitAndMerge,
                ..SplitConfig::default()
            },
            ..ExtractorConfig::default()
        }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.support_threshold.is_finite() && (0.0..=1.0).contains(&self.support_threshold)) {
            return Err(ConfigError::new(
                "extractor.support_threshold",
                "must be in [0, 1]",
            ));
        }
        self.cluster.validate()?;
        self.split.validate()?;
        self.fit.validate()
    }
}

/// Why a scan could not be processed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExtractError {
    /// The scan has more beams than the extractor was built for.
    TooManyBeams {
        /// Beams in the scan.
        got: usize,
        /// Capacity of the extractor.
        capacity: usize,
    },
    /// The FSG filter is on but no grid was given.
    MissingGrid,
    /// The pose, the mount or the angular step is not finite.
    NotFinite,
}

impl std::fmt::Display for ExtractError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExtractError::TooManyBeams { got, capacity } => {
                write!(
                    f,
                    "scan has {got} beams, the extractor was built for {capacity}"
                )
            }
            ExtractError::MissingGrid => {
                write!(f, "the support filter is on but no grid was given")
            }
            ExtractError::NotFinite => write!(f, "pose, mount or angular step not finite"),
        }
    }
}

impl std::error::Error for ExtractError {}

/// A caller-owned output of fixed capacity for the segments of one scan.
#[derive(Debug, Clone)]
pub struct SegmentBuffer {
    items: Vec<Segment>,
    overflow: usize,
}

impl SegmentBuffer {
    /// An empty buffer for at most `capacity` segments.
    pub fn with_capacity(capacity: usize) -> Self {
        SegmentBuffer {
            items: Vec::with_capacity(capacity),
            overflow: 0,
        }
    }

    /// Empties the buffer (keeps the capacity).
    pub fn clear(&mut self) {
        self.items.clear();
        self.overflow = 0;
    }

    /// Appends a segment; false (and counted as overflow) when full.
    pub fn push(&mut self, s: Segment) -> bool {
        if self.items.len() < self.items.capacity() {
            self.items.push(s);
            true
        } else {
            self.overflow += 1;
            false
        }
    }

    /// The segments.
    pub fn as_slice(&self) -> &[Segment] {
        &self.items
    }

    /// Number of segments.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// True when there is no segment.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Capacity (segments).
    pub fn capacity(&self) -> usize {
        self.items.capacity()
    }

    /// Segments that did not fit since the last `clear`.
    pub fn overflow(&self) -> usize {
        self.overflow
    }
}

/// Counts of one extraction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ExtractStats {
    /// Beams with a range.
    pub valid: usize,
    /// Points kept by the support filter (all valid ones when it is off).
    pub kept: usize,
    /// Groups kept by the clustering.
    pub groups: usize,
    /// Segments written to the output.
    pub segments: usize,
    /// Accepted segments or groups lost because a buffer was full.
    pub lost: usize,
}

/// The segment extractor. See the module documentation.
#[derive(Debug, Clone)]
pub struct Extractor {
    config: ExtractorConfig,
    capacity: usize,
    clustering: RangeClustering,
    segmenter: Segmenter,
    kept: Vec<RangePoint>,
    pts: Vec<Vector2<f64>>,
    covs: Vec<Matrix2<f64>>,
    groups: Vec<(u32, u32)>,
    pieces: Vec<Piece>,
    ranges: Vec<(u32, u32)>,
    beams: Vec<u32>,
}

impl Extractor {
    /// An extractor for scans of at most `max_beams` beams.
    pub fn new(config: ExtractorConfig, max_beams: usize) -> Result<Self, ConfigError> {
        config.validate()?;
        let cap = max_beams.max(1);
        Ok(Extractor {
            config,
            capacity: cap,
            clustering: RangeClustering::new(config.cluster)?,
            segmenter: Segmenter::new(config.split, config.fit, cap)?,
            kept: Vec::with_capacity(cap),
            pts: Vec::with_capacity(cap),
            covs: Vec::with_capacity(cap),
            groups: Vec::with_capacity(cap / 2 + 1),
            pieces: Vec::with_capacity(cap),
            ranges: Vec::with_capacity(cap),
            beams: Vec::with_capacity(cap),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ExtractorConfig {
        &self.config
    }

    /// Extracts the segments of `scan` into `out` (cleared first), in the robot frame.
    /// `support` is the FSG and the robot's world pose at the scan (the one the grid was updated
    /// with); it is read only when `use_support` is on. Allocates nothing.
    pub fn extract(
        &mut self,
        scan: &Scan,
        support: Option<(&FuzzyGrid, &Pose2)>,
        out: &mut SegmentBuffer,
    ) -> Result<ExtractStats, ExtractError> {
        out.clear();
        self.kept.clear();
        self.pts.clear();
        self.covs.clear();
        self.ranges.clear();
        self.beams.clear();
        if scan.len() > self.capacity {
            return Err(ExtractError::TooManyBeams {
                got: scan.len(),
                capacity: self.capacity,
            });
        }
        if !(scan.mount.is_finite() && scan.angle_increment.is_finite()) {
            return Err(ExtractError::NotFinite);
        }
        let filter = if self.config.use_support {
            let (grid, pose) = support.ok_or(ExtractError::MissingGrid)?;
            if !pose.is_finite() {
                return Err(ExtractError::NotFinite);
            }
            Some((grid, *pose))
        } else {
            None
        };
        let mut stats = ExtractStats::default();
        for (i, b) in scan.beams().iter().enumerate() {
            if !b.is_valid() {
                continue;
            }
            stats.valid += 1;
            if let Some((grid, pose)) = &filter {
                if grid.support_at(&pose.transform_point(&b.point)) < self.config.support_threshold
                {
                    continue;
                }
            }
            self.kept.push(RangePoint {
                beam: i as u32,
                range: b.range,
                sigma_r: b.sigma_r,
            });
            self.pts.push(b.point);
            self.covs.push(b.covariance);
            self.beams.push(i as u32);
        }
        stats.kept = self.kept.len();
        stats.lost += self
            .clustering
            .cluster(&self.kept, scan.angle_increment, &mut self.groups);
        stats.groups = self.groups.len();
        let viewpoint = scan.mount.translation();
        for g in 0..self.groups.len() {
            let (a, b) = self.groups[g];
            self.pieces.clear();
            stats.lost +=
                self.segmenter
                    .segment(&self.pts, &self.covs, &viewpoint, a, b, &mut self.pieces);
            for p in &self.pieces {
                let seg = p
                    .fit
                    .segment(self.beams[p.start as usize], self.beams[p.end as usize - 1]);
                if out.push(seg) {
                    self.ranges.push((p.start, p.end));
                } else {
                    stats.lost += 1;
                }
            }
        }
        stats.segments = out.len();
        Ok(stats)
    }

    /// The beam indices of the points that segment `i` of the last extraction was fitted to.
    pub fn segment_beams(&self, i: usize) -> &[u32] {
        match self.ranges.get(i) {
            Some(&(a, b)) => &self.beams[a as usize..b as usize],
            None => &[],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::SensorModel;

    /// A room corner and a box, seen from the origin (robot frame = world).
    fn scan_of_box(scan: &mut Scan) {
        let model = SensorModel::default();
        let mut ranges = [0.0f64; 361];
        for (i, r) in ranges.iter_mut().enumerate() {
            let th = (-90.0 + 0.5 * i as f64).to_radians();
            let (s, c) = th.sin_cos();
            // Walls x = 3 and y = 2 and y = −2.5; a box face x = 1.5 for y in [−0.3, 0.3].
            let mut d = f64::INFINITY;
            if c > 1e-9 {
                d = d.min(3.0 / c);
                let t = 1.5 / c;
                if (t * s).abs() <= 0.3 {
                    d = d.min(t);
                }
            }
            if s > 1e-9 {
                d = d.min(2.0 / s);
            }
            if s < -1e-9 {
                d = d.min(-2.5 / s);
            }
            *r = d;
        }
        scan.fill_from_ranges(
            &model,
            &Pose2::IDENTITY,
            &ranges,
            -std::f64::consts::FRAC_PI_2,
            0.5f64.to_radians(),
            0.0,
        )
        .unwrap();
    }

    #[test]
    fn baseline_extracts_the_walls_and_the_box_face() {
        let mut scan = Scan::with_capacity(361);
        scan_of_box(&mut scan);
        let mut ex = Extractor::new(ExtractorConfig::baseline(), 361).unwrap();
        let mut out = SegmentBuffer::with_capacity(32);
        let st = ex.extract(&scan, None, &mut out).unwrap();
        assert_eq!(st.valid, 361);
        // Wall y = −2.5, wall x = 3 (two pieces either side of the box), the box face, wall y = 2.
        assert_eq!(out.len(), 5, "{:?}", out.as_slice());
        for (i, s) in out.as_slice().iter().enumerate() {
            // Free side on the left: the robot has a positive y in the segment frame.
            assert!(s.location.inverse_transform_point(&Vector2::zeros()).y > 1.0);
            assert!(
                s.covariance[(0, 0)] > 0.0
                    && s.covariance[(1, 1)] > 0.0
                    && s.covariance[(0, 1)] == 0.0
            );
            let beams = ex.segment_beams(i);
            assert_eq!(beams.len(), s.points as usize);
            assert_eq!(
                (beams[0], beams[beams.len() - 1]),
                (s.first_beam, s.last_beam)
            );
        }
        let face = out
            .as_slice()
            .iter()
            .find(|s| (s.center() - Vector2::new(1.5, 0.0)).norm() < 0.05)
            .expect("box face");
        assert!((face.length() - 0.6).abs() < 0.03, "{}", face.length());
        // With the filter on and an empty grid, nothing is supported.
        let grid = FuzzyGrid::new(crate::frontend::grid::GridConfig::default()).unwrap();
        let mut ex = Extractor::new(ExtractorConfig::default(), 361).unwrap();
        let st = ex
            .extract(&scan, Some((&grid, &Pose2::IDENTITY)), &mut out)
            .unwrap();
        assert_eq!((st.kept, out.len()), (0, 0));
        assert_eq!(
            ex.extract(&scan, None, &mut out),
            Err(ExtractError::MissingGrid)
        );
        let mut small = Extractor::new(ExtractorConfig::baseline(), 100).unwrap();
        assert!(matches!(
            small.extract(&scan, None, &mut out),
            Err(ExtractError::TooManyBeams { .. })
        ));
        // A full output counts what it lost.
        let mut two = SegmentBuffer::with_capacity(2);
        let mut ex = Extractor::new(ExtractorConfig::baseline(), 361).unwrap();
        let st = ex.extract(&scan, None, &mut two).unwrap();
        assert_eq!((two.len(), st.lost), (2, 3));
    }
}
