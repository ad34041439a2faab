//! Fuzzes the session and the emulator with arbitrary bytes and timing: the input is a program
//! of (op, argument) pairs. Neither may panic, and the session must always have a timer or be
//! finished, so it can never hang silently.
#![no_main]

use core::time::Duration;
use libfuzzer_sys::fuzz_target;
use lms200::emulator::{EmulatorConfig, EmulatorCore, FnSource};
use lms200::session::{Session, SessionConfig, State};

fuzz_target!(|data: &[u8]| {
    let mut now = Duration::ZERO;
    let Ok(mut s) = Session::new(SessionConfig::default(), now) else {
        return;
    };
    let mut dev = EmulatorCore::new(
        EmulatorConfig::default(),
        FnSource(|w: &mut [u16]| w.fill(1000)),
        now,
    );
    let mut out = [0u8; 2048];
    let mut i = 0;
    while i + 1 < data.len() {
        let (op, arg) = (data[i], data[i + 1]);
        i += 2;
        match op % 6 {
            0 => now += Duration::from_millis(arg as u64 * 4),
            1 => {
                let n = (arg as usize).min(data.len() - i);
                s.handle_input(now, &data[i..i + n]);
                dev.handle_input(now, &data[i..i + n]);
                i += n;
            }
            2 => {
                let _ = s.set_streaming(now, arg & 1 == 1);
            }
            3 => {
                let _ = s.request_scan(now);
            }
            4 => {
                // Let the real emulator answer for a while.
                for _ in 0..arg {
                    now += Duration::from_millis(1);
                    while let Some(t) = s.poll_transmit() {
                        if let lms200::session::Transmit::Write(e) = t {
                            dev.handle_input(now, e.as_bytes());
                        }
                    }
                    let n = dev.poll_transmit(now, &mut out);
                    s.handle_input(now, &out[..n]);
                    s.handle_timeout(now);
                }
            }
            _ => {
                let _ = s.reset(now);
            }
        }
        s.handle_timeout(now);
        dev.handle_timeout(now);
        while s.poll_transmit().is_some() {}
        while s.poll_event().is_some() {}
        let _ = dev.poll_transmit(now, &mut out);
        assert!(s.poll_timeout().is_some() || matches!(s.state(), State::Failed | State::Ready));
    }
});
