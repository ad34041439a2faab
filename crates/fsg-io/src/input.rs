//! A log input opened once and read once, whatever it is: a regular file, a pipe
//! (`/dev/stdin`, `<(…)`), a named FIFO or a rosbag2 directory ([`LogInput`]); and the count of
//! what a run dropped or repaired on the way in ([`InputReport`]).
//!
//! **Format from content.** The first bytes ([`PROBE_BYTES`]) are read into memory and the
//! format is told from them: the MCAP magic `\x89MCAP0\r\n`, a bzip2 (`BZh`) or gzip (`1f 8b`)
//! stream of CARMEN text, or CARMEN text itself (UTF-8 without control bytes other than
//! tab, CR and LF). The extension is only a hint: a file named `.mcap` without the magic is
//! "not an MCAP file", anything else that is none of these is an unknown format. The probed
//! bytes are chained back in front of the rest, so nothing is lost on a stream that cannot be
//! re-read.
//!
//! **Streams.** A CARMEN log streams from any input. An MCAP log needs its summary section
//! (topics, message counts) before its first message, which sits at the end of the file: it
//! is read from a regular file (seeking within the one open file); from a pipe or FIFO it is
//! first copied, once, into an anonymous temporary file (removed when it is closed, so it
//! takes disk, not memory, for the length of the run), which is then read as a file.

use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, Cursor, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::carmen::{self, CarmenErrorKind, CarmenReader};
use crate::mcap::{McapErrorKind, McapReader, TopicInfo};
use crate::record::LogReader;
use crate::{LogError, OpenOptions};

/// Bytes read ahead to tell the format (bytes): enough for the MCAP magic and a CARMEN line's
/// start, small enough to hold in memory for any input.
pub const PROBE_BYTES: usize = 512;

/// The MCAP magic that opens (and closes) every MCAP file.
pub const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// The compression of a CARMEN log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    /// Plain text.
    None,
    /// bzip2 (`BZh`).
    Bzip2,
    /// gzip (`1f 8b`).
    Gzip,
}

/// The format of a log, told from its content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFormat {
    /// An MCAP file.
    Mcap,
    /// A rosbag2 directory (one `.mcap` file in it).
    RosbagDirectory,
    /// CARMEN text, plain or compressed.
    Carmen(Compression),
}

impl LogFormat {
    /// A short name for messages (`mcap`, `rosbag2`, `carmen`, `carmen+bzip2`, `carmen+gzip`).
    pub fn name(self) -> &'static str {
        match self {
            LogFormat::Mcap => "mcap",
            LogFormat::RosbagDirectory => "rosbag2",
            LogFormat::Carmen(Compression::None) => "carmen",
            LogFormat::Carmen(Compression::Bzip2) => "carmen+bzip2",
            LogFormat::Carmen(Compression::Gzip) => "carmen+gzip",
        }
    }
}

/// What went wrong opening an input.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum InputErrorKind {
    /// Opening or reading failed (the OS message).
    Io(io::ErrorKind, String),
    /// The name says MCAP (`.mcap`) but the content does not start with the MCAP magic.
    NotMcap {
        /// The first bytes, in hex (at most 8).
        first_bytes: String,
    },
    /// The content is neither MCAP nor CARMEN text (plain, bzip2 or gzip).
    UnknownFormat {
        /// The first bytes, in hex (at most 8).
        first_bytes: String,
    },
    /// An MCAP log on a pipe or FIFO could not be copied into a temporary file (the file
    /// system of the temporary directory is full or not writable).
    McapSpool(io::ErrorKind, String),
}

/// An error opening an input, naming it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputError {
    /// The input.
    pub path: PathBuf,
    /// What went wrong.
    pub kind: InputErrorKind,
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: ", self.path.display())?;
        match &self.kind {
            InputErrorKind::Io(_, m) => write!(f, "{m}"),
            InputErrorKind::NotMcap { first_bytes } => write!(
                f,
                "not an MCAP file: it does not start with the MCAP magic 89 4d 43 41 50 30 0d 0a \
                 (first bytes: {first_bytes})"
            ),
            InputErrorKind::UnknownFormat { first_bytes } => write!(
                f,
                "unknown log format: neither MCAP nor CARMEN text (plain, bzip2 or gzip) \
                 (first bytes: {first_bytes})"
            ),
            InputErrorKind::McapSpool(_, m) => write!(
                f,
                "an MCAP log from a pipe is copied into a temporary file first (its summary is \
                 at the end), and that failed: {m} (TMPDIR sets the directory)"
            ),
        }
    }
}

