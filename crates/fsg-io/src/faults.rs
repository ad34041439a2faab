//! Wheel faults injected into the odometry of a log, for robustness checks (`fsg-cli replay
//! --faults`).
//!
//! A [`FaultInjector`] wraps any stream of [`LogRecord`]s (a CARMEN or MCAP reader, before
//! [`crate::replay::OdomSync`]) and rewrites its odometry: the poses of odometry records
//! ([`OdomRecord::pose`]) and the odometry poses scans carry ([`ScanRecord::odom`]). Each of the
//! two is a cumulative pose; the injector turns it into increments `u_k = p_{k−1} ⊖ p_k` (robot
//! frame of the previous record), changes the increments whose record falls in a fault window,
//! and integrates them again, so the odometry after a window continues from where the fault
//! left it with the logged increments: `p'_k = D ⊕ p_k` with `D` fixed until the next window.
//! Before the first window the poses pass through bit for bit. The two streams are integrated
//! separately (each from its own previous pose), so each is exactly the faulted version of
//! itself. The laser pose a CARMEN `FLASER` line also writes ([`ScanRecord::logged_pose`]) is
//! left as logged.
//!
//! A window covers the records with `start ≤ t − t₀ < start + duration`, `t₀` the stamp of the
//! stream's first record. The kinds ([`FaultKind`]), acting on an increment `(dx, dy, dφ)`:
//!
//! | kind | spec | increment in the window | velocities |
//! | --- | --- | --- | --- |
//! | translation sign flipped | `reverse` | `(−dx, −dy, dφ)` | `−tv`, `rv` |
//! | stuck encoders | `stuck` | `(0, 0, 0)` | `0`, `0` |
//! | scale error of both wheels | `scale1.1` | `(s·dx, s·dy, s·dφ)` | `s·tv`, `s·rv` |
//! | heading jump | `heading0.3` | `(dx, dy, dφ + a)` for the first record only | as logged |
//!
//! A heading jump is a one-off step of the odometry heading by `a` rad at the first record of
//! its window; it persists, as every later pose is compounded onto it. (A scale error of a
//! differential drive's both wheels scales its rotation as much as its translation.)
//!
//! Spec strings ([`FaultPlan::from_str`]): comma-separated `KIND@START[+DURATION]`, times in
//! seconds from the log's first stamp, duration [`WINDOW_S`] by default:
//! `reverse@120,stuck@300,scale1.1@500,heading0.3@700,reverse@900`. [`FaultSpec`] also takes
//! `spread`: the five faults of [`FaultPlan::spread`], evenly over the log.

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use fsg_core::Pose2;

use crate::record::{LogRecord, OdomRecord, ScanRecord};
use crate::LogError;

/// Length of a fault window (s): 10 s, several metres of driving and a few hundred scans at
/// the LMS 200's rate, longer than any matching gap the estimator must bridge.
pub const WINDOW_S: f64 = 10.0;

/// What a fault does to the odometry increments of its window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultKind {
    /// The translation of every increment changes sign (a wheel-encoder direction fault).
    Reverse,
    /// Every increment is zero (stuck encoders).
    Stuck,
    /// Every increment is scaled by the factor (a wrong wheel radius; 1.1 = 10 % too long).
    Scale(f64),
    /// A one-off step of the heading by the angle (rad) at the window's first record.
    Heading(f64),
}

impl FaultKind {
    /// The increment `u` (m, m, rad; robot frame) as the fault makes it; `first` is true for
    /// the first record of the window.
    pub fn apply(self, u: &Pose2, first: bool) -> Pose2 {
        match self {
            FaultKind::Reverse => Pose2::new(-u.x, -u.y, u.phi),
            FaultKind::Stuck => Pose2::IDENTITY,
            FaultKind::Scale(s) => Pose2::new(s * u.x, s * u.y, s * u.phi),
            FaultKind::Heading(a) if first => Pose2::new(u.x, u.y, u.phi + a),
            FaultKind::Heading(_) => *u,
        }
    }

