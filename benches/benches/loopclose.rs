//! Loop-closure matching between two local maps of fsg-sim's `office-loops` world: about 3000
//! reference and 1500 query points (LMS 200 scans, 361 beams, σ ≈ 4 mm), a guess off by
//! (0.9 m, −0.7 m, 14°), the default ±1.5 m, ±20° window. Also `set_reference` alone.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use fsg_core::matching::correlative::{LoopMatcher, LoopMatcherConfig};
use fsg_core::Pose2;
use fsg_sim::{Scenario, World};
use nalgebra::Vector2;
use std::f64::consts::{FRAC_PI_2, PI};

/// Deterministic Gaussian-ish noise (sum of uniforms from a 64-bit LCG).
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

/// Points (base frame) of scans from `n` poses along x = `x`, heading north, y from `y0` to `y1`.
fn local_map(
    world: &World,
    x: f64,
    y0: f64,
    y1: f64,
    n: usize,
    noise: &mut Noise,
) -> (Pose2, Vec<Vector2<f64>>) {
    let poses: Vec<Pose2> = (0..n)
        .map(|k| {
            Pose2::new(
                x,
                y0 + (y1 - y0) * k as f64 / (n - 1) as f64,
                FRAC_PI_2 + 0.04 * noise.next(),
            )
        })
        .collect();
    let base = poses[0];
    let mut out = Vec::new();
    for p in &poses {
        let s = base.between(p).compose(&Pose2::new(0.15, 0.0, 0.0));
        let sw = p.compose(&Pose2::new(0.15, 0.0, 0.0));
        for i in 0..361 {
            let a = -FRAC_PI_2 + i as f64 * PI / 360.0;
            let d = Vector2::new((sw.phi + a).cos(), (sw.phi + a).sin());
            if let Some((t, _)) = world.cast(&sw.translation(), &d) {
                if t < 8.0 {
                    let r = t + 0.004 * noise.next();
                    out.push(s.transform_point(&Vector2::new(r * a.cos(), r * a.sin())));
                }
            }
        }
    }
    (base, out)
}

fn bench(c: &mut Criterion) {
    let world = Scenario::preset("office-loops").unwrap().world;
    let mut noise = Noise(7);
    let (b_ref, r) = local_map(&world, 9.6, 1.5, 6.5, 9, &mut noise);
    let (b_q, q) = local_map(&world, 9.9, 3.0, 5.5, 5, &mut noise);
    let truth = b_ref.between(&b_q);
    let guess = Pose2::new(truth.x + 0.9, truth.y - 0.7, truth.phi + 14f64.to_radians());
    let mut m = LoopMatcher::new(LoopMatcherConfig::default()).unwrap();
    m.set_reference(&r).unwrap();
    let res = m.match_points(&q, &guess).unwrap();
    let e = res.pose.between(&truth);
    eprintln!(
        "loopclose bench: {} reference, {} query points; error ({:.4}, {:.4}) m {:.3}°, score {:.3}",
        r.len(),
        q.len(),
        e.x,
        e.y,
        e.phi.to_degrees(),
        res.score
    );
    c.bench_function("loopclose_match_3000x1500_window_1.5m_20deg", |b| {
        b.iter(|| black_box(m.match_points(black_box(&q), black_box(&guess)).unwrap()))
    });
    c.bench_function("loopclose_set_reference_3000", |b| {
        b.iter(|| m.set_reference(black_box(&r)).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
