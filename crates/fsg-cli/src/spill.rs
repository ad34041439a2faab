//! Per-scan records of a run kept on disk, in anonymous temporary files, so that a run's memory
//! does not grow with its length: what the outputs written at the end read back in one pass
//! (the estimates, the wheel odometry, the support grid's snapshots, the EKF steps' JSON).
//!
//! Records are little-endian, floats as their bits, so what is read back is bit-identical to
//! what was kept. If a temporary file cannot be created or written (no space), the records stay
//! in memory and the run says so once on stderr: nothing is lost.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom, Write};

use fsg_core::ScanEstimate;
use fsg_io::record::StampedPose;
use nalgebra::Matrix3;

use crate::le::{get, get_f64, get_pose, get_u32, get_u64, put_f64, put_pose, put_u32, put_u64};
use crate::run::GridSnapshot;

/// Bytes of records buffered before they go to the file in one write.
const BATCH_BYTES: usize = 1 << 16;

/// A record that can be spilled: written to bytes and read back to the bit.
pub trait Record: Sized {
    /// Appends the record's bytes to `out`.
    fn encode(&self, out: &mut Vec<u8>);
    /// Reads one record written by [`Record::encode`].
    fn decode(r: &mut impl Read) -> io::Result<Self>;
}

fn warn_in_memory(what: &str, e: &io::Error) {
    eprintln!("warning: {what} of the run are kept in memory: their temporary file failed ({e})");
}

/// Records appended in order and read back in that order (module docs).
#[derive(Debug)]
pub struct Spill<T> {
    /// What the records are, for the warning when the file fails.
    what: &'static str,
    file: Option<File>,
    /// Records in the file (count).
    spooled: u64,
    /// Encoded records not yet written.
    batch: Vec<u8>,
    batched: u64,
    /// The records, after the file failed.
    memory: Vec<T>,
    failed: bool,
}

impl<T: Record + Clone> Spill<T> {
    /// An empty spill of records named `what` (plural, for the warning).
    pub fn new(what: &'static str) -> Self {
        Spill {
            what,
            file: None,
            spooled: 0,
            batch: Vec::new(),
            batched: 0,
            memory: Vec::new(),
            failed: false,
        }
    }

    /// Appends a record.
    pub fn push(&mut self, t: &T) {
        if self.failed {
            self.memory.push(t.clone());
            return;
        }
        t.encode(&mut self.batch);
        self.batched += 1;
        if self.batch.len() >= BATCH_BYTES {
            self.flush_batch();
        }
    }

    /// Writes the batch to the file; on failure the records go to memory.
    fn flush_batch(&mut self) {
        if self.batch.is_empty() {
            return;
        }
        let written = (|| {
            if self.file.is_none() {
                self.file = Some(tempfile::tempfile()?);
            }
            let mut f: &File = self.file.as_ref().expect("created above");
            // Reading moves the file's offset: append at the end whatever was read.
            f.seek(SeekFrom::End(0))?;
            f.write_all(&self.batch)
        })();
        match written {
            Ok(()) => {
                self.spooled += self.batched;
            }
            Err(e) => {
                warn_in_memory(self.what, &e);
                self.failed = true;
                // What the file holds and the batch, back in memory.
                match self.read_file() {
                    Ok(mut v) => self.memory.append(&mut v),
                    Err(e) => eprintln!("warning: {} could not be read back: {e}", self.what),
                }
                let mut r = self.batch.as_slice();
                for _ in 0..self.batched {
                    match T::decode(&mut r) {
                        Ok(t) => self.memory.push(t),
                        Err(_) => break,
                    }
                }
                self.file = None;
                self.spooled = 0;
            }
        }
        self.batch.clear();
        self.batched = 0;
    }

    fn read_file(&self) -> io::Result<Vec<T>> {
        let mut v = Vec::new();
        if let Some(f) = &self.file {
            let mut f = f.try_clone()?;
            f.seek(SeekFrom::Start(0))?;
            let mut r = BufReader::with_capacity(1 << 16, f);
            for _ in 0..self.spooled {
                v.push(T::decode(&mut r)?);
            }
        }
        Ok(v)
    }

