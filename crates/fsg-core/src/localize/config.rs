//! The configuration of the localizer and of the map cloud it matches against.

use crate::matching::correlative::LoopMatcherConfig;
use crate::ConfigError;

/// Parameters of the [`super::Localizer`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct LocalizerConfig {
    /// The scan-to-map matcher: likelihood field, branch and bound and Gauss–Newton refinement
    /// (`matching::correlative`). Its `extent_m`, `search_xy_m`, `search_phi_rad`,
    /// `max_reference_points` and `max_query_points` are replaced at construction by the map's
    /// size, the whole map, ±π, the map's points and the sensor's beams. Default: the loop
    /// matcher's defaults (5 cm cells, σ 0.1 m, point-to-line refinement).
    pub matcher: LoopMatcherConfig,
    /// Half-width of the tracking search around the predicted pose, per axis (m). Default
    /// 0.3 m: several times the wheel odometry's error over one scan interval, even at the
    /// slowest scan rates of the logs (5 Hz at 1 m/s), and well below the spacing of doors.
    pub track_xy_m: f64,
    /// Half-width of the tracking search in heading (rad). Default 10°: the same reasoning in
    /// rotation (a turn of 90°/s between 5 Hz scans leaves a few degrees of odometry error).
    pub track_phi_rad: f64,
    /// Fewest inliers of a tracking match, as a fraction of the scan's points (the matcher's
    /// score, in [0, 1]). Default 0.8: on `office-loops` localized on another seed's map the
    /// right pose scores 0.978 at worst (1st percentile 0.987), while after a kidnap the same
    /// corridor 4 m away, matched within the tracking window, scores 0.5–0.66; below this the
    /// match is a failure.
    pub track_min_score: f64,
    /// Fewest inliers of a global (relocalization) match, as a fraction of the scan's points.
    /// Default 0.85: a whole-map search compares every place, so it needs the evidence of a
    /// loop closure (the loop matcher advises 0.9 for two local maps; one scan with people
    /// in front of it explains a little less of itself).
    pub relocalize_min_score: f64,
    /// Consecutive tracking matches that must follow a global match before it is believed
    /// (scans). Default 3: a look-alike place that explains one scan rarely explains the next
    /// ones, seen from further along the path; 3 scans are 0.1–0.6 s.
    pub confirm_scans: u32,
    /// Time the tracking may fail in a row before the robot counts as lost (s of scan time).
    /// Default 0.5 s: a person standing in front of the scanner or a stretch of unmapped
    /// space is coasted through on the odometry; a kidnapped robot fails every match and is
    /// declared lost within this time.
    pub lost_after_s: f64,
    /// Smallest time between two global searches while lost (s of scan time). Default 0.2 s:
    /// a whole-map search costs 10–100 times a tracking match; five tries a second find the
    /// pose well within a second once the scans show enough of the map.
    pub search_every_s: f64,
    /// Beams longer than this are not matched (m). Default 15 m: the map cloud's range limit
    /// (a heading error of 0.1° moves a point 2.6 cm there).
    pub max_range_m: f64,
    /// Free-space veto: a scan point that lands where the localizer's own support grid (the
    /// FSG of the pipeline, built from the localized scans) holds `μ_E` at least this is left
    /// out of the match (dimensionless, in (0, 1]; above 1 turns it off). Default 0.5, the
    /// pipeline's `free_space_veto`: space seen empty many times is crossed by people, not by
    /// walls.
    pub free_space_veto: f64,
    /// Margin around the map's bounding box in the matcher's field (m). Default 2 m: scan
    /// points beyond the mapped walls (through a door left open while mapping) still land in
    /// the field.
    pub map_margin_m: f64,
}

impl Default for LocalizerConfig {
    fn default() -> Self {
        LocalizerConfig {
            matcher: LoopMatcherConfig::default(),
            track_xy_m: 0.3,
            track_phi_rad: 10f64.to_radians(),
            track_min_score: 0.8,
            relocalize_min_score: 0.85,
            confirm_scans: 3,
            lost_after_s: 0.5,
            search_every_s: 0.2,
            max_range_m: 15.0,
            free_space_veto: 0.5,
            map_margin_m: 2.0,
        }
    }
}

