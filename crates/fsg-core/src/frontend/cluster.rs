//! RANGECLUSTERING, the paper's grouping of an ordered scan into objects (`docs/algorithms.md`
//! §5.1). Point i+1 joins the group of point i when
//! `r_i k_min − 3σ_r < r_{i+1} < r_i k_max + 3σ_r`, with
//! `k_min = cos(φ_i,max + Δφ)/cos φ_i,max`, `k_max = cos(φ_i,max − Δφ)/cos φ_i,max`:
//! on one straight surface seen at an incidence of at most φ_i,max the next range must lie
//! in that band. Groups with fewer than `min_points` points are dropped as outliers.
//!
//! Decisions on the points the paper leaves open (§5.1, §14 item 6):
//! * σ_r is evaluated at r_i (the bound is known before r_{i+1} is read), eq. (3).
//! * **Gaps.** The input is the ordered list of retained beams (valid, and in cells of high
//!   support when the FSG filter is on). When retained neighbours i and j are not adjacent
//!   beams, the band is computed with `Δφ_eff = (j − i)·Δφ` as long as at most `max_skipped`
//!   beams lie between them (a rejected mixed pixel or one missing reading must not cut a
//!   wall in two); a wider gap always starts a new group. A wide gap is an occlusion (a person
//!   in front of a wall) or a run of unsupported readings; bridging it would make segments whose
//!   extent is not supported by points (§6.1, g_max), and joining collinear pieces across an
//!   occlusion is the map's job.
//! * The first and last beams are never neighbours (field of view ≤ 180°).

use crate::ConfigError;

/// Configuration of RANGECLUSTERING.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct ClusterConfig {
    /// Largest incidence angle of a valid reading, φ_i,max (deg). Default 70°, the paper's value
    /// for the LMS 200 (§2.1, §5.1).
    pub phi_i_max_deg: f64,
    /// Width of the range band in σ_r (dimensionless). Default 3, the paper's 3σ_r.
    pub sigma_band: f64,
    /// Smallest group kept (points). Default 5: the paper gives no value; 5–10 is common in the
    /// literature and 5 points still span 17 cm on a wall at 4 m and 0.5°.
    pub min_points: usize,
    /// Largest number of removed beams between two retained neighbours that the band bridges,
    /// with `Δφ_eff = (j − i)Δφ` (beams). Default 2 (see the module docs).
    pub max_skipped: usize,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        ClusterConfig {
            phi_i_max_deg: 70.0,
            sigma_band: 3.0,
            min_points: 5,
            max_skipped: 2,
        }
    }
}

impl ClusterConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.phi_i_max_deg.is_finite()
            && self.phi_i_max_deg > 0.0
            && self.phi_i_max_deg < 90.0)
        {
            return Err(ConfigError::new(
                "cluster.phi_i_max_deg",
                "must be in (0, 90)",
            ));
        }
        if !(self.sigma_band.is_finite() && self.sigma_band >= 0.0) {
            return Err(ConfigError::new(
                "cluster.sigma_band",
                "must be finite and ≥ 0",
            ));
        }
        if self.min_points < 2 {
            return Err(ConfigError::new("cluster.min_points", "must be ≥ 2"));
        }
        if self.max_skipped > 64 {
            return Err(ConfigError::new("cluster.max_skipped", "must be ≤ 64"));
        }
        Ok(())
    }
}

/// The range factors `(k_min, k_max)` of RANGECLUSTERING for an angular step `dphi` (rad) and
/// φ_i,max `phi_max` (rad), §5.1.
#[inline]
pub fn range_factors(phi_max: f64, dphi: f64) -> (f64, f64) {
    let c = phi_max.cos();
    ((phi_max + dphi).cos() / c, (phi_max - dphi).cos() / c)
}

/// One retained point of the ordered scan, as the clustering sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangePoint {
    /// Index of the beam in the scan.
    pub beam: u32,
    /// Corrected range r (m).
    pub range: f64,
    /// σ_r at this range (m), eq. (3).
    pub sigma_r: f64,
}

/// RANGECLUSTERING with its factors precomputed for each bridged gap.
#[derive(Debug, Clone)]
pub struct RangeClustering {
    config: ClusterConfig,
    step: f64,
    factors: Vec<(f64, f64)>,
}

