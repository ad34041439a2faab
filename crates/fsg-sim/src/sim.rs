//! The simulator: LMS 200 scans at the real geometry and timing, with ground truth, and the
//! robot's wheel odometry.
//!
//! Timing: complete scan `n` starts at `t_n = n · R · 13.32 ms` (R mirror revolutions per scan:
//! 2 at 0.5°). Beam `i` at LMS angle `a_i` (0…180°, right to left) is measured in revolution
//! `k = i mod R` at `t_n + k · 13.32 ms + (a_i/360°) · 13.32 ms` (the 1° rasters offset by
//! `k · resolution`, `lms200-protocol.md` §7.2, §8.1). The robot moves between beams when
//! [`Scenario::motion_during_scan`] is set. A frame's `stamp` is the midpoint of its first and
//! last beam instants; `true_pose` and `odometry` are taken at the stamp.

use fsg_core::odometry::wheel::{integrate, WheelTravel};
use fsg_core::sensor::{sigma_r_mm, Variant, MIRROR_PERIOD_S};
use fsg_core::{ConfigError, Pose2, SensorModel};
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::people::ray_circle;
use crate::scenario::Scenario;
use crate::trajectory::{State, Trajectory};
use crate::world::{point_segment_distance, ray_segment};

/// Ground-truth label of one beam.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum BeamLabel {
    /// The beam hit wall `wall` (an index into [`crate::World::walls`]).
    Static {
        /// Id of the wall hit.
        wall: u32,
    },
    /// The beam hit person `object` (an index into [`Scenario::people`]).
    Dynamic {
        /// Index of the person hit.
        object: u32,
    },
    /// The beam straddled a depth discontinuity and returned a range between the two surfaces.
    MixedPixel,
    /// No range: nothing within the range mode's maximum (an error code word).
    #[default]
    NoReturn,
}

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// A wall, by id.
    Wall(u32),
    /// A person's leg, by person index.
    Person(u32),
}

/// A ray hit: distance and target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance from the ray's origin (m).
    pub range: f64,
    /// What was hit.
    pub target: Target,
}

/// One scan with its ground truth.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    /// Index of the delivered frame, from 0.
    pub index: u32,
    /// Time stamp (s): midpoint of the first and last beam instants of the scan.
    pub stamp: f64,
    /// Start time of the scan's first mirror revolution (s).
    pub scan_start: f64,
    /// LMS 200 value words in the scenario's range mode, in ascending bearing order; no return
    /// is `…FFFh` (no echo) or `…FF7h` (beyond the maximum range).
    pub words: Vec<u16>,
    /// The robot's true pose in the world at `stamp` (m, rad).
    pub true_pose: Pose2,
    /// The cumulative wheel-odometry pose at `stamp`, with the systematic and random errors
    /// (m, rad); the odometry frame is the world frame at t = 0 (it starts at the true start pose).
    pub odometry: Pose2,
    /// Ground-truth label of every beam.
    pub labels: Vec<BeamLabel>,
}

impl Frame {
    /// An empty frame with room for `beams` beams.
    pub fn with_capacity(beams: usize) -> Self {
        Frame {
            words: Vec::with_capacity(beams),
            labels: Vec::with_capacity(beams),
            ..Frame::default()
        }
    }
}

/// Time of beam `i` after the start of its scan (s), for variant `variant` (see the module docs).
pub fn beam_time_offset(variant: Variant, i: usize) -> f64 {
    let r = variant.resolution.revolutions() as usize;
    let lms_deg = variant.bearing_rad(i).to_degrees() + 90.0;
    (i % r) as f64 * MIRROR_PERIOD_S + lms_deg / 360.0 * MIRROR_PERIOD_S
}

