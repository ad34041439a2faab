//! The ROS messages fsgslam reads and writes, with their CDR (ROS 2) and ROS 1 codecs
//! (`formats.md` §2). Planar poses map to 3D as `z = 0` and a rotation about z.

use fsg_core::Pose2;
use nalgebra::{Matrix3, Vector2};

use super::cdr::{DecodeError, Reader, Writer};

/// A ROS time stamp (`builtin_interfaces/Time`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub struct Time {
    /// Whole seconds (s).
    pub sec: i32,
    /// Nanoseconds within the second (ns), `< 10⁹`.
    pub nanosec: u32,
}

impl Time {
    /// From seconds (s): floor to whole seconds, nanoseconds rounded; saturates outside the
    /// `int32` range, and NaN gives 0.
    pub fn from_secs(t: f64) -> Time {
        if !t.is_finite() {
            return if t > 0.0 {
                Time {
                    sec: i32::MAX,
                    nanosec: 999_999_999,
                }
            } else if t < 0.0 {
                Time {
                    sec: i32::MIN,
                    nanosec: 0,
                }
            } else {
                Time::default()
            };
        }
        let s = t.floor();
        if s >= f64::from(i32::MAX) {
            return Time {
                sec: i32::MAX,
                nanosec: 999_999_999,
            };
        }
        if s < f64::from(i32::MIN) {
            return Time {
                sec: i32::MIN,
                nanosec: 0,
            };
        }
        let mut sec = s as i64;
        let mut ns = ((t - s) * 1e9).round() as i64;
        if ns >= 1_000_000_000 {
            sec += 1;
            ns -= 1_000_000_000;
        }
        Time {
            sec: sec.min(i64::from(i32::MAX)) as i32,
            nanosec: ns as u32,
        }
    }

    /// In seconds (s).
    pub fn as_secs(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// Nanoseconds since the epoch for MCAP `log_time` (ns); negative times give 0.
    pub fn as_nanos(self) -> u64 {
        if self.sec < 0 {
            0
        } else {
            self.sec as u64 * 1_000_000_000 + u64::from(self.nanosec)
        }
    }
}

/// `std_msgs/Header` (ROS 2: no `seq`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Header {
    /// The stamp.
    pub stamp: Time,
    /// The frame of the data.
    pub frame_id: String,
}

/// `sensor_msgs/msg/LaserScan` (`formats.md` §2.1).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LaserScan {
    /// Stamp and laser frame.
    pub header: Header,
    /// Bearing of the first beam (rad).
    pub angle_min: f32,
    /// Bearing of the last beam (rad).
    pub angle_max: f32,
    /// Angle between beams (rad).
    pub angle_increment: f32,
    /// Time between measurements (s).
    pub time_increment: f32,
    /// Time between scans (s).
    pub scan_time: f32,
    /// Smallest valid range (m).
    pub range_min: f32,
    /// Largest valid range (m).
    pub range_max: f32,
    /// Ranges (m); invalid ones outside `[range_min, range_max]`, ±Inf or NaN.
    pub ranges: Vec<f32>,
    /// Intensities (device units), may be empty.
    pub intensities: Vec<f32>,
}

/// `nav_msgs/msg/Odometry`, planar.
#[derive(Debug, Clone, PartialEq)]
pub struct Odometry {
    /// Stamp and the frame of the pose (`odom`, `map`).
    pub header: Header,
    /// The frame of the twist (`base_link`).
    pub child_frame_id: String,
    /// The pose (m, m, rad).
    pub pose: Pose2,
    /// Covariance of `(x, y, θ)` (m², m·rad, rad²), additive in `header.frame_id`. Written into
    /// the 6×6 `(x, y, z, rot_x, rot_y, rot_z)` matrix at indices 0, 1, 5, 6, 7, 11, 30, 31, 35;
    /// the z, rot_x and rot_y rows are 0 (the robot is held in the plane).
    pub covariance: Matrix3<f64>,
    /// Velocity `(v_x, v_y, ω_z)` in `child_frame_id` (m/s, m/s, rad/s).
    pub twist: [f64; 3],
    /// Covariance of the twist `(v_x, v_y, ω_z)`, same layout as `covariance`.
    pub twist_covariance: Matrix3<f64>,
}

/// One transform of a `tf2_msgs/msg/TFMessage`, planar.
#[derive(Debug, Clone, PartialEq)]
pub struct Transform {
    /// Stamp and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's pose in the parent frame (m, m, rad).
    pub pose: Pose2,
}