impl RangeClustering {
    /// A clusterer for the configuration (the factors are set per scan by the angular step).
    pub fn new(config: ClusterConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(RangeClustering {
            config,
            step: f64::NAN,
            factors: Vec::with_capacity(config.max_skipped + 1),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ClusterConfig {
        &self.config
    }

    fn set_step(&mut self, step: f64) {
        if step == self.step {
            return;
        }
        self.step = step;
        self.factors.clear();
        let phi_max = self.config.phi_i_max_deg.to_radians();
        for g in 1..=self.config.max_skipped + 1 {
            self.factors.push(range_factors(phi_max, g as f64 * step));
        }
    }

    /// True when `b` may follow `a` on the same surface (the band of §5.1, with the gap rule).
    #[inline]
    pub fn same_group(&self, a: &RangePoint, b: &RangePoint) -> bool {
        let gap = b.beam.wrapping_sub(a.beam) as usize;
        if gap == 0 || gap > self.factors.len() {
            return false;
        }
        let (kmin, kmax) = self.factors[gap - 1];
        let band = self.config.sigma_band * a.sigma_r;
        b.range > a.range * kmin - band && b.range < a.range * kmax + band
    }

    /// Groups `points` (in beam order, angular step `step` rad) and writes the kept groups as
    /// half-open index ranges `[start, end)` into `points` to `groups` (cleared first). Groups
    /// smaller than `min_points` are dropped. Never grows `groups` beyond its capacity: when it is
    /// full the remaining groups are not reported and the number of them is returned.
    pub fn cluster(
        &mut self,
        points: &[RangePoint],
        step: f64,
        groups: &mut Vec<(u32, u32)>,
    ) -> usize {
        groups.clear();
        let step = step.abs();
        if points.is_empty() || !(step.is_finite() && step > 0.0) {
            return 0;
        }
        self.set_step(step);
        let mut dropped = 0;
        let mut start = 0usize;
        for i in 1..=points.len() {
            if i < points.len() && self.same_group(&points[i - 1], &points[i]) {
                continue;
            }
            if i - start >= self.config.min_points {
                if groups.len() < groups.capacity() {
                    groups.push((start as u32, i as u32));
                } else {
                    dropped += 1;
                }
            }
            start = i;
        }
        dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factors_match_the_table() {
        let p = 70f64.to_radians();
        for (d, kmin, kmax) in [
            (0.25, 0.98800, 1.01198),
            (0.5, 0.97599, 1.02394),
            (1.0, 0.95190, 1.04780),
        ] {
            let (a, b) = range_factors(p, f64::to_radians(d));
            assert!(
                (a - kmin).abs() < 1e-5 && (b - kmax).abs() < 1e-5,
                "{d}: {a} {b}"
            );
        }
    }

    #[test]
    fn factors_are_the_range_ratio_at_the_largest_incidence() {
        // Check 13 of §13: a wall at perpendicular distance d; beam i+1 hits at incidence φ_max.
        let (d, pm, dphi) = (2.0f64, 70f64.to_radians(), 0.5f64.to_radians());
        let r = |beta: f64| d / beta.cos();
        let (kmin, kmax) = range_factors(pm, dphi);
        // Incidence grows along the scan: beam i at φ_max − Δφ.
        assert!((r(pm) / r(pm - dphi) - kmax).abs() < 1e-12);
        // Incidence falls along the scan: beam i at φ_max + Δφ.
        assert!((r(pm) / r(pm + dphi) - kmin).abs() < 1e-12);
    }

    fn pts(ranges: &[f64]) -> Vec<RangePoint> {
        ranges
            .iter()
            .enumerate()
            .map(|(i, &r)| RangePoint {
                beam: i as u32,
                range: r,
                sigma_r: 0.005,
            })
            .collect()
    }

    #[test]
    fn band_edges_and_gap_rule() {
        let mut c = RangeClustering::new(ClusterConfig::default()).unwrap();
        let step = 0.5f64.to_radians();
        let (_, kmax) = range_factors(70f64.to_radians(), step);
        let mut groups = Vec::with_capacity(8);
        let inside = 2.0 * kmax + 3.0 * 0.005 - 1e-6;
        let outside = 2.0 * kmax + 3.0 * 0.005 + 1e-6;
        c.cluster(
            &pts(&[2.0, inside, inside, inside, inside, inside]),
            step,
            &mut groups,
        );
        assert_eq!(groups, vec![(0, 6)]);
        let mut v = pts(&[2.0; 10]);
        v[5].range = outside;
        for p in v.iter_mut().skip(6) {
            p.range = outside;
        }
        c.cluster(&v, step, &mut groups);
        assert_eq!(groups, vec![(0, 5), (5, 10)]);
        // Two skipped beams are bridged with Δφ_eff; three are not.
        let mut v = pts(&[3.0; 12]);
        for (k, p) in v.iter_mut().enumerate() {
            if k >= 6 {
                p.beam += 2;
            }
        }
        c.cluster(&v, step, &mut groups);
        assert_eq!(groups, vec![(0, 12)]);
        for p in v.iter_mut().skip(6) {
            p.beam += 1;
        }
        c.cluster(&v, step, &mut groups);
        assert_eq!(groups, vec![(0, 6), (6, 12)]);
        // Small groups are dropped; a full output reports the rest as dropped.
        let v = pts(&[1.0, 1.0, 5.0, 5.0, 5.0, 5.0, 5.0, 2.0, 2.0, 2.0, 2.0, 2.0]);
        c.cluster(&v, step, &mut groups);
        assert_eq!(groups, vec![(2, 7), (7, 12)]);
        let mut small = Vec::with_capacity(1);
        assert_eq!(c.cluster(&v, step, &mut small), 1);
        assert_eq!(small, vec![(2, 7)]);
    }

    #[test]
    fn bad_config_is_rejected() {
        for bad in [
            ClusterConfig {
                phi_i_max_deg: 90.0,
                ..Default::default()
            },
            ClusterConfig {
                sigma_band: f64::NAN,
                ..Default::default()
            },
            ClusterConfig {
                min_points: 1,
                ..Default::default()
            },
        ] {
            assert!(RangeClustering::new(bad).is_err());
        }
    }
}
