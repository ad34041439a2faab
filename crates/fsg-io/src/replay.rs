//! The pieces of a replay's reader chain ([`crate::prepare`]): odometry synchronised onto the
//! scans ([`OdomSync`], after [`crate::retime::Retime`] has dropped the
//! held odometry of scans that are to get it at their stamps) and the scan-rate probe
//! ([`scan_rate_hz`]).
//!
//! Odometry for the scans of a log whose odometry comes as separate records (ROS 2 MCAP:
//! nav_msgs/Odometry or /tf): each scan gets the odometry pose interpolated at its stamp between
//! the two odometry records around it (x, y linearly, the heading along the shorter arc).
//! Scans that carry their own odometry (CARMEN) pass through untouched.
//!
//! Records come in log-time order, so a scan waits until the first odometry record at or
//! after its stamp arrives. The wait is bounded ([`MAX_PENDING`] scans); past it, or at the
//! end of the log, a scan takes the last odometry pose when that is at most [`HOLD_S`] older,
//! else none (the pipeline then runs lidar-only for that scan).

use std::collections::VecDeque;

use crate::record::{LogRecord, ScanRecord};
use crate::LogError;
use fsg_core::geometry::wrap_angle;
use fsg_core::Pose2;

/// Scans held waiting for odometry: 1000, about 25 s at the LMS 200's 37.5 Hz, far more
/// than the latency between a scan and the next odometry message of any log seen.
pub const MAX_PENDING: usize = 1000;
/// Largest age of the last odometry pose given to a scan with no later odometry (s): 0.5 s,
/// a few odometry periods at the usual 10…50 Hz.
pub const HOLD_S: f64 = 0.5;

/// The pose at `t` between `(ta, a)` and `(tb, b)`, `ta ≤ t ≤ tb`.
pub fn interpolate(ta: f64, a: &Pose2, tb: f64, b: &Pose2, t: f64) -> Pose2 {
    let span = tb - ta;
    let u = if span > 0.0 {
        ((t - ta) / span).clamp(0.0, 1.0)
    } else {
        1.0
    };
    // At an end, that pose exactly (a + (b − a) need not be b in floating point): a scan and
    // an odometry message with the same stamp (converted CARMEN logs) get the logged pose.
    if u == 1.0 {
        return *b;
    }
    if u == 0.0 {
        return *a;
    }
    Pose2::new(
        a.x + u * (b.x - a.x),
        a.y + u * (b.y - a.y),
        wrap_angle(a.phi + u * wrap_angle(b.phi - a.phi)),
    )
}

/// Scans read ahead to measure a log's scan rate (`fsg-cli replay`, Python `replay_log`): 50,
/// over a second at any laser rate, few enough to hold in memory.
pub const RATE_PROBE_SCANS: usize = 50;

/// Median scan rate (Hz) of a sequence of stamps (s); NaN when it cannot be told. The grid's
/// per-update evidence is scaled to it (`GridConfig::scaled_to_rate`).
pub fn scan_rate_hz(stamps: impl Iterator<Item = f64>) -> f64 {
    let stamps: Vec<f64> = stamps.collect();
    let mut dt: Vec<f64> = stamps
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if dt.is_empty() {
        return f64::NAN;
    }
    dt.sort_by(f64::total_cmp);
    1.0 / dt[dt.len() / 2]
}

/// The time each scan is fed to the estimator at: its logged stamp, held at the latest stamp
/// so far when it goes back. Real logs have such stamps (the Intel log's ipc times step back
/// 1,612 times); the estimator needs time that never decreases, and the outputs keep the
/// logged stamp. Every replay feeds through it ([`crate::prepare::LogScans`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FedStamps {
    latest: f64,
}

impl Default for FedStamps {
    fn default() -> Self {
        FedStamps {
            latest: f64::NEG_INFINITY,
        }
    }
}

impl FedStamps {
    /// No stamp seen yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The time (s) to feed the scan logged at `stamp` (s): the latest finite stamp so far,
    /// this one included (minus infinity before the first, which the estimator refuses).
    pub fn feed(&mut self, stamp: f64) -> f64 {
        if stamp.is_finite() {
            self.latest = self.latest.max(stamp);
        }
        self.latest
    }
}

/// Scans with odometry, from the records of a log reader.
pub struct OdomSync<I> {
    records: I,
    /// The two latest odometry records, the older first.
    prev: Option<(f64, Pose2)>,
    last: Option<(f64, Pose2)>,
    pending: VecDeque<ScanRecord>,
    ready: VecDeque<Result<ScanRecord, LogError>>,
    done: bool,
}

impl<I: Iterator<Item = Result<LogRecord, LogError>>> OdomSync<I> {
    /// Wraps the records.
    pub fn new(records: I) -> Self {
        OdomSync {
            records,
            prev: None,
            last: None,
            pending: VecDeque::new(),
            ready: VecDeque::new(),
            done: false,
        }
    }

    /// The records read.
    pub fn get_ref(&self) -> &I {
        &self.records
    }

    fn hold(&self, mut s: ScanRecord) -> ScanRecord {
        s.odom = self
            .last
            .filter(|(t, _)| (s.stamp - t).abs() <= HOLD_S)
            .map(|(_, p)| p);
        s
    }

