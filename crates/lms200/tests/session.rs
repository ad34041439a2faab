//! The session against a scripted fake device (exact bytes, exact times) and against the
//! emulator over a simulated line, all in simulated time: no sleeps, no threads.

mod common;
use common::Pair;
use core::time::Duration;
use lms200::command::{Baud, Command, ModeRequest};
use lms200::config::{Config, MeasuringMode};
use lms200::emulator::{EmulatorConfig, EmulatorCore, FaultConfig, FnSource, ScanSource};
use lms200::session::{
    ConfigPatch, Session, SessionConfig, SessionError, SessionEvent, State, Transmit,
};
use lms200::Encoded;

const MS: Duration = Duration::from_millis(1);

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

fn source() -> impl ScanSource {
    let mut k = 0u16;
    FnSource(move |w: &mut [u16]| {
        k = k.wrapping_add(1);
        for (i, x) in w.iter_mut().enumerate() {
            *x = 1000 + (i as u16) + (k % 7);
        }
    })
}

// ---- scripted fake device ----

/// Drains the session's transmits: returns the baud changes and the commands written.
fn written(s: &mut Session) -> (Vec<Baud>, Vec<Command>) {
    let (mut bauds, mut cmds) = (Vec::new(), Vec::new());
    while let Some(t) = s.poll_transmit() {
        match t {
            Transmit::SetBaud(b) => bauds.push(b),
            Transmit::Write(e) => {
                let t = lms200::Telegram::parse(e.as_bytes(), lms200::Direction::Request).unwrap();
                cmds.push(Command::parse(&t).unwrap());
            }
        }
    }
    (bauds, cmds)
}

fn events(s: &mut Session) -> Vec<SessionEvent> {
    std::iter::from_fn(|| s.poll_event()).collect()
}

fn reply(code: u8, data: &[u8]) -> Vec<u8> {
    Encoded::new(0x80, code, data, Some(0x10))
        .unwrap()
        .as_bytes()
        .to_vec()
}

fn ack_reply(code: u8, data: &[u8]) -> Vec<u8> {
    let mut v = vec![0x06];
    v.extend(reply(code, data));
    v
}

fn quick_cfg() -> SessionConfig {
    SessionConfig {
        target_baud: Baud::B9600,
        variant: None,
        config: ConfigPatch::default(),
        stream: false,
        ..SessionConfig::default()
    }
}

/// Takes a scripted session through probe, type, status and config to Ready (no changes).
fn to_ready(s: &mut Session, t: &mut Duration) {
    let (b, c) = written(s);
    assert_eq!(b, vec![Baud::B9600]);
    assert_eq!(c, vec![Command::SetMode(ModeRequest::OnRequest)]);
    *t += 20 * MS;
    s.handle_input(*t, &ack_reply(0xA0, &[0]));
    assert_eq!(written(s).1, vec![Command::Type]);
    s.handle_input(*t, &ack_reply(0xBA, b"LMS200;S18063;V02.19 "));
    assert_eq!(written(s).1, vec![Command::Status]);
    let mut st = [0u8; 152];
    st[106..108].copy_from_slice(&180u16.to_le_bytes());
    st[108..110].copy_from_slice(&50u16.to_le_bytes());
    s.handle_input(*t, &ack_reply(0xB1, &st));
    assert_eq!(written(s).1, vec![Command::ReadConfig]);
    s.handle_input(*t, &ack_reply(0xF4, &Config::default().to_bytes()));
    assert_eq!(s.state(), State::Ready);
    let ev = events(s);
    assert!(ev.contains(&SessionEvent::Ready));
    assert!(!ev
        .iter()
        .any(|e| matches!(e, SessionEvent::ConfigWritten(_))));
}

#[test]
fn nak_is_answered_by_a_resend_after_30_ms() {
    let mut t = Duration::ZERO;
    let mut s = Session::new(quick_cfg(), t).unwrap();
    let _ = written(&mut s);
    t += 10 * MS;
    s.handle_input(t, &[0x15]);
    assert!(written(&mut s).1.is_empty(), "no resend before 30 ms");
    assert_eq!(s.poll_timeout(), Some(t + 30 * MS));
    s.handle_timeout(t + 29 * MS);
    assert!(written(&mut s).1.is_empty());
    s.handle_timeout(t + 30 * MS);
    assert_eq!(
        written(&mut s).1,
        vec![Command::SetMode(ModeRequest::OnRequest)]
    );
    assert!(events(&mut s).contains(&SessionEvent::Retry {
        command: 0x20,
        attempt: 2
    }));
    assert_eq!(s.stats().naks, 1);
}

