//! The range mode of a log that does not say it (CARMEN), and its no-return value, inferred
//! from the ranges themselves.
//!
//! An LMS 200 writes an error code where a beam has no range; a log writer passes the code on as
//! a number (CARMEN: 81.83 m for `1FF7h` in the cm mode, 81.91 m for `1FFFh`; 8.183 m / 8.191 m
//! in the 8 m mode) or replaces it by its own cap (the ACES log: 50.00 m). Either way the value
//! is the **largest value of the log and it repeats**: every beam that sees nothing gets exactly
//! the same number, while real ranges near the top of the histogram are spread over many values
//! and each is seen at few bearings (a standing robot sees the same far wall at the same one
//! or two beams, scan after scan).
//!
//! The rule ([`infer`], over the first [`PROBE_SCANS`] scans of a replay):
//!
//! 1. Take the largest finite value `v*` of the probe. When `v*` lies in the error-code band of
//!    an LMS range mode (`…F7h`–`…FFh`: 8.183–8.191 m, 16.375–16.383 m, 32.759–32.767 m,
//!    81.83–81.91 m), the candidate is the whole band and the mode is that one
//!    ([`Basis::ErrorCode`]); otherwise the candidate is `v*` alone: a writer's cap
//!    ([`Basis::WriterCap`]), and the mode is the smallest one whose ranges reach the cap.
//! 2. The candidate is a no-return value when it is a spike: it occurs at at least
//!    [`MIN_SPIKE_BEAMS`] distinct beams (bearings), and at at least [`SPIKE_RATIO`] times as
//!    many beams as any single value in the octave below it (`[v/2, v)`, the far ranges it
//!    competes with). Counting bearings rather than readings keeps a robot that stands still
//!    at the start, seeing one far wall at one beam in every scan, from making a spike.
//! 3. Without a spike (a probe with no beam into open space, a log with `+inf` no-returns), the
//!    mode is the one the scans' valid-range limit says (`RangeMode::covering` of
//!    [`ScanRecord::range_max`]; [`Basis::RangeLimit`]) and no value is singled out.
//!
//! [`NoReturn::apply`] then makes the readings at or above the no-return value invalid (`+inf`,
//! "no return within range", REP 117) wherever the configured range mode would otherwise take
//! them as ranges, whatever mode is configured; readings the mode already classifies as error
//! codes are left as logged.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use fsg_core::sensor::RangeMode;

use crate::record::ScanRecord;

/// Scans the inference looks at: 500, about 100 s of the classic CARMEN logs (5 Hz) and 13 s at
/// the LMS 200's 37.5 Hz; enough for a robot to look into open space at least once, few enough
/// to hold in memory before the replay starts.
pub const PROBE_SCANS: usize = 500;
/// Fewest distinct beams of a no-return spike: 10, a few degrees of open view; fewer cannot
/// be told from a far wall.
pub const MIN_SPIKE_BEAMS: u64 = 10;
/// How many times as many beams the spike must span as any single value in the octave below
/// it: 4. A real far range is seen at a few bearings; a no-return value at every open one.
pub const SPIKE_RATIO: f64 = 4.0;

/// The modes, smallest first.
const MODES: [RangeMode; 4] = [
    RangeMode::Mm8,
    RangeMode::Mm16,
    RangeMode::Mm32,
    RangeMode::Cm80,
];

/// The name of a range mode as in the configuration files (`mm8`, `mm16`, `mm32`, `cm80`).
pub fn mode_name(mode: RangeMode) -> &'static str {
    match mode {
        RangeMode::Mm8 => "mm8",
        RangeMode::Mm16 => "mm16",
        RangeMode::Mm32 => "mm32",
        RangeMode::Cm80 => "cm80",
    }
}

/// The error-code band of a mode (m): its first code `…F7h` and its last `…FFh`.
pub fn code_band_m(mode: RangeMode) -> (f64, f64) {
    let unit_m = mode.unit_mm() * 1e-3;
    (
        f64::from(mode.first_error_code()) * unit_m,
        f64::from(mode.distance_mask()) * unit_m,
    )
}

