//! # lms200
//!
//! The SICK LMS 200 (LMS2xx) serial telegram protocol, after SICK's *Telegram Listing* as
//! summarised, with errata, in `lms200-protocol.md` of the shared reference material (cited as §n).
//!
//! * [`crc`], [`frame`]: SICK's CRC-16 (written out from the recurrence of §3) and the framing.
//! * [`command`], [`reply`], [`config`]: every host command encoded, every reply decoded into
//!   typed values (measured values with units, flags and error codes; status; variant;
//!   configuration).
//! * [`decoder`]: a streaming, fixed-memory decoder with explicit resynchronisation (§9.3).
//! * [`session`]: the host-side state machine (baud detection, installation mode, configuration
//!   written only when it differs, variant, streaming, ACK timeouts and retries). It is handed the
//!   current time and never reads a clock.
//! * [`emulator`]: an LMS 200 that speaks the protocol, for tests and `fsg-cli emulate`.
//! * [`link`]: the link across losses: the reopening backoff, the record of outages, and the
//!   [`link::Tap`] that observes every byte on the line (sans-IO like the session).
//! * [`capture`]: decoding a raw byte capture, the library side of `fsg-cli decode`.
//! * `driver` (feature `serial`): the session over a real serial port, with a tap and the
//!   reconnection policy, and the emulator on a pseudo-terminal.
//!
//! Everything except `driver` is sans-IO: no serial port, no clock, no sleeps.
//!
//! ```
//! use lms200::{Command, Decoder, Event, Reply};
//!
//! // Encode a request: `02 00 01 00 31 15 12` (status).
//! assert_eq!(Command::Status.encode(0).as_bytes(), [0x02, 0x00, 0x01, 0x00, 0x31, 0x15, 0x12]);
//!
//! // Decode a reply stream in any chunking: ACK, then A0h "mode change OK".
//! let line = [0x06, 0x02, 0x80, 0x03, 0x00, 0xA0, 0x00, 0x10, 0x16, 0x0A];
//! let mut dec = Decoder::default();
//! let mut seen = Vec::new();
//! for chunk in line.chunks(3) {
//!     dec.feed(chunk, |e| match e {
//!         Event::Telegram(t) => seen.push(Reply::parse(&t).unwrap().reply == Reply::ModeChange { result: 0 }),
//!         Event::Ack => seen.push(true),
//!         _ => {}
//!     });
//! }
//! assert_eq!(seen, [true, true]);
//! ```

#![deny(missing_docs)]

pub mod capture;
pub mod command;
pub mod config;
pub mod crc;
pub mod decoder;
#[cfg(feature = "serial")]
pub mod driver;
pub mod emulator;
pub mod frame;
pub mod link;
pub mod reply;
pub mod session;

pub use command::{Baud, Command, ModeRequest, Resolution, ScanAngle, Variant, DEFAULT_PASSWORD};
pub use config::{Config, MeasuringMode, Units};
pub use crc::crc16;
pub use decoder::{Decoder, DecoderConfig, DecoderStats, Event};
pub use frame::{Direction, Encoded, FrameError, Telegram, ACK, MAX_TELEGRAM, NAK, STX};
pub use reply::{MeasuredValues, Reply, ReplyError, ReplyTelegram, StatusByte, Value};
