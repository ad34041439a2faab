//! The decoder and a streaming session allocate nothing per telegram after construction
//! (counting global allocator: construct, warm up, reset the counter, process, assert 0).

use core::time::Duration;
use lms200::command::{Baud, Command, ModeRequest};
use lms200::config::Config;
use lms200::session::{ConfigPatch, Session, SessionConfig, SessionEvent, Transmit};
use lms200::{Decoder, Encoded, Event};

#[global_allocator]
static GLOBAL: fsg_testkit::CountingAllocator = fsg_testkit::CountingAllocator;

fn reply(code: u8, data: &[u8]) -> Encoded {
    Encoded::new(0x80, code, data, Some(0x10)).unwrap()
}

fn b0() -> Encoded {
    let mut d = [0u8; 2 + 722];
    d[..2].copy_from_slice(&0x4169u16.to_le_bytes());
    for i in 0..361 {
        d[2 + 2 * i..4 + 2 * i].copy_from_slice(&(0x0280u16 + i as u16).to_le_bytes());
    }
    reply(0xB0, &d)
}

#[test]
fn decoder_and_streaming_session_allocate_nothing_per_scan() {
    let scan = b0();
    let mut stream = [0u8; 5 * 733];
    for k in 0..5 {
        stream[k * 733] = 0x06;
        stream[k * 733 + 1..(k + 1) * 733].copy_from_slice(scan.as_bytes());
    }
    // Decoder.
    let mut dec = Decoder::default();
    let mut n = 0;
    dec.feed(&stream, |e| n += matches!(e, Event::Telegram(_)) as usize);
    let before = fsg_testkit::allocations();
    for chunk in stream.chunks(97) {
        dec.feed(chunk, |e| n += matches!(e, Event::Telegram(_)) as usize);
    }
    assert_eq!(fsg_testkit::allocations() - before, 0, "decoder allocated");
    assert_eq!(n, 10);

    // A session scripted to Ready + streaming, then fed scans.
    let cfg = SessionConfig {
        target_baud: Baud::B9600,
        variant: None,
        config: ConfigPatch::default(),
        ..SessionConfig::default()
    };
    let mut t = Duration::ZERO;
    let mut s = Session::new(cfg, t).unwrap();
    let mut st = [0u8; 152];
    st[106..108].copy_from_slice(&180u16.to_le_bytes());
    st[108..110].copy_from_slice(&50u16.to_le_bytes());
    for r in [
        reply(0xA0, &[0]),
        reply(0xBA, b"LMS200"),
        reply(0xB1, &st),
        reply(0xF4, &Config::default().to_bytes()),
        reply(0xA0, &[0]),
    ] {
        while s.poll_transmit().is_some() {}
        s.handle_input(t, &[0x06]);
        s.handle_input(t, r.as_bytes());
    }
    while let Some(e) = s.poll_event() {
        if e == SessionEvent::Ready {
            n = 0;
        }
    }
    assert!(s.is_streaming());
    let mut scans = 0;
    let mut drive = |s: &mut Session, t: Duration| {
        s.handle_input(t, &stream);
        s.handle_timeout(t);
        while let Some(x) = s.poll_transmit() {
            assert!(matches!(x, Transmit::Write(_) | Transmit::SetBaud(_)));
        }
        while let Some(e) = s.poll_event() {
            scans += matches!(e, SessionEvent::Measurement(_)) as usize;
        }
    };
    drive(&mut s, t); // warm-up
    let before = fsg_testkit::allocations();
    for _ in 0..20 {
        t += Duration::from_millis(200);
        drive(&mut s, t);
    }
    assert_eq!(fsg_testkit::allocations() - before, 0, "session allocated");
    assert_eq!(scans, 21 * 5);
    let _ = (n, Command::SetMode(ModeRequest::OnRequest));
}