    /// Number of records (count).
    pub fn len(&self) -> u64 {
        self.spooled + self.batched + self.memory.len() as u64
    }

    /// True without records.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every record in order: those in the file, the batch, then those in memory. A read error
    /// (the file damaged under the run) ends the iteration with it.
    pub fn iter(&self) -> impl Iterator<Item = io::Result<T>> + '_ {
        let from_file = read_back(self.file.as_ref(), self.spooled, |r| T::decode(r));
        let from_batch = decode_all(self.batch.as_slice(), self.batched, |r| T::decode(r));
        from_file
            .chain(from_batch)
            .chain(self.memory.iter().cloned().map(Ok))
    }

    /// Every record in order, into memory (for the outputs that need them all at once).
    pub fn to_vec(&self) -> io::Result<Vec<T>> {
        self.iter().collect()
    }
}

/// The `n` records of a spill file, read from its start with `decode`, ending at the first
/// error (which is given); none without a file.
pub fn read_back<'a, T: 'a>(
    file: Option<&File>,
    n: u64,
    decode: impl FnMut(&mut BufReader<File>) -> io::Result<T> + 'a,
) -> Box<dyn Iterator<Item = io::Result<T>> + 'a> {
    let reader = file.map(|f| {
        let mut f = f.try_clone()?;
        f.seek(SeekFrom::Start(0))?;
        Ok::<_, io::Error>(BufReader::with_capacity(1 << 16, f))
    });
    match reader {
        None => Box::new(std::iter::empty()),
        Some(Err(e)) => Box::new(std::iter::once(Err(e))),
        Some(Ok(r)) => Box::new(decode_all(r, n, decode)),
    }
}

/// `n` records from `r` by `decode`, ending at the first error.
fn decode_all<T, R: Read>(
    mut r: R,
    n: u64,
    mut decode: impl FnMut(&mut R) -> io::Result<T>,
) -> impl Iterator<Item = io::Result<T>> {
    let mut failed = false;
    (0..n).map_while(move |_| {
        (!failed).then(|| {
            let t = decode(&mut r);
            failed = t.is_err();
            t
        })
    })
}

/// Scan estimates by scan index: a file of fixed-size slots, one per index, so that estimates
/// that became final out of scan order read back in scan order.
#[derive(Debug)]
pub struct ByIndex {
    file: Option<File>,
    /// Slots in the file (count): one past the highest index written.
    slots: u64,
    /// The estimates, after the file failed.
    memory: BTreeMap<u64, ScanEstimate>,
    failed: bool,
}

/// Bytes of one slot: a presence byte and the estimate.
const SLOT: u64 = 1 + ESTIMATE_BYTES as u64;

impl Default for ByIndex {
    fn default() -> Self {
        Self::new()
    }
}

impl ByIndex {
    /// No estimate.
    pub fn new() -> Self {
        ByIndex {
            file: None,
            slots: 0,
            memory: BTreeMap::new(),
            failed: false,
        }
    }

    /// Keeps `e` in the slot of its index (a second estimate of an index replaces the first).
    pub fn put(&mut self, e: &ScanEstimate) {
        if !self.failed {
            let mut rec = Vec::with_capacity(SLOT as usize);
            rec.push(1);
            e.encode(&mut rec);
            let written = (|| {
                if self.file.is_none() {
                    self.file = Some(tempfile::tempfile()?);
                }
                let mut f: &File = self.file.as_ref().expect("created above");
                let at = e.index.checked_mul(SLOT).ok_or_else(damaged)?;
                f.seek(SeekFrom::Start(at))?;
                f.write_all(&rec)
            })();
            match written {
                Ok(()) => {
                    self.slots = self.slots.max(e.index + 1);
                    return;
                }
                Err(err) => {
                    warn_in_memory("the estimates by scan", &err);
                    self.failed = true;
                    let back: io::Result<Vec<ScanEstimate>> = self.iter().collect();
                    match back {
                        Ok(v) => self.memory.extend(v.into_iter().map(|e| (e.index, e))),
                        Err(e) => eprintln!("warning: the estimates could not be read back: {e}"),
                    }
                    self.file = None;
                    self.slots = 0;
                }
            }
        }
        self.memory.insert(e.index, *e);
    }

