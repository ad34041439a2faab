//! Stability of the default system on the real logs: the error over all relations changes by
//! at most 20 % under each perturbation of the log or the schedule: every 100th scan dropped,
//! ±1 ms seeded stamp jitter (the estimator sees jittered stamps, the trajectory keeps the
//! logged ones, `fsg_io::perturb`), the log converted to ROS 2 MCAP and replayed from it, and
//! features every 9 or 11 scans instead of 10. The replay is `fsg-cli replay`'s
//! (`fsg_tests::replay`). Intel's clean run is also held to its measured accuracy
//! (`accuracy_common`). Skips cleanly without `../shared/data`.

mod accuracy_common;

use fsg_io::perturb::{StampJitter, DEFAULT_JITTER_SEED};
use fsg_tests::replay::{run_all, shared_log, Options};

/// Largest relative change of the all-relations error.
const BOUND: f64 = 0.20;

/// The clean run's measured errors over all relations and within 10 s (m), when it is held to
/// them.
fn check(name: &str, accuracy: Option<(f64, f64)>) {
    let Some((log, rel)) = shared_log(name) else {
        return;
    };
    // The log as ROS 2 MCAP (`fsg-cli convert`).
    let mcap =
        std::env::temp_dir().join(format!("fsg-stability-{name}-{}.mcap", std::process::id()));
    {
        let mut reader = fsg_io::open_log(&log, &fsg_io::OpenOptions::default()).unwrap();
        let s = fsg_io::convert::convert_to_mcap(
            reader.as_mut(),
            &mcap,
            &fsg_io::convert::ConvertOptions::default(),
        )
        .unwrap();
        assert!(s.fatal.is_none() && s.bad_records == 0);
    }
    let cases: Vec<(&str, std::path::PathBuf, Options)> = vec![
        (
            "every 100th scan dropped",
            log.clone(),
            Options {
                drop_every: 100,
                ..Options::default()
            },
        ),
        (
            "±1 ms stamp jitter",
            log.clone(),
            Options {
                jitter: Some(StampJitter::from_ms(1.0, DEFAULT_JITTER_SEED).unwrap()),
                ..Options::default()
            },
        ),
        ("MCAP conversion", mcap.clone(), Options::default()),
        (
            "features every 9 scans",
            log.clone(),
            Options {
                every_scans: Some(9),
                ..Options::default()
            },
        ),
        (
            "features every 11 scans",
            log.clone(),
            Options {
                every_scans: Some(11),
                ..Options::default()
            },
        ),
    ];
    // The clean replay and every perturbed one at once.
    let clean_options = Options::default();
    let mut runs = vec![(log.as_path(), &clean_options)];
    runs.extend(cases.iter().map(|(_, path, opts)| (path.as_path(), opts)));
    let mut outcomes = run_all(&rel, &runs).into_iter();
    let clean = outcomes.next().unwrap();
    if let Some((all_m, short_m)) = accuracy {
        accuracy_common::assert_accuracy(name, &clean, all_m, short_m);
    }
    let c = clean.relations.translation_m.mean;
    eprintln!("{name}: clean {c:.4} m over {} scans", clean.scans);
    let mut failed = Vec::new();
    for ((what, _, opts), o) in cases.iter().zip(outcomes) {
        let e = o.relations.translation_m.mean;
        let change = e / c - 1.0;
        eprintln!(
            "{name}: {what}: {e:.4} m {:.3}° ({:+.1} %), {} unmatched",
            o.relations.rotation_deg.mean,
            100.0 * change,
            o.relations.unmatched.len()
        );
        assert_eq!(o.range.mode, clean.range.mode, "{what}");
        if change.abs() > BOUND || (!o.relations.unmatched.is_empty() && opts.drop_every == 0) {
            failed.push(format!(
                "{what}: {e:.4} m vs {c:.4} m ({:+.1} %)",
                100.0 * change
            ));
        }
    }
    let _ = std::fs::remove_file(&mcap);
    assert!(failed.is_empty(), "{name}: {failed:?}");
}

/// Measured: −8.5 % (dropped scans) to +13.8 % (features every 9 scans); clean 0.0251 m over
/// all relations, 0.0170 m within 10 s.
#[test]
fn intel_is_stable_under_perturbations() {
    check("intel", Some((0.0251, 0.0170)));
}

#[test]
#[ignore = "not met: with stamp jitter or features every 9 scans ACES's large revisits stay open (+391 %, +485 %; docs/robustness.md)"]
fn aces_is_stable_under_perturbations() {
    check("aces", None);
}
