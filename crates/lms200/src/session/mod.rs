//! The host-side session: a sans-IO state machine that is handed the current time (quinn-proto
//! style). It never reads a clock, never sleeps and never touches a port.
//!
//! Start-up follows `lms200-protocol.md` §9.2:
//!
//! 1. **Baud detection**: for each rate (the target first, then 9600, 38400, 19200, 500k), set the
//!    host rate and send `20 25` (which also stops a stream left over from a previous run) until
//!    an A0h arrives.
//! 2. **Baud switch**: `20 4x`; the A0h arrives at the **old** rate; then the host switches and
//!    waits a settle delay.
//! 3. `3A` (type), `31` (status: mode, variant), `74` (configuration).
//! 4. Only if the configuration must change (each 77h is an EEPROM write, §6.4): `20 00
//!    <password>`, `77 …` (the F7h echo must equal what was sent), `20 25`.
//! 5. Only if the variant differs: `3B` (BBh must accept and echo it), in mode 25h.
//! 6. `20 24` to stream, or stay in 25h and request scans with `30 01`.
//!
//! Every request waits for an ACK (≤ 60 ms, §8.4; the default timeout adds margin); a NAK is
//! answered by resending after ≥ 30 ms; a missing ACK or reply by resending, up to
//! `max_attempts`. A 92h is a logic error and is not retried. B0h telegrams that arrive while a
//! reply is awaited are delivered as scans (§9.4). A 90h power-on telegram restarts the set-up.
//!
//! Drive it like this: after writing bytes or receiving bytes call [`Session::handle_input`];
//! when [`Session::poll_timeout`] expires call [`Session::handle_timeout`]; after either, drain
//! [`Session::poll_transmit`] (in order: baud changes and telegrams) and [`Session::poll_event`].

mod config;
mod replies;
mod requests;

use crate::command::{Baud, Command, Variant};
use crate::config::{Config, MeasuringMode, Units};
use crate::decoder::{Decoder, DecoderConfig, DecoderStats};
use crate::frame::{Direction, Encoded};
use crate::reply::{Info, PartialScan, StatusByte};
use core::fmt;
use core::time::Duration;
use std::collections::VecDeque;

pub use config::{ConfigPatch, SessionConfig, SessionConfigError, Timing};

/// Largest number of values in one measurement (100°/0.25°).
pub const MAX_VALUES: usize = 401;

/// Why the session failed or a step was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SessionError {
    /// No reply at any probed baud rate.
    #[error("no answer from the LMS at any baud rate")]
    NoAnswer,
    /// A request got no ACK/reply after all attempts.
    #[error("no reply to command {command:02X}h after all attempts")]
    Timeout {
        /// The command byte.
        command: u8,
    },
    /// A request was NAKed on every attempt.
    #[error("command {command:02X}h NAKed on every attempt")]
    Nak {
        /// The command byte.
        command: u8,
    },
    /// 92h: the command is not acceptable in the current state (not retried).
    #[error("LMS refused command {command:02X}h in its current state (92h)")]
    IncorrectCommand {
        /// The command byte.
        command: u8,
    },
    /// A0h with a non-zero result for a mode change (01: wrong password or fault).
    #[error("mode change 20 {sub:02X} refused (A0h result {result:02X}h)")]
    ModeRefused {
        /// The 20h sub-command.
        sub: u8,
        /// The A0h result byte.
        result: u8,
    },
    /// F7h rejected the configuration, or echoed a different one.
    #[error("configuration rejected by the LMS")]
    ConfigRejected,
    /// BBh refused the variant, or echoed a different one.
    #[error("variant refused by the LMS")]
    VariantRefused,
    /// A reply with the expected code was malformed.
    #[error("malformed reply {code:02X}h")]
    BadReply {
        /// The reply code.
        code: u8,
    },
    /// The operation needs a configured session.
    #[error("session not configured yet")]
    NotReady,
}