#[test]
fn missing_ack_retries_then_fails_with_a_timeout() {
    let mut t = Duration::ZERO;
    let mut s = Session::new(quick_cfg(), t).unwrap();
    to_ready(&mut s, &mut t);
    s.request_scan(t).unwrap();
    assert_eq!(written(&mut s).1, vec![Command::RequestValues(1)]);
    // 8 bytes at 9600 = 8.33 ms on the wire, then the 100 ms ACK timeout.
    let deadline = s.poll_timeout().unwrap();
    assert_eq!(deadline, t + Duration::from_micros(8334) + 100 * MS);
    s.handle_timeout(deadline - MS);
    assert!(written(&mut s).1.is_empty());
    for attempt in 2..=3 {
        let d = s.poll_timeout().unwrap();
        s.handle_timeout(d);
        assert_eq!(
            written(&mut s).1,
            vec![Command::RequestValues(1)],
            "attempt {attempt}"
        );
    }
    let d = s.poll_timeout().unwrap();
    s.handle_timeout(d);
    let ev = events(&mut s);
    assert!(
        ev.contains(&SessionEvent::OperationFailed(SessionError::Timeout {
            command: 0x30
        }))
    );
    assert_eq!(
        s.state(),
        State::Ready,
        "an owner operation failing keeps the session"
    );
}

#[test]
fn reply_without_ack_is_accepted() {
    let mut t = Duration::ZERO;
    let mut s = Session::new(quick_cfg(), t).unwrap();
    let _ = written(&mut s);
    t += 5 * MS;
    s.handle_input(t, &reply(0xA0, &[0]));
    assert_eq!(written(&mut s).1, vec![Command::Type]);
}

#[test]
fn incorrect_command_is_not_retried() {
    let mut t = Duration::ZERO;
    let mut s = Session::new(quick_cfg(), t).unwrap();
    let _ = written(&mut s);
    t += 5 * MS;
    s.handle_input(t, &ack_reply(0x92, &[]));
    assert_eq!(s.state(), State::Failed);
    assert!(written(&mut s).1.is_empty());
    assert!(
        events(&mut s).contains(&SessionEvent::Failed(SessionError::IncorrectCommand {
            command: 0x20
        }))
    );
}

#[test]
fn configuration_is_written_only_when_it_differs_and_checked() {
    let cfg = SessionConfig {
        config: ConfigPatch {
            measuring_mode: Some(MeasuringMode::Bits14FieldsAb),
            ..ConfigPatch::default()
        },
        ..quick_cfg()
    };
    let mut t = Duration::ZERO;
    let mut s = Session::new(cfg, t).unwrap();
    let _ = written(&mut s);
    s.handle_input(t, &ack_reply(0xA0, &[0]));
    s.handle_input(t, &ack_reply(0xBA, b"LMS200"));
    s.handle_input(t, &ack_reply(0xB1, &[0u8; 152]));
    let _ = written(&mut s);
    s.handle_input(t, &ack_reply(0xF4, &Config::default().to_bytes()));
    let (_, c) = written(&mut s);
    assert_eq!(
        c,
        vec![Command::SetMode(ModeRequest::Installation {
            password: *b"SICK_LMS"
        })]
    );
    // Wrong password: the device refuses.
    t += 50 * MS;
    s.handle_input(t, &ack_reply(0xA0, &[1]));
    assert!(
        events(&mut s).contains(&SessionEvent::Failed(SessionError::ModeRefused {
            sub: 0,
            result: 1
        }))
    );

    // Again, with the password accepted but the F7h echo differing (rejected).
    let mut s = Session::new(cfg, t).unwrap();
    let _ = written(&mut s);
    s.handle_input(t, &ack_reply(0xA0, &[0]));
    s.handle_input(t, &ack_reply(0xBA, b"LMS200"));
    s.handle_input(t, &ack_reply(0xB1, &[0u8; 152]));
    s.handle_input(t, &ack_reply(0xF4, &Config::default().to_bytes()));
    s.handle_input(t, &ack_reply(0xA0, &[0]));
    let (_, c) = written(&mut s);
    let want = Config {
        measuring_mode: 4,
        ..Config::default()
    };
    assert_eq!(c.last(), Some(&Command::WriteConfig(want)));
    // The 77h reply may take 15 s.
    assert!(
        s.poll_timeout().unwrap() < t + 200 * MS,
        "ACK timeout first"
    );
    s.handle_input(t, &[0x06]);
    assert_eq!(s.poll_timeout(), Some(t + Duration::from_secs(15)));
    let mut f7 = vec![0u8];
    f7.extend(Config::default().to_bytes());
    s.handle_input(t + ms(700), &reply(0xF7, &f7));
    assert!(events(&mut s).contains(&SessionEvent::Failed(SessionError::ConfigRejected)));
    assert_eq!(s.device_config(), Some(Config::default()));
}

