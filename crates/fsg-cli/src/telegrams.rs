//! The MCAP channel of raw LMS 200 telegrams written by `fsg-cli run --record` and read by
//! `fsg-cli replay`, and the one rule both use to turn a telegram into a pipeline step, so that
//! a replay reproduces the live run bit for bit.
//!
//! # Channel
//! * topic [`TOPIC`] (`/lms200/telegrams`), message encoding [`MESSAGE_ENCODING`]
//!   (`fsgslam.lms200-telegram`), schema name [`SCHEMA_NAME`] (`fsgslam/Lms200Telegram`) with
//!   an empty schema encoding and the layout below as its (UTF-8) data;
//! * message = little-endian `u64` receive time (ns) followed by the telegram's bytes from STX
//!   to the CRC inclusive, exactly as received (every CRC-valid telegram, B0h and the others);
//! * `log_time = publish_time` = the receive time: nanoseconds of the host's monotonic clock
//!   since the run started, taken when the read that completed the telegram returned;
//! * channel metadata (all strings): `port`, `baud` (line rate once configured), `variant`
//!   (`180/0.5`), `units` (`mm`/`cm`), `measuring_mode` (77h block D, decimal), `range_mode`
//!   (`8m`…), `pipeline_mode` (`paper`/`baseline`), `pipeline_config` (the base configuration as TOML; recordings before it have only the mode), `fed_from_sequence`: the MCAP sequence
//!   number of the first telegram the live run fed to the pipeline (the set-up telegrams before
//!   the session was ready come first and are not fed).
//!
//! The file is crash-safe ([`fsg_io::mcap::CrashSafeFile`]): chunks are built in memory and
//! written whole once their oldest telegram is [`FLUSH_EVERY_NS`] old (checked at every
//! telegram and at every turn of the run loop, at most 20 ms apart), each time followed by a
//! provisional end, so that a process killed at any moment leaves a valid MCAP file that
//! holds every telegram received more than a second before. The summary section is written
//! at the end of a run.

use anyhow::anyhow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::time::Duration;

use lms200::reply::Reply;
use lms200::{Direction, Telegram};

/// Topic of the raw telegram channel.
pub const TOPIC: &str = "/lms200/telegrams";
/// Message encoding of the channel.
pub const MESSAGE_ENCODING: &str = "fsgslam.lms200-telegram";
/// Schema name of the channel.
pub const SCHEMA_NAME: &str = "fsgslam/Lms200Telegram";
/// The schema's data: the binary layout.
pub const SCHEMA_TEXT: &str = "u64 receive_time_ns (little-endian, host monotonic clock since \
the run started); then the LMS 200 telegram bytes from STX (02h) to the CRC inclusive, as received";
/// Age of the oldest telegram of a chunk at which the chunk is written (ns): with the run
/// loop's turns at most 20 ms apart, what a kill loses stays under 1 s.
pub const FLUSH_EVERY_NS: u64 = 900_000_000;

/// The stamp (s) of a receive time (ns): the one conversion used live and in replay.
pub fn stamp_of(receive_time_ns: u64) -> f64 {
    Duration::from_nanos(receive_time_ns).as_secs_f64()
}

/// The value words of a telegram when it is a complete B0h scan of `beams` values: the rule
/// that decides which telegrams become pipeline steps (partial or other-sized scans do not).
pub fn scan_words<'a>(t: &Telegram<'_>, beams: usize, out: &'a mut [u16]) -> Option<&'a [u16]> {
    let r = Reply::parse(t).ok()?;
    match r.reply {
        Reply::Values(m) if m.partial.is_none() && m.len() == beams && out.len() >= beams => {
            let n = m.copy_raw(out);
            Some(&out[..n])
        }
        _ => None,
    }
}

/// Writes the telegram channel.
pub struct TelegramWriter {
    path: PathBuf,
    inner: mcap::Writer<fsg_io::mcap::CrashSafeFile>,
    channel: Option<u16>,
    sequence: u32,
    /// Receive time of the oldest telegram not yet in the file (ns).
    pending_since: Option<u64>,
    buf: Vec<u8>,
}

/// `e` with the file's path as its context.
fn err(path: &Path, e: impl std::error::Error + Send + Sync + 'static) -> anyhow::Error {
    anyhow::Error::new(e).context(path.display().to_string())
}

