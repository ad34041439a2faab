//! Rewrites the readable part of an MCAP file, cut short or not, as a finished MCAP file with a
//! summary (`fsg-cli recover`).
//!
//! The input is read record by record from its start until the data section ends (`DataEnd`),
//! the file ends, or a record is incomplete or invalid (a chunk that does not decompress or
//! whose CRC does not match, a length past the end of the file). Everything before that point
//! is kept: schemas, channels (with their ids and metadata), messages (with their sequence
//! numbers and times), metadata and attachment records. Indexes, statistics and the summary are
//! rebuilt by the writer; chunks are re-cut at its default size, zstd-compressed.

use std::fmt;
use std::fs::File;
use std::io::{self, BufWriter, Read};
use std::path::{Path, PathBuf};

use ::mcap::records::Record;
use ::mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// Largest read handed to the reader at once (bytes): a damaged length field must not make
/// the reader ask for more memory than the file holds.
const READ_BYTES: usize = 1 << 20;

/// What [`recover`] kept and dropped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    /// Messages written to the output.
    pub messages: u64,
    /// Complete chunks of the input whose records were kept.
    pub chunks: u64,
    /// Bytes of the input up to the end of the last record kept (bytes).
    pub kept_bytes: u64,
    /// Bytes of the input after it, not used (bytes); 0 for a file whose data section ended.
    pub dropped_bytes: u64,
    /// Why reading stopped before the data section's end, `None` when it ended properly.
    pub stopped_by: Option<String>,
}

/// Why [`recover`] could not write an output.
#[derive(Debug)]
pub enum RecoverError {
    /// The input or output could not be opened, read or written.
    Io(PathBuf, io::Error),
    /// The input is not an MCAP file (no magic, or no header record after it).
    NotMcap(PathBuf, String),
    /// Input and output are the same file.
    SameFile(PathBuf),
    /// The output MCAP could not be written.
    Write(PathBuf, ::mcap::McapError),
}

impl fmt::Display for RecoverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RecoverError::Io(p, e) => write!(f, "{}: {e}", p.display()),
            RecoverError::NotMcap(p, why) => write!(f, "{}: not an MCAP file: {why}", p.display()),
            RecoverError::SameFile(p) => {
                write!(f, "{}: the output must not be the input file", p.display())
            }
            RecoverError::Write(p, e) => write!(f, "{}: {e}", p.display()),
        }
    }
}

impl std::error::Error for RecoverError {}

/// Writer of the output, made when the input's header has been read.
type Out = ::mcap::Writer<BufWriter<File>>;

