//! Streaming decoder: push bytes in any chunking, poll events (`lms200-protocol.md` §9.3).
//!
//! Resynchronisation rules, applied in order at the first unconsumed byte:
//!
//! 1. Bytes before an STX are skipped (counted). A bare `06h`/`15h` **between telegrams** is an
//!    ACK/NAK event (only when decoding replies; the LMS never receives them).
//! 2. At an STX, each header field is checked as soon as it is present: the address (bit 7 set in
//!    replies, and the expected LMS address if one is configured; below 80h in requests), `LEN`
//!    (2…812 in replies, 1…812 in requests), the code (≥ 80h in replies, < 80h in requests), `LEN`
//!    against the code ([`plausible_reply_len`]) and, for B0h, the INFO word's value count (≤ 401,
//!    the largest variant) and units against `LEN`. A failed check drops **one** byte and goes back to 1.
//! 3. An incomplete candidate waits for more bytes; nothing already received is lost. The
//!    caller's inter-byte timeout ([`Decoder::abort_partial`]) drops its STX and rescans.
//! 4. A CRC failure drops only the STX and rescans from the next byte, so a real telegram that
//!    starts inside a truncated or false one is still found.
//! 5. A valid telegram is emitted and its `LEN + 6` bytes consumed.
//!
//! Memory is one fixed buffer of [`MAX_TELEGRAM`] bytes: [`Decoder::push`] takes only what fits,
//! and the largest candidate always fits, so [`Decoder::poll`] always makes progress on a full
//! buffer.

use crate::frame::{
    Direction, FrameError, Telegram, ACK, MAX_LEN, MAX_TELEGRAM, NAK, OVERHEAD, STX,
};
use crate::reply::plausible_reply_len;

/// What the decoder found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event<'a> {
    /// A CRC-valid telegram, borrowing the decoder's buffer.
    Telegram(Telegram<'a>),
    /// An ACK byte (`06h`) between telegrams.
    Ack,
    /// A NAK byte (`15h`) between telegrams.
    Nak,
    /// A run of bytes that belonged to no telegram (noise, truncated or false telegrams).
    Skipped(usize),
    /// A candidate with a plausible header failed its CRC; its STX was dropped.
    CrcError {
        /// CRC computed over the candidate.
        computed: u16,
        /// CRC the candidate carried.
        received: u16,
    },
}

/// Running totals since construction (or the last [`Decoder::reset_stats`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    /// Valid telegrams emitted.
    pub telegrams: u64,
    /// ACK bytes reported.
    pub acks: u64,
    /// NAK bytes reported.
    pub naks: u64,
    /// Candidates that failed the CRC.
    pub crc_errors: u64,
    /// Candidates rejected by a header check (address, length, code, INFO word).
    pub rejected_headers: u64,
    /// Candidates dropped by [`Decoder::abort_partial`] (inter-byte timeout).
    pub timeouts: u64,
    /// Bytes that belonged to no telegram, ACK or NAK.
    pub skipped_bytes: u64,
}

/// Decoder settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecoderConfig {
    /// Which side's telegrams to expect.
    pub direction: Direction,
    /// For replies: accept only this LMS address (0…127); `None` accepts any.
    pub lms_address: Option<u8>,
}

impl Default for DecoderConfig {
    /// Replies from any LMS address: what a host reads from the line.
    fn default() -> Self {
        DecoderConfig {
            direction: Direction::Reply,
            lms_address: None,
        }
    }
}

/// The streaming decoder (fixed memory, no allocation).
#[derive(Clone)]
pub struct Decoder {
    buf: [u8; MAX_TELEGRAM],
    start: usize,
    end: usize,
    skip_run: usize,
    config: DecoderConfig,
    stats: DecoderStats,
    /// Absolute stream offset of `buf[0]`.
    base: u64,
    /// Absolute stream offset of the first byte of the last event.
    event_offset: u64,
}

impl core::fmt::Debug for Decoder {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Decoder")
            .field("buffered", &self.buffered())
            .field("config", &self.config)
            .field("stats", &self.stats)
            .finish()
    }
}

impl Default for Decoder {
    fn default() -> Self {
        Decoder::new(DecoderConfig::default())
    }
}

