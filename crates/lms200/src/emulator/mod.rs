//! An emulated LMS 200 (`lms200-protocol.md` §10), sans-IO: handed received bytes and the
//! current time, it yields the bytes to send **paced at the line rate** (10 bits per byte, so a
//! pseudo-terminal, which ignores baud settings, sees the real timing).
//!
//! It answers mode (20h, password included), baud (A0h at the **old** rate, then the switch),
//! variant (3Bh), configuration (74h/77h, 77h only in installation mode), status (31h), errors
//! (32h), counters (35h), type (3Ah), permanent baud (66h), scan requests (30h 01/08) and reset
//! (10h: 91h, then 90h at the power-on rate). In mode 24h it streams one B0h every N scan periods,
//! N = ⌈wire time / scan period⌉ (§8.3), with the values of a caller's [`ScanSource`].
//!
//! Like the real device (§9.4) a valid request **aborts the telegram being sent**; the stream
//! resumes with a fresh B0h. A bad CRC is answered with NAK; a wrong address with silence; a
//! partial request is dropped after 6 ms of host silence (§8.4); a command not allowed in the
//! current state, or not emulated (36h, 37h, 3Eh, 75h, 76h, 7Ch and field commands), gets 92h.
//!
//! Faults can be injected at random ([`FaultConfig`], seeded, deterministic) or once
//! ([`EmulatorCore::inject`]): corrupted bytes, dropped bytes, NAKs, dropped ACKs, false headers
//! inside scan data, 92h.

mod commands;
mod transmit;

use crate::command::{Baud, Variant, DEFAULT_PASSWORD};
use crate::config::{Config, MeasuringMode, Units};
use crate::decoder::{Decoder, Event};
use crate::frame::{Encoded, NAK, REPLY_ADDRESS_BIT};
use core::time::Duration;
use std::collections::VecDeque;

/// Mirror revolution period: 13.32 ms (§8.1).
pub const REVOLUTION: Duration = Duration::from_micros(13_320);

/// At 500 kBd the LMS sends at most 508 bytes per revolution (§8.3).
pub const MAX_BYTES_PER_REVOLUTION: u64 = 508;

/// Format of the value words a [`ScanSource`] must produce.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScanFormat {
    /// Units of the distance bits.
    pub units: Units,
    /// Measuring mode (number of distance bits, flag bits).
    pub mode: MeasuringMode,
    /// Variant (number of values, angles).
    pub variant: Variant,
}

/// Where the emulator's scans come from (the simulator, a recording, a constant…).
pub trait ScanSource {
    /// Fills `words` (one per value, ascending angle, `len` = the variant's value count or 180/181
    /// for partial scans) with raw value words in the current [`ScanFormat`].
    fn next_scan(&mut self, words: &mut [u16]);

    /// Called before the next scan whenever the format changes. The default ignores it.
    fn format_changed(&mut self, _format: ScanFormat) {}
}

/// A [`ScanSource`] from a closure that fills the words.
pub struct FnSource<F>(pub F);

impl<F: FnMut(&mut [u16])> ScanSource for FnSource<F> {
    fn next_scan(&mut self, words: &mut [u16]) {
        (self.0)(words)
    }
}

impl<S: ScanSource + ?Sized> ScanSource for Box<S> {
    fn next_scan(&mut self, words: &mut [u16]) {
        (**self).next_scan(words)
    }
    fn format_changed(&mut self, format: ScanFormat) {
        (**self).format_changed(format)
    }
}

/// The raw word for a range in metres: no echo (`…FFFh`) for NaN, ±∞ or negative ranges; out
/// of range (`…FF7h`) beyond the representable maximum (§7.4).
pub fn range_to_word(metres: f64, format: &ScanFormat) -> u16 {
    let mask = format.mode.distance_mask();
    if !metres.is_finite() || metres < 0.0 {
        return mask;
    }
    let units = (metres / format.units.metres_per_unit()).round();
    if units >= (mask - 8) as f64 {
        mask - 8
    } else {
        units as u16
    }
}

