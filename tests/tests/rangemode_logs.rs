//! The range mode and no-return value of a log inferred from its ranges
//! (`fsg_io::rangemode`), on CARMEN logs written from the simulator (LMS 200 in the 8 m mode,
//! with its error codes as a CARMEN writer passes them on, or replaced by a writer's cap) and on
//! the real logs of `../shared/data` (skipped without them); and the range noise of those logs
//! measured on their own scan matches (`fsg_io::noise`).

use fsg_core::sensor::RangeMode;
use fsg_io::carmen::{CarmenConfig, CarmenReader};
use fsg_io::rangemode::{infer, Basis, RangeModeInference, PROBE_SCANS};
use fsg_io::record::{LogRecord, ScanRecord};
use fsg_sim::{Frame, Scenario, Simulator};

/// The first `PROBE_SCANS` scans of a CARMEN text.
fn scans_of(text: &str) -> Vec<ScanRecord> {
    CarmenReader::new(text.as_bytes(), CarmenConfig::default())
        .unwrap()
        .filter_map(|r| match r {
            Ok(LogRecord::Scan(s)) => Some(s),
            _ => None,
        })
        .take(PROBE_SCANS)
        .collect()
}

/// `corridor-people` (LMS 200, 8 m mode, 0.5°) as a CARMEN log of `FLASER` lines: each value
/// word in metres (mm → m, three decimals, error codes included), or with a writer's `cap`:
/// every range at most the cap, every error code the cap.
fn simulated_carmen(cap: Option<f64>) -> String {
    let sc = Scenario::preset("corridor-people").unwrap();
    let mode = sc.sensor.range_mode;
    assert_eq!(mode, RangeMode::Mm8, "the paper's setting");
    let mut sim = Simulator::new(sc, 3);
    let mut f = Frame::default();
    let mut text = String::new();
    let mut codes = 0;
    for _ in 0..PROBE_SCANS {
        assert!(sim.next_frame(&mut f));
        let ranges: Vec<String> = f
            .words
            .iter()
            .map(|&w| {
                let v = w & mode.distance_mask();
                if v >= mode.first_error_code() {
                    codes += 1;
                    if let Some(c) = cap {
                        return format!("{c:.3}");
                    }
                }
                let r = f64::from(v) * mode.unit_mm() * 1e-3;
                format!("{:.3}", cap.map_or(r, |c| r.min(c)))
            })
            .collect();
        let o = f.odometry;
        text.push_str(&format!(
            "FLASER {} {} {o} {o} {t:.6} sim {t:.6}\n",
            ranges.len(),
            ranges.join(" "),
            o = format_args!("{:.6} {:.6} {:.6}", o.x, o.y, o.phi),
            t = 1000.0 + f.stamp,
        ));
    }
    assert!(
        codes > 1000,
        "the corridor is longer than 8 m: {codes} codes"
    );
    text
}

fn show(name: &str, i: &RangeModeInference) {
    eprintln!(
        "{name}: {:?} {:?} no-return {:?}: {}",
        i.mode,
        i.basis,
        i.no_return.map(|n| n.threshold_decimal_m()),
        i.reason
    );
}

#[test]
fn an_8m_log_with_error_codes_is_mm8() {
    let i = infer(&scans_of(&simulated_carmen(None)));
    show("simulated, codes", &i);
    assert_eq!(i.mode, RangeMode::Mm8);
    assert_eq!(i.basis, Basis::ErrorCode);
    assert_eq!(i.no_return.unwrap().threshold_decimal_m(), 8.183);
    assert!(i.valid_max_m.unwrap() < 8.183);
}

#[test]
fn an_8m_log_with_a_writer_cap_marks_the_cap() {
    let i = infer(&scans_of(&simulated_carmen(Some(8.0))));
    show("simulated, capped at 8 m", &i);
    assert_eq!(i.mode, RangeMode::Mm8);
    assert_eq!(i.basis, Basis::WriterCap);
    assert_eq!(i.no_return.unwrap().threshold_decimal_m(), 8.0);
}

/// The first scans of a shared log, when present.
fn shared(name: &str) -> Option<Vec<ScanRecord>> {
    let p = fsg_tests::shared_data(&format!("{name}/{name}.clf.bz2"))?;
    Some(
        CarmenReader::open(&p, CarmenConfig::default())
            .unwrap()
            .filter_map(|r| match r {
                Ok(LogRecord::Scan(s)) => Some(s),
                _ => None,
            })
            .take(PROBE_SCANS)
            .collect(),
    )
}

#[test]
fn real_logs_have_the_modes_and_no_returns_their_values_say() {
    // Intel: 81.83 m codes (cm mode); MIT CSAIL: 81.91 m codes; ACES: a writer's 50.00 m.
    for (name, basis, no_return) in [
        ("intel", Basis::ErrorCode, 81.83),
        ("mit-csail", Basis::ErrorCode, 81.83),
        ("aces", Basis::WriterCap, 50.0),
    ] {
        let Some(scans) = shared(name) else { continue };
        let i = infer(&scans);
        show(name, &i);
        assert_eq!(i.mode, RangeMode::Cm80, "{name}");
        assert_eq!(i.basis, basis, "{name}");
        assert_eq!(
            i.no_return.unwrap().threshold_decimal_m(),
            no_return,
            "{name}"
        );
        assert!(i.valid_max_m.unwrap() < no_return - 1.0, "{name}");
    }
}

#[test]
fn real_logs_have_the_range_noise_their_matches_show() {
    // Intel's ranges are as noisy as the model says; ACES's sit on a 5 cm grid (σ ≈ 14 mm of
    // rounding alone, against the model's 5 mm); MIT CSAIL lies between. With and without the
    // wheels as the guess of the matches, the same factor.
    for (name, lo, hi) in [
        ("intel", 1.0, 1.2),
        ("mit-csail", 1.4, 2.2),
        ("aces", 2.4, 3.6),
    ] {
        let Some(scans) = shared(name) else { continue };
        let range = infer(&scans);
        let sensor = fsg_core::SensorConfig {
            range_mode: range.mode,
            ..fsg_core::PipelineConfig::hierarchical().sensor
        };
        let wlsm = fsg_core::PipelineConfig::hierarchical().wlsm;
        for use_odometry in [true, false] {
            let n = fsg_io::noise::infer(&scans, &sensor, &wlsm, range.no_return, use_odometry);
            eprintln!("{name} (odometry {use_odometry}): {}", n.reason);
            assert!(
                (lo..=hi).contains(&n.scale),
                "{name} (odometry {use_odometry}): scale {:.3} outside [{lo}, {hi}]: {}",
                n.scale,
                n.reason
            );
        }
    }
}
