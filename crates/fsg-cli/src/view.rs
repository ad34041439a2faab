//! The live view (`--foxglove`): the topics of results.mcap served over the Foxglove WebSocket
//! protocol as the run produces them, for the Foxglove app to watch the scan, the pose and the
//! map grow. Messages are the same ROS 2 types in CDR with their `ros2msg` schemas.
//!
//! | topic | type | when |
//! | --- | --- | --- |
//! | `/scan` | LaserScan | every processed scan |
//! | `/scan_filtered` | LaserScan | every feature scan: the beams of its segments, the others NaN |
//! | `/slam/pose` | Odometry | every estimate, on its pose when it became final (before any loop correction) |
//! | `/odom` | Odometry | every scan with wheel odometry |
//! | `/tf` | TFMessage | `map → odom` and `odom → base_link` with every estimate |
//! | `/tf_static` | TFMessage | `base_link → laser`, at the start and every [`STATIC_EVERY`] scans (a viewer may connect late) |
//! | `/slam/path` | Path | the feature scans' poses, the last [`PATH_POSES`], with every EKF step |
//! | `/map_segments` | MarkerArray | the map, with every EKF step |
//! | `/fsg` | OccupancyGrid | the support grid, when the run keeps a snapshot of it |
//! | `/map` | OccupancyGrid | the global occupancy grid, once, at the end |
//!
//! The scan thread never waits for a viewer: it encodes each message and hands it to a
//! bounded queue ([`QUEUE`]); a publishing thread passes them to the server. When the queue is
//! full, the message is dropped for the viewer only (the results folder has everything) and
//! counted.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};
use foxglove::{PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use fsg_core::{Pose2, ScanEstimate, Segment};
use fsg_io::mcap::cdr::Writer as CdrWriter;
use fsg_io::mcap::msgs::{
    encode_tf, LineListMarker, MarkerArray, OccupancyGrid, Odometry, Path as PathMsg, Time,
};
use fsg_io::mcap::schemas;
use fsg_io::record::StampedPose;
use nalgebra::{Matrix3, Vector2};

use crate::results_mcap::{header, laser_scan, tf};
use crate::run::{GridSnapshot, ScanTrace};

/// Default address of `--foxglove`: the loopback interface and Foxglove's usual port.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Messages waiting for the publishing thread (count): about 3 s of an LMS 200 at 75 Hz.
pub const QUEUE: usize = 1024;

/// Poses of `/slam/path` (count): the newest feature scans', so that the view's memory is
/// bounded.
pub const PATH_POSES: usize = 10_000;

/// Scans between two `/tf_static` messages (count).
pub const STATIC_EVERY: u64 = 100;

/// The topics, their ROS 2 types, in the order of the channels.
const TOPICS: [(&str, &str); 10] = [
    ("/scan", "sensor_msgs/msg/LaserScan"),
    ("/scan_filtered", "sensor_msgs/msg/LaserScan"),
    ("/slam/pose", "nav_msgs/msg/Odometry"),
    ("/odom", "nav_msgs/msg/Odometry"),
    ("/tf", "tf2_msgs/msg/TFMessage"),
    ("/tf_static", "tf2_msgs/msg/TFMessage"),
    ("/slam/path", "nav_msgs/msg/Path"),
    ("/map_segments", "visualization_msgs/msg/MarkerArray"),
    ("/fsg", "nav_msgs/msg/OccupancyGrid"),
    ("/map", "nav_msgs/msg/OccupancyGrid"),
];

#[derive(Debug, Clone, Copy)]
enum Topic {
    Scan = 0,
    ScanFiltered,
    Pose,
    Odom,
    Tf,
    TfStatic,
    Path,
    Segments,
    Fsg,
    Map,
}

/// One encoded message for the publishing thread.
struct Message {
    topic: Topic,
    data: Vec<u8>,
    /// Log time (ns since the epoch of the stamps).
    log_time: u64,
}

/// What the view did, for summary.json and stderr.
#[derive(Debug, Clone, Copy, Default)]
pub struct ViewReport {
    /// The port served (TCP).
    pub port: u16,
    /// Messages handed to the server (count).
    pub published: u64,
    /// Messages dropped because the queue was full: a slow viewer or a busy machine (count).
    pub dropped: u64,
}

/// The live view of a run (module docs).
pub struct LiveView {
    tx: Option<SyncSender<Message>>,
    publisher: Option<JoinHandle<u64>>,
    server: Option<WebSocketServerHandle>,
    /// The channels' context: the server and the channels hold it weakly.
    _context: Arc<foxglove::Context>,
    report: ViewReport,
    /// `--rate`: the log's time runs this many times faster than the wall clock; `None` as
    /// fast as possible.
    rate: Option<f64>,
    /// The first stamp paced and when it was fed.
    pace_origin: Option<(f64, Instant)>,
    mount: Pose2,
    cdr: CdrWriter,
    path: VecDeque<StampedPose>,
    scans: u64,
}

impl std::fmt::Debug for LiveView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveView")
            .field("report", &self.report)
            .finish_non_exhaustive()
    }
}