/// `nav_msgs/msg/Path`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Path {
    /// Stamp and frame of the path.
    pub header: Header,
    /// The poses `(stamp (s), pose (m, m, rad))`, each written as a `PoseStamped` in
    /// `header.frame_id`.
    pub poses: Vec<crate::StampedPose>,
}

/// `nav_msgs/msg/OccupancyGrid`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OccupancyGrid {
    /// Stamp and frame of the grid (also used as `map_load_time`).
    pub header: Header,
    /// Cell size (m/cell).
    pub resolution: f32,
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// Pose of the outer corner of cell (0, 0) in `header.frame_id` (m, m, rad).
    pub origin: Pose2,
    /// Row-major from cell (0, 0): −1 unknown, 0…100 occupancy (%); `width·height` values.
    pub data: Vec<i8>,
}

/// One `visualization_msgs/Marker` of type `LINE_LIST` (or a `DELETEALL`).
#[derive(Debug, Clone, PartialEq)]
pub struct LineListMarker {
    /// Namespace, e.g. `segments`.
    pub ns: String,
    /// Id within the namespace (e.g. the feature number).
    pub id: i32,
    /// `true` for `DELETEALL` (clears the namespace; `segments` ignored), `false` for `ADD`.
    pub delete_all: bool,
    /// Line width, `scale.x` (m).
    pub width: f64,
    /// Colour `(r, g, b, a)` in 0…1.
    pub color: [f32; 4],
    /// Segment endpoints in the header frame (m): each pair is one line.
    pub segments: Vec<(Vector2<f64>, Vector2<f64>)>,
}

/// `visualization_msgs/msg/MarkerArray` of line lists.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MarkerArray {
    /// Stamp and frame shared by every marker.
    pub header: Header,
    /// The markers.
    pub markers: Vec<LineListMarker>,
}

// --- encoding (ROS 2 CDR) -------------------------------------------------------------------

fn put_time(w: &mut Writer, t: Time) {
    w.i32(t.sec);
    w.u32(t.nanosec);
}

fn put_header(w: &mut Writer, h: &Header) {
    put_time(w, h.stamp);
    w.string(&h.frame_id);
}

/// The quaternion `(qz, qw)` of a heading `phi` (rad): `(sin φ/2, cos φ/2)`, nudged by at
/// most [`QUATERNION_NUDGE_ULPS`] ulps in each component (a unit quaternion to 1e-15) to the
/// first pair whose yaw, as [`crate::tum::quaternion_yaw`] computes it, is `phi` to the bit.
/// `sin_cos` then `atan2` alone loses an ulp now and then, which a replay of a converted log
/// would feel; with the nudge an odometry pose reads back as the `f64` it was.
pub fn planar_quaternion(phi: f64) -> (f64, f64) {
    let (qz, qw) = (phi / 2.0).sin_cos();
    let target = Pose2::new(0.0, 0.0, phi).phi;
    let reads_back = |z: f64, w: f64| {
        crate::tum::quaternion_yaw(0.0, 0.0, z, w)
            .is_some_and(|y| Pose2::new(0.0, 0.0, y).phi == target)
    };
    if !phi.is_finite() || reads_back(qz, qw) {
        return (qz, qw);
    }
    let step = |x: f64, k: i64| {
        if x == 0.0 || k == 0 {
            return x;
        }
        // Moving the bit pattern moves the magnitude; either way is a neighbour.
        f64::from_bits((x.to_bits() as i64 + k) as u64)
    };
    let n = QUATERNION_NUDGE_ULPS;
    for r in 1..=n {
        for dz in -r..=r {
            for dw in -r..=r {
                if dz.abs() != r && dw.abs() != r {
                    continue; // the ring at distance r only
                }
                let (z, w) = (step(qz, dz), step(qw, dw));
                if reads_back(z, w) {
                    return (z, w);
                }
            }
        }
    }
    (qz, qw)
}

/// Largest nudge of [`planar_quaternion`] (ulps per component).
pub const QUATERNION_NUDGE_ULPS: i64 = 4;

/// `geometry_msgs/Pose` of a planar pose.
fn put_pose(w: &mut Writer, p: &Pose2) {
    let (qz, qw) = planar_quaternion(p.phi);
    for v in [p.x, p.y, 0.0, 0.0, 0.0, qz, qw] {
        w.f64(v);
    }
}

fn put_cov6(w: &mut Writer, c: &Matrix3<f64>) {
    // (x, y, θ) sit at rows/columns (0, 1, 5) of the 6×6 matrix.
    const IDX: [usize; 3] = [0, 1, 5];
    let mut m = [0.0f64; 36];
    for i in 0..3 {
        for j in 0..3 {
            m[IDX[i] * 6 + IDX[j]] = c[(i, j)];
        }
    }
    for v in m {
        w.f64(v);
    }
}