#[test]
fn scans_interleaved_with_a_reply_are_delivered() {
    let mut t = Duration::ZERO;
    let mut s = Session::new(quick_cfg(), t).unwrap();
    to_ready(&mut s, &mut t);
    s.set_streaming(t, true).unwrap();
    let _ = written(&mut s);
    let mut data = 0x4000u16.wrapping_add(181).to_le_bytes().to_vec();
    data.extend((0..181).flat_map(|_| 500u16.to_le_bytes()));
    let mut bytes = reply(0xB0, &data);
    bytes.extend(ack_reply(0xA0, &[0]));
    bytes.extend(reply(0xB0, &data));
    s.handle_input(t, &bytes);
    let ev = events(&mut s);
    let n = ev
        .iter()
        .filter(|e| matches!(e, SessionEvent::Measurement(_)))
        .count();
    assert_eq!(n, 2);
    assert!(ev.contains(&SessionEvent::StreamingStarted));
    assert!(s.is_streaming());
}

#[test]
fn invalid_settings_are_typed_errors() {
    let mut c = SessionConfig {
        lms_address: 200,
        ..SessionConfig::default()
    };
    assert!(Session::new(c, Duration::ZERO).is_err());
    c.lms_address = 0;
    c.timing.nak_delay = ms(10);
    assert!(c.validate().is_err());
    c.timing.nak_delay = ms(30);
    c.max_attempts = 0;
    assert!(c.validate().is_err());
}

// ---- against the emulator ----

fn device(cfg: EmulatorConfig) -> EmulatorCore<impl ScanSource> {
    EmulatorCore::new(cfg, source(), Duration::ZERO)
}

#[test]
fn full_start_up_from_power_on_at_9600_to_streaming_at_38400() {
    let cfg = SessionConfig {
        config: ConfigPatch {
            measuring_mode: Some(MeasuringMode::Bits14FieldsAb),
            ..ConfigPatch::default()
        },
        ..SessionConfig::default()
    };
    let s = Session::new(cfg, Duration::ZERO).unwrap();
    let mut p = Pair::new(s, device(EmulatorConfig::default()), Duration::ZERO);
    assert!(p.run_until_event(Duration::from_secs(20), |e| *e == SessionEvent::Ready));
    let kinds: Vec<_> = p.events.iter().map(|(_, e)| e.clone()).collect();
    assert!(
        kinds.contains(&SessionEvent::BaudDetected(Baud::B9600)),
        "{kinds:?}"
    );
    assert!(kinds.contains(&SessionEvent::BaudChanged(Baud::B38400)));
    assert!(kinds
        .iter()
        .any(|e| matches!(e, SessionEvent::ConfigWritten(c) if c.measuring_mode == 4)));
    assert_eq!(p.device.baud(), Baud::B38400);
    assert_eq!(p.device.mode(), 0x24);
    assert_eq!(p.device.stats().config_writes, 1);
    // Streaming at 38400, 0.5°: one B0h every 8 × 26.64 ms = 213.12 ms (§8.3).
    p.run_until(p.now + Duration::from_secs(5));
    let times: Vec<Duration> = p
        .events
        .iter()
        .filter_map(|(_, e)| match e {
            SessionEvent::Measurement(m) => Some(m.received_at),
            _ => None,
        })
        .collect();
    assert!(times.len() >= 20, "{}", times.len());
    for w in times.windows(2).skip(1) {
        let dt = (w[1] - w[0]).as_secs_f64() * 1e3;
        assert!((dt - 213.12).abs() < 1.5, "interval {dt} ms");
    }
    let m = p.events.iter().find_map(|(_, e)| match e {
        SessionEvent::Measurement(m) => Some(m.clone()),
        _ => None,
    });
    let m = m.unwrap();
    assert_eq!((m.len, m.mode), (361, MeasuringMode::Bits14FieldsAb));

    // A second session against the same device: nothing to write (EEPROM wear).
    let s2 = Session::new(cfg, p.now).unwrap();
    let dev = p.device;
    let mut q = Pair::new(s2, dev, p.now);
    assert!(q.run_until_event(Duration::from_secs(20), |e| *e == SessionEvent::Ready));
    assert!(q
        .events
        .iter()
        .any(|(_, e)| *e == SessionEvent::BaudDetected(Baud::B38400)));
    assert_eq!(q.device.stats().config_writes, 1, "no second 77h");
    assert!(q.device.stats().aborted_scans >= 1 || q.device.stats().scans > 0);
}