    /// The estimates in scan order. A read error ends the iteration with it.
    pub fn iter(&self) -> impl Iterator<Item = io::Result<ScanEstimate>> + '_ {
        // A slot is a presence byte and an estimate.
        let slots = read_back(self.file.as_ref(), self.slots, |r| {
            let [present] = get::<1>(r)?;
            let e = ScanEstimate::decode(r)?;
            Ok((present == 1).then_some(e))
        });
        let from_file = slots.filter_map(io::Result::transpose);
        from_file.chain(self.memory.values().copied().map(Ok))
    }
}

fn damaged() -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, "damaged record")
}

/// Bytes of an encoded [`ScanEstimate`].
const ESTIMATE_BYTES: usize = 8 + 8 + 1 + 24 + 72 + 4 + 24;

impl Record for ScanEstimate {
    fn encode(&self, out: &mut Vec<u8>) {
        put_u64(out, self.index);
        put_f64(out, self.stamp);
        out.push(u8::from(self.feature));
        put_pose(out, &self.pose);
        for v in self.covariance.iter() {
            put_f64(out, *v);
        }
        put_u32(out, self.local_map);
        put_pose(out, &self.local_pose);
    }

    fn decode(r: &mut impl Read) -> io::Result<Self> {
        let index = get_u64(r)?;
        let stamp = get_f64(r)?;
        let feature = match get::<1>(r)?[0] {
            0 => false,
            1 => true,
            _ => return Err(damaged()),
        };
        let pose = get_pose(r)?;
        let mut c = [0.0; 9];
        for v in &mut c {
            *v = get_f64(r)?;
        }
        let local_map = get_u32(r)?;
        let local_pose = get_pose(r)?;
        Ok(ScanEstimate {
            index,
            stamp,
            feature,
            pose,
            covariance: Matrix3::from_column_slice(&c),
            local_map,
            local_pose,
        })
    }
}

impl Record for StampedPose {
    fn encode(&self, out: &mut Vec<u8>) {
        put_f64(out, self.stamp);
        put_pose(out, &self.pose);
    }

    fn decode(r: &mut impl Read) -> io::Result<Self> {
        Ok(StampedPose::new(get_f64(r)?, get_pose(r)?))
    }
}

impl Record for GridSnapshot {
    fn encode(&self, out: &mut Vec<u8>) {
        put_u64(out, self.scan);
        put_f64(out, self.stamp);
        put_f64(out, self.origin[0]);
        put_f64(out, self.origin[1]);
        put_f64(out, self.resolution);
        put_u32(out, self.width);
        put_u32(out, self.height);
        put_u64(out, self.data.len() as u64);
        out.extend(self.data.iter().map(|&v| v as u8));
    }

    fn decode(r: &mut impl Read) -> io::Result<Self> {
        let scan = get_u64(r)?;
        let stamp = get_f64(r)?;
        let origin = [get_f64(r)?, get_f64(r)?];
        let resolution = get_f64(r)?;
        let width = get_u32(r)?;
        let height = get_u32(r)?;
        // The file is this run's own; a length other than the grid's means it was damaged.
        let n = usize::try_from(get_u64(r)?).map_err(|_| damaged())?;
        if n as u64 != u64::from(width) * u64::from(height) {
            return Err(damaged());
        }
        let mut bytes = vec![0u8; n];
        r.read_exact(&mut bytes)?;
        Ok(GridSnapshot {
            scan,
            stamp,
            origin,
            resolution,
            width,
            height,
            data: bytes.into_iter().map(|b| b as i8).collect(),
        })
    }
}

/// A line of text (the JSON of one EKF step).
impl Record for String {
    fn encode(&self, out: &mut Vec<u8>) {
        put_u64(out, self.len() as u64);
        out.extend_from_slice(self.as_bytes());
    }