/// Random faults, each a probability per opportunity (0 = never). Deterministic for a seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultConfig {
    /// Per telegram sent: flip one bit of one byte (the CRC then fails).
    pub corrupt: f64,
    /// Per telegram sent: drop one byte.
    pub drop_byte: f64,
    /// Per valid request: answer NAK instead of processing it.
    pub nak: f64,
    /// Per valid request: process it but send no ACK.
    pub drop_ack: f64,
    /// Per B0h: overwrite two value bytes with a false `02 80` header.
    pub false_header: f64,
    /// Abort the telegram being sent when a request arrives, as the real device does (§9.4).
    pub abort_on_request: bool,
    /// Seed of the fault generator.
    pub seed: u64,
}

impl Default for FaultConfig {
    /// No random faults; abort on request on (real behaviour).
    fn default() -> Self {
        FaultConfig {
            corrupt: 0.0,
            drop_byte: 0.0,
            nak: 0.0,
            drop_ack: 0.0,
            false_header: 0.0,
            abort_on_request: true,
            seed: 0x5EED_1A5E,
        }
    }
}

/// A one-shot fault for the next opportunity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// Flip a bit in the next telegram sent.
    CorruptNext,
    /// Drop one byte of the next telegram sent.
    DropByteNext,
    /// NAK the next valid request.
    NakNext,
    /// Send no ACK for the next valid request.
    DropAckNext,
    /// Answer the next valid request with 92h.
    IncorrectCommandNext,
}

/// Emulator settings.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    /// LMS address (0…127).
    pub lms_address: u8,
    /// Baud at power-on (9600 unless made permanent with 66h 01).
    pub power_on_baud: Baud,
    /// Delay from power-on to the 90h telegram. The real unit takes up to 60 s (§6.7); the
    /// default 0.5 s keeps tests fast.
    pub power_on_delay: Duration,
    /// Send the 90h at power-on.
    pub send_power_on: bool,
    /// Processing delay before a reply (after the ACK): 10 ms, the low end of §10's 10-100 ms.
    pub reply_delay: Duration,
    /// Extra delay for 77h (EEPROM write): 100 ms (§10: 100 ms to a few seconds).
    pub config_write_delay: Duration,
    /// Status byte of every reply: 10h (§5).
    pub status: u8,
    /// Type string (BAh / 90h), at most 32 bytes: the real unit's `LMS200;S18063;V02.19 `.
    pub type_string: &'static [u8],
    /// Installation password.
    pub password: [u8; 8],
    /// Configuration at power-on: Table 6-8 (mode 00h, mm).
    pub config: Config,
    /// Variant at power-on: 180°/0.5°.
    pub variant: Variant,
    /// Random faults.
    pub faults: FaultConfig,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        EmulatorConfig {
            lms_address: 0,
            power_on_baud: Baud::B9600,
            power_on_delay: Duration::from_millis(500),
            send_power_on: true,
            reply_delay: Duration::from_millis(10),
            config_write_delay: Duration::from_millis(100),
            status: 0x10,
            type_string: b"LMS200;S18063;V02.19 ",
            password: DEFAULT_PASSWORD,
            config: Config::default(),
            variant: Variant::default(),
            faults: FaultConfig::default(),
        }
    }
}

/// What to do once a queued telegram is fully on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum After {
    None,
    SwitchBaud(Baud),
    PowerCycle,
}

#[derive(Debug, Clone)]
struct Out {
    data: Encoded,
    /// Bytes of `data` used (after a dropped byte).
    len: usize,
    pos: usize,
    /// A B0h: aborted when a request arrives.
    scan: bool,
    after: After,
}

/// Counters of the emulator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EmulatorStats {
    /// Valid requests received.
    pub requests: u64,
    /// Requests with a bad CRC (answered with NAK).
    pub crc_errors: u64,
    /// Scans sent (B0h telegrams queued).
    pub scans: u64,
    /// Scans aborted mid-telegram by a request.
    pub aborted_scans: u64,
    /// Faults injected.
    pub faults: u64,
    /// Bytes sent.
    pub bytes_sent: u64,
    /// Accepted 77h writes (EEPROM cycles).
    pub config_writes: u64,
}

/// The emulated device.
pub struct EmulatorCore<S: ScanSource> {
    cfg: EmulatorConfig,
    source: S,
    rx: Decoder,
    last_rx: Duration,
    baud: Baud,
    /// Baud the host's port is set to, if known (pty termios); a mismatch garbles the line.
    host_baud: Option<u32>,
    permanent_baud: bool,
    mode: u8,
    config: Config,
    variant: Variant,
    streaming: Option<Streaming>,
    /// Replies waiting for their processing delay.
    replies: VecDeque<(Duration, Encoded, After)>,
    tx: VecDeque<Out>,
    /// Time the line is free for the next byte.
    line_free_at: Duration,
    power_on_at: Option<Duration>,
    one_shot: VecDeque<Fault>,
    rng: u64,
    scan_words: [u16; 401],
    format_sent: Option<ScanFormat>,
    telegram_index: u8,
    epoch: Duration,
    partial_counter: u8,
    stats: EmulatorStats,
}

