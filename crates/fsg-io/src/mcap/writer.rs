//! The ros2-profile MCAP writer (`formats.md` §1, §4).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};

use super::cdr::Writer as CdrWriter;
use super::msgs::{
    self, LaserScan, MarkerArray, OccupancyGrid, Odometry, Path as PathMsg, Time, Transform,
};
use super::{schemas, McapError, McapErrorKind};

/// The QoS a `ros2 bag record` stores for a reliable topic; `durability: 1` is transient-local
/// (for `/tf_static`, so players latch it), `2` volatile.
fn qos_yaml(transient_local: bool) -> String {
    let inf = "    sec: 2147483647\n    nsec: 4294967295\n";
    format!(
        "- history: 3\n  depth: 0\n  reliability: 1\n  durability: {}\n  deadline:\n{inf}  lifespan:\n{inf}  liveliness: 1\n  liveliness_lease_duration:\n{inf}  avoid_ros_namespace_conventions: false\n",
        if transient_local { 1 } else { 2 }
    )
}

/// Options of the writer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WriterOptions {
    /// Compress chunks with zstd. Default true: scans compress about 3×, and every reader
    /// named in `formats.md` (rosbags, evo, Foxglove, Python `mcap`) decodes zstd.
    pub zstd: bool,
    /// The header's `library` field. Default `fsgslam <version>`.
    pub library: String,
    /// `log_time = publish_time = max(header.stamp, the previous message's log_time)` instead
    /// of the stamp alone. Default false (`formats.md` §4). For converted logs whose stamps go
    /// back now and then (the Intel CARMEN log): readers that order by log time (this crate's
    /// reorder window, Foxglove's playback) then keep the file's order, while `header.stamp`
    /// keeps the logged time.
    pub monotonic_log_time: bool,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            zstd: true,
            library: format!("fsgslam {}", env!("CARGO_PKG_VERSION")),
            monotonic_log_time: false,
        }
    }
}

struct ChannelState {
    id: u16,
    type_name: &'static str,
    sequence: u32,
}

/// Writes a ros2-profile MCAP file. Channels are created on first use of a topic; every
/// message gets `log_time = publish_time = header.stamp` (deterministic output for replayed
/// data) and the next sequence number of its channel. Call [`McapWriter::finish`] to write the
/// summary; a writer dropped without it leaves a file readers treat as truncated.
pub struct McapWriter {
    path: PathBuf,
    inner: ::mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, ChannelState>,
    buf: CdrWriter,
    monotonic: bool,
    last_log_time: u64,
}