#[test]
fn baud_detection_finds_19200() {
    let dev = device(EmulatorConfig {
        power_on_baud: Baud::B19200,
        send_power_on: false,
        ..EmulatorConfig::default()
    });
    let cfg = SessionConfig {
        target_baud: Baud::B19200,
        ..quick_cfg()
    };
    // Target 38400, device at 19200: 38400 and 9600 fail first.
    let cfg = SessionConfig {
        target_baud: Baud::B38400,
        ..cfg
    };
    let mut p = Pair::new(
        Session::new(cfg, Duration::ZERO).unwrap(),
        dev,
        Duration::ZERO,
    );
    assert!(p.run_until_event(Duration::from_secs(20), |e| *e == SessionEvent::Ready));
    let det: Vec<_> = p
        .events
        .iter()
        .filter_map(|(_, e)| match e {
            SessionEvent::BaudDetected(b) => Some(*b),
            _ => None,
        })
        .collect();
    assert_eq!(det, vec![Baud::B19200]);
    assert_eq!(p.device.baud(), Baud::B38400);
}

#[test]
fn no_device_gives_no_answer_at_any_baud() {
    let dev = device(EmulatorConfig::default());
    let mut p = Pair::new(
        Session::new(quick_cfg(), Duration::ZERO).unwrap(),
        dev,
        Duration::ZERO,
    );
    p.connected = false;
    assert!(p.run_until_event(Duration::from_secs(30), |e| matches!(
        e,
        SessionEvent::Failed(_)
    )));
    assert!(p
        .events
        .iter()
        .any(|(_, e)| *e == SessionEvent::Failed(SessionError::NoAnswer)));
    // 4 bauds × 2 attempts × (wire + ACK timeout 100 ms): under a second.
    assert!(p.now < Duration::from_secs(1), "{:?}", p.now);
}

#[test]
fn a_device_left_streaming_is_stopped_by_the_probe() {
    let mut dev = device(EmulatorConfig {
        power_on_baud: Baud::B38400,
        send_power_on: false,
        ..EmulatorConfig::default()
    });
    dev.handle_input(
        Duration::ZERO,
        Command::SetMode(ModeRequest::StreamAll)
            .encode(0)
            .as_bytes(),
    );
    // Let it stream a while.
    let mut buf = [0u8; 8192];
    for i in 0..2000 {
        let _ = dev.poll_transmit(ms(i), &mut buf);
    }
    assert_eq!(dev.mode(), 0x24);
    let now = ms(2000);
    let cfg = SessionConfig {
        stream: false,
        ..SessionConfig::default()
    };
    let mut p = Pair::new(Session::new(cfg, now).unwrap(), dev, now);
    assert!(p.run_until_event(Duration::from_secs(20), |e| *e == SessionEvent::Ready));
    assert_eq!(p.device.mode(), 0x25);
    assert!(p
        .events
        .iter()
        .any(|(_, e)| *e == SessionEvent::BaudDetected(Baud::B38400)));
}

#[test]
fn recovers_from_injected_faults_and_power_cycles() {
    let faults = FaultConfig {
        corrupt: 0.05,
        drop_byte: 0.03,
        nak: 0.1,
        drop_ack: 0.1,
        false_header: 0.2,
        abort_on_request: true,
        seed: 7,
    };
    let dev = device(EmulatorConfig {
        faults,
        power_on_delay: ms(100),
        ..EmulatorConfig::default()
    });
    let cfg = SessionConfig {
        target_baud: Baud::B500000,
        ..SessionConfig::default()
    };
    let mut p = Pair::new(
        Session::new(cfg, Duration::ZERO).unwrap(),
        dev,
        Duration::ZERO,
    );
    assert!(
        p.run_until_event(Duration::from_secs(60), |e| *e == SessionEvent::Ready),
        "{:?}",
        p.events
    );
    // 500 kBd, 0.5°: every scan, 37.5 Hz.
    let before = p.measurements();
    p.run_until(p.now + Duration::from_secs(4));
    let got = p.measurements() - before;
    assert!((120..=150).contains(&got), "{got} scans in 4 s");
    assert!(
        p.session.decoder_stats().crc_errors > 0,
        "faults were injected"
    );
    // Streaming off and on, a single scan request, in between.
    p.session.set_streaming(p.now, false).unwrap();
    assert!(p.run_until_event(Duration::from_secs(10), |e| *e
        == SessionEvent::StreamingStopped));
    p.session.request_scan(p.now).unwrap();
    let n = p.measurements();
    p.run_until(p.now + Duration::from_secs(2));
    assert!(p.measurements() > n);
    // A power cycle (10h reset): 91h, 90h at 9600, the set-up again.
    p.session.reset(p.now).unwrap();
    assert!(p.run_until_event(Duration::from_secs(60), |e| *e == SessionEvent::Ready));
    assert_eq!(p.session.baud(), Baud::B500000);
    assert!(p.session.stats().retries > 0);
}