/// The mode whose error-code band holds `v` (m), within a quarter of its unit.
fn code_mode(v: f64) -> Option<RangeMode> {
    MODES.into_iter().find(|&m| {
        let (lo, hi) = code_band_m(m);
        let tol = 0.25 * m.unit_mm() * 1e-3;
        v >= lo - tol && v <= hi + tol
    })
}

/// A set of beam indices (a bit set; indices past [`MAX_BEAMS`] count as the last).
#[derive(Debug, Clone, Default)]
struct Beams(Vec<u64>);

/// Beams a scan may have for the inference's bookkeeping: 4096, beyond any 2D scanner's count.
const MAX_BEAMS: usize = 4096;

impl Beams {
    fn insert(&mut self, i: usize) {
        let i = i.min(MAX_BEAMS - 1);
        if self.0.len() <= i / 64 {
            self.0.resize(i / 64 + 1, 0);
        }
        self.0[i / 64] |= 1 << (i % 64);
    }

    fn union(&mut self, other: &Beams) {
        if self.0.len() < other.0.len() {
            self.0.resize(other.0.len(), 0);
        }
        for (a, b) in self.0.iter_mut().zip(&other.0) {
            *a |= b;
        }
    }

    fn count(&self) -> u64 {
        self.0.iter().map(|w| u64::from(w.count_ones())).sum()
    }
}

/// What the no-return value was recognised as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Basis {
    /// LMS 200 error codes of the mode (CARMEN 81.83 / 81.91 m, 8.183 / 8.191 m).
    ErrorCode,
    /// A writer's own value for "no return" (the ACES log's 50.00 m).
    WriterCap,
    /// No spike: the mode from the scans' valid-range limit, no value singled out.
    RangeLimit,
}

impl Basis {
    /// `error_code`, `writer_cap` or `range_limit`.
    pub fn name(self) -> &'static str {
        match self {
            Basis::ErrorCode => "error_code",
            Basis::WriterCap => "writer_cap",
            Basis::RangeLimit => "range_limit",
        }
    }
}

/// Readings at or above a value are no-returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoReturn {
    /// The smallest no-return reading (m): the lowest code of the band, or the writer's cap.
    pub threshold_m: f32,
}

impl NoReturn {
    /// [`NoReturn::threshold_m`] as a decimal (m): the f32 rounded to 10 µm, below its
    /// precision at 80 m (81.83, not 81.830002).
    pub fn threshold_decimal_m(&self) -> f64 {
        (f64::from(self.threshold_m) * 1e5).round() / 1e5
    }

    /// Replaces by `+inf` the readings at or above [`NoReturn::threshold_m`] that `mode` would
    /// take as ranges (below its first error code); returns how many it replaced.
    pub fn apply(&self, ranges: &mut [f32], mode: RangeMode) -> usize {
        let first_code_m = code_band_m(mode).0 - 1e-9;
        let mut n = 0;
        for r in ranges.iter_mut() {
            if r.is_finite() && *r >= self.threshold_m && f64::from(*r) < first_code_m {
                *r = f32::INFINITY;
                n += 1;
            }
        }
        n
    }
}

/// What [`infer`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeModeInference {
    /// The range mode the log was most likely recorded in.
    pub mode: RangeMode,
    /// The no-return value, when a spike was found.
    pub no_return: Option<NoReturn>,
    /// How the mode was found.
    pub basis: Basis,
    /// Readings in the spike (0 without one).
    pub spike_readings: u64,
    /// Distinct beams of the spike (0 without one).
    pub spike_beams: u64,
    /// Largest reading below the spike (m): the farthest real range of the probe; `None` when
    /// the probe has no finite reading below it.
    pub valid_max_m: Option<f64>,
    /// Scans and readings the probe looked at.
    pub probe_scans: usize,
    /// Finite readings of the probe.
    pub probe_readings: u64,
    /// The reasoning in one sentence, for the results.
    pub reason: String,
}