/// Where and when one beam was taken (ground truth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamGeometry {
    /// Instant of the beam (s).
    pub time: f64,
    /// True robot pose at that instant (m, rad).
    pub robot: Pose2,
    /// True sensor pose `robot ⊕ x_RS` (m, rad).
    pub sensor: Pose2,
    /// Nominal direction of the beam in the world (rad), without the bearing noise.
    pub direction: f64,
    /// Instant at which the people were placed for this beam's revolution (s).
    pub people_time: f64,
}

/// A deterministic simulated run of a [`Scenario`].
#[derive(Debug, Clone)]
pub struct Simulator {
    scenario: Scenario,
    model: SensorModel,
    trajectory: Trajectory,
    rng_sensor: ChaCha8Rng,
    rng_odometry: ChaCha8Rng,
    period: f64,
    decimation: u32,
    offsets: Vec<f64>,
    stamp_offset: f64,
    last_offset: f64,
    next_frame: u32,
    odo_scan: u64,
    odo: Pose2,
    odo_state: State,
    candidates: Vec<(Vector2<f64>, Vector2<f64>, u32)>,
    legs: Vec<(Vector2<f64>, f64, u32)>,
}

impl Simulator {
    /// A simulator of `scenario` with random stream `seed`.
    ///
    /// # Panics
    /// If the scenario does not validate; [`Simulator::try_new`] returns the error instead.
    pub fn new(scenario: Scenario, seed: u64) -> Simulator {
        match Simulator::try_new(scenario, seed) {
            Ok(s) => s,
            Err(e) => panic!("invalid scenario: {e}"),
        }
    }