/// `ADDR:PORT` of `--foxglove`.
pub fn parse_addr(s: &str) -> Result<SocketAddr, String> {
    s.parse()
        .map_err(|e| format!("{s}: not an address and port such as {DEFAULT_ADDR} ({e})"))
}

/// `--rate`: a positive finite factor.
pub fn parse_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(r) if r.is_finite() && r > 0.0 => Ok(r),
        _ => Err(format!(
            "{s}: the rate is a positive number (1 = the log's speed)"
        )),
    }
}

impl LiveView {
    /// Serves the view on `addr` (port 0: any free port); `rate` paces the scans fed
    /// ([`LiveView::pace`]). Fails when the address cannot be bound.
    pub fn start(addr: SocketAddr, rate: Option<f64>, mount: Pose2) -> anyhow::Result<Self> {
        let ctx = foxglove::Context::new();
        let server = WebSocketServer::new()
            .name("fsgslam")
            .bind(addr.ip().to_string(), addr.port())
            .context(&ctx)
            .start_blocking()
            .map_err(|e| anyhow!("--foxglove {addr}: the live view could not start: {e}"))?;
        let mut channels: Vec<Arc<RawChannel>> = Vec::with_capacity(TOPICS.len());
        for (topic, type_name) in TOPICS {
            let text = schemas::ALL
                .iter()
                .find(|(t, _)| *t == type_name)
                .map(|(_, s)| *s)
                .ok_or_else(|| anyhow!("no schema for {type_name}"))?;
            let channel = ctx
                .channel_builder(topic)
                .message_encoding("cdr")
                .schema(Schema::new(type_name, "ros2msg", text.as_bytes()))
                .build_raw()
                .with_context(|| format!("the live view's channel {topic}"))?;
            channels.push(channel);
        }
        let (tx, rx) = sync_channel(QUEUE);
        let publisher = std::thread::Builder::new()
            .name("foxglove".into())
            .spawn(move || publish(&channels, rx))
            .context("the live view's publishing thread")?;
        let port = server.port();
        eprintln!(
            "live view: Foxglove WebSocket on ws://{}:{port} (Foxglove: Open connection)",
            addr.ip()
        );
        let mut view = LiveView {
            tx: Some(tx),
            publisher: Some(publisher),
            server: Some(server),
            _context: ctx,
            report: ViewReport {
                port,
                ..ViewReport::default()
            },
            rate,
            pace_origin: None,
            mount,
            cdr: CdrWriter::new(),
            path: VecDeque::new(),
            scans: 0,
        };
        view.static_tf(0.0);
        Ok(view)
    }

    /// With `--rate`, waits until the wall clock has caught up with the log's time at `stamp`
    /// (s): the scans are then fed at the log's speed times the rate.
    pub fn pace(&mut self, stamp: f64) {
        let Some(rate) = self.rate else { return };
        if !stamp.is_finite() {
            return;
        }
        let (t0, w0) = *self.pace_origin.get_or_insert((stamp, Instant::now()));
        let due = (stamp - t0) / rate;
        let elapsed = w0.elapsed().as_secs_f64();
        // Stamps that go back are fed at once; a gap of the log is waited for in full.
        if due > elapsed {
            std::thread::sleep(Duration::from_secs_f64(due - elapsed));
        }
    }