/// An owned measurement (B0h), ready for the pipeline.
#[derive(Clone, PartialEq)]
pub struct Measurement {
    /// Receive time of the telegram's last byte (the caller's clock).
    pub received_at: Duration,
    /// The INFO word.
    pub info: Info,
    /// Units of the values.
    pub units: Units,
    /// Measuring mode in force (from 74h), to split values into distance and flags.
    pub mode: MeasuringMode,
    /// Interlaced partial scan raster, if any.
    pub partial: Option<PartialScan>,
    /// Real-time indices (scan, telegram), if enabled.
    pub realtime: Option<(u8, u8)>,
    /// Status byte of the telegram.
    pub status: StatusByte,
    /// Number of values in `raw`.
    pub len: usize,
    /// Raw value words (first `len` used).
    pub raw: [u16; MAX_VALUES],
}

impl fmt::Debug for Measurement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Measurement")
            .field("received_at", &self.received_at)
            .field("len", &self.len)
            .field("units", &self.units)
            .field("status", &self.status)
            .finish()
    }
}

impl Measurement {
    /// Builds a measurement from a decoded B0h, exactly as the session does (use it to replay
    /// recorded telegrams to the same values).
    pub fn from_values(
        m: &crate::reply::MeasuredValues<'_>,
        status: StatusByte,
        mode: MeasuringMode,
        received_at: Duration,
    ) -> Self {
        let mut raw = [0u16; MAX_VALUES];
        let len = m.copy_raw(&mut raw);
        Measurement {
            received_at,
            info: m.info,
            units: m.units,
            mode,
            partial: m.partial,
            realtime: m.realtime,
            status,
            len,
            raw,
        }
    }

    /// The raw words.
    pub fn words(&self) -> &[u16] {
        &self.raw[..self.len]
    }
}

/// What the session tells its owner.
// `Measurement` is inline (≈ 830 bytes) on purpose: the event queue is preallocated, so a
// streaming session allocates nothing per scan; boxing would allocate per scan.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum SessionEvent {
    /// The LMS answered at this host baud.
    BaudDetected(Baud),
    /// The line now runs at this baud.
    BaudChanged(Baud),
    /// The type string (BAh), e.g. `LMS200;S18063;V02.19 `, up to 32 bytes.
    DeviceType {
        /// The bytes (first `len` used).
        bytes: [u8; 32],
        /// Length.
        len: usize,
    },
    /// The configuration read from the device (F4h).
    ConfigRead(Config),
    /// The configuration differed and was written (one EEPROM cycle).
    ConfigWritten(Config),
    /// The variant was switched.
    VariantSet(Variant),
    /// Set-up finished: the session is streaming (or idle in 25h if `stream` is off).
    Ready,
    /// Continuous output started (A0h to `20 24`).
    StreamingStarted,
    /// Continuous output stopped (A0h to `20 25`).
    StreamingStopped,
    /// A measurement.
    Measurement(Measurement),
    /// A received telegram, STX…CRC (only with `emit_telegrams`), before its effects.
    Telegram {
        /// Receive time (the `now` of the `handle_input` call that completed it).
        received_at: Duration,
        /// The bytes.
        bytes: Encoded,
    },
    /// A request was resent (NAK, missing ACK or reply).
    Retry {
        /// The command byte.
        command: u8,
        /// The attempt number about to be made (2 = first retry).
        attempt: u32,
    },
    /// The device reported power-on (90h); the set-up restarts.
    PowerOn,
    /// Streaming, but no measurement arrived within `stream_timeout`; the set-up restarts.
    StreamLost,
    /// The status byte reports an error or fatal condition (§9.5).
    DeviceFault(StatusByte),
    /// The session failed; it stays failed until [`Session::restart`].
    Failed(SessionError),
    /// An operation requested by the owner failed; the session goes on.
    OperationFailed(SessionError),
}

/// What the owner must do on the line, in order.
// `Encoded` is inline (818 bytes) on purpose: the transmit queue is preallocated and boxing would
// allocate per request.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Transmit {
    /// Change the host's baud rate (and discard pending input).
    SetBaud(Baud),
    /// Write these bytes.
    Write(Encoded),
}