impl std::error::Error for InputError {}

enum Source {
    /// A regular file at offset 0 (or an MCAP stream's temporary copy): seekable, so an MCAP
    /// summary can be read within it.
    File(File),
    /// Anything else: the probed bytes, then the rest of the stream.
    Stream(io::Chain<Cursor<Vec<u8>>, File>),
    /// A rosbag2 directory.
    Directory,
}

/// An input opened once, its format told from its first bytes (module docs).
pub struct LogInput {
    path: PathBuf,
    format: LogFormat,
    source: Source,
    len: Option<u64>,
    stream: bool,
}

impl fmt::Debug for LogInput {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LogInput")
            .field("path", &self.path)
            .field("format", &self.format)
            .field("len", &self.len)
            .finish()
    }
}

fn hex8(b: &[u8]) -> String {
    let s: Vec<String> = b.iter().take(8).map(|x| format!("{x:02x}")).collect();
    if s.is_empty() {
        "none".into()
    } else {
        s.join(" ")
    }
}

/// Whether `head` can start a CARMEN log: UTF-8 (a multi-byte character may be cut at the
/// end of the probe) with no control bytes but tab, CR and LF.
pub fn looks_like_text(head: &[u8]) -> bool {
    let text_ok = match std::str::from_utf8(head) {
        Ok(_) => true,
        // An incomplete character at the end of the probe is no fault of the input.
        Err(e) => e.error_len().is_none(),
    };
    text_ok
        && head
            .iter()
            .all(|&b| b >= 0x20 || matches!(b, b'\t' | b'\n' | b'\r'))
}

/// Reads up to `n` bytes (fewer only at the end of input): a pipe may deliver them in pieces.
fn read_head(r: &mut impl Read, n: usize) -> io::Result<Vec<u8>> {
    let mut head = Vec::with_capacity(n);
    Read::by_ref(r).take(n as u64).read_to_end(&mut head)?;
    Ok(head)
}

/// Copies a stream into an anonymous temporary file, left at its start: the file and its
/// length (bytes).
fn spool(mut stream: impl Read) -> io::Result<(File, u64)> {
    let mut file = tempfile::tempfile()?;
    let len = io::copy(&mut stream, &mut file)?;
    file.seek(SeekFrom::Start(0))?;
    Ok((file, len))
}

impl LogInput {
    /// Opens `path` once and tells its format from its first bytes (module docs).
    pub fn open(path: &Path) -> Result<Self, InputError> {
        let err = |e: io::Error| InputError {
            path: path.to_path_buf(),
            kind: InputErrorKind::Io(e.kind(), e.to_string()),
        };
        if path.is_dir() {
            return Ok(LogInput {
                path: path.to_path_buf(),
                format: LogFormat::RosbagDirectory,
                source: Source::Directory,
                len: None,
                stream: false,
            });
        }
        let mut file = File::open(path).map_err(err)?;
        let meta = file.metadata().map_err(err)?;
        let head = read_head(&mut file, PROBE_BYTES).map_err(err)?;
        let named_mcap = path
            .extension()
            .is_some_and(|x| x.eq_ignore_ascii_case("mcap"));
        let format = if head.starts_with(MCAP_MAGIC) {
            LogFormat::Mcap
        } else if named_mcap {
            return Err(InputError {
                path: path.to_path_buf(),
                kind: InputErrorKind::NotMcap {
                    first_bytes: hex8(&head),
                },
            });
        } else if head.starts_with(b"BZh") {
            LogFormat::Carmen(Compression::Bzip2)
        } else if head.starts_with(&[0x1f, 0x8b]) {
            LogFormat::Carmen(Compression::Gzip)
        } else if looks_like_text(&head) {
            LogFormat::Carmen(Compression::None)
        } else {
            return Err(InputError {
                path: path.to_path_buf(),
                kind: InputErrorKind::UnknownFormat {
                    first_bytes: hex8(&head),
                },
            });
        };
        let (source, len) = if meta.is_file() {
            file.seek(SeekFrom::Start(0)).map_err(err)?;
            (Source::File(file), Some(meta.len()))
        } else if format == LogFormat::Mcap {
            let (copy, copied) = spool(Cursor::new(head).chain(file)).map_err(|e| InputError {
                path: path.to_path_buf(),
                kind: InputErrorKind::McapSpool(e.kind(), e.to_string()),
            })?;
            (Source::File(copy), Some(copied))
        } else {
            (Source::Stream(Cursor::new(head).chain(file)), None)
        };
        Ok(LogInput {
            path: path.to_path_buf(),
            format,
            len,
            source,
            stream: !meta.is_file(),
        })
    }

