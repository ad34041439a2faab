//! The range noise of a log, measured on its own scans: the variance factor of its scan matches.
//!
//! The sensor model's σ_r (eq. (3) of the paper, plus the range unit's quantisation) is a bench
//! figure of one LMS 200 at a static target. A log from another scanner, another firmware or a
//! writer that rounds the ranges can be noisier: the ACES log's ranges sit on a 5 cm grid, and
//! its matches' residuals are twice what the model predicts, so every covariance downstream
//! (the matches, the segments, the local maps' chain) is over-confident by that much and the
//! wheels, the EKF and the loop gates weigh them wrongly. The log itself tells how noisy its
//! ranges are.
//!
//! Consecutive scans of the log's first [`PROBE_SCANS`] are matched by WLSM (the pipeline's own
//! matcher configuration) from the wheel increment, or without odometry from the last match's
//! increment. For a correct noise model, the mean χ² per degree of freedom of a match's paired
//! residuals is about 1; its value measures the factor σ̂₀² by which the model's variances are
//! too small (the variance of unit weight of least squares: Koch, *Parameter Estimation and
//! Hypothesis Testing in Linear Models*, 1999, §3.2.4). Its median over the matches (robust to
//! the few wrong ones) gives the scale `s = √σ̂₀²` of σ_r. The χ² gate of the pairs truncates
//! the residuals of a model that is too optimistic (the probe's gate is wide,
//! [`PROBE_GATE_PROBABILITY`], but not open), so one pass under-estimates: the matches are
//! repeated with σ_r scaled by `s` until the median is within [`TOLERANCE`] of 1
//! (at most [`MAX_PASSES`] passes).
//!
//! The scale is never below 1: the model is the scanner's specification, and a log cannot be
//! less noisy than its sensor (a median under 1 only says that the gate and the quantisation of
//! the χ² statistic round it down). Nor above [`MAX_SCALE`].
//!
//! Measured (median mean χ²/dof of the first pass at scale 1, and the scale inferred): Intel
//! ≈ 1.0 (scale 1), MIT CSAIL ≈ 2.1, ACES ≈ 4.7; the simulator, whose noise is the model, ≈ 1.

use fsg_core::matching::wlsm::{Matcher, WlsmConfig};
use fsg_core::sensor::SensorConfig;
use fsg_core::{Pose2, Scan, SensorModel};

use crate::rangemode::NoReturn;
use crate::record::ScanRecord;

/// Scans of the log's head the noise is measured on (count): 200 scans at 5–10 Hz is 20–40 s of
/// driving, enough matches for a stable median, and a fraction of a second of matching.
pub const PROBE_SCANS: usize = 200;

/// Fewest usable matches for a measurement (count); with fewer the scale stays 1.
pub const MIN_MATCHES: usize = 30;

/// A pass is final when its median mean χ²/dof is within this relative distance of 1.
pub const TOLERANCE: f64 = 0.05;

/// Most passes (count).
pub const MAX_PASSES: usize = 4;

/// Probability of the pairs' χ² gate in the probe's matches (at least; dimensionless). Default
/// 1 − 10⁻⁶ (χ²₁ 23.9, 4.9 σ): a model too optimistic by a factor s sees its residuals cut at
/// 4.9 σ / s, and the pipeline's 0.999 gate (3.3 σ) would cut them so short at s ≈ 2 that the
/// median χ² under-estimated the factor by half in a pass.
pub const PROBE_GATE_PROBABILITY: f64 = 0.999_999;

/// Largest scale inferred (dimensionless): σ_r ten times the specification is no LMS anymore.
pub const MAX_SCALE: f64 = 10.0;

/// What the measurement found.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseInference {
    /// The factor for [`SensorConfig::sigma_r_scale`] (dimensionless, in [1, [`MAX_SCALE`]]):
    /// the given configuration's scale times the measured one.
    pub scale: f64,
    /// Median mean χ² per degree of freedom of the first pass (at the given scale;
    /// dimensionless).
    pub first_median_chi2: f64,
    /// Median mean χ² per degree of freedom of the last pass (at the last scale tried).
    pub last_median_chi2: f64,
    /// Usable matches of the last pass (converged, not degenerate; count).
    pub matches: usize,
    /// Passes made (count).
    pub passes: usize,
    /// Scans looked at (count).
    pub probe_scans: usize,
    /// The measurement in words, for the run's notes.
    pub reason: String,
}

