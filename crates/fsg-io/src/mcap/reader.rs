//! The streaming reader of MCAP logs ([`McapReader`], the module documentation of
//! [`crate::mcap`]), and the conversion of a LaserScan to and from a [`ScanRecord`].

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use fsg_core::Pose2;

use super::msgs::{self, LaserScan, Odometry};
use super::{
    kind_of, linear_reader_options, list_topics_in, resolve_mcap_path, select_topics, Codec, Kind,
    McapError, McapErrorKind, McapOptions, TopicSelection,
};
use crate::record::{LogRecord, OdomRecord, ReadSummary, ScanRecord, ScanSource};

/// A record waiting in the reorder window, ordered by log time then arrival.
struct Pending {
    log_time: u64,
    arrival: u64,
    record: LogRecord,
}

impl PartialEq for Pending {
    fn eq(&self, o: &Self) -> bool {
        (self.log_time, self.arrival) == (o.log_time, o.arrival)
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Pending {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        (self.log_time, self.arrival).cmp(&(o.log_time, o.arrival))
    }
}

/// A streaming MCAP log reader (module docs).
pub struct McapReader {
    path: PathBuf,
    options: McapOptions,
    selection: TopicSelection,
    stream: ::mcap::io::MessageReader<BufReader<File>>,
    heap: BinaryHeap<Reverse<Pending>>,
    arrivals: u64,
    messages: u64,
    stream_done: bool,
    fatal: Option<McapError>,
    laser_offsets: BTreeMap<String, Pose2>,
    summary: ReadSummary,
    last_out: u64,
    late: u64,
}

impl McapReader {
    /// Opens a file (or rosbag2 directory) and selects its topics.
    pub fn open(path: &Path, options: McapOptions) -> Result<Self, McapError> {
        let file_path = resolve_mcap_path(path)?;
        let file = File::open(&file_path).map_err(|e| McapError {
            path: file_path.clone(),
            kind: McapErrorKind::Io(e.kind(), e.to_string()),
        })?;
        McapReader::from_file(&file_path, file, options)
    }

    /// Reads an open MCAP file (`path` names it in errors): its topics from its summary, then
    /// its messages from the start, in the one open file.
    pub fn from_file(path: &Path, mut file: File, options: McapOptions) -> Result<Self, McapError> {
        let file_path = path.to_path_buf();
        let err = |kind| McapError {
            path: file_path.clone(),
            kind,
        };
        options
            .validate()
            .map_err(|e| err(McapErrorKind::Config(e)))?;
        let topics = list_topics_in(&mut file, &file_path)?;
        let selection = select_topics(&topics, &options).map_err(err)?;
        // Chunk and data-section CRCs are checked, so corrupt bytes are reported, not read.
        let len = file
            .metadata()
            .map_err(|e| err(McapErrorKind::Io(e.kind(), e.to_string())))?
            .len();
        let stream = ::mcap::io::MessageReader::new_with_options(
            BufReader::with_capacity(1 << 16, file),
            linear_reader_options(len),
        );
        let mut summary = ReadSummary::default();
        summary.notes.push(format!("scan topic {}", selection.scan));
        match &selection.odom {
            Some(o) => summary.notes.push(format!("odometry topic {o}")),
            None => summary.notes.push("no odometry topic (lidar-only)".into()),
        }
        Ok(McapReader {
            path: file_path,
            options,
            selection,
            stream,
            heap: BinaryHeap::new(),
            arrivals: 0,
            messages: 0,
            stream_done: false,
            fatal: None,
            laser_offsets: BTreeMap::new(),
            summary,
            last_out: 0,
            late: 0,
        })
    }

    /// The topics in use.
    pub fn selection(&self) -> &TopicSelection {
        &self.selection
    }

    /// The file read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Counts so far.
    pub fn summary(&self) -> ReadSummary {
        let mut s = self.summary.clone();
        if self.late > 0 {
            s.notes.push(format!(
                "{} records arrived later than the reorder window allowed and are out of log-time order",
                self.late
            ));
        }
        s
    }

    fn push(&mut self, log_time: u64, record: LogRecord) {
        self.arrivals += 1;
        self.heap.push(Reverse(Pending {
            log_time,
            arrival: self.arrivals,
            record,
        }));
    }