    fn decode(r: &mut impl Read) -> io::Result<Self> {
        let n = usize::try_from(get_u64(r)?)
            .ok()
            .filter(|&n| n <= 1 << 24)
            .ok_or_else(damaged)?;
        let mut b = vec![0u8; n];
        r.read_exact(&mut b)?;
        String::from_utf8(b).map_err(|_| damaged())
    }
}

/// A number (an EKF step's time, s).
impl Record for f64 {
    fn encode(&self, out: &mut Vec<u8>) {
        put_f64(out, *self);
    }

    fn decode(r: &mut impl Read) -> io::Result<Self> {
        get_f64(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fsg_core::Pose2;

    fn estimate(k: u64) -> ScanEstimate {
        ScanEstimate {
            index: k,
            stamp: 0.1 * k as f64 - 3.0,
            feature: k % 10 == 0,
            pose: Pose2::new(k as f64, -(k as f64).sqrt(), 0.001 * k as f64),
            covariance: Matrix3::from_fn(|i, j| (i * 3 + j) as f64 * 1e-3 + k as f64),
            local_map: (k / 100) as u32,
            local_pose: Pose2::new(0.5, f64::NAN, -0.0),
        }
    }

    fn same(a: &ScanEstimate, b: &ScanEstimate) -> bool {
        let mut x = Vec::new();
        let mut y = Vec::new();
        a.encode(&mut x);
        b.encode(&mut y);
        x == y
    }

    #[test]
    fn records_come_back_in_order_and_to_the_bit() {
        let mut s = Spill::new("test records");
        for k in 0..5000 {
            s.push(&estimate(k));
        }
        assert_eq!(s.len(), 5000);
        assert!(s.file.is_some() && s.spooled > 0 && s.batched > 0);
        let back = s.to_vec().unwrap();
        assert_eq!(back.len(), 5000);
        for (k, e) in back.iter().enumerate() {
            assert!(same(e, &estimate(k as u64)), "record {k}");
        }
        // Read twice, the same; pushing after a read appends.
        assert_eq!(s.iter().count(), 5000);
        s.push(&estimate(5000));
        assert!(same(&s.to_vec().unwrap()[5000], &estimate(5000)));
        let mut texts = Spill::new("texts");
        texts.push(&"{\n  \"a\": 1\n}".to_owned());
        texts.push(&String::new());
        assert_eq!(texts.to_vec().unwrap(), ["{\n  \"a\": 1\n}", ""]);
    }

    #[test]
    fn estimates_by_index_read_back_in_scan_order_with_gaps() {
        let mut b = ByIndex::new();
        // Out of order, with gaps (scans without an estimate).
        for k in [1u64, 0, 3, 2, 7, 9, 8] {
            b.put(&estimate(k));
        }
        let back: Vec<u64> = b.iter().map(|e| e.unwrap().index).collect();
        assert_eq!(back, [0, 1, 2, 3, 7, 8, 9]);
        for e in b.iter() {
            let e = e.unwrap();
            assert!(same(&e, &estimate(e.index)));
        }
    }

    #[test]
    fn grids_and_damaged_records() {
        let g = GridSnapshot {
            scan: 7,
            stamp: 1.5,
            origin: [-1.0, 2.0],
            resolution: 0.05,
            width: 3,
            height: 2,
            data: vec![-1, 0, 100, 55, -1, 3],
        };
        let mut buf = Vec::new();
        g.encode(&mut buf);
        assert_eq!(GridSnapshot::decode(&mut buf.as_slice()).unwrap(), g);
        // A length that is not the grid's, and a cut record.
        let mut bad = buf.clone();
        bad[48] = 9;
        assert!(GridSnapshot::decode(&mut bad.as_slice()).is_err());
        assert!(GridSnapshot::decode(&mut &buf[..20]).is_err());
        let mut e = Vec::new();
        estimate(3).encode(&mut e);
        e[16] = 2; // the feature flag
        assert!(ScanEstimate::decode(&mut e.as_slice()).is_err());
    }
}
