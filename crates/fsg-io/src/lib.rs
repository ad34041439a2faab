//! # fsg-io
//!
//! Log formats of fsgslam (`formats.md` of the shared reference material):
//!
//! * [`carmen`]: streaming reader of CARMEN logs (`.clf`, `.clf.bz2`, `.clf.gz`);
//! * [`relations`]: the relations metric of Kümmerle et al. (2009) against a `.relations` file;
//! * [`tum`] and [`kitti`]: trajectory files that evo reads.
//!
//! Every reader yields the format-independent [`LogRecord`]s of [`record`] through the
//! [`LogReader`] trait; [`open_log`] picks the reader from the file.

#![deny(missing_docs)]

pub mod carmen;
pub mod kitti;
pub mod record;
pub mod relations;
pub mod tum;

use std::fmt;
use std::path::Path;

pub use record::{
    LogReader, LogRecord, OdomRecord, ReadSummary, ScanRecord, ScanSource, StampedPose,
};

/// An error of any log reader.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LogError {
    /// From the CARMEN reader.
    Carmen(carmen::CarmenError),
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LogError::Carmen(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for LogError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LogError::Carmen(e) => Some(e),
        }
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
}

/// Opens a log with the reader its name asks for: CARMEN for anything else than `.mcap`.
pub fn open_log(path: &Path, options: &OpenOptions) -> Result<Box<dyn LogReader + Send>, LogError> {
    Ok(Box::new(carmen::CarmenReader::open(path, options.carmen)?))
}
