//! `Pipeline::last_scan` is the scan of the last step for every role: a feature scan, which the
//! pipeline keeps aside until the next scan bridges it, included (the outputs write each scan's
//! ranges from it).

use fsg_core::{Pipeline, PipelineConfig};
use fsg_sim::{Frame, Scenario, Simulator};

#[test]
fn last_scan_is_the_scan_just_stepped_feature_scans_included() {
    let scenario = Scenario::preset("corridor-people").unwrap();
    for config in [PipelineConfig::paper(), PipelineConfig::hierarchical()] {
        let mut pipeline = Pipeline::new(scenario.configure(config)).unwrap();
        let mut sim = Simulator::new(scenario.clone(), 1);
        let mut frame = Frame::default();
        let mut feature_scans = 0;
        for _ in 0..60 {
            assert!(sim.next_frame(&mut frame));
            let out = pipeline
                .step_words(&frame.words, frame.stamp, Some(frame.odometry))
                .unwrap();
            let scan = pipeline.last_scan();
            assert_eq!(scan.stamp, frame.stamp, "scan {}", pipeline.scans() - 1);
            assert_eq!(scan.ranges_f32().count(), frame.words.len());
            // A feature scan leaves no estimate of its own in its step's output.
            let index = pipeline.scans() - 1;
            if !out.finished().any(|e| e.index == index) {
                feature_scans += 1;
            }
        }
        assert!(feature_scans >= 5, "{feature_scans} feature scans in 60");
    }
}