/// Where the session is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Probing baud rates (index into the probe order).
    Probing(usize),
    /// Setting up (switch baud, read, configure…).
    Configuring,
    /// Configured; streaming or idle.
    Ready,
    /// Waiting for the 90h after a reset.
    Resetting,
    /// Failed; see the last [`SessionEvent::Failed`].
    Failed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    Probe,
    SwitchBaud,
    ReadType,
    ReadStatus,
    ReadConfig,
    EnterInstall,
    WriteConfig,
    LeaveInstall,
    SetVariant,
    StartStream,
    // Owner operations once ready.
    StopStream,
    StreamOn,
    RequestScan,
    Reset,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Wait {
    /// Waiting for the ACK until the deadline.
    Ack(Duration),
    /// ACKed; waiting for the reply until the deadline.
    Reply(Duration),
    /// NAKed; resend at this time.
    Resend(Duration),
}

#[derive(Debug, Clone)]
struct Pending {
    step: Step,
    cmd: Command,
    attempt: u32,
    wait: Wait,
    nak: bool,
}

/// Counters of the session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SessionStats {
    /// Requests written, retries included.
    pub requests: u64,
    /// Retries.
    pub retries: u64,
    /// NAKs received.
    pub naks: u64,
    /// Measurements delivered.
    pub measurements: u64,
    /// Measurements dropped because the event queue was full.
    pub dropped_events: u64,
}

/// Capacity of the event and transmit queues; allocated once at construction.
const QUEUE: usize = 32;

struct Inner {
    cfg: SessionConfig,
    state: State,
    baud: Baud,
    pending: Option<Pending>,
    /// A settle delay before the next step, after a baud change.
    settle_until: Option<Duration>,
    next_after_settle: Option<Step>,
    /// Reset: deadline for the 90h.
    reset_deadline: Option<Duration>,
    device_config: Option<Config>,
    device_variant: Option<Variant>,
    streaming: bool,
    ops: VecDeque<Step>,
    tx: VecDeque<Transmit>,
    events: VecDeque<SessionEvent>,
    stats: SessionStats,
    last_status_fault: bool,
    /// Bauds probed so far in this round (the round wraps around the probe order).
    probes_tried: usize,
    /// Time of the last measurement, or of the start of streaming.
    last_measurement: Duration,
}

/// The session state machine. See the module docs for the driving loop.
pub struct Session {
    decoder: Decoder,
    last_rx: Duration,
    inner: Inner,
}

impl fmt::Debug for Session {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Session")
            .field("state", &self.inner.state)
            .field("baud", &self.inner.baud)
            .field("stats", &self.inner.stats)
            .finish()
    }
}

impl Session {
    /// A session that starts probing at `now`.
    pub fn new(cfg: SessionConfig, now: Duration) -> Result<Self, SessionConfigError> {
        cfg.validate()?;
        let mut s = Session {
            decoder: Decoder::new(DecoderConfig {
                direction: Direction::Reply,
                lms_address: Some(cfg.lms_address),
            }),
            last_rx: now,
            inner: Inner {
                cfg,
                state: State::Probing(0),
                baud: cfg.probe_order()[0],
                pending: None,
                settle_until: None,
                next_after_settle: None,
                reset_deadline: None,
                device_config: None,
                device_variant: None,
                streaming: false,
                ops: VecDeque::with_capacity(8),
                tx: VecDeque::with_capacity(QUEUE),
                events: VecDeque::with_capacity(QUEUE),
                stats: SessionStats::default(),
                last_status_fault: false,
                probes_tried: 0,
                last_measurement: now,
            },
        };
        s.restart(now);
        Ok(s)
    }

    /// Starts over with baud detection (after a failure, or a reconnection of the port).
    pub fn restart(&mut self, now: Duration) {
        self.decoder.clear();
        let i = &mut self.inner;
        i.pending = None;
        i.settle_until = None;
        i.next_after_settle = None;
        i.reset_deadline = None;
        i.streaming = false;
        i.ops.clear();
        i.tx.clear();
        i.start_probe(0, now);
    }

