//! Scan matching, shared by the local and the global level: WLSM (the paper's weighted
//! point-to-line matcher, with its covariance) between consecutive scans, and the correlative
//! matcher (branch and bound over a likelihood field) that closes loops between local maps and
//! recovers the lidar-only odometry when WLSM has lost its guess.

pub mod correlative;
pub mod wlsm;