    /// The input's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The format told from the content.
    pub fn format(&self) -> LogFormat {
        self.format
    }

    /// The size (bytes) of a regular file or of an MCAP stream once copied; `None` for a
    /// CARMEN stream or a directory.
    pub fn len(&self) -> Option<u64> {
        self.len
    }

    /// Whether the input is a pipe or FIFO (read once; opening its path again gives other
    /// bytes, or none).
    pub fn is_stream(&self) -> bool {
        self.stream
    }

    /// Whether the input is known to be empty (a regular file of 0 bytes).
    pub fn is_empty(&self) -> bool {
        self.len == Some(0)
    }

    /// The topics of an MCAP input (file or rosbag2 directory); `None` for CARMEN. The file
    /// stays open, at its start.
    pub fn mcap_topics(&mut self) -> Option<Result<Vec<TopicInfo>, LogError>> {
        match (&mut self.source, self.format) {
            (Source::File(f), LogFormat::Mcap) => {
                Some(crate::mcap::list_topics_in(f, &self.path).map_err(LogError::Mcap))
            }
            (Source::Directory, _) => {
                Some(crate::mcap::list_topics(&self.path).map_err(LogError::Mcap))
            }
            _ => None,
        }
    }

    /// The open MCAP file itself (for readers of other channels); `None` for CARMEN or a
    /// rosbag2 directory.
    pub fn into_mcap_file(self) -> Option<File> {
        match (self.source, self.format) {
            (Source::File(f), LogFormat::Mcap) => Some(f),
            _ => None,
        }
    }

    /// The reader of the log, reading the input already open.
    pub fn into_reader(self, options: &OpenOptions) -> Result<Box<dyn LogReader + Send>, LogError> {
        let path = self.path;
        match (self.source, self.format) {
            (Source::Directory, _) => Ok(Box::new(McapReader::open(&path, options.mcap.clone())?)),
            (Source::File(f), LogFormat::Mcap) => Ok(Box::new(McapReader::from_file(
                &path,
                f,
                options.mcap.clone(),
            )?)),
            (Source::File(f), _) => carmen_reader(&path, f, options),
            (Source::Stream(s), _) => carmen_reader(&path, s, options),
        }
    }
}

fn carmen_reader<R: Read + Send + 'static>(
    path: &Path,
    input: R,
    options: &OpenOptions,
) -> Result<Box<dyn LogReader + Send>, LogError> {
    let err = |kind| carmen::CarmenError {
        path: Some(path.to_path_buf()),
        line: 0,
        kind,
    };
    let mut text =
        carmen::decompress(input).map_err(|e| err(CarmenErrorKind::Io(e.kind(), e.to_string())))?;
    // A compressed stream of something other than text is no CARMEN log: say so once, not
    // once per line. (A decoder error is left to the reader, which reports it at its line.)
    if let Ok(head) = text.fill_buf() {
        let head = &head[..head.len().min(PROBE_BYTES)];
        if !looks_like_text(head) {
            return Err(LogError::Input(InputError {
                path: path.to_path_buf(),
                kind: InputErrorKind::UnknownFormat {
                    first_bytes: format!("{} after decompression", hex8(head)),
                },
            }));
        }
    }
    Ok(Box::new(
        CarmenReader::new(text, options.carmen)?.with_path(path),
    ))
}

