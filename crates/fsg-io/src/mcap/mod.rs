//! MCAP logs in and out (`formats.md` §1–§4, §11.1).
//!
//! **Reading** ([`McapReader`]): laser scans from ROS 2 `sensor_msgs/msg/LaserScan` (CDR), ROS 1
//! `sensor_msgs/LaserScan` and Foxglove `foxglove.LaserScan` (protobuf) channels; odometry from
//! `nav_msgs/Odometry` (ROS 2 or ROS 1) or from the `odom → base_link` transform of a
//! `tf2_msgs/TFMessage` topic. The laser offset comes from a `base_link → <scan frame>`
//! transform (usually on `/tf_static`) when one has been seen. A rosbag2 directory (holding
//! one `.mcap` file) is accepted as well as a bare file.
//!
//! Topic selection: with no topic named, the one LaserScan-like topic is used; none or several
//! give an error listing every topic. Odometry: the named topic, else the one `Odometry` topic
//! (among several, the one named `/odom`), else the `/tf` transform `odom → base_link` when
//! present, else none (lidar-only).
//!
//! The file is streamed (one chunk in memory), in file order, through a reorder window of
//! [`McapOptions::reorder_window`] messages that puts records in log-time order (writers such
//! as `ros2 bag` and [`McapWriter`] write in log-time order already). A truncated or corrupt
//! file yields every record that could be read, then one [`McapError`] naming the file; a
//! message that does not decode gives an error for that message and reading goes on.
//!
//! **Writing** ([`McapWriter`]): a ros2-profile file with the exact Humble schema texts of
//! [`schemas`], CDR messages, `log_time = publish_time = header.stamp`, per-channel sequence
//! numbers and `offered_qos_profiles` metadata (transient-local for `/tf_static`).

pub mod cdr;
pub mod crash_safe;
pub mod msgs;
pub mod recover;
pub mod schemas;
mod writer;

pub use crash_safe::{crash_safe_options, CrashSafeFile};
pub use recover::{recover, RecoverError, Recovered};
pub use writer::{McapWriter, WriterOptions};

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};
use std::fmt;
use std::fs::File;
use std::io::{self, BufReader};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use fsg_core::{ConfigError, Pose2};

use crate::record::{LogRecord, OdomRecord, ReadSummary, ScanRecord, ScanSource};
use cdr::DecodeError;
use msgs::{LaserScan, Odometry};

/// Options of the MCAP reader.
#[derive(Debug, Clone, PartialEq)]
pub struct McapOptions {
    /// The scan topic (`--scan-topic`); `None` selects the only LaserScan-like topic.
    pub scan_topic: Option<String>,
    /// The odometry topic (`--odom-topic`), `nav_msgs/Odometry` or `tf2_msgs/TFMessage`;
    /// `None` selects automatically (module docs).
    pub odom_topic: Option<String>,
    /// Parent frame of the odometry transform on a TF topic. Default `odom` (REP 105).
    pub odom_frame: String,
    /// Robot frame (child of the odometry transform; parent of the laser). Default
    /// `base_link` (REP 105).
    pub base_frame: String,
    /// Messages held to restore log-time order. Default 1024: more than the messages of one
    /// chunk at scan rate, small enough to keep memory bounded (≈ 1024 decoded scans).
    pub reorder_window: usize,
}

impl Default for McapOptions {
    fn default() -> Self {
        McapOptions {
            scan_topic: None,
            odom_topic: None,
            odom_frame: "odom".into(),
            base_frame: "base_link".into(),
            reorder_window: 1024,
        }
    }
}

impl McapOptions {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.reorder_window == 0 {
            return Err(ConfigError::new("mcap.reorder_window", "must be ≥ 1"));
        }
        if self.odom_frame.is_empty() || self.base_frame.is_empty() {
            return Err(ConfigError::new(
                "mcap.odom_frame",
                "frame names must not be empty",
            ));
        }
        Ok(())
    }
}

/// A topic of a file, for listings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name (empty when the channel has none).
    pub schema: String,
    /// Message encoding of the channel (`cdr`, `ros1`, `protobuf`, …).
    pub message_encoding: String,
    /// Messages on the topic, when the file's statistics say.
    pub messages: Option<u64>,
}

