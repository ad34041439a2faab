//! The configuration of the grid: cell size, window, the sensor model's bands, the evidence
//! per reading and its forgetting.

use crate::ConfigError;

/// Configuration of the fuzzy support grid.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct GridConfig {
    /// Cell size c (m). Default 0.05 m: an order of magnitude above σ_r of the LMS 200 (4–17 mm)
    /// and below the 0.5° beam spacing up to 5.7 m, so a wall makes a continuous chain of cells;
    /// 340 × 340 cells cover the 8 m mode.
    pub cell_size_m: f64,
    /// Half the side of the square window around the sensor (m). Default 8.5 m, at least the
    /// 8.18 m maximum range of the paper's 8 m mode; beyond the window the grid has no evidence
    /// and points there have zero support.
    pub half_extent_m: f64,
    /// Dombi union parameter λ (dimensionless, > 0). Default 1 (see the module docs).
    pub lambda: f64,
    /// Height k_O of one reading's occupancy (dimensionless, in (0, 1)). Default 0.2: one
    /// reading gives `μ_S ≤ 0.04`, and with the default decay about 16 consecutive hits are
    /// needed for `μ_S ≥ 0.6`. That is longer than a walking person's leg stays in one 5 cm cell
    /// (at most ~0.45 s, at the slow phase of the swing, in the simulator's gait model) and
    /// short enough for a wall to be supported half a second after it comes into view.
    pub k_occupied: f64,
    /// Height k_E of one reading's emptiness (dimensionless, in (0, 1)). Default 0.4: emptiness
    /// is seen by many beams and poses; k_E < k_O as in the reconstruction (§4.1).
    pub k_empty: f64,
    /// Band b of the range uncertainty in σ_r (dimensionless). Default 3, as the clustering.
    pub sigma_band: f64,
    /// Largest incidence of a valid reading, φ_i,max (deg), for the empty stand-off.
    /// Default 70°, the paper's value (§2.1).
    pub phi_i_max_deg: f64,
    /// Width of a beam's footprint as a multiple of the scan's angular step (dimensionless).
    /// Default 1: the footprints of consecutive beams tile the field of view.
    pub beam_width_factor: f64,
    /// Range up to which a no-return beam marks cells empty (m). Default 4 m: half the 8 m mode's
    /// range, where dark surfaces still return.
    pub no_return_range_m: f64,
    /// Factor applied to all evidence at every update (dimensionless, in (0, 1]). Default 0.98:
    /// a time constant of 50 updates, 1.3 s at the LMS 200's 37.5 Hz (0.5°). A wall seen at every
    /// scan settles at `z = z(k_O)/(1 − decay)` = 12.5 (μ_O = 0.93); a place a person left loses
    /// its support at once (its E rises) and its O falls below 0.5 after `ln z/−ln decay` ≈ 125
    /// updates (about 3 s). The evidence model is per update: at other scan rates scale both
    /// k_O and decay.
    pub decay: f64,
}

impl Default for GridConfig {
    fn default() -> Self {
        GridConfig {
            cell_size_m: 0.05,
            half_extent_m: 8.5,
            lambda: 1.0,
            k_occupied: 0.2,
            k_empty: 0.4,
            sigma_band: 3.0,
            phi_i_max_deg: 70.0,
            beam_width_factor: 1.0,
            no_return_range_m: 4.0,
            decay: 0.98,
        }
    }
}

/// Largest window side (cells), to bound the memory of a configuration.
pub const MAX_CELLS_PER_SIDE: usize = 4096;

/// The scan rate the default evidence parameters are set for (Hz): the LMS 200 at 0.5°.
pub const REFERENCE_RATE_HZ: f64 = 37.54;

impl GridConfig {
    /// The same evidence per second at another update rate `rate_hz` (Hz): the decay becomes
    /// `decay^(r₀/r)` (the same time constant) and each reading's Dombi generator is multiplied by
    /// `r₀/r` (the same evidence piled up per second), `r₀` = [`REFERENCE_RATE_HZ`]. A non-finite
    /// or non-positive rate returns the configuration unchanged.
    pub fn scaled_to_rate(&self, rate_hz: f64) -> GridConfig {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return *self;
        }
        let f = REFERENCE_RATE_HZ / rate_hz;
        let scale = |k: f64| {
            let z = (k / (1.0 - k)).powf(self.lambda) * f;
            let odds = z.powf(1.0 / self.lambda);
            (odds / (1.0 + odds)).min(0.999)
        };
        GridConfig {
            k_occupied: scale(self.k_occupied),
            k_empty: scale(self.k_empty),
            decay: self.decay.powf(f),
            ..*self
        }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.cell_size_m) {
            return Err(ConfigError::new(
                "grid.cell_size_m",
                "must be finite and > 0",
            ));
        }
        if !(pos(self.half_extent_m) && self.half_extent_m >= 2.0 * self.cell_size_m) {
            return Err(ConfigError::new(
                "grid.half_extent_m",
                "must be finite and ≥ two cells",
            ));
        }
        if self.cells_per_side() > MAX_CELLS_PER_SIDE {
            return Err(ConfigError::new(
                "grid.half_extent_m",
                "window larger than 4096 cells a side",
            ));
        }
        if !(pos(self.lambda) && self.lambda <= 100.0) {
            return Err(ConfigError::new("grid.lambda", "must be in (0, 100]"));
        }
        if !(self.k_occupied > 0.0 && self.k_occupied < 1.0) {
            return Err(ConfigError::new("grid.k_occupied", "must be in (0, 1)"));
        }
        if !(self.k_empty > 0.0 && self.k_empty < 1.0) {
            return Err(ConfigError::new("grid.k_empty", "must be in (0, 1)"));
        }
        if !(self.sigma_band.is_finite() && self.sigma_band >= 0.0) {
            return Err(ConfigError::new(
                "grid.sigma_band",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.phi_i_max_deg.is_finite()
            && self.phi_i_max_deg >= 0.0
            && self.phi_i_max_deg < 89.0)
        {
            return Err(ConfigError::new("grid.phi_i_max_deg", "must be in [0, 89)"));
        }
        if !(self.beam_width_factor.is_finite()
            && self.beam_width_factor >= 0.0
            && self.beam_width_factor <= 10.0)
        {
            return Err(ConfigError::new(
                "grid.beam_width_factor",
                "must be in [0, 10]",
            ));
        }
        if !(self.no_return_range_m.is_finite() && self.no_return_range_m >= 0.0) {
            return Err(ConfigError::new(
                "grid.no_return_range_m",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.decay > 0.0 && self.decay <= 1.0) {
            return Err(ConfigError::new("grid.decay", "must be in (0, 1]"));
        }
        Ok(())
    }

    /// Window side (cells).
    pub fn cells_per_side(&self) -> usize {
        (2.0 * self.half_extent_m / self.cell_size_m).ceil() as usize
    }
}