    /// Translational and rotational velocities (m/s, rad/s) as the fault makes them.
    pub fn velocities(self, tv: Option<f64>, rv: Option<f64>) -> (Option<f64>, Option<f64>) {
        match self {
            FaultKind::Reverse => (tv.map(|v| -v), rv),
            FaultKind::Stuck => (tv.map(|_| 0.0), rv.map(|_| 0.0)),
            FaultKind::Scale(s) => (tv.map(|v| s * v), rv.map(|v| s * v)),
            FaultKind::Heading(_) => (tv, rv),
        }
    }
}

/// One fault: a kind in a window of the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// What it does.
    pub kind: FaultKind,
    /// Start of the window (s after the log's first stamp).
    pub start_s: f64,
    /// Length of the window (s).
    pub duration_s: f64,
}

impl Fault {
    /// Whether `t` (s after the first stamp) is in the window.
    pub fn covers(&self, t: f64) -> bool {
        t >= self.start_s && t < self.start_s + self.duration_s
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            FaultKind::Reverse => write!(f, "reverse")?,
            FaultKind::Stuck => write!(f, "stuck")?,
            FaultKind::Scale(s) => write!(f, "scale{s}")?,
            FaultKind::Heading(a) => write!(f, "heading{a}")?,
        }
        write!(f, "@{}", self.start_s)?;
        if self.duration_s != WINDOW_S {
            write!(f, "+{}", self.duration_s)?;
        }
        Ok(())
    }
}

/// The faults of a run, in the order given.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultPlan {
    /// The faults. Where windows overlap, the first fault listed acts.
    pub faults: Vec<Fault>,
}

impl FaultPlan {
    /// Five faults evenly over a log of `span_s` seconds: translation reversed, stuck encoders,
    /// 10 % scale, a 0.3 rad heading jump, and translation reversed again, starting at
    /// `k·span/6` (k = 1…5), [`WINDOW_S`] each.
    pub fn spread(span_s: f64) -> FaultPlan {
        let kinds = [
            FaultKind::Reverse,
            FaultKind::Stuck,
            FaultKind::Scale(1.1),
            FaultKind::Heading(0.3),
            FaultKind::Reverse,
        ];
        let span = if span_s.is_finite() {
            span_s.max(0.0)
        } else {
            0.0
        };
        FaultPlan {
            faults: kinds
                .iter()
                .enumerate()
                .map(|(k, &kind)| Fault {
                    kind,
                    // Whole milliseconds: the spec string then reads back exactly.
                    start_s: (span * (k + 1) as f64 / 6.0 * 1e3).round() / 1e3,
                    duration_s: WINDOW_S,
                })
                .collect(),
        }
    }

    /// The first fault whose window covers `t` (s after the first stamp), with its index.
    pub fn active(&self, t: f64) -> Option<(usize, &Fault)> {
        self.faults.iter().enumerate().find(|(_, f)| f.covers(t))
    }
}

impl fmt::Display for FaultPlan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, x) in self.faults.iter().enumerate() {
            if i > 0 {
                write!(f, ",")?;
            }
            write!(f, "{x}")?;
        }
        Ok(())
    }
}

fn number(s: &str, what: &str, item: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("fault {item:?}: {what} {s:?} is not a finite number"))
}

impl FromStr for FaultPlan {
    type Err = String;

