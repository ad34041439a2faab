//! Odometry that a log's scans carry as a held copy, re-timed to the scans' stamps.
//!
//! A CARMEN logger writes into each `FLASER` line the odometry pose it last received, the pose of
//! the latest `ODOM` line (sample and hold). That pose is up to one odometry period old: on the
//! ACES log 0.03–0.18 s, so while the robot spins in place at 100°/s the scan's heading is off by
//! up to 10°, a different amount at every scan. The `ODOM` lines carry their own stamps; where the
//! scans' stamps are their acquisition times, the odometry interpolated at the scan's stamp
//! between the two `ODOM` lines around it is the pose the scan was taken at.
//!
//! [`Retime`] reads the first scans of a log (at most [`PROBE_SCANS`], until
//! [`PROBE_MOVING_SCANS`] were taken while the odometry moved) and re-times when all three hold:
//!
//! 1. the log has odometry records beside its scans;
//! 2. every scan taken while the odometry moved carries exactly the pose of the latest odometry
//!    record before it (within [`HELD_TOLERANCE`], the logs' six decimals), so it is a held copy
//!    and not an interpolation of its own;
//! 3. the scans' stamps are acquisition times: at most [`MAX_SHORT_INTERVAL_SHARE`] of the
//!    intervals between consecutive scans are shorter than a quarter of the median. Stamps that
//!    are receive times come in bunches (on the Intel log 6 % of the probe's intervals and 39 %
//!    of the whole log's are that short: scans 1 ms apart that were taken 0.2 s apart), and
//!    odometry interpolated at them is worse than the held copy (Intel's wheel odometry over
//!    10 s: 0.025 m held, 0.035 m interpolated at its stamps). A lost scan only lengthens an
//!    interval, so acquisition stamps have no short ones at all (ACES, MIT CSAIL: none).
//!
//! Then every scan's own odometry is dropped, and [`crate::replay::OdomSync`] gives it the pose
//! interpolated at its stamp. On ACES (both checks pass) the wheel odometry's relation error
//! within 10 s goes from 0.0386 m to 0.0338 m (`docs/tuning-frontend.md`).

use std::collections::VecDeque;

use fsg_core::geometry::wrap_angle;
use fsg_core::Pose2;

use crate::record::LogRecord;
use crate::LogError;

/// Most scans read ahead to decide (about 2 min of the ACES log, 27 s at 37.5 Hz).
pub const PROBE_SCANS: usize = 1000;
/// Scans after which a log whose scans carry no odometry of their own, or that has no odometry
/// records, is passed through.
const NO_OWN_ODOMETRY_SCANS: usize = 50;
/// Scans taken while the odometry moved that decide whether the scans' poses are held copies.
pub const PROBE_MOVING_SCANS: usize = 20;
/// Largest difference (m, rad) between a scan's own odometry and the latest odometry record for
/// the scan's pose to count as that record's copy: CARMEN writes both with six decimals.
pub const HELD_TOLERANCE: f64 = 1e-6;
/// Largest share of scan intervals shorter than a quarter of the median for the stamps to count
/// as acquisition times: one in a hundred, for a stamp that is off now and then (0 on ACES and
/// MIT CSAIL, 0.06 in Intel's probe).
pub const MAX_SHORT_INTERVAL_SHARE: f64 = 0.01;

/// What the probe of a log found, and whether its scans' odometry is re-timed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetimeDecision {
    /// The scans' own odometry is dropped and interpolated at their stamps instead.
    pub retimed: bool,
    /// Scans read in the probe.
    pub probe_scans: usize,
    /// Odometry records read in the probe.
    pub odometry_records: usize,
    /// Scans of the probe that carry their own odometry.
    pub own_odometry_scans: usize,
    /// Scans of the probe with their own odometry, taken while the odometry moved.
    pub moving_scans: usize,
    /// Of those, the scans whose odometry is the latest odometry record's pose.
    pub held_scans: usize,
    /// Share of the probe's scan intervals shorter than a quarter of their median (NaN with
    /// fewer than two scans).
    pub short_interval_share: f64,
}

