//! # fsg-sim
//!
//! A deterministic ground-truth simulator of a differential-drive robot with a SICK LMS 200 in
//! a 2-D world of wall segments, boxes and pillars, with people walking by.
//!
//! * Scans at the LMS 200 geometry and timing (75 Hz mirror, interlaced revolutions, the robot
//!   moving during a scan), as value words in the scenario's range mode with the error codes
//!   `…FFFh` (no echo) and `…FF7h` (beyond range).
//! * Range noise of eq. (3), with the bias of eq. (1) applied inversely (the raw range r_m
//!   satisfies `r_m + Δr'(r_m) = true range + noise`), so `fsg_core::SensorModel` recovers the
//!   truth; bearing noise of eq. (4).
//! * Mixed pixels where the beam footprint straddles a depth discontinuity, people (two legs
//!   each) crossing the scene, and wheel odometry with UMBmark systematic errors and wheel noise
//!   proportional to the travel (`fsg_core::odometry::wheel`).
//! * Ground truth for every scan: the true pose, and a [`BeamLabel`] for every beam.
//!
//! ```
//! use fsg_sim::{Frame, Scenario, Simulator};
//! let scenario = Scenario::preset("corridor-people").unwrap();
//! let mut sim = Simulator::new(scenario, 42);
//! let mut frame = Frame::default();
//! assert!(sim.next_frame(&mut frame));
//! assert_eq!(frame.words.len(), 361);
//! ```
//!
//! Same scenario and seed give bit-identical frames: all randomness comes from ChaCha8 streams
//! seeded by the seed (one for the scanner, one for the odometry).

#![deny(missing_docs)]

pub mod people;
pub mod presets;
pub mod scenario;
pub mod sim;
pub mod trajectory;
pub mod world;

pub use people::Person;
pub use presets::SCENARIOS;
pub use scenario::{native_scan_rate_hz, OdometryErrorConfig, Scenario};
pub use sim::{beam_time_offset, BeamGeometry, BeamLabel, Frame, Hit, Simulator, Target};
pub use trajectory::{Path, Trajectory};
pub use world::{Notch, Wall, World};