    /// `KIND@START[+DURATION]`, comma-separated (see the module documentation).
    fn from_str(spec: &str) -> Result<Self, String> {
        let mut faults = Vec::new();
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (kind, when) = item
                .split_once('@')
                .ok_or_else(|| format!("fault {item:?}: expected KIND@START (e.g. stuck@300)"))?;
            let (start, dur) = match when.split_once('+') {
                Some((s, d)) => (s, Some(d)),
                None => (when, None),
            };
            let start_s = number(start, "start", item)?;
            if start_s < 0.0 {
                return Err(format!("fault {item:?}: start must be ≥ 0 s"));
            }
            let duration_s = match dur {
                Some(d) => number(d, "duration", item)?,
                None => WINDOW_S,
            };
            if duration_s <= 0.0 {
                return Err(format!("fault {item:?}: duration must be > 0 s"));
            }
            let kind = match kind {
                "reverse" => FaultKind::Reverse,
                "stuck" => FaultKind::Stuck,
                k if k.starts_with("scale") => {
                    let s = number(&k[5..], "scale", item)?;
                    if s <= 0.0 {
                        return Err(format!("fault {item:?}: scale must be > 0"));
                    }
                    FaultKind::Scale(s)
                }
                k if k.starts_with("heading") => {
                    FaultKind::Heading(number(&k[7..], "heading (rad)", item)?)
                }
                k => {
                    return Err(format!(
                        "fault {item:?}: unknown kind {k:?} (reverse, stuck, scaleS, headingA)"
                    ))
                }
            };
            faults.push(Fault {
                kind,
                start_s,
                duration_s,
            });
        }
        if faults.is_empty() {
            return Err("no fault in the spec".into());
        }
        Ok(FaultPlan { faults })
    }
}

/// A fault spec as given on the command line: a plan, or `spread` (five faults evenly over the
/// log, [`FaultPlan::spread`]; needs the log's length).
#[derive(Debug, Clone, PartialEq)]
pub enum FaultSpec {
    /// The faults as listed.
    Plan(FaultPlan),
    /// [`FaultPlan::spread`] over the log.
    Spread,
}

impl FromStr for FaultSpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        if s.trim() == "spread" {
            Ok(FaultSpec::Spread)
        } else {
            s.parse().map(FaultSpec::Plan)
        }
    }
}

impl FaultSpec {
    /// The plan for a log: `spread` over the log's span ([`log_span`]).
    pub fn plan_for(&self, log: &Path, options: &crate::OpenOptions) -> Result<FaultPlan, String> {
        match self {
            FaultSpec::Plan(p) => Ok(p.clone()),
            FaultSpec::Spread => {
                let (a, b) = log_span(log, options)?;
                Ok(FaultPlan::spread(b - a))
            }
        }
    }
}

/// The first stamp of a log and its largest (s), reading it through.
pub fn log_span(log: &Path, options: &crate::OpenOptions) -> Result<(f64, f64), String> {
    let mut reader = crate::open_log(log, options).map_err(|e| e.to_string())?;
    let mut first = None;
    let mut last = f64::NEG_INFINITY;
    for rec in &mut reader {
        let Ok(rec) = rec else { continue };
        let t = rec.stamp();
        if t.is_finite() {
            first.get_or_insert(t);
            last = last.max(t);
        }
    }
    first
        .map(|f| (f, last))
        .ok_or_else(|| format!("{}: no stamped record", log.display()))
}

/// One cumulative odometry pose stream, re-integrated through the faults.
#[derive(Debug, Clone, Default)]
struct Stream {
    /// The previous logged pose and the previous output pose.
    prev: Option<(Pose2, Pose2)>,
    /// `D` with output = `D ⊕ logged` outside windows; `None` while it is the identity.
    offset: Option<Pose2>,
    /// The fault of the previous record, if it was in a window.
    last_fault: Option<usize>,
}

impl Stream {
    /// The output pose for the logged pose `raw` at `t` (s after the first stamp), and the fault
    /// that acted.
    fn step(&mut self, plan: &FaultPlan, t: f64, raw: Pose2) -> (Pose2, Option<FaultKind>) {
        let active = if t.is_finite() { plan.active(t) } else { None };
        let (out, kind) = match (active, self.prev) {
            (Some((i, f)), Some((raw_prev, out_prev))) => {
                let first = self.last_fault != Some(i);
                let u = f.kind.apply(&raw_prev.between(&raw), first);
                let out = out_prev.compose(&u);
                self.offset = Some(out.compose(&raw.inverse()));
                (out, Some(f.kind))
            }
            _ => (
                match self.offset {
                    Some(d) => d.compose(&raw),
                    None => raw,
                },
                None,
            ),
        };
        self.last_fault = active.map(|(i, _)| i);
        self.prev = Some((raw, out));
        (out, kind)
    }
}