/// What a run dropped or repaired on the way in, by kind: every count is also a reason for
/// `--strict` to fail. Counts are of records (lines of a CARMEN log, messages of an MCAP
/// log, telegrams of a recording).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InputReport {
    /// Lines or messages that do not parse (not text, too long, wrong field count, a field
    /// that is not a number, a message that does not decode): dropped.
    pub bad_lines: u64,
    /// Records with a pose, angle or stamp that is NaN or infinite: dropped.
    pub bad_values: u64,
    /// Scans stamped before the latest stamp so far: kept, fed to the estimator at that
    /// latest time (the outputs keep the logged stamp).
    pub stamps_back: u64,
    /// Scans stamped exactly at the latest stamp so far (a repeated or constant stamp): kept.
    pub stamps_repeated: u64,
    /// Telegrams missing from a recording (gaps in its sequence numbers).
    pub telegrams_lost: u64,
    /// Read errors that ended the input (truncated or corrupt file).
    pub read_errors: u64,
    last_stamp: Option<f64>,
    last_sequence: Option<u32>,
}

impl InputReport {
    /// Counts one reader error by its kind.
    pub fn error(&mut self, e: &LogError) {
        match e {
            LogError::Carmen(c) => match c.kind {
                CarmenErrorKind::NotFinite { .. } => self.bad_values += 1,
                CarmenErrorKind::Io(..) | CarmenErrorKind::Config(_) => self.read_errors += 1,
                CarmenErrorKind::NotUtf8
                | CarmenErrorKind::LineTooLong
                | CarmenErrorKind::FieldCount { .. }
                | CarmenErrorKind::BadNumber { .. } => self.bad_lines += 1,
            },
            LogError::Mcap(m) => match m.kind {
                McapErrorKind::Decode { .. } => self.bad_lines += 1,
                _ => self.read_errors += 1,
            },
            LogError::Input(_) => self.read_errors += 1,
        }
    }

    /// Looks at the stamp (s) of the next scan, in the order they are fed.
    pub fn scan_stamp(&mut self, t: f64) {
        if let Some(last) = self.last_stamp {
            if t < last {
                self.stamps_back += 1;
            } else if t == last {
                self.stamps_repeated += 1;
            }
        }
        // A stamp that went back is held at the latest one, as the estimator is fed.
        if t.is_finite() {
            self.last_stamp = Some(self.last_stamp.map_or(t, |l| l.max(t)));
        }
    }

    /// Looks at the sequence number of the next recorded telegram.
    pub fn telegram_sequence(&mut self, seq: u32) {
        if let Some(last) = self.last_sequence {
            if seq > last {
                self.telegrams_lost += u64::from(seq - last - 1);
            }
        }
        self.last_sequence = Some(seq);
    }

    /// The number of records dropped or repaired, all kinds together.
    pub fn total(&self) -> u64 {
        self.bad_lines
            + self.bad_values
            + self.stamps_back
            + self.stamps_repeated
            + self.telegrams_lost
            + self.read_errors
    }

    /// The counts by name, in a fixed order (the keys of `summary.json`'s `input_report`).
    pub fn counts(&self) -> [(&'static str, u64); 6] {
        [
            ("bad_lines", self.bad_lines),
            ("bad_values", self.bad_values),
            ("stamps_back", self.stamps_back),
            ("stamps_repeated", self.stamps_repeated),
            ("telegrams_lost", self.telegrams_lost),
            ("read_errors", self.read_errors),
        ]
    }
}

impl fmt::Display for InputReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = self
            .counts()
            .iter()
            .map(|(k, n)| format!("{n} {}", k.replace('_', " ")))
            .collect();
        write!(f, "{}", parts.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_probe() {
        assert!(looks_like_text(b"FLASER 3 1 2 3\n# \xc3\xa9"));
        // A cut multi-byte character at the end of the probe.
        assert!(looks_like_text(b"abc \xc3"));
        assert!(!looks_like_text(b"abc\0def"));
        assert!(!looks_like_text(b"\xff\xfe garbage"));
    }

    #[test]
    fn stamps_back_and_repeated() {
        let mut r = InputReport::default();
        for t in [1.0, 2.0, 2.0, 1.5, 1.9, 3.0] {
            r.scan_stamp(t);
        }
        // 1.5 and 1.9 are both before 2.0, the latest stamp fed.
        assert_eq!((r.stamps_back, r.stamps_repeated), (2, 1));
        r.telegram_sequence(3);
        r.telegram_sequence(4);
        r.telegram_sequence(8);
        assert_eq!(r.telegrams_lost, 3);
        assert_eq!(r.total(), 6);
    }
}