#[derive(Debug, Clone, Copy)]
struct Streaming {
    partial: bool,
    next_at: Duration,
}
impl<S: ScanSource> EmulatorCore<S> {
    /// A device switched on at `now`.
    pub fn new(cfg: EmulatorConfig, source: S, now: Duration) -> Self {
        let mut e = EmulatorCore {
            baud: cfg.power_on_baud,
            config: cfg.config,
            variant: cfg.variant,
            rng: cfg.faults.seed | 1,
            cfg,
            source,
            rx: Decoder::for_requests(),
            last_rx: now,
            host_baud: None,
            permanent_baud: false,
            mode: 0x25,
            streaming: None,
            replies: VecDeque::with_capacity(8),
            tx: VecDeque::with_capacity(16),
            line_free_at: now,
            power_on_at: None,
            one_shot: VecDeque::with_capacity(8),
            scan_words: [0; 401],
            format_sent: None,
            telegram_index: 0,
            epoch: now,
            partial_counter: 0,
            stats: EmulatorStats::default(),
        };
        e.power_on(now);
        e
    }

    fn power_on(&mut self, now: Duration) {
        self.baud = if self.permanent_baud {
            self.baud
        } else {
            self.cfg.power_on_baud
        };
        self.mode = 0x25;
        self.streaming = None;
        self.variant = self.cfg.variant;
        self.replies.clear();
        self.tx.clear();
        self.rx.clear();
        self.epoch = now;
        self.power_on_at = self
            .cfg
            .send_power_on
            .then_some(now + self.cfg.power_on_delay);
    }

    /// Switches the device off and on at `now` (power-on baud, mode 25h, 90h after the delay).
    pub fn power_cycle(&mut self, now: Duration) {
        self.power_on(now);
        self.line_free_at = now;
    }

    /// Queue a one-shot fault.
    pub fn inject(&mut self, f: Fault) {
        if self.one_shot.len() < self.one_shot.capacity() {
            self.one_shot.push_back(f);
        }
    }

    /// Changes the random fault settings.
    pub fn set_faults(&mut self, f: FaultConfig) {
        self.cfg.faults = f;
    }

    /// Tells the emulator the rate the host's port is set to (e.g. read from the pty's termios);
    /// `None` if unknown. When it differs from the device's rate, bytes in both directions are
    /// garbled as on a real line.
    pub fn set_host_baud(&mut self, bps: Option<u32>) {
        self.host_baud = bps;
    }

    /// The device's current line rate.
    pub fn baud(&self) -> Baud {
        self.baud
    }

    /// The operating mode (25h on request, 24h streaming, 00h installation…).
    pub fn mode(&self) -> u8 {
        self.mode
    }

    /// The configuration in force.
    pub fn config(&self) -> Config {
        self.config
    }

    /// The variant in force.
    pub fn variant(&self) -> Variant {
        self.variant
    }

    /// Counters.
    pub fn stats(&self) -> EmulatorStats {
        self.stats
    }

    /// The format the [`ScanSource`] is asked for (from the configuration and variant in force).
    pub fn scan_format(&self) -> ScanFormat {
        ScanFormat {
            units: self.config.unit().unwrap_or(Units::Millimetres),
            mode: self
                .config
                .mode()
                .unwrap_or(MeasuringMode::Bits13FieldsAbDazzle),
            variant: self.variant,
        }
    }

    fn line_ok(&self) -> bool {
        self.host_baud
            .is_none_or(|b| b == self.baud.bits_per_second())
    }

    fn rand(&mut self) -> u64 {
        // xorshift64*: deterministic, no dependency.
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && ((self.rand() >> 11) as f64 / (1u64 << 53) as f64) < p
    }

    fn take_one_shot(&mut self, f: Fault) -> bool {
        if let Some(i) = self.one_shot.iter().position(|x| *x == f) {
            self.one_shot.remove(i);
            self.stats.faults += 1;
            true
        } else {
            false
        }
    }

