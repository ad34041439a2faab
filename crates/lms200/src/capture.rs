//! Decoding a raw byte capture (bytes as received from the serial line): the library side of
//! `fsg-cli decode`, the tool for when the hardware misbehaves.

use crate::config::MeasuringMode;
use crate::decoder::{Decoder, DecoderConfig, DecoderStats, Event};
use crate::frame::Telegram;
use crate::reply::{Reply, ReplyError, ReplyTelegram};

/// Options for [`decode_capture`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CaptureOptions {
    /// Measuring mode used to split B0h value words into distance and flags. `None` (the
    /// default): take it from the last F4h/F7h configuration in the capture, else 00h (the LMS
    /// factory default), because the INFO word does not carry it (§7.3).
    pub measuring_mode: Option<MeasuringMode>,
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
}

/// Decodes a whole capture, calling `f` for every item in stream order. A telegram cut off at
/// the end of the capture is treated like an inter-byte timeout: its bytes are rescanned and
/// reported as skipped.
pub fn decode_capture<F: FnMut(CaptureItem<'_>)>(
    bytes: &[u8],
    options: &CaptureOptions,
    mut f: F,
) -> CaptureSummary {
    let mut dec = Decoder::new(options.decoder);
    let mut mode = options.measuring_mode;
    let mut malformed = 0;
    let mut input = bytes;
    let mut finishing = false;
    loop {
        let n = dec.push(input);
        input = &input[n..];
        while let Some((offset, ev)) = dec.poll_at() {
            let item = match ev {
                Event::Telegram(telegram) => {
                    let reply = Reply::parse(&telegram);
                    match &reply {
                        Ok(r) => {
                            if options.measuring_mode.is_none() {
                                if let Reply::Config(c) | Reply::ConfigWritten { config: c, .. } =
                                    r.reply
                                {
                                    mode = c.mode().or(mode);
                                }
                            }
                        }
                        Err(_) => malformed += 1,
                    }
                    CaptureItem::Telegram {
                        offset,
                        telegram,
                        reply,
                        mode: mode.unwrap_or(MeasuringMode::Bits13FieldsAbDazzle),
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
        if input.is_empty() {
            if finishing && !dec.has_partial() {
                break;
            }
            finishing = true;
            dec.abort_partial();
        }
    }
    CaptureSummary {
        bytes: bytes.len() as u64,
        stats: dec.stats(),
        malformed,
    }
}
