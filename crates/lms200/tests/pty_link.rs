//! The driver's tap and reconnection policy over a real pseudo-terminal, in real time: the tap
//! sees every byte the session received, in order; a pulled cable (the emulator's pty closed
//! while the LMS streams on) is reopened with the doubling backoff, and the outage is recorded.
#![cfg(all(unix, feature = "serial"))]

use lms200::decoder::{Decoder, DecoderConfig, Event};
use lms200::driver::{Cut, Driver, DriverConfig, DriverError, DriverEvent, PtyEmulator, Tap};
use lms200::emulator::{EmulatorConfig, FnSource};
use lms200::session::{SessionConfig, SessionEvent};
use lms200::{Baud, Direction};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn emu() -> PtyEmulator {
    let source = FnSource(|w: &mut [u16]| {
        for (i, x) in w.iter_mut().enumerate() {
            *x = 2000 + i as u16;
        }
    });
    let cfg = EmulatorConfig {
        power_on_delay: Duration::from_millis(50),
        ..EmulatorConfig::default()
    };
    PtyEmulator::spawn(cfg, source).expect("pseudo-terminal")
}

/// What a tap saw, in order.
#[derive(Debug, Clone, PartialEq)]
enum Seen {
    Received(Duration, Vec<u8>),
    Sent(Vec<u8>),
    Cut(Cut),
}

#[derive(Default)]
struct Recorder(Vec<Seen>);

impl Tap for Recorder {
    fn received(&mut self, at: Duration, _baud: Baud, bytes: &[u8]) {
        self.0.push(Seen::Received(at, bytes.to_vec()));
    }
    fn sent(&mut self, _at: Duration, bytes: &[u8]) {
        self.0.push(Seen::Sent(bytes.to_vec()));
    }
    fn cut(&mut self, _at: Duration, why: Cut) {
        self.0.push(Seen::Cut(why));
    }
}