    /// A new odometry record `(t, pose)`: the scans waiting for it get theirs. A scan between
    /// the last record and this one is interpolated between the two; one stamped exactly at
    /// this record gets its pose (a converted log writes each scan's pose at its stamp); one
    /// logged after a later record (its stamp is before the last record's: the ACES log's
    /// ODOM lines now and then) is interpolated between the two records before this one.
    fn odometry(&mut self, t: f64, pose: Pose2) {
        while self.pending.front().is_some_and(|s| s.stamp <= t) {
            let mut s = self.pending.pop_front().expect("front exists");
            s.odom = match (self.prev, self.last) {
                (_, Some((ta, a))) if ta <= s.stamp => Some(interpolate(ta, &a, t, &pose, s.stamp)),
                _ if s.stamp == t => Some(pose),
                (Some((tp, p)), Some((ta, a))) if tp <= s.stamp => {
                    Some(interpolate(tp, &p, ta, &a, s.stamp))
                }
                // Before the first odometry record: the first pose when it is close enough.
                _ => ((t - s.stamp) <= HOLD_S).then_some(pose),
            };
            self.ready.push_back(Ok(s));
        }
        self.prev = self.last.replace((t, pose));
    }
}

impl<I: Iterator<Item = Result<LogRecord, LogError>>> Iterator for OdomSync<I> {
    type Item = Result<ScanRecord, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(r) = self.ready.pop_front() {
                return Some(r);
            }
            if self.done {
                let s = self.pending.pop_front()?;
                return Some(Ok(self.hold(s)));
            }
            match self.records.next() {
                None => self.done = true,
                Some(Err(e)) => {
                    // Keep the order: scans before the error go first (held odometry).
                    while let Some(s) = self.pending.pop_front() {
                        let s = self.hold(s);
                        self.ready.push_back(Ok(s));
                    }
                    self.ready.push_back(Err(e));
                }
                Some(Ok(LogRecord::Scan(s))) if s.odom.is_some() => self.ready.push_back(Ok(s)),
                Some(Ok(LogRecord::Scan(s))) => {
                    self.pending.push_back(s);
                    if self.pending.len() > MAX_PENDING {
                        let s = self.pending.pop_front().expect("non-empty");
                        let s = self.hold(s);
                        self.ready.push_back(Ok(s));
                    }
                }
                Some(Ok(LogRecord::Odometry(o))) => self.odometry(o.stamp, o.pose),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::fixtures::{odometry as odo, scan as scan_with};

    fn scan(t: f64) -> LogRecord {
        scan_with(t, None)
    }

    #[test]
    fn fed_stamps_hold_a_stamp_that_goes_back_and_skip_non_finite_ones() {
        let mut f = FedStamps::new();
        assert_eq!(f.feed(f64::NAN), f64::NEG_INFINITY);
        let fed: Vec<f64> = [1.0, 2.0, 1.5, 2.0, f64::NAN, 3.0, f64::INFINITY, 2.5]
            .iter()
            .map(|&t| f.feed(t))
            .collect();
        assert_eq!(fed, [1.0, 2.0, 2.0, 2.0, 2.0, 3.0, 3.0, 3.0]);
    }

    #[test]
    fn scans_get_interpolated_odometry_in_order() {
        let recs = vec![
            odo(0.0, Pose2::new(0.0, 0.0, 3.0)),
            scan(0.25),
            scan(0.5),
            odo(1.0, Pose2::new(2.0, -1.0, -3.0)),
            scan(1.2),
            scan(9.0),
        ];
        let out: Vec<ScanRecord> = OdomSync::new(recs.into_iter().map(Ok))
            .map(|r| r.unwrap())
            .collect();
        assert_eq!(out.len(), 4);
        let a = out[0].odom.unwrap();
        assert!((a.x - 0.5).abs() < 1e-12 && (a.y + 0.25).abs() < 1e-12);
        // 3 → −3 rad the short way (through π): a quarter of 2π − 6 past 3.
        let want = wrap_angle(3.0 + 0.25 * (2.0 * std::f64::consts::PI - 6.0));
        assert!((a.phi - want).abs() < 1e-12, "{} vs {want}", a.phi);
        assert_eq!(out[1].odom.unwrap().x, 1.0);
        // After the last odometry: held within 0.5 s, none beyond.
        assert_eq!(out[2].odom.unwrap().x, 2.0);
        assert_eq!(out[3].odom, None);
        assert_eq!(
            out.iter().map(|s| s.stamp).collect::<Vec<_>>(),
            [0.25, 0.5, 1.2, 9.0]
        );
    }

    #[test]
    fn a_scan_logged_after_a_later_odometry_record_is_interpolated_between_the_two() {
        let recs = vec![
            odo(0.0, Pose2::new(0.0, 0.0, 0.0)),
            odo(1.0, Pose2::new(1.0, 0.0, 0.5)),
            scan(0.75),
            scan(1.0),
            scan(1.5),
            odo(2.0, Pose2::new(3.0, 0.0, 0.5)),
        ];
        let out: Vec<ScanRecord> = OdomSync::new(recs.into_iter().map(Ok))
            .map(|r| r.unwrap())
            .collect();
        let x: Vec<f64> = out.iter().map(|s| s.odom.unwrap().x).collect();
        assert_eq!(x, [0.75, 1.0, 2.0]);
        assert_eq!(out[0].odom.unwrap().phi, 0.375);
    }
}