/// Odometry records changed by each fault of the plan.
pub type FaultCounts = Vec<u64>;

/// Records with wheel faults injected into their odometry (see the module documentation).
pub struct FaultInjector<I> {
    records: I,
    plan: FaultPlan,
    t0: Option<f64>,
    odom: Stream,
    scans: Stream,
    counts: FaultCounts,
}

impl<I> FaultInjector<I> {
    /// Wraps the records of a log.
    pub fn new(records: I, plan: FaultPlan) -> Self {
        let counts = vec![0; plan.faults.len()];
        FaultInjector {
            records,
            plan,
            t0: None,
            odom: Stream::default(),
            scans: Stream::default(),
            counts,
        }
    }

    /// The plan.
    pub fn plan(&self) -> &FaultPlan {
        &self.plan
    }

    /// The records the faults are injected into.
    pub fn records(&self) -> &I {
        &self.records
    }

    /// How many odometry poses (odometry records and scans' odometry) each fault changed so far.
    pub fn counts(&self) -> &FaultCounts {
        &self.counts
    }

    fn count(&mut self, t: f64) {
        if let Some((i, _)) = self.plan.active(t) {
            self.counts[i] += 1;
        }
    }

    fn odometry(&mut self, mut o: OdomRecord, t: f64) -> OdomRecord {
        let (pose, kind) = self.odom.step(&self.plan, t, o.pose);
        o.pose = pose;
        if let Some(k) = kind {
            (o.tv, o.rv) = k.velocities(o.tv, o.rv);
            self.count(t);
        }
        o
    }

    fn scan(&mut self, mut s: ScanRecord, t: f64) -> ScanRecord {
        if let Some(raw) = s.odom {
            let (pose, kind) = self.scans.step(&self.plan, t, raw);
            s.odom = Some(pose);
            if kind.is_some() {
                self.count(t);
            }
        }
        s
    }
}

