//! The fast fuzzy support grid against a straightforward reference implementation of the same
//! model (`fsg_core::frontend::grid` module docs; eqs. (5), (6)) on random scans: f64 memberships on a
//! dense world grid, the Dombi union by its formula, the decay applied to every cell at every
//! update, sines and cosines per beam and footprint direction, a plain Amanatides–Woo walk in
//! metres. The fast path differs by the quantisation of the per-pose memberships to 1/255
//! (one byte per cell), the f32 storage of the Dombi generators and the lazy decay; the bound
//! below is what that quantisation allows, and every cell of the window is compared.

use fsg_core::frontend::grid::{dombi_union, FuzzyGrid, GridConfig};
use fsg_core::{Pose2, Scan, SensorModel};
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Half the side of the reference's world grid (cells): covers every window below.
const W: i64 = 220;

struct Reference {
    cfg: GridConfig,
    /// Hold the per-pose memberships to 1/255 as the fast grid does.
    quantise: bool,
    n: i64,
    /// `[μ_E, μ_O]` per world cell `(ix + W, iy + W)`.
    mu: Vec<[f64; 2]>,
    pose: Vec<[f64; 2]>,
    origin: [i64; 2],
}

impl Reference {
    fn new(cfg: GridConfig, quantise: bool) -> Self {
        let side = (2 * W) as usize;
        Reference {
            cfg,
            quantise,
            n: cfg.cells_per_side() as i64,
            mu: vec![[0.0; 2]; side * side],
            pose: vec![[0.0; 2]; side * side],
            origin: [0; 2],
        }
    }

    fn index(ix: i64, iy: i64) -> usize {
        assert!((-W..W).contains(&ix) && (-W..W).contains(&iy), "{ix} {iy}");
        ((iy + W) * 2 * W + ix + W) as usize
    }

    fn in_window(&self, ix: i64, iy: i64) -> bool {
        let [ox, oy] = self.origin;
        ix >= ox && iy >= oy && ix < ox + self.n && iy < oy + self.n
    }

    fn cell_of(&self, p: &Vector2<f64>) -> (i64, i64) {
        let c = self.cfg.cell_size_m;
        ((p.x / c).floor() as i64, (p.y / c).floor() as i64)
    }

    fn membership(&self, p: &Vector2<f64>) -> [f64; 2] {
        let (ix, iy) = self.cell_of(p);
        if !self.in_window(ix, iy) {
            return [0.0; 2];
        }
        self.mu[Self::index(ix, iy)]
    }

    /// Distance from `o` along `u` to the window's border (m).
    fn exit_distance(&self, o: &Vector2<f64>, u: &Vector2<f64>) -> f64 {
        let c = self.cfg.cell_size_m;
        let mut t = f64::INFINITY;
        for k in 0..2 {
            let lo = self.origin[k] as f64 * c;
            let hi = (self.origin[k] + self.n) as f64 * c;
            if u[k] > 0.0 {
                t = t.min((hi - o[k]) / u[k]);
            } else if u[k] < 0.0 {
                t = t.min((lo - o[k]) / u[k]);
            }
        }
        t
    }

    /// `E^k ← max(E^k, k_E g_E(ρ_out))` on the cells the centre line crosses, `start ≤ ρ_in`.
    fn empty(&mut self, o: &Vector2<f64>, u: &Vector2<f64>, start: f64, end: f64, taper: f64) {
        let c = self.cfg.cell_size_m;
        let limit = end.min(self.exit_distance(o, u) * (1.0 - 1e-12));
        if limit.is_nan() || limit <= start {
            return;
        }
        let p0 = o + u * start;
        let (mut ix, mut iy) = self.cell_of(&p0);
        let next = |u: f64, p: f64, i: i64| {
            if u > 0.0 {
                (1, c / u, start + ((i + 1) as f64 * c - p) / u)
            } else if u < 0.0 {
                (-1, -c / u, start + (i as f64 * c - p) / u)
            } else {
                (0, f64::INFINITY, f64::INFINITY)
            }
        };
        let (sx, dx, mut tx) = next(u.x, p0.x, ix);
        let (sy, dy, mut ty) = next(u.y, p0.y, iy);
        let mut t_in = start;
        while t_in < limit {
            let t_out = tx.min(ty);
            let g = if t_out <= end - taper {
                1.0
            } else if t_out < end {
                ((end - t_out) / taper).powi(2)
            } else {
                0.0
            };
            let e = &mut self.pose[Self::index(ix, iy)][0];
            *e = e.max(self.cfg.k_empty * g);
            if tx < ty {
                ix += sx;
                tx += dx;
            } else {
                iy += sy;
                ty += dy;
            }
            t_in = t_out;
        }
    }

