//! CARMEN reader: small logs written here, compressed variants, malformed input, and the
//! real Intel log when the shared data is present.

mod common;

use std::io::Write;

use fsg_io::carmen::{CarmenConfig, CarmenErrorKind, CarmenReader, TimestampStyle};
use fsg_io::{open_log, LogRecord, OpenOptions, ScanSource};

const SMALL: &str = "\
# message_name [message contents] ipc_timestamp ipc_hostname logger_timestamp
PARAM robot_frontlaser_offset 0.25 nohost 0
PARAM some_other_param 7 nohost 0
ODOM 1.000000 2.000000 0.500000 0.300000 -0.100000 0.000000 1000.500000 nohost 0.010000
FLASER 4 1.00 2.50 81.83 81.91 1.1 2.1 0.5 1.0 2.0 0.5 1000.600000 nohost 0.110000
RLASER 2 3.00 4.00 0 0 0 0 0 0 1000.700000 nohost 0.210000
SYNC tag 1000.8 nohost 0.3

TRUEPOS 1 2 3 4 5 6 1000.9 nohost 0.4
ROBOTLASER1 0 -1.5 3.0 0.017453 81.9 0.01 0 3 1.0 2.0 3.0 3 10 20 30 \
1.2 2.0 0.5 1.0 2.0 0.5 0.1 0.2 0.3 0.4 0.5 1001.000000 nohost 0.500000
ROBOTLASER1 0 -1.5 3.0 0.017453 81.9 0.01 0 3 1.0 2.0 3.0 \
1.0 2.0 0.5 1.0 2.0 0.5 0.1 0.2 0.3 0.4 0.5 1001.100000 nohost 0.600000
RAWLASER2 0 -0.5 1.0 0.5 30 0.01 0 3 1 2 3 0 1001.2 nohost 0.7
FOO 1 2 3 1001.3 nohost 0.8
";

fn records(text: &str) -> Vec<LogRecord> {
    CarmenReader::new(text.as_bytes(), CarmenConfig::default())
        .unwrap()
        .map(|r| r.unwrap())
        .collect()
}