    /// Bytes received from the host at `now`.
    pub fn handle_input(&mut self, now: Duration, bytes: &[u8]) {
        self.handle_timeout(now);
        if bytes.is_empty() {
            return;
        }
        if !self.line_ok() {
            // Framing errors at the wrong rate: nothing intelligible arrives.
            self.last_rx = now;
            return;
        }
        // Host inter-byte gap > 6 ms drops a partial request (§8.4).
        if self.rx.has_partial() && now > self.last_rx + Duration::from_millis(6) {
            while self.rx.abort_partial() {
                while self.rx.poll().is_some() {}
            }
        }
        self.last_rx = now;
        let mut input = bytes;
        loop {
            let n = self.rx.push(input);
            input = &input[n..];
            loop {
                // Copy the request out: the event borrows the decoder.
                let item = match self.rx.poll() {
                    None => break,
                    Some(Event::Telegram(t)) => Encoded::from_raw(t.as_bytes()).ok(),
                    Some(Event::CrcError { .. }) => None,
                    Some(_) => continue,
                };
                match item {
                    Some(enc) => self.on_request(now, &enc),
                    None => {
                        self.stats.crc_errors += 1;
                        self.send_raw(now, &[NAK]);
                    }
                }
            }
            if input.is_empty() {
                break;
            }
        }
    }

    /// Advance timers: due replies, scans and the power-on telegram.
    pub fn handle_timeout(&mut self, now: Duration) {
        if let Some(t) = self.power_on_at {
            if now >= t {
                self.power_on_at = None;
                let ts = self.cfg.type_string;
                let addr = REPLY_ADDRESS_BIT | self.cfg.lms_address;
                if let Ok(enc) =
                    Encoded::new(addr, 0x90, &ts[..ts.len().min(32)], Some(self.cfg.status))
                {
                    self.queue(t, enc, false, After::None);
                }
            }
        }
        while let Some((t, _, _)) = self.replies.front() {
            if *t > now {
                break;
            }
            if let Some((t, enc, after)) = self.replies.pop_front() {
                let scan = enc.as_bytes().get(4) == Some(&0xB0);
                self.queue(t, enc, scan, after);
            }
        }
        if let Some(s) = self.streaming {
            if now >= s.next_at {
                // One scan per interval; skip intervals that passed while the line was busy.
                let interval = self.scan_interval();
                let mut next = s.next_at + interval;
                while next <= now {
                    next += interval;
                }
                if let Some(st) = self.streaming.as_mut() {
                    st.next_at = next;
                }
                if !self.tx.iter().any(|o| o.scan) {
                    if let Some(enc) = self.build_scan(now, s.partial) {
                        self.queue(s.next_at, enc, true, After::None);
                    }
                }
            }
        }
    }

    /// Writes into `out` the bytes whose wire time has come by `now`; returns the count.
    pub fn poll_transmit(&mut self, now: Duration, out: &mut [u8]) -> usize {
        self.handle_timeout(now);
        let mut k = 0;
        while k < out.len() {
            let Some(front) = self.tx.front() else { break };
            let bt = Duration::from_nanos(self.byte_time_ns(front.scan));
            if self.line_free_at + bt > now {
                break;
            }
            self.line_free_at += bt;
            let Some(front) = self.tx.front_mut() else {
                break;
            };
            let mut b = front.data.as_bytes()[front.pos];
            front.pos += 1;
            let done = front.pos >= front.len;
            let after = front.after;
            if !self.line_ok() {
                b = self.rand() as u8;
            }
            out[k] = b;
            k += 1;
            self.stats.bytes_sent += 1;
            if done {
                self.tx.pop_front();
                match after {
                    After::None => {}
                    After::SwitchBaud(b) => self.baud = b,
                    After::PowerCycle => self.power_on(self.line_free_at),
                }
            }
        }
        k
    }

    /// The next time something is due (a byte, a reply, a scan, the power-on telegram).
    pub fn poll_timeout(&self) -> Option<Duration> {
        let byte = self
            .tx
            .front()
            .map(|o| self.line_free_at + Duration::from_nanos(self.byte_time_ns(o.scan)));
        [
            byte,
            self.replies.front().map(|r| r.0),
            self.streaming.map(|s| s.next_at),
            self.power_on_at,
        ]
        .into_iter()
        .flatten()
        .min()
    }
}
