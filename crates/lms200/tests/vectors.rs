//! The test vectors of `lms200-protocol.md` §11.1 and §11.2: every host telegram is produced by
//! the encoder, every reply decodes to the documented values, and every CRC reproduces.

mod common;
use common::{hex, words};
use lms200::command::{Baud, Command, ModeRequest, Resolution, ScanAngle, Variant};
use lms200::config::{Config, MeasuringMode, Units};
use lms200::reply::{ErrorCode, PartialScan, Reply};
use lms200::{crc16, Direction, Telegram, DEFAULT_PASSWORD};

fn assert_encodes(cmd: Command, bytes: &str) {
    let want = hex(bytes);
    assert_eq!(cmd.encode(0).as_bytes(), &want[..], "{cmd:?}");
    // And the emulator's parser gives the command back.
    let t = Telegram::parse(&want, Direction::Request).unwrap();
    assert_eq!(Command::parse(&t).unwrap(), cmd);
}

/// Hex bytes that live for the whole test.
fn hx(s: &str) -> &'static [u8] {
    Box::leak(hex(s).into_boxed_slice())
}

fn reply(bytes: &[u8]) -> lms200::ReplyTelegram<'_> {
    let t = Telegram::parse(bytes, Direction::Reply).expect("CRC and framing");
    Reply::parse(&t).expect("reply")
}

const fn v(angle: ScanAngle, resolution: Resolution) -> Variant {
    Variant { angle, resolution }
}

#[test]
fn host_commands_quoted_in_the_listing() {
    use ModeRequest::*;
    let pw = DEFAULT_PASSWORD;
    assert_encodes(
        Command::SetMode(Installation { password: pw }),
        "02 00 0A 00 20 00 53 49 43 4B 5F 4C 4D 53 BE C5",
    );
    assert_encodes(Command::SetMode(StreamAll), "02 00 02 00 20 24 34 08");
    assert_encodes(Command::SetMode(OnRequest), "02 00 02 00 20 25 35 08");
    assert_encodes(
        Command::SetMode(TestPassword { password: pw }),
        "02 00 0A 00 20 30 53 49 43 4B 5F 4C 4D 53 EE F5",
    );
    assert_encodes(
        Command::SetMode(StreamSubRange {
            start: 27,
            end: 299,
        }),
        "02 00 06 00 20 27 1B 00 2B 01 FF FE",
    );
    assert_encodes(
        Command::SetMode(SetBaud(Baud::B500000)),
        "02 00 02 00 20 48 58 08",
    );
    assert_encodes(Command::RequestValues(1), "02 00 02 00 30 01 31 18");
    assert_encodes(Command::Reset, "02 00 01 00 10 34 12");
    assert_encodes(Command::Status, "02 00 01 00 31 15 12");
    assert_encodes(Command::Errors, "02 00 01 00 32 16 12");
    assert_encodes(Command::OperatingCounters, "02 00 01 00 35 11 12");
    assert_encodes(Command::MeanValues(2), "02 00 02 00 36 02 3E 1E");
    assert_encodes(
        Command::SubRange {
            first: 1,
            last: 361,
        },
        "02 00 05 00 37 01 00 69 01 EB 75",
    );
    assert_encodes(Command::Type, "02 00 01 00 3A 1E 12");
    assert_encodes(
        Command::SetVariant(v(ScanAngle::Deg180, Resolution::Half)),
        "02 00 05 00 3B B4 00 32 00 3B 1F",
    );
    assert_encodes(
        Command::ValuesWithFields {
            first: 1,
            last: 401,
        },
        "02 00 05 00 3E 01 00 91 01 8B C4",
    );
    assert_encodes(Command::Permanent(0), "02 00 02 00 66 00 9C 4E");
    assert_encodes(Command::ReadConfig, "02 00 01 00 74 50 12");
    let mut ranges = [(0, 0); 5];
    ranges[0] = (1, 401);
    assert_encodes(
        Command::Reflectivity { ranges, count: 1 },
        "02 00 07 00 75 01 00 01 00 91 01 7D B6",
    );
    assert_encodes(
        Command::Cartesian {
            first: 1,
            last: 298,
        },
        "02 00 05 00 76 01 00 2A 01 72 BA",
    );
    assert_encodes(Command::ReadConfig2, "02 00 01 00 7B 5F 12");
    assert_encodes(
        Command::WriteConfig2 {
            data: [0; 84],
            len: 4,
        },
        "02 00 05 00 7C 00 00 00 00 8F C4",
    );
    // 77h, Table 6-8: the default configuration.
    let t68 = format!(
        "02 00 23 00 77 00 00 70 00 00 00 01 00 00 02 02 {} 02 00 11 88",
        "00 ".repeat(21)
    );
    assert_encodes(Command::WriteConfig(Config::default()), &t68);
    // 77h, Table 7-123: stop threshold 46h and contours.
    let t7123 = "02 00 23 00 77 00 00 46 00 00 00 01 00 00 02 02 02 00 00 0A 0A 50 64 00 0A 0A 50 \
                 80 00 0A 0A 50 64 00 00 00 00 02 00 7B 4B";
    let t = hex(t7123);
    let c = Config::from_bytes(&t[5..39]).unwrap();
    assert_eq!(c.stop_threshold, 0x46);
    assert_eq!(c.restart_time, 2);
    assert_eq!(c.contours[1].stop_deg, 0x80);
    assert_encodes(Command::WriteConfig(c), t7123);
}

