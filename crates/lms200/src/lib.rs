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
//! * [`capture`]: decoding a raw byte capture, the library side of `fsg-cli decode`.
//! * `driver` (feature `serial`): the session over a real serial port, and the emulator on a
//!   pseudo-terminal.
//!
//! Everything except `driver` is sans-IO: no serial port, no clock, no sleeps.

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
pub mod reply;
pub mod session;

pub use command::{Baud, Command, ModeRequest, Resolution, ScanAngle, Variant, DEFAULT_PASSWORD};
pub use config::{Config, MeasuringMode, Units};
pub use crc::crc16;
pub use decoder::{Decoder, DecoderConfig, DecoderStats, Event};
pub use frame::{Direction, Encoded, FrameError, Telegram, ACK, MAX_TELEGRAM, NAK, STX};
pub use reply::{MeasuredValues, Reply, ReplyError, ReplyTelegram, StatusByte, Value};
