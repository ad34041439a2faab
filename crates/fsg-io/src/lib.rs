//! # fsg-io
//!
//! Log formats of fsgslam (`formats.md` of the shared reference material):
//!
//! * [`carmen`]: streaming reader of CARMEN logs (`.clf`, `.clf.bz2`, `.clf.gz`);
//! * [`relations`]: the relations metric of Kümmerle et al. (2009) against a `.relations` file;
//! * [`tum`] and [`kitti`]: trajectory files that evo reads;
//! * [`mcap`]: ROS 2 / ROS 1 / Foxglove MCAP logs in, ros2-profile MCAP out;
//! * [`convert`]: any readable log (CARMEN) to a ROS 2 MCAP log;
//! * [`segmap`]: the segment map as a JSON file that loads back;
//! * [`replay`]: odometry synchronised onto the scans, and the scan-rate probe of a replay;
//! * [`rangemode`]: the range mode and no-return value of a log, inferred from its ranges;
//! * [`noise`]: the range noise of a log, measured on its own scan matches;
//! * [`faults`]: wheel faults injected into the odometry of a log (robustness checks);
//! * [`perturb`]: deterministic log perturbations (dropped scans, stamp jitter).
//!
//! Every reader yields the format-independent [`LogRecord`]s of [`record`] through the
//! [`LogReader`] trait; [`open_log`] picks the reader from the file.

#![deny(missing_docs)]

pub mod carmen;
pub mod convert;
pub mod faults;
pub mod kitti;
pub mod mcap;
pub mod noise;
pub mod perturb;
pub mod rangemode;
pub mod record;
pub mod relations;
pub mod replay;
pub mod segmap;
pub mod tum;

use std::fmt;
use std::path::Path;

pub use record::{
    LogReader, LogRecord, OdomRecord, ReadSummary, ScanRecord, ScanSource, StampedPose,
};

/// An error of any log reader.
#[derive(Debug, Clone, PartialEq)]
pub enum LogError {
    /// From the CARMEN reader.
    Carmen(carmen::CarmenError),
    /// From the MCAP reader.
    Mcap(crate::mcap::McapError),
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LogError::Carmen(e) => write!(f, "{e}"),
            LogError::Mcap(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for LogError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LogError::Carmen(e) => Some(e),
            LogError::Mcap(e) => Some(e),
        }
    }
}

impl From<crate::mcap::McapError> for LogError {
    fn from(e: crate::mcap::McapError) -> Self {
        LogError::Mcap(e)
    }
}

impl From<carmen::CarmenError> for LogError {
    fn from(e: carmen::CarmenError) -> Self {
        LogError::Carmen(e)
    }
}

/// Options of [`open_log`], one per format.
#[derive(Debug, Clone, Default)]
pub struct OpenOptions {
    /// Options of the CARMEN reader.
    pub carmen: carmen::CarmenConfig,
    /// Options of the MCAP reader (topics).
    pub mcap: crate::mcap::McapOptions,
}

/// Opens a log with the reader it needs: MCAP for a directory (rosbag2) or a file that starts
/// with the MCAP magic bytes, CARMEN (plain, bzip2 or gzip) otherwise.
pub fn open_log(path: &Path, options: &OpenOptions) -> Result<Box<dyn LogReader + Send>, LogError> {
    if is_mcap(path) {
        Ok(Box::new(crate::mcap::McapReader::open(
            path,
            options.mcap.clone(),
        )?))
    } else {
        Ok(Box::new(carmen::CarmenReader::open(path, options.carmen)?))
    }
}

/// True for a directory or a file whose first bytes are the MCAP magic `\x89MCAP0\r\n`.
fn is_mcap(path: &Path) -> bool {
    use std::io::Read;
    if path.is_dir() {
        return true;
    }
    let mut magic = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .map(|_| &magic == b"\x89MCAP0\r\n")
        .unwrap_or(false)
}