#[test]
fn host_commands_computed() {
    use ModeRequest::*;
    assert_encodes(
        Command::SetMode(SetBaud(Baud::B38400)),
        "02 00 02 00 20 40 50 08",
    );
    assert_encodes(
        Command::SetMode(SetBaud(Baud::B19200)),
        "02 00 02 00 20 41 51 08",
    );
    assert_encodes(
        Command::SetMode(SetBaud(Baud::B9600)),
        "02 00 02 00 20 42 52 08",
    );
    assert_encodes(Command::SetMode(Diagnostic), "02 00 02 00 20 10 00 08");
    assert_encodes(Command::SetMode(StreamPartial), "02 00 02 00 20 2A 3A 08");
    assert_encodes(
        Command::SetMode(StreamMeans(10)),
        "02 00 03 00 20 26 0A 76 3E",
    );
    assert_encodes(Command::RequestValues(8), "02 00 02 00 30 08 38 18");
    assert_encodes(Command::MeanValues(10), "02 00 02 00 36 0A 36 1E");
    assert_encodes(Command::Permanent(1), "02 00 02 00 66 01 9D 4E");
    for (var, bytes) in [
        (
            v(ScanAngle::Deg100, Resolution::Deg1),
            "02 00 05 00 3B 64 00 64 00 1D 0F",
        ),
        (
            v(ScanAngle::Deg100, Resolution::Half),
            "02 00 05 00 3B 64 00 32 00 B1 59",
        ),
        (
            v(ScanAngle::Deg100, Resolution::Quarter),
            "02 00 05 00 3B 64 00 19 00 E7 72",
        ),
        (
            v(ScanAngle::Deg180, Resolution::Deg1),
            "02 00 05 00 3B B4 00 64 00 97 49",
        ),
        (
            v(ScanAngle::Deg180, Resolution::Quarter),
            "02 00 05 00 3B B4 00 19 00 6D 34",
        ),
    ] {
        assert_encodes(Command::SetVariant(var), bytes);
    }
    assert!(!v(ScanAngle::Deg180, Resolution::Quarter).is_standard());
    assert_eq!(
        Command::SetMode(OnRequest).encode(1).as_bytes(),
        &hex("02 01 02 00 20 25 25 00")[..]
    );
    // 69h with the corrected header (erratum 4), as a raw command.
    let want = hex("02 00 0F 00 69 64 01 02 00 05 00 0A 00 14 00 19 00 2D 00 20 76");
    let t = Telegram::parse(&want, Direction::Request).unwrap();
    let c = Command::parse(&t).unwrap();
    assert_eq!(c.code(), 0x69);
    assert_eq!(c.encode(0).as_bytes(), &want[..]);
}

#[test]
fn listing_typos_are_detected() {
    // Table 6-4 `5F B2` and the 90h `63 56` are wrong (§3.3 / §12).
    let bad = hex("02 00 0A 00 20 00 53 49 43 4B 5F 4C 4D 53 5F B2");
    assert!(matches!(
        Telegram::parse(&bad, Direction::Request),
        Err(lms200::FrameError::Crc {
            computed: 0xC5BE,
            received: 0xB25F
        })
    ));
    let bad = hex(
        "02 80 17 00 90 4C 4D 53 32 30 30 3B 33 30 31 30 36 33 3B 56 30 32 2E 31 30 20 10 63 56",
    );
    assert!(Telegram::parse(&bad, Direction::Reply).is_err());
    assert_eq!(crc16(&bad[..bad.len() - 2]), 0x5E63);
}