    /// A simulator of `scenario`, or why the scenario is invalid.
    pub fn try_new(scenario: Scenario, seed: u64) -> Result<Simulator, ConfigError> {
        scenario.validate()?;
        let model = SensorModel::new(scenario.sensor)?;
        let trajectory = Trajectory::new(&scenario.path);
        let variant = scenario.sensor.variant;
        let n = variant.beam_count();
        let offsets: Vec<f64> = (0..n).map(|i| beam_time_offset(variant, i)).collect();
        let lo = offsets.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = offsets.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let rng_sensor = ChaCha8Rng::seed_from_u64(seed);
        let mut rng_odometry = ChaCha8Rng::seed_from_u64(seed);
        // Separate streams: switching sensor effects off leaves the odometry noise unchanged.
        rng_odometry.set_stream(1);
        let odo_state = trajectory.state_at(0.0);
        let mut sim = Simulator {
            period: variant.scan_period_s(),
            decimation: scenario.decimation(),
            candidates: Vec::with_capacity(scenario.world.walls.len()),
            legs: Vec::with_capacity(2 * scenario.people.len()),
            odo: scenario.path.start,
            scenario,
            model,
            trajectory,
            rng_sensor,
            rng_odometry,
            offsets,
            stamp_offset: 0.5 * (lo + hi),
            last_offset: hi,
            next_frame: 0,
            odo_scan: 0,
            odo_state,
        };
        // The odometry starts at the true start pose at t = 0; bring it to the first stamp.
        sim.step_odometry(sim.stamp_offset);
        Ok(sim)
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The robot's true motion.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The sensor model matching the scenario's scanner (what a pipeline should use).
    pub fn sensor_model(&self) -> &SensorModel {
        &self.model
    }

    /// Number of frames a complete run delivers.
    pub fn frame_count(&self) -> u32 {
        let span = self.trajectory.duration() - self.last_offset;
        if span < 0.0 {
            return 0;
        }
        let native = (span / self.period + 1e-9).floor() as u64;
        (native / u64::from(self.decimation) + 1) as u32
    }

    fn scan_start(&self, frame: u32) -> f64 {
        (u64::from(frame) * u64::from(self.decimation)) as f64 * self.period
    }

    /// Fills `frame` with the next scan; false when the path is finished. Allocation-free once
    /// `frame` has held one scan.
    pub fn next_frame(&mut self, frame: &mut Frame) -> bool {
        if self.next_frame >= self.frame_count() {
            return false;
        }
        let index = self.next_frame;
        self.next_frame += 1;
        let t0 = self.scan_start(index);
        let stamp = t0 + self.stamp_offset;
        // Odometry runs at the native scan rate, whatever the decimation.
        let native = u64::from(index) * u64::from(self.decimation);
        while self.odo_scan < native {
            self.odo_scan += 1;
            let t = self.odo_scan as f64 * self.period + self.stamp_offset;
            self.step_odometry(t);
        }
        frame.index = index;
        frame.stamp = stamp;
        frame.scan_start = t0;
        frame.true_pose = self.trajectory.pose_at(stamp);
        frame.odometry = self.odo;
        self.scan(t0, stamp, frame);
        true
    }

    /// Convenience: runs to the end collecting all frames.
    pub fn run_all(mut self) -> Vec<Frame> {
        let n = self.scenario.sensor.variant.beam_count();
        let mut out = Vec::with_capacity(self.frame_count() as usize);
        loop {
            let mut f = Frame::with_capacity(n);
            if !self.next_frame(&mut f) {
                return out;
            }
            out.push(f);
        }
    }

    /// §9.1 with the encoder errors: the true wheel travels since the last step on the actual
    /// wheelbase, as the uncalibrated encoders report them, plus the random wheel noise,
    /// integrated with the nominal wheelbase.
    fn step_odometry(&mut self, t: f64) {
        let cfg = self.scenario.odometry;
        let st = self.trajectory.state_at(t);
        let ds = st.distance - self.odo_state.distance;
        let dth = st.rotation - self.odo_state.rotation;
        self.odo_state = st;
        let b_n = cfg.noise.wheelbase_m;
        let actual = WheelTravel::from_arc(ds, dth, cfg.systematic.actual_wheelbase(b_n));
        let mut m = cfg.systematic.measured(&actual);
        let nr: f64 = self.rng_odometry.sample(StandardNormal);
        let nl: f64 = self.rng_odometry.sample(StandardNormal);
        m.right += (cfg.noise.k_r * m.right.abs()).sqrt() * nr;
        m.left += (cfg.noise.k_l * m.left.abs()).sqrt() * nl;
        self.odo = integrate(&self.odo, &m, b_n);
    }

    fn robot_pose_at(&self, t: f64, stamp: f64) -> Pose2 {
        if self.scenario.motion_during_scan {
            self.trajectory.pose_at(t)
        } else {
            self.trajectory.pose_at(stamp)
        }
    }

    fn people_time(&self, t0: f64, revolution: usize) -> f64 {
        // The 180° field is swept in the first half of a revolution; people are placed at
        // its middle (they move < 1 cm within it).
        t0 + (revolution as f64 + 0.25) * MIRROR_PERIOD_S
    }

    /// Ground truth of beam `i` of `frame`: its instant and the true robot and sensor poses.
    pub fn beam_geometry(&self, frame: &Frame, i: usize) -> BeamGeometry {
        let time = frame.scan_start + self.offsets[i];
        let robot = self.robot_pose_at(time, frame.stamp);
        let sensor = robot.compose(&self.scenario.mount);
        let r = self.scenario.sensor.variant.resolution.revolutions() as usize;
        BeamGeometry {
            time,
            robot,
            sensor,
            direction: sensor.phi + self.scenario.sensor.variant.bearing_rad(i),
            people_time: self.people_time(frame.scan_start, i % r),
        }
    }

    /// Casts a ray from `origin` in direction `angle` (rad) against every wall and every
    /// person placed at `people_time` (s): the nearest hit. O(walls + people).
    pub fn cast(&self, origin: &Vector2<f64>, angle: f64, people_time: f64) -> Option<Hit> {
        let d = Vector2::new(angle.cos(), angle.sin());
        let mut best = self.scenario.world.cast(origin, &d).map(|(range, id)| Hit {
            range,
            target: Target::Wall(id),
        });
        for (k, p) in self.scenario.people.iter().enumerate() {
            for c in p.legs_at(people_time) {
                if let Some(t) = ray_circle(origin, &d, &c, p.leg_radius_m) {
                    if best.is_none_or(|b| t < b.range) {
                        best = Some(Hit {
                            range: t,
                            target: Target::Person(k as u32),
                        });
                    }
                }
            }
        }
        best
    }

    /// Nearest hit among the culled walls and placed legs, falling back to the whole world
    /// (the hit is then beyond the maximum range).
    #[inline]
    fn cast_culled(&self, o: &Vector2<f64>, angle: f64) -> Option<Hit> {
        let d = Vector2::new(angle.cos(), angle.sin());
        let mut best = f64::INFINITY;
        let mut target = Target::Wall(0);
        for (a, e, id) in &self.candidates {
            if let Some(t) = ray_segment(o, &d, a, e) {
                if t < best {
                    best = t;
                    target = Target::Wall(*id);
                }
            }
        }
        for (c, r, k) in &self.legs {
            if let Some(t) = ray_circle(o, &d, c, *r) {
                if t < best {
                    best = t;
                    target = Target::Person(*k);
                }
            }
        }
        if best.is_finite() {
            return Some(Hit {
                range: best,
                target,
            });
        }
        self.scenario.world.cast(o, &d).map(|(range, id)| Hit {
            range,
            target: Target::Wall(id),
        })
    }

    /// The raw range r_m with `r_m + Δr'(r_m) = r` (m): eq. (1) inverted by fixed-point
    /// iteration (|dΔr'/dr| < 0.01, so four steps reach round-off).
    fn inverse_bias(&self, r: f64) -> f64 {
        let mut raw = r;
        for _ in 0..4 {
            raw = r - self.model.bias_m(raw);
        }
        raw
    }

    fn scan(&mut self, t0: f64, stamp: f64, frame: &mut Frame) {
        let variant = self.scenario.sensor.variant;
        let n = variant.beam_count();
        let sigma_phi = if self.scenario.sensor_noise {
            self.model.sigma_phi_rad()
        } else {
            0.0
        };
        let revolutions = variant.resolution.revolutions() as usize;
        let (o_ref, cull) = self.cull_walls(stamp);

        frame.words.clear();
        frame.words.resize(n, 0);
        frame.labels.clear();
        frame.labels.resize(n, BeamLabel::NoReturn);

        for k in 0..revolutions {
            self.legs_near(t0, k, &o_ref, cull);
            let mut i = k;
            while i < n {
                let time = t0 + self.offsets[i];
                let sensor = self
                    .robot_pose_at(time, stamp)
                    .compose(&self.scenario.mount);
                let o = sensor.translation();
                let dphi: f64 = if sigma_phi > 0.0 {
                    sigma_phi * self.rng_sensor.sample::<f64, _>(StandardNormal)
                } else {
                    0.0
                };
                let dir = sensor.phi + variant.bearing_rad(i) + dphi;
                let reading = self.beam_reading(&o, dir);
                let (word, label) = self.beam_word(reading);
                frame.words[i] = word;
                frame.labels[i] = label;
                i += revolutions;
            }
        }
    }

    /// The walls within reach of the scan, into `candidates`: the sensor's position at the
    /// stamp and the reach around it (m), the range plus the travel over one period.
    fn cull_walls(&mut self, stamp: f64) -> (Vector2<f64>, f64) {
        let sc = &self.scenario;
        let max_range = sc.sensor.range_mode.max_range_m();
        // Cull the walls once per scan around the sensor at the stamp.
        let reference = self.trajectory.pose_at(stamp).compose(&sc.mount);
        let o_ref = reference.translation();
        let travel = sc.path.max_speed_mps * self.period
            + sc.mount.translation().norm() * sc.path.max_turn_rate_rad_s * self.period;
        let cull = max_range + 0.5 + travel;
        self.candidates.clear();
        for w in &sc.world.walls {
            if point_segment_distance(&o_ref, &w.a, &w.b) <= cull {
                self.candidates.push((w.a, w.b - w.a, w.id));
            }
        }

        (o_ref, cull)
    }

    /// The legs of the people within `cull` of `o_ref` during revolution `k` of the scan.
    fn legs_near(&mut self, t0: f64, k: usize, o_ref: &Vector2<f64>, cull: f64) {
        let tp = self.people_time(t0, k);
        self.legs.clear();
        for (pi, p) in self.scenario.people.iter().enumerate() {
            for c in p.legs_at(tp) {
                if (c - o_ref).norm() <= cull {
                    self.legs.push((c, p.leg_radius_m, pi as u32));
                }
            }
        }
    }

    /// The range and label of the beam from `o` along `dir`: the centre ray's hit, or at a
    /// depth step under the beam's width, now and then a mixed pixel between the near and the
    /// far hit.
    fn beam_reading(&mut self, o: &Vector2<f64>, dir: f64) -> Option<(f64, BeamLabel)> {
        let half_w = 0.5 * self.scenario.beam_width_rad;
        let gap = self.scenario.mixed_pixel_min_gap_m;
        let rate = self.scenario.mixed_pixel_rate;
        let centre = self.cast_culled(o, dir);
        let mut reading = centre.map(|h| (h.range, label_of(h.target)));
        if rate > 0.0 && half_w > 0.0 {
            if let (Some(c), Some(l), Some(r)) = (
                centre,
                self.cast_culled(o, dir + half_w),
                self.cast_culled(o, dir - half_w),
            ) {
                let (near, far) = near_far(&[c, l, r]);
                if far.range - near.range > gap
                    && far.target != near.target
                    && self.rng_sensor.gen::<f64>() < rate
                {
                    let u: f64 = self.rng_sensor.gen_range(0.1..0.9);
                    reading = Some((
                        near.range + u * (far.range - near.range),
                        BeamLabel::MixedPixel,
                    ));
                }
            }
        }
        reading
    }

    /// The value word of a reading: its range with the sensor's noise and bias, in the range
    /// mode's unit, or the mode's no-echo and out-of-range codes.
    fn beam_word(&mut self, reading: Option<(f64, BeamLabel)>) -> (u16, BeamLabel) {
        let mode = self.scenario.sensor.range_mode;
        let max_range = mode.max_range_m();
        let unit_m = mode.unit_mm() * 1e-3;
        let noise = self.scenario.sensor_noise;
        let scale = self.scenario.sensor.sigma_r_scale;
        let no_echo = mode.distance_mask();
        let out_of_range = mode.first_error_code();
        match reading {
            None => (no_echo, BeamLabel::NoReturn),
            Some((r, _)) if r > max_range + 1.0 => (out_of_range, BeamLabel::NoReturn),
            Some((r, label)) => {
                let r_noisy = if noise {
                    let raw0 = self.inverse_bias(r);
                    let sigma = sigma_r_mm(raw0 * 1e3) * 1e-3 * scale;
                    r + sigma * self.rng_sensor.sample::<f64, _>(StandardNormal)
                } else {
                    r
                };
                let v = (self.inverse_bias(r_noisy) / unit_m).round().max(0.0);
                if v >= f64::from(out_of_range) {
                    (out_of_range, BeamLabel::NoReturn)
                } else {
                    (v as u16, label)
                }
            }
        }
    }
}

#[inline]
fn label_of(t: Target) -> BeamLabel {
    match t {
        Target::Wall(wall) => BeamLabel::Static { wall },
        Target::Person(object) => BeamLabel::Dynamic { object },
    }
}

#[inline]
fn near_far(h: &[Hit; 3]) -> (Hit, Hit) {
    let mut near = h[0];
    let mut far = h[0];
    for x in &h[1..] {
        if x.range < near.range {
            near = *x;
        }
        if x.range > far.range {
            far = *x;
        }
    }
    (near, far)
}