impl LaserScan {
    /// CDR bytes into `w` (reset first).
    pub fn encode(&self, w: &mut Writer) {
        w.reset();
        put_header(w, &self.header);
        for v in [
            self.angle_min,
            self.angle_max,
            self.angle_increment,
            self.time_increment,
            self.scan_time,
            self.range_min,
            self.range_max,
        ] {
            w.f32(v);
        }
        w.f32_seq(&self.ranges);
        w.f32_seq(&self.intensities);
    }
}

impl Odometry {
    /// CDR bytes into `w` (reset first).
    pub fn encode(&self, w: &mut Writer) {
        w.reset();
        put_header(w, &self.header);
        w.string(&self.child_frame_id);
        put_pose(w, &self.pose);
        put_cov6(w, &self.covariance);
        for v in [self.twist[0], self.twist[1], 0.0, 0.0, 0.0, self.twist[2]] {
            w.f64(v);
        }
        put_cov6(w, &self.twist_covariance);
    }
}

/// CDR bytes of a `tf2_msgs/msg/TFMessage` into `w` (reset first).
pub fn encode_tf(transforms: &[Transform], w: &mut Writer) {
    w.reset();
    w.u32(transforms.len() as u32);
    for t in transforms {
        put_header(w, &t.header);
        w.string(&t.child_frame_id);
        put_pose(w, &t.pose);
    }
}

impl Path {
    /// CDR bytes into `w` (reset first).
    pub fn encode(&self, w: &mut Writer) {
        w.reset();
        put_header(w, &self.header);
        w.u32(self.poses.len() as u32);
        for p in &self.poses {
            put_header(
                w,
                &Header {
                    stamp: Time::from_secs(p.stamp),
                    frame_id: self.header.frame_id.clone(),
                },
            );
            put_pose(w, &p.pose);
        }
    }
}

impl OccupancyGrid {
    /// CDR bytes into `w` (reset first).
    pub fn encode(&self, w: &mut Writer) {
        w.reset();
        put_header(w, &self.header);
        put_time(w, self.header.stamp);
        w.f32(self.resolution);
        w.u32(self.width);
        w.u32(self.height);
        put_pose(w, &self.origin);
        w.u32(self.data.len() as u32);
        for &v in &self.data {
            w.u8(v as u8);
        }
    }
}

impl MarkerArray {
    /// CDR bytes into `w` (reset first), with the Humble `Marker` field list.
    pub fn encode(&self, w: &mut Writer) {
        w.reset();
        w.u32(self.markers.len() as u32);
        for m in &self.markers {
            put_header(w, &self.header);
            w.string(&m.ns);
            w.i32(m.id);
            w.i32(5); // LINE_LIST
            w.i32(if m.delete_all { 3 } else { 0 }); // DELETEALL / ADD
            put_pose(w, &Pose2::IDENTITY);
            for v in [m.width, 0.0, 0.0] {
                w.f64(v); // scale: only x is used by LINE_LIST
            }
            for v in m.color {
                w.f32(v);
            }
            w.i32(0); // lifetime: 0 = forever
            w.u32(0);
            w.u8(0); // frame_locked
            let n = if m.delete_all { 0 } else { m.segments.len() };
            w.u32(2 * n as u32);
            for (a, b) in m.segments.iter().take(n) {
                for p in [a, b] {
                    w.f64(p.x);
                    w.f64(p.y);
                    w.f64(0.0);
                }
            }
            w.u32(0); // colors
            w.string(""); // texture_resource
            put_header(w, &Header::default()); // texture: CompressedImage
            w.string("");
            w.u32(0);
            w.u32(0); // uv_coordinates
            w.string(""); // text
            w.string(""); // mesh_resource
            w.string(""); // mesh_file.filename
            w.u32(0); // mesh_file.data
            w.u8(0); // mesh_use_embedded_materials
        }
    }
}

// --- decoding (ROS 2 CDR and ROS 1) ---------------------------------------------------------

fn get_time(r: &mut Reader<'_>) -> Result<Time, DecodeError> {
    let sec = r.i32("stamp.sec")?;
    let nanosec = r.u32("stamp.nanosec")?;
    Ok(Time { sec, nanosec })
}