/// An event before it borrows the buffer.
enum Raw {
    Telegram(usize, usize),
    Ack,
    Nak,
    Skipped(usize),
    Crc(u16, u16),
}

/// Outcome of the header checks on a candidate at the buffer start.
enum Check {
    Reject,
    NeedMore,
    Complete(usize),
}

impl Decoder {
    /// A decoder with an empty buffer.
    pub fn new(config: DecoderConfig) -> Self {
        Decoder {
            buf: [0; MAX_TELEGRAM],
            start: 0,
            end: 0,
            skip_run: 0,
            config,
            stats: DecoderStats::default(),
            base: 0,
            event_offset: 0,
        }
    }

    /// A decoder for requests (the emulator's side).
    pub fn for_requests() -> Self {
        Decoder::new(DecoderConfig {
            direction: Direction::Request,
            lms_address: None,
        })
    }

    /// Buffer capacity, bytes ([`MAX_TELEGRAM`]).
    pub const CAPACITY: usize = MAX_TELEGRAM;

    /// Bytes held but not yet consumed (≤ [`Decoder::CAPACITY`]).
    pub fn buffered(&self) -> usize {
        self.end - self.start
    }

    /// Whether an incomplete telegram candidate is waiting for bytes.
    pub fn has_partial(&self) -> bool {
        self.start < self.end && self.buf[self.start] == STX
    }

    /// Counters.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Zeroes the counters.
    pub fn reset_stats(&mut self) {
        self.stats = DecoderStats::default();
    }

    /// Discards buffered bytes (counted as skipped), e.g. after the host changed its baud rate.
    pub fn clear(&mut self) {
        self.stats.skipped_bytes += (self.buffered() + self.skip_run) as u64;
        self.base += self.end as u64;
        self.start = 0;
        self.end = 0;
        self.skip_run = 0;
    }

    /// Copies as many bytes of `bytes` as fit into the buffer; returns how many were taken.
    /// Call [`Decoder::poll`] until it returns `None` before pushing the rest.
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        if self.start > 0 && self.end + bytes.len() > MAX_TELEGRAM {
            self.base += self.start as u64;
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        let n = bytes.len().min(MAX_TELEGRAM - self.end);
        self.buf[self.end..self.end + n].copy_from_slice(&bytes[..n]);
        self.end += n;
        n
    }

    /// Inter-byte timeout: if an incomplete candidate is pending, drop its STX so the bytes after
    /// it are rescanned by the next [`Decoder::poll`]. Call it when the line has been silent for
    /// longer than the LMS's 14 ms maximum inter-byte gap (e.g. 35-50 ms, §8.4).
    pub fn abort_partial(&mut self) -> bool {
        if self.has_partial() {
            self.start += 1;
            self.skip_run += 1;
            self.stats.timeouts += 1;
            true
        } else {
            false
        }
    }

    fn drop_one(&mut self) {
        self.start += 1;
        self.skip_run += 1;
    }

    /// Absolute offset in the byte stream (bytes pushed since construction, including those
    /// discarded by [`Decoder::clear`]) of the first byte of the event last returned by
    /// [`Decoder::poll`].
    pub fn event_offset(&self) -> u64 {
        self.event_offset
    }

    fn here(&self) -> u64 {
        self.base + self.start as u64
    }