    fn pop(&mut self) -> Option<LogRecord> {
        let Reverse(p) = self.heap.pop()?;
        if p.log_time < self.last_out {
            self.late += 1;
        }
        self.last_out = self.last_out.max(p.log_time);
        match p.record {
            LogRecord::Scan(_) => self.summary.scans += 1,
            LogRecord::Odometry(_) => self.summary.odometry += 1,
        }
        Some(p.record)
    }

    /// Handles one message: `Err` for a message that did not decode.
    fn handle(&mut self, m: ::mcap::Message<'static>) -> Result<(), McapError> {
        let ch = &m.channel;
        let kind = ch
            .schema
            .as_ref()
            .and_then(|s| kind_of(&s.name, &ch.message_encoding));
        let derr = |error| McapError {
            path: self.path.clone(),
            kind: McapErrorKind::Decode {
                topic: ch.topic.clone(),
                log_time: m.log_time,
                error,
            },
        };
        let is_scan = ch.topic == self.selection.scan.topic;
        let is_odom = self
            .selection
            .odom
            .as_ref()
            .is_some_and(|o| o.topic == ch.topic);
        let logger_stamp = Some(m.log_time as f64 * 1e-9);
        match kind {
            Some(Kind::Scan(codec)) if is_scan => {
                let (scan, origin) = match codec {
                    Codec::Foxglove => msgs::decode_foxglove_scan(&m.data).map_err(derr)?,
                    c => (
                        LaserScan::decode(&m.data, c == Codec::Ros1).map_err(derr)?,
                        Pose2::IDENTITY,
                    ),
                };
                let offset = if codec == Codec::Foxglove {
                    origin
                } else {
                    self.laser_offsets
                        .get(strip(&scan.header.frame_id))
                        .copied()
                        .unwrap_or(Pose2::IDENTITY)
                };
                let rec = scan_record(&scan, ch.id, offset, logger_stamp);
                self.push(m.log_time, LogRecord::Scan(rec));
            }
            Some(Kind::Odom(codec)) if is_odom => {
                let o = Odometry::decode(&m.data, codec == Codec::Ros1).map_err(derr)?;
                let rec = OdomRecord {
                    stamp: o.header.stamp.as_secs(),
                    logger_stamp,
                    pose: o.pose,
                    tv: Some(o.twist[0]),
                    rv: Some(o.twist[2]),
                    covariance: Some(o.covariance).filter(|c| c.iter().any(|&v| v != 0.0)),
                };
                self.push(m.log_time, LogRecord::Odometry(rec));
            }
            Some(Kind::Tf(codec)) => {
                let tfs = msgs::decode_tf(&m.data, codec == Codec::Ros1).map_err(derr)?;
                for t in tfs {
                    let (parent, child) = (strip(&t.header.frame_id), strip(&t.child_frame_id));
                    if is_odom
                        && parent == self.options.odom_frame
                        && child == self.options.base_frame
                    {
                        let rec = OdomRecord {
                            stamp: t.header.stamp.as_secs(),
                            logger_stamp,
                            pose: t.pose,
                            tv: None,
                            rv: None,
                            covariance: None,
                        };
                        self.push(m.log_time, LogRecord::Odometry(rec));
                    } else if parent == self.options.base_frame {
                        self.laser_offsets.insert(child.to_owned(), t.pose);
                    }
                }
                if !is_odom {
                    self.summary.skip(&ch.topic);
                }
            }
            _ => self.summary.skip(&ch.topic),
        }
        Ok(())
    }

