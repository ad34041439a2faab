//! The SICK LMS 200 uncertainty model of the paper, section II (`docs/algorithms.md` §2):
//! range bias correction, eq. (1); range noise, eq. (3); bearing noise, eq. (4); the per-point
//! Cartesian covariance (§2.4); range modes, angular variants and the error codes (§7.4 of
//! `lms200-protocol.md`), which are never ranges.
//!
//! The polynomials are written in millimetres, as in the paper; everything the model hands out
//! is in metres and radians.

pub mod scan;

use nalgebra::Matrix2;
use std::f64::consts::PI;

use crate::ConfigError;

/// The fitted range of eqs. (1) and (3): the paper measured them in the 8 m mode (mm).
pub const FIT_LIMIT_MM: f64 = 8000.0;

/// Standard deviation of the bearing, eq. (4): 0.0083° (deg).
pub const SIGMA_PHI_DEG: f64 = 0.0083;

/// The range mode of the scanner: how many bits carry the distance and in which unit
/// (77h configuration, blocks D and E; `lms200-protocol.md` §7.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum RangeMode {
    /// 8 m: 13 distance bits in millimetres (the paper's setting).
    #[default]
    Mm8,
    /// 16 m: 14 distance bits in millimetres.
    Mm16,
    /// 32 m: 15 distance bits in millimetres.
    Mm32,
    /// 80 m: 13 distance bits in centimetres.
    Cm80,
}

impl RangeMode {
    /// Mask of the distance bits of a value word.
    pub fn distance_mask(self) -> u16 {
        match self {
            RangeMode::Mm8 | RangeMode::Cm80 => 0x1FFF,
            RangeMode::Mm16 => 0x3FFF,
            RangeMode::Mm32 => 0x7FFF,
        }
    }

    /// Size of one distance unit (mm): 1 in the mm modes, 10 in the cm mode.
    pub fn unit_mm(self) -> f64 {
        match self {
            RangeMode::Cm80 => 10.0,
            _ => 1.0,
        }
    }

    /// Smallest masked value that is an error code (`…F7h`), not a range.
    pub fn first_error_code(self) -> u16 {
        self.distance_mask() - 8
    }

    /// Largest valid range (m): one unit below the first error code.
    pub fn max_range_m(self) -> f64 {
        f64::from(self.first_error_code() - 1) * self.unit_mm() * 1e-3
    }

    /// The smallest mode whose ranges reach `limit_m` (m, the exclusive upper limit of a log's
    /// valid ranges, e.g. a LaserScan's `range_max` or CARMEN's 81.83 m "no return"): the mode
    /// a log was most likely recorded in. `Cm80` for any larger or non-finite limit.
    pub fn covering(limit_m: f64) -> RangeMode {
        [RangeMode::Mm8, RangeMode::Mm16, RangeMode::Mm32]
            .into_iter()
            .find(|m| limit_m <= f64::from(m.first_error_code()) * m.unit_mm() * 1e-3 + 1e-6)
            .unwrap_or(RangeMode::Cm80)
    }

    /// Classifies a value word: the masked distance in scanner units, or why it is not a range
    /// (`lms200-protocol.md` §7.4). Flag bits above the distance bits are ignored.
    pub fn classify(self, word: u16) -> Result<u16, InvalidReading> {
        let v = word & self.distance_mask();
        let low = v & 0x000F;
        if v < self.first_error_code() {
            return Ok(v);
        }
        // The codes are the same in the last hex digit for every mode (…F7, …FA, …FB, …).
        Err(match (v >> 4) & 0x0F {
            0x0F => match low {
                0xF => InvalidReading::NoEcho,
                0xE => InvalidReading::Dazzling,
                0xD => InvalidReading::OperationOverflow,
                0xB => InvalidReading::LowSignalToNoise,
                0xA => InvalidReading::ChannelError,
                0x7 => InvalidReading::OutOfRange,
                _ => InvalidReading::UnknownCode(v),
            },
            _ => InvalidReading::UnknownCode(v),
        })
    }
}

