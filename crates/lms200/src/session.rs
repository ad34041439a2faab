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

use crate::command::{Baud, Command, ModeRequest, Variant, DEFAULT_PASSWORD};
use crate::config::{Config, MeasuringMode, Units, AVAILABILITY_REALTIME_INDICES};
use crate::decoder::{Decoder, DecoderConfig, DecoderStats, Event};
use crate::frame::{wire_time_us, Direction, Encoded};
use crate::reply::{Info, PartialScan, Reply, ReplyTelegram, StatusByte};
use core::fmt;
use core::time::Duration;
use std::collections::VecDeque;

/// Largest number of values in one measurement (100°/0.25°).
pub const MAX_VALUES: usize = 401;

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

impl Inner {
    fn event(&mut self, e: SessionEvent) {
        if self.events.len() >= QUEUE {
            // Keep the newest: drop the oldest event.
            self.events.pop_front();
            self.stats.dropped_events += 1;
        }
        self.events.push_back(e);
    }

    fn fail(&mut self, e: SessionError) {
        self.pending = None;
        self.settle_until = None;
        self.state = State::Failed;
        self.event(SessionEvent::Failed(e));
    }

    fn next_deadline(&self) -> Option<Duration> {
        let p = self.pending.as_ref().map(|p| match p.wait {
            Wait::Ack(t) | Wait::Reply(t) | Wait::Resend(t) => t,
        });
        let watchdog = (self.streaming && self.state == State::Ready)
            .then_some(self.last_measurement + self.cfg.timing.stream_timeout);
        [p, self.settle_until, self.reset_deadline, watchdog]
            .into_iter()
            .flatten()
            .min()
    }

    fn set_baud(&mut self, b: Baud) {
        self.baud = b;
        self.tx.push_back(Transmit::SetBaud(b));
    }

    /// Starts a probing round at `idx` of the probe order.
    fn start_probe(&mut self, idx: usize, now: Duration) {
        self.probes_tried = 0;
        self.start_probe_at(idx, now);
    }

    fn start_probe_at(&mut self, idx: usize, now: Duration) {
        self.state = State::Probing(idx);
        let b = self.cfg.probe_order()[idx];
        self.set_baud(b);
        self.send(
            Step::Probe,
            Command::SetMode(ModeRequest::OnRequest),
            1,
            now,
        );
    }

    fn command_for(&self, step: Step) -> Command {
        let cfg = &self.cfg;
        match step {
            Step::Probe | Step::LeaveInstall | Step::StopStream => {
                Command::SetMode(ModeRequest::OnRequest)
            }
            Step::SwitchBaud => Command::SetMode(ModeRequest::SetBaud(cfg.target_baud)),
            Step::ReadType => Command::Type,
            Step::ReadStatus => Command::Status,
            Step::ReadConfig => Command::ReadConfig,
            Step::EnterInstall => Command::SetMode(ModeRequest::Installation {
                password: cfg.password,
            }),
            Step::WriteConfig => {
                Command::WriteConfig(cfg.config.apply(&self.device_config.unwrap_or_default()))
            }
            Step::SetVariant => Command::SetVariant(cfg.variant.unwrap_or_default()),
            Step::StartStream | Step::StreamOn => Command::SetMode(ModeRequest::StreamAll),
            Step::RequestScan => Command::RequestValues(1),
            Step::Reset => Command::Reset,
        }
    }

    fn send(&mut self, step: Step, cmd: Command, attempt: u32, now: Duration) {
        let enc = cmd.encode(self.cfg.lms_address);
        let wire = Duration::from_micros(wire_time_us(
            enc.as_bytes().len(),
            self.baud.bits_per_second(),
        ));
        self.tx.push_back(Transmit::Write(enc));
        self.stats.requests += 1;
        self.pending = Some(Pending {
            step,
            cmd,
            attempt,
            wait: Wait::Ack(now + wire + self.cfg.timing.ack_timeout),
            nak: false,
        });
    }