    fn next_record(&mut self) -> Option<Result<LogRecord, McapError>> {
        loop {
            if self.stream_done || self.heap.len() > self.options.reorder_window {
                if let Some(r) = self.pop() {
                    return Some(Ok(r));
                }
                return self.fatal.take().map(Err);
            }
            match self.stream.next() {
                None => self.stream_done = true,
                Some(Err(e)) => {
                    self.stream_done = true;
                    self.summary.errors += 1;
                    self.fatal = Some(McapError {
                        path: self.path.clone(),
                        kind: McapErrorKind::Format {
                            message: e.to_string(),
                            messages_read: self.messages,
                        },
                    });
                }
                Some(Ok(m)) => {
                    self.messages += 1;
                    if let Err(e) = self.handle(m) {
                        self.summary.errors += 1;
                        return Some(Err(e));
                    }
                }
            }
        }
    }
}

/// A frame name without a leading `/` (ROS 1 style).
fn strip(frame: &str) -> &str {
    frame.strip_prefix('/').unwrap_or(frame)
}

/// The smallest `f64` above `x` (for finite positive `x`; others unchanged).
fn next_up(x: f64) -> f64 {
    if x.is_finite() && x > 0.0 {
        f64::from_bits(x.to_bits() + 1)
    } else {
        x
    }
}

/// Angles of the LMS 200 rasters (rad), computed as fsg-core and the CARMEN reader compute
/// them: the first bearings ±π/2, ±50° and the steps 1°, 0.5°, 0.25°.
fn lms_angles() -> [f64; 7] {
    use std::f64::consts::PI;
    [
        -PI / 2.0,
        PI / 2.0,
        -50f64.to_radians(),
        50f64.to_radians(),
        1f64.to_radians(),
        0.5f64.to_radians(),
        0.25f64.to_radians(),
    ]
}

/// A LaserScan angle (`f32`) as `f64`: the exact LMS raster angle when the `f32` is that angle
/// rounded to `f32` (the raster is exact; `f32` cannot hold π/360), else the `f32`'s value. A
/// converted CARMEN log then has the bearings of its source, to the bit.
pub fn scan_angle(a: f32) -> f64 {
    lms_angles()
        .into_iter()
        .find(|r| *r as f32 == a)
        .unwrap_or(f64::from(a))
}

/// A [`ScanRecord`] of a LaserScan. ROS's `range_max` is the largest *valid* value (REP 117),
/// so [`ScanRecord::range_max`] is the next `f64` above it.
fn scan_record(s: &LaserScan, channel: u16, offset: Pose2, logger: Option<f64>) -> ScanRecord {
    let rmax = f64::from(s.range_max);
    ScanRecord {
        stamp: s.header.stamp.as_secs(),
        logger_stamp: logger,
        source: ScanSource::McapChannel(channel),
        angle_min: scan_angle(s.angle_min),
        angle_increment: scan_angle(s.angle_increment),
        range_min: f64::from(s.range_min).max(0.0),
        range_max: if rmax.is_nan() || rmax <= 0.0 {
            f64::INFINITY
        } else {
            next_up(rmax)
        },
        ranges: s.ranges.clone(),
        intensities: s.intensities.clone(),
        laser_offset: offset,
        odom: None,
        logged_pose: None,
    }
}

impl LaserScan {
    /// The LaserScan of a log scan, in `frame_id`: angles and ranges as `f32`, the stamp from
    /// [`ScanRecord::stamp`], `range_max` the largest `f32` below the record's exclusive limit
    /// (so the same readings stay valid, REP 117), `time_increment = scan_time = 0` (unknown).
    pub fn from_record(r: &ScanRecord, frame_id: &str) -> LaserScan {
        let n = r.ranges.len();
        let angle_max = r.angle_min + n.saturating_sub(1) as f64 * r.angle_increment;
        let mut rmax = r.range_max as f32;
        while f64::from(rmax) >= r.range_max && rmax.is_finite() && rmax > 0.0 {
            rmax = f32::from_bits(rmax.to_bits() - 1);
        }
        LaserScan {
            header: msgs::Header {
                stamp: msgs::Time::from_secs(r.stamp),
                frame_id: frame_id.to_owned(),
            },
            angle_min: r.angle_min as f32,
            angle_max: angle_max as f32,
            angle_increment: r.angle_increment as f32,
            time_increment: 0.0,
            scan_time: 0.0,
            range_min: r.range_min as f32,
            range_max: rmax,
            ranges: r.ranges.clone(),
            intensities: r.intensities.clone(),
        }
    }
}

impl Iterator for McapReader {
    type Item = Result<LogRecord, McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_record()
    }
}

impl crate::record::LogReader for McapReader {
    fn next_record(&mut self) -> Option<Result<LogRecord, crate::LogError>> {
        McapReader::next_record(self).map(|r| r.map_err(crate::LogError::Mcap))
    }

    fn summary(&self) -> ReadSummary {
        McapReader::summary(self)
    }
}