impl RetimeDecision {
    /// Why the odometry is, or is not, re-timed, in one sentence.
    pub fn reason(&self) -> &'static str {
        if self.retimed {
            "the scans carry the latest odometry record's pose (a held copy) and their stamps are \
             acquisition times: odometry interpolated at the scan stamps"
        } else if self.own_odometry_scans == 0 {
            "the scans carry no odometry of their own: odometry records interpolated at the scan \
             stamps, where there are any"
        } else if self.odometry_records == 0 {
            "no odometry records beside the scans: the scans' odometry as logged"
        } else if self.moving_scans < PROBE_MOVING_SCANS {
            "too few scans taken while the odometry moved to tell: the scans' odometry as logged"
        } else if self.held_scans < self.moving_scans {
            "the scans' odometry is not a copy of the latest odometry record: as logged"
        } else {
            "the scans' stamps come in bunches (receive times): the scans' held odometry as logged"
        }
    }
}

/// Records of a log with the scans' held odometry dropped where it is to be re-timed (see the
/// module documentation). Everything else passes through unchanged and in order.
pub struct Retime<I> {
    records: I,
    buffer: VecDeque<Result<LogRecord, LogError>>,
    decision: Option<RetimeDecision>,
}

impl<I: Iterator<Item = Result<LogRecord, LogError>>> Retime<I> {
    /// Wraps the records of a log; nothing is read before the first `next`.
    pub fn new(records: I) -> Self {
        Retime {
            records,
            buffer: VecDeque::new(),
            decision: None,
        }
    }

    /// The decision, once the first record has been asked for.
    pub fn decision(&self) -> Option<RetimeDecision> {
        self.decision
    }

    fn probe(&mut self) -> RetimeDecision {
        let mut d = RetimeDecision {
            retimed: false,
            probe_scans: 0,
            odometry_records: 0,
            own_odometry_scans: 0,
            moving_scans: 0,
            held_scans: 0,
            short_interval_share: f64::NAN,
        };
        let (mut last, mut prev): (Option<Pose2>, Option<Pose2>) = (None, None);
        let mut stamps = Vec::new();
        while d.probe_scans < PROBE_SCANS && d.moving_scans < PROBE_MOVING_SCANS {
            let Some(rec) = self.records.next() else {
                break;
            };
            let ends = rec.as_ref().is_err_and(|e| e.ends_input());
            match &rec {
                Ok(LogRecord::Odometry(o)) => {
                    d.odometry_records += 1;
                    prev = last.replace(o.pose);
                }
                Ok(LogRecord::Scan(s)) => {
                    d.probe_scans += 1;
                    stamps.push(s.stamp);
                    d.own_odometry_scans += usize::from(s.odom.is_some());
                    if let (Some(own), Some(l), Some(p)) = (s.odom, last, prev) {
                        if !same(&l, &p) {
                            d.moving_scans += 1;
                            d.held_scans += usize::from(same(&own, &l));
                        }
                    }
                }
                Err(_) => {}
            }
            self.buffer.push_back(rec);
            // Scans without odometry of their own (ROS logs), or a log without odometry
            // records, have nothing to re-time.
            let nothing = d.own_odometry_scans == 0 || d.odometry_records == 0;
            if ends || (d.probe_scans >= NO_OWN_ODOMETRY_SCANS && nothing) {
                break;
            }
        }
        d.short_interval_share = short_interval_share(&stamps);
        d.retimed = d.odometry_records > 0
            && d.moving_scans >= PROBE_MOVING_SCANS
            && d.held_scans == d.moving_scans
            && d.short_interval_share <= MAX_SHORT_INTERVAL_SHARE;
        d
    }
}

impl<I: Iterator<Item = Result<LogRecord, LogError>>> Iterator for Retime<I> {
    type Item = Result<LogRecord, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        let decision = match self.decision {
            Some(d) => d,
            None => {
                let d = self.probe();
                *self.decision.insert(d)
            }
        };
        let mut rec = match self.buffer.pop_front() {
            Some(r) => r,
            None => self.records.next()?,
        };
        if let (true, Ok(LogRecord::Scan(s))) = (decision.retimed, &mut rec) {
            s.odom = None;
        }
        Some(rec)
    }
}

/// Two poses equal up to [`HELD_TOLERANCE`].
fn same(a: &Pose2, b: &Pose2) -> bool {
    (a.x - b.x).abs() <= HELD_TOLERANCE
        && (a.y - b.y).abs() <= HELD_TOLERANCE
        && wrap_angle(a.phi - b.phi).abs() <= HELD_TOLERANCE
}