#[test]
fn every_message_type_is_read() {
    let mut reader = CarmenReader::new(SMALL.as_bytes(), CarmenConfig::default()).unwrap();
    let recs: Vec<LogRecord> = reader.by_ref().map(|r| r.unwrap()).collect();
    assert_eq!(recs.len(), 6);

    let LogRecord::Odometry(o) = &recs[0] else {
        panic!("odom first")
    };
    assert_eq!(o.stamp, 1000.5);
    assert_eq!(o.logger_stamp, Some(0.01));
    assert_eq!((o.pose.x, o.pose.y, o.pose.phi), (1.0, 2.0, 0.5));
    assert_eq!((o.tv, o.rv), (Some(0.3), Some(-0.1)));

    let LogRecord::Scan(f) = &recs[1] else {
        panic!("flaser")
    };
    assert_eq!(f.source, ScanSource::FrontLaser);
    assert_eq!(f.ranges, vec![1.0, 2.5, 81.83, 81.91]);
    assert_eq!(f.stamp, 1000.6);
    assert_eq!(f.logger_stamp, Some(0.11));
    assert_eq!(f.logged_pose.unwrap().x, 1.1);
    assert_eq!(f.odom.unwrap().x, 1.0);
    assert_eq!(f.laser_offset.x, 0.25, "from PARAM robot_frontlaser_offset");
    // The LMS no-return codes are kept but are not valid ranges.
    assert_eq!(f.valid_count(), 2);
    assert!(!f.is_valid_range(81.83) && !f.is_valid_range(81.91) && f.is_valid_range(81.8));
    // 4 beams: a 180° span (no LMS raster for 4 beams).
    assert!((f.angle_min + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert!((f.angle_increment - std::f64::consts::PI / 3.0).abs() < 1e-12);

    let LogRecord::Scan(r) = &recs[2] else {
        panic!("rlaser")
    };
    assert_eq!(r.source, ScanSource::RearLaser);
    assert_eq!(r.ranges.len(), 2);

    let LogRecord::Scan(n) = &recs[3] else {
        panic!("robotlaser")
    };
    assert_eq!(n.source, ScanSource::RobotLaser(1));
    assert_eq!(n.ranges, vec![1.0, 2.0, 3.0]);
    assert_eq!(n.intensities, vec![10.0, 20.0, 30.0]);
    assert_eq!(n.range_max, 81.9);
    assert_eq!(n.angle_min, -1.5);
    assert_eq!(n.angle_increment, 0.017453);
    // laser at (1.2, 2.0, 0.5) and robot at (1.0, 2.0, 0.5): 0.2 m ahead along the heading.
    assert!((n.laser_offset.x - 0.2 * 0.5f64.cos()).abs() < 1e-12);
    assert!((n.laser_offset.y + 0.2 * 0.5f64.sin()).abs() < 1e-12);
    assert!(n.laser_offset.phi.abs() < 1e-12);
    assert_eq!(n.odom.unwrap().x, 1.0);

    // The same message without num_remissions.
    let LogRecord::Scan(n2) = &recs[4] else {
        panic!("robotlaser")
    };
    assert_eq!(n2.ranges, vec![1.0, 2.0, 3.0]);
    assert!(n2.intensities.is_empty());
    assert_eq!(n2.stamp, 1001.1);

    let LogRecord::Scan(raw) = &recs[5] else {
        panic!("rawlaser")
    };
    assert_eq!(raw.source, ScanSource::RawLaser(2));
    assert_eq!(raw.odom, None);
    assert_eq!(raw.ranges, vec![1.0, 2.0, 3.0]);

    let s = reader.summary();
    assert_eq!((s.scans, s.odometry, s.errors), (5, 1, 0));
    assert_eq!(s.skipped.get("FOO"), Some(&1));
    assert_eq!(s.skipped.get("SYNC"), Some(&1));
    assert_eq!(s.skipped.get("TRUEPOS"), Some(&1));
    assert_eq!(s.skipped.get("PARAM"), Some(&1));
    assert_eq!(reader.timestamp_style(), Some(TimestampStyle::Float));
}

#[test]
fn integer_timestamp_style() {
    let text = "FLASER 2 1.0 2.0 0 0 0 0 0 0 976052857 host 337284\n";
    let mut reader = CarmenReader::new(text.as_bytes(), CarmenConfig::default()).unwrap();
    let LogRecord::Scan(s) = reader.next().unwrap().unwrap() else {
        panic!()
    };
    assert!((s.stamp - 976052857.337284).abs() < 1e-6);
    assert_eq!(s.logger_stamp, None);
    assert_eq!(reader.timestamp_style(), Some(TimestampStyle::Integer));
}

#[test]
fn malformed_lines_give_numbered_errors_and_reading_goes_on() {
    let text = "\
ODOM 1 2 3 4 5 6 7 h 8
FLASER 3 1.0 2.0 0 0 0 0 0 0 10 h 1
FLASER 2 1.0 abc 0 0 0 0 0 0 10 h 1
ODOM 1 nan 3 4 5 6 7 h 8
ODOM 1 2 3 4 5 6 x h 8
FLASER 99999999999999999999999 1
ROBOTLASER1 0 0 1 0.1 10 0 0 5 1 2
ODOM 1 2 3 4 5 6 9 h 10
";
    let res: Vec<_> = CarmenReader::new(text.as_bytes(), CarmenConfig::default())
        .unwrap()
        .with_path("bad.clf")
        .collect();
    assert_eq!(res.len(), 8);
    assert!(res[0].is_ok() && res[7].is_ok());
    let errs: Vec<_> = res[1..7].iter().map(|r| r.as_ref().unwrap_err()).collect();
    assert_eq!(
        errs.iter().map(|e| e.line).collect::<Vec<_>>(),
        vec![2, 3, 4, 5, 6, 7]
    );
    assert!(matches!(
        errs[0].kind,
        CarmenErrorKind::FieldCount {
            expected: 14,
            found: 13,
            ..
        }
    ));
    assert!(matches!(
        errs[1].kind,
        CarmenErrorKind::BadNumber { field: "range", .. }
    ));
    assert!(matches!(
        errs[2].kind,
        CarmenErrorKind::NotFinite { field: "y" }
    ));
    assert!(matches!(
        errs[3].kind,
        CarmenErrorKind::BadNumber {
            field: "ipc_timestamp",
            ..
        }
    ));
    assert!(matches!(
        errs[4].kind,
        CarmenErrorKind::BadNumber {
            field: "num_readings",
            ..
        }
    ));
    assert!(matches!(errs[5].kind, CarmenErrorKind::FieldCount { .. }));
    let msg = errs[1].to_string();
    assert!(msg.starts_with("bad.clf:3: "), "{msg}");
}

#[test]
fn garbage_never_panics() {
    // Deterministic pseudo-random lines built from CARMEN-like tokens and raw bytes.
    let words = [
        "FLASER",
        "RLASER",
        "ROBOTLASER1",
        "RAWLASER1",
        "ODOM",
        "PARAM",
        "1",
        "0",
        "-3",
        "2.5",
        "nan",
        "inf",
        "1e309",
        "host",
        "\u{00e9}",
        "181",
        "#",
    ];
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut bytes = Vec::new();
    for _ in 0..3000 {
        let n = (next() % 30) as usize;
        for _ in 0..n {
            let r = next();
            if r % 11 == 0 {
                bytes.push((r >> 8) as u8);
            } else {
                bytes.extend_from_slice(words[(r >> 16) as usize % words.len()].as_bytes());
            }
            bytes.push(b' ');
        }
        bytes.push(b'\n');
    }
    let reader = CarmenReader::new(&bytes[..], CarmenConfig::default()).unwrap();
    let mut n = 0;
    for r in reader {
        n += 1;
        if let Ok(LogRecord::Scan(s)) = r {
            assert!(s.stamp.is_finite() && s.angle_increment.is_finite());
        }
    }
    assert!(n > 0);
}

#[test]
fn long_line_is_an_error_not_a_huge_buffer() {
    let mut text = String::from("ODOM 1 2 3 4 5 6 7 h 8\nFLASER ");
    text.push_str(&"1.0 ".repeat(400_000));
    text.push_str("\nODOM 1 2 3 4 5 6 9.0 h 10.0\n");
    let res: Vec<_> = CarmenReader::new(text.as_bytes(), CarmenConfig::default())
        .unwrap()
        .collect();
    assert_eq!(res.len(), 3);
    assert_eq!(
        res[1].as_ref().unwrap_err().kind,
        CarmenErrorKind::LineTooLong
    );
    assert_eq!(res[2].as_ref().unwrap().stamp(), 9.0);
}

#[test]
fn compressed_logs_are_read_transparently_and_truncation_is_reported() {
    let dir = common::temp_dir("carmen-compressed");
    let plain = records(SMALL);

    let bz = dir.join("small.clf.bz2");
    let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::best());
    enc.write_all(SMALL.as_bytes()).unwrap();
    let bz_bytes = enc.finish().unwrap();
    std::fs::write(&bz, &bz_bytes).unwrap();

    // gzip, under a misleading name: the magic bytes decide.
    let gz = dir.join("small.clf");
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(SMALL.as_bytes()).unwrap();
    std::fs::write(&gz, enc.finish().unwrap()).unwrap();

    for p in [&bz, &gz] {
        let got: Vec<LogRecord> = CarmenReader::open(p, CarmenConfig::default())
            .unwrap()
            .map(|r| r.unwrap())
            .collect();
        assert_eq!(got, plain, "{}", p.display());
        let mut log = open_log(p, &OpenOptions::default()).unwrap();
        assert_eq!(log.by_ref().filter(|r| r.is_ok()).count(), plain.len());
        assert_eq!(log.summary().scans, 5);
    }

    // A truncated archive: an IO error naming the file, at the end, never a panic.
    let cut = dir.join("cut.clf.bz2");
    std::fs::write(&cut, &bz_bytes[..bz_bytes.len() / 2]).unwrap();
    let res: Vec<_> = CarmenReader::open(&cut, CarmenConfig::default())
        .unwrap()
        .collect();
    let last = res.last().unwrap().as_ref().unwrap_err();
    assert!(matches!(last.kind, CarmenErrorKind::Io(..)), "{last}");
    assert!(last.to_string().contains("cut.clf.bz2"));

    let missing = CarmenReader::open(&dir.join("none.clf"), CarmenConfig::default());
    let e = missing.err().unwrap();
    assert_eq!(e.line, 0);
    assert!(matches!(
        e.kind,
        CarmenErrorKind::Io(std::io::ErrorKind::NotFound, _)
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn invalid_configuration_is_rejected() {
    let cfg = CarmenConfig {
        old_style_range_max_m: f64::NAN,
        ..CarmenConfig::default()
    };
    assert!(cfg.validate().is_err());
    assert!(CarmenReader::new(&b""[..], cfg).is_err());
}

#[test]
fn intel_log() {
    let Some(path) = common::shared_data("intel/intel.clf.bz2") else {
        return;
    };
    let mut reader = CarmenReader::open(&path, CarmenConfig::default()).unwrap();
    let mut first = None;
    let mut stamps = Vec::new();
    let (mut beams, mut invalid, mut code) = (0usize, 0usize, 0usize);
    let (mut prev, mut backwards) = (f64::NEG_INFINITY, 0usize);
    for r in reader.by_ref() {
        if let LogRecord::Scan(s) = r.unwrap() {
            assert_eq!(s.ranges.len(), 180);
            backwards += usize::from(s.stamp < prev);
            prev = s.stamp;
            beams += s.ranges.len();
            invalid += s.ranges.len() - s.valid_count();
            code += s.ranges.iter().filter(|&&r| r == 81.83).count();
            stamps.push(s.stamp);
            if first.is_none() {
                first = Some(s);
            }
        }
    }
    let s = reader.summary();
    assert_eq!(s.scans, 13_631);
    assert_eq!(s.odometry, 26_915);
    assert_eq!(s.errors, 0);
    assert_eq!(reader.timestamp_style(), Some(TimestampStyle::Float));
    // The log is in logging order, not ipc-time order: near its end 631 scans carry an
    // ipc_timestamp earlier than the scan before (checked with awk); stamps are kept as logged.
    assert_eq!(backwards, 631);
    let f = first.unwrap();
    assert_eq!(f.stamp, 976052857.337530);
    assert_eq!(f.logger_stamp, Some(0.000246));
    assert_eq!(&f.ranges[..3], &[1.07, 1.07, 1.08]);
    assert_eq!(f.odom.unwrap().phi, -0.002458);
    // "81.83 marks no return (2.8 % of readings)" (formats.md §5.2); every invalid one is a code.
    let frac = code as f64 / beams as f64;
    assert!((0.025..0.031).contains(&frac), "{frac}");
    // In this log the only invalid readings are the code itself.
    assert_eq!(invalid, code);
    // Every relation of the benchmark refers to a scan stamp (formats.md §10.3).
    if let Some(rel) = common::shared_data("intel/intel.relations") {
        let text = std::fs::read_to_string(rel).unwrap();
        stamps.sort_by(f64::total_cmp);
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            for t in line.split_whitespace().take(2) {
                let t: f64 = t.parse().unwrap();
                let i = stamps.partition_point(|&s| s < t - 1e-5);
                assert!(i < stamps.len() && (stamps[i] - t).abs() < 1e-5, "{t}");
            }
        }
    }
}

/// The format is told from the content, with the name as a hint: no CARMEN line errors for
/// a file that is no CARMEN log.
#[test]
fn unknown_content_is_refused_at_open() {
    use fsg_io::input::InputErrorKind;
    use fsg_io::LogError;
    let dir = common::temp_dir("carmen-format");
    let garbage: Vec<u8> = (0..2000u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 11) as u8)
        .collect();
    let kind = |name: &str, bytes: &[u8]| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        match open_log(&p, &OpenOptions::default()) {
            Err(LogError::Input(e)) => e.kind,
            Err(e) => panic!("{name}: {e}"),
            Ok(_) => panic!("{name}: opened"),
        }
    };
    assert!(matches!(
        kind("x.mcap", &garbage),
        InputErrorKind::NotMcap { .. }
    ));
    assert!(matches!(
        kind("x.clf", &garbage),
        InputErrorKind::UnknownFormat { .. }
    ));
    let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::best());
    enc.write_all(&garbage).unwrap();
    let e = kind("x.clf.bz2", &enc.finish().unwrap());
    assert!(matches!(e, InputErrorKind::UnknownFormat { .. }), "{e:?}");
    // CARMEN text under any other name reads.
    let p = dir.join("small.log");
    std::fs::write(&p, SMALL).unwrap();
    let n = open_log(&p, &OpenOptions::default())
        .unwrap()
        .filter(|r| matches!(r, Ok(LogRecord::Scan(_))))
        .count();
    assert!(n > 0);
}
