//! The error types: a wrapping error names its cause as `source()` and does not repeat it in
//! its own message, so that a chain printer (`outer: inner`) says each thing once.

use lms200::command::CommandError;
use lms200::config::ConfigError;
use lms200::session::{SessionConfigError, SessionError};
use lms200::{FrameError, ReplyError};
use std::error::Error;

fn chain(e: &dyn Error) -> Vec<String> {
    let mut out = vec![e.to_string()];
    let mut c = e.source();
    while let Some(x) = c {
        out.push(x.to_string());
        c = x.source();
    }
    out
}

#[test]
fn wrapping_errors_name_their_cause_once() {
    let e = ReplyError::Config(ConfigError::Length(33));
    assert_eq!(
        chain(&e),
        [
            "malformed configuration reply",
            "configuration block of 33 bytes, expected 34 (older firmware returns shorter records)"
        ]
    );
    let e = CommandError::Frame(FrameError::BufferTooSmall { needed: 900 });
    assert_eq!(chain(&e).len(), 2);
    assert!(!chain(&e)[0].contains("900"));
    // Leaves have no source.
    assert!(SessionError::NoAnswer.source().is_none());
    assert!(SessionConfigError("x").source().is_none());
}

#[cfg(feature = "serial")]
#[test]
fn driver_errors_carry_the_path_and_the_session_failure() {
    use lms200::driver::DriverError;
    let e = DriverError::Session {
        path: "/dev/ttyUSB0".into(),
        source: SessionError::Timeout { command: 0x20 },
    };
    assert_eq!(
        chain(&e),
        [
            "/dev/ttyUSB0: the session with the LMS failed",
            "no reply to command 20h after all attempts"
        ]
    );
    let e = DriverError::Io {
        path: "/tmp/x".into(),
        source: std::io::Error::other("not a tty"),
    };
    assert_eq!(
        chain(&e),
        ["cannot use /tmp/x as a serial port", "not a tty"]
    );
}
