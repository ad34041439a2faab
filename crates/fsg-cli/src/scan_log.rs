//! The scans of a run, kept for the results written at its end (`/scan` and `/scan_filtered`
//! of results.mcap, the occupancy grid): on disk, in an anonymous temporary file, so that a
//! run's memory does not grow with its length (an LMS 200 at 75 Hz gives 270 000 scans an
//! hour, about 1 KB each; the other per-scan records are in `crate::spill`). The newest few stay in memory, since a feature scan's kept beams are
//! known only when the next scan has been processed.
//!
//! Records are written in scan order, little-endian, floats as their bits (the results are
//! bit-identical to keeping them in memory). If the temporary file cannot be created or
//! written (no space), the scans stay in memory and the run says so once on stderr: nothing is
//! lost.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::sync::Arc;

use fsg_core::Pose2;

use crate::le::{get, get_f32, get_f64, get_u32, get_u64, put_f32, put_f64, put_u32, put_u64};
use crate::run::ScanTrace;

/// Scans that stay in memory: the newest ones, whose kept beams may still be set (a feature
/// scan's are known when the scan after it has been processed).
const KEEP: usize = 3;

/// Scans held in memory before the older ones go to the file (written in batches).
const RECENT: usize = 8;

/// The scans of a run in scan order (module docs).
#[derive(Debug, Default, Clone)]
pub struct ScanLog {
    /// The newest scans (at most [`RECENT`] while the file works, all of them after it failed).
    recent: VecDeque<ScanTrace>,
    /// The temporary file, `None` before the first write; shared by clones, which only read.
    file: Option<Arc<File>>,
    /// Scans in the file (count).
    spooled: u64,
    /// A batch of records being encoded (reused).
    batch: Vec<u8>,
    /// Whether writing failed (the scans then stay in memory).
    failed: bool,
    first_stamp: Option<f64>,
    last_stamp: Option<f64>,
}

impl ScanLog {
    /// Appends the scan just processed.
    pub fn push(&mut self, t: ScanTrace) {
        self.first_stamp.get_or_insert(t.stamp);
        self.last_stamp = Some(t.stamp);
        self.recent.push_back(t);
        if !self.failed && self.recent.len() > RECENT {
            if let Err(e) = self.spill() {
                eprintln!(
                    "warning: the scans of the run are kept in memory: their temporary file \
                     failed ({e})"
                );
                self.failed = true;
            }
        }
    }

    /// Writes all but the newest [`KEEP`] scans to the file, in one write.
    fn spill(&mut self) -> io::Result<()> {
        if self.file.is_none() {
            self.file = Some(Arc::new(tempfile::tempfile()?));
        }
        let mut file: &File = self.file.as_deref().expect("created above");
        let n = self.recent.len() - KEEP;
        self.batch.clear();
        for t in self.recent.range(..n) {
            encode(&mut self.batch, t);
        }
        // Reading shares the file's offset: append at the end whatever was read.
        file.seek(SeekFrom::End(0))?;
        file.write_all(&self.batch)?;
        self.recent.drain(..n);
        self.spooled += n as u64;
        Ok(())
    }

    /// The scan of pipeline index `index`, among the newest ones still in memory (at least the
    /// last [`KEEP`]).
    pub fn recent_mut(&mut self, index: u64) -> Option<&mut ScanTrace> {
        self.recent.iter_mut().rev().find(|t| t.index == index)
    }

    /// Number of scans (count).
    pub fn len(&self) -> u64 {
        self.spooled + self.recent.len() as u64
    }

    /// Stamp of the first scan (s).
    pub fn first_stamp(&self) -> Option<f64> {
        self.first_stamp
    }

    /// Stamp of the last scan (s).
    pub fn last_stamp(&self) -> Option<f64> {
        self.last_stamp
    }

    /// Every scan in order: those in the file, then those in memory. A read error (the file
    /// damaged under the run) ends the iteration with it.
    pub fn iter(&self) -> impl Iterator<Item = io::Result<ScanTrace>> + '_ {
        crate::spill::read_back(self.file.as_deref(), self.spooled, decode)
            .chain(self.recent.iter().cloned().map(Ok))
    }
}

/// An optional list: a flag byte, then its length and items.
fn put_list<T: Copy>(out: &mut Vec<u8>, list: Option<&[T]>, put: impl Fn(&mut Vec<u8>, T)) {
    let Some(list) = list else {
        out.push(0);
        return;
    };
    out.push(1);
    put_u64(out, list.len() as u64);
    for &x in list {
        put(out, x);
    }
}

