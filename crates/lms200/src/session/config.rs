//! The session's configuration: the timing of the protocol, the device configuration wanted,
//! and the probing order of the baud rates.

use crate::command::{Baud, Variant, DEFAULT_PASSWORD};
use crate::config::{Config, MeasuringMode, Units, AVAILABILITY_REALTIME_INDICES};
use core::time::Duration;

/// Timeouts and delays (§8.4, §8.5, §9.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timing {
    /// Wait for the ACK after the last byte of a request is on the wire. The LMS answers within
    /// 60 ms (§8.4); 100 ms is the upper end of §9.5's "about 60-100 ms".
    pub ack_timeout: Duration,
    /// Delay before resending after a NAK: ≥ 30 ms (§4); 30 ms.
    pub nak_delay: Duration,
    /// Reply timeout for ordinary requests, after the ACK: 1 s ([STB], §9.5).
    pub reply_timeout: Duration,
    /// Reply timeout for 20h mode changes: 3 s (§8.4).
    pub mode_timeout: Duration,
    /// Reply timeout for 77h: 15 s ([STB]; [MRJ] saw up to 7 s).
    pub config_timeout: Duration,
    /// Wait after changing the host baud before the next request: 250 ms ([STB]).
    pub baud_settle: Duration,
    /// Wait for the 90h after a 10h reset: 60 s (§8.4).
    pub reset_timeout: Duration,
    /// Line silence after which a partial telegram is dropped and rescanned: 50 ms, above the
    /// LMS's 14 ms maximum inter-byte gap (§8.4; [STB] uses 35 ms).
    pub inter_byte_timeout: Duration,
    /// While streaming, no measurement for this long means the device was lost (power cycle,
    /// cable): the set-up restarts. 2 s: more than twice the longest scan interval of §8.3
    /// (852 ms, 100°/0.25° at 9600).
    pub stream_timeout: Duration,
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            ack_timeout: Duration::from_millis(100),
            nak_delay: Duration::from_millis(30),
            reply_timeout: Duration::from_secs(1),
            mode_timeout: Duration::from_secs(3),
            config_timeout: Duration::from_secs(15),
            baud_settle: Duration::from_millis(250),
            reset_timeout: Duration::from_secs(60),
            inter_byte_timeout: Duration::from_millis(50),
            stream_timeout: Duration::from_secs(2),
        }
    }
}

/// Which configuration fields the session enforces; `None` leaves the device's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ConfigPatch {
    /// Measuring mode (77h block D).
    pub measuring_mode: Option<MeasuringMode>,
    /// Units (block E).
    pub units: Option<Units>,
    /// Real-time indices in measurement telegrams (block C bit 1).
    pub realtime_indices: Option<bool>,
}

impl ConfigPatch {
    /// The configuration `current` with the patch applied.
    pub fn apply(&self, current: &Config) -> Config {
        let mut c = *current;
        if let Some(m) = self.measuring_mode {
            c.measuring_mode = m.code();
        }
        if let Some(u) = self.units {
            c.units = u.code();
        }
        if let Some(r) = self.realtime_indices {
            c.availability = if r {
                c.availability | AVAILABILITY_REALTIME_INDICES
            } else {
                c.availability & !AVAILABILITY_REALTIME_INDICES
            };
        }
        c
    }
}

/// Session settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionConfig {
    /// LMS address, 0…127 (0: every shipped unit).
    pub lms_address: u8,
    /// Line rate to run at. 38400 by default: the fastest RS-232 rate (500k needs RS-422).
    pub target_baud: Baud,
    /// Variant to set; `None` keeps the device's. Default 180°/0.5°.
    pub variant: Option<Variant>,
    /// Configuration to enforce (written only when it differs). Default: mm units, the rest kept.
    pub config: ConfigPatch,
    /// Installation password, default `SICK_LMS`.
    pub password: [u8; 8],
    /// Start continuous output (24h) once configured. Default true.
    pub stream: bool,
    /// Attempts per request (first try included): 3 ([TL] §4.3, [MRPT], [PLY]).
    pub max_attempts: u32,
    /// Attempts of `20 25` per probed baud: 2 (a streaming LMS may miss the first, §9.4).
    pub probe_attempts: u32,
    /// Timeouts.
    pub timing: Timing,
    /// Also emit every CRC-valid telegram received, with its receive time
    /// ([`SessionEvent::Telegram`]), for recording. Default false.
    pub emit_telegrams: bool,
}

impl Default for SessionConfig {
    fn default() -> Self {
        SessionConfig {
            lms_address: 0,
            target_baud: Baud::B38400,
            variant: Some(Variant::default()),
            config: ConfigPatch {
                units: Some(Units::Millimetres),
                ..ConfigPatch::default()
            },
            password: DEFAULT_PASSWORD,
            stream: true,
            max_attempts: 3,
            probe_attempts: 2,
            timing: Timing::default(),
            emit_telegrams: false,
        }
    }
}

/// A bad session setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("invalid session configuration: {0}")]
pub struct SessionConfigError(pub &'static str);

impl SessionConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), SessionConfigError> {
        if self.lms_address > 0x7F {
            return Err(SessionConfigError("lms_address must be 0..=127"));
        }
        if self.max_attempts == 0 || self.probe_attempts == 0 {
            return Err(SessionConfigError("attempts must be at least 1"));
        }
        if let Some(v) = self.variant {
            if !v.is_standard() {
                return Err(SessionConfigError("180°/0.25° is not a standard variant"));
            }
        }
        if self.timing.nak_delay < Duration::from_millis(30) {
            return Err(SessionConfigError("nak_delay must be at least 30 ms (§4)"));
        }
        if self.timing.inter_byte_timeout <= Duration::from_millis(14) {
            return Err(SessionConfigError(
                "inter_byte_timeout must exceed 14 ms (§8.4)",
            ));
        }
        Ok(())
    }

    /// Probing order: the target baud first, then 9600, 38400, 19200, 500k (§9.2).
    pub fn probe_order(&self) -> [Baud; 4] {
        let mut out = [self.target_baud; 4];
        let mut k = 1;
        for b in Baud::ALL {
            if b != self.target_baud {
                out[k] = b;
                k += 1;
            }
        }
        out
    }
}
