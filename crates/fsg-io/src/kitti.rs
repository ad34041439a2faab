//! KITTI pose files (`formats.md` §9): one pose per line, the 12 numbers of the row-major
//! 3×4 matrix `[R | t]`, space separated, no timestamps. A planar pose `(x, y, θ)` is
//! `cosθ −sinθ 0 x  sinθ cosθ 0 y  0 0 1 0`. Since the format has no stamps, write a parallel
//! times file ([`write_times`], one float second per line, as KITTI's `times.txt`), one line
//! per pose of the TUM file, in the same order.

use std::io::{BufRead, Write};

use fsg_core::Pose2;

use crate::record::StampedPose;
use crate::tum::{parse_columns, TrajectoryError, TrajectoryErrorKind};

/// Writes KITTI lines one pose at a time.
pub struct KittiWriter<W: Write> {
    out: W,
    lines: u64,
}

impl<W: Write> KittiWriter<W> {
    /// A writer into `out` (wrap files in a `BufWriter`).
    pub fn new(out: W) -> Self {
        KittiWriter { out, lines: 0 }
    }

    /// Writes one pose; a non-finite pose is refused.
    pub fn write(&mut self, p: &Pose2) -> Result<(), TrajectoryError> {
        let line = self.lines + 1;
        if !p.is_finite() {
            return Err(TrajectoryError::new(
                line,
                TrajectoryErrorKind::NonFinitePose,
            ));
        }
        let (s, c) = p.phi.sin_cos();
        writeln!(
            self.out,
            "{} {} 0 {} {} {} 0 {} 0 0 1 0",
            c, -s, p.x, s, c, p.y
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

/// Writes the poses of a trajectory (stamps dropped; see [`write_times`]).
pub fn write_kitti<W: Write>(out: W, poses: &[StampedPose]) -> Result<W, TrajectoryError> {
    let mut w = KittiWriter::new(out);
    for p in poses {
        w.write(&p.pose)?;
    }
    w.finish()
}

/// Writes the stamps of a trajectory, one per line (s, shortest round-trip formatting).
pub fn write_times<W: Write>(mut out: W, poses: &[StampedPose]) -> Result<W, TrajectoryError> {
    for (i, p) in poses.iter().enumerate() {
        let line = i as u64 + 1;
        if !p.stamp.is_finite() {
            return Err(TrajectoryError::new(
                line,
                TrajectoryErrorKind::NonFinitePose,
            ));
        }
        writeln!(out, "{}", p.stamp).map_err(|e| TrajectoryError::io(line, e))?;
    }
    out.flush().map_err(|e| TrajectoryError::io(0, e))?;
    Ok(out)
}

/// Reads a KITTI pose file as planar poses: `x = t_x`, `y = t_y`, `θ = atan2(R_10, R_00)`
/// (the heading of the projected x axis; z and out-of-plane rotation dropped).
pub fn read_kitti<R: BufRead>(input: R) -> Result<Vec<Pose2>, TrajectoryError> {
    let mut out = Vec::new();
    let mut v = [0.0; 12];
    for (i, line) in input.lines().enumerate() {
        let no = i as u64 + 1;
        let line = line.map_err(|e| TrajectoryError::io(no, e))?;
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        parse_columns(line, no, &mut v)?;
        let (r00, r10) = (v[0], v[4]);
        if r00.hypot(r10) < 1e-12 {
            return Err(TrajectoryError::new(
                no,
                TrajectoryErrorKind::DegenerateRotation,
            ));
        }
        out.push(Pose2::new(v[3], v[7], r10.atan2(r00)));
    }
    Ok(out)
}

/// Reads a times file (one stamp per line, s).
pub fn read_times<R: BufRead>(input: R) -> Result<Vec<f64>, TrajectoryError> {
    let mut out = Vec::new();
    let mut v = [0.0; 1];
    for (i, line) in input.lines().enumerate() {
        let no = i as u64 + 1;
        let line = line.map_err(|e| TrajectoryError::io(no, e))?;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        parse_columns(line, no, &mut v)?;
        out.push(v[0]);
    }
    Ok(out)
}
