//! The map cloud: the static end points of a mapping run at its final poses, thinned to one
//! mean point per cell, the reference the localizer matches scans against.
//!
//! Built once at the end of a run (it allocates, like the occupancy grid of
//! `map_consistency`), from the same inputs as the occupancy grid: each scan's sensor pose
//! (final robot pose ⊕ mount), ranges and the bits of the beams the support grid held as
//! static. People walking by are no static beam, so they leave no point.

use std::collections::BTreeMap;

use nalgebra::Vector2;

use super::config::MapCloudConfig;
use crate::geometry::{wrap_angle, Pose2};
use crate::ConfigError;

/// Accumulates the static end points of the scans of a run into cells of
/// [`MapCloudConfig::cell_m`].
#[derive(Debug, Clone)]
pub struct MapCloudBuilder {
    config: MapCloudConfig,
    /// Per cell `(i, j)`: the sums of x and y (m) and the count.
    cells: BTreeMap<(i64, i64), (f64, f64, u32)>,
    last_key: Option<Pose2>,
    /// Whether most valid beams of the last keyframe were static.
    last_supported: bool,
    keyframes: usize,
}

impl MapCloudBuilder {
    /// An empty builder.
    pub fn new(config: MapCloudConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(MapCloudBuilder {
            config,
            cells: BTreeMap::new(),
            last_key: None,
            last_supported: false,
            keyframes: 0,
        })
    }

    /// Scans used so far (keyframes).
    pub fn keyframes(&self) -> usize {
        self.keyframes
    }

    /// Offers one scan: `sensor` the sensor pose in W (m, rad), `ranges` (m; NaN or
    /// non-finite for invalid beams) at bearings `angle_min + k·angle_increment` (rad),
    /// `static_beams` the bitset of the beams the support grid held as static (beam `k` is bit
    /// `k % 64` of word `k / 64`). Returns whether the scan was used (a keyframe): after the
    /// sensor moved or turned enough, or while most valid beams of the last keyframe were not
    /// static (a robot standing still at the start, its support grid still filling: the place
    /// gets its points once the grid supports them).
    pub fn add_scan(
        &mut self,
        sensor: &Pose2,
        angle_min: f64,
        angle_increment: f64,
        ranges: &[f32],
        static_beams: &[u64],
    ) -> bool {
        if !(sensor.is_finite() && angle_min.is_finite() && angle_increment.is_finite()) {
            return false;
        }
        if let Some(k) = &self.last_key {
            let d = k.between(sensor);
            let moved = d.translation().norm() >= self.config.keyframe_travel_m;
            let turned = wrap_angle(d.phi).abs() >= self.config.keyframe_turn_rad;
            if !(moved || turned || !self.last_supported) {
                return false;
            }
        }
        self.last_key = Some(*sensor);
        self.keyframes += 1;
        let (mut valid, mut supported) = (0usize, 0usize);
        let a = self.config.cell_m;
        for (k, &r) in ranges.iter().enumerate() {
            let r = f64::from(r);
            if !(r.is_finite() && r > 0.0 && r <= self.config.max_range_m) {
                continue;
            }
            valid += 1;
            let is_static = static_beams
                .get(k / 64)
                .is_some_and(|w| (w >> (k % 64)) & 1 == 1);
            if !is_static {
                continue;
            }
            supported += 1;
            let (s, c) = (angle_min + k as f64 * angle_increment).sin_cos();
            let p = sensor.transform_point(&Vector2::new(r * c, r * s));
            let key = ((p.x / a).floor() as i64, (p.y / a).floor() as i64);
            let e = self.cells.entry(key).or_insert((0.0, 0.0, 0));
            e.0 += p.x;
            e.1 += p.y;
            e.2 += 1;
        }
        self.last_supported = 2 * supported >= valid;
        true
    }

    /// The cloud: the mean point of every cell with at least
    /// [`MapCloudConfig::min_hits`] end points, in W (m), in the cells' key order
    /// (deterministic: the same scans give the same bits).
    pub fn cloud(&self) -> Vec<Vector2<f64>> {
        self.cells
            .values()
            .filter(|c| c.2 >= self.config.min_hits)
            .map(|&(x, y, n)| Vector2::new(x / f64::from(n), y / f64::from(n)))
            .collect()
    }
}
