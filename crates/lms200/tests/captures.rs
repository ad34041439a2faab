//! The real LMS 200 captures of `shared/data/lms200` (`lms200-protocol.md` §11.3): every
//! telegram decodes with a valid CRC to the documented values; the corrupt-and-resync cases and
//! the wrong-baud noise give the documented results. Skipped when the shared data is absent.

mod common;
use common::{hex, shared_data};
use lms200::capture::{decode_capture, CaptureItem, CaptureOptions};
use lms200::command::{Baud, Command, Resolution, ScanAngle, Variant};
use lms200::config::{MeasuringMode, Units};
use lms200::reply::{ErrorCode, Reply, Severity};
use lms200::{Decoder, Direction, Event, Telegram};
use std::collections::BTreeMap;

/// Lines `source<TAB>…<TAB>hex` of a shared text file (comments skipped).
fn rows(rel: &str) -> Option<Vec<Vec<String>>> {
    let p = shared_data(rel)?;
    let text = std::fs::read_to_string(p).expect("readable");
    Some(
        text.lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .map(|l| l.split('\t').map(str::to_owned).collect())
            .collect(),
    )
}

#[test]
fn every_real_device_telegram_decodes() {
    let Some(rows) = rows("lms200/rx_frames_crc_ok.txt") else {
        return;
    };
    let mut counts = BTreeMap::new();
    let (mut no_echo, mut snr, mut overflow, mut max_valid) = (0, 0, 0, 0u16);
    let mode = MeasuringMode::Bits14FieldsAb; // the captured device's mode (F4h below)
    for row in &rows {
        let bytes = hex(row.last().unwrap());
        let t = Telegram::parse(&bytes, Direction::Reply).expect("CRC-valid telegram");
        assert_eq!(t.as_bytes().len(), bytes.len());
        let r = Reply::parse(&t).unwrap_or_else(|e| panic!("{}: {e}", row[0]));
        assert_eq!(r.lms_address, 0);
        assert!(
            matches!(r.status.0, 0x10 | 0x11),
            "status {:02X}",
            r.status.0
        );
        *counts.entry(t.code()).or_insert(0) += 1;
        match r.reply {
            Reply::Values(m) => {
                assert_eq!(
                    (m.len(), m.units, m.partial, m.realtime),
                    (361, Units::Millimetres, None, None)
                );
                for v in m.values(mode) {
                    match v.distance {
                        Ok(d) => max_valid = max_valid.max(d),
                        Err(ErrorCode::NoEcho) => no_echo += 1,
                        Err(ErrorCode::LowSignalToNoise) => snr += 1,
                        Err(ErrorCode::OperationOverflow) => overflow += 1,
                        Err(e) => panic!("unexpected code {e:?}"),
                    }
                }
            }
            Reply::ModeChange { result } => assert_eq!(result, 0),
            Reply::Status(s) => {
                assert_eq!(s.software_version(), b"V02.19 ");
                assert!(matches!(s.operating_mode(), 0x00 | 0x24 | 0x25));
                assert_eq!(s.serial(), b"05270497");
                assert_eq!(s.motor_us_per_90th(), 148);
                assert_eq!(s.measuring_mode(), 4);
                assert_eq!(s.variant(), Some(Variant::default()));
                assert_eq!(s.baud(), Some(Baud::B38400));
                assert_eq!(s.permanent_baud(), 0);
                assert_eq!(s.address(), 0);
                assert_eq!(s.units(), Some(Units::Millimetres));
                assert!(s.laser_on());
                assert_eq!(s.boot_version(), b"V02.02 ");
            }
            Reply::Type(s) => assert_eq!(s, b"LMS200;S18063;V02.19 "),
            Reply::Config(c)
            | Reply::ConfigWritten {
                config: c,
                accepted: true,
            } => {
                assert_eq!(c.mode(), Some(MeasuringMode::Bits14FieldsAb));
                assert_eq!(c.unit(), Some(Units::Millimetres));
                assert_eq!(
                    (c.stop_threshold, c.multiple_evaluation, c.restart_mode),
                    (0x70, 2, 2)
                );
                assert_eq!(c.dazzle_evaluation, 2);
                assert!(!c.realtime_indices());
            }
            Reply::Errors(_) => {
                let e: Vec<_> = r.reply.error_entries().collect();
                assert_eq!(e.len(), 11);
                assert!(e[..10].iter().all(|x| x.historic && x.kind == 4));
                assert_eq!((e[0].number, e[1].number, e[9].number), (22, 49, 22));
                assert_eq!((e[10].historic, e[10].kind, e[10].number), (false, 1, 49));
                assert_eq!(r.status.severity(), Severity::Info);
            }
            other => panic!("unexpected reply {other:?}"),
        }
    }
    let want: BTreeMap<u8, i32> = [
        (0xB0, 892),
        (0xA0, 66),
        (0xB1, 24),
        (0xB2, 5),
        (0xBA, 12),
        (0xF4, 12),
        (0xF7, 12),
    ]
    .into();
    assert_eq!(counts, want);
    // §7.4: 3FFFh ×2365, 3FFBh ×1008, 3FFDh ×41; the largest valid value is 10979 mm.
    assert_eq!((no_echo, snr, overflow, max_valid), (2365, 1008, 41, 10979));
}