/// A header; ROS 1 has a `seq` first and unsigned seconds.
fn get_header(r: &mut Reader<'_>, ros1: bool) -> Result<Header, DecodeError> {
    let stamp = if ros1 {
        r.u32("header.seq")?;
        let sec = r.u32("stamp.sec")?;
        let nanosec = r.u32("stamp.nsec")?;
        Time {
            sec: sec.min(i32::MAX as u32) as i32,
            nanosec,
        }
    } else {
        get_time(r)?
    };
    let frame_id = r.string("header.frame_id")?.to_owned();
    Ok(Header { stamp, frame_id })
}

/// A `geometry_msgs/Pose`, projected to the plane (yaw of the quaternion).
fn get_pose(r: &mut Reader<'_>) -> Result<Pose2, DecodeError> {
    let mut v = [0.0; 7];
    for x in v.iter_mut() {
        *x = r.f64("pose")?;
    }
    let yaw = crate::tum::quaternion_yaw(v[3], v[4], v[5], v[6]).unwrap_or(0.0);
    Ok(Pose2::new(v[0], v[1], yaw))
}

fn get_cov6(r: &mut Reader<'_>) -> Result<Matrix3<f64>, DecodeError> {
    let mut m = [0.0f64; 36];
    for x in m.iter_mut() {
        *x = r.f64("covariance")?;
    }
    const IDX: [usize; 3] = [0, 1, 5];
    Ok(Matrix3::from_fn(|i, j| m[IDX[i] * 6 + IDX[j]]))
}

impl LaserScan {
    /// Decodes CDR (`ros1 = false`) or ROS 1 bytes.
    pub fn decode(data: &[u8], ros1: bool) -> Result<LaserScan, DecodeError> {
        let mut r = if ros1 {
            Reader::ros1(data)
        } else {
            Reader::cdr(data)?
        };
        let header = get_header(&mut r, ros1)?;
        let mut f = [0f32; 7];
        for x in f.iter_mut() {
            *x = r.f32("angles and limits")?;
        }
        let mut ranges = Vec::new();
        r.f32_seq("ranges", &mut ranges)?;
        let mut intensities = Vec::new();
        r.f32_seq("intensities", &mut intensities)?;
        Ok(LaserScan {
            header,
            angle_min: f[0],
            angle_max: f[1],
            angle_increment: f[2],
            time_increment: f[3],
            scan_time: f[4],
            range_min: f[5],
            range_max: f[6],
            ranges,
            intensities,
        })
    }
}

impl Odometry {
    /// Decodes CDR or ROS 1 bytes.
    pub fn decode(data: &[u8], ros1: bool) -> Result<Odometry, DecodeError> {
        let mut r = if ros1 {
            Reader::ros1(data)
        } else {
            Reader::cdr(data)?
        };
        let header = get_header(&mut r, ros1)?;
        let child_frame_id = r.string("child_frame_id")?.to_owned();
        let pose = get_pose(&mut r)?;
        let covariance = get_cov6(&mut r)?;
        let mut t = [0.0; 6];
        for x in t.iter_mut() {
            *x = r.f64("twist")?;
        }
        let twist_covariance = get_cov6(&mut r)?;
        Ok(Odometry {
            header,
            child_frame_id,
            pose,
            covariance,
            twist: [t[0], t[1], t[5]],
            twist_covariance,
        })
    }
}

/// Decodes a `tf2_msgs/TFMessage` (CDR or ROS 1).
pub fn decode_tf(data: &[u8], ros1: bool) -> Result<Vec<Transform>, DecodeError> {
    let mut r = if ros1 {
        Reader::ros1(data)
    } else {
        Reader::cdr(data)?
    };
    // Each transform is at least 4·7 + 8·7 bytes.
    let n = r.seq_len("transforms", 84)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let header = get_header(&mut r, ros1)?;
        let child_frame_id = r.string("child_frame_id")?.to_owned();
        let pose = get_pose(&mut r)?;
        out.push(Transform {
            header,
            child_frame_id,
            pose,
        });
    }
    Ok(out)
}

