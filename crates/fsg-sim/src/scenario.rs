//! A scenario: world, people, robot path, scanner, odometry errors and the rates of the
//! qualitative errors. Every field is public so tests can switch parts off.

use fsg_core::odometry::wheel::{OdometryNoise, SystematicErrors};
use fsg_core::sensor::MIRROR_PERIOD_S;
use fsg_core::{ConfigError, PipelineConfig, Pose2, SensorConfig};

use crate::people::Person;
use crate::trajectory::Path;
use crate::world::World;

/// The wheel odometry the simulated robot actually has: systematic UMBmark errors and the true
/// random wheel noise (§9.2, §9.3(a)).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OdometryErrorConfig {
    /// Actual E_d (wheel-diameter ratio) and E_b (actual/nominal wheelbase) of the robot; the
    /// odometry integrates with the nominal values (E_d = E_b = 1). Default: calibrated.
    pub systematic: SystematicErrors,
    /// True random wheel noise, `Σ_Δ = diag(k_R|Δs_R|, k_L|Δs_L|)` applied to the encoder
    /// travels; its `wheelbase_m` is the nominal wheelbase b_n the odometry integrates with.
    pub noise: OdometryNoise,
}

impl OdometryErrorConfig {
    /// Checks both parts.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.systematic.validate()?;
        self.noise.validate()
    }

    /// Odometry without any error.
    pub fn perfect(wheelbase_m: f64) -> Self {
        OdometryErrorConfig {
            systematic: SystematicErrors::default(),
            noise: OdometryNoise {
                k_r: 0.0,
                k_l: 0.0,
                wheelbase_m,
            },
        }
    }
}

/// Everything a simulated run is made of. `Scenario::preset(name)` gives the documented presets.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name of the scenario (a preset's name, or anything).
    pub name: String,
    /// One-line description.
    pub description: String,
    /// The static world.
    pub world: World,
    /// People walking around (dynamic objects); the index is the `object` of
    /// [`crate::BeamLabel::Dynamic`].
    pub people: Vec<Person>,
    /// The robot's path and speed limits.
    pub path: Path,
    /// The scanner: LMS 200, 8 m mode, 180° at 0.5° by default. The simulator writes words in
    /// its range mode, at its variant's bearings, with the inverse of its bias model.
    pub sensor: SensorConfig,
    /// Sensor location in the robot frame, x_RS (m, rad). Default (0.15 m, 0, 0).
    pub mount: Pose2,
    /// Scans delivered per second (Hz). The scanner completes a scan every
    /// `revolutions × 13.32 ms` (37.54 Hz at 0.5°, which 500 kbaud can carry); the simulator
    /// delivers every N-th complete scan with `N = max(1, round(native rate / scan_rate_hz))`,
    /// see [`Scenario::decimation`].
    pub scan_rate_hz: f64,
    /// The robot's true odometry errors.
    pub odometry: OdometryErrorConfig,
    /// The odometry noise model a SLAM pipeline is told to use (the "nominal" model, which
    /// knows nothing of E_d and E_b and may underestimate the random part, as in Fig. 7).
    pub nominal_odometry: OdometryNoise,
    /// Probability that a beam straddling a depth discontinuity returns a mixed pixel
    /// (dimensionless, 0..=1).
    pub mixed_pixel_rate: f64,
    /// Angular width of the beam footprint (rad). Default 0.25° = 4.4 mrad, half the 0.5°
    /// resolution: the LMS 200's spot is about that wide.
    pub beam_width_rad: f64,
    /// Smallest range difference between two surfaces inside one footprint that makes a depth
    /// discontinuity (m). Default 0.15 m: closer surfaces give one merged echo.
    pub mixed_pixel_min_gap_m: f64,
    /// Add range noise (eq. 3) and bearing noise (eq. 4). Default true.
    pub sensor_noise: bool,
    /// The robot moves during a scan (true, as the real scanner), or every beam is taken at
    /// the scan's time stamp (false). Default true.
    pub motion_during_scan: bool,
}

