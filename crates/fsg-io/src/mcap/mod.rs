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
mod reader;
pub mod recover;
pub mod schemas;
mod writer;

pub use crash_safe::{crash_safe_options, CrashSafeFile};
pub use reader::{scan_angle, McapReader};
pub use recover::{recover, RecoverError, Recovered};
pub use writer::{McapWriter, WriterOptions};

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{self, BufReader};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use fsg_core::ConfigError;

use cdr::DecodeError;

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