impl fmt::Display for TopicInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}  {} ({}",
            self.topic, self.schema, self.message_encoding
        )?;
        if let Some(n) = self.messages {
            write!(f, ", {n} messages")?;
        }
        write!(f, ")")
    }
}

/// What went wrong reading or writing an MCAP file.
#[derive(Debug, Clone, PartialEq)]
pub enum McapErrorKind {
    /// Opening, reading or writing failed.
    Io(io::ErrorKind, String),
    /// The options were invalid.
    Config(ConfigError),
    /// The file is corrupt or truncated (the MCAP library's message), after
    /// `messages_read` messages were read.
    Format {
        /// The library's description.
        message: String,
        /// Messages read before the error.
        messages_read: u64,
    },
    /// A rosbag2 directory with no `.mcap` file, or with several (split bags are not read).
    BagDirectory(String),
    /// No LaserScan-like topic; the file's topics are listed.
    NoScanTopic(Vec<TopicInfo>),
    /// Several LaserScan-like topics and none chosen.
    AmbiguousScanTopic(Vec<TopicInfo>),
    /// Several Odometry topics, none named `/odom`, and none chosen.
    AmbiguousOdomTopic(Vec<TopicInfo>),
    /// The named topic is not in the file.
    TopicNotFound {
        /// The topic asked for.
        topic: String,
        /// The file's topics.
        topics: Vec<TopicInfo>,
    },
    /// The named topic has a type this reader cannot use there.
    UnsupportedTopic(TopicInfo),
    /// One message could not be decoded (reading goes on).
    Decode {
        /// Its topic.
        topic: String,
        /// Its log time (ns).
        log_time: u64,
        /// Why.
        error: DecodeError,
    },
    /// The writer was asked to put two message types on one topic.
    TopicTypeClash {
        /// The topic.
        topic: String,
        /// The type it already has.
        existing: &'static str,
    },
}

/// An error of the MCAP reader or writer, naming the file.
#[derive(Debug, Clone, PartialEq)]
pub struct McapError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub kind: McapErrorKind,
}

fn list(f: &mut fmt::Formatter<'_>, topics: &[TopicInfo]) -> fmt::Result {
    if topics.is_empty() {
        return write!(f, " (the file has no topics)");
    }
    write!(f, "; topics:")?;
    for t in topics {
        write!(f, "\n  {t}")?;
    }
    Ok(())
}

impl fmt::Display for McapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: ", self.path.display())?;
        match &self.kind {
            McapErrorKind::Io(_, m) => write!(f, "IO error: {m}"),
            McapErrorKind::Config(e) => write!(f, "{e}"),
            McapErrorKind::Format {
                message,
                messages_read,
            } => write!(
                f,
                "corrupt or truncated MCAP after {messages_read} messages: {message}"
            ),
            McapErrorKind::BagDirectory(m) => write!(f, "{m}"),
            McapErrorKind::NoScanTopic(t) => {
                write!(
                    f,
                    "no LaserScan topic (sensor_msgs/msg/LaserScan, sensor_msgs/LaserScan or foxglove.LaserScan)"
                )?;
                list(f, t)
            }
            McapErrorKind::AmbiguousScanTopic(t) => {
                write!(f, "several LaserScan topics: choose one with --scan-topic")?;
                list(f, t)
            }
            McapErrorKind::AmbiguousOdomTopic(t) => {
                write!(f, "several Odometry topics: choose one with --odom-topic")?;
                list(f, t)
            }
            McapErrorKind::TopicNotFound { topic, topics } => {
                write!(f, "topic {topic} not found")?;
                list(f, topics)
            }
            McapErrorKind::UnsupportedTopic(t) => {
                write!(f, "topic {t} has a type this reader cannot use here")
            }
            McapErrorKind::Decode {
                topic,
                log_time,
                error,
            } => write!(f, "message on {topic} at log time {log_time} ns: {error}"),
            McapErrorKind::TopicTypeClash { topic, existing } => {
                write!(f, "topic {topic} already carries {existing}")
            }
        }
    }
}