    /// Hands the message in the CDR buffer to the publishing thread, or drops it when the
    /// queue is full.
    fn send(&mut self, topic: Topic, stamp: f64) {
        let Some(tx) = &self.tx else { return };
        let m = Message {
            topic,
            data: self.cdr.bytes().to_vec(),
            log_time: Time::from_secs(stamp).as_nanos(),
        };
        match tx.try_send(m) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.report.dropped += 1,
            Err(TrySendError::Disconnected(_)) => {
                // The publishing thread is gone: nothing more is shown, and it is counted.
                self.report.dropped += 1;
                self.tx = None;
            }
        }
    }

    fn static_tf(&mut self, stamp: f64) {
        encode_tf(
            &[tf(stamp, "base_link", "laser", self.mount)],
            &mut self.cdr,
        );
        self.send(Topic::TfStatic, stamp);
    }

    /// A processed scan (and its wheel odometry).
    pub fn scan(&mut self, t: &ScanTrace) {
        if self.scans % STATIC_EVERY == 0 && self.scans > 0 {
            self.static_tf(t.stamp);
        }
        self.scans += 1;
        if let Some(o) = t.odometry {
            odometry(t.stamp, "odom", o, Matrix3::zeros()).encode(&mut self.cdr);
            self.send(Topic::Odom, t.stamp);
        }
        laser_scan(t, t.ranges.clone()).encode(&mut self.cdr);
        self.send(Topic::Scan, t.stamp);
    }

    /// The kept beams of a feature scan: `/scan_filtered`.
    pub fn kept(&mut self, t: &ScanTrace, kept: &[u32]) {
        let mut ranges = vec![f32::NAN; t.ranges.len()];
        for &b in kept {
            if let Some(x) = ranges.get_mut(b as usize) {
                *x = t.ranges[b as usize];
            }
        }
        laser_scan(t, ranges).encode(&mut self.cdr);
        self.send(Topic::ScanFiltered, t.stamp);
    }

    /// An estimate that became final, with the wheel odometry of its scan when it had some.
    pub fn estimate(&mut self, e: &ScanEstimate, odometry_of_scan: Option<Pose2>) {
        let (map_odom, odom_base) = match odometry_of_scan {
            Some(o) => (e.pose.compose(&o.inverse()), o),
            None => (Pose2::IDENTITY, e.pose),
        };
        encode_tf(
            &[
                tf(e.stamp, "map", "odom", map_odom),
                tf(e.stamp, "odom", "base_link", odom_base),
            ],
            &mut self.cdr,
        );
        self.send(Topic::Tf, e.stamp);
        odometry(e.stamp, "map", e.pose, e.covariance).encode(&mut self.cdr);
        self.send(Topic::Pose, e.stamp);
        if e.feature {
            self.path.push_back(StampedPose::new(e.stamp, e.pose));
            if self.path.len() > PATH_POSES {
                self.path.pop_front();
            }
        }
    }

    /// An EKF step: the path so far and the map.
    pub fn step(&mut self, stamp: f64, map: impl Iterator<Item = Segment>) {
        PathMsg {
            header: header(stamp, "map"),
            poses: self.path.iter().copied().collect(),
        }
        .encode(&mut self.cdr);
        self.send(Topic::Path, stamp);
        markers(stamp, map).encode(&mut self.cdr);
        self.send(Topic::Segments, stamp);
    }

    /// A snapshot of the support grid: `/fsg`.
    pub fn grid(&mut self, g: &GridSnapshot) {
        crate::results_mcap::fsg_grid(g).encode(&mut self.cdr);
        self.send(Topic::Fsg, g.stamp);
    }

    /// The global occupancy grid at the end: `/map`.
    pub fn map(&mut self, stamp: f64, g: &fsg_core::map_consistency::OccupancyGrid) {
        OccupancyGrid {
            header: header(stamp, "map"),
            resolution: g.resolution as f32,
            width: g.width,
            height: g.height,
            origin: Pose2::new(g.origin[0], g.origin[1], 0.0),
            data: g.data.clone(),
        }
        .encode(&mut self.cdr);
        self.send(Topic::Map, stamp);
    }

    /// Stops the view once the queue is published: what it did.
    pub fn finish(mut self) -> ViewReport {
        self.tx = None;
        if let Some(p) = self.publisher.take() {
            self.report.published = p.join().unwrap_or(0);
        }
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
        eprintln!(
            "live view: {} messages published, {} dropped (queue full)",
            self.report.published, self.report.dropped
        );
        self.report
    }
}

fn odometry(stamp: f64, frame: &str, pose: Pose2, covariance: Matrix3<f64>) -> Odometry {
    Odometry {
        header: header(stamp, frame),
        child_frame_id: "base_link".into(),
        pose,
        covariance,
        twist: [0.0; 3],
        twist_covariance: Matrix3::zeros(),
    }
}

/// The map as `/map_segments` draws it in results.mcap: one LINE_LIST.
pub fn markers(stamp: f64, map: impl Iterator<Item = Segment>) -> MarkerArray {
    let segments: Vec<(Vector2<f64>, Vector2<f64>)> = map.map(|s| s.endpoints()).collect();
    MarkerArray {
        header: header(stamp, "map"),
        markers: vec![LineListMarker {
            ns: "segments".into(),
            id: 0,
            delete_all: false,
            width: 0.05,
            color: [0.1, 0.3, 0.9, 1.0],
            segments,
        }],
    }
}

/// The publishing thread: every message to its channel, until the scan side hangs up; the
/// messages published (count).
fn publish(channels: &[Arc<RawChannel>], rx: Receiver<Message>) -> u64 {
    let mut n = 0;
    for m in rx {
        channels[m.topic as usize]
            .log_with_meta(&m.data, PartialMetadata::with_log_time(m.log_time));
        n += 1;
    }
    n
}
