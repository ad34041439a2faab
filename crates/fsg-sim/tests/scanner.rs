//! The simulated LMS 200 against its model: range noise and bias (eqs. 1, 3), the ground-truth
//! labels against the geometry, mixed pixels only at depth discontinuities, determinism.

use fsg_core::sensor::{bias_correction_mm, sigma_r_mm};
use fsg_core::{Pose2, Scan};
use fsg_sim::{BeamLabel, Frame, Path, Scenario, Simulator, Target, World, SCENARIOS};

/// A robot standing still in front of a wall at `d` m (sensor frame), for `seconds`.
fn standing(d: f64, seconds: f64) -> Scenario {
    let mut w = World::new();
    w.add_wall([d + 0.15, -4.0], [d + 0.15, 4.0]);
    let path = Path {
        start: Pose2::IDENTITY,
        start_pause_s: seconds,
        end_pause_s: 0.0,
        ..Path::default()
    };
    Scenario::new("standing", w, path)
}

#[test]
fn corrected_ranges_are_unbiased_with_the_sigma_of_eq_3() {
    for d in [1.0, 3.0, 5.5, 7.5] {
        let s = standing(d, 10.0);
        let mut sim = Simulator::new(s, 11);
        let model = *sim.sensor_model();
        let mut scan = Scan::with_capacity(361);
        let mut f = Frame::default();
        let (mut n, mut sum, mut sum2, mut raw_sum) = (0usize, 0.0, 0.0, 0.0);
        let mut sigma_sum = 0.0;
        while sim.next_frame(&mut f) {
            scan.fill_from_words(&model, &Pose2::IDENTITY, &f.words, f.stamp)
                .unwrap();
            // Beams within ±10° of the normal: the true range is d / cos(bearing).
            for i in 160..=200 {
                let b = &scan.beams()[i];
                assert_eq!(f.labels[i], BeamLabel::Static { wall: 0 });
                let truth = d / b.bearing.cos();
                let e = b.range - truth;
                sum += e;
                sum2 += e * e;
                let raw = f64::from(f.words[i]) * 1e-3;
                raw_sum += raw - truth;
                sigma_sum += b.sigma_r;
                n += 1;
            }
        }
        let nf = n as f64;
        let mean = sum / nf;
        let std = (sum2 / nf - mean * mean).sqrt();
        let sigma = sigma_sum / nf;
        let expect_sigma = sigma_r_mm(d * 1e3) * 1e-3;
        // Unbiased: within 4 standard errors (plus 0.1 mm for the mm quantisation).
        assert!(
            mean.abs() < 4.0 * sigma / nf.sqrt() + 1e-4,
            "d {d}: mean error {mean}"
        );
        // σ of eq. (3), the quantisation adding 1/12 mm².
        assert!(
            (std / expect_sigma - 1.0).abs() < 0.04,
            "d {d}: std {std} vs {expect_sigma}"
        );
        assert!((sigma / expect_sigma - 1.0).abs() < 0.02);
        // The raw words carry the inverse of the bias of eq. (1): r_m − r ≈ −Δr'(r).
        let raw_bias = raw_sum / nf;
        let expect = -bias_correction_mm(d * 1e3) * 1e-3;
        assert!(
            (raw_bias - expect).abs() < 4.0 * sigma / nf.sqrt() + 2e-4,
            "d {d}: raw bias {raw_bias} vs {expect}"
        );
    }
}

#[test]
fn noise_free_ranges_are_the_geometry() {
    let mut s = standing(2.0, 1.0);
    s.sensor_noise = false;
    let mut sim = Simulator::new(s, 1);
    let model = *sim.sensor_model();
    let mut scan = Scan::with_capacity(361);
    let mut f = Frame::default();
    assert!(sim.next_frame(&mut f));
    scan.fill_from_words(&model, &Pose2::IDENTITY, &f.words, f.stamp)
        .unwrap();
    let mut seen = 0;
    for (i, b) in scan.beams().iter().enumerate() {
        if b.is_valid() {
            seen += 1;
            assert!((b.range - 2.0 / b.bearing.cos()).abs() < 6e-4, "beam {i}");
        } else {
            // Beyond 8.18 m: the out-of-range code; missing the wall: no echo. Never a range.
            assert_eq!(f.labels[i], BeamLabel::NoReturn);
            let c = b.bearing.cos();
            let hits = c > 0.0 && (2.0 * b.bearing.tan()).abs() <= 4.0;
            assert_eq!(f.words[i], if hits { 0x1FF7 } else { 0x1FFF }, "beam {i}");
            assert!(!hits || 2.0 / c > 8.18);
        }
    }
    assert!(seen > 250);
}