impl<I: Iterator<Item = Result<LogRecord, LogError>>> Iterator for FaultInjector<I> {
    type Item = Result<LogRecord, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        let rec = match self.records.next()? {
            Ok(r) => r,
            Err(e) => return Some(Err(e)),
        };
        let stamp = rec.stamp();
        if stamp.is_finite() && self.t0.is_none() {
            self.t0 = Some(stamp);
        }
        let t = stamp - self.t0.unwrap_or(stamp);
        Some(Ok(match rec {
            LogRecord::Odometry(o) => LogRecord::Odometry(self.odometry(o, t)),
            LogRecord::Scan(s) => LogRecord::Scan(self.scan(s, t)),
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn odo(t: f64, p: Pose2) -> Result<LogRecord, LogError> {
        Ok(LogRecord::Odometry(OdomRecord {
            stamp: t,
            logger_stamp: None,
            pose: p,
            tv: Some(0.5),
            rv: Some(0.1),
            covariance: None,
        }))
    }

    /// A robot driving 0.5 m/s while turning 0.1 rad/s from (1, 2, 0.5), one record per 0.5 s,
    /// from t = 100 s to 140 s.
    fn drive() -> Vec<Result<LogRecord, LogError>> {
        let mut p = Pose2::new(1.0, 2.0, 0.5);
        let u = Pose2::new(0.25, 0.0, 0.05);
        (0..=80)
            .map(|k| {
                let r = odo(100.0 + 0.5 * k as f64, p);
                p = p.compose(&u);
                r
            })
            .collect()
    }

    /// Time after the start (s), pose, translational velocity (m/s) of each record.
    type Track = Vec<(f64, Pose2, f64)>;

    fn poses(recs: impl Iterator<Item = Result<LogRecord, LogError>>) -> Track {
        recs.map(|r| match r.unwrap() {
            LogRecord::Odometry(o) => (o.stamp - 100.0, o.pose, o.tv.unwrap()),
            LogRecord::Scan(_) => unreachable!(),
        })
        .collect()
    }

    fn run(spec: &str) -> (Track, Track, FaultCounts) {
        let plan: FaultPlan = spec.parse().unwrap();
        let mut inj = FaultInjector::new(drive().into_iter(), plan);
        let out = poses(inj.by_ref());
        (poses(drive().into_iter()), out, inj.counts().clone())
    }

    fn close(a: &Pose2, b: &Pose2) -> bool {
        (a.x - b.x).abs() < 1e-9
            && (a.y - b.y).abs() < 1e-9
            && fsg_core::geometry::wrap_angle(a.phi - b.phi).abs() < 1e-9
    }

    /// The increments of the output, by record.
    fn incs(p: &[(f64, Pose2, f64)]) -> Vec<Pose2> {
        p.windows(2).map(|w| w[0].1.between(&w[1].1)).collect()
    }

    #[test]
    fn spec_round_trips_and_rejects_nonsense() {
        let s = "reverse@120,stuck@300,scale1.1@500,heading0.3@700,reverse@900+2.5";
        let p: FaultPlan = s.parse().unwrap();
        assert_eq!(p.faults.len(), 5);
        assert_eq!(p.faults[2].kind, FaultKind::Scale(1.1));
        assert_eq!(p.faults[3].kind, FaultKind::Heading(0.3));
        assert_eq!(p.faults[4].duration_s, 2.5);
        assert_eq!(p.faults[0].duration_s, WINDOW_S);
        assert_eq!(p.to_string(), s);
        for bad in [
            "",
            "reverse",
            "wobble@3",
            "scale@3",
            "scale-1@3",
            "stuck@-1",
            "stuck@nan",
            "stuck@3+0",
        ] {
            assert!(bad.parse::<FaultPlan>().is_err(), "{bad}");
        }
        assert_eq!("spread".parse::<FaultSpec>(), Ok(FaultSpec::Spread));
        let sp = FaultPlan::spread(600.0);
        assert_eq!(sp.to_string().parse::<FaultPlan>().unwrap(), sp);
        let starts: Vec<f64> = sp.faults.iter().map(|f| f.start_s).collect();
        assert_eq!(starts, [100.0, 200.0, 300.0, 400.0, 500.0]);
    }

    #[test]
    fn outside_windows_the_log_passes_bit_for_bit_before_and_consistently_after() {
        let (raw, out, counts) = run("stuck@10");
        // Records at 10.0 … 19.5 s are in the window: 20 of them.
        assert_eq!(counts, vec![20]);
        for k in 0..20 {
            assert_eq!(out[k].1, raw[k].1, "before the window: untouched");
        }
        let (ri, oi) = (incs(&raw), incs(&out));
        for k in 40..ri.len() {
            assert!(close(&ri[k], &oi[k]), "after: the logged increments");
        }
    }

    #[test]
    fn stuck_encoders_freeze_the_pose() {
        let (raw, out, _) = run("stuck@10");
        // The last pose before the window (t = 9.5 s, index 19) holds through it.
        for k in 20..40 {
            assert_eq!(out[k].1, out[19].1, "{k}");
            assert_eq!(out[k].2, 0.0);
        }
        assert!(close(&out[19].1, &raw[19].1));
        // At 20 s the logged increment resumes from the frozen pose.
        let u = raw[39].1.between(&raw[40].1);
        assert!(close(&out[40].1, &out[39].1.compose(&u)));
    }

    #[test]
    fn reverse_flips_the_translation_only() {
        let (raw, out, _) = run("reverse@10");
        let (ri, oi) = (incs(&raw), incs(&out));
        // Increment k ends at record k + 1; records 20…39 are in the window.
        for k in 19..39 {
            let want = Pose2::new(-ri[k].x, -ri[k].y, ri[k].phi);
            assert!(close(&oi[k], &want), "{k}: {:?} vs {want:?}", oi[k]);
            assert_eq!(out[k + 1].2, -0.5);
        }
        assert!(close(&oi[18], &ri[18]) && close(&oi[39], &ri[39]));
        // The heading is unaffected by a translation fault.
        for k in 0..out.len() {
            assert!(close(
                &Pose2::new(0.0, 0.0, out[k].1.phi),
                &Pose2::new(0.0, 0.0, raw[k].1.phi)
            ));
        }
    }

    #[test]
    fn scale_scales_the_whole_increment() {
        let (raw, out, _) = run("scale1.1@10");
        let (ri, oi) = (incs(&raw), incs(&out));
        for k in 19..39 {
            let want = Pose2::new(1.1 * ri[k].x, 1.1 * ri[k].y, 1.1 * ri[k].phi);
            assert!(close(&oi[k], &want), "{k}");
            assert!((out[k + 1].2 - 0.55).abs() < 1e-12);
        }
        // 20 increments of 0.05 rad, 10 % more: 0.1 rad of extra heading from then on.
        let extra = fsg_core::geometry::wrap_angle(out[60].1.phi - raw[60].1.phi);
        assert!((extra - 0.1).abs() < 1e-9, "{extra}");
    }

    #[test]
    fn a_heading_jump_is_one_step_that_persists() {
        let (raw, out, counts) = run("heading0.3@10");
        assert_eq!(counts, vec![20]);
        let (ri, oi) = (incs(&raw), incs(&out));
        // The first record of the window (20) gets the step, in place.
        assert!(close(
            &oi[19],
            &Pose2::new(ri[19].x, ri[19].y, ri[19].phi + 0.3)
        ));
        for k in (0..ri.len()).filter(|&k| k != 19) {
            assert!(close(&oi[k], &ri[k]), "{k}");
        }
        for k in 20..out.len() {
            let d = fsg_core::geometry::wrap_angle(out[k].1.phi - raw[k].1.phi);
            assert!((d - 0.3).abs() < 1e-9);
        }
    }

    #[test]
    fn scans_odometry_is_faulted_as_its_own_stream() {
        use crate::record::ScanSource;
        // Scans carrying odometry, interleaved with odometry records of a different motion:
        // each stream is integrated on its own.
        let scan = |t: f64, x: f64| {
            Ok(LogRecord::Scan(ScanRecord {
                stamp: t,
                logger_stamp: None,
                source: ScanSource::FrontLaser,
                angle_min: 0.0,
                angle_increment: 0.01,
                range_min: 0.0,
                range_max: 8.0,
                ranges: vec![1.0],
                intensities: Vec::new(),
                laser_offset: Pose2::IDENTITY,
                odom: Some(Pose2::new(x, 0.0, 0.0)),
                logged_pose: Some(Pose2::new(x, 0.0, 0.0)),
            }))
        };
        let recs = vec![
            scan(0.0, 0.0),
            odo(0.1, Pose2::new(5.0, 0.0, 0.0)),
            scan(1.0, 1.0),
            odo(1.1, Pose2::new(6.0, 0.0, 0.0)),
            scan(2.0, 2.0),
            odo(2.1, Pose2::new(7.0, 0.0, 0.0)),
            scan(3.0, 3.0),
        ];
        let plan: FaultPlan = "reverse@1.5+1".parse().unwrap();
        let out: Vec<LogRecord> = FaultInjector::new(recs.into_iter(), plan)
            .map(Result::unwrap)
            .collect();
        let xs: Vec<(f64, Option<f64>)> = out
            .iter()
            .map(|r| match r {
                LogRecord::Scan(s) => (s.odom.unwrap().x, s.logged_pose.map(|p| p.x)),
                LogRecord::Odometry(o) => (o.pose.x, None),
            })
            .collect();
        // Scan at 2.0 s and odometry at 2.1 s are in the window: each steps back 1 m.
        assert_eq!(
            xs,
            [
                (0.0, Some(0.0)),
                (5.0, None),
                (1.0, Some(1.0)),
                (6.0, None),
                (0.0, Some(2.0)),
                (5.0, None),
                (1.0, Some(3.0)),
            ]
        );
    }
}