#[test]
fn a_power_cycle_while_streaming_is_detected_and_recovered() {
    let cfg = SessionConfig::default();
    let mut p = Pair::new(
        Session::new(cfg, Duration::ZERO).unwrap(),
        device(EmulatorConfig::default()),
        Duration::ZERO,
    );
    assert!(p.run_until_event(Duration::from_secs(20), |e| *e == SessionEvent::Ready));
    p.run_until(p.now + Duration::from_secs(1));
    // The device restarts at 9600 while the host listens at 38400: its 90h is garbled.
    let now = p.now;
    p.device.power_cycle(now);
    assert!(p.run_until_event(Duration::from_secs(5), |e| *e == SessionEvent::StreamLost));
    let lost_at = p.now;
    assert!(
        lost_at - now <= Duration::from_millis(2300),
        "{:?}",
        lost_at - now
    );
    assert!(p.run_until_event(Duration::from_secs(20), |e| *e == SessionEvent::Ready));
    let n = p.measurements();
    p.run_until(p.now + Duration::from_secs(2));
    assert!(p.measurements() >= n + 8);
    assert_eq!(p.device.baud(), Baud::B38400);
}

#[test]
fn power_on_telegram_restarts_probing_at_the_current_baud() {
    let mut t = Duration::ZERO;
    let mut s = Session::new(quick_cfg(), t).unwrap();
    to_ready(&mut s, &mut t);
    let po = reply(0x90, b"LMS200;S18063;V02.19 ");
    s.handle_input(t, &po);
    let (b, c) = written(&mut s);
    assert_eq!(b, vec![Baud::B9600]);
    assert_eq!(c, vec![Command::SetMode(ModeRequest::OnRequest)]);
    assert!(events(&mut s).contains(&SessionEvent::PowerOn));
}

#[test]
fn recorded_telegrams_replay_to_the_same_measurements() {
    use lms200::reply::Reply;
    use lms200::session::Measurement;
    let cfg = SessionConfig {
        emit_telegrams: true,
        target_baud: Baud::B500000,
        config: ConfigPatch {
            measuring_mode: Some(MeasuringMode::Bits14FieldsAb),
            ..ConfigPatch::default()
        },
        ..SessionConfig::default()
    };
    let dev = device(EmulatorConfig {
        faults: FaultConfig {
            corrupt: 0.05,
            nak: 0.05,
            ..FaultConfig::default()
        },
        ..EmulatorConfig::default()
    });
    let mut p = Pair::new(
        Session::new(cfg, Duration::ZERO).unwrap(),
        dev,
        Duration::ZERO,
    );
    assert!(p.run_until_event(Duration::from_secs(30), |e| *e == SessionEvent::Ready));
    p.run_until(p.now + Duration::from_secs(3));
    let live: Vec<Measurement> = p
        .events
        .iter()
        .filter_map(|(_, e)| match e {
            SessionEvent::Measurement(m) => Some(m.clone()),
            _ => None,
        })
        .collect();
    // Replay: only the recorded telegrams and their times.
    let mut mode = MeasuringMode::Bits13FieldsAbDazzle;
    let mut replayed = Vec::new();
    for (_, e) in &p.events {
        let SessionEvent::Telegram { received_at, bytes } = e else {
            continue;
        };
        let t = lms200::Telegram::parse(bytes.as_bytes(), lms200::Direction::Reply).unwrap();
        let r = Reply::parse(&t).unwrap();
        match r.reply {
            Reply::Config(c) | Reply::ConfigWritten { config: c, .. } => mode = c.mode().unwrap(),
            Reply::Values(m) => {
                replayed.push(Measurement::from_values(&m, r.status, mode, *received_at))
            }
            _ => {}
        }
    }
    assert!(live.len() > 90, "{}", live.len());
    assert_eq!(replayed, live);
}
