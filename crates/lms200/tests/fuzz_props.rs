//! Proptest versions of the cargo-fuzz targets (which need nightly), so CI exercises them: the
//! decoder, the parsers, the session and the emulator on arbitrary bytes and timing.

use core::time::Duration;
use lms200::command::Command;
use lms200::config::MeasuringMode;
use lms200::emulator::{EmulatorConfig, EmulatorCore, FnSource};
use lms200::reply::Reply;
use lms200::session::{Session, SessionConfig, State, Transmit};
use lms200::{Decoder, DecoderConfig, Direction, Event, Telegram};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    #[test]
    fn parsers_never_panic(
        bytes in prop_oneof![prop::collection::vec(any::<u8>(), 0..900), prop::collection::vec(any::<u8>(), 0..40)],
        code in prop_oneof![any::<u8>(), prop::sample::select(vec![
            0x10u8, 0x20, 0x30, 0x31, 0x32, 0x35, 0x36, 0x37, 0x3A, 0x3B, 0x3E, 0x66, 0x74, 0x75, 0x76,
            0x77, 0x7B, 0x7C, 0xA0, 0xB0, 0xB1, 0xB2, 0xB5, 0xBA, 0xBB, 0xF4, 0xF7,
        ])],
    ) {
        let _ = Telegram::parse(&bytes, Direction::Reply);
        let _ = Telegram::parse(&bytes, Direction::Request);
        if let Ok(r) = Reply::parse_data(code, &bytes) {
            if let Reply::Values(m) = r {
                for v in m.values(MeasuringMode::Bits14FieldsAb) {
                    let _ = v.metres(m.units);
                }
            }
            let _ = r.error_entries().count();
        }
        let mut t = vec![0x02, 0x00];
        t.extend_from_slice(&((bytes.len() + 1) as u16).to_le_bytes());
        t.push(code & 0x7F);
        t.extend_from_slice(&bytes);
        let crc = lms200::crc16(&t);
        t.extend_from_slice(&crc.to_le_bytes());
        if let Ok(tg) = Telegram::parse(&t, Direction::Request) {
            if let Ok(c) = Command::parse(&tg) {
                let enc = c.encode(0);
                prop_assert_eq!(enc.as_bytes(), &t[..]);
            }
        }
    }

    #[test]
    fn decoder_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..3000), req in any::<bool>()) {
        let direction = if req { Direction::Request } else { Direction::Reply };
        let mut d = Decoder::new(DecoderConfig { direction, lms_address: None });
        let mut total = 0u64;
        d.feed(&bytes, |e| match e {
            Event::Telegram(t) => total += t.as_bytes().len() as u64,
            Event::Ack | Event::Nak => total += 1,
            Event::Skipped(n) => total += n as u64,
            Event::CrcError { .. } => {}
        });
        prop_assert!(d.buffered() <= Decoder::CAPACITY);
        // Every byte is either consumed and accounted for, or still buffered.
        prop_assert_eq!(total + d.buffered() as u64, bytes.len() as u64);
    }

    #[test]
    fn session_and_emulator_on_arbitrary_programs(prog in prop::collection::vec((0u8..6, any::<u8>(), prop::collection::vec(any::<u8>(), 0..64)), 0..60)) {
        let mut now = Duration::ZERO;
        let mut s = Session::new(SessionConfig::default(), now).unwrap();
        let mut dev = EmulatorCore::new(EmulatorConfig::default(), FnSource(|w: &mut [u16]| w.fill(1000)), now);
        let mut out = [0u8; 2048];
        for (op, arg, bytes) in prog {
            match op {
                0 => now += Duration::from_millis(arg as u64 * 4),
                1 => {
                    s.handle_input(now, &bytes);
                    dev.handle_input(now, &bytes);
                }
                2 => { let _ = s.set_streaming(now, arg & 1 == 1); }
                3 => { let _ = s.request_scan(now); }
                4 => {
                    for _ in 0..arg {
                        now += Duration::from_millis(1);
                        while let Some(t) = s.poll_transmit() {
                            if let Transmit::Write(e) = t {
                                dev.handle_input(now, e.as_bytes());
                            }
                        }
                        let n = dev.poll_transmit(now, &mut out);
                        s.handle_input(now, &out[..n]);
                        s.handle_timeout(now);
                    }
                }
                _ => { let _ = s.reset(now); }
            }
            s.handle_timeout(now);
            while s.poll_transmit().is_some() {}
            while s.poll_event().is_some() {}
            let _ = dev.poll_transmit(now, &mut out);
            prop_assert!(s.poll_timeout().is_some() || matches!(s.state(), State::Failed | State::Ready));
        }
    }
}