impl std::error::Error for McapError {}

/// How a channel's messages are decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Scan(Codec),
    Odom(Codec),
    Tf(Codec),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Codec {
    Ros2,
    Ros1,
    Foxglove,
}

fn kind_of(schema: &str, encoding: &str) -> Option<Kind> {
    Some(match (schema, encoding) {
        ("sensor_msgs/msg/LaserScan", "cdr") => Kind::Scan(Codec::Ros2),
        ("sensor_msgs/LaserScan", "ros1") => Kind::Scan(Codec::Ros1),
        ("foxglove.LaserScan", "protobuf") => Kind::Scan(Codec::Foxglove),
        ("nav_msgs/msg/Odometry", "cdr") => Kind::Odom(Codec::Ros2),
        ("nav_msgs/Odometry", "ros1") => Kind::Odom(Codec::Ros1),
        ("tf2_msgs/msg/TFMessage", "cdr") => Kind::Tf(Codec::Ros2),
        ("tf2_msgs/TFMessage", "ros1") => Kind::Tf(Codec::Ros1),
        _ => return None,
    })
}

fn info_kind(t: &TopicInfo) -> Option<Kind> {
    kind_of(&t.schema, &t.message_encoding)
}

/// The `.mcap` file of `path`: the path itself, or the one `.mcap` in a rosbag2 directory.
pub fn resolve_mcap_path(path: &Path) -> Result<PathBuf, McapError> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    let err = |kind| McapError {
        path: path.to_path_buf(),
        kind,
    };
    let mut found: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| err(McapErrorKind::Io(e.kind(), e.to_string())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    found.sort();
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(err(McapErrorKind::BagDirectory(
            "directory holds no .mcap file".into(),
        ))),
        n => Err(err(McapErrorKind::BagDirectory(format!(
            "directory holds {n} .mcap files; split bags are not supported, pass one file"
        )))),
    }
}

/// The topics of a file, sorted by name: from its summary section when it has one, else by
/// reading it through (unindexed or truncated files).
pub fn list_topics(path: &Path) -> Result<Vec<TopicInfo>, McapError> {
    let path = resolve_mcap_path(path)?;
    let mut file = File::open(&path).map_err(|e| McapError {
        path: path.clone(),
        kind: McapErrorKind::Io(e.kind(), e.to_string()),
    })?;
    list_topics_in(&mut file, &path)
}

/// The topics of an open file (`path` names it in errors), as [`list_topics`]; the file is
/// left at its start, so one open file serves both the topics and the messages.
pub fn list_topics_in(file: &mut File, path: &Path) -> Result<Vec<TopicInfo>, McapError> {
    use std::io::{Seek, SeekFrom};
    let ioerr = |e: io::Error| McapError {
        path: path.to_path_buf(),
        kind: McapErrorKind::Io(e.kind(), e.to_string()),
    };
    let mut channels: BTreeMap<u16, Arc<::mcap::Channel<'static>>> = BTreeMap::new();
    let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
    let mut have_stats = false;
    if let Ok(Some(summary)) = read_summary(file) {
        channels.extend(summary.channels);
        if let Some(stats) = summary.stats {
            have_stats = true;
            counts.extend(stats.channel_message_counts);
        }
    }
    if channels.is_empty() {
        // No summary: read the file through, counting messages.
        have_stats = true;
        file.seek(SeekFrom::Start(0)).map_err(ioerr)?;
        let len = file.metadata().map_err(ioerr)?.len();
        for m in ::mcap::io::MessageReader::new_with_options(
            BufReader::with_capacity(1 << 16, &mut *file),
            linear_reader_options(len),
        ) {
            let Ok(m) = m else { break };
            *counts.entry(m.channel.id).or_insert(0) += 1;
            channels.entry(m.channel.id).or_insert(m.channel);
        }
    }
    file.seek(SeekFrom::Start(0)).map_err(ioerr)?;
    let mut out: Vec<TopicInfo> = channels
        .values()
        .map(|c| TopicInfo {
            topic: c.topic.clone(),
            schema: c
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            message_encoding: c.message_encoding.clone(),
            messages: if have_stats {
                Some(counts.get(&c.id).copied().unwrap_or(0))
            } else {
                None
            },
        })
        .collect();
    out.sort_by(|a, b| a.topic.cmp(&b.topic).then(a.schema.cmp(&b.schema)));
    out.dedup_by(|a, b| {
        if a.topic == b.topic && a.schema == b.schema {
            if let (Some(x), Some(y)) = (a.messages, b.messages.as_mut()) {
                *y += x;
            }
            true
        } else {
            false
        }
    });
    Ok(out)
}

