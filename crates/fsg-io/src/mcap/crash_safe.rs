//! An MCAP output file that is a valid, readable MCAP after every flush, so that a process
//! killed at any moment (SIGKILL, power supply of the host kept) leaves a file the standard
//! readers read as it is.
//!
//! Use it under an [`::mcap::Writer`] made with [`crash_safe_options`]: chunks are then built
//! in memory and reach the file whole, with their real length and their message indexes. On
//! each [`std::io::Write::flush`] the bytes written since the last one go to the file in one
//! write together with a provisional end: a `DataEnd` (data section CRC 0, "not computed"), a
//! `Footer` with no summary (summary start 0) and the closing magic. The next flush writes over
//! that end. Readers that find no summary (the `mcap` Python package's default reader, the
//! mcap crate, `fsg-cli replay`) read the records linearly up to it.
//!
//! A kill can only cut the file inside that one write (a few kilobytes, once a second); the
//! file then ends in a partial record, which [`super::recover`] drops. What a kill loses
//! otherwise is what was written since the last flush.
//!
//! [`CrashSafeFile::finish`] ends the file after the writer's own summary and footer and drops
//! the provisional end, so a finished file is an ordinary MCAP file with a summary.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};

/// `DataEnd` record with a data section CRC of 0 (opcode 0x0F, length 4).
const PROVISIONAL_DATA_END: [u8; 13] = [0x0F, 4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
/// `Footer` record with no summary: opcode 0x02, length 20, summary start 0, summary offset
/// start 0, summary CRC 0.
const PROVISIONAL_FOOTER: [u8; 29] = {
    let mut f = [0u8; 29];
    f[0] = 0x02;
    f[1] = 20;
    f
};
/// Bytes of the provisional end: `DataEnd`, `Footer`, magic.
const TAIL_LEN: usize = PROVISIONAL_DATA_END.len() + PROVISIONAL_FOOTER.len() + ::mcap::MAGIC.len();

/// The writer options a [`CrashSafeFile`] needs: chunks built in memory (the writer never
/// seeks its output), so that each reaches the file complete.
pub fn crash_safe_options(options: ::mcap::WriteOptions) -> ::mcap::WriteOptions {
    options.disable_seeking(true).use_chunks(true)
}

/// An output file that holds a valid MCAP after every flush (module docs).
pub struct CrashSafeFile {
    file: File,
    /// Bytes written since the last flush; the provisional end is appended to them at a flush.
    pending: Vec<u8>,
    /// Bytes of records written, pending included (bytes): the writer's stream position.
    position: u64,
}

impl CrashSafeFile {
    /// Takes a file open for writing, empty and positioned at its start.
    pub fn new(file: File) -> Self {
        CrashSafeFile {
            file,
            pending: Vec::with_capacity(1 << 16),
            position: 0,
        }
    }

    /// Ends the file after the writer's [`::mcap::Writer::finish`]: writes what is pending and
    /// cuts the provisional end off (the writer's footer has replaced it).
    pub fn finish(mut self) -> io::Result<File> {
        self.file.write_all(&self.pending)?;
        self.pending.clear();
        self.file.set_len(self.position)?;
        self.file.flush()?;
        Ok(self.file)
    }
}

impl Write for CrashSafeFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.pending.extend_from_slice(buf);
        self.position += buf.len() as u64;
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        // One write for the new records and the new end: the file is invalid only while that
        // write is in progress.
        let records = self.pending.len();
        self.pending.extend_from_slice(&PROVISIONAL_DATA_END);
        self.pending.extend_from_slice(&PROVISIONAL_FOOTER);
        self.pending.extend_from_slice(::mcap::MAGIC);
        let r = self.file.write_all(&self.pending);
        self.pending.truncate(records);
        r?;
        self.pending.clear();
        // The next records go over the provisional end.
        self.file.seek(SeekFrom::Current(-(TAIL_LEN as i64)))?;
        self.file.flush()
    }
}

impl Seek for CrashSafeFile {
    /// Only the position can be asked for (the writer is made with seeking disabled).
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        match pos {
            SeekFrom::Current(0) => Ok(self.position),
            _ => Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "a crash-safe MCAP file is written in order",
            )),
        }
    }

    fn stream_position(&mut self) -> io::Result<u64> {
        Ok(self.position)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn messages(bytes: &[u8]) -> usize {
        ::mcap::MessageStream::new(bytes)
            .unwrap()
            .collect::<Result<Vec<_>, _>>()
            .unwrap()
            .len()
    }

    #[test]
    fn valid_after_every_flush_and_ordinary_when_finished() {
        let dir = std::env::temp_dir().join(format!("fsg-crash-safe-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.mcap");
        let file = File::create(&path).unwrap();
        let mut w = crash_safe_options(::mcap::WriteOptions::new())
            .create(CrashSafeFile::new(file))
            .unwrap();
        w.flush().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(messages(&bytes), 0);
        let schema = w.add_schema("s", "", b"").unwrap();
        let ch = w.add_channel(schema, "/t", "x", &BTreeMap::new()).unwrap();
        for i in 0..30u32 {
            let h = ::mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i,
                log_time: u64::from(i),
                publish_time: u64::from(i),
            };
            w.write_to_known_channel(&h, &i.to_le_bytes()).unwrap();
            if i % 10 == 9 {
                w.flush().unwrap();
                let bytes = std::fs::read(&path).unwrap();
                assert_eq!(messages(&bytes), i as usize + 1);
                assert_eq!(::mcap::read::footer(&bytes).unwrap().summary_start, 0);
            }
        }
        w.finish().unwrap();
        w.into_inner().finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(messages(&bytes), 30);
        let summary = ::mcap::Summary::read(&bytes).unwrap().unwrap();
        assert_eq!(summary.stats.unwrap().message_count, 30);
        assert_eq!(summary.chunk_indexes.len(), 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