#[test]
fn simple_replies() {
    let r = reply(hx("02 80 03 00 A0 00 10 16 0A"));
    assert_eq!(r.reply, Reply::ModeChange { result: 0 });
    assert_eq!(r.status.0, 0x10);
    assert_eq!(r.status.data_source(), 2);
    let r = reply(hx("02 81 03 00 A0 00 10 36 1A"));
    assert_eq!(r.lms_address, 1);
    assert_eq!(
        reply(hx("02 80 03 00 A0 01 10 14 0B")).reply,
        Reply::ModeChange { result: 1 }
    );
    let r = reply(hx("02 80 03 00 A0 00 11 17 0A"));
    assert_eq!(r.status.severity(), lms200::reply::Severity::Info);
    assert_eq!(reply(hx("02 80 02 00 91 10 79 30")).reply, Reply::ResetAck);
    assert_eq!(
        reply(hx("02 80 02 00 92 10 7F 33")).reply,
        Reply::IncorrectCommand
    );
    let r = reply(hx("02 80 02 00 B2 10 3F 13"));
    assert_eq!(r.reply.error_entries().count(), 0);
    let r = reply(hx("02 80 06 00 B5 00 00 01 00 10 04 42"));
    assert_eq!(
        r.reply,
        Reply::OperatingCounters {
            hours_2h: 0,
            switch_ons: 1
        }
    );
    let r = reply(hx(
        "02 80 17 00 BA 4C 4D 53 32 30 30 3B 33 30 31 30 36 33 3B 56 30 32 2E 31 30 20 10 22 61",
    ));
    assert_eq!(r.reply, Reply::Type(b"LMS200;301063;V02.10 "));
    let r = reply(hx(
        "02 80 17 00 90 4C 4D 53 32 30 30 3B 33 30 31 30 36 33 3B 56 30 32 2E 31 30 20 10 63 5E",
    ));
    assert_eq!(r.reply, Reply::PowerOn(b"LMS200;301063;V02.10 "));
    for (bytes, acc, var) in [
        (
            "02 80 07 00 BB 01 B4 00 32 00 10 03 9D",
            true,
            v(ScanAngle::Deg180, Resolution::Half),
        ),
        (
            "02 80 07 00 BB 01 B4 00 64 00 10 5B 30",
            true,
            v(ScanAngle::Deg180, Resolution::Deg1),
        ),
        (
            "02 80 07 00 BB 01 64 00 19 00 10 BB 46",
            true,
            v(ScanAngle::Deg100, Resolution::Quarter),
        ),
        (
            "02 80 07 00 BB 00 B4 00 19 00 10 8F DB",
            false,
            v(ScanAngle::Deg180, Resolution::Quarter),
        ),
    ] {
        let b = hex(bytes);
        let r = reply(&b);
        assert!(matches!(r.reply, Reply::Variant { accepted, .. } if accepted == acc));
        assert_eq!(r.reply.variant(), Some(var));
    }
    let f7 = hex(&format!(
        "02 80 25 00 F7 01 00 00 70 00 00 00 01 00 00 02 02 {} 02 00 10 C5 7A",
        "00 ".repeat(21)
    ));
    let r = reply(&f7);
    assert_eq!(
        r.reply,
        Reply::ConfigWritten {
            accepted: true,
            config: Config::default()
        }
    );
}

/// Builds a B0h telegram with the given INFO word and data words (+ optional trailing bytes).
fn b0(info: u16, data: &[u8], tail: &[u8]) -> Vec<u8> {
    let mut d = info.to_le_bytes().to_vec();
    d.extend_from_slice(data);
    d.extend_from_slice(tail);
    lms200::Encoded::new(0x80, 0xB0, &d, Some(0x10))
        .unwrap()
        .as_bytes()
        .to_vec()
}

