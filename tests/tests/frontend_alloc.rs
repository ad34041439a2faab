//! Zero allocation: after construction and a warm-up, FSG update + clustering + IEPF + fit of
//! a scan allocate nothing (a counting global allocator, on `corridor-people` scans with people
//! and mixed pixels, in both the FSG and the baseline configuration).

mod frontend_common;

use frontend_common::SimScans;
use fsg_core::frontend::grid::{FuzzyGrid, GridConfig};
use fsg_core::{Extractor, ExtractorConfig, Pose2, Scan, SegmentBuffer};
use fsg_sim::Scenario;

#[global_allocator]
static GLOBAL: fsg_tests::CountingAllocator = fsg_tests::CountingAllocator;

#[test]
fn fsg_update_clustering_and_extraction_allocate_nothing_per_scan() {
    let scenario = Scenario::preset("corridor-people").expect("preset");
    let mut scans = SimScans::new(scenario, 7);
    // Scans from the middle of the run, with people in view, prepared before counting.
    let mut prepared: Vec<(Scan, Pose2)> = Vec::new();
    while scans.next() {
        if scans.frame.index >= 400 && scans.frame.index % 3 == 0 {
            prepared.push((scans.scan.clone(), scans.frame.true_pose));
        }
        if prepared.len() == 120 {
            break;
        }
    }
    let n = prepared[0].0.capacity();
    let mut grid = FuzzyGrid::new(GridConfig::default()).unwrap();
    let mut with = Extractor::new(ExtractorConfig::default(), n).unwrap();
    let mut without = Extractor::new(ExtractorConfig::baseline(), n).unwrap();
    let mut out = SegmentBuffer::with_capacity(64);
    let mut segments = 0;
    let mut process = |scans: &[(Scan, Pose2)], segments: &mut usize| {
        for (scan, pose) in scans {
            grid.update(scan, pose).unwrap();
            with.extract(scan, Some((&grid, pose)), &mut out).unwrap();
            *segments += out.len();
            without.extract(scan, None, &mut out).unwrap();
            *segments += out.len();
        }
    };
    process(&prepared[..20], &mut segments);
    let before = fsg_tests::allocations();
    process(&prepared[20..], &mut segments);
    let after = fsg_tests::allocations();
    assert!(before > 0, "the counter counts (construction allocated)");
    assert!(segments > 500, "the scans give segments: {segments}");
    assert_eq!(
        after - before,
        0,
        "allocations during {} scans",
        prepared.len() - 20
    );
}