/// Rewrites what can be read of `input` (module docs) as the finished MCAP file `output`.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, RecoverError> {
    let ioerr = |p: &Path| {
        let p = p.to_path_buf();
        move |e| RecoverError::Io(p, e)
    };
    let mut file = File::open(input).map_err(ioerr(input))?;
    let len = file.metadata().map_err(ioerr(input))?.len();
    if let (Ok(a), Ok(b)) = (input.canonicalize(), output.canonicalize()) {
        if a == b {
            return Err(RecoverError::SameFile(output.to_path_buf()));
        }
    }
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_skip_end_magic(true)
            .with_record_length_limit(usize::try_from(len).unwrap_or(usize::MAX)),
    );
    let werr = |e| RecoverError::Write(output.to_path_buf(), e);
    let mut out: Option<Out> = None;
    let mut r = Recovered {
        messages: 0,
        chunks: 0,
        kept_bytes: 0,
        dropped_bytes: 0,
        stopped_by: None,
    };
    let mut offset = 0u64;
    let mut started = false;
    let mut ended = false;
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = file
                    .read(reader.insert(need.min(READ_BYTES)))
                    .map_err(ioerr(input))?;
                reader.notify_read(n);
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
            Err(e) => {
                if !started {
                    return Err(not_mcap(input, e));
                }
                r.stopped_by = Some(format!("record at byte {offset}: {}", describe(&e)));
                break;
            }
        };
        if !started {
            // The magic has been read.
            offset = ::mcap::MAGIC.len() as u64;
            started = true;
        }
        let record_end = offset + 9 + data.len() as u64;
        let record = match ::mcap::parse_record(opcode, data) {
            Ok(rec) => rec,
            Err(e) => {
                r.stopped_by = Some(format!("record at byte {offset}: {}", describe(&e)));
                break;
            }
        };
        if out.is_none() {
            let Record::Header(h) = &record else {
                return Err(RecoverError::NotMcap(
                    input.to_path_buf(),
                    "no header record after the magic".into(),
                ));
            };
            let f = File::create(output).map_err(ioerr(output))?;
            let w = ::mcap::WriteOptions::new()
                .profile(h.profile.clone())
                .library(h.library.clone())
                .compression(Some(::mcap::Compression::Zstd))
                .create(BufWriter::new(f))
                .map_err(werr)?;
            out = Some(w);
            offset = record_end;
            continue;
        }
        let Some(w) = out.as_mut() else { break };
        match record {
            Record::Chunk { header, data } => {
                // The whole chunk is checked before any of it is kept.
                let inner: Result<Vec<Record<'_>>, _> =
                    ::mcap::read::ChunkReader::new(header, &data).and_then(|c| c.collect());
                match inner {
                    Ok(inner) => {
                        for rec in inner {
                            if let Err(e) = keep(w, rec, &mut r) {
                                r.stopped_by =
                                    Some(format!("chunk at byte {offset}: {}", describe(&e)));
                                break;
                            }
                        }
                        if r.stopped_by.is_some() {
                            break;
                        }
                        r.chunks += 1;
                    }
                    Err(e) => {
                        r.stopped_by = Some(format!("chunk at byte {offset}: {}", describe(&e)));
                        break;
                    }
                }
            }
            Record::DataEnd(_) | Record::Footer(_) => {
                offset = record_end;
                ended = true;
                break;
            }
            rec => {
                if let Err(e) = keep(w, rec, &mut r) {
                    r.stopped_by = Some(format!("record at byte {offset}: {}", describe(&e)));
                    break;
                }
            }
        }
        offset = record_end;
    }
    let Some(mut w) = out else {
        return Err(RecoverError::NotMcap(
            input.to_path_buf(),
            format!("{len} bytes, no complete header record"),
        ));
    };
    if !ended && r.stopped_by.is_none() {
        r.stopped_by = Some(format!("the file ends at byte {len} without a data end"));
    }
    r.kept_bytes = offset;
    r.dropped_bytes = if ended { 0 } else { len.saturating_sub(offset) };
    w.finish().map_err(werr)?;
    let mut inner = w.into_inner();
    io::Write::flush(&mut inner).map_err(ioerr(output))?;
    Ok(r)
}

/// Writes one record of the input to the output; messages are counted.
fn keep(w: &mut Out, rec: Record<'_>, r: &mut Recovered) -> Result<(), ::mcap::McapError> {
    match rec {
        Record::Schema { header, data } => {
            w.add_schema_with_id(header.id, &header.name, &header.encoding, &data)?;
        }
        Record::Channel(c) => {
            w.add_channel_with_id(
                c.id,
                c.schema_id,
                &c.topic,
                &c.message_encoding,
                &c.metadata,
            )?;
        }
        Record::Message { header, data } => {
            w.write_to_known_channel(&header, &data)?;
            r.messages += 1;
        }
        Record::Metadata(m) => w.write_metadata(&m)?,
        Record::Attachment { header, data, .. } => w.attach(&::mcap::Attachment {
            log_time: header.log_time,
            create_time: header.create_time,
            name: header.name,
            media_type: header.media_type,
            data,
        })?,
        // Indexes and summary records are rebuilt; unknown records have no meaning to keep.
        _ => {}
    }
    Ok(())
}

fn not_mcap(input: &Path, e: ::mcap::McapError) -> RecoverError {
    let why = match e {
        ::mcap::McapError::BadMagic => "it does not start with the MCAP magic".to_string(),
        ::mcap::McapError::UnexpectedEof => "shorter than the MCAP magic".to_string(),
        e => describe(&e),
    };
    RecoverError::NotMcap(input.to_path_buf(), why)
}

