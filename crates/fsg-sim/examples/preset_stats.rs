//! Prints the size, path length, scan count and ground-truth statistics of every preset.
use fsg_sim::{BeamLabel, Frame, Scenario, Simulator, SCENARIOS};

fn main() {
    for name in SCENARIOS {
        let sc = Scenario::preset(name).unwrap();
        let (lo, hi) = sc.world.bounds();
        let len = sc.path.length();
        let walls = sc.world.walls.len();
        let mut sim = Simulator::new(sc, 1);
        let n = sim.frame_count();
        let mut f = Frame::default();
        let (mut st, mut dy, mut mx, mut nr) = (0usize, 0usize, 0usize, 0usize);
        let mut last = Frame::default();
        let t = std::time::Instant::now();
        while sim.next_frame(&mut f) {
            for l in &f.labels {
                match l {
                    BeamLabel::Static { .. } => st += 1,
                    BeamLabel::Dynamic { .. } => dy += 1,
                    BeamLabel::MixedPixel => mx += 1,
                    BeamLabel::NoReturn => nr += 1,
                }
            }
            last = f.clone();
        }
        let el = t.elapsed().as_secs_f64();
        let e = last.true_pose.between(&last.odometry);
        println!(
            "{name}: world {:.1}x{:.1} m, {walls} walls, path {len:.2} m, {n} scans at {:.2} Hz, duration {:.1} s; static {st} dynamic {dy} mixed {mx} noreturn {nr}; odo err end ({:.3},{:.3},{:.2}°); {:.1} µs/scan",
            hi.x - lo.x, hi.y - lo.y, sim.scenario().effective_scan_rate_hz(), last.stamp, e.x, e.y, e.phi.to_degrees(), el / n as f64 * 1e6
        );
    }
}