/// Native complete-scan rate of the LMS 200 at `revolutions` mirror revolutions per scan (Hz).
pub fn native_scan_rate_hz(revolutions: u32) -> f64 {
    1.0 / (f64::from(revolutions) * MIRROR_PERIOD_S)
}

impl Scenario {
    /// A scenario in `world` along `path`, with default sensor, mount, rates and calibrated,
    /// low-noise odometry (k = 2.5e-5 m: σ = 5 mm per metre and wheel).
    pub fn new(name: &str, world: World, path: Path) -> Self {
        let noise = OdometryNoise {
            k_r: 2.5e-5,
            k_l: 2.5e-5,
            wheelbase_m: 0.5,
        };
        Scenario {
            name: name.to_string(),
            description: String::new(),
            world,
            people: Vec::new(),
            path,
            sensor: SensorConfig::default(),
            mount: Pose2::new(0.15, 0.0, 0.0),
            scan_rate_hz: native_scan_rate_hz(2),
            odometry: OdometryErrorConfig {
                systematic: SystematicErrors::default(),
                noise,
            },
            nominal_odometry: noise,
            mixed_pixel_rate: 0.5,
            beam_width_rad: 0.25f64.to_radians(),
            mixed_pixel_min_gap_m: 0.15,
            sensor_noise: true,
            motion_during_scan: true,
        }
    }

    /// Checks every part.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.sensor.validate()?;
        self.path.validate()?;
        self.odometry.validate()?;
        self.nominal_odometry.validate()?;
        for p in &self.people {
            p.validate()?;
        }
        if !self.mount.is_finite() {
            return Err(ConfigError::new("scenario.mount", "must be finite"));
        }
        if !(self.scan_rate_hz.is_finite() && self.scan_rate_hz > 0.0) {
            return Err(ConfigError::new(
                "scenario.scan_rate_hz",
                "must be finite and > 0",
            ));
        }
        if !(0.0..=1.0).contains(&self.mixed_pixel_rate) {
            return Err(ConfigError::new(
                "scenario.mixed_pixel_rate",
                "must be in [0, 1]",
            ));
        }
        if !(self.beam_width_rad.is_finite() && self.beam_width_rad >= 0.0) {
            return Err(ConfigError::new(
                "scenario.beam_width_rad",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.mixed_pixel_min_gap_m.is_finite() && self.mixed_pixel_min_gap_m > 0.0) {
            return Err(ConfigError::new(
                "scenario.mixed_pixel_min_gap_m",
                "must be finite and > 0",
            ));
        }
        if self.world.walls.iter().enumerate().any(|(i, w)| {
            w.id as usize != i
                || !(w.a.x.is_finite()
                    && w.a.y.is_finite()
                    && w.b.x.is_finite()
                    && w.b.y.is_finite())
        }) {
            return Err(ConfigError::new(
                "scenario.world",
                "wall ids must be their indices, ends finite",
            ));
        }
        Ok(())
    }

    /// Every how many complete scans one is delivered.
    pub fn decimation(&self) -> u32 {
        let native = native_scan_rate_hz(self.sensor.variant.resolution.revolutions());
        ((native / self.scan_rate_hz).round() as u32).max(1)
    }

    /// The rate at which scans are actually delivered (Hz).
    pub fn effective_scan_rate_hz(&self) -> f64 {
        native_scan_rate_hz(self.sensor.variant.resolution.revolutions())
            / f64::from(self.decimation())
    }

    /// `config` set up for this scenario: its scanner, mount and nominal odometry model, and the
    /// grid's evidence scaled to the delivered scan rate (the grid defaults are per update at
    /// 37.5 Hz).
    pub fn configure(&self, config: PipelineConfig) -> PipelineConfig {
        PipelineConfig {
            sensor: self.sensor,
            mount: self.mount,
            odometry: self.nominal_odometry,
            grid: config.grid.scaled_to_rate(self.effective_scan_rate_hz()),
            ..config
        }
    }
}