#[test]
fn every_real_host_telegram_reencodes() {
    let Some(rows) = rows("lms200/tx_frames_unique.txt") else {
        return;
    };
    assert_eq!(rows.len(), 9);
    for row in &rows {
        let bytes = hex(row.last().unwrap());
        let t = Telegram::parse(&bytes, Direction::Request).expect("CRC-valid request");
        let c = Command::parse(&t).expect("known command");
        assert_eq!(c.encode(0).as_bytes(), &bytes[..], "{c:?}");
        if let Command::WriteConfig(cfg) = c {
            assert_eq!(cfg.mode(), Some(MeasuringMode::Bits14FieldsAb));
        }
    }
}

#[test]
fn single_telegram_files() {
    let Some(dir) = shared_data("lms200/bin") else {
        return;
    };
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_none_or(|e| e != "bin") {
            continue;
        }
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let bytes = std::fs::read(&p).unwrap();
        let t = Telegram::parse(&bytes, Direction::Reply).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(t.as_bytes().len(), bytes.len(), "{name}");
        let r = Reply::parse(&t).unwrap();
        assert_eq!(format!("{:02X}", t.code()), name[..2], "{name}");
        let want_status = if name.contains("status11") {
            0x11
        } else {
            0x10
        };
        assert_eq!(r.status.0, want_status, "{name}");
        if let Reply::Values(m) = r.reply {
            assert_eq!(m.len(), 361);
            let mode = MeasuringMode::Bits14FieldsAb;
            let has = |c: ErrorCode| m.values(mode).any(|v| v.distance == Err(c));
            if !name.contains("unknown_origin") {
                assert_eq!(
                    has(ErrorCode::LowSignalToNoise),
                    name.contains("3FFB"),
                    "{name}"
                );
                assert_eq!(
                    has(ErrorCode::OperationOverflow),
                    name.contains("3FFD"),
                    "{name}"
                );
                assert_eq!(has(ErrorCode::NoEcho), name.contains("3FFF"), "{name}");
            } else {
                // §7.5: 89 values have bit 13 set, none bits 14/15.
                assert_eq!(m.raw().filter(|w| w & 0x2000 != 0).count(), 89);
                assert_eq!(m.raw().filter(|w| w & 0xC000 != 0).count(), 0);
            }
        }
        n += 1;
    }
    assert_eq!(n, 25);
}