/// Why a beam carries no range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InvalidReading {
    /// `…FFFh`: no echo, nothing in range.
    NoEcho,
    /// `…FFEh`: the receiver was dazzled.
    Dazzling,
    /// `…FFDh`: operation overflow.
    OperationOverflow,
    /// `…FFBh`: signal-to-noise ratio too small.
    LowSignalToNoise,
    /// `…FFAh`: error reading channel 1.
    ChannelError,
    /// `…FF7h`: measured value above the maximum.
    OutOfRange,
    /// Another value at or above `…F7h`, not named by SICK.
    UnknownCode(u16),
    /// A log range that was NaN or infinite.
    NotFinite,
    /// A range below the configured minimum (the front screen, dirt).
    TooClose,
    /// A range that ends in space the support grid holds as free: something that moved in, a
    /// person or a mixed pixel. Set by the pipeline on the copy of a scan it matches
    /// ([`crate::pipeline::PipelineConfig::free_space_veto`]), never by the sensor model.
    InFreeSpace,
}

impl InvalidReading {
    /// True for readings that say "nothing within range along this beam" (free space), as
    /// opposed to readings that say nothing at all.
    pub fn is_no_return(self) -> bool {
        matches!(self, InvalidReading::NoEcho | InvalidReading::OutOfRange)
    }
}

/// Angular field of view of a variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum FieldOfView {
    /// 100°: values from 40° to 140° of the LMS frame.
    Deg100,
    /// 180°: values from 0° to 180° of the LMS frame.
    #[default]
    Deg180,
}

/// Angular resolution of a variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Resolution {
    /// 1° (one mirror revolution per scan).
    Deg1,
    /// 0.5° (two interlaced revolutions per scan; the paper's setting).
    #[default]
    Deg0_5,
    /// 0.25° (four interlaced revolutions per scan).
    Deg0_25,
}

impl Resolution {
    /// The angular step (rad).
    pub fn step_rad(self) -> f64 {
        self.step_deg().to_radians()
    }

    /// The angular step (deg).
    pub fn step_deg(self) -> f64 {
        match self {
            Resolution::Deg1 => 1.0,
            Resolution::Deg0_5 => 0.5,
            Resolution::Deg0_25 => 0.25,
        }
    }

    /// Mirror revolutions (of 13.32 ms each) that one complete scan takes.
    pub fn revolutions(self) -> u32 {
        match self {
            Resolution::Deg1 => 1,
            Resolution::Deg0_5 => 2,
            Resolution::Deg0_25 => 4,
        }
    }
}

/// An angular variant of the LMS 200 (command 3Bh): field of view and resolution.
///
/// 180° at 0.25° is not a standard variant: the device only delivers it as four interlaced
/// partial scans (721 values), which this model accepts as one scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct Variant {
    /// Field of view.
    pub field_of_view: FieldOfView,
    /// Angular resolution.
    pub resolution: Resolution,
}

/// Time of one mirror revolution (s): 75 Hz.
pub const MIRROR_PERIOD_S: f64 = 0.013_32;

impl Variant {
    /// Number of values in a scan: 181, 361, 721, 101, 201 or 401.
    pub fn beam_count(self) -> usize {
        let fov = match self.field_of_view {
            FieldOfView::Deg100 => 100.0,
            FieldOfView::Deg180 => 180.0,
        };
        (fov / self.resolution.step_deg()).round() as usize + 1
    }

    /// Bearing of the first value in the robot-style sensor frame (x forward, counter-clockwise):
    /// −90° for 180° fields, −50° for 100° fields (rad).
    pub fn angle_min_rad(self) -> f64 {
        match self.field_of_view {
            FieldOfView::Deg100 => -50f64.to_radians(),
            FieldOfView::Deg180 => -PI / 2.0,
        }
    }

    /// Bearing of value `i` in the sensor frame (rad).
    pub fn bearing_rad(self, i: usize) -> f64 {
        self.angle_min_rad() + i as f64 * self.resolution.step_rad()
    }