impl LocalizerConfig {
    /// Checks every parameter's domain (the matcher's at construction, once its size is set).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        let unit = |v: f64| (0.0..=1.0).contains(&v);
        if !pos(self.track_xy_m) {
            return Err(ConfigError::new(
                "localize.track_xy_m",
                "must be finite and > 0",
            ));
        }
        if !(self.track_phi_rad >= 0.0 && self.track_phi_rad <= std::f64::consts::PI) {
            return Err(ConfigError::new(
                "localize.track_phi_rad",
                "must be in [0, pi]",
            ));
        }
        if !unit(self.track_min_score) {
            return Err(ConfigError::new(
                "localize.track_min_score",
                "must be in [0, 1]",
            ));
        }
        if !unit(self.relocalize_min_score) {
            return Err(ConfigError::new(
                "localize.relocalize_min_score",
                "must be in [0, 1]",
            ));
        }
        if self.confirm_scans > 1000 {
            return Err(ConfigError::new(
                "localize.confirm_scans",
                "must be in 0..=1000",
            ));
        }
        if !nonneg(self.lost_after_s) {
            return Err(ConfigError::new(
                "localize.lost_after_s",
                "must be finite and >= 0",
            ));
        }
        if !nonneg(self.search_every_s) {
            return Err(ConfigError::new(
                "localize.search_every_s",
                "must be finite and >= 0",
            ));
        }
        if !pos(self.max_range_m) {
            return Err(ConfigError::new(
                "localize.max_range_m",
                "must be finite and > 0",
            ));
        }
        if !(self.free_space_veto.is_finite() && self.free_space_veto > 0.0) {
            return Err(ConfigError::new(
                "localize.free_space_veto",
                "must be finite and > 0",
            ));
        }
        if !nonneg(self.map_margin_m) {
            return Err(ConfigError::new(
                "localize.map_margin_m",
                "must be finite and >= 0",
            ));
        }
        Ok(())
    }
}

/// Parameters of the map cloud built at the end of a mapping run ([`super::MapCloudBuilder`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct MapCloudConfig {
    /// Cell of the thinning (m): every cell keeps the mean of the static end points that fall
    /// in it. Default 2.5 cm: half the matcher's cell, so the field sees every wall, and the
    /// mean keeps sub-centimetre positions across a wall (a cell's centre would be off by up
    /// to 1.25 cm).
    pub cell_m: f64,
    /// Beams longer than this are left out (m). Default 15 m, the consistency grid's limit.
    pub max_range_m: f64,
    /// Sensor travel between the scans used (m). Default 0.1 m: every wall seen from many
    /// places, not the same view many times while the robot waits.
    pub keyframe_travel_m: f64,
    /// Sensor turn between the scans used (rad). Default 5°: the same in rotation.
    pub keyframe_turn_rad: f64,
    /// Fewest end points in a cell for it to enter the cloud. Default 2: a single static
    /// return (a mixed pixel that the grid took) is not a wall (1 gave the Intel lab a denser
    /// but noisier cloud and more failed tracking matches).
    pub min_hits: u32,
}

impl Default for MapCloudConfig {
    fn default() -> Self {
        MapCloudConfig {
            cell_m: 0.025,
            max_range_m: 15.0,
            keyframe_travel_m: 0.1,
            keyframe_turn_rad: 5f64.to_radians(),
            min_hits: 2,
        }
    }
}

impl MapCloudConfig {
    /// Checks every parameter's domain.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if !(self.cell_m.is_finite() && self.cell_m >= 1e-3) {
            return Err(ConfigError::new("map_cloud.cell_m", "must be >= 1 mm"));
        }
        if !(self.max_range_m.is_finite() && self.max_range_m > 0.0) {
            return Err(ConfigError::new(
                "map_cloud.max_range_m",
                "must be finite and > 0",
            ));
        }
        if !nonneg(self.keyframe_travel_m) || !nonneg(self.keyframe_turn_rad) {
            return Err(ConfigError::new(
                "map_cloud.keyframe_travel_m",
                "keyframe travel and turn must be finite and >= 0",
            ));
        }
        if self.min_hits == 0 {
            return Err(ConfigError::new("map_cloud.min_hits", "must be >= 1"));
        }
        Ok(())
    }
}