/// §9.3: rescanning recovers the embedded BAh at offsets 12, 13 and 16, and nothing else, from
/// the real truncated-B0h streams; the false header `02 80 02 00 02 42 00 40` is rejected.
#[test]
fn corrupt_and_resync_cases() {
    let Some(rows) = rows("lms200/corrupt_and_resync_cases.txt") else {
        return;
    };
    assert_eq!(rows.len(), 5);
    for row in &rows {
        let bytes = hex(row.last().unwrap());
        let want: Vec<(u64, u8, usize)> = row[2]
            .trim_start_matches("embedded_valid=[")
            .trim_end_matches(']')
            .split("), (")
            .filter(|s| !s.is_empty())
            .map(|s| {
                let f: Vec<&str> = s
                    .trim_matches(|c| c == '(' || c == ')')
                    .split(", ")
                    .collect();
                (
                    f[0].parse().unwrap(),
                    u8::from_str_radix(f[1].trim_matches('\''), 16).unwrap(),
                    f[2].parse().unwrap(),
                )
            })
            .collect();
        let mut got = Vec::new();
        let mut acks = Vec::new();
        let s = decode_capture(&bytes, &CaptureOptions::default(), |it| match it {
            CaptureItem::Telegram {
                offset,
                telegram,
                reply,
                ..
            } => {
                assert!(reply.is_ok());
                got.push((offset, telegram.code(), telegram.as_bytes().len()));
            }
            CaptureItem::Ack { offset } => acks.push(offset),
            _ => {}
        });
        assert_eq!(got, want, "{}", row[0]);
        // The ACK just before each recovered BAh (§9.4).
        for (off, _, _) in &want {
            assert!(acks.contains(&(off - 1)), "{}: ACK before the BAh", row[0]);
        }
        let accounted = s.stats.skipped_bytes
            + s.stats.acks
            + s.stats.naks
            + got.iter().map(|g| g.2 as u64).sum::<u64>();
        assert_eq!(accounted, bytes.len() as u64, "every byte accounted for");
    }
}

#[test]
fn wrong_baud_noise_has_no_telegram() {
    let Some(rows) = rows("lms200/wrong_baud_noise.txt") else {
        return;
    };
    assert_eq!(rows.len(), 4);
    for row in &rows {
        let bytes = hex(row.last().unwrap());
        assert!(bytes.len() > 7000);
        let mut dec = Decoder::default();
        dec.feed(&bytes, |e| {
            assert!(!matches!(e, Event::Telegram(_)), "{}", row[0])
        });
        assert!(dec.buffered() <= Decoder::CAPACITY);
        assert_eq!(dec.stats().telegrams, 0);
    }
}

/// The reconstructed stream decodes to exactly the recording's telegrams, in order, with one ACK
/// before every non-B0h reply — through the same function `fsg-cli decode` calls.
#[test]
fn reconstructed_stream_matches_the_recording() {
    let Some(path) = shared_data("lms200/stream_reconstructed_2017_Aug_04_23-22-04.bin") else {
        return;
    };
    let Some(rows) = rows("lms200/rx_frames_crc_ok.txt") else {
        return;
    };
    let want: Vec<Vec<u8>> = rows
        .iter()
        .filter(|r| r[0].contains("23;22;04"))
        .map(|r| hex(r.last().unwrap()))
        .collect();
    let bytes = std::fs::read(path).unwrap();
    let mut got = Vec::new();
    let mut acks_before_non_b0 = 0;
    let mut last_was_ack = false;
    let mut modes = Vec::new();
    let s = decode_capture(&bytes, &CaptureOptions::default(), |it| match it {
        CaptureItem::Telegram {
            telegram,
            reply,
            mode,
            ..
        } => {
            assert!(reply.is_ok());
            if telegram.code() != 0xB0 && last_was_ack {
                acks_before_non_b0 += 1;
            }
            if telegram.code() == 0xB0 {
                modes.push(mode);
            }
            got.push(telegram.as_bytes().to_vec());
            last_was_ack = false;
        }
        CaptureItem::Ack { .. } => last_was_ack = true,
        other => panic!("unexpected {other:?}"),
    });
    assert_eq!(got, want);
    assert_eq!(s.stats.crc_errors, 0);
    assert_eq!(s.stats.skipped_bytes, 0);
    let non_b0 = want.iter().filter(|t| t[4] != 0xB0).count();
    assert_eq!(acks_before_non_b0, non_b0);
    assert_eq!(s.stats.acks as usize, non_b0);
    // The measuring mode is picked up from the F4h before the scans.
    assert!(modes.iter().all(|m| *m == MeasuringMode::Bits14FieldsAb));
}

#[test]
fn variant_helpers() {
    let v = |angle, resolution| Variant { angle, resolution }.values();
    assert_eq!(v(ScanAngle::Deg180, Resolution::Deg1), 181);
    assert_eq!(v(ScanAngle::Deg180, Resolution::Half), 361);
    assert_eq!(v(ScanAngle::Deg100, Resolution::Deg1), 101);
    assert_eq!(v(ScanAngle::Deg100, Resolution::Half), 201);
    assert_eq!(v(ScanAngle::Deg100, Resolution::Quarter), 401);
}
