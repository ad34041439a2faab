//! WLSM per match on 361-beam LMS 200 scans (180° at 0.5°) of a synthetic office, the pair
//! separated by a typical inter-scan motion, from a wheel-odometry-like guess. Also the
//! reference preparation alone and one alternative-odometry step.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use fsg_core::matching::wlsm::{Matcher, WlsmConfig};
use fsg_core::odometry::altodom::{AltOdomConfig, AltOdometry, ScanRole};
use fsg_core::{Pose2, Scan, SensorModel};
use nalgebra::Vector2;

const BEAMS: usize = 361;

/// An L-shaped office with two boxes (m).
fn walls() -> Vec<(Vector2<f64>, Vector2<f64>)> {
    let mut w = Vec::new();
    let mut poly = |pts: &[(f64, f64)]| {
        for i in 0..pts.len() {
            let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
            w.push((Vector2::new(a.0, a.1), Vector2::new(b.0, b.1)));
        }
    };
    poly(&[
        (0.0, 0.0),
        (7.0, 0.0),
        (7.0, 3.0),
        (4.0, 3.0),
        (4.0, 7.0),
        (0.0, 7.0),
    ]);
    poly(&[(1.0, 5.0), (1.8, 5.0), (1.8, 5.5), (1.0, 5.5)]);
    poly(&[(5.5, 1.0), (6.0, 1.3), (5.7, 1.8), (5.2, 1.5)]);
    w
}

/// Deterministic Gaussian-ish noise (sum of uniforms from a 64-bit LCG), so that the bench needs
/// no random-number crate.
struct Noise(u64);
impl Noise {
    fn next(&mut self) -> f64 {
        let mut s = 0.0;
        for _ in 0..12 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            s += (self.0 >> 11) as f64 / (1u64 << 53) as f64;
        }
        s - 6.0
    }
}

fn scan_at(model: &SensorModel, pose: &Pose2, noise: &mut Noise, stamp: f64) -> Scan {
    let walls = walls();
    let step = std::f64::consts::PI / (BEAMS - 1) as f64;
    let mut ranges = [8.191f64; BEAMS];
    for (i, r) in ranges.iter_mut().enumerate() {
        let a = pose.phi - std::f64::consts::FRAC_PI_2 + i as f64 * step;
        let d = Vector2::new(a.cos(), a.sin());
        let o = pose.translation();
        let mut best = f64::INFINITY;
        for (p, q) in &walls {
            let e = q - p;
            let den = -d.x * e.y + d.y * e.x;
            if den.abs() < 1e-12 {
                continue;
            }
            let w = p - o;
            let t = (-w.x * e.y + w.y * e.x) / den;
            let u = (d.x * w.y - d.y * w.x) / den;
            if t > 0.0 && (0.0..=1.0).contains(&u) {
                best = best.min(t);
            }
        }
        if best < 8.0 {
            *r = best + noise.next() * model.sigma_r_m(best);
        }
    }
    let mut scan = Scan::with_capacity(BEAMS);
    scan.fill_from_ranges(
        model,
        &Pose2::IDENTITY,
        &ranges,
        -std::f64::consts::FRAC_PI_2,
        step,
        stamp,
    )
    .unwrap();
    scan
}

/// CPU time this thread has run (ns), from `/proc/thread-self/schedstat`.
fn thread_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

fn bench(c: &mut Criterion) {
    let model = SensorModel::default();
    let mut noise = Noise(7);
    let p1 = Pose2::new(2.0, 2.0, 0.5);
    let truth = Pose2::new(0.08, 0.01, 0.03);
    let s1 = scan_at(&model, &p1, &mut noise, 0.0);
    let s2 = scan_at(&model, &p1.compose(&truth), &mut noise, 0.2);
    let guess = Pose2::new(0.1, -0.01, 0.045);
    let mut matcher = Matcher::new(WlsmConfig::default(), BEAMS).unwrap();
    let m = matcher.match_scans(&s1, &s2, &guess).unwrap();
    eprintln!(
        "bench match: {} iterations, {} pairs, converged {}",
        m.iterations, m.pairs, m.converged
    );

    // The machine is shared: criterion's wall-clock figures include time other processes hold
    // the cores. Also report this thread's own CPU time per match (Linux schedstat).
    if let Some(t0) = thread_cpu_ns() {
        // WLSM_CPU_MATCHES overrides the count (e.g. a few under callgrind, for instruction counts).
        let n: u64 = std::env::var("WLSM_CPU_MATCHES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(2000);
        for _ in 0..n {
            black_box(
                matcher
                    .match_scans(black_box(&s1), black_box(&s2), &guess)
                    .unwrap(),
            );
        }
        if let Some(t1) = thread_cpu_ns() {
            eprintln!(
                "wlsm_match_361: {:.1} µs CPU time per match (thread schedstat, {n} matches)",
                (t1 - t0) as f64 / n as f64 / 1e3
            );
        }
    }
    c.bench_function("wlsm_match_361", |b| {
        b.iter(|| {
            black_box(
                matcher
                    .match_scans(black_box(&s1), black_box(&s2), &guess)
                    .unwrap(),
            )
        })
    });
    c.bench_function("wlsm_set_reference_361", |b| {
        b.iter(|| matcher.set_reference(black_box(&s1)).unwrap())
    });
    // One alternative-odometry step per scan on a smooth path (a sinusoid of ±0.5 m and
    // ±0.3 rad, 40 scans per period, at most 7.8 cm and 2.7° per scan): the cost per scan with
    // the keyframe logic (one match per scan, two at a re-keying, the reference prepared only
    // for a new keyframe).
    let path: Vec<Scan> = (0..40)
        .map(|i| {
            let s = (std::f64::consts::TAU * i as f64 / 40.0).sin();
            let pose = p1.compose(&Pose2::new(0.5 * s, 0.0, 0.3 * s));
            scan_at(&model, &pose, &mut noise, 0.0)
        })
        .collect();
    let mut alt = AltOdometry::new(AltOdomConfig::default(), WlsmConfig::default(), BEAMS).unwrap();
    let (mut t, mut k) = (0.0, 0usize);
    let mut scan = path[0].clone();
    c.bench_function("altodom_step_361", |b| {
        b.iter(|| {
            t += 0.2;
            scan.copy_from(&path[k % path.len()]);
            scan.stamp = t;
            k += 1;
            black_box(alt.push(&scan, ScanRole::Matching, None).unwrap())
        })
    });
    eprintln!(
        "altodom_step_361: {} scans, {} keyframes ({} re-keyed)",
        k,
        alt.keyframes(),
        alt.rekeyed()
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