/// Options of the linear (streaming) reader for a file of `file_len` bytes: chunk and
/// data-section CRCs checked, and no record longer than the file. The limit matters: without
/// one, the `mcap` crate (0.26) panics on a damaged record length (`u64::MAX` wraps when the
/// header size is added) instead of returning an error.
pub fn linear_reader_options(file_len: u64) -> ::mcap::sans_io::LinearReaderOptions {
    ::mcap::sans_io::LinearReaderOptions::default()
        .with_validate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_record_length_limit(usize::try_from(file_len).unwrap_or(usize::MAX))
}

fn read_summary(file: &mut File) -> ::mcap::McapResult<Option<::mcap::Summary>> {
    use ::mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    use std::io::{Read, Seek};
    let len = file.metadata()?.len();
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(len)
            .with_record_length_limit(usize::try_from(len).unwrap_or(usize::MAX)),
    );
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need))?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                reader.notify_seeked(file.seek(to)?);
            }
        }
    }
    Ok(reader.finish())
}

/// The topics chosen for reading.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicSelection {
    /// The scan topic.
    pub scan: TopicInfo,
    /// The odometry topic, `None` for lidar-only.
    pub odom: Option<TopicInfo>,
}

/// Chooses the topics by the rules of the module documentation.
pub fn select_topics(
    topics: &[TopicInfo],
    options: &McapOptions,
) -> Result<TopicSelection, McapErrorKind> {
    let named = |name: &str| -> Result<&TopicInfo, McapErrorKind> {
        topics
            .iter()
            .find(|t| t.topic == name)
            .ok_or_else(|| McapErrorKind::TopicNotFound {
                topic: name.to_owned(),
                topics: topics.to_vec(),
            })
    };
    let scan = match &options.scan_topic {
        Some(name) => {
            let t = named(name)?;
            if !matches!(info_kind(t), Some(Kind::Scan(_))) {
                return Err(McapErrorKind::UnsupportedTopic(t.clone()));
            }
            t.clone()
        }
        None => {
            let c: Vec<&TopicInfo> = topics
                .iter()
                .filter(|t| matches!(info_kind(t), Some(Kind::Scan(_))))
                .collect();
            match c.len() {
                1 => c[0].clone(),
                0 => return Err(McapErrorKind::NoScanTopic(topics.to_vec())),
                _ => return Err(McapErrorKind::AmbiguousScanTopic(topics.to_vec())),
            }
        }
    };
    let odom = match &options.odom_topic {
        Some(name) => {
            let t = named(name)?;
            if !matches!(info_kind(t), Some(Kind::Odom(_) | Kind::Tf(_))) {
                return Err(McapErrorKind::UnsupportedTopic(t.clone()));
            }
            Some(t.clone())
        }
        None => {
            let c: Vec<&TopicInfo> = topics
                .iter()
                .filter(|t| matches!(info_kind(t), Some(Kind::Odom(_))))
                .collect();
            match c.len() {
                1 => Some(c[0].clone()),
                0 => topics
                    .iter()
                    .find(|t| {
                        matches!(info_kind(t), Some(Kind::Tf(_)))
                            && (t.topic == "/tf" || t.topic == "tf")
                    })
                    .cloned(),
                _ => match c.iter().find(|t| t.topic == "/odom" || t.topic == "odom") {
                    Some(t) => Some((*t).clone()),
                    None => return Err(McapErrorKind::AmbiguousOdomTopic(topics.to_vec())),
                },
            }
        }
    };
    Ok(TopicSelection { scan, odom })
}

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