#[test]
fn measured_values_computed() {
    // 361 × 1000 mm.
    let t = b0(0x4169, &words(1000, 361), &[]);
    assert_eq!(t.len(), 732);
    assert_eq!(&t[..9], &hex("02 80 D6 02 B0 69 41 E8 03")[..]);
    assert_eq!(&t[727..], &hex("E8 03 10 55 F1")[..]);
    let r = reply(&t);
    let Reply::Values(m) = r.reply else { panic!() };
    assert_eq!(
        (m.len(), m.units, m.partial, m.realtime),
        (361, Units::Millimetres, None, None)
    );
    assert!(m
        .values(MeasuringMode::Bits13FieldsAbDazzle)
        .all(|x| x.metres(m.units) == Ok(1.0)));
    // 361 × 123 cm.
    let t = b0(0x0169, &words(123, 361), &[]);
    assert_eq!(&t[727..], &hex("7B 00 10 23 59")[..]);
    let Reply::Values(m) = reply(&t).reply else {
        panic!()
    };
    assert_eq!(m.units, Units::Centimetres);
    assert!(
        (m.values(MeasuringMode::Bits13FieldsAbDazzle)
            .next()
            .unwrap()
            .metres(m.units)
            .unwrap()
            - 1.23)
            .abs()
            < 1e-12
    );
    // 181 × 1FFF: no echo.
    let t = b0(0x40B5, &words(0x1FFF, 181), &[]);
    assert_eq!(t.len(), 372);
    assert_eq!(&t[367..], &hex("FF 1F 10 B9 E2")[..]);
    let Reply::Values(m) = reply(&t).reply else {
        panic!()
    };
    assert!(m
        .values(MeasuringMode::Bits13FieldsAbDazzle)
        .all(|x| x.distance == Err(ErrorCode::NoEcho)));
    // 181 × 500 mm + real-time indices 7, 9.
    let t = b0(0x40B5, &words(500, 181), &[7, 9]);
    assert_eq!(t.len(), 374);
    assert_eq!(&t[369..], &hex("07 09 10 6B BB")[..]);
    let Reply::Values(m) = reply(&t).reply else {
        panic!()
    };
    assert_eq!(m.realtime, Some((7, 9)));
    assert_eq!(m.len(), 181);
    // Partial x.25, 180 × 700 mm.
    let t = b0(0x68B4, &words(700, 180), &[]);
    assert_eq!(t.len(), 370);
    assert_eq!(&t[365..], &hex("BC 02 10 72 FE")[..]);
    let Reply::Values(m) = reply(&t).reply else {
        panic!()
    };
    assert_eq!(m.partial, Some(PartialScan::Deg25));
    assert_eq!(m.len(), 180);
    // 181 values 1000 + 10 i mm, with codes at 5, 6, 7.
    let mut d = Vec::new();
    for i in 0..181u16 {
        let w = match i {
            5 => 0x1FFF,
            6 => 0x1FFE,
            7 => 0x1FF7,
            _ => 1000 + 10 * i,
        };
        d.extend_from_slice(&w.to_le_bytes());
    }
    let t = b0(0x40B5, &d, &[]);
    assert_eq!(&t[..12], &hex("02 80 6E 01 B0 B5 40 E8 03 F2 03 FC")[..]);
    assert_eq!(&t[366..], &hex("0A F0 0A 10 39 6D")[..]);
    let Reply::Values(m) = reply(&t).reply else {
        panic!()
    };
    let vals: Vec<_> = m.values(MeasuringMode::Bits13FieldsAbDazzle).collect();
    assert_eq!(vals[5].distance, Err(ErrorCode::NoEcho));
    assert_eq!(vals[6].distance, Err(ErrorCode::Dazzling));
    assert_eq!(vals[7].distance, Err(ErrorCode::OutOfRange));
    assert_eq!(vals[180].distance, Ok(2800));
}

#[test]
fn value_flags_per_measuring_mode() {
    use lms200::reply::Value;
    let x = Value::decode(0x8000 | 0x2000 | 1234, MeasuringMode::Bits13FieldsAbDazzle);
    assert_eq!(x.distance, Ok(1234));
    assert!(x.flags.field_a && x.flags.dazzle && !x.flags.field_b);
    let x = Value::decode(0xE000 | 77, MeasuringMode::Bits13Reflector8);
    assert_eq!(x.flags.reflector, Some(7));
    let x = Value::decode(0x4000 | 0x3FFB, MeasuringMode::Bits14FieldsAb);
    assert_eq!(x.distance, Err(ErrorCode::LowSignalToNoise));
    assert!(x.flags.field_a);
    assert_eq!(
        Value::decode(0x7FF7, MeasuringMode::Bits15FieldA).distance,
        Err(ErrorCode::OutOfRange)
    );
    assert_eq!(
        Value::decode(0x3FF6, MeasuringMode::Bits14FieldsAb).distance,
        Ok(0x3FF6)
    );
    assert_eq!(
        Value::decode(0x1FFC, MeasuringMode::Bits13FieldsAbc).distance,
        Err(ErrorCode::Unnamed(3))
    );
}

#[test]
fn malformed_replies_are_typed_errors() {
    use lms200::ReplyError;
    // INFO says 10 values, only 9 present.
    let t = b0(0x400A, &words(1, 9), &[]);
    let tg = Telegram::parse(&t, Direction::Reply).unwrap();
    assert!(matches!(
        Reply::parse(&tg),
        Err(ReplyError::ValueCount { announced: 10, .. })
    ));
    // Reserved units.
    let t = b0(0x800A, &words(1, 10), &[]);
    let tg = Telegram::parse(&t, Direction::Reply).unwrap();
    assert!(matches!(
        Reply::parse(&tg),
        Err(ReplyError::ReservedUnits(_))
    ));
    // A0h with two bytes.
    let t = lms200::Encoded::new(0x80, 0xA0, &[0, 0], Some(0x10)).unwrap();
    let tg = Telegram::parse(t.as_bytes(), Direction::Reply).unwrap();
    assert!(matches!(
        Reply::parse(&tg),
        Err(ReplyError::Length { code: 0xA0, len: 2 })
    ));
    // Short F4h (older firmware).
    let t = lms200::Encoded::new(0x80, 0xF4, &[0; 20], Some(0x10)).unwrap();
    let tg = Telegram::parse(t.as_bytes(), Direction::Reply).unwrap();
    assert!(Reply::parse(&tg).is_err());
}