    /// `O^k ← max(O^k, k_O g_O)` over the footprint of a hit at `r` along `theta`.
    fn occupied(&mut self, o: &Vector2<f64>, theta: f64, r: f64, half_width: f64, width: f64) {
        let h = 0.5 * self.cfg.cell_size_m;
        let radial = ((2.0 * half_width / h).ceil() as usize).max(1) + 1;
        let lateral = ((r * width / h).ceil() as usize).clamp(1, 64);
        for l in 0..lateral {
            let d = if lateral == 1 {
                0.0
            } else {
                width * ((l as f64 + 0.5) / lateral as f64 - 0.5)
            };
            let dir = Vector2::new((theta + d).cos(), (theta + d).sin());
            for j in 1..radial {
                let x = 2.0 * j as f64 / radial as f64 - 1.0;
                let p = o + dir * (r + half_width * x);
                let (ix, iy) = self.cell_of(&p);
                if self.in_window(ix, iy) {
                    let m = &mut self.pose[Self::index(ix, iy)][1];
                    *m = m.max(self.cfg.k_occupied * (1.0 - x * x));
                }
            }
        }
    }

    fn update(&mut self, scan: &Scan, pose: &Pose2) {
        let cfg = self.cfg;
        let c = cfg.cell_size_m;
        let sensor = pose.compose(&scan.mount);
        let o = sensor.translation();
        let (cx, cy) = self.cell_of(&o);
        self.origin = [cx - self.n / 2, cy - self.n / 2];
        let lambda = cfg.lambda;
        let z = |m: f64| (m / (1.0 - m)).powf(lambda);
        let z_inv = |z: f64| {
            let q = z.powf(1.0 / lambda);
            q / (1.0 + q)
        };
        for iy in -W..W {
            for ix in -W..W {
                let inside = self.in_window(ix, iy);
                let m = &mut self.mu[Self::index(ix, iy)];
                for v in m.iter_mut() {
                    // Cells outside the window hold nothing; the others decay.
                    *v = if inside && *v > 0.0 {
                        z_inv(cfg.decay * z(*v))
                    } else {
                        0.0
                    };
                }
            }
        }
        self.pose.fill([0.0; 2]);
        let inc = scan.angle_increment.abs();
        let cos_max = cfg.phi_i_max_deg.to_radians().cos();
        for (i, beam) in scan.beams().iter().enumerate() {
            let start = 0.35 * c / inc / f64::from(1u32 << (i as u32).trailing_zeros().min(20));
            let theta = sensor.phi + beam.bearing;
            let u = Vector2::new(theta.cos(), theta.sin());
            match beam.status {
                Ok(()) => {
                    let band = cfg.sigma_band * beam.sigma_r;
                    let stand_off = (band + std::f64::consts::SQRT_2 * c) / cos_max;
                    self.empty(&o, &u, start, beam.range - stand_off, c);
                    let w = cfg.beam_width_factor * inc;
                    self.occupied(&o, theta, beam.range, band + 0.5 * c, w);
                }
                Err(e) if e.is_no_return() => self.empty(&o, &u, start, cfg.no_return_range_m, 0.0),
                Err(_) => {}
            }
        }
        let q = |m: f64| (m * 255.0).round().min(254.0) / 255.0;
        for (m, k) in self.mu.iter_mut().zip(&self.pose) {
            let k = if self.quantise {
                [q(k[0]), q(k[1])]
            } else {
                *k
            };
            let e = k[0].min(1.0 - k[1]);
            m[0] = dombi_union(m[0], e, lambda);
            m[1] = dombi_union(m[1], k[1], lambda);
        }
    }
}

/// A random scan: smooth stretches of random walls with depth jumps, no-returns and
/// readings that carry no information.
fn random_scan(rng: &mut ChaCha8Rng, model: &SensorModel, beams: usize, inc: f64, scan: &mut Scan) {
    let mut ranges = vec![0.0; beams];
    let mut base: f64 = rng.gen_range(0.5..7.5);
    let mut slope = rng.gen_range(-0.03..0.03);
    for r in ranges.iter_mut() {
        if rng.gen_bool(0.04) {
            base = rng.gen_range(0.3..8.0);
            slope = rng.gen_range(-0.03..0.03);
        }
        base = (base + slope).clamp(0.2, 8.1);
        *r = match rng.gen_range(0..100) {
            0..=5 => 100.0,    // out of range: a no-return
            6..=7 => f64::NAN, // no information
            _ => base + rng.gen_range(-0.01..0.01),
        };
    }
    let mount = Pose2::new(0.1, 0.02, 0.01);
    let start = -0.5 * inc * (beams - 1) as f64;
    scan.fill_from_ranges(model, &mount, &ranges, start, inc, 0.0)
        .unwrap();
}