/// Measures the range noise of a log on `scans` (pass its first [`PROBE_SCANS`]): `sensor` is
/// the run's sensor configuration (range mode and bias as the run uses them), `wlsm` its matcher,
/// `no_return` the log's no-return value (never a range); `use_odometry` false for a
/// lidar-only run (the guess is then the last match's increment). Each scan's laser offset is
/// its mount, as in the replay.
pub fn infer<'a>(
    scans: impl IntoIterator<Item = &'a ScanRecord>,
    sensor: &SensorConfig,
    wlsm: &WlsmConfig,
    no_return: Option<NoReturn>,
    use_odometry: bool,
) -> NoiseInference {
    let mut records: Vec<(Vec<f32>, &ScanRecord)> = Vec::new();
    for s in scans.into_iter().take(PROBE_SCANS) {
        let mut ranges = s.ranges.clone();
        if let Some(nr) = no_return {
            nr.apply(&mut ranges, sensor.range_mode);
        }
        records.push((ranges, s));
    }
    let beams = records.iter().map(|(r, _)| r.len()).max().unwrap_or(0);
    let unmeasured = |reason: String| NoiseInference {
        scale: sensor.sigma_r_scale,
        first_median_chi2: f64::NAN,
        last_median_chi2: f64::NAN,
        matches: 0,
        passes: 0,
        probe_scans: records.len(),
        reason,
    };
    let probe = WlsmConfig {
        chi2_gate_probability: wlsm.chi2_gate_probability.max(PROBE_GATE_PROBABILITY),
        ..*wlsm
    };
    let Ok(mut matcher) = Matcher::new(probe, beams.max(1)) else {
        return unmeasured("the matcher's configuration is invalid".into());
    };
    let mut scale = sensor.sigma_r_scale;
    let mut first = f64::NAN;
    let mut chi2: Vec<f64> = Vec::with_capacity(records.len());
    let (mut prev, mut cur) = (Scan::with_capacity(beams), Scan::with_capacity(beams));
    for pass in 1..=MAX_PASSES {
        let Ok(model) = SensorModel::new(SensorConfig {
            sigma_r_scale: scale,
            ..*sensor
        }) else {
            return unmeasured("the sensor configuration is invalid".into());
        };
        chi2.clear();
        let mut last: Option<(Option<Pose2>, bool)> = None;
        let mut step = Pose2::IDENTITY;
        for (ranges, s) in &records {
            let filled = cur
                .fill_from_ranges(
                    &model,
                    &s.laser_offset,
                    ranges,
                    s.angle_min,
                    s.angle_increment,
                    s.stamp,
                )
                .is_ok();
            let odom = s.odom.filter(|_| use_odometry);
            if let Some((prev_odom, true)) = last.filter(|_| filled) {
                let guess = match (prev_odom, odom) {
                    (Some(a), Some(b)) => a.between(&b),
                    _ => step,
                };
                match matcher.match_scans(&prev, &cur, &guess) {
                    Ok(m) if m.converged && !m.degenerate && m.mean_chi2.is_finite() => {
                        chi2.push(m.mean_chi2);
                        step = m.displacement;
                    }
                    _ => step = Pose2::IDENTITY,
                }
            }
            std::mem::swap(&mut prev, &mut cur);
            last = Some((odom, filled));
        }
        if chi2.len() < MIN_MATCHES {
            return unmeasured(format!(
                "{} usable matches of {} scans, fewer than {MIN_MATCHES}: σ_r as configured",
                chi2.len(),
                records.len()
            ));
        }
        chi2.sort_by(f64::total_cmp);
        let median = chi2[chi2.len() / 2];
        if pass == 1 {
            first = median;
        }
        let next = (scale * median.sqrt()).clamp(1.0, MAX_SCALE);
        let done = (median - 1.0).abs() <= TOLERANCE || next == scale || pass == MAX_PASSES;
        if done {
            return NoiseInference {
                scale,
                first_median_chi2: first,
                last_median_chi2: median,
                matches: chi2.len(),
                passes: pass,
                probe_scans: records.len(),
                reason: format!(
                    "consecutive matches of the first {} scans: median mean χ²/dof {first:.2} \
                     at σ_r × {:.2}, {median:.2} at σ_r × {scale:.2} ({} matches, {pass} \
                     pass{})",
                    records.len(),
                    sensor.sigma_r_scale,
                    chi2.len(),
                    if pass == 1 { "" } else { "es" }
                ),
            };
        }
        scale = next;
    }
    unreachable!("the last pass returns")
}

