//! A small world of walls with exact ground truth for the EKF tests: a 12 m × 8 m room whose
//! walls have doorways (collinear pieces, which exercise the overlap test), a robot driving an
//! ellipse, segment observations drawn from their own covariance and odometry drawn from `Q_d`.
#![allow(dead_code)]

use fsg_core::{Pose2, Segment};
use nalgebra::{Matrix2, Matrix3, Vector2};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// A true wall from `a` to `b`, free space on the left of a→b (m).
#[derive(Clone, Copy, Debug)]
pub struct Wall {
    pub a: Vector2<f64>,
    pub b: Vector2<f64>,
}

impl Wall {
    pub fn frame(&self) -> Pose2 {
        let d = self.b - self.a;
        Pose2::new(self.a.x, self.a.y, d.y.atan2(d.x))
    }
}

pub fn room() -> Vec<Wall> {
    let w = |ax: f64, ay: f64, bx: f64, by: f64| Wall {
        a: Vector2::new(ax, ay),
        b: Vector2::new(bx, by),
    };
    // Counter-clockwise, so the interior is on the left of every wall.
    vec![
        w(-6.0, -4.0, -2.0, -4.0),
        w(-1.0, -4.0, 3.0, -4.0),
        w(4.0, -4.0, 6.0, -4.0),
        w(6.0, -4.0, 6.0, 0.5),
        w(6.0, 1.5, 6.0, 4.0),
        w(6.0, 4.0, 1.0, 4.0),
        w(0.0, 4.0, -6.0, 4.0),
        w(-6.0, 4.0, -6.0, -1.0),
        w(-6.0, -2.0, -6.0, -4.0),
    ]
}

/// True pose at step k of a run with `per_loop` steps per loop of the ellipse.
pub fn true_pose(k: usize, per_loop: usize) -> Pose2 {
    let t = 2.0 * std::f64::consts::PI * k as f64 / per_loop as f64;
    let (ax, ay) = (3.5, 2.0);
    let (x, y) = (ax * t.cos(), ay * t.sin());
    let (dx, dy) = (-ax * t.sin(), ay * t.cos());
    Pose2::new(x, y, dy.atan2(dx))
}

/// Odometry noise `Q_d` (diagonal, SPmodel differential) for a true increment `u`.
pub fn odometry_covariance(u: &Pose2) -> Matrix3<f64> {
    let ds = u.translation().norm();
    let sx = 0.005 + 0.04 * ds;
    let sy = 0.003 + 0.02 * ds;
    let sp = 0.002 + 0.01 * ds + 0.03 * u.phi.abs();
    Matrix3::from_diagonal(&nalgebra::Vector3::new(sx * sx, sy * sy, sp * sp))
}

pub fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// Noisy displacement `û = u ⊕ ⊖d`, `d ~ N(0, q)` (q diagonal), so that `u = û ⊕ d`.
pub fn noisy_odometry(u: &Pose2, q: &Matrix3<f64>, rng: &mut ChaCha8Rng) -> Pose2 {
    let d = Pose2::new(
        q[(0, 0)].sqrt() * gauss(rng),
        q[(1, 1)].sqrt() * gauss(rng),
        q[(2, 2)].sqrt() * gauss(rng),
    );
    u.compose(&d.inverse())
}

/// Clips the parameter interval [t0, t1] of p(t) = a + t (b − a) to the disc |p − c| ≤ r and to
/// the half-plane n·(p − c) ≥ 0.
fn clip(w: &Wall, c: &Vector2<f64>, r: f64, n: &Vector2<f64>) -> Option<(f64, f64)> {
    let d = w.b - w.a;
    let f = w.a - c;
    let (qa, qb, qc) = (d.dot(&d), 2.0 * f.dot(&d), f.dot(&f) - r * r);
    let disc = qb * qb - 4.0 * qa * qc;
    if disc <= 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let (mut t0, mut t1) = (
        ((-qb - sq) / (2.0 * qa)).max(0.0),
        ((-qb + sq) / (2.0 * qa)).min(1.0),
    );
    // n·(a − c) + t n·d ≥ 0
    let (k0, k1) = (n.dot(&f), n.dot(&d));
    if k1.abs() < 1e-12 {
        if k0 < 0.0 {
            return None;
        }
    } else if k1 > 0.0 {
        t0 = t0.max(-k0 / k1);
    } else {
        t1 = t1.min(-k0 / k1);
    }
    (t1 > t0).then_some((t0, t1))
}

/// Observations from the true pose `x` (robot frame), appended to `out` (cleared first).
/// Range 8 m, front half-plane (a 180° scanner), visible length ≥ 0.5 m.
pub fn observe(walls: &[Wall], x: &Pose2, rng: &mut ChaCha8Rng, out: &mut Vec<Segment>) {
    out.clear();
    let c = x.translation();
    let n = Vector2::new(x.phi.cos(), x.phi.sin());
    for w in walls {
        let frame = w.frame();
        if frame.inverse_transform_point(&c).y <= 0.2 {
            continue; // seen from behind, or grazing
        }
        let Some((t0, t1)) = clip(w, &c, 8.0, &n) else {
            continue;
        };
        let len = (w.b - w.a).norm() * (t1 - t0);
        if len < 0.5 {
            continue;
        }
        let mid = w.a + (w.b - w.a) * (0.5 * (t0 + t1));
        let dist = (mid - c).norm();
        let sy = 0.01 + 0.003 * dist;
        let sphi = (0.03 / len).max(0.002);
        let truth = x.inverse().compose(&Pose2::new(mid.x, mid.y, frame.phi));
        let p = Pose2::new(0.0, sy * gauss(rng), sphi * gauss(rng));
        let est = truth.compose(&p.inverse());
        out.push(Segment {
            location: est,
            covariance: Matrix2::new(sy * sy, 0.0, 0.0, sphi * sphi),
            s_min: -0.5 * len,
            s_max: 0.5 * len,
            points: 50,
            first_beam: 0,
            last_beam: 49,
        });
    }
}
