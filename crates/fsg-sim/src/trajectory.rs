//! The robot's true motion: a path of waypoints driven stop-turn-go, as a differential-drive
//! robot under a waypoint controller does (turn in place towards the next waypoint, then drive
//! straight), each motion with a trapezoidal velocity profile. The pose and the cumulative wheel
//! motion are closed-form functions of time, so any beam's instant can be looked up exactly.

use fsg_core::geometry::wrap_angle;
use fsg_core::{ConfigError, Pose2};
use nalgebra::Vector2;

/// A robot path and the limits it is driven with.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// Start pose in the world (m, rad).
    pub start: Pose2,
    /// Waypoints visited in order (m, world frame).
    pub waypoints: Vec<Vector2<f64>>,
    /// Cruise speed (m/s). Default 0.5 m/s, a typical indoor speed of the paper's era.
    pub max_speed_mps: f64,
    /// Turn rate in place (rad/s). Default 45°/s.
    pub max_turn_rate_rad_s: f64,
    /// Linear acceleration and deceleration (m/s²). Default 0.5 m/s².
    pub accel_mps2: f64,
    /// Angular acceleration and deceleration (rad/s²). Default 1.5 rad/s².
    pub angular_accel_rad_s2: f64,
    /// Standing time before the first motion (s). Default 0.5 s (a few scans at rest).
    pub start_pause_s: f64,
    /// Standing time after the last waypoint (s). Default 0.5 s.
    pub end_pause_s: f64,
}

impl Default for Path {
    fn default() -> Self {
        Path {
            start: Pose2::IDENTITY,
            waypoints: Vec::new(),
            max_speed_mps: 0.5,
            max_turn_rate_rad_s: 45f64.to_radians(),
            accel_mps2: 0.5,
            angular_accel_rad_s2: 1.5,
            start_pause_s: 0.5,
            end_pause_s: 0.5,
        }
    }
}

impl Path {
    /// Checks the limits and the coordinates.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.max_speed_mps) {
            return Err(ConfigError::new(
                "path.max_speed_mps",
                "must be finite and > 0",
            ));
        }
        if !pos(self.max_turn_rate_rad_s) {
            return Err(ConfigError::new(
                "path.max_turn_rate_rad_s",
                "must be finite and > 0",
            ));
        }
        if !pos(self.accel_mps2) {
            return Err(ConfigError::new(
                "path.accel_mps2",
                "must be finite and > 0",
            ));
        }
        if !pos(self.angular_accel_rad_s2) {
            return Err(ConfigError::new(
                "path.angular_accel_rad_s2",
                "must be finite and > 0",
            ));
        }
        let pause_ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(pause_ok(self.start_pause_s) && pause_ok(self.end_pause_s)) {
            return Err(ConfigError::new("path.pause", "must be finite and ≥ 0"));
        }
        if !self.start.is_finite()
            || self
                .waypoints
                .iter()
                .any(|w| !(w.x.is_finite() && w.y.is_finite()))
        {
            return Err(ConfigError::new("path.waypoints", "must be finite"));
        }
        Ok(())
    }

    /// Length of the driven path (m).
    pub fn length(&self) -> f64 {
        let mut p = self.start.translation();
        let mut l = 0.0;
        for w in &self.waypoints {
            l += (w - p).norm();
            p = *w;
        }
        l
    }
}

/// A trapezoidal profile covering `dist` (≥ 0) with peak rate `vmax` and acceleration `acc`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Profile {
    dist: f64,
    vpeak: f64,
    acc: f64,
    t_acc: f64,
    t_flat: f64,
}

impl Profile {
    fn new(dist: f64, vmax: f64, acc: f64) -> Self {
        if dist <= vmax * vmax / acc {
            let t_acc = (dist / acc).sqrt();
            Profile {
                dist,
                vpeak: acc * t_acc,
                acc,
                t_acc,
                t_flat: 0.0,
            }
        } else {
            let t_acc = vmax / acc;
            Profile {
                dist,
                vpeak: vmax,
                acc,
                t_acc,
                t_flat: (dist - vmax * t_acc) / vmax,
            }
        }
    }

    fn duration(&self) -> f64 {
        2.0 * self.t_acc + self.t_flat
    }

    /// Distance covered after `tau` (s).
    fn progress(&self, tau: f64) -> f64 {
        let tau = tau.clamp(0.0, self.duration());
        let d_acc = 0.5 * self.acc * self.t_acc * self.t_acc;
        if tau <= self.t_acc {
            0.5 * self.acc * tau * tau
        } else if tau <= self.t_acc + self.t_flat {
            d_acc + self.vpeak * (tau - self.t_acc)
        } else {
            let r = self.duration() - tau;
            self.dist - 0.5 * self.acc * r * r
        }
    }

