//! # fsg-io
//!
//! Log formats of fsgslam (`formats.md` of the shared reference material):
//!
//! * [`input`]: a log input opened and read once (files, pipes, FIFOs), its format told from
//!   its content, and the report of what a run dropped or repaired on the way in;
//! * [`carmen`]: streaming reader of CARMEN logs (`.clf`, `.clf.bz2`, `.clf.gz`);
//! * [`relations`]: the relations metric of Kümmerle et al. (2009) against a `.relations` file;
//! * [`tum`] and [`kitti`]: trajectory files that evo reads;
//! * [`mcap`]: ROS 2 / ROS 1 / Foxglove MCAP logs in, ros2-profile MCAP out;
//! * [`convert`]: any readable log (CARMEN) to a ROS 2 MCAP log;
//! * [`segmap`]: the segment map as a JSON file that loads back;
//! * [`prepare`]: a log made ready for the pipeline, the one reader chain of every replay
//!   (odometry re-timed and synchronised onto the scans, stamps that never go back, what was
//!   repaired by kind) and its set-up (scan rate, range mode, range noise, mount);
//! * [`replay`]: the pieces of that chain: odometry synchronisation, fed stamps, scan rate;
//! * [`rangemode`]: the range mode and no-return value of a log, inferred from its ranges;
//! * [`noise`]: the range noise of a log, measured on its own scan matches;
//! * [`faults`]: wheel faults injected into the odometry of a log (robustness checks);
//! * [`perturb`]: deterministic log perturbations (dropped scans, stamp jitter).
//!
//! Every reader yields the format-independent [`LogRecord`]s of [`record`] through the
//! [`LogReader`] trait; [`open_log`] picks the reader from the content.

#![deny(missing_docs)]

pub mod carmen;
pub mod convert;
pub mod faults;
pub mod input;
pub mod kitti;
pub mod mapfolder;
pub mod mcap;
pub mod noise;
pub mod perturb;
pub mod prepare;
pub mod rangemode;
pub mod record;
pub mod relations;
pub mod replay;
pub mod retime;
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
    /// Opening the input: unreadable, or a format that cannot be read from it.
    Input(input::InputError),
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LogError::Carmen(e) => write!(f, "{e}"),
            LogError::Mcap(e) => write!(f, "{e}"),
            LogError::Input(e) => write!(f, "{e}"),
        }
    }
}

impl LogError {
    /// Whether the error ends the input (a truncated, corrupt or unreadable file) rather than
    /// spoiling one record.
    pub fn ends_input(&self) -> bool {
        use crate::mcap::McapErrorKind;
        match self {
            LogError::Mcap(m) => {
                matches!(m.kind, McapErrorKind::Format { .. } | McapErrorKind::Io(..))
            }
            LogError::Carmen(c) => matches!(c.kind, carmen::CarmenErrorKind::Io(..)),
            LogError::Input(_) => true,
        }
    }
}

impl std::error::Error for LogError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LogError::Carmen(e) => Some(e),
            LogError::Mcap(e) => Some(e),
            LogError::Input(e) => Some(e),
        }
    }
}

impl From<crate::mcap::McapError> for LogError {
    fn from(e: crate::mcap::McapError) -> Self {
        LogError::Mcap(e)
    }
}

impl From<input::InputError> for LogError {
    fn from(e: input::InputError) -> Self {
        LogError::Input(e)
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

/// Opens a log with the reader its content needs ([`input::LogInput`]): MCAP for a rosbag2
/// directory or content that starts with the MCAP magic bytes, CARMEN for text (plain, bzip2
/// or gzip); an error for a file named `.mcap` without the magic, for unknown content, and
/// for MCAP on a pipe. The input is opened once and read once, so pipes and FIFOs work.
pub fn open_log(path: &Path, options: &OpenOptions) -> Result<Box<dyn LogReader + Send>, LogError> {
    input::LogInput::open(path)?.into_reader(options)
}
