//! The default system's accuracy on ACES over all relations and within 10 s
//! (`accuracy_common`). Intel's is checked on the clean run of `accuracy_stability.rs`. The
//! replay is `fsg-cli replay`'s (`fsg_tests::replay`). Skips cleanly without `../shared/data`.

mod accuracy_common;

use fsg_tests::replay::{run, shared_log, Options};

/// Measured: 0.0401 m over all relations, 0.0374 m within 10 s.
#[test]
fn aces_holds_its_measured_accuracy() {
    let Some((log, rel)) = shared_log("aces") else {
        return;
    };
    let o = run(&log, &rel, &Options::default());
    accuracy_common::assert_accuracy("aces", &o, 0.0401, 0.0374);
}
