//! End to end over a real pseudo-terminal: the emulator in a thread on the pty's master end,
//! the driver (serialport) on its slave path, in real time. Faults injected, an unplug/replug.
#![cfg(all(unix, feature = "serial"))]

use lms200::driver::{Driver, DriverConfig, DriverError, DriverEvent, PtyEmulator};
use lms200::emulator::{EmulatorConfig, FaultConfig, FnSource};
use lms200::session::{SessionConfig, SessionEvent};
use lms200::Baud;
use std::time::{Duration, Instant};

fn source() -> FnSource<impl FnMut(&mut [u16]) + Send> {
    FnSource(|w: &mut [u16]| {
        for (i, x) in w.iter_mut().enumerate() {
            *x = 2000 + i as u16;
        }
    })
}

fn emu(faults: FaultConfig) -> PtyEmulator {
    PtyEmulator::spawn(
        EmulatorConfig {
            power_on_delay: Duration::from_millis(50),
            faults,
            ..EmulatorConfig::default()
        },
        source(),
    )
    .expect("pseudo-terminal")
}

/// Polls until `n` measurements, returning them and whether a Ready/Reconnected came.
fn scans(
    d: &mut Driver,
    n: usize,
    timeout: Duration,
) -> Result<(usize, Vec<DriverEvent>), DriverError> {
    let end = Instant::now() + timeout;
    let mut got = 0;
    let mut other = Vec::new();
    while got < n && Instant::now() < end {
        match d.poll(Duration::from_millis(50))? {
            Some(DriverEvent::Session(SessionEvent::Measurement(m))) => {
                assert_eq!(m.len, 361);
                assert_eq!(m.words()[10], 2010);
                got += 1;
            }
            Some(e) => other.push(e),
            None => {}
        }
    }
    Ok((got, other))
}

#[test]
fn driver_over_a_pty_streams_at_500k_with_faults() {
    let e = emu(FaultConfig {
        corrupt: 0.03,
        drop_byte: 0.02,
        nak: 0.05,
        drop_ack: 0.05,
        ..FaultConfig::default()
    });
    let mut cfg = DriverConfig::new(e.path());
    cfg.session = SessionConfig {
        target_baud: Baud::B500000,
        ..SessionConfig::default()
    };
    let mut d = Driver::open(cfg).expect("open pty");
    let (n, other) = scans(&mut d, 100, Duration::from_secs(20)).expect("no driver error");
    assert_eq!(n, 100, "events: {other:?}");
    assert!(
        other.contains(&DriverEvent::Session(SessionEvent::BaudChanged(
            Baud::B500000
        )))
    );
    assert!(e.stats().scans >= 100);
    // One-shot faults while streaming: the stream goes on.
    e.inject(lms200::emulator::Fault::CorruptNext);
    e.inject(lms200::emulator::Fault::DropByteNext);
    let (n, _) = scans(&mut d, 20, Duration::from_secs(10)).unwrap();
    assert_eq!(n, 20);
    assert!(d.session().decoder_stats().crc_errors >= 1);
}

#[test]
fn driver_reconnects_after_unplug_and_replug() {
    let dir = std::env::temp_dir().join(format!("lms200-replug-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("ttyLMS");
    let _ = std::fs::remove_file(&link);
    let e1 = emu(FaultConfig::default());
    std::os::unix::fs::symlink(e1.path(), &link).unwrap();
    let mut cfg = DriverConfig::new(link.to_string_lossy());
    cfg.session = SessionConfig {
        target_baud: Baud::B500000,
        ..SessionConfig::default()
    };
    cfg.reconnect_interval = Duration::from_millis(200);
    let mut d = Driver::open(cfg).unwrap();
    assert_eq!(scans(&mut d, 10, Duration::from_secs(20)).unwrap().0, 10);
    // Unplug: the pty vanishes.
    e1.stop();
    std::fs::remove_file(&link).unwrap();
    let (n, ev) = scans(&mut d, 1, Duration::from_secs(2)).unwrap();
    assert_eq!(n, 0);
    assert!(ev.contains(&DriverEvent::Disconnected), "{ev:?}");
    // Replug: a new device at the same path.
    let e2 = emu(FaultConfig::default());
    std::os::unix::fs::symlink(e2.path(), &link).unwrap();
    let (n, ev) = scans(&mut d, 10, Duration::from_secs(20)).unwrap();
    assert_eq!(n, 10, "{ev:?}");
    assert!(ev.contains(&DriverEvent::Reconnected));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn clear_errors_for_wrong_ports() {
    let e = Driver::open(DriverConfig::new("/dev/lms200-does-not-exist")).unwrap_err();
    assert!(matches!(e, DriverError::NotFound { .. }), "{e}");
    assert!(e.to_string().contains("not found"));
    // A path that is not a serial port.
    let f = std::env::temp_dir().join(format!("lms200-not-a-tty-{}", std::process::id()));
    std::fs::write(&f, b"x").unwrap();
    let e = Driver::open(DriverConfig::new(f.to_string_lossy())).unwrap_err();
    assert!(matches!(e, DriverError::Io { .. }), "{e}");
    let _ = std::fs::remove_file(&f);
}

#[test]
fn no_answer_at_any_baud_on_a_silent_port() {
    // A pty with nobody on the other end.
    let (_master, slave) = serialport::TTYPort::pair().unwrap();
    let path = serialport::SerialPort::name(&slave).unwrap();
    let mut d = Driver::open(DriverConfig::new(path)).unwrap();
    let start = Instant::now();
    let err = loop {
        match d.poll(Duration::from_millis(100)) {
            Err(e) => break e,
            Ok(_) if start.elapsed() > Duration::from_secs(10) => panic!("no error"),
            Ok(_) => {}
        }
    };
    assert!(matches!(err, DriverError::NoAnswer { .. }), "{err}");
    assert!(err.to_string().contains("no answer"));
}