/// Infers the range mode and the no-return value from scans (the first [`PROBE_SCANS`] of a
/// log: the caller chooses how many it passes). See the module documentation for the rule.
pub fn infer<'a>(scans: impl IntoIterator<Item = &'a ScanRecord>) -> RangeModeInference {
    // Histogram of the finite positive readings, by their exact f32 value (the bits of a
    // positive f32 order as the values do): readings, and the beams they were seen at.
    let mut hist: BTreeMap<u32, (u64, Beams)> = BTreeMap::new();
    let mut probe_scans = 0usize;
    let mut probe_readings = 0u64;
    let mut range_max = f64::NAN;
    for s in scans {
        if probe_scans == 0 {
            range_max = s.range_max;
        }
        probe_scans += 1;
        for (i, &r) in s.ranges.iter().enumerate() {
            if r.is_finite() && r > 0.0 {
                let e = hist.entry(r.to_bits()).or_default();
                e.0 += 1;
                e.1.insert(i);
                probe_readings += 1;
            }
        }
    }
    let value = |bits: u32| f64::from(f32::from_bits(bits));
    let fallback = |reason: String| {
        let mode = RangeMode::covering(range_max);
        RangeModeInference {
            mode,
            no_return: None,
            basis: Basis::RangeLimit,
            spike_readings: 0,
            spike_beams: 0,
            valid_max_m: hist.keys().next_back().map(|&b| value(b)),
            probe_scans,
            probe_readings,
            reason: format!(
                "{reason}; the mode is the one the scans' valid-range limit ({range_max:.3} m) \
                 needs"
            ),
        }
    };
    let Some(&top_bits) = hist.keys().next_back() else {
        return fallback(format!(
            "no finite reading in the first {probe_scans} scans"
        ));
    };
    let top = value(top_bits);
    let code = code_mode(top);
    // The candidate: the error-code band of the mode, or the top value alone.
    let low_m = match code {
        Some(m) => code_band_m(m).0 - 0.25 * m.unit_mm() * 1e-3,
        None => top,
    };
    let low_bits = (low_m as f32).to_bits();
    let mut band = Beams::default();
    let mut spike_readings = 0;
    for (n, b) in hist.range(low_bits..).map(|(_, e)| e) {
        spike_readings += n;
        band.union(b);
    }
    let spike = band.count();
    let valid_max_m = hist.range(..low_bits).next_back().map(|(&b, _)| value(b));
    let octave = ((0.5 * low_m) as f32).to_bits();
    let background = hist
        .range(octave..low_bits)
        .map(|(_, (_, b))| b.count())
        .max()
        .unwrap_or(0);
    let what = match code {
        Some(m) => format!(
            "{spike_readings} readings at {spike} beams in the {} error-code band \
             ({:.3}–{:.3} m)",
            mode_name(m),
            code_band_m(m).0,
            code_band_m(m).1
        ),
        None => format!("{spike_readings} readings of exactly {top:.3} m at {spike} beams"),
    };
    let is_spike = spike >= MIN_SPIKE_BEAMS && spike as f64 >= SPIKE_RATIO * background as f64;
    let mut reason = format!(
        "the largest reading of the first {probe_scans} scans: {what}, against at most \
         {background} beams of any single value in the octave below"
    );
    if !is_spike {
        reason.push_str(" (not a spike)");
        return fallback(reason);
    }
    let (mode, basis, threshold) = match code {
        Some(m) => (m, Basis::ErrorCode, code_band_m(m).0 as f32),
        None => (
            RangeMode::covering(top),
            Basis::WriterCap,
            f32::from_bits(top_bits),
        ),
    };
    match (basis, valid_max_m) {
        (Basis::ErrorCode, Some(v)) => {
            let _ = write!(
                reason,
                ": the scanner's no-return codes; real ranges reach {v:.3} m, under the \
                 {} mode's {:.3} m",
                mode_name(mode),
                mode.max_range_m()
            );
        }
        (_, Some(v)) => {
            let _ = write!(
                reason,
                ": a writer's no-return value; real ranges reach {v:.3} m, and the smallest \
                 mode reaching {top:.3} m is {}",
                mode_name(mode)
            );
        }
        (_, None) => {
            let _ = write!(reason, ": no-returns only");
        }
    }
    RangeModeInference {
        mode,
        no_return: Some(NoReturn {
            threshold_m: threshold,
        }),
        basis,
        spike_readings,
        spike_beams: spike,
        valid_max_m,
        probe_scans,
        probe_readings,
        reason,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::ScanSource;
    use fsg_core::Pose2;

    fn scan(ranges: Vec<f32>) -> ScanRecord {
        ScanRecord {
            stamp: 0.0,
            logger_stamp: None,
            source: ScanSource::FrontLaser,
            angle_min: -1.5,
            angle_increment: 0.01,
            range_min: 0.0,
            range_max: 81.83,
            ranges,
            intensities: Vec::new(),
            laser_offset: Pose2::IDENTITY,
            odom: None,
            logged_pose: None,
        }
    }

    /// A room: real ranges spread over 1…`far` m, `open` beams of `code` that move across the
    /// scan from one scan to the next.
    fn room(n: usize, far: f32, open: usize, code: f32) -> Vec<ScanRecord> {
        (0..n)
            .map(|k| {
                let mut r: Vec<f32> = (0..180)
                    .map(|i| {
                        // Spread, non-repeating real ranges (a moving robot).
                        let u = (i as f64 * 0.618_034 + k as f64 * 0.123_457).fract();
                        1.0 + (far - 1.0) * u as f32
                    })
                    .collect();
                // The open view turns with the robot.
                for j in 0..open {
                    r[(k * 11 + j) % 180] = code;
                }
                scan(r)
            })
            .collect()
    }

    #[test]
    fn eight_metre_codes_give_mm8() {
        let mut scans = room(40, 7.9, 5, 8.191);
        scans[3].ranges[100] = 8.183;
        let inf = infer(&scans);
        assert_eq!(inf.mode, RangeMode::Mm8, "{}", inf.reason);
        assert_eq!(inf.basis, Basis::ErrorCode);
        assert_eq!(inf.spike_readings, 201);
        assert!(inf.spike_beams >= 100, "{}", inf.spike_beams);
        assert!((inf.no_return.unwrap().threshold_m - 8.183).abs() < 1e-6);
        assert!(inf.valid_max_m.unwrap() <= 7.9 + 1e-6);
    }

    #[test]
    fn cm_codes_give_cm80_even_with_short_rooms() {
        let inf = infer(&room(30, 17.0, 4, 81.83));
        assert_eq!(inf.mode, RangeMode::Cm80);
        assert_eq!(inf.basis, Basis::ErrorCode);
    }

    #[test]
    fn a_writer_cap_is_a_no_return_and_the_mode_reaches_it() {
        let inf = infer(&room(30, 47.0, 3, 50.0));
        assert_eq!(inf.mode, RangeMode::Cm80);
        assert_eq!(inf.basis, Basis::WriterCap);
        let nr = inf.no_return.unwrap();
        assert_eq!(nr.threshold_m, 50.0);
        // Made invalid in the cm mode (where 50 m would be a range) ...
        let mut r = vec![49.9, 50.0, 51.0, 81.83, f32::NAN];
        assert_eq!(nr.apply(&mut r, RangeMode::Cm80), 2);
        assert_eq!(r[0], 49.9);
        assert!(r[1] == f32::INFINITY && r[2] == f32::INFINITY);
        assert_eq!(r[3], 81.83, "codes the mode knows are left as logged");
        assert!(r[4].is_nan());
        // ... and left alone where the mode already refuses them.
        let mut r = vec![50.0];
        assert_eq!(nr.apply(&mut r, RangeMode::Mm32), 0);
    }

    #[test]
    fn a_far_wall_seen_by_a_standing_robot_is_not_a_spike() {
        // The largest value repeats once per scan at one beam, like the values below it.
        let mut scans = room(60, 20.0, 0, 0.0);
        for (k, s) in scans.iter_mut().enumerate() {
            s.ranges[0] = 23.57;
            s.ranges[1] = 15.0 + (k % 3) as f32 * 0.01;
            s.ranges[2] = 15.0;
        }
        let inf = infer(&scans);
        assert_eq!(inf.basis, Basis::RangeLimit, "{}", inf.reason);
        assert!(inf.no_return.is_none());
        assert_eq!(inf.mode, RangeMode::Cm80, "from range_max 81.83");
    }

    #[test]
    fn nothing_finite_falls_back_to_the_limit() {
        let mut s = scan(vec![f32::INFINITY; 10]);
        s.range_max = 8.0;
        let inf = infer([&s]);
        assert_eq!(inf.basis, Basis::RangeLimit);
        assert_eq!(inf.mode, RangeMode::Mm8);
        let none: [&ScanRecord; 0] = [];
        assert_eq!(infer(none).mode, RangeMode::Cm80);
    }
}
