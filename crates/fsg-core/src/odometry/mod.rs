//! The motion between two EKF steps: the wheels' increments with their covariance, and the
//! paper's alternative odometry composed from WLSM matches of the scans in between.

pub mod altodom;
pub mod wheel;