    fn take_skip(&mut self) -> Option<Event<'static>> {
        if self.skip_run == 0 {
            return None;
        }
        let n = self.skip_run;
        self.event_offset = self.here() - n as u64;
        self.skip_run = 0;
        self.stats.skipped_bytes += n as u64;
        Some(Event::Skipped(n))
    }

    fn check_header(&self, c: &[u8]) -> Check {
        let reply = self.config.direction == Direction::Reply;
        if c.len() >= 2 {
            let a = c[1];
            let ok = if reply {
                a & 0x80 != 0 && self.config.lms_address.is_none_or(|x| x == a & 0x7F)
            } else {
                a < 0x80
            };
            if !ok {
                return Check::Reject;
            }
        }
        if c.len() < 4 {
            return Check::NeedMore;
        }
        let len = u16::from_le_bytes([c[2], c[3]]) as usize;
        if len < if reply { 2 } else { 1 } || len > MAX_LEN {
            return Check::Reject;
        }
        if c.len() < 5 {
            return Check::NeedMore;
        }
        let code = c[4];
        if reply {
            if !plausible_reply_len(code, len) {
                return Check::Reject;
            }
            if code == 0xB0 {
                if c.len() < 7 {
                    return Check::NeedMore;
                }
                let info = u16::from_le_bytes([c[5], c[6]]);
                let n = (info & 0x03FF) as usize;
                if info >> 15 != 0 || n > 401 || (len != 4 + 2 * n && len != 6 + 2 * n) {
                    return Check::Reject;
                }
            }
        } else if code >= 0x80 {
            return Check::Reject;
        }
        Check::Complete(len + OVERHEAD)
    }

    /// The next event, or `None` when more bytes are needed.
    #[must_use = "events carry the decoded telegrams"]
    pub fn poll(&mut self) -> Option<Event<'_>> {
        self.poll_at().map(|(_, e)| e)
    }

    /// The next event with the absolute stream offset of its first byte (see
    /// [`Decoder::event_offset`]).
    #[must_use = "events carry the decoded telegrams"]
    pub fn poll_at(&mut self) -> Option<(u64, Event<'_>)> {
        let raw = self.step()?;
        let off = self.event_offset;
        Some((
            off,
            match raw {
                // Checked by `step` (framing and CRC); only the borrow is taken here.
                Raw::Telegram(s, total) => Event::Telegram(Telegram::from_checked(
                    &self.buf[s..s + total],
                    self.config.direction,
                )),
                Raw::Ack => Event::Ack,
                Raw::Nak => Event::Nak,
                Raw::Skipped(n) => Event::Skipped(n),
                Raw::Crc(computed, received) => Event::CrcError { computed, received },
            },
        ))
    }

    fn take_skip_raw(&mut self) -> Option<Raw> {
        self.take_skip().map(|e| match e {
            Event::Skipped(n) => Raw::Skipped(n),
            _ => unreachable!("take_skip only returns Skipped"),
        })
    }

    fn step(&mut self) -> Option<Raw> {
        loop {
            let avail = &self.buf[self.start..self.end];
            let Some(&b) = avail.first() else {
                return self.take_skip_raw();
            };
            if b != STX {
                if self.config.direction == Direction::Reply && (b == ACK || b == NAK) {
                    if let Some(e) = self.take_skip_raw() {
                        return Some(e);
                    }
                    self.event_offset = self.here();
                    self.start += 1;
                    return Some(if b == ACK {
                        self.stats.acks += 1;
                        Raw::Ack
                    } else {
                        self.stats.naks += 1;
                        Raw::Nak
                    });
                }
                // Skip fast to the next byte of interest.
                let n = avail
                    .iter()
                    .position(|&x| x == STX || x == ACK || x == NAK)
                    .unwrap_or(avail.len())
                    .max(1);
                self.start += n;
                self.skip_run += n;
                continue;
            }
            match self.check_header(avail) {
                Check::Reject => {
                    self.stats.rejected_headers += 1;
                    self.drop_one();
                }
                Check::NeedMore => return self.take_skip_raw(),
                Check::Complete(total) if avail.len() < total => return self.take_skip_raw(),
                Check::Complete(total) => {
                    let s = self.start;
                    match Telegram::parse(&self.buf[s..s + total], self.config.direction) {
                        Ok(_) => {
                            if let Some(e) = self.take_skip_raw() {
                                return Some(e);
                            }
                            self.event_offset = self.here();
                            self.start += total;
                            self.stats.telegrams += 1;
                            return Some(Raw::Telegram(s, total));
                        }
                        Err(FrameError::Crc { computed, received }) => {
                            self.stats.crc_errors += 1;
                            self.event_offset = self.here();
                            self.drop_one();
                            return Some(Raw::Crc(computed, received));
                        }
                        Err(_) => {
                            self.stats.rejected_headers += 1;
                            self.drop_one();
                        }
                    }
                }
            }
        }
    }

    /// Pushes all of `bytes`, calling `f` for every event, in order.
    pub fn feed<F: FnMut(Event<'_>)>(&mut self, mut bytes: &[u8], mut f: F) {
        loop {
            let n = self.push(bytes);
            bytes = &bytes[n..];
            while let Some(e) = self.poll() {
                f(e);
            }
            if bytes.is_empty() {
                return;
            }
        }
    }
}
