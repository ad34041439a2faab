//! # fsg-core
//!
//! The zero-allocation core of fsgslam, after P. Skrzypczyński, *Spatial Uncertainty Management
//! for Simultaneous Localization and Mapping*. Equation numbers `(n)` are the paper's; section
//! numbers `§n` are those of `docs/algorithms.md` in the shared reference material.
//!
//! No IO lives here: the crate takes scans and odometry as values and returns estimates.
//! Every buffer is sized at construction; processing a scan allocates nothing.

#![deny(missing_docs)]

pub mod chi2;
pub mod ekf;
pub mod frontend;
pub mod geometry;
pub mod global;
pub mod localize;
pub mod map_consistency;
pub mod matching;
pub mod odometry;
pub mod pipeline;
pub mod sensor;
pub mod system;

pub use ekf::{EkfConfig, EkfSlam};
pub use frontend::grid::{CellSets, FuzzyGrid, GridConfig, GridError};
pub use frontend::segment::Segment;
pub use frontend::{ExtractError, ExtractStats, Extractor, ExtractorConfig, SegmentBuffer};
pub use geometry::Pose2;
pub use pipeline::{Mode, Pipeline, PipelineConfig, PipelineError, ScanEstimate, StepOutput};
pub use sensor::scan::{Beam, Scan, ScanError};
pub use sensor::{SensorConfig, SensorModel};
pub use system::{System, UnknownSystem};

/// A configuration parameter out of its domain.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// Dotted name of the parameter, e.g. `sensor.sigma_phi_deg`.
    pub parameter: &'static str,
    /// What is wrong with it.
    pub reason: &'static str,
}

impl ConfigError {
    /// A new error for `parameter`.
    pub const fn new(parameter: &'static str, reason: &'static str) -> Self {
        ConfigError { parameter, reason }
    }
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "invalid parameter {}: {}", self.parameter, self.reason)
    }
}

impl std::error::Error for ConfigError {}

/// The message of `e` followed by each of its causes, `outer: inner: …`: the text of an error
/// where no error-reporting crate prints the chain (an output field, a Python exception).
pub fn error_with_causes(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}