/// A scratch folder with the symbolic link the driver opens (as a udev rule would give).
fn link_dir(name: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("lms200-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("ttyLMS");
    let _ = std::fs::remove_file(&link);
    (dir, link)
}

fn config(path: &Path) -> DriverConfig {
    DriverConfig {
        session: SessionConfig {
            target_baud: Baud::B500000,
            ..SessionConfig::default()
        },
        ..DriverConfig::new(path.to_string_lossy())
    }
}

/// Polls until `n` measurements (or `limit`), returning the other events with their times.
fn scans<T: Tap>(d: &mut Driver<T>, n: usize, limit: Duration) -> Vec<(Duration, DriverEvent)> {
    let end = Instant::now() + limit;
    let (mut got, mut other) = (0, Vec::new());
    while got < n {
        assert!(
            Instant::now() < end,
            "{got} of {n} scans; events: {other:?}"
        );
        match d.poll(Duration::from_millis(20)).expect("no driver error") {
            Some(DriverEvent::Session(SessionEvent::Measurement(_))) => got += 1,
            Some(e) => other.push((d.elapsed(), e)),
            None => {}
        }
    }
    other
}

#[test]
fn the_tap_sees_every_byte_the_session_received_in_order() {
    let e = emu();
    let mut cfg = config(Path::new(e.path()));
    cfg.session.emit_telegrams = true;
    let mut d = Driver::with_tap(cfg, Recorder::default()).unwrap();
    let mut session_telegrams = Vec::new();
    let mut measurements = 0;
    let end = Instant::now() + Duration::from_secs(20);
    // Until 30 scans, then until a poll returns nothing: every read has then reached the tap.
    loop {
        assert!(Instant::now() < end, "{measurements} scans");
        match d.poll(Duration::ZERO).unwrap() {
            Some(DriverEvent::Session(SessionEvent::Telegram { received_at, bytes })) => {
                session_telegrams.push((received_at, bytes.as_bytes().to_vec()));
            }
            Some(DriverEvent::Session(SessionEvent::Measurement(_))) => measurements += 1,
            None if measurements >= 30 => break,
            _ => {}
        }
    }
    // The tap's bytes, decoded as the session decodes, cut where the driver said.
    let mut dec = Decoder::new(DecoderConfig {
        direction: Direction::Reply,
        lms_address: Some(SessionConfig::default().lms_address),
    });
    let (mut tapped, mut sent, mut bauds) = (Vec::new(), 0u64, 0);
    for s in &d.tap().0 {
        match s {
            Seen::Received(at, bytes) => dec.feed(bytes, |ev| {
                if let Event::Telegram(t) = ev {
                    tapped.push((*at, t.as_bytes().to_vec()));
                }
            }),
            Seen::Cut(c) => {
                bauds += usize::from(matches!(c, Cut::BaudSet(_)));
                dec.clear();
            }
            Seen::Sent(bytes) => {
                let mut req = Decoder::for_requests();
                let mut n = 0;
                req.feed(bytes, |ev| {
                    n += usize::from(matches!(ev, Event::Telegram(_)))
                });
                assert_eq!(n, 1, "a write is one request telegram");
                sent += 1;
            }
        }
    }
    assert!(session_telegrams.len() > 30);
    // The same telegrams, in the same order, with the receive times of the reads they came in.
    assert_eq!(tapped, session_telegrams);
    assert_eq!(sent, d.session().stats().requests);
    // Probing at the target baud, at 9600, then the switch to 500k.
    assert!(bauds >= 2, "{bauds} baud changes");
}

#[test]
fn a_pulled_cable_is_reopened_with_a_doubling_backoff_and_its_outage_recorded() {
    let (dir, link) = link_dir("backoff");
    let mut e = emu();
    std::os::unix::fs::symlink(e.path(), &link).unwrap();
    let mut cfg = config(&link);
    cfg.reconnect_interval = Duration::from_millis(100);
    cfg.reconnect_max_interval = Duration::from_millis(400);
    cfg.retry_after_ready = true;
    let mut d = Driver::open(cfg).unwrap();
    scans(&mut d, 10, Duration::from_secs(20));
    // The cable comes out; the LMS streams on into the void.
    e.unplug();
    std::fs::remove_file(&link).unwrap();
    let mut failed = Vec::new();
    let mut lost = None;
    let end = Instant::now() + Duration::from_secs(10);
    while failed.len() < 5 {
        assert!(Instant::now() < end, "{failed:?}");
        match d.poll(Duration::from_millis(20)).unwrap() {
            Some(DriverEvent::Disconnected) => lost = Some(d.elapsed()),
            Some(DriverEvent::ReopenFailed { retry_in, .. }) => {
                failed.push((d.elapsed(), retry_in))
            }
            _ => {}
        }
    }
    let seen = lost.expect("a Disconnected event");
    let lost = d.outages().all()[0].lost_at;
    assert!(lost <= seen && seen < lost + Duration::from_millis(100));
    let waits: Vec<u64> = failed.iter().map(|f| f.1.as_millis() as u64).collect();
    assert_eq!(waits, [200, 400, 400, 400, 400]);
    // Each attempt when due: the first 100 ms after the loss, then after each announced wait.
    let mut due = lost + Duration::from_millis(100);
    for &(at, retry_in) in &failed {
        assert!(at >= due, "attempt at {at:?} before {due:?}");
        assert!(
            at < due + Duration::from_millis(300),
            "attempt at {at:?}, due {due:?}"
        );
        due = at + retry_in;
    }
    assert_eq!(d.outages().all()[0].reopen_attempts, 5);
    // Plugged back in: reopened, set up again, the stream goes on.
    let path = e.replug().unwrap().to_owned();
    std::os::unix::fs::symlink(&path, &link).unwrap();
    // The LMS streamed on: its scans arrive during the set-up too, so wait for the end of
    // the outage, then for scans after it.
    let mut ev = Vec::new();
    let end = Instant::now() + Duration::from_secs(20);
    while !ev
        .iter()
        .any(|(_, e)| matches!(e, DriverEvent::Recovered { .. }))
    {
        assert!(Instant::now() < end, "not recovered: {ev:?}");
        if let Some(e) = d.poll(Duration::from_millis(20)).unwrap() {
            ev.push((d.elapsed(), e));
        }
    }
    scans(&mut d, 10, Duration::from_secs(20));
    let at = |want: fn(&DriverEvent) -> bool| ev.iter().find(|(_, e)| want(e)).map(|x| x.0);
    let reconnected = at(|e| *e == DriverEvent::Reconnected).expect("Reconnected");
    let recovered = ev.iter().find_map(|(_, e)| match e {
        DriverEvent::Recovered { lost_for } => Some(*lost_for),
        _ => None,
    });
    let o = d.outages().all();
    assert_eq!((o.len(), d.outages().reopened()), (1, 1), "{o:?}");
    let o = &o[0];
    assert!(o.cause.starts_with(link.to_str().unwrap()), "{o:?}");
    assert!(o.reopen_attempts >= 6, "{o:?}");
    let (reopened, ready) = (o.reopened_at.unwrap(), o.ready_at.unwrap());
    assert!(
        lost < reopened && reopened <= reconnected && reopened < ready,
        "{o:?}"
    );
    assert_eq!(recovered, Some(ready - lost));
    assert!(d.outages().in_progress().is_none());
    e.stop();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_scanner_not_back_within_the_reconnect_timeout_is_an_error() {
    let (dir, link) = link_dir("not-back");
    let e = emu();
    std::os::unix::fs::symlink(e.path(), &link).unwrap();
    let mut cfg = config(&link);
    cfg.reconnect_timeout = Some(Duration::from_millis(700));
    let mut d = Driver::open(cfg).unwrap();
    scans(&mut d, 5, Duration::from_secs(20));
    e.unplug();
    std::fs::remove_file(&link).unwrap();
    let end = Instant::now() + Duration::from_secs(10);
    let err = loop {
        assert!(Instant::now() < end, "no error");
        if let Err(e) = d.poll(Duration::from_millis(20)) {
            break e;
        }
    };
    let DriverError::NotBack { lost_at, .. } = &err else {
        panic!("{err}");
    };
    assert!(d.elapsed() >= *lost_at + Duration::from_millis(700));
    assert!(err.to_string().contains("not back within"), "{err}");
    let o = &d.outages().all()[0];
    assert!(o.ready_at.is_none() && o.reopen_attempts >= 1, "{o:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