impl McapWriter {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path, options: &WriterOptions) -> Result<Self, McapError> {
        let file = File::create(path).map_err(|e| McapError {
            path: path.to_path_buf(),
            kind: McapErrorKind::Io(e.kind(), e.to_string()),
        })?;
        let compression = options.zstd.then_some(::mcap::Compression::Zstd);
        let inner = ::mcap::WriteOptions::new()
            .profile("ros2")
            .library(options.library.clone())
            .compression(compression)
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err(path, e))?;
        Ok(McapWriter {
            path: path.to_path_buf(),
            inner,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            buf: CdrWriter::new(),
            monotonic: options.monotonic_log_time,
            last_log_time: 0,
        })
    }

    fn err(&self, e: ::mcap::McapError) -> McapError {
        mcap_err(&self.path, e)
    }

    fn channel(&mut self, topic: &str, type_name: &'static str) -> Result<u16, McapError> {
        if let Some(c) = self.channels.get(topic) {
            if c.type_name != type_name {
                return Err(McapError {
                    path: self.path.clone(),
                    kind: McapErrorKind::TopicTypeClash {
                        topic: topic.to_owned(),
                        existing: c.type_name,
                    },
                });
            }
            return Ok(c.id);
        }
        let schema_id = match self.schemas.get(type_name) {
            Some(&id) => id,
            None => {
                let text = schemas::ALL
                    .iter()
                    .find(|(n, _)| *n == type_name)
                    .map(|(_, t)| *t)
                    .expect("every written type has a schema text");
                let id = self
                    .inner
                    .add_schema(type_name, "ros2msg", text.as_bytes())
                    .map_err(|e| self.err(e))?;
                self.schemas.insert(type_name, id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert(
            "offered_qos_profiles".to_owned(),
            qos_yaml(topic == "/tf_static"),
        );
        let id = self
            .inner
            .add_channel(schema_id, topic, "cdr", &meta)
            .map_err(|e| self.err(e))?;
        self.channels.insert(
            topic.to_owned(),
            ChannelState {
                id,
                type_name,
                sequence: 0,
            },
        );
        Ok(id)
    }

    /// Writes the bytes in the CDR buffer on `topic`.
    fn emit(&mut self, topic: &str, type_name: &'static str, stamp: Time) -> Result<(), McapError> {
        let id = self.channel(topic, type_name)?;
        let state = self.channels.get_mut(topic).expect("channel just made");
        let sequence = state.sequence;
        state.sequence = state.sequence.wrapping_add(1);
        let mut t = stamp.as_nanos();
        if self.monotonic {
            t = t.max(self.last_log_time);
        }
        self.last_log_time = t;
        let header = ::mcap::records::MessageHeader {
            channel_id: id,
            sequence,
            log_time: t,
            publish_time: t,
        };
        let bytes = self.buf.bytes();
        self.inner
            .write_to_known_channel(&header, bytes)
            .map_err(|e| mcap_err(&self.path, e))
    }

    /// A `sensor_msgs/msg/LaserScan` (raw scans on `/scan`, FSG-kept points on
    /// `/scan_filtered` with rejected beams set to NaN).
    pub fn write_scan(&mut self, topic: &str, scan: &LaserScan) -> Result<(), McapError> {
        scan.encode(&mut self.buf);
        self.emit(topic, "sensor_msgs/msg/LaserScan", scan.header.stamp)
    }

    /// A `nav_msgs/msg/Odometry` (`/odom`, `/slam/pose`).
    pub fn write_odometry(&mut self, topic: &str, odom: &Odometry) -> Result<(), McapError> {
        odom.encode(&mut self.buf);
        self.emit(topic, "nav_msgs/msg/Odometry", odom.header.stamp)
    }

    /// A `tf2_msgs/msg/TFMessage` on `/tf` (or `/tf_static` with `is_static`), stamped with
    /// the latest of its transforms.
    pub fn write_tf(&mut self, transforms: &[Transform], is_static: bool) -> Result<(), McapError> {
        msgs::encode_tf(transforms, &mut self.buf);
        let stamp = transforms
            .iter()
            .map(|t| t.header.stamp)
            .max()
            .unwrap_or_default();
        let topic = if is_static { "/tf_static" } else { "/tf" };
        self.emit(topic, "tf2_msgs/msg/TFMessage", stamp)
    }

    /// A `nav_msgs/msg/Path` (`/slam/path`).
    pub fn write_path(&mut self, topic: &str, path: &PathMsg) -> Result<(), McapError> {
        path.encode(&mut self.buf);
        self.emit(topic, "nav_msgs/msg/Path", path.header.stamp)
    }

    /// A `nav_msgs/msg/OccupancyGrid` (`/fsg`).
    pub fn write_grid(&mut self, topic: &str, grid: &OccupancyGrid) -> Result<(), McapError> {
        grid.encode(&mut self.buf);
        self.emit(topic, "nav_msgs/msg/OccupancyGrid", grid.header.stamp)
    }

    /// A `visualization_msgs/msg/MarkerArray` of LINE_LIST markers (`/map_segments`).
    pub fn write_markers(&mut self, topic: &str, markers: &MarkerArray) -> Result<(), McapError> {
        markers.encode(&mut self.buf);
        self.emit(
            topic,
            "visualization_msgs/msg/MarkerArray",
            markers.header.stamp,
        )
    }

    /// Writes the summary and flushes the file.
    pub fn finish(mut self) -> Result<(), McapError> {
        self.inner.finish().map_err(|e| mcap_err(&self.path, e))?;
        let mut w = self.inner.into_inner();
        io::Write::flush(&mut w).map_err(|e| McapError {
            path: self.path.clone(),
            kind: McapErrorKind::Io(e.kind(), e.to_string()),
        })
    }
}

fn mcap_err(path: &Path, e: ::mcap::McapError) -> McapError {
    McapError {
        path: path.to_path_buf(),
        kind: match e {
            ::mcap::McapError::Io(io) => McapErrorKind::Io(io.kind(), io.to_string()),
            other => McapErrorKind::Format {
                message: other.to_string(),
                messages_read: 0,
            },
        },
    }
}
