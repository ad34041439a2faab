//! Simulated local-map clouds for the loop-closure tests: LMS 200 scans ray-cast in an fsg-sim
//! world (σ_r of eq. (3) on the range, σ_φ of eq. (4) on the beam direction, 8.18 m range, 361
//! beams over 180°) from a few robot poses, their points expressed in the frame of the local
//! map's base (the first pose), as a local map of hierarchical SLAM holds them.

#![allow(dead_code)]

use fsg_core::geometry::wrap_angle;
use fsg_core::{Pose2, SensorConfig, SensorModel};
use fsg_sim::World;
use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;

/// Beams of a scan (180° at 0.5°).
pub const BEAMS: usize = 361;

/// The sensor mount x_RS of the simulator's default scenario (m, rad).
pub fn mount() -> Pose2 {
    Pose2::new(0.15, 0.0, 0.0)
}

/// The default LMS 200 model.
pub fn model() -> SensorModel {
    SensorModel::new(SensorConfig::default()).unwrap()
}

/// Points of one noisy scan from robot pose `x_wr` (world frame), appended to `out` in the frame
/// `base` (world pose of the local map's base) via the *estimated* robot pose `x_wr_est` (the
/// local map's own, slightly wrong, idea of where the scan was taken).
pub fn scan_into<R: Rng>(
    world: &World,
    model: &SensorModel,
    x_wr: &Pose2,
    x_wr_est: &Pose2,
    base: &Pose2,
    rng: &mut R,
    out: &mut Vec<Vector2<f64>>,
) {
    let sensor = x_wr.compose(&mount());
    let sensor_est = base.between(x_wr_est).compose(&mount());
    let o = sensor.translation();
    let step = std::f64::consts::PI / (BEAMS - 1) as f64;
    let max = model.config().range_mode.max_range_m();
    for i in 0..BEAMS {
        let nominal = -std::f64::consts::FRAC_PI_2 + i as f64 * step;
        let dphi: f64 = rng.sample::<f64, _>(StandardNormal) * model.sigma_phi_rad();
        let a = sensor.phi + nominal + dphi;
        let d = Vector2::new(a.cos(), a.sin());
        if let Some((t, _)) = world.cast(&o, &d) {
            if t < max && t > 0.1 {
                let n: f64 = rng.sample(StandardNormal);
                let r = t + n * model.sigma_r_m(t);
                let p = Vector2::new(r * nominal.cos(), r * nominal.sin());
                out.push(sensor_est.transform_point(&p));
            }
        }
    }
}

/// A local map: scans from `poses` (world frame; the first is the base), with every pose but the
/// base perturbed by N(0, diag(σ_xy², σ_xy², σ_φ²)) in the map (the local map's estimation
/// error; zero for rigid clouds). Returns the base (world frame) and the points (base frame).
pub fn local_map<R: Rng>(
    world: &World,
    poses: &[Pose2],
    pose_sigma_xy: f64,
    pose_sigma_phi: f64,
    rng: &mut R,
) -> (Pose2, Vec<Vector2<f64>>) {
    let model = model();
    let base = poses[0];
    let mut out = Vec::with_capacity(poses.len() * BEAMS);
    for (k, x) in poses.iter().enumerate() {
        let est = if k == 0 {
            *x
        } else {
            let e = |s: f64, rng: &mut R| rng.sample::<f64, _>(StandardNormal) * s;
            let ex = e(pose_sigma_xy, rng);
            let ey = e(pose_sigma_xy, rng);
            let ep = e(pose_sigma_phi, rng);
            Pose2::new(x.x + ex, x.y + ey, x.phi + ep)
        };
        scan_into(world, &model, x, &est, &base, rng, &mut out);
    }
    (base, out)
}

/// Poses along a straight run from `(x0, y0)` to `(x1, y1)` with heading `phi` (rad): `n` poses,
/// each with a small heading wiggle `wiggle` (rad) alternating in sign, as a robot drives.
pub fn run(x0: f64, y0: f64, x1: f64, y1: f64, phi: f64, n: usize, wiggle: f64) -> Vec<Pose2> {
    (0..n)
        .map(|k| {
            let s = if n > 1 {
                k as f64 / (n - 1) as f64
            } else {
                0.0
            };
            let w = if k % 2 == 0 { wiggle } else { -wiggle };
            Pose2::new(x0 + s * (x1 - x0), y0 + s * (y1 - y0), phi + w)
        })
        .collect()
}

/// A guess of `truth` off by a translation of uniform direction and magnitude up to `dxy` (m)
/// and a rotation uniform in ±`dphi` (rad), in the reference frame.
pub fn perturb<R: Rng>(truth: &Pose2, dxy: f64, dphi: f64, rng: &mut R) -> Pose2 {
    let a: f64 = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
    let m: f64 = rng.gen_range(0.0..dxy);
    let p: f64 = rng.gen_range(-dphi..dphi);
    Pose2::new(truth.x + m * a.cos(), truth.y + m * a.sin(), truth.phi + p)
}

/// The differential error `d` with `truth = est ⊕ d` (query frame), angle wrapped.
pub fn differential_error(est: &Pose2, truth: &Pose2) -> Vector3<f64> {
    let d = est.between(truth);
    Vector3::new(d.x, d.y, wrap_angle(d.phi))
}
