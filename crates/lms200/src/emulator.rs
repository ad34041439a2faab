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

use crate::command::{Baud, Command, ModeRequest, Variant, DEFAULT_PASSWORD};
use crate::config::{Config, MeasuringMode, Units};
use crate::decoder::{Decoder, Event};
use crate::frame::{wire_time_us, Encoded, ACK, NAK, REPLY_ADDRESS_BIT};
use crate::reply::{PartialScan, STATUS_DATA_LEN};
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

    fn send_raw(&mut self, now: Duration, b: &[u8]) {
        if let Ok(data) = Encoded::from_raw(b) {
            self.queue(now, data, false, After::None);
        }
    }

    fn queue(&mut self, now: Duration, mut data: Encoded, scan: bool, after: After) {
        let mut len = data.as_bytes().len();
        if len > 1 {
            let corrupt = self.take_one_shot(Fault::CorruptNext) || {
                let p = self.cfg.faults.corrupt;
                self.chance(p) && {
                    self.stats.faults += 1;
                    true
                }
            };
            if corrupt {
                let r = self.rand() as usize;
                let k = 1 + r % (len - 1);
                data.as_mut_bytes()[k] ^= 1 << ((r >> 16) % 8);
            }
            let drop = self.take_one_shot(Fault::DropByteNext) || {
                let p = self.cfg.faults.drop_byte;
                self.chance(p) && {
                    self.stats.faults += 1;
                    true
                }
            };
            if drop {
                let k = 1 + self.rand() as usize % (len - 1);
                data.as_mut_bytes().copy_within(k + 1..len, k);
                len -= 1;
            }
        }
        if self.tx.is_empty() && self.line_free_at < now {
            self.line_free_at = now;
        }
        if self.tx.len() < self.tx.capacity() {
            self.tx.push_back(Out {
                data,
                len,
                pos: 0,
                scan,
                after,
            });
        }
    }

    fn reply(&mut self, now: Duration, code: u8, data: &[u8], delay: Duration, after: After) {
        let addr = REPLY_ADDRESS_BIT | self.cfg.lms_address;
        if let Ok(enc) = Encoded::new(addr, code, data, Some(self.cfg.status)) {
            if self.replies.len() < self.replies.capacity() {
                self.replies.push_back((now + delay, enc, after));
            }
        }
    }

    fn on_request(&mut self, now: Duration, enc: &Encoded) {
        let Ok(t) = crate::frame::Telegram::parse(enc.as_bytes(), crate::Direction::Request) else {
            return;
        };
        let addr = t.lms_address();
        if addr != 0 && addr != self.cfg.lms_address {
            return; // wrong address: silence (§4)
        }
        self.stats.requests += 1;
        let nak = self.take_one_shot(Fault::NakNext) || {
            let p = self.cfg.faults.nak;
            self.chance(p)
        };
        if nak {
            self.send_raw(now, &[NAK]);
            return;
        }
        if self.cfg.faults.abort_on_request {
            self.abort_transmission();
        }
        let drop_ack = self.take_one_shot(Fault::DropAckNext) || {
            let p = self.cfg.faults.drop_ack;
            self.chance(p)
        };
        if !drop_ack {
            self.send_raw(now, &[ACK]);
        }
        let d = self.cfg.reply_delay;
        if self.take_one_shot(Fault::IncorrectCommandNext) {
            self.reply(now, 0x92, &[], d, After::None);
            return;
        }
        match Command::parse(&t) {
            Ok(cmd) => self.execute(now, cmd),
            Err(_) => self.reply(now, 0x92, &[], d, After::None),
        }
    }

    /// Aborts a scan telegram being sent and drops queued scans (§9.4).
    fn abort_transmission(&mut self) {
        if let Some(front) = self.tx.front() {
            if front.scan && front.pos > 0 {
                self.tx.pop_front();
                self.stats.aborted_scans += 1;
            }
        }
        self.tx.retain(|o| !o.scan || o.pos > 0);
    }

    fn execute(&mut self, now: Duration, cmd: Command) {
        let d = self.cfg.reply_delay;
        let install = self.mode == 0x00;
        match cmd {
            Command::SetMode(m) => self.set_mode(now, m),
            Command::Reset => {
                self.streaming = None;
                self.reply(now, 0x91, &[], d, After::PowerCycle);
            }
            Command::RequestValues(1) => self.reply_scan(now, false, d),
            Command::RequestValues(8) => self.reply_scan(now, true, d),
            Command::Status => {
                let s = self.status_block();
                self.reply(now, 0xB1, &s, d, After::None);
            }
            Command::Errors => self.reply(now, 0xB2, &[], d, After::None),
            Command::OperatingCounters
            | Command::Other {
                code: 0x35, len: 2, ..
            } => self.reply(now, 0xB5, &[0, 0, 1, 0], d, After::None),
            Command::Type => {
                let ts = self.cfg.type_string;
                self.reply(now, 0xBA, &ts[..ts.len().min(32)], d, After::None)
            }
            Command::SetVariant(v) => {
                let mut data = [0u8; 5];
                data[1..3].copy_from_slice(&v.angle_deg().to_le_bytes());
                data[3..5].copy_from_slice(&v.resolution_cdeg().to_le_bytes());
                if v.is_standard() {
                    self.variant = v;
                    data[0] = 1;
                }
                self.reply(now, 0xBB, &data, d, After::None);
            }
            Command::Permanent(x) if install && x <= 2 => {
                if x <= 1 {
                    self.permanent_baud = x == 1;
                }
                self.reply(now, 0xE6, &[1, x], d, After::None);
            }
            Command::ReadConfig => {
                let c = self.config.to_bytes();
                self.reply(now, 0xF4, &c, d, After::None);
            }
            Command::WriteConfig(c) if install => {
                let mut data = [0u8; 35];
                let ok = c.mode().is_some() && c.unit().is_some();
                if ok {
                    self.config = c;
                    self.stats.config_writes += 1;
                }
                data[0] = ok as u8;
                data[1..].copy_from_slice(&self.config.to_bytes());
                let delay = d + self.cfg.config_write_delay;
                self.reply(now, 0xF7, &data, delay, After::None);
            }
            Command::ReadConfig2 => self.reply(now, 0xFB, &[0u8; 84], d, After::None),
            // Not allowed in this state, or not emulated.
            _ => self.reply(now, 0x92, &[], d, After::None),
        }
    }

    fn set_mode(&mut self, now: Duration, m: ModeRequest) {
        let d = self.cfg.reply_delay;
        let mut result = 0u8;
        let mut after = After::None;
        match m {
            ModeRequest::Installation { password } => {
                if password == self.cfg.password {
                    self.mode = 0x00;
                    self.streaming = None;
                } else {
                    result = 1;
                }
            }
            ModeRequest::TestPassword { password } => {
                result = (password != self.cfg.password) as u8
            }
            ModeRequest::SetBaud(b) => after = After::SwitchBaud(b),
            ModeRequest::StreamAll | ModeRequest::StreamPartial => {
                self.mode = m.sub();
                let first = now + d + self.scan_interval();
                self.streaming = Some(Streaming {
                    partial: m == ModeRequest::StreamPartial,
                    next_at: first,
                });
            }
            ModeRequest::Other { .. } => {
                self.reply(now, 0x92, &[], d, After::None);
                return;
            }
            _ => {
                // 25h and the other monitoring modes: no B0h stream.
                self.mode = m.sub();
                self.streaming = None;
            }
        }
        self.reply(now, 0xA0, &[result], d, after);
    }

    fn status_block(&self) -> [u8; STATUS_DATA_LEN] {
        let mut s = [0u8; STATUS_DATA_LEN];
        // Offsets are B1h payload idx (1-based in the spec table, §6.5).
        let mut put = |idx: usize, b: &[u8]| s[idx - 1..idx - 1 + b.len()].copy_from_slice(b);
        put(1, b"V02.19 ");
        put(8, &[self.mode]);
        put(10, b"00000000");
        put(67, &148u16.to_le_bytes());
        put(102, &[self.config.measuring_mode]);
        put(107, &self.variant.angle_deg().to_le_bytes());
        put(109, &self.variant.resolution_cdeg().to_le_bytes());
        put(111, &[self.config.restart_mode]);
        put(116, &self.baud.status_code().to_le_bytes());
        put(118, &[self.config.multiple_evaluation]);
        put(119, &[self.permanent_baud as u8]);
        put(120, &[self.cfg.lms_address]);
        put(121, &[1]);
        put(122, &[self.config.units]);
        put(123, &[1]);
        put(124, b"V02.02 ");
        s
    }

    /// Time between transmitted scans: N scan periods, N = ⌈wire time / scan period⌉ (§8.3).
    pub fn scan_interval(&self) -> Duration {
        let partial = matches!(self.streaming, Some(Streaming { partial: true, .. }));
        let (values, revs) = if partial {
            (181, 1)
        } else {
            (self.variant.values(), self.variant.revolutions())
        };
        let extra = if self.config.realtime_indices() { 2 } else { 0 };
        let bytes = 4 + 2 + 2 * values + extra + 1 + 2 + 1;
        let period = REVOLUTION * revs;
        let wire = Duration::from_micros(self.byte_time_ns(true) * bytes as u64 / 1000);
        let n = wire.as_nanos().div_ceil(period.as_nanos()).max(1) as u32;
        period * n
    }

    /// Time per byte in nanoseconds (10 bits/byte); scans at 500k are capped at 508 bytes per
    /// revolution (§8.3).
    fn byte_time_ns(&self, scan: bool) -> u64 {
        let ns = wire_time_us(1000, self.baud.bits_per_second());
        if scan && self.baud == Baud::B500000 {
            ns.max(REVOLUTION.as_nanos() as u64 / MAX_BYTES_PER_REVOLUTION)
        } else {
            ns
        }
    }

    fn build_scan(&mut self, now: Duration, partial: bool) -> Option<Encoded> {
        let fmt = self.scan_format();
        if self.format_sent != Some(fmt) {
            self.source.format_changed(fmt);
            self.format_sent = Some(fmt);
        }
        let (n, raster) = if partial {
            let k = self.partial_counter % 4;
            self.partial_counter = self.partial_counter.wrapping_add(1);
            let r = match k {
                0 => PartialScan::Deg00,
                1 => PartialScan::Deg25,
                2 => PartialScan::Deg50,
                _ => PartialScan::Deg75,
            };
            (if k == 0 { 181 } else { 180 }, Some((k as u16, r)))
        } else {
            (self.variant.values(), None)
        };
        self.scan_words[..n].fill(0);
        self.source.next_scan(&mut self.scan_words[..n]);
        let mut info = (fmt.units.code() as u16) << 14 | n as u16;
        if let Some((k, _)) = raster {
            info |= 0x2000 | k << 11;
        }
        let mut data = [0u8; 2 + 802 + 2];
        data[0..2].copy_from_slice(&info.to_le_bytes());
        for (i, w) in self.scan_words[..n].iter().enumerate() {
            data[2 + 2 * i..4 + 2 * i].copy_from_slice(&w.to_le_bytes());
        }
        let mut len = 2 + 2 * n;
        if self.config.realtime_indices() {
            let revs = (now.saturating_sub(self.epoch).as_micros() / REVOLUTION.as_micros()) as u8;
            data[len] = revs;
            data[len + 1] = self.telegram_index;
            len += 2;
        }
        self.telegram_index = self.telegram_index.wrapping_add(1);
        if n >= 2 && self.chance(self.cfg.faults.false_header) {
            self.stats.faults += 1;
            let k = 2 + 2 * (self.rand() as usize % (n - 1));
            data[k] = 0x02;
            data[k + 1] = 0x80;
        }
        self.stats.scans += 1;
        Encoded::new(
            REPLY_ADDRESS_BIT | self.cfg.lms_address,
            0xB0,
            &data[..len],
            Some(self.cfg.status),
        )
        .ok()
    }

    fn reply_scan(&mut self, now: Duration, partial: bool, delay: Duration) {
        if let Some(enc) = self.build_scan(now, partial) {
            if self.replies.len() < self.replies.capacity() {
                self.replies.push_back((now + delay, enc, After::None));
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