impl TelegramWriter {
    /// Creates (truncates) the file; the channel is made by [`TelegramWriter::open_channel`].
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let file = File::create(path).map_err(|e| err(path, e))?;
        let options = mcap::WriteOptions::new()
            .library(format!("fsgslam {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd));
        let mut inner = fsg_io::mcap::crash_safe_options(options)
            .create(fsg_io::mcap::CrashSafeFile::new(file))
            .map_err(|e| err(path, e))?;
        // A valid (empty) MCAP file from the start: a kill during the set-up leaves one.
        inner.flush().map_err(|e| err(path, e))?;
        Ok(TelegramWriter {
            path: path.to_path_buf(),
            inner,
            channel: None,
            sequence: 0,
            pending_since: None,
            buf: Vec::with_capacity(8 + lms200::MAX_TELEGRAM),
        })
    }

    /// Makes the channel with its metadata (once).
    pub fn open_channel(&mut self, metadata: &BTreeMap<String, String>) -> anyhow::Result<()> {
        if self.channel.is_some() {
            return Ok(());
        }
        let schema = self
            .inner
            .add_schema(SCHEMA_NAME, "", SCHEMA_TEXT.as_bytes())
            .map_err(|e| err(&self.path, e))?;
        let id = self
            .inner
            .add_channel(schema, TOPIC, MESSAGE_ENCODING, metadata)
            .map_err(|e| err(&self.path, e))?;
        self.channel = Some(id);
        Ok(())
    }

    /// Messages written so far (the next message's sequence number).
    pub fn sequence(&self) -> u32 {
        self.sequence
    }

    /// Writes one telegram; the channel must be open.
    pub fn write(&mut self, receive_time_ns: u64, telegram: &[u8]) -> anyhow::Result<()> {
        let channel_id = self
            .channel
            .ok_or_else(|| anyhow!("{}: telegram channel not open", self.path.display()))?;
        self.buf.clear();
        self.buf.extend_from_slice(&receive_time_ns.to_le_bytes());
        self.buf.extend_from_slice(telegram);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: receive_time_ns,
            publish_time: receive_time_ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.inner
            .write_to_known_channel(&header, &self.buf)
            .map_err(|e| err(&self.path, e))?;
        let since = *self.pending_since.get_or_insert(receive_time_ns);
        if receive_time_ns >= since.saturating_add(FLUSH_EVERY_NS) {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes the chunk in progress when its oldest telegram is [`FLUSH_EVERY_NS`] old at
    /// `now` (time since the run started, the clock of the receive times), so that telegrams
    /// reach the file while the line is quiet too.
    pub fn tick(&mut self, now: Duration) -> anyhow::Result<()> {
        let now_ns = u64::try_from(now.as_nanos()).unwrap_or(u64::MAX);
        match self.pending_since {
            Some(since) if now_ns >= since.saturating_add(FLUSH_EVERY_NS) => self.flush(),
            _ => Ok(()),
        }
    }

    fn flush(&mut self) -> anyhow::Result<()> {
        self.pending_since = None;
        self.inner.flush().map_err(|e| err(&self.path, e))
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.inner.finish().map_err(|e| err(&self.path, e))?;
        self.inner
            .into_inner()
            .finish()
            .map_err(|e| err(&self.path, e))?;
        Ok(())
    }
}

/// One recorded telegram.
pub struct Recorded {
    /// MCAP sequence number.
    pub sequence: u32,
    /// Receive time (ns).
    pub receive_time_ns: u64,
    /// Telegram bytes, STX to CRC.
    pub bytes: Vec<u8>,
}

/// Whether topics (of [`fsg_io::mcap::list_topics`]) hold the raw telegram channel.
pub fn has_telegram_channel(topics: &[fsg_io::mcap::TopicInfo]) -> bool {
    topics.iter().any(|t| t.schema == SCHEMA_NAME)
}

/// Reads the telegram channel: its metadata (from the first message) and the messages, in file
/// order. Reading stops at the first error (a truncated file), which is returned alongside
/// what was read.
pub struct TelegramReader {
    path: PathBuf,
    stream: mcap::io::MessageReader<BufReader<File>>,
    /// Channel metadata, known after the first message.
    pub metadata: BTreeMap<String, String>,
    done: bool,
}

impl TelegramReader {
    /// Opens the file.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let file = File::open(path).map_err(|e| err(path, e))?;
        TelegramReader::from_file(path, file)
    }

    /// Reads a file already open, from its start (`path` names it in errors).
    pub fn from_file(path: &Path, file: File) -> anyhow::Result<Self> {
        let len = file.metadata().map_err(|e| err(path, e))?.len();
        let stream = mcap::io::MessageReader::new_with_options(
            BufReader::with_capacity(1 << 16, file),
            fsg_io::mcap::linear_reader_options(len),
        );
        Ok(TelegramReader {
            path: path.to_path_buf(),
            stream,
            metadata: BTreeMap::new(),
            done: false,
        })
    }
}

impl Iterator for TelegramReader {
    type Item = anyhow::Result<Recorded>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            let m = match self.stream.next()? {
                Ok(m) => m,
                Err(e) => {
                    self.done = true;
                    return Some(Err(err(&self.path, e)));
                }
            };
            let is_ours = m
                .channel
                .schema
                .as_ref()
                .is_some_and(|s| s.name == SCHEMA_NAME);
            if !is_ours {
                continue;
            }
            if self.metadata.is_empty() {
                self.metadata = m.channel.metadata.clone();
            }
            if m.data.len() < 8 {
                return Some(Err(anyhow!(
                    "{}: telegram message {} shorter than 8 bytes",
                    self.path.display(),
                    m.sequence
                )));
            }
            let mut t = [0u8; 8];
            t.copy_from_slice(&m.data[..8]);
            return Some(Ok(Recorded {
                sequence: m.sequence,
                receive_time_ns: u64::from_le_bytes(t),
                bytes: m.data[8..].to_vec(),
            }));
        }
        None
    }
}

/// The telegram of recorded bytes, `None` when they are not a CRC-valid reply telegram.
pub fn parse_reply(bytes: &[u8]) -> Option<Telegram<'_>> {
    Telegram::parse(bytes, Direction::Reply).ok()
}
