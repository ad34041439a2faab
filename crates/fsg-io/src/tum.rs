//! TUM trajectory files (`formats.md` §8): one pose per line, `timestamp tx ty tz qx qy qz qw`,
//! space separated, exactly 8 columns, `#` comments; the quaternion is Hamilton with w last.
//!
//! A planar pose `(x, y, θ)` is written as `tz = 0`, `qx = qy = 0`, `qz = sin(θ/2)`,
//! `qw = cos(θ/2)`. Numbers are written with Rust's shortest round-trip formatting, so every
//! `f64` (stamps at Unix-epoch scale included) reads back bit-identical, and never in exponent
//! notation, which evo's and numpy's readers accept.

use std::fmt;
use std::io::{self, BufRead, Write};
use std::path::PathBuf;

use fsg_core::Pose2;

use crate::record::StampedPose;

/// What went wrong with a trajectory file (TUM or KITTI).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TrajectoryErrorKind {
    /// Reading or writing failed.
    Io(io::ErrorKind, String),
    /// A line has the wrong number of columns.
    ColumnCount {
        /// Columns expected.
        expected: usize,
        /// Columns found.
        found: usize,
    },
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
    /// The quaternion (TUM) or rotation block (KITTI) has (near) zero norm.
    DegenerateRotation,
    /// A pose to write has a non-finite stamp or component.
    NonFinitePose,
}

/// An error reading or writing a trajectory file, with its position.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrajectoryError {
    /// The file, when known.
    pub path: Option<PathBuf>,
    /// 1-based line (for writing: the pose's line in the output); 0 when not line-related.
    pub line: u64,
    /// What went wrong.
    pub kind: TrajectoryErrorKind,
}

impl TrajectoryError {
    pub(crate) fn new(line: u64, kind: TrajectoryErrorKind) -> Self {
        TrajectoryError {
            path: None,
            line,
            kind,
        }
    }

    pub(crate) fn io(line: u64, e: io::Error) -> Self {
        TrajectoryError::new(line, TrajectoryErrorKind::Io(e.kind(), e.to_string()))
    }

    /// The same error, naming `path`.
    pub fn in_file(mut self, path: impl Into<PathBuf>) -> Self {
        self.path = Some(path.into());
        self
    }
}

impl fmt::Display for TrajectoryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.path {
            Some(p) => write!(f, "{}:{}: ", p.display(), self.line)?,
            None => write!(f, "line {}: ", self.line)?,
        }
        match &self.kind {
            TrajectoryErrorKind::Io(_, m) => write!(f, "IO error: {m}"),
            TrajectoryErrorKind::ColumnCount { expected, found } => {
                write!(f, "expected {expected} columns, found {found}")
            }
            TrajectoryErrorKind::BadNumber { column } => {
                write!(f, "column {column} is not a number")
            }
            TrajectoryErrorKind::NotFinite { column } => write!(f, "column {column} is not finite"),
            TrajectoryErrorKind::DegenerateRotation => write!(f, "rotation has zero norm"),
            TrajectoryErrorKind::NonFinitePose => write!(f, "pose is not finite"),
        }
    }
}

impl std::error::Error for TrajectoryError {}

/// Parses the numbers of one line into `out`; exactly `out.len()` columns.
pub(crate) fn parse_columns(line: &str, no: u64, out: &mut [f64]) -> Result<(), TrajectoryError> {
    let mut n = 0;
    for (c, tok) in line.split_ascii_whitespace().enumerate() {
        n = c + 1;
        if c >= out.len() {
            continue;
        }
        let v: f64 = tok.parse().map_err(|_| {
            TrajectoryError::new(no, TrajectoryErrorKind::BadNumber { column: c + 1 })
        })?;
        if !v.is_finite() {
            return Err(TrajectoryError::new(
                no,
                TrajectoryErrorKind::NotFinite { column: c + 1 },
            ));
        }
        out[c] = v;
    }
    if n != out.len() {
        return Err(TrajectoryError::new(
            no,
            TrajectoryErrorKind::ColumnCount {
                expected: out.len(),
                found: n,
            },
        ));
    }
    Ok(())
}

/// Writes TUM lines one pose at a time.
pub struct TumWriter<W: Write> {
    out: W,
    lines: u64,
}

impl<W: Write> TumWriter<W> {
    /// A writer into `out` (wrap files in a `BufWriter`).
    pub fn new(out: W) -> Self {
        TumWriter { out, lines: 0 }
    }

    /// Writes one pose. A non-finite stamp or pose is refused (evo cannot read it).
    pub fn write(&mut self, p: &StampedPose) -> Result<(), TrajectoryError> {
        let line = self.lines + 1;
        if !(p.stamp.is_finite() && p.pose.is_finite()) {
            return Err(TrajectoryError::new(
                line,
                TrajectoryErrorKind::NonFinitePose,
            ));
        }
        let (qz, qw) = (p.pose.phi / 2.0).sin_cos();
        writeln!(
            self.out,
            "{} {} {} 0 0 0 {} {}",
            p.stamp, p.pose.x, p.pose.y, qz, qw
        )
        .map_err(|e| TrajectoryError::io(line, e))?;
        self.lines = line;
        Ok(())
    }

    /// Flushes and returns the inner writer.
    pub fn finish(mut self) -> Result<W, TrajectoryError> {
        self.out
            .flush()
            .map_err(|e| TrajectoryError::io(self.lines, e))?;
        Ok(self.out)
    }
}

/// Writes a whole trajectory.
pub fn write_tum<W: Write>(out: W, poses: &[StampedPose]) -> Result<W, TrajectoryError> {
    let mut w = TumWriter::new(out);
    for p in poses {
        w.write(p)?;
    }
    w.finish()
}

/// The heading (rad) of a unit quaternion `(qx, qy, qz, qw)`: the yaw of its z-y-x Euler
/// angles, `atan2(2(qw qz + qx qy), 1 − 2(qy² + qz²))`, computed on the normalised quaternion.
/// Roll and pitch, if any, are dropped (a planar projection).
pub fn quaternion_yaw(qx: f64, qy: f64, qz: f64, qw: f64) -> Option<f64> {
    let n2 = qx * qx + qy * qy + qz * qz + qw * qw;
    if !(n2 > 1e-24 && n2.is_finite()) {
        return None;
    }
    Some((2.0 * (qw * qz + qx * qy)).atan2(n2 - 2.0 * (qy * qy + qz * qz)))
}

/// Reads a TUM trajectory; `tz` and the out-of-plane rotation are dropped.
pub fn read_tum<R: BufRead>(input: R) -> Result<Vec<StampedPose>, TrajectoryError> {
    let mut out = Vec::new();
    let mut v = [0.0; 8];
    for (i, line) in input.lines().enumerate() {
        let no = i as u64 + 1;
        let line = line.map_err(|e| TrajectoryError::io(no, e))?;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        parse_columns(line, no, &mut v)?;
        let yaw = quaternion_yaw(v[4], v[5], v[6], v[7])
            .ok_or_else(|| TrajectoryError::new(no, TrajectoryErrorKind::DegenerateRotation))?;
        out.push(StampedPose::new(v[0], Pose2::new(v[1], v[2], yaw)));
    }
    Ok(out)
}