    /// Time the mirror takes for one complete scan (s).
    pub fn scan_period_s(self) -> f64 {
        f64::from(self.resolution.revolutions()) * MIRROR_PERIOD_S
    }
}

/// How the range bias of eq. (1) is handled.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum BiasCorrection {
    /// Eq. (1) of the paper, evaluated at `min(r_m, 8 m)` beyond its fitted range (extrapolating
    /// the polynomial gives −95 mm at 16 m, which is not credible; `algorithms.md` §2.1).
    #[default]
    Paper,
    /// No correction (another scanner, or ranges already corrected).
    None,
}

/// Configuration of the sensor model.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct SensorConfig {
    /// Range mode of the scanner. Default: 8 m in mm, as in the paper.
    pub range_mode: RangeMode,
    /// Angular variant. Default: 180° at 0.5°, as in the paper.
    pub variant: Variant,
    /// Bias correction. Default: eq. (1).
    pub bias: BiasCorrection,
    /// Bearing standard deviation (deg). Default 0.0083°, eq. (4).
    pub sigma_phi_deg: f64,
    /// Readings closer than this are rejected (m). Default 0.05 m: the LMS 200 reports dirt on its
    /// front screen and its own housing below a few centimetres.
    pub min_range_m: f64,
    /// Scale applied to σ_r of eq. (3) (dimensionless). Default 1: the paper's figures. Logs from
    /// other scanners can widen it instead of editing the model.
    pub sigma_r_scale: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            range_mode: RangeMode::Mm8,
            variant: Variant::default(),
            bias: BiasCorrection::Paper,
            sigma_phi_deg: SIGMA_PHI_DEG,
            min_range_m: 0.05,
            sigma_r_scale: 1.0,
        }
    }
}

