//! Decoding a raw byte capture (bytes as received from the serial line): the library side of
//! `fsg-cli decode`, the tool for when the hardware misbehaves.

use std::io::{self, Read};

use crate::config::MeasuringMode;
use crate::decoder::{Decoder, DecoderConfig, DecoderStats, Event};
use crate::frame::Telegram;
use crate::reply::{Reply, ReplyError, ReplyTelegram};

/// Options for [`decode_capture`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CaptureOptions {
    /// Measuring mode used to split B0h value words into distance and flags, whatever the
    /// capture says. `None` (the default): take it from the last F4h/F7h configuration in the
    /// capture, else [`CaptureOptions::assumed_mode`], because the INFO word does not carry it
    /// (§7.3).
    pub measuring_mode: Option<MeasuringMode>,
    /// The mode assumed for B0h telegrams before the capture's first F4h/F7h configuration
    /// (when [`CaptureOptions::measuring_mode`] is `None`). Default 00h, the LMS factory
    /// default; such telegrams are counted in [`CaptureSummary::values_mode_assumed`].
    pub assumed_mode: MeasuringMode,
    /// Decoder settings (default: replies from any LMS address).
    pub decoder: DecoderConfig,
}

/// One item found in a capture, with its byte offset in the capture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CaptureItem<'a> {
    /// A CRC-valid telegram and its decoding (an error if it is malformed for its code).
    Telegram {
        /// Offset of the STX in the capture, bytes.
        offset: u64,
        /// The raw telegram.
        telegram: Telegram<'a>,
        /// The typed reply.
        reply: Result<ReplyTelegram<'a>, ReplyError>,
        /// The measuring mode in force for this telegram's values.
        mode: MeasuringMode,
        /// Whether `mode` was given or configured in the capture (false: assumed).
        mode_known: bool,
    },
    /// ACK byte.
    Ack {
        /// Offset in the capture, bytes.
        offset: u64,
    },
    /// NAK byte.
    Nak {
        /// Offset in the capture, bytes.
        offset: u64,
    },
    /// A plausible header whose CRC failed (its STX was dropped and the bytes rescanned).
    CrcError {
        /// Offset of the STX, bytes.
        offset: u64,
        /// CRC computed over the candidate.
        computed: u16,
        /// CRC the candidate carried.
        received: u16,
    },
    /// Bytes that belonged to no telegram.
    Skipped {
        /// Offset of the first byte, bytes.
        offset: u64,
        /// Number of bytes.
        count: usize,
    },
}

/// Totals of a decoded capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CaptureSummary {
    /// Bytes in the capture.
    pub bytes: u64,
    /// Decoder counters (telegrams, CRC errors, skipped bytes…).
    pub stats: DecoderStats,
    /// CRC-valid telegrams malformed for their code.
    pub malformed: u64,
    /// B0h telegrams decoded with the assumed measuring mode, before any F4h/F7h
    /// configuration: their distances may be cut to the wrong number of bits.
    pub values_mode_assumed: u64,
}

/// Decodes a whole capture, calling `f` for every item in stream order. A telegram cut off at
/// the end of the capture is treated like an inter-byte timeout: its bytes are rescanned and
/// reported as skipped.
pub fn decode_capture<F: FnMut(CaptureItem<'_>)>(
    bytes: &[u8],
    options: &CaptureOptions,
    mut f: F,
) -> CaptureSummary {
    let mut d = CaptureDecoder::new(options);
    d.push(bytes, &mut f);
    d.finish(&mut f)
}

/// Decodes a capture from a reader as it arrives (one read buffer of 64 KiB in memory), as
/// [`decode_capture`]; a read error ends it, after the items before.
pub fn decode_capture_reader<R: Read, F: FnMut(CaptureItem<'_>)>(
    mut input: R,
    options: &CaptureOptions,
    mut f: F,
) -> io::Result<CaptureSummary> {
    let mut d = CaptureDecoder::new(options);
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = match input.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        d.push(&buf[..n], &mut f);
    }
    Ok(d.finish(&mut f))
}

/// The decoding state of a capture fed in pieces.
struct CaptureDecoder {
    dec: Decoder,
    options: CaptureOptions,
    mode: Option<MeasuringMode>,
    malformed: u64,
    assumed: u64,
    bytes: u64,
}

impl CaptureDecoder {
    fn new(options: &CaptureOptions) -> Self {
        CaptureDecoder {
            dec: Decoder::new(options.decoder),
            options: *options,
            mode: options.measuring_mode,
            malformed: 0,
            assumed: 0,
            bytes: 0,
        }
    }

    fn push<F: FnMut(CaptureItem<'_>)>(&mut self, mut input: &[u8], f: &mut F) {
        self.bytes += input.len() as u64;
        while !input.is_empty() {
            let n = self.dec.push(input);
            input = &input[n..];
            self.poll(f);
        }
    }

    fn poll<F: FnMut(CaptureItem<'_>)>(&mut self, f: &mut F) {
        while let Some((offset, ev)) = self.dec.poll_at() {
            let item = match ev {
                Event::Telegram(telegram) => {
                    let reply = Reply::parse(&telegram);
                    match &reply {
                        Ok(r) => {
                            if self.options.measuring_mode.is_none() {
                                if let Reply::Config(c) | Reply::ConfigWritten { config: c, .. } =
                                    r.reply
                                {
                                    self.mode = c.mode().or(self.mode);
                                }
                            }
                            if matches!(r.reply, Reply::Values(_)) && self.mode.is_none() {
                                self.assumed += 1;
                            }
                        }
                        Err(_) => self.malformed += 1,
                    }
                    CaptureItem::Telegram {
                        offset,
                        telegram,
                        reply,
                        mode: self.mode.unwrap_or(self.options.assumed_mode),
                        mode_known: self.mode.is_some(),
                    }
                }
                Event::Ack => CaptureItem::Ack { offset },
                Event::Nak => CaptureItem::Nak { offset },
                Event::CrcError { computed, received } => CaptureItem::CrcError {
                    offset,
                    computed,
                    received,
                },
                Event::Skipped(count) => CaptureItem::Skipped { offset, count },
            };
            f(item);
        }
    }

    /// The end of the capture: a telegram cut off is rescanned as after a timeout.
    fn finish<F: FnMut(CaptureItem<'_>)>(mut self, f: &mut F) -> CaptureSummary {
        self.poll(f);
        while self.dec.has_partial() {
            self.dec.abort_partial();
            self.poll(f);
        }
        CaptureSummary {
            bytes: self.bytes,
            stats: self.dec.stats(),
            malformed: self.malformed,
            values_mode_assumed: self.assumed,
        }
    }
}
