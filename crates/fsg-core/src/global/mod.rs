//! The global level of hierarchical SLAM: local maps of the paper's EKF, closed into bases of a
//! pose graph, with loop edges between them.

pub mod graph;
pub mod hierarchy;
pub mod level;
