//! The relations metric of Kümmerle et al. (2009), "On measuring the accuracy of SLAM
//! algorithms" (`formats.md` §10.3).
//!
//! A relation `(t1, t2, δ*)` is the true pose of the robot at `t2` seen from its pose at `t1`.
//! For an estimated trajectory, with `x̂_1`, `x̂_2` the estimates at those stamps, the error of
//! the relation is
//!
//! ```text
//! ε = δ̂ ⊖ δ*,   δ̂ = x̂_2 ⊖ x̂_1 = (⊖x̂_1) ⊕ x̂_2,   so   ε = (⊖δ*) ⊕ δ̂,
//! ```
//!
//! whose translational part `‖ε_t‖` (m) and rotational part `|wrap(ε_φ)|` (deg) are averaged
//! over the relations. `‖ε_t‖` is the same whichever way round the difference is taken, since
//! `⊖ε` has the same translation norm. The paper reports the mean and standard deviation of
//! both the absolute errors (m, deg) and the squared errors (m², deg²); [`RelationsReport`]
//! carries both. Only relative poses enter, so the metric is invariant to the frame of the
//! estimate.

use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader};
use std::path::{Path, PathBuf};

use fsg_core::geometry::wrap_angle;
use fsg_core::{ConfigError, Pose2};

use crate::record::StampedPose;

/// One ground-truth relation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Relation {
    /// Stamp of the reference pose (s).
    pub t1: f64,
    /// Stamp of the related pose (s).
    pub t2: f64,
    /// The true pose at `t2` in the frame of the pose at `t1` (m, m, rad).
    pub delta: Pose2,
}

/// What went wrong with a relations file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RelationsErrorKind {
    /// The file could not be read.
    Io(io::ErrorKind, String),
    /// A line has neither 8 (`t1 t2 x y z roll pitch yaw`) nor 5 (`t1 t2 x y yaw`) columns.
    ColumnCount(usize),
    /// A column is not a number.
    BadNumber {
        /// 1-based column.
        column: usize,
    },
    /// A column is NaN or infinite.
    NotFinite {
        /// 1-based column.
        column: usize,
    },
}

/// An error reading a relations file, with its position.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RelationsError {
    /// The file, when read from one.
    pub path: Option<PathBuf>,
    /// 1-based line; 0 when opening failed.
    pub line: u64,
    /// What went wrong.
    pub kind: RelationsErrorKind,
}

impl fmt::Display for RelationsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.path {
            Some(p) => write!(f, "{}:{}: ", p.display(), self.line)?,
            None => write!(f, "line {}: ", self.line)?,
        }
        match &self.kind {
            RelationsErrorKind::Io(_, m) => write!(f, "read error: {m}"),
            RelationsErrorKind::ColumnCount(n) => write!(
                f,
                "expected 8 columns (t1 t2 x y z roll pitch yaw) or 5 (t1 t2 x y yaw), found {n}"
            ),
            RelationsErrorKind::BadNumber { column } => {
                write!(f, "column {column} is not a number")
            }
            RelationsErrorKind::NotFinite { column } => write!(f, "column {column} is not finite"),
        }
    }
}

impl std::error::Error for RelationsError {}

/// Parses relations, one per line: `t1 t2 x y z roll pitch yaw` (the benchmark files; z, roll
/// and pitch are ignored, a planar metric) or `t1 t2 x y yaw`. Blank lines and lines starting
/// with `#` are skipped.
pub fn parse_relations<R: BufRead>(input: R) -> Result<Vec<Relation>, RelationsError> {
    let mut out = Vec::new();
    let err = |line: u64, kind| RelationsError {
        path: None,
        line,
        kind,
    };
    for (i, line) in input.lines().enumerate() {
        let no = i as u64 + 1;
        let line = line.map_err(|e| err(no, RelationsErrorKind::Io(e.kind(), e.to_string())))?;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut v = [0.0f64; 8];
        let mut n = 0;
        for (c, tok) in line.split_ascii_whitespace().enumerate() {
            if c >= 8 {
                n = c + 1;
                continue;
            }
            let x: f64 = tok
                .parse()
                .map_err(|_| err(no, RelationsErrorKind::BadNumber { column: c + 1 }))?;
            if !x.is_finite() {
                return Err(err(no, RelationsErrorKind::NotFinite { column: c + 1 }));
            }
            v[c] = x;
            n = c + 1;
        }
        let (x, y, yaw) = match n {
            8 => (v[2], v[3], v[7]),
            5 => (v[2], v[3], v[4]),
            _ => return Err(err(no, RelationsErrorKind::ColumnCount(n))),
        };
        out.push(Relation {
            t1: v[0],
            t2: v[1],
            delta: Pose2::new(x, y, yaw),
        });
    }
    Ok(out)
}

