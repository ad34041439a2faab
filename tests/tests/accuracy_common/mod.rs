//! The accuracy check shared by the real-log tests: a clean run's errors held to the figures of
//! `docs/accuracy.md` with a margin of 10 % (a loop closing that comes out another way moves the
//! all-relations figure by a few per cent; a broken revisit or a heading error of the front end
//! moves it by far more).

use fsg_tests::replay::Outcome;

/// Margin over the measured figure.
const MARGIN: f64 = 1.10;

/// Checks a clean run of `name`: every relation finds its scans, and the mean translation
/// errors over all relations and within 10 s are at most 10 % above `all_m` and `short_m` (m).
pub fn assert_accuracy(name: &str, o: &Outcome, all_m: f64, short_m: f64) {
    let r = &o.relations;
    eprintln!(
        "{name}: all {:.4} m {:.3}°, within 10 s {:.4} m",
        r.translation_m.mean, r.rotation_deg.mean, r.short_translation_m.mean
    );
    assert!(r.unmatched.is_empty(), "every relation finds its scans");
    assert!(
        r.translation_m.mean <= MARGIN * all_m,
        "{name}: all relations {:.4} m > {MARGIN} × {all_m} m",
        r.translation_m.mean
    );
    assert!(
        r.short_translation_m.mean <= MARGIN * short_m,
        "{name}: within 10 s {:.4} m > {MARGIN} × {short_m} m",
        r.short_translation_m.mean
    );
}
