//! The front end of one scan (the paper's section III): the fuzzy support grid that every scan
//! updates, and the grid-assisted extraction of SPmodel segments (range clustering, IEPF,
//! weighted line fitting) from one scan in ten.

pub mod cluster;
pub mod extract;
pub mod grid;
pub mod iepf;
pub mod linefit;
pub mod segment;

pub use extract::{ExtractError, ExtractStats, Extractor, ExtractorConfig, SegmentBuffer};