/// Runs both implementations over `updates` random scans and returns the largest differences
/// of μ_E, μ_O and μ_S over every cell of the final window.
fn compare(
    cfg: GridConfig,
    quantise: bool,
    beams: usize,
    inc_deg: f64,
    updates: usize,
    seed: u64,
) -> [f64; 3] {
    let model = SensorModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut fast = FuzzyGrid::new(cfg).unwrap();
    let mut reference = Reference::new(cfg, quantise);
    let mut scan = Scan::with_capacity(beams);
    let mut pose = Pose2::new(0.0, 0.0, 0.3);
    let mut worst = [0.0f64; 3];
    for k in 0..updates {
        // A few scans from each place, so that evidence piles up, then a step.
        if k % 4 == 0 {
            pose = Pose2::new(
                rng.gen_range(-0.6..0.6),
                rng.gen_range(-0.6..0.6),
                rng.gen_range(-3.1..3.1),
            );
        }
        random_scan(&mut rng, &model, beams, inc_deg.to_radians(), &mut scan);
        fast.update(&scan, &pose).unwrap();
        reference.update(&scan, &pose);
    }
    let view = fast.view();
    let n = view.cells_per_side();
    let mut compared = 0;
    for row in 0..n {
        for col in 0..n {
            let p = view.cell_center(col, row).unwrap();
            let got = view.sets(col, row).unwrap();
            let [e, o] = reference.membership(&p);
            let want = fsg_core::frontend::grid::CellSets::from_memberships(e, o);
            worst[0] = worst[0].max((got.empty - want.empty).abs());
            worst[1] = worst[1].max((got.occupied - want.occupied).abs());
            worst[2] = worst[2].max((got.support - want.support).abs());
            compared += usize::from(e > 0.0 || o > 0.0);
        }
    }
    assert!(compared > 20_000, "{compared} cells with evidence");
    worst
}

/// Everything but the quantisation: the fast grid is the model up to its f32 storage.
const EXACT: f64 = 1e-5;

/// The per-pose memberships are held to 1/255 (half a step of error per reading). Through the
/// Dombi union over the scans of a test this stays below 0.005 in every set for λ ≥ 1; for
/// λ < 1 the generator `(μ/(1 − μ))^λ` is steep at small μ, so the quantisation of the faint
/// memberships at the ends of the footprints and tapers weighs more (measured 0.022 at λ = 0.5).
fn quantisation_bound(lambda: f64) -> f64 {
    if lambda >= 1.0 {
        0.005
    } else {
        0.03
    }
}

fn check(name: &str, cfg: GridConfig, beams: usize, inc_deg: f64, updates: usize, seed: u64) {
    let worst = compare(cfg, true, beams, inc_deg, updates, seed);
    println!("{name}, quantised reference: worst |Δμ_E|, |Δμ_O|, |Δμ_S| = {worst:?}");
    assert!(worst.iter().all(|&d| d < EXACT), "{name}: {worst:?}");
    let worst = compare(cfg, false, beams, inc_deg, updates, seed);
    println!("{name}, f64 reference: worst |Δμ_E|, |Δμ_O|, |Δμ_S| = {worst:?}");
    let bound = quantisation_bound(cfg.lambda);
    assert!(worst.iter().all(|&d| d < bound), "{name}: {worst:?}");
}

#[test]
fn the_fast_grid_is_the_reference_model_at_the_default_configuration() {
    check("default", GridConfig::default(), 361, 0.5, 24, 1);
}

#[test]
fn the_fast_grid_is_the_reference_model_with_other_parameters() {
    // λ ≠ 1 (the power path), a wider beam, 1° scans, no forgetting, a coarser grid.
    let cfg = GridConfig {
        lambda: 2.0,
        beam_width_factor: 2.0,
        decay: 1.0,
        cell_size_m: 0.08,
        ..GridConfig::default()
    };
    check("λ = 2", cfg, 181, 1.0, 16, 2);
    let cfg = GridConfig {
        lambda: 0.5,
        decay: 0.9,
        ..GridConfig::default()
    };
    check("λ = 0.5", cfg, 361, 0.5, 16, 3);
}
