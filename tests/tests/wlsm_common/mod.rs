//! Synthetic scans for the WLSM tests: a few walls ray-cast with the LMS 200 noise model of
//! `SensorModel` (σ_r of eq. (3) on the range, σ_φ of eq. (4) on the beam direction, and the
//! eq. (1) bias put in so that the model's correction takes it out again).

#![allow(dead_code)]

use fsg_core::geometry::wrap_angle;
use fsg_core::{Pose2, Scan, SensorModel};
use nalgebra::{Matrix3, Vector2, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;

/// Walls as segments (m).
pub struct World {
    pub walls: Vec<(Vector2<f64>, Vector2<f64>)>,
}

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

impl World {
    fn polygon(&mut self, pts: &[(f64, f64)]) {
        for i in 0..pts.len() {
            let a = pts[i];
            let b = pts[(i + 1) % pts.len()];
            self.walls.push((v(a.0, a.1), v(b.0, b.1)));
        }
    }

    /// §8.8's calibration room: 8 × 6 m, a 0.4 m pillar and an oblique wall across a corner.
    pub fn calibration_room() -> World {
        let mut w = World { walls: Vec::new() };
        w.polygon(&[(0.0, 0.0), (8.0, 0.0), (8.0, 4.5), (6.5, 6.0), (0.0, 6.0)]);
        w.polygon(&[(5.0, 2.0), (5.4, 2.0), (5.4, 2.4), (5.0, 2.4)]);
        w
    }

    /// A different scene for the checks: an L-shaped office with two boxes and a short
    /// free-standing wall.
    pub fn office() -> World {
        let mut w = World { walls: Vec::new() };
        w.polygon(&[
            (0.0, 0.0),
            (7.0, 0.0),
            (7.0, 3.0),
            (4.0, 3.0),
            (4.0, 7.0),
            (0.0, 7.0),
        ]);
        w.polygon(&[(1.0, 5.0), (1.8, 5.0), (1.8, 5.5), (1.0, 5.5)]);
        w.polygon(&[(5.5, 1.0), (6.0, 1.3), (5.7, 1.8), (5.2, 1.5)]);
        w.walls.push((v(2.5, 1.5), v(2.5, 3.0)));
        w
    }

    /// A featureless corridor along x: two parallel walls `width` apart, `length` long, open at
    /// both ends (beyond the scanner's range).
    pub fn corridor(length: f64, width: f64) -> World {
        World {
            walls: vec![
                (
                    v(-length / 2.0, -width / 2.0),
                    v(length / 2.0, -width / 2.0),
                ),
                (v(-length / 2.0, width / 2.0), v(length / 2.0, width / 2.0)),
            ],
        }
    }

    /// Distance along the ray from `o` in direction `d` (unit) to the nearest wall.
    pub fn raycast(&self, o: &Vector2<f64>, d: &Vector2<f64>) -> Option<f64> {
        let mut best: Option<f64> = None;
        for (a, b) in &self.walls {
            let e = b - a;
            let den = d.x * (-e.y) - d.y * (-e.x);
            if den.abs() < 1e-12 {
                continue;
            }
            let w = a - o;
            // o + t d = a + u e
            let t = (w.x * (-e.y) - w.y * (-e.x)) / den;
            let u = (d.x * w.y - d.y * w.x) / den;
            if t > 1e-6 && (0.0..=1.0).contains(&u) && best.map_or(true, |bt| t < bt) {
                best = Some(t);
            }
        }
        best
    }
}

/// Number of beams of the LMS 200 default variant (180° at 0.5°).
pub const BEAMS: usize = 361;

/// Fills `scan` with a noisy 361-beam scan taken from robot pose `x_wr` with the sensor at
/// `mount`. Beams without a wall within 8.18 m get the no-return code.
pub fn scan_at<R: Rng>(
    world: &World,
    model: &SensorModel,
    x_wr: &Pose2,
    mount: &Pose2,
    rng: &mut R,
    scan: &mut Scan,
    stamp: f64,
) {
    let sensor = x_wr.compose(mount);
    let o = sensor.translation();
    let step = std::f64::consts::PI / (BEAMS - 1) as f64;
    let angle_min = -std::f64::consts::FRAC_PI_2;
    let max = model.config().range_mode.max_range_m();
    let mut ranges = [0.0f64; BEAMS];
    for (i, r) in ranges.iter_mut().enumerate() {
        let nominal = angle_min + i as f64 * step;
        let dphi: f64 = rng.sample::<f64, _>(StandardNormal) * model.sigma_phi_rad();
        let a = sensor.phi + nominal + dphi;
        let d = Vector2::new(a.cos(), a.sin());
        *r = match world.raycast(&o, &d) {
            Some(t) if t < max => {
                // The scanner reports r_m with r = r_m + Δr'(r_m): invert once (Δr' is smooth).
                let raw = t - model.bias_m(t);
                let raw = t - model.bias_m(raw);
                let n: f64 = rng.sample(StandardNormal);
                raw + n * model.sigma_r_m(raw)
            }
            _ => 8.191,
        };
    }
    scan.fill_from_ranges(model, mount, &ranges, angle_min, step, stamp)
        .unwrap();
}

/// Error of an estimate of `x_12` against the truth, additive (the convention of the WLSM
/// covariance), with the angle wrapped.
pub fn additive_error(est: &Pose2, truth: &Pose2) -> Vector3<f64> {
    Vector3::new(
        est.x - truth.x,
        est.y - truth.y,
        wrap_angle(est.phi - truth.phi),
    )
}

/// `eᵀ C⁻¹ e`.
pub fn nees(e: &Vector3<f64>, c: &Matrix3<f64>) -> f64 {
    let ci = c.try_inverse().expect("covariance is invertible");
    (e.transpose() * ci * e)[0]
}

/// Two-sided 95 % interval of the average NEES of `n` runs in `d` dimensions (§12).
pub fn nees_bounds(n: usize, d: u32) -> (f64, f64) {
    let k = n as u32 * d;
    (
        fsg_core::chi2::chi2_quantile(0.025, k) / n as f64,
        fsg_core::chi2::chi2_quantile(0.975, k) / n as f64,
    )
}