/// Checks every labelled beam of a run against the geometry; returns (static, dynamic, mixed).
fn check_labels(s: Scenario, frames: usize) -> (usize, usize, usize) {
    let gap = s.mixed_pixel_min_gap_m;
    let half = 0.5 * s.beam_width_rad;
    let mount = s.mount;
    let mut sim = Simulator::new(s, 5);
    let model = *sim.sensor_model();
    let sp = model.sigma_phi_rad();
    let mut scan = Scan::with_capacity(361);
    let mut f = Frame::default();
    let (mut st, mut dy, mut mx) = (0, 0, 0);
    for _ in 0..frames {
        if !sim.next_frame(&mut f) {
            break;
        }
        scan.fill_from_words(&model, &mount, &f.words, f.stamp)
            .unwrap();
        for (i, label) in f.labels.iter().enumerate() {
            let beam = &scan.beams()[i];
            // The model rejects ranges under 5 cm that the scanner still reports.
            let too_close = beam.status == Err(fsg_core::sensor::InvalidReading::TooClose);
            assert_eq!(
                beam.is_valid() || too_close,
                *label != BeamLabel::NoReturn,
                "frame {} beam {i}: {:?} {label:?} {:?}",
                f.index,
                f.words[i],
                beam.status
            );
            if too_close {
                continue;
            }
            if !beam.is_valid() {
                assert!(f.words[i] == 0x1FF7 || f.words[i] == 0x1FFF);
                continue;
            }
            let g = sim.beam_geometry(&f, i);
            let o = g.sensor.translation();
            let tol = 6.0 * beam.sigma_r + 1e-3;
            // The bearing noise turns the ray by a few σ_φ (which matters at grazing incidence):
            // the wanted target must be hit within ±6σ_φ at ranges bracketing the reading.
            let near_truth = |want: Target| {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for k in -12..=12 {
                    let a = g.direction + 0.5 * f64::from(k) * sp;
                    if let Some(h) = sim.cast(&o, a, g.people_time).filter(|h| h.target == want) {
                        lo = lo.min(h.range);
                        hi = hi.max(h.range);
                    }
                }
                beam.range > lo - tol && beam.range < hi + tol
            };
            match *label {
                BeamLabel::Static { wall } => {
                    st += 1;
                    assert!(
                        near_truth(Target::Wall(wall)),
                        "frame {} beam {i}: wall {wall}, range {}, cast {:?}, wall-only {:?}, pose {:?}",
                        f.index,
                        beam.range,
                        sim.cast(&o, g.direction, g.people_time),
                        sim.scenario().world.cast_wall(&o, &nalgebra::Vector2::new(g.direction.cos(), g.direction.sin()), wall),
                        g.robot
                    );
                }
                BeamLabel::Dynamic { object } => {
                    dy += 1;
                    assert!(
                        near_truth(Target::Person(object)),
                        "frame {} beam {i}: person {object}",
                        f.index
                    );
                }
                BeamLabel::MixedPixel => {
                    mx += 1;
                    // A fan across the footprint (widened by the bearing noise) must see two
                    // surfaces more than the gap apart, and the reading must lie between them.
                    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
                    for k in 0..=20 {
                        let a = g.direction - half - 6.0 * sp
                            + (2.0 * half + 12.0 * sp) * k as f64 / 20.0;
                        if let Some(h) = sim.cast(&o, a, g.people_time) {
                            lo = lo.min(h.range);
                            hi = hi.max(h.range);
                        }
                    }
                    assert!(
                        hi - lo > gap,
                        "frame {} beam {i}: mixed pixel without discontinuity",
                        f.index
                    );
                    assert!(beam.range > lo - tol && beam.range < hi + tol);
                }
                BeamLabel::NoReturn => unreachable!(),
            }
        }
    }
    (st, dy, mx)
}