    /// Feed bytes received from the line at `now`.
    pub fn handle_input(&mut self, now: Duration, bytes: &[u8]) {
        if !bytes.is_empty() {
            self.last_rx = now;
        }
        let mut input = bytes;
        loop {
            let n = self.decoder.push(input);
            input = &input[n..];
            while let Some(ev) = self.decoder.poll() {
                self.inner.on_event(now, ev);
            }
            if input.is_empty() {
                break;
            }
        }
    }

    /// Handle expired timers at `now` (call when [`Session::poll_timeout`] has passed; calling it
    /// early is harmless).
    pub fn handle_timeout(&mut self, now: Duration) {
        if self.decoder.has_partial()
            && now >= self.last_rx + self.inner.cfg.timing.inter_byte_timeout
        {
            while self.decoder.has_partial() {
                self.decoder.abort_partial();
                while let Some(ev) = self.decoder.poll() {
                    self.inner.on_event(now, ev);
                }
            }
        }
        self.inner.on_timeout(now);
    }

    /// The earliest time at which [`Session::handle_timeout`] must be called.
    #[must_use]
    pub fn poll_timeout(&self) -> Option<Duration> {
        let mut t = self.inner.next_deadline();
        if self.decoder.has_partial() {
            let d = self.last_rx + self.inner.cfg.timing.inter_byte_timeout;
            t = Some(t.map_or(d, |x| x.min(d)));
        }
        t
    }

    /// The next line action. A [`Transmit::SetBaud`] also means "discard pending input".
    #[must_use]
    pub fn poll_transmit(&mut self) -> Option<Transmit> {
        let t = self.inner.tx.pop_front()?;
        if let Transmit::SetBaud(_) = t {
            self.decoder.clear();
        }
        Some(t)
    }

    /// The next event for the owner.
    #[must_use]
    pub fn poll_event(&mut self) -> Option<SessionEvent> {
        self.inner.events.pop_front()
    }

    /// Switch continuous output on (`20 24`) or off (`20 25`). Needs a ready session.
    pub fn set_streaming(&mut self, now: Duration, on: bool) -> Result<(), SessionError> {
        self.op(now, if on { Step::StreamOn } else { Step::StopStream })
    }

    /// Request one scan (`30 01`); the measurement arrives as an event.
    pub fn request_scan(&mut self, now: Duration) -> Result<(), SessionError> {
        self.op(now, Step::RequestScan)
    }

    /// Reset the LMS (`10h`): 91h, then the 90h at the power-on baud, then the set-up again.
    pub fn reset(&mut self, now: Duration) -> Result<(), SessionError> {
        self.op(now, Step::Reset)
    }

    fn op(&mut self, now: Duration, step: Step) -> Result<(), SessionError> {
        if self.inner.state != State::Ready {
            return Err(SessionError::NotReady);
        }
        if self.inner.ops.len() >= self.inner.ops.capacity() {
            return Err(SessionError::NotReady);
        }
        self.inner.ops.push_back(step);
        self.inner.run_ops(now);
        Ok(())
    }

    /// Where the session is.
    pub fn state(&self) -> State {
        self.inner.state
    }

    /// The host baud the session currently expects.
    pub fn baud(&self) -> Baud {
        self.inner.baud
    }

    /// Whether continuous output is on.
    pub fn is_streaming(&self) -> bool {
        self.inner.streaming
    }

    /// The device configuration as last read or written.
    pub fn device_config(&self) -> Option<Config> {
        self.inner.device_config
    }

    /// Session counters.
    pub fn stats(&self) -> SessionStats {
        self.inner.stats
    }

    /// Decoder counters (telegrams, CRC errors, skipped bytes).
    pub fn decoder_stats(&self) -> DecoderStats {
        self.decoder.stats()
    }
}