    fn reply_timeout(&self, step: Step) -> Duration {
        let t = &self.cfg.timing;
        match step {
            Step::WriteConfig => t.config_timeout,
            Step::Probe => t.reply_timeout,
            Step::Reset => t.reply_timeout,
            _ => match self.command_for(step) {
                Command::SetMode(_) => t.mode_timeout,
                _ => t.reply_timeout,
            },
        }
    }

    /// Resend or give up after a NAK or timeout.
    fn retry(&mut self, now: Duration, nak: bool) {
        let Some(p) = self.pending.clone() else {
            return;
        };
        let limit = if p.step == Step::Probe {
            self.cfg.probe_attempts
        } else {
            self.cfg.max_attempts
        };
        if p.attempt >= limit {
            self.pending = None;
            if let State::Probing(i) = self.state {
                if self.probes_tried + 1 < 4 {
                    self.probes_tried += 1;
                    self.start_probe_at((i + 1) % 4, now);
                } else {
                    self.fail(SessionError::NoAnswer);
                }
                return;
            }
            let command = p.cmd.code();
            let e = if nak || p.nak {
                SessionError::Nak { command }
            } else {
                SessionError::Timeout { command }
            };
            if self.state == State::Ready {
                self.event(SessionEvent::OperationFailed(e));
                self.run_ops(now);
            } else {
                self.fail(e);
            }
            return;
        }
        self.stats.retries += 1;
        self.event(SessionEvent::Retry {
            command: p.cmd.code(),
            attempt: p.attempt + 1,
        });
        if nak {
            self.pending = Some(Pending {
                wait: Wait::Resend(now + self.cfg.timing.nak_delay),
                nak: true,
                ..p
            });
        } else {
            self.send(p.step, p.cmd, p.attempt + 1, now);
            if let Some(q) = self.pending.as_mut() {
                q.nak = p.nak;
            }
        }
    }

    fn on_timeout(&mut self, now: Duration) {
        if self.streaming
            && self.state == State::Ready
            && self.pending.is_none()
            && now >= self.last_measurement + self.cfg.timing.stream_timeout
        {
            self.event(SessionEvent::StreamLost);
            self.streaming = false;
            self.ops.clear();
            self.start_probe(0, now);
            return;
        }
        if let Some(t) = self.settle_until {
            if now >= t {
                self.settle_until = None;
                if let Some(step) = self.next_after_settle.take() {
                    let cmd = self.command_for(step);
                    self.send(step, cmd, 1, now);
                }
            }
        }
        if let Some(t) = self.reset_deadline {
            if now >= t {
                self.reset_deadline = None;
                // No 90h: probe anyway, it may have been missed.
                self.start_probe(0, now);
            }
        }
        let Some(p) = self.pending.clone() else {
            return;
        };
        match p.wait {
            Wait::Resend(t) if now >= t => {
                self.send(p.step, p.cmd, p.attempt + 1, now);
                if let Some(q) = self.pending.as_mut() {
                    q.nak = true;
                }
            }
            Wait::Ack(t) | Wait::Reply(t) if now >= t => self.retry(now, false),
            _ => {}
        }
    }

    fn on_event(&mut self, now: Duration, ev: Event<'_>) {
        match ev {
            Event::Ack => {
                let step = match &self.pending {
                    Some(p) if matches!(p.wait, Wait::Ack(_)) => p.step,
                    _ => return, // unexpected ACKs are ignored (§4)
                };
                let t = self.reply_timeout(step);
                if let Some(p) = self.pending.as_mut() {
                    p.wait = Wait::Reply(now + t);
                }
            }
            Event::Nak => {
                self.stats.naks += 1;
                if matches!(self.pending.as_ref().map(|p| p.wait), Some(Wait::Ack(_))) {
                    self.retry(now, true);
                }
            }
            Event::Telegram(t) => {
                if self.cfg.emit_telegrams {
                    if let Ok(bytes) = Encoded::from_raw(t.as_bytes()) {
                        self.event(SessionEvent::Telegram {
                            received_at: now,
                            bytes,
                        });
                    }
                }
                match Reply::parse(&t) {
                    Ok(r) => self.on_reply(now, t.code(), r),
                    Err(_) => {
                        if self.pending.as_ref().map(|p| p.cmd.reply_code()) == Some(t.code()) {
                            self.fail(SessionError::BadReply { code: t.code() });
                        }
                    }
                }
            }
            Event::Skipped(_) | Event::CrcError { .. } => {}
        }
    }

