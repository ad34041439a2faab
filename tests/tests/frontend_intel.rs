//! The front end on the real Intel Research Lab log (`../shared/data/intel/intel.clf.bz2`):
//! every scan goes through the FSG update and the extraction, with and without the grid,
//! without error, and the segments are plausible. Skipped when the shared data is absent.

use fsg_core::frontend::grid::{FuzzyGrid, GridConfig};
use fsg_core::sensor::{RangeMode, SensorConfig};
use fsg_core::{Extractor, ExtractorConfig, Scan, SegmentBuffer, SensorModel};
use fsg_io::carmen::{CarmenConfig, CarmenReader};
use fsg_io::LogRecord;

#[derive(Debug, Default)]
struct Counts {
    scans: usize,
    with_segments: usize,
    segments: usize,
    length: f64,
    longest: f64,
}

#[test]
fn intel_log_extraction_runs_over_every_scan_with_plausible_segments() {
    let Some(path) = fsg_tests::shared_data("intel/intel.clf.bz2") else {
        return;
    };
    // The log stores the LMS 200 cm-mode codes (81.83 m, 81.91 m) as ranges.
    let model = SensorModel::new(SensorConfig {
        range_mode: RangeMode::Cm80,
        ..SensorConfig::default()
    })
    .unwrap();
    let mut reader =
        CarmenReader::open(&path, CarmenConfig::default()).expect("open the Intel log");
    // The grid's evidence is set per update at 37.5 Hz; the log's rate comes from its first
    // scans (the median interval), and the grid is scaled to keep the evidence per second.
    let mut head = Vec::new();
    for rec in reader.by_ref() {
        if let Ok(LogRecord::Scan(s)) = rec {
            head.push(s);
            if head.len() == 101 {
                break;
            }
        }
    }
    let mut dt: Vec<f64> = head.windows(2).map(|w| w[1].stamp - w[0].stamp).collect();
    dt.sort_by(f64::total_cmp);
    let rate = 1.0 / dt[dt.len() / 2];
    eprintln!("Intel: {rate:.2} scans per second");
    let mut scan = Scan::with_capacity(361);
    let mut grid = FuzzyGrid::new(GridConfig::default().scaled_to_rate(rate)).unwrap();
    let mut with = Extractor::new(ExtractorConfig::default(), 361).unwrap();
    let mut without = Extractor::new(ExtractorConfig::baseline(), 361).unwrap();
    let mut out = SegmentBuffer::with_capacity(128);
    let (mut cw, mut cb) = (Counts::default(), Counts::default());
    let mut errors = 0;
    let records = head
        .into_iter()
        .map(|s| Ok(LogRecord::Scan(s)))
        .chain(reader);
    for rec in records {
        let Ok(LogRecord::Scan(s)) = rec else {
            errors += usize::from(rec.is_err());
            continue;
        };
        let pose = s.logged_pose.or(s.odom).expect("FLASER lines carry a pose");
        scan.fill_from_ranges(
            &model,
            &s.laser_offset,
            &s.ranges,
            s.angle_min,
            s.angle_increment,
            s.stamp,
        )
        .expect("a 180-beam scan");
        grid.update(&scan, &pose).expect("grid update");
        for (fsg, ex, c) in [(true, &mut with, &mut cw), (false, &mut without, &mut cb)] {
            let st = ex
                .extract(&scan, fsg.then_some((&grid, &pose)), &mut out)
                .expect("extraction");
            assert_eq!(st.lost, 0);
            c.scans += 1;
            c.with_segments += usize::from(!out.is_empty());
            for seg in out.as_slice() {
                c.segments += 1;
                c.length += seg.length();
                c.longest = c.longest.max(seg.length());
                let cov = seg.covariance;
                assert!(
                    cov[(0, 0)] > 0.0 && cov[(1, 1)] > 0.0 && cov.iter().all(|v| v.is_finite())
                );
                assert!(seg.location.is_finite() && seg.length() >= 0.15 && seg.points >= 5);
                // The sensor sees the free side.
                assert!(seg.signed_distance(&s.laser_offset.translation()) > 0.0);
            }
        }
    }
    eprintln!("Intel: {errors} unreadable lines; with FSG {cw:?}; baseline {cb:?}");
    for c in [&cw, &cb] {
        let per_scan = c.segments as f64 / c.scans as f64;
        let mean_len = c.length / c.segments as f64;
        eprintln!("  {per_scan:.2} segments per scan, mean length {mean_len:.2} m");
        assert!(c.scans > 10_000, "the whole log: {c:?}");
        assert!(
            (2.0..40.0).contains(&per_scan),
            "{per_scan} segments per scan"
        );
        assert!((0.3..5.0).contains(&mean_len), "mean length {mean_len} m");
        assert!(c.longest < 30.0, "longest {} m", c.longest);
    }
    assert!(cb.with_segments as f64 > 0.95 * cb.scans as f64);
    assert!(cw.with_segments as f64 > 0.8 * cw.scans as f64);
    // The filter only removes points.
    assert!(cw.segments <= cb.segments);
}