impl SensorConfig {
    /// Checks that every parameter is physical.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.sigma_phi_deg.is_finite() && self.sigma_phi_deg >= 0.0) {
            return Err(ConfigError::new(
                "sensor.sigma_phi_deg",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.min_range_m.is_finite() && self.min_range_m >= 0.0) {
            return Err(ConfigError::new(
                "sensor.min_range_m",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.sigma_r_scale.is_finite() && self.sigma_r_scale > 0.0) {
            return Err(ConfigError::new(
                "sensor.sigma_r_scale",
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// A corrected range with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Raw measured range r_m (m).
    pub raw_m: f64,
    /// Corrected range r = r_m + Δr', eq. (1) (m).
    pub range_m: f64,
    /// Range standard deviation σ_r, eq. (3), at r_m (m).
    pub sigma_r_m: f64,
}

/// The LMS 200 uncertainty model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    config: SensorConfig,
    sigma_phi_rad: f64,
}

impl Default for SensorModel {
    fn default() -> Self {
        SensorModel::new(SensorConfig::default()).expect("default sensor configuration is valid")
    }
}

/// Eq. (1): the bias correction Δr' (mm) at the raw range r_m (mm), without clamping.
#[inline]
pub fn bias_correction_mm(r_m_mm: f64) -> f64 {
    -16.8 + 5.8e-3 * r_m_mm - 6.7e-7 * r_m_mm * r_m_mm
}

/// Eq. (3): the range standard deviation σ_r (mm) at the raw range r_m (mm), without clamping.
#[inline]
pub fn sigma_r_mm(r_m_mm: f64) -> f64 {
    4.4 - 1.4e-4 * r_m_mm + 2.1e-7 * r_m_mm * r_m_mm
}

impl SensorModel {
    /// A model for a validated configuration.
    pub fn new(config: SensorConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(SensorModel {
            config,
            sigma_phi_rad: config.sigma_phi_deg.to_radians(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    /// σ_φ (rad), eq. (4).
    #[inline]
    pub fn sigma_phi_rad(&self) -> f64 {
        self.sigma_phi_rad
    }

    /// The bias correction Δr' (m) applied at raw range `raw_m` (m).
    #[inline]
    pub fn bias_m(&self, raw_m: f64) -> f64 {
        match self.config.bias {
            BiasCorrection::Paper => bias_correction_mm((raw_m * 1e3).min(FIT_LIMIT_MM)) * 1e-3,
            BiasCorrection::None => 0.0,
        }
    }

    /// σ_r (m) at raw range `raw_m` (m): eq. (3), plus the quantisation of the unit
    /// (`unit²/12`, which matters in the cm mode), times `sigma_r_scale`. Beyond the fitted 8 m,
    /// eq. (3) is extrapolated: it grows, which errs on the safe side.
    #[inline]
    pub fn sigma_r_m(&self, raw_m: f64) -> f64 {
        let s = sigma_r_mm(raw_m * 1e3);
        let q = self.config.range_mode.unit_mm();
        let s = if q > 1.0 {
            (s * s + q * q / 12.0).sqrt()
        } else {
            s
        };
        s * 1e-3 * self.config.sigma_r_scale
    }

    /// Corrects a raw range (m) and gives its σ_r; `None` below the minimum range or when not finite.
    #[inline]
    pub fn range(&self, raw_m: f64) -> Result<Range, InvalidReading> {
        if !raw_m.is_finite() {
            return Err(InvalidReading::NotFinite);
        }
        if raw_m < self.config.min_range_m {
            return Err(InvalidReading::TooClose);
        }
        Ok(Range {
            raw_m,
            range_m: raw_m + self.bias_m(raw_m),
            sigma_r_m: self.sigma_r_m(raw_m),
        })
    }

    /// Decodes a value word of the scanner in the configured range mode.
    #[inline]
    pub fn range_from_word(&self, word: u16) -> Result<Range, InvalidReading> {
        let mode = self.config.range_mode;
        let v = mode.classify(word)?;
        self.range(f64::from(v) * mode.unit_mm() * 1e-3)
    }

    /// Classifies a log range in metres (CARMEN, LaserScan): non-finite values, and values at or
    /// above the first error code of the range mode, are not ranges. Infinities follow ROS REP 117:
    /// `+inf` is "no return within range" ([`InvalidReading::NoEcho`], free space along the beam),
    /// `-inf` a detection too close to measure ([`InvalidReading::TooClose`]), NaN an erroneous
    /// reading ([`InvalidReading::NotFinite`]).
    #[inline]
    pub fn range_from_metres(&self, r: f64) -> Result<Range, InvalidReading> {
        if r == f64::INFINITY {
            return Err(InvalidReading::NoEcho);
        }
        if r == f64::NEG_INFINITY {
            return Err(InvalidReading::TooClose);
        }
        if !r.is_finite() {
            return Err(InvalidReading::NotFinite);
        }
        let mode = self.config.range_mode;
        let code = f64::from(mode.first_error_code()) * mode.unit_mm() * 1e-3;
        if r >= code - 1e-9 {
            return Err(InvalidReading::OutOfRange);
        }
        self.range(r)
    }

    /// Point covariance in the sensor frame (m²), §2.4: `A diag(σ_r², σ_φ²) Aᵀ` at range `r` (m),
    /// bearing `phi` (rad) and range deviation `sigma_r` (m).
    #[inline]
    pub fn point_covariance(&self, r: f64, phi: f64, sigma_r: f64) -> Matrix2<f64> {
        point_covariance(r, phi, sigma_r, self.sigma_phi_rad)
    }
}

/// `C_p = A diag(σ_r², σ_φ²) Aᵀ`, `A = ∂(r cos φ, r sin φ)/∂(r, φ)` (§2.4), in m² for metres and
/// radians.
#[inline]
pub fn point_covariance(r: f64, phi: f64, sigma_r: f64, sigma_phi: f64) -> Matrix2<f64> {
    let (s, c) = phi.sin_cos();
    let vr = sigma_r * sigma_r;
    let vt = r * r * sigma_phi * sigma_phi;
    let xy = (vr - vt) * s * c;
    Matrix2::new(vr * c * c + vt * s * s, xy, xy, vr * s * s + vt * c * c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bias_matches_the_table_of_eq_1() {
        // algorithms.md §2.1, computed from eq. (1).
        let table = [
            (500.0, -14.07),
            (1000.0, -11.67),
            (2000.0, -7.88),
            (3000.0, -5.43),
            (4000.0, -4.32),
            (5000.0, -4.55),
            (6000.0, -6.12),
            (8000.0, -13.28),
        ];
        let m = SensorModel::default();
        for (r, d) in table {
            assert!((bias_correction_mm(r) - d).abs() < 0.006, "{r}");
            assert!((m.bias_m(r * 1e-3) * 1e3 - d).abs() < 0.006);
        }
        // Clamped at its 8 m value beyond the fitted range.
        assert_eq!(m.bias_m(16.0), m.bias_m(8.0));
    }

    #[test]
    fn sigma_matches_the_table_of_eq_3() {
        let table = [
            (500.0, 4.38),
            (1000.0, 4.47),
            (2000.0, 4.96),
            (3000.0, 5.87),
            (4000.0, 7.20),
            (5000.0, 8.95),
            (6000.0, 11.12),
            (8000.0, 16.72),
        ];
        let m = SensorModel::default();
        for (r, s) in table {
            assert!((sigma_r_mm(r) - s).abs() < 0.006, "{r}");
            assert!((m.sigma_r_m(r * 1e-3) * 1e3 - s).abs() < 0.006);
        }
        assert!((m.sigma_phi_rad() - 1.4486e-4).abs() < 1e-8);
    }

    #[test]
    fn corrected_range_applies_eq_1() {
        let m = SensorModel::default();
        let r = m.range_from_word(3000).unwrap();
        assert!((r.raw_m - 3.0).abs() < 1e-12);
        assert!((r.range_m - (3.0 - 0.00543)).abs() < 1e-5);
    }

    #[test]
    fn error_codes_are_never_ranges() {
        let m8 = RangeMode::Mm8;
        assert_eq!(m8.classify(0x1FFF), Err(InvalidReading::NoEcho));
        assert_eq!(m8.classify(0x1FFE), Err(InvalidReading::Dazzling));
        assert_eq!(m8.classify(0x1FFD), Err(InvalidReading::OperationOverflow));
        assert_eq!(m8.classify(0x1FFB), Err(InvalidReading::LowSignalToNoise));
        assert_eq!(m8.classify(0x1FFA), Err(InvalidReading::ChannelError));
        assert_eq!(m8.classify(0x1FF7), Err(InvalidReading::OutOfRange));
        assert_eq!(
            m8.classify(0x1FF8),
            Err(InvalidReading::UnknownCode(0x1FF8))
        );
        assert_eq!(m8.classify(0x1FF6), Ok(0x1FF6));
        // Flag bits (field A/B, dazzle) above bit 12 are masked off in the 8 m mode.
        assert_eq!(m8.classify(0x2000 | 1234), Ok(1234));
        assert_eq!(
            RangeMode::Mm16.classify(0x3FFB),
            Err(InvalidReading::LowSignalToNoise)
        );
        assert_eq!(
            RangeMode::Mm16.classify(0x3FF7),
            Err(InvalidReading::OutOfRange)
        );
        assert_eq!(RangeMode::Mm16.classify(10979), Ok(10979));
        assert_eq!(
            RangeMode::Mm32.classify(0x7FFF),
            Err(InvalidReading::NoEcho)
        );
        assert_eq!(
            RangeMode::Cm80.classify(8183),
            Err(InvalidReading::OutOfRange)
        );
        assert!((RangeMode::Mm8.max_range_m() - 8.182).abs() < 1e-9);
        assert!((RangeMode::Mm16.max_range_m() - 16.374).abs() < 1e-9);
        assert!((RangeMode::Mm32.max_range_m() - 32.758).abs() < 1e-9);
        assert!((RangeMode::Cm80.max_range_m() - 81.82).abs() < 1e-9);
        assert_eq!(RangeMode::covering(8.182), RangeMode::Mm8);
        assert_eq!(RangeMode::covering(8.183), RangeMode::Mm8);
        assert_eq!(RangeMode::covering(8.2), RangeMode::Mm16);
        assert_eq!(RangeMode::covering(30.0), RangeMode::Mm32);
        assert_eq!(RangeMode::covering(81.83), RangeMode::Cm80);
        assert_eq!(RangeMode::covering(f64::INFINITY), RangeMode::Cm80);
        assert_eq!(RangeMode::covering(f64::NAN), RangeMode::Cm80);
        let m = SensorModel::default();
        assert_eq!(
            m.range_from_metres(f64::NAN),
            Err(InvalidReading::NotFinite)
        );
        // REP 117 infinities.
        assert_eq!(
            m.range_from_metres(f64::INFINITY),
            Err(InvalidReading::NoEcho)
        );
        assert_eq!(
            m.range_from_metres(f64::NEG_INFINITY),
            Err(InvalidReading::TooClose)
        );
        assert_eq!(m.range_from_metres(8.183), Err(InvalidReading::OutOfRange));
        assert_eq!(m.range_from_metres(0.01), Err(InvalidReading::TooClose));
        let cm = SensorModel::new(SensorConfig {
            range_mode: RangeMode::Cm80,
            ..SensorConfig::default()
        })
        .unwrap();
        assert_eq!(cm.range_from_metres(81.83), Err(InvalidReading::OutOfRange));
        assert!(cm.range_from_metres(12.0).is_ok());
    }

    #[test]
    fn variants_have_the_documented_geometry() {
        let v = |f, r| Variant {
            field_of_view: f,
            resolution: r,
        };
        use FieldOfView::*;
        use Resolution::*;
        assert_eq!(v(Deg180, Deg1).beam_count(), 181);
        assert_eq!(v(Deg180, Deg0_5).beam_count(), 361);
        assert_eq!(v(Deg180, Deg0_25).beam_count(), 721);
        assert_eq!(v(Deg100, Deg1).beam_count(), 101);
        assert_eq!(v(Deg100, Deg0_5).beam_count(), 201);
        assert_eq!(v(Deg100, Deg0_25).beam_count(), 401);
        let d = Variant::default();
        assert!((d.bearing_rad(360) - PI / 2.0).abs() < 1e-12);
        assert!((d.scan_period_s() - 0.02664).abs() < 1e-12);
        assert!((v(Deg100, Deg0_25).bearing_rad(400) - 50f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn point_covariance_is_the_jacobian_form() {
        let (r, phi, sr, sp): (f64, f64, f64, f64) = (3.2, 0.7, 0.006, 1.4486e-4);
        let a = Matrix2::new(phi.cos(), -r * phi.sin(), phi.sin(), r * phi.cos());
        let expect = a * Matrix2::new(sr * sr, 0.0, 0.0, sp * sp) * a.transpose();
        assert!((point_covariance(r, phi, sr, sp) - expect).abs().max() < 1e-18);
        // The half-angle form of the WLSM implementations (§2.4) is the same matrix.
        let (t, l) = (phi, r);
        let q = Matrix2::new(
            2.0 * t.sin().powi(2),
            -(2.0 * t).sin(),
            -(2.0 * t).sin(),
            2.0 * t.cos().powi(2),
        ) * (l * l * sp * sp / 2.0)
            + Matrix2::new(
                2.0 * t.cos().powi(2),
                (2.0 * t).sin(),
                (2.0 * t).sin(),
                2.0 * t.sin().powi(2),
            ) * (sr * sr / 2.0);
        assert!((q - expect).abs().max() < 1e-18);
    }

    #[test]
    fn bad_parameters_are_rejected() {
        let bad = SensorConfig {
            sigma_phi_deg: f64::NAN,
            ..SensorConfig::default()
        };
        assert!(SensorModel::new(bad).is_err());
        let bad = SensorConfig {
            sigma_r_scale: 0.0,
            ..SensorConfig::default()
        };
        assert!(SensorModel::new(bad).is_err());
    }
}