    fn on_reply(&mut self, now: Duration, code: u8, r: ReplyTelegram<'_>) {
        let fault = r.status.is_faulty();
        if fault && !self.last_status_fault {
            self.event(SessionEvent::DeviceFault(r.status));
        }
        self.last_status_fault = fault;
        match r.reply {
            Reply::Values(m) => {
                let mode = self
                    .device_config
                    .and_then(|c| c.mode())
                    .unwrap_or(MeasuringMode::Bits13FieldsAbDazzle);
                self.stats.measurements += 1;
                self.last_measurement = now;
                self.event(SessionEvent::Measurement(Measurement::from_values(
                    &m, r.status, mode, now,
                )));
                if self.pending.as_ref().map(|p| p.step) == Some(Step::RequestScan) {
                    self.pending = None;
                    self.run_ops(now);
                }
                return;
            }
            Reply::PowerOn(_) => {
                if self.state != State::Resetting {
                    self.event(SessionEvent::PowerOn);
                    self.ops.clear();
                }
                self.reset_deadline = None;
                self.pending = None;
                self.streaming = false;
                // The 90h arrived at the current host baud: probe there first.
                let idx = self
                    .cfg
                    .probe_order()
                    .iter()
                    .position(|b| *b == self.baud)
                    .unwrap_or(0);
                self.start_probe(idx, now);
                return;
            }
            _ => {}
        }
        let Some(p) = self.pending.clone() else {
            return;
        };
        if code == 0x92 {
            let e = SessionError::IncorrectCommand {
                command: p.cmd.code(),
            };
            self.pending = None;
            if self.state == State::Ready {
                self.event(SessionEvent::OperationFailed(e));
                self.run_ops(now);
            } else {
                self.fail(e);
            }
            return;
        }
        if code != p.cmd.reply_code() {
            return; // not ours (late duplicate, or unrelated)
        }
        self.pending = None;
        self.on_step_done(now, p, r.reply);
    }