/// Share of the intervals between consecutive stamps that are shorter than a quarter of their
/// median (an interval that is not positive counts as short); NaN with fewer than two stamps.
pub fn short_interval_share(stamps: &[f64]) -> f64 {
    let mut dt: Vec<f64> = stamps.windows(2).map(|w| w[1] - w[0]).collect();
    if dt.is_empty() {
        return f64::NAN;
    }
    let short = {
        let mut sorted = dt.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        dt.retain(|d| !(*d >= median / 4.0 && *d > 0.0));
        dt.len()
    };
    short as f64 / (stamps.len() - 1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::fixtures::{odometry as odo, scan};

    /// A robot turning at 1 rad/s, odometry at 10 Hz, scans at `scan_dt` with either the
    /// latest odometry record's pose (held) or the true pose at their stamp.
    fn log(scan_stamps: &[f64], held: bool) -> Vec<LogRecord> {
        let pose = |t: f64| Pose2::new(0.0, 0.0, wrap_angle(t));
        let mut recs = Vec::new();
        let mut last_odo = None;
        let mut k = 0;
        for i in 0..400 {
            let t = i as f64 * 0.1;
            while k < scan_stamps.len() && scan_stamps[k] < t {
                let s = scan_stamps[k];
                let own = if held { last_odo } else { Some(pose(s)) };
                recs.push(scan(s, own));
                k += 1;
            }
            recs.push(odo(t, pose(t)));
            last_odo = Some(pose(t));
        }
        recs
    }

    fn run(recs: Vec<LogRecord>) -> (RetimeDecision, Vec<LogRecord>) {
        let mut r = Retime::new(recs.into_iter().map(Ok));
        let out: Vec<LogRecord> = r.by_ref().map(|r| r.unwrap()).collect();
        (r.decision().unwrap(), out)
    }

    fn own_odometry(out: &[LogRecord]) -> usize {
        out.iter()
            .filter(|r| matches!(r, LogRecord::Scan(s) if s.odom.is_some()))
            .count()
    }

    #[test]
    fn held_odometry_with_acquisition_stamps_is_dropped_for_re_timing() {
        let stamps: Vec<f64> = (1..300).map(|i| i as f64 * 0.13 + 0.01).collect();
        let recs = log(&stamps, true);
        let n = recs.len();
        let (d, out) = run(recs);
        assert!(d.retimed, "{d:?}");
        assert_eq!(d.held_scans, d.moving_scans);
        assert_eq!(d.short_interval_share, 0.0);
        assert_eq!(out.len(), n, "every record passes through");
        assert_eq!(own_odometry(&out), 0);
    }

    #[test]
    fn bunched_stamps_keep_the_held_odometry() {
        // Pairs of scans 1 ms apart, 0.26 s between pairs: receive times.
        let stamps: Vec<f64> = (1..300)
            .map(|i| (i / 2) as f64 * 0.26 + (i % 2) as f64 * 0.001 + 0.01)
            .collect();
        let (d, out) = run(log(&stamps, true));
        assert!(!d.retimed, "{d:?}");
        assert!(d.short_interval_share > 0.4);
        assert!(d.reason().contains("bunches"));
        assert_eq!(own_odometry(&out), stamps.len());
    }

    #[test]
    fn odometry_of_the_scans_own_is_kept() {
        let stamps: Vec<f64> = (1..300).map(|i| i as f64 * 0.13 + 0.01).collect();
        let (d, out) = run(log(&stamps, false));
        assert!(!d.retimed, "{d:?}");
        assert!(d.held_scans < d.moving_scans);
        assert_eq!(own_odometry(&out), stamps.len());
    }

    #[test]
    fn a_log_without_odometry_records_passes_through() {
        let recs: Vec<LogRecord> = (0..50)
            .map(|i| scan(i as f64 * 0.1, Some(Pose2::new(i as f64, 0.0, 0.0))))
            .collect();
        let (d, out) = run(recs);
        assert!(!d.retimed);
        assert_eq!(d.odometry_records, 0);
        assert_eq!(own_odometry(&out), 50);
    }

    #[test]
    fn short_interval_share_counts_bunched_and_backward_intervals() {
        assert!(short_interval_share(&[1.0]).is_nan());
        assert_eq!(short_interval_share(&[0.0, 0.1, 0.2, 0.3]), 0.0);
        // 0.1, 0.001, 0.1, −0.05: two of four short.
        assert_eq!(short_interval_share(&[0.0, 0.1, 0.101, 0.201, 0.151]), 0.5);
    }
}