fn describe(e: &::mcap::McapError) -> String {
    match e {
        ::mcap::McapError::UnexpectedEof => "cut short by the end of the file".into(),
        ::mcap::McapError::RecordTooLarge { len, .. } => {
            format!("its length ({len} bytes) runs past the end of the file")
        }
        e => e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mcap::crash_safe::{crash_safe_options, CrashSafeFile};
    use ::mcap::records;
    use std::collections::BTreeMap;
    use std::io::Write;

    fn tmp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("fsg-recover-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    /// A crash-safe file of `n` messages, flushed every 10.
    fn recording(path: &Path, n: u32, finish: bool) {
        let file = File::create(path).unwrap();
        let mut w = crash_safe_options(::mcap::WriteOptions::new())
            .create(CrashSafeFile::new(file))
            .unwrap();
        let s = w.add_schema("s", "", b"layout").unwrap();
        let mut meta = BTreeMap::new();
        meta.insert("k".to_string(), "v".to_string());
        let ch = w.add_channel(s, "/t", "x", &meta).unwrap();
        for i in 0..n {
            let h = records::MessageHeader {
                channel_id: ch,
                sequence: i,
                log_time: u64::from(i) * 1000,
                publish_time: u64::from(i) * 1000,
            };
            w.write_to_known_channel(&h, &[i as u8; 40]).unwrap();
            if i % 10 == 9 {
                w.flush().unwrap();
            }
        }
        if finish {
            w.finish().unwrap();
            w.into_inner().finish().unwrap();
        } else {
            // A kill: nothing after the last flush reaches the file.
            std::mem::forget(w);
        }
    }

    fn messages(path: &Path) -> Vec<(u32, Vec<u8>, BTreeMap<String, String>)> {
        let bytes = std::fs::read(path).unwrap();
        ::mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.sequence, m.data.to_vec(), m.channel.metadata.clone())
            })
            .collect()
    }

    #[test]
    fn a_killed_recording_is_recovered_whole_up_to_the_last_flush() {
        let a = tmp("killed.mcap");
        let b = tmp("killed-out.mcap");
        recording(&a, 35, false);
        let r = recover(&a, &b).unwrap();
        assert_eq!(r.messages, 30);
        assert_eq!(r.chunks, 3);
        assert_eq!(r.dropped_bytes, 0);
        assert_eq!(r.stopped_by, None);
        let m = messages(&b);
        assert_eq!(m.len(), 30);
        assert_eq!(m[29].0, 29);
        assert_eq!(m[0].2.get("k").map(String::as_str), Some("v"));
        let summary = ::mcap::Summary::read(&std::fs::read(&b).unwrap())
            .unwrap()
            .unwrap();
        assert_eq!(summary.stats.unwrap().message_count, 30);
    }

    #[test]
    fn every_cut_gives_the_complete_chunks_before_it() {
        let a = tmp("cut-src.mcap");
        let c = tmp("cut.mcap");
        let b = tmp("cut-out.mcap");
        recording(&a, 30, true);
        let full = std::fs::read(&a).unwrap();
        let whole = recover(&a, &b).unwrap();
        assert_eq!(
            (whole.messages, whole.chunks, whole.dropped_bytes),
            (30, 3, 0)
        );
        let mut last = 0;
        for cut in (0..full.len()).step_by(7) {
            std::fs::write(&c, &full[..cut]).unwrap();
            match recover(&c, &b) {
                Ok(r) => {
                    assert_eq!(r.messages, r.chunks * 10, "cut {cut}");
                    assert!(r.messages >= last, "cut {cut}");
                    if r.stopped_by.is_some() {
                        assert_eq!(r.kept_bytes + r.dropped_bytes, cut as u64, "cut {cut}");
                    }
                    last = r.messages;
                    assert_eq!(messages(&b).len() as u64, r.messages);
                }
                Err(e) => assert!(matches!(e, RecoverError::NotMcap(..)), "cut {cut}: {e}"),
            }
        }
        assert_eq!(last, 30);
    }

    #[test]
    fn garbage_and_damage_give_errors_or_the_part_before() {
        let a = tmp("garbage.mcap");
        let b = tmp("garbage-out.mcap");
        std::fs::write(&a, b"not an mcap file at all, just text\n").unwrap();
        let e = recover(&a, &b).unwrap_err();
        assert!(e.to_string().contains("MCAP magic"), "{e}");
        // A flipped byte inside the second chunk: the first chunk is kept.
        recording(&a, 30, true);
        let mut bytes = std::fs::read(&a).unwrap();
        let summary = ::mcap::Summary::read(&bytes).unwrap().unwrap();
        let second = &summary.chunk_indexes[1];
        let start = second.chunk_start_offset as usize;
        let mid = (second.chunk_start_offset + second.chunk_length - 5) as usize;
        bytes[mid] ^= 0x5a;
        let mut f = File::create(&a).unwrap();
        f.write_all(&bytes).unwrap();
        drop(f);
        let r = recover(&a, &b).unwrap();
        assert_eq!((r.messages, r.chunks), (10, 1), "{r:?}");
        assert!(r.stopped_by.is_some());
        // A length field of u64::MAX (a chunk streamed and never closed).
        let mut bytes = std::fs::read(&a).unwrap();
        bytes.truncate(start);
        bytes.extend_from_slice(&[0x06, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 1, 2]);
        std::fs::write(&a, &bytes).unwrap();
        let r = recover(&a, &b).unwrap();
        assert_eq!(r.messages, 10);
        assert!(r.stopped_by.unwrap().contains("past the end"));
        assert!(matches!(recover(&a, &a), Err(RecoverError::SameFile(_))));
    }
}