#[test]
fn labels_match_the_geometry_in_the_corridor_with_people() {
    let mut s = Scenario::preset("corridor-people").unwrap();
    s.mixed_pixel_rate = 1.0;
    let (st, dy, mx) = check_labels(s, 700);
    assert!(st > 150_000, "{st}");
    assert!(dy > 2_000, "people must be seen: {dy}");
    assert!(mx > 300, "mixed pixels must occur: {mx}");
}

#[test]
fn labels_match_the_geometry_in_the_office() {
    let mut s = Scenario::preset("office-loops").unwrap();
    s.mixed_pixel_rate = 1.0;
    let (_, _, mx) = check_labels(s, 300);
    assert!(mx > 50, "{mx}");
}

#[test]
fn no_mixed_pixels_at_rate_zero_and_no_people_no_dynamic_labels() {
    let mut s = Scenario::preset("corridor-people").unwrap();
    s.mixed_pixel_rate = 0.0;
    s.people.clear();
    let mut sim = Simulator::new(s, 2);
    let mut f = Frame::default();
    while sim.next_frame(&mut f) {
        assert!(f
            .labels
            .iter()
            .all(|l| !matches!(l, BeamLabel::MixedPixel | BeamLabel::Dynamic { .. })));
    }
}

fn run(name: &str, seed: u64, frames: usize) -> Vec<Frame> {
    let mut sim = Simulator::new(Scenario::preset(name).unwrap(), seed);
    let mut out = Vec::new();
    let mut f = Frame::default();
    while out.len() < frames && sim.next_frame(&mut f) {
        out.push(f.clone());
    }
    out
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    for name in SCENARIOS {
        let a = run(name, 7, 150);
        let b = run(name, 7, 150);
        let c = run(name, 8, 150);
        assert_eq!(a.len(), 150);
        assert_eq!(a, b, "{name}");
        let bytes = |v: &[Frame]| -> Vec<u8> {
            v.iter()
                .flat_map(|f| {
                    f.words
                        .iter()
                        .flat_map(|w| w.to_le_bytes())
                        .chain(f.odometry.x.to_le_bytes())
                        .chain(f.odometry.phi.to_le_bytes())
                })
                .collect()
        };
        assert_eq!(bytes(&a), bytes(&b));
        assert_ne!(bytes(&a), bytes(&c), "{name}");
        // The truth does not depend on the seed.
        assert!(a
            .iter()
            .zip(&c)
            .all(|(x, y)| x.true_pose == y.true_pose && x.stamp == y.stamp));
    }
}

#[test]
fn presets_run_to_the_end_with_consistent_frames() {
    for name in SCENARIOS {
        let s = Scenario::preset(name).unwrap();
        let start = s.path.start;
        let rate = s.effective_scan_rate_hz();
        let sim = Simulator::new(s, 1);
        let expect = sim.frame_count() as usize;
        let frames = sim.run_all();
        assert_eq!(frames.len(), expect, "{name}");
        assert!(
            frames.len() > 500 && frames.len() < 3000,
            "{name}: {}",
            frames.len()
        );
        assert!((frames[0].true_pose.translation() - start.translation()).norm() < 1e-12);
        // Nobody walks through the robot (0.3 m radius).
        let sc = Scenario::preset(name).unwrap();
        for f in &frames {
            for p in &sc.people {
                for leg in p.legs_at(f.stamp) {
                    let d = (leg - f.true_pose.translation()).norm();
                    assert!(
                        d > 0.3 + p.leg_radius_m,
                        "{name}: person at {d} m at {}",
                        f.stamp
                    );
                }
            }
        }
        for w in frames.windows(2) {
            assert!((w[1].stamp - w[0].stamp - 1.0 / rate).abs() < 1e-9);
            assert_eq!(w[1].index, w[0].index + 1);
            assert_eq!(w[1].words.len(), 361);
        }
    }
    assert!(Scenario::preset("no-such-preset").is_none());
}