/// Reads a relations file ([`parse_relations`]).
pub fn read_relations(path: &Path) -> Result<Vec<Relation>, RelationsError> {
    let file = File::open(path).map_err(|e| RelationsError {
        path: Some(path.to_path_buf()),
        line: 0,
        kind: RelationsErrorKind::Io(e.kind(), e.to_string()),
    })?;
    parse_relations(BufReader::new(file)).map_err(|mut e| {
        e.path = Some(path.to_path_buf());
        e
    })
}

/// Largest `|t2 − t1|` (s) of the short relations, whose errors [`RelationsReport`] gives
/// apart: the local accuracy (drift over 10 s), which the long relations of a loop hide.
pub const SHORT_RELATIONS_S: f64 = 10.0;

/// Configuration of the evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelationsConfig {
    /// Largest stamp difference (s) between a relation's stamp and the trajectory pose it is
    /// matched to. Default 1 ms: the benchmark's stamps equal the scan stamps to better than
    /// 1e-5 s (`formats.md` §10.3), and 1 ms is far below any scan period (≥ 13 ms for an
    /// LMS 200), so a scan can never be matched to its neighbour. A trajectory that holds only
    /// some scans leaves the other relations unmatched rather than matched to a wrong pose.
    pub tolerance_s: f64,
}

impl Default for RelationsConfig {
    fn default() -> Self {
        RelationsConfig { tolerance_s: 1e-3 }
    }
}

impl RelationsConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.tolerance_s.is_finite() && self.tolerance_s >= 0.0) {
            return Err(ConfigError::new(
                "relations.tolerance_s",
                "must be finite and ≥ 0",
            ));
        }
        Ok(())
    }
}

/// Mean and spread of a set of errors.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stats {
    /// Number of values.
    pub count: usize,
    /// Mean (unit of the values; 0 when empty).
    pub mean: f64,
    /// Sample standard deviation, `n − 1` in the denominator (unit of the values; 0 for fewer
    /// than 2 values).
    pub std: f64,
    /// Largest value (unit of the values; 0 when empty).
    pub max: f64,
}

impl Stats {
    /// Statistics of `values` (two-pass, for accuracy).
    pub fn of(values: impl Iterator<Item = f64> + Clone) -> Stats {
        let (mut n, mut sum, mut max) = (0usize, 0.0, 0.0f64);
        for v in values.clone() {
            n += 1;
            sum += v;
            max = max.max(v);
        }
        if n == 0 {
            return Stats::default();
        }
        let mean = sum / n as f64;
        let ss: f64 = values.map(|v| (v - mean) * (v - mean)).sum();
        let std = if n > 1 {
            (ss / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        Stats {
            count: n,
            mean,
            std,
            max,
        }
    }
}

/// The error of one matched relation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelationError {
    /// Index of the relation in the input.
    pub index: usize,
    /// The estimated relative pose `δ̂ = x̂_2 ⊖ x̂_1` (m, m, rad).
    pub estimated: Pose2,
    /// The error `ε = δ̂ ⊖ δ*` (m, m, rad).
    pub error: Pose2,
    /// `‖ε_t‖` (m).
    pub translation_m: f64,
    /// `|wrap(ε_φ)|` (deg).
    pub rotation_deg: f64,
}

/// Result of [`evaluate`].
#[derive(Debug, Clone, PartialEq)]
pub struct RelationsReport {
    /// Per matched relation, in input order.
    pub errors: Vec<RelationError>,
    /// Indices of the relations with a stamp not found in the trajectory within the tolerance.
    pub unmatched: Vec<usize>,
    /// Translational error `‖ε_t‖` (m).
    pub translation_m: Stats,
    /// Rotational error `|ε_φ|` (deg).
    pub rotation_deg: Stats,
    /// Squared translational error (m²).
    pub translation_sq_m2: Stats,
    /// Squared rotational error (deg²).
    pub rotation_sq_deg2: Stats,
    /// Translational error `‖ε_t‖` of the relations with `|t2 − t1| ≤` [`SHORT_RELATIONS_S`] (m).
    pub short_translation_m: Stats,
    /// Rotational error `|ε_φ|` of the relations with `|t2 − t1| ≤` [`SHORT_RELATIONS_S`] (deg).
    pub short_rotation_deg: Stats,
}

impl fmt::Display for RelationsReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} relations ({} unmatched): translation {:.3} ± {:.3} m, rotation {:.2} ± {:.2} deg \
             (squared: {:.4} ± {:.4} m², {:.2} ± {:.2} deg²); within {} s: {} relations, \
             translation {:.4} ± {:.4} m, rotation {:.2} ± {:.2} deg",
            self.errors.len(),
            self.unmatched.len(),
            self.translation_m.mean,
            self.translation_m.std,
            self.rotation_deg.mean,
            self.rotation_deg.std,
            self.translation_sq_m2.mean,
            self.translation_sq_m2.std,
            self.rotation_sq_deg2.mean,
            self.rotation_sq_deg2.std,
            SHORT_RELATIONS_S,
            self.short_translation_m.count,
            self.short_translation_m.mean,
            self.short_translation_m.std,
            self.short_rotation_deg.mean,
            self.short_rotation_deg.std,
        )
    }
}