#[cfg(test)]
mod tests {
    use super::*;
    use fsg_core::sensor::{BiasCorrection, RangeMode};
    use fsg_core::Pose2;

    /// Scans of a rectangular room 8 × 5 m seen from a robot moving along x, with range noise
    /// of `sigma` (m) from a fixed linear congruential sequence, rounded to `quantum` (m).
    fn room_scans(n: usize, sigma: f64, quantum: f64) -> Vec<ScanRecord> {
        let mut seed: u64 = 12345;
        let mut gauss = move || {
            // Sum of 12 uniforms minus 6: a deterministic, close to normal variate.
            let mut s = 0.0;
            for _ in 0..12 {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                s += (seed >> 11) as f64 / (1u64 << 53) as f64;
            }
            s - 6.0
        };
        let (half_x, half_y) = (4.0, 2.5);
        (0..n)
            .map(|k| {
                let pose = Pose2::new(-2.0 + 0.02 * k as f64, 0.3, 0.05 * (k as f64 * 0.1).sin());
                let beams = 181;
                let ranges = (0..beams)
                    .map(|i| {
                        let a = pose.phi - std::f64::consts::FRAC_PI_2
                            + i as f64 * std::f64::consts::PI / 180.0;
                        let (dx, dy) = (a.cos(), a.sin());
                        let tx = if dx > 0.0 {
                            (half_x - pose.x) / dx
                        } else {
                            (-half_x - pose.x) / dx
                        };
                        let ty = if dy > 0.0 {
                            (half_y - pose.y) / dy
                        } else {
                            (-half_y - pose.y) / dy
                        };
                        let r = tx.min(ty) + sigma * gauss();
                        ((r / quantum).round() * quantum) as f32
                    })
                    .collect();
                ScanRecord {
                    stamp: 0.2 * k as f64,
                    logger_stamp: None,
                    source: crate::record::ScanSource::FrontLaser,
                    angle_min: -std::f64::consts::FRAC_PI_2,
                    angle_increment: std::f64::consts::PI / 180.0,
                    range_min: 0.0,
                    range_max: 80.0,
                    ranges,
                    intensities: Vec::new(),
                    laser_offset: Pose2::IDENTITY,
                    odom: Some(pose),
                    logged_pose: None,
                }
            })
            .collect()
    }

    fn sensor() -> SensorConfig {
        SensorConfig {
            range_mode: RangeMode::Cm80,
            bias: BiasCorrection::None,
            ..SensorConfig::default()
        }
    }

    #[test]
    fn noise_as_modelled_keeps_the_scale_at_one() {
        // σ_r of the cm mode at a few metres: eq. (3) and the 1 cm quantisation, ≈ 5 mm.
        let scans = room_scans(120, 0.0045, 0.01);
        let n = infer(&scans, &sensor(), &WlsmConfig::default(), None, true);
        assert!(n.matches >= MIN_MATCHES, "{n:?}");
        assert!(n.scale < 1.25, "{n:?}");
    }

    #[test]
    fn noise_beyond_the_model_is_measured() {
        // 15 mm of noise and the 1 cm rounding against the model's 6.5 mm at 3 m (eq. (3) and
        // the same rounding): σ_r is 2.35 times too small. The matches see a little less (the
        // polyline between two noisy reference points is less noisy than one point, which the
        // point-to-line variance does not credit).
        let scans = room_scans(120, 0.015, 0.01);
        let n = infer(&scans, &sensor(), &WlsmConfig::default(), None, true);
        assert!(n.first_median_chi2 > 2.5, "{n:?}");
        assert!((1.8..=2.8).contains(&n.scale), "{n:?}");
        // Lidar-only: the same, from the matches' own increments.
        let m = infer(&scans, &sensor(), &WlsmConfig::default(), None, false);
        assert!((n.scale - m.scale).abs() < 0.3 * n.scale, "{n:?} {m:?}");
    }

    #[test]
    fn too_few_scans_keep_the_configured_scale() {
        let scans = room_scans(10, 0.015, 0.01);
        let n = infer(&scans, &sensor(), &WlsmConfig::default(), None, true);
        assert_eq!(n.scale, 1.0);
        assert_eq!(n.passes, 0);
    }
}