/// Decodes a `foxglove.LaserScan` protobuf message: timestamp (1), frame_id (2), pose (3),
/// start_angle (4), end_angle (5), ranges (6), intensities (7). Returns the scan (angles and
/// ranges as `f32`, `angle_increment = (end − start)/(n − 1)`, `range_max = +∞`) and the
/// pose of the scan origin in `frame_id`.
pub fn decode_foxglove_scan(data: &[u8]) -> Result<(LaserScan, Pose2), DecodeError> {
    let mut scan = LaserScan {
        range_max: f32::INFINITY,
        ..LaserScan::default()
    };
    let (mut start, mut end) = (0.0f64, 0.0f64);
    let mut pose = Pose2::IDENTITY;
    let mut p = Proto::new(data);
    while let Some((field, wire)) = p.key()? {
        match (field, wire) {
            (1, 2) => {
                let mut t = Proto::new(p.bytes()?);
                while let Some((f, w)) = t.key()? {
                    match (f, w) {
                        (1, 0) => scan.header.stamp.sec = t.varint()? as i32,
                        (2, 0) => scan.header.stamp.nanosec = t.varint()? as u32,
                        _ => t.skip(f, w)?,
                    }
                }
            }
            (2, 2) => {
                scan.header.frame_id = std::str::from_utf8(p.bytes()?)
                    .map_err(|_| DecodeError::BadString { field: "frame_id" })?
                    .to_owned()
            }
            (3, 2) => pose = proto_pose(p.bytes()?)?,
            (4, 1) => start = p.f64()?,
            (5, 1) => end = p.f64()?,
            (6, 2) => proto_doubles(p.bytes()?, &mut scan.ranges)?,
            (6, 1) => scan.ranges.push(p.f64()? as f32),
            (7, 2) => proto_doubles(p.bytes()?, &mut scan.intensities)?,
            (7, 1) => scan.intensities.push(p.f64()? as f32),
            _ => p.skip(field, wire)?,
        }
    }
    let n = scan.ranges.len();
    scan.angle_min = start as f32;
    scan.angle_max = end as f32;
    scan.angle_increment = if n > 1 {
        ((end - start) / (n - 1) as f64) as f32
    } else {
        0.0
    };
    Ok((scan, pose))
}

fn proto_doubles(b: &[u8], out: &mut Vec<f32>) -> Result<(), DecodeError> {
    if b.len() % 8 != 0 {
        return Err(DecodeError::Truncated {
            field: "packed doubles",
            offset: b.len(),
        });
    }
    out.extend(
        b.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")) as f32),
    );
    Ok(())
}

fn proto_pose(b: &[u8]) -> Result<Pose2, DecodeError> {
    let (mut pos, mut q) = ([0.0f64; 3], [0.0, 0.0, 0.0, 1.0f64]);
    let mut p = Proto::new(b);
    while let Some((f, w)) = p.key()? {
        match (f, w) {
            (1, 2) | (2, 2) => {
                let target: &mut [f64] = if f == 1 { &mut pos } else { &mut q };
                let mut v = Proto::new(p.bytes()?);
                while let Some((g, x)) = v.key()? {
                    match (g, x) {
                        (1..=4, 1) if (g as usize) <= target.len() => {
                            target[g as usize - 1] = v.f64()?
                        }
                        _ => v.skip(g, x)?,
                    }
                }
            }
            _ => p.skip(f, w)?,
        }
    }
    let yaw = crate::tum::quaternion_yaw(q[0], q[1], q[2], q[3]).unwrap_or(0.0);
    Ok(Pose2::new(pos[0], pos[1], yaw))
}

/// A minimal protobuf wire-format reader.
struct Proto<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Proto<'a> {
    fn new(b: &'a [u8]) -> Self {
        Proto { b, pos: 0 }
    }

    fn trunc(&self) -> DecodeError {
        DecodeError::Truncated {
            field: "protobuf",
            offset: self.pos,
        }
    }

    fn varint(&mut self) -> Result<u64, DecodeError> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let byte = *self.b.get(self.pos).ok_or_else(|| self.trunc())?;
            self.pos += 1;
            v |= u64::from(byte & 0x7f) << shift;
            if byte & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err(self.trunc())
    }

    fn key(&mut self) -> Result<Option<(u32, u8)>, DecodeError> {
        if self.pos >= self.b.len() {
            return Ok(None);
        }
        let k = self.varint()?;
        Ok(Some(((k >> 3) as u32, (k & 7) as u8)))
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let s = self
            .pos
            .checked_add(n)
            .and_then(|e| self.b.get(self.pos..e))
            .ok_or_else(|| self.trunc())?;
        self.pos += n;
        Ok(s)
    }

    fn bytes(&mut self) -> Result<&'a [u8], DecodeError> {
        let n = self.varint()?;
        self.take(usize::try_from(n).map_err(|_| self.trunc())?)
    }

    fn f64(&mut self) -> Result<f64, DecodeError> {
        let s = self.take(8)?;
        Ok(f64::from_le_bytes(s.try_into().expect("8 bytes")))
    }

    fn skip(&mut self, field: u32, wire: u8) -> Result<(), DecodeError> {
        match wire {
            0 => self.varint().map(|_| ()),
            1 => self.take(8).map(|_| ()),
            2 => self.bytes().map(|_| ()),
            5 => self.take(4).map(|_| ()),
            _ => Err(DecodeError::BadWireType { field }),
        }
    }
}