fn encode(out: &mut Vec<u8>, t: &ScanTrace) {
    put_u64(out, t.index);
    put_f64(out, t.stamp);
    put_f64(out, t.angle_min);
    put_f64(out, t.angle_increment);
    put_list(out, Some(&t.ranges), put_f32);
    let odometry = t.odometry.map(|o| [o.x, o.y, o.phi]);
    put_list(out, odometry.as_ref().map(|o| &o[..]), put_f64);
    put_list(out, t.kept.as_deref(), put_u32);
    put_list(out, t.static_beams.as_deref(), put_u64);
}

fn damaged() -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, "damaged scan record")
}

/// An optional list written by [`put_list`].
fn get_list<R: Read, T>(
    r: &mut R,
    get_item: impl Fn(&mut R) -> io::Result<T>,
) -> io::Result<Option<Vec<T>>> {
    match get::<1>(r)?[0] {
        0 => return Ok(None),
        1 => {}
        _ => return Err(damaged()),
    }
    // The file is this run's own; a length beyond memory means it was damaged.
    let n = usize::try_from(get_u64(r)?)
        .ok()
        .filter(|&n| n <= 1 << 24)
        .ok_or_else(damaged)?;
    (0..n)
        .map(|_| get_item(r))
        .collect::<io::Result<Vec<T>>>()
        .map(Some)
}

fn decode(r: &mut impl Read) -> io::Result<ScanTrace> {
    let index = get_u64(r)?;
    let stamp = get_f64(r)?;
    let angle_min = get_f64(r)?;
    let angle_increment = get_f64(r)?;
    let ranges = get_list(r, get_f32)?.ok_or_else(damaged)?;
    let odometry = match get_list(r, get_f64)?.as_deref() {
        None => None,
        Some(&[x, y, phi]) => Some(Pose2::new(x, y, phi)),
        Some(_) => return Err(damaged()),
    };
    let kept = get_list(r, get_u32)?;
    let static_beams = get_list(r, get_u64)?;
    Ok(ScanTrace {
        index,
        stamp,
        angle_min,
        angle_increment,
        ranges,
        odometry,
        kept,
        static_beams,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(k: u64) -> ScanTrace {
        ScanTrace {
            index: k,
            stamp: 0.1 * k as f64,
            angle_min: -1.5,
            angle_increment: 0.01,
            ranges: (0..181)
                .map(|b| {
                    if b % 7 == 0 {
                        f32::NAN
                    } else {
                        b as f32 * 0.1 + k as f32
                    }
                })
                .collect(),
            odometry: (k % 3 != 0).then(|| Pose2::new(k as f64, -0.5, 0.25)),
            kept: (k % 10 == 9).then(|| vec![1, 5, 9]),
            static_beams: (k % 2 == 0).then(|| vec![u64::MAX, k]),
        }
    }

    fn same(a: &ScanTrace, b: &ScanTrace) -> bool {
        let bits = |t: &ScanTrace| t.ranges.iter().map(|r| r.to_bits()).collect::<Vec<_>>();
        (a.index, a.stamp.to_bits(), a.angle_min, a.angle_increment)
            == (b.index, b.stamp.to_bits(), b.angle_min, b.angle_increment)
            && bits(a) == bits(b)
            && a.odometry == b.odometry
            && a.kept == b.kept
            && a.static_beams == b.static_beams
    }

    #[test]
    fn scans_come_back_in_order_and_to_the_bit_with_late_kept_beams() {
        let mut log = ScanLog::default();
        for k in 0..1000 {
            let mut t = trace(k);
            let kept = t.kept.take();
            log.push(t);
            // The kept beams of a feature scan arrive one scan later.
            if k > 0 {
                if let Some(prev) = log.recent_mut(k - 1) {
                    if prev.index % 10 == 9 {
                        prev.kept = trace(k - 1).kept;
                    }
                }
            }
            if k % 10 == 9 {
                assert!(kept.is_some());
            }
        }
        assert_eq!(log.len(), 1000);
        assert_eq!(log.first_stamp(), Some(0.0));
        assert!(log.file.is_some() && log.recent.len() <= RECENT && log.spooled > 0);
        let back: Vec<ScanTrace> = log.iter().collect::<io::Result<_>>().unwrap();
        assert_eq!(back.len(), 1000);
        for (k, t) in back.iter().enumerate() {
            let mut want = trace(k as u64);
            if k == 999 {
                // The last feature scan's beams were never set.
                want.kept = None;
            }
            assert!(same(t, &want), "scan {k}");
        }
        // Read twice, the same; a clone reads the same file.
        assert_eq!(log.iter().count(), 1000);
        assert_eq!(log.clone().iter().count(), 1000);
    }

    #[test]
    fn a_damaged_record_ends_the_reading_with_an_error() {
        let mut buf = Vec::new();
        encode(&mut buf, &trace(3));
        buf[33] = 0xff; // the ranges' length, after their flag byte
        buf[40] = 0xff;
        assert!(decode(&mut buf.as_slice()).is_err());
        assert!(decode(&mut &buf[..10]).is_err());
    }
}
