//! Dynamic objects: people walking along polylines, seen by a scanner at leg height as two
//! circles (the legs) swinging back and forth along the walking direction.

use fsg_core::ConfigError;
use nalgebra::Vector2;

/// A person walking back and forth along a path.
#[derive(Debug, Clone, PartialEq)]
pub struct Person {
    /// The walked polyline (m, world frame), at least one point.
    pub path: Vec<Vector2<f64>>,
    /// Walking speed (m/s). Typical indoor walking: 0.8–1.4 m/s.
    pub speed_mps: f64,
    /// Time the person starts walking (s); before it, they stand at the first point.
    pub start_s: f64,
    /// Walk back along the path at the end (true), or stop there (false).
    pub ping_pong: bool,
    /// Radius of a leg at the scan height (m). Default 0.06 m.
    pub leg_radius_m: f64,
    /// Half the lateral distance between the legs' centres (m). Default 0.1 m.
    pub hip_half_width_m: f64,
    /// Distance walked in one gait cycle, two steps (m). Default 1.3 m.
    pub stride_m: f64,
    /// Amplitude of a leg's swing along the walking direction (m). Default 0.18 m.
    pub swing_m: f64,
}

impl Person {
    /// A person with typical leg geometry walking `path` at `speed_mps` (m/s) from `start_s` (s).
    pub fn walking(path: &[[f64; 2]], speed_mps: f64, start_s: f64, ping_pong: bool) -> Self {
        Person {
            path: path.iter().map(|p| Vector2::new(p[0], p[1])).collect(),
            speed_mps,
            start_s,
            ping_pong,
            leg_radius_m: 0.06,
            hip_half_width_m: 0.1,
            stride_m: 1.3,
            swing_m: 0.18,
        }
    }

    /// Checks the geometry and the speed.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.path.is_empty()
            || self
                .path
                .iter()
                .any(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(ConfigError::new(
                "people.path",
                "needs at least one finite point",
            ));
        }
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(ok(self.speed_mps) && self.start_s.is_finite()) {
            return Err(ConfigError::new(
                "people.speed_mps",
                "must be finite and ≥ 0",
            ));
        }
        if !(ok(self.leg_radius_m)
            && self.leg_radius_m > 0.0
            && ok(self.hip_half_width_m)
            && ok(self.swing_m))
        {
            return Err(ConfigError::new(
                "people.leg",
                "leg sizes must be finite, radius > 0",
            ));
        }
        if !(self.stride_m.is_finite() && self.stride_m > 0.0) {
            return Err(ConfigError::new(
                "people.stride_m",
                "must be finite and > 0",
            ));
        }
        Ok(())
    }

    fn length(&self) -> f64 {
        self.path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
    }

    /// Position (m), unit walking direction and distance walked at time `t` (s).
    pub fn position_at(&self, t: f64) -> (Vector2<f64>, Vector2<f64>, f64) {
        let len = self.length();
        let walked = (t - self.start_s).max(0.0) * self.speed_mps;
        let first_dir = if self.path.len() > 1 {
            (self.path[1] - self.path[0])
                .try_normalize(1e-12)
                .unwrap_or(Vector2::x())
        } else {
            Vector2::x()
        };
        if len < 1e-9 {
            return (self.path[0], first_dir, 0.0);
        }
        let (along, backwards) = if self.ping_pong {
            let m = walked % (2.0 * len);
            if m <= len {
                (m, false)
            } else {
                (2.0 * len - m, true)
            }
        } else {
            (walked.min(len), false)
        };
        let mut rest = along;
        for w in self.path.windows(2) {
            let e = w[1] - w[0];
            let l = e.norm();
            if rest <= l || l < 1e-12 {
                let d = if l > 1e-12 { e / l } else { first_dir };
                let d = if backwards { -d } else { d };
                return (w[0] + e * (rest / l.max(1e-12)).min(1.0), d, walked);
            }
            rest -= l;
        }
        let n = self.path.len();
        let d = (self.path[n - 1] - self.path[n - 2]).normalize();
        (self.path[n - 1], if backwards { -d } else { d }, walked)
    }

    /// The centres of the two legs at time `t` (s) (m, world frame). Standing people keep their
    /// legs side by side.
    pub fn legs_at(&self, t: f64) -> [Vector2<f64>; 2] {
        let (c, d, walked) = self.position_at(t);
        let moving =
            t > self.start_s && self.speed_mps > 0.0 && (self.ping_pong || walked < self.length());
        let n = Vector2::new(-d.y, d.x);
        let swing = if moving {
            self.swing_m * (std::f64::consts::TAU * walked / self.stride_m).sin()
        } else {
            0.0
        };
        [
            c + n * self.hip_half_width_m + d * swing,
            c - n * self.hip_half_width_m - d * swing,
        ]
    }
}

/// Distance along the ray `o + t d` (`d` unit) to the circle of centre `c` and radius `r`, if
/// the ray enters it at `t > 1e-9`.
#[inline]
pub fn ray_circle(o: &Vector2<f64>, d: &Vector2<f64>, c: &Vector2<f64>, r: f64) -> Option<f64> {
    let m = o - c;
    let b = d.dot(&m);
    let cc = m.norm_squared() - r * r;
    if cc <= 0.0 {
        return None; // the sensor is inside the leg: ignore it
    }
    let disc = b * b - cc;
    if disc < 0.0 {
        return None;
    }
    let t = -b - disc.sqrt();
    (t > 1e-9).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn people_walk_and_turn_back() {
        let p = Person::walking(&[[0.0, 0.0], [4.0, 0.0]], 1.0, 1.0, true);
        assert_eq!(p.position_at(0.5).0, Vector2::new(0.0, 0.0));
        assert!((p.position_at(3.0).0 - Vector2::new(2.0, 0.0)).norm() < 1e-12);
        let (c, d, _) = p.position_at(7.0);
        assert!((c - Vector2::new(2.0, 0.0)).norm() < 1e-12 && d.x < 0.0);
        let legs = p.legs_at(3.2);
        assert!(((legs[0] + legs[1]) / 2.0 - p.position_at(3.2).0).norm() < 1e-12);
        assert!((legs[0].y - legs[1].y - 0.2).abs() < 1e-12);
    }

    #[test]
    fn ray_enters_the_circle_at_its_near_side() {
        let o = Vector2::new(0.0, 0.0);
        let t = ray_circle(&o, &Vector2::x(), &Vector2::new(3.0, 0.0), 0.1).unwrap();
        assert!((t - 2.9).abs() < 1e-12);
        assert!(ray_circle(&o, &Vector2::y(), &Vector2::new(3.0, 0.0), 0.1).is_none());
        assert!(ray_circle(&o, &-Vector2::x(), &Vector2::new(3.0, 0.0), 0.1).is_none());
    }
}