/// The error of one relation for the estimates `x1` (at `t1`) and `x2` (at `t2`).
pub fn relation_error(x1: &Pose2, x2: &Pose2, truth: &Pose2) -> (Pose2, Pose2) {
    let estimated = x1.between(x2);
    (estimated, truth.between(&estimated))
}

/// Evaluates a trajectory against relations. Each relation stamp is matched to the trajectory
/// pose with the nearest stamp, within [`RelationsConfig::tolerance_s`]; the trajectory need
/// not be sorted (ties go to the earlier pose in the input). Poses with non-finite stamps or
/// components are ignored.
pub fn evaluate(
    relations: &[Relation],
    trajectory: &[StampedPose],
    config: &RelationsConfig,
) -> Result<RelationsReport, ConfigError> {
    config.validate()?;
    let mut order: Vec<usize> = (0..trajectory.len())
        .filter(|&i| trajectory[i].stamp.is_finite() && trajectory[i].pose.is_finite())
        .collect();
    // Stable sort: equal stamps keep input order.
    order.sort_by(|&a, &b| trajectory[a].stamp.total_cmp(&trajectory[b].stamp));
    let nearest = |t: f64| -> Option<&Pose2> {
        let k = order.partition_point(|&i| trajectory[i].stamp < t);
        let mut best: Option<(f64, usize)> = None;
        // The candidates: the last pose before t, and the first at or after it.
        for j in [k.wrapping_sub(1), k] {
            if let Some(&i) = order.get(j) {
                let d = (trajectory[i].stamp - t).abs();
                let better = match best {
                    None => true,
                    Some((bd, _)) => d < bd,
                };
                if d <= config.tolerance_s && better {
                    best = Some((d, i));
                }
            }
        }
        // Walk back to the first pose of a run of equal stamps.
        best.map(|(_, i)| {
            let s = trajectory[i].stamp;
            let first = order.partition_point(|&j| trajectory[j].stamp < s);
            &trajectory[order[first]].pose
        })
    };
    let mut errors = Vec::with_capacity(relations.len());
    let mut unmatched = Vec::new();
    for (index, r) in relations.iter().enumerate() {
        match (nearest(r.t1), nearest(r.t2)) {
            (Some(x1), Some(x2)) => {
                let (estimated, error) = relation_error(x1, x2, &r.delta);
                errors.push(RelationError {
                    index,
                    estimated,
                    error,
                    translation_m: error.translation().norm(),
                    rotation_deg: wrap_angle(error.phi).abs().to_degrees(),
                });
            }
            _ => unmatched.push(index),
        }
    }
    let t = errors.iter().map(|e| e.translation_m);
    let r = errors.iter().map(|e| e.rotation_deg);
    let short = |e: &&RelationError| {
        let rel = &relations[e.index];
        (rel.t2 - rel.t1).abs() <= SHORT_RELATIONS_S
    };
    let short_t = errors.iter().filter(short).map(|e| e.translation_m);
    let short_r = errors.iter().filter(short).map(|e| e.rotation_deg);
    Ok(RelationsReport {
        short_translation_m: Stats::of(short_t),
        short_rotation_deg: Stats::of(short_r),
        translation_m: Stats::of(t.clone()),
        rotation_deg: Stats::of(r.clone()),
        translation_sq_m2: Stats::of(t.map(|v| v * v)),
        rotation_sq_deg2: Stats::of(r.map(|v| v * v)),
        errors,
        unmatched,
    })
}
