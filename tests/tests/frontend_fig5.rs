//! The paper's Fig. 5 result on whole `corridor-people` runs: with the FSG no extracted segment
//! is made mostly of dynamic-object or mixed-pixel points, without it (the split-and-merge
//! baseline on raw scans) some are; and the segments' errors against the true walls are lower
//! with the FSG. The grid is updated at every scan with the true pose (no pose error, so that
//! the comparison isolates the filter); segments are extracted every tenth scan, as the paper.

mod frontend_common;

use frontend_common::{extract, wall_error, Composition, SimScans};
use fsg_core::frontend::grid::{FuzzyGrid, GridConfig};
use fsg_core::{Extractor, ExtractorConfig, SegmentBuffer};
use fsg_sim::Scenario;

#[derive(Debug, Default)]
struct Tally {
    segments: usize,
    spurious: usize,
    matched: usize,
    offset_sq: f64,
    angle_sq: f64,
    offset_abs: f64,
    angle_abs: f64,
}

impl Tally {
    fn rms(&self) -> (f64, f64) {
        let n = self.matched.max(1) as f64;
        ((self.offset_sq / n).sqrt(), (self.angle_sq / n).sqrt())
    }
}

fn run(seed: u64) -> (Tally, Tally) {
    let scenario = Scenario::preset("corridor-people").expect("preset");
    let mut scans = SimScans::new(scenario.clone(), seed);
    let n = scans.scan.capacity();
    let mut grid = FuzzyGrid::new(GridConfig::default()).unwrap();
    let mut with = Extractor::new(ExtractorConfig::default(), n).unwrap();
    let mut without = Extractor::new(ExtractorConfig::baseline(), n).unwrap();
    let mut out = SegmentBuffer::with_capacity(64);
    let (mut tw, mut tb) = (Tally::default(), Tally::default());
    while scans.next() {
        let pose = scans.frame.true_pose;
        grid.update(&scans.scan, &pose).unwrap();
        if scans.frame.index % 10 != 9 {
            continue;
        }
        for (fsg, ex, t) in [(true, &mut with, &mut tw), (false, &mut without, &mut tb)] {
            extract(ex, &scans, fsg.then_some(&grid), &pose, &mut out);
            for (i, seg) in out.as_slice().iter().enumerate() {
                let c = Composition::of(ex.segment_beams(i), &scans.frame.labels);
                t.segments += 1;
                if c.mostly_spurious() {
                    t.spurious += 1;
                    continue;
                }
                if let Some((w, k)) = c.wall {
                    if 2 * k > c.total {
                        if let Some((o, a)) = wall_error(seg, &pose, &scenario, w) {
                            t.matched += 1;
                            t.offset_sq += o * o;
                            t.angle_sq += a * a;
                            t.offset_abs += o.abs();
                            t.angle_abs += a.abs();
                            if a.abs() > 0.1 && std::env::var("FIG5_DEBUG").is_ok() {
                                eprintln!("fsg={fsg} frame {} wall {w} len {:.3} n {} off {o:.4} ang {a:.3} spur {} total {}", scans.frame.index, seg.length(), seg.points, c.spurious, c.total);
                            }
                        }
                    }
                }
            }
        }
    }
    (tw, tb)
}

#[test]
fn fig5_the_fsg_removes_dynamic_segments_and_improves_the_walls() {
    for seed in [1u64, 2] {
        let (w, b) = run(seed);
        let (wo, wa) = w.rms();
        let (bo, ba) = b.rms();
        eprintln!(
            "seed {seed}: with FSG {} segments, {} spurious, RMS offset {:.4} m angle {:.5} rad; \
             baseline {} segments, {} spurious, RMS offset {:.4} m angle {:.5} rad",
            w.segments, w.spurious, wo, wa, b.segments, b.spurious, bo, ba
        );
        assert!(w.segments > 500, "the FSG path extracts walls: {w:?}");
        assert_eq!(w.spurious, 0, "with the FSG: {w:?}");
        assert!(
            b.spurious > 0,
            "without the FSG some segments are people or mixed pixels: {b:?}"
        );
        assert!(wo < bo, "offset error lower with the FSG: {wo} vs {bo}");
        assert!(wa < ba, "angle error lower with the FSG: {wa} vs {ba}");
    }
}