    fn on_step_done(&mut self, now: Duration, p: Pending, reply: Reply<'_>) {
        let next = |s: &mut Self, step: Step| {
            let cmd = s.command_for(step);
            s.send(step, cmd, 1, now);
        };
        match (p.step, reply) {
            (Step::Probe, Reply::ModeChange { result: 0 }) => {
                self.state = State::Configuring;
                self.event(SessionEvent::BaudDetected(self.baud));
                if self.baud != self.cfg.target_baud {
                    next(self, Step::SwitchBaud);
                } else {
                    next(self, Step::ReadType);
                }
            }
            (Step::SwitchBaud, Reply::ModeChange { result: 0 }) => {
                let b = self.cfg.target_baud;
                self.set_baud(b);
                self.event(SessionEvent::BaudChanged(b));
                self.settle_until = Some(now + self.cfg.timing.baud_settle);
                self.next_after_settle = Some(Step::ReadType);
            }
            (Step::ReadType, Reply::Type(s)) => {
                let mut bytes = [0u8; 32];
                let len = s.len().min(32);
                bytes[..len].copy_from_slice(&s[..len]);
                self.event(SessionEvent::DeviceType { bytes, len });
                next(self, Step::ReadStatus);
            }
            (Step::ReadStatus, Reply::Status(st)) => {
                self.device_variant = st.variant();
                next(self, Step::ReadConfig);
            }
            (Step::ReadConfig, Reply::Config(c)) => {
                self.device_config = Some(c);
                self.event(SessionEvent::ConfigRead(c));
                if self.cfg.config.apply(&c) != c {
                    next(self, Step::EnterInstall);
                } else {
                    self.after_config(now);
                }
            }
            (Step::EnterInstall, Reply::ModeChange { result: 0 }) => next(self, Step::WriteConfig),
            (Step::WriteConfig, Reply::ConfigWritten { accepted, config }) => {
                let want = match p.cmd {
                    Command::WriteConfig(c) => c,
                    _ => unreachable!("WriteConfig step sends 77h"),
                };
                if !accepted || config != want {
                    self.device_config = Some(config);
                    self.fail(SessionError::ConfigRejected);
                    return;
                }
                self.device_config = Some(config);
                self.event(SessionEvent::ConfigWritten(config));
                next(self, Step::LeaveInstall);
            }
            (Step::LeaveInstall, Reply::ModeChange { result: 0 }) => self.after_config(now),
            (Step::SetVariant, r @ Reply::Variant { accepted, .. }) => {
                let want = self.cfg.variant.unwrap_or_default();
                if !accepted || r.variant() != Some(want) {
                    self.fail(SessionError::VariantRefused);
                    return;
                }
                self.device_variant = Some(want);
                self.event(SessionEvent::VariantSet(want));
                self.after_variant(now);
            }
            (Step::StartStream, Reply::ModeChange { result: 0 }) => {
                self.streaming = true;
                self.last_measurement = now;
                self.event(SessionEvent::StreamingStarted);
                self.become_ready(now);
            }
            (Step::StreamOn, Reply::ModeChange { result: 0 }) => {
                self.streaming = true;
                self.last_measurement = now;
                self.event(SessionEvent::StreamingStarted);
                self.run_ops(now);
            }
            (Step::StopStream, Reply::ModeChange { result: 0 }) => {
                self.streaming = false;
                self.event(SessionEvent::StreamingStopped);
                self.run_ops(now);
            }
            (Step::Reset, Reply::ResetAck) => {
                self.state = State::Resetting;
                self.streaming = false;
                // The LMS restarts at its power-on baud (9600 unless made permanent, §6.7).
                self.set_baud(Baud::B9600);
                self.reset_deadline = Some(now + self.cfg.timing.reset_timeout);
            }
            (step, Reply::ModeChange { result }) => {
                let sub = match p.cmd {
                    Command::SetMode(m) => m.sub(),
                    _ => 0,
                };
                let e = SessionError::ModeRefused { sub, result };
                if self.state == State::Ready && matches!(step, Step::StreamOn | Step::StopStream) {
                    self.event(SessionEvent::OperationFailed(e));
                    self.run_ops(now);
                } else {
                    self.fail(e);
                }
            }
            (_, _) => self.fail(SessionError::BadReply {
                code: p.cmd.reply_code(),
            }),
        }
    }

    fn after_config(&mut self, now: Duration) {
        match self.cfg.variant {
            Some(v) if self.device_variant != Some(v) => {
                let cmd = self.command_for(Step::SetVariant);
                self.send(Step::SetVariant, cmd, 1, now);
            }
            _ => self.after_variant(now),
        }
    }

    fn after_variant(&mut self, now: Duration) {
        if self.cfg.stream {
            let cmd = self.command_for(Step::StartStream);
            self.send(Step::StartStream, cmd, 1, now);
        } else {
            self.become_ready(now);
        }
    }

    fn become_ready(&mut self, now: Duration) {
        self.state = State::Ready;
        self.event(SessionEvent::Ready);
        self.run_ops(now);
    }

    /// Starts the next owner operation if none is in flight.
    fn run_ops(&mut self, now: Duration) {
        if self.pending.is_some() || self.state != State::Ready {
            return;
        }
        if let Some(step) = self.ops.pop_front() {
            let cmd = self.command_for(step);
            self.send(step, cmd, 1, now);
        }
    }
}