    /// Rate at `tau` (s).
    fn rate(&self, tau: f64) -> f64 {
        if tau <= 0.0 || tau >= self.duration() {
            0.0
        } else if tau <= self.t_acc {
            self.acc * tau
        } else if tau <= self.t_acc + self.t_flat {
            self.vpeak
        } else {
            self.acc * (self.duration() - tau)
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Wait,
    /// Turn in place in direction `sign`.
    Turn {
        sign: f64,
    },
    /// Drive straight forward.
    Drive,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Motion {
    t0: f64,
    duration: f64,
    start: Pose2,
    kind: Kind,
    profile: Profile,
    s0: f64,
    th0: f64,
}

/// The state of the robot at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// True pose (m, rad).
    pub pose: Pose2,
    /// Cumulative distance driven since the start (m).
    pub distance: f64,
    /// Cumulative signed rotation since the start, not wrapped (rad).
    pub rotation: f64,
    /// Forward speed (m/s).
    pub speed: f64,
    /// Turn rate (rad/s).
    pub turn_rate: f64,
}

/// The motion of a [`Path`], as a time-indexed sequence of waits, turns and straight drives.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    motions: Vec<Motion>,
    duration: f64,
}

impl Trajectory {
    /// Plans the motions of `path` (which should be validated).
    pub fn new(path: &Path) -> Self {
        let mut motions = Vec::with_capacity(2 * path.waypoints.len() + 2);
        let mut t = 0.0;
        let mut pose = path.start;
        let (mut s, mut th) = (0.0, 0.0);
        let mut push = |kind: Kind,
                        profile: Profile,
                        duration: f64,
                        pose: Pose2,
                        t: &mut f64,
                        s: f64,
                        th: f64| {
            motions.push(Motion {
                t0: *t,
                duration,
                start: pose,
                kind,
                profile,
                s0: s,
                th0: th,
            });
            *t += duration;
        };
        let still = Profile::new(0.0, 1.0, 1.0);
        push(Kind::Wait, still, path.start_pause_s, pose, &mut t, s, th);
        for w in &path.waypoints {
            let d = w - pose.translation();
            let dist = d.norm();
            if dist < 1e-9 {
                continue;
            }
            let turn = wrap_angle(d.y.atan2(d.x) - pose.phi);
            if turn.abs() > 1e-9 {
                let p = Profile::new(
                    turn.abs(),
                    path.max_turn_rate_rad_s,
                    path.angular_accel_rad_s2,
                );
                let sign = turn.signum();
                push(Kind::Turn { sign }, p, p.duration(), pose, &mut t, s, th);
                th += turn;
                pose = Pose2::new(pose.x, pose.y, pose.phi + turn);
            }
            let p = Profile::new(dist, path.max_speed_mps, path.accel_mps2);
            push(Kind::Drive, p, p.duration(), pose, &mut t, s, th);
            s += dist;
            pose = Pose2::new(w.x, w.y, pose.phi);
        }
        push(Kind::Wait, still, path.end_pause_s, pose, &mut t, s, th);
        Trajectory {
            motions,
            duration: t,
        }
    }

    /// Total duration (s), from t = 0.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The state at time `t` (s); clamped to [0, duration].
    pub fn state_at(&self, t: f64) -> State {
        let t = t.clamp(0.0, self.duration);
        let k = self
            .motions
            .partition_point(|m| m.t0 <= t)
            .saturating_sub(1);
        let m = &self.motions[k];
        let tau = t - m.t0;
        match m.kind {
            Kind::Wait => State {
                pose: m.start,
                distance: m.s0,
                rotation: m.th0,
                speed: 0.0,
                turn_rate: 0.0,
            },
            Kind::Turn { sign } => {
                let a = sign * m.profile.progress(tau);
                State {
                    pose: Pose2::new(m.start.x, m.start.y, m.start.phi + a),
                    distance: m.s0,
                    rotation: m.th0 + a,
                    speed: 0.0,
                    turn_rate: sign * m.profile.rate(tau),
                }
            }
            Kind::Drive => {
                let d = m.profile.progress(tau);
                let (sn, cs) = m.start.phi.sin_cos();
                State {
                    pose: Pose2 {
                        x: m.start.x + d * cs,
                        y: m.start.y + d * sn,
                        phi: m.start.phi,
                    },
                    distance: m.s0 + d,
                    rotation: m.th0,
                    speed: m.profile.rate(tau),
                    turn_rate: 0.0,
                }
            }
        }
    }

    /// The true pose at time `t` (s).
    pub fn pose_at(&self, t: f64) -> Pose2 {
        self.state_at(t).pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_path_is_followed_within_the_limits() {
        let path = Path {
            waypoints: vec![
                Vector2::new(3.0, 0.0),
                Vector2::new(3.0, 2.0),
                Vector2::new(0.0, 0.0),
            ],
            ..Path::default()
        };
        let tr = Trajectory::new(&path);
        let end = tr.state_at(tr.duration());
        assert!(end.pose.translation().norm() < 1e-9);
        assert!((end.distance - path.length()).abs() < 1e-9);
        let dt = 1e-3;
        let mut prev = tr.state_at(0.0);
        let mut t = dt;
        while t < tr.duration() {
            let s = tr.state_at(t);
            let v = (s.pose.translation() - prev.pose.translation()).norm() / dt;
            let w = wrap_angle(s.pose.phi - prev.pose.phi).abs() / dt;
            assert!(v <= path.max_speed_mps + 1e-6, "v {v} at {t}");
            assert!(w <= path.max_turn_rate_rad_s + 1e-6, "ω {w} at {t}");
            assert!((s.distance - prev.distance - v * dt).abs() < 1e-9);
            prev = s;
            t += dt;
        }
    }
}
