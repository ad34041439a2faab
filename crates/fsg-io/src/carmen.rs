//! Streaming reader of CARMEN logs (`formats.md` §10): `.clf`, and `.clf.bz2` / `.clf.gz`
//! decompressed on the fly (recognised by their magic bytes, whatever the extension).
//!
//! Messages read:
//! * `FLASER` / `RLASER` (old style): `n r_1 … r_n x y θ odom_x odom_y odom_θ`, where `x y θ`
//!   is the laser pose the robot module wrote (equal to the odometry in raw logs, a corrected
//!   pose in corrected logs) and `odom_*` the robot's odometry. The message has no angle fields;
//!   see [`OldStyleAngles`] for the convention chosen.
//! * `ROBOTLASER1`/`ROBOTLASER2` (new style): laser type, start angle, field of view,
//!   resolution, maximum range, accuracy, remission mode, the ranges, the remissions (the count
//!   may be missing: it is inferred from the number of fields), laser pose, robot pose,
//!   velocities and safety distances.
//! * `RAWLASER1`…`RAWLASER4`: as `ROBOTLASER`, without poses (a scan with no odometry).
//! * `ODOM x y θ tv rv accel`.
//! * `PARAM robot_frontlaser_offset` / `robot_rearlaser_offset` set the laser offset of the old
//!   style messages; other `PARAM`, `SYNC`, `TRUEPOS`, `NMEA-*` and unknown types are skipped
//!   and counted in [`ReadSummary::skipped`].
//!
//! Every line ends with `ipc_timestamp hostname logger_timestamp`. Both timestamp styles of
//! §10.2 are accepted ([`TimestampStyle`]): floats `%f %s %f`, or integers `sec host usec`.
//! The scan time is `ipc_timestamp` (relation files refer to it); it is never assumed to be
//! Unix-epoch time.
//!
//! **No-return values.** Classic CARMEN logs (the Intel log among them) carry the LMS 200
//! error codes as ranges: 81.83 m (`1FF7h` in cm mode, out of range) and 81.91 m (`1FFFh`, no
//! echo); some writers cap at 50 m instead. The raw values are kept. Old-style scans get
//! [`ScanRecord::range_max`] = [`CarmenConfig::old_style_range_max_m`] (default 81.83 m, the
//! first cm-mode code), so [`ScanRecord::is_valid_range`] marks both codes invalid; new-style
//! scans use their `maximum_range` field. With `fsg_core`'s sensor model use `RangeMode::Cm80`,
//! which classifies 81.83 m as out of range and 81.91 m as no echo.
//!
//! Malformed lines give a [`CarmenError`] naming the file and line; the reader then goes on.
//! Nothing panics on bad input, and no line is kept beyond the one being parsed.

use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use fsg_core::{ConfigError, Pose2};

use crate::record::{LogRecord, OdomRecord, ReadSummary, ScanRecord, ScanSource};

/// First LMS 200 error code in cm mode, `1FF7h` = 8183 cm (m): "measured value above maximum".
pub const LMS_CM_OUT_OF_RANGE_M: f64 = 81.83;
/// LMS 200 "no echo" in cm mode, `1FFFh` = 8191 cm (m).
pub const LMS_CM_NO_ECHO_M: f64 = 81.91;

/// Longest line accepted (bytes): a 1081-beam scan with remissions is about 20 kB; anything
/// much longer is not a CARMEN line (a binary file, a missing newline).
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// How the beams of an old-style `FLASER`/`RLASER` message are spread (the message has no
/// angle fields; `formats.md` §10.1). Both start at −90°.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OldStyleAngles {
    /// The LMS 200 raster nearest to the beam count: 180 or 181 beams at 1°, 360 or 361 at
    /// 0.5°, 720 or 721 at 0.25°; other counts span 180° (`π/(n−1)`). For the Intel log's 180
    /// beams this is 1° steps from −90° to +89°: an LMS at 1° measures 181 values 1° apart, and
    /// a logger that drops one keeps that spacing (default).
    #[default]
    LmsRaster,
    /// Always a 180° span, spacing `π/(n−1)` (the CSM reader's choice).
    Span180,
}

impl OldStyleAngles {
    /// `(angle_min, angle_increment)` (rad) for `n` beams.
    pub fn angles(self, n: usize) -> (f64, f64) {
        use std::f64::consts::PI;
        let span = |n: usize| if n > 1 { PI / (n - 1) as f64 } else { PI };
        let inc = match self {
            OldStyleAngles::LmsRaster => match n {
                180 | 181 => 1f64.to_radians(),
                360 | 361 => 0.5f64.to_radians(),
                720 | 721 => 0.25f64.to_radians(),
                _ => span(n),
            },
            OldStyleAngles::Span180 => span(n),
        };
        (-PI / 2.0, inc)
    }
}

/// Configuration of the CARMEN reader.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarmenConfig {
    /// Beam angles of old-style messages. Default [`OldStyleAngles::LmsRaster`].
    pub old_style_angles: OldStyleAngles,
    /// [`ScanRecord::range_max`] of old-style messages (m): readings at or above are invalid.
    /// Default 81.83 m, the first LMS error code in the cm mode that classic CARMEN logs use
    /// (so 81.83 and 81.91 are both invalid; a log capped at 50 m needs 50).
    pub old_style_range_max_m: f64,
    /// [`ScanRecord::range_min`] of every scan (m). Default 0: CARMEN records no minimum; the
    /// sensor model applies its own.
    pub range_min_m: f64,
}

impl Default for CarmenConfig {
    fn default() -> Self {
        CarmenConfig {
            old_style_angles: OldStyleAngles::default(),
            old_style_range_max_m: LMS_CM_OUT_OF_RANGE_M,
            range_min_m: 0.0,
        }
    }
}

impl CarmenConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.old_style_range_max_m.is_finite() && self.old_style_range_max_m > 0.0) {
            return Err(ConfigError::new(
                "carmen.old_style_range_max_m",
                "must be finite and > 0",
            ));
        }
        if !(self.range_min_m.is_finite()
            && self.range_min_m >= 0.0
            && self.range_min_m < self.old_style_range_max_m)
        {
            return Err(ConfigError::new(
                "carmen.range_min_m",
                "must be finite, ≥ 0 and below old_style_range_max_m",
            ));
        }
        Ok(())
    }
}

/// The timestamp style of a line's tail (`formats.md` §10.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimestampStyle {
    /// `ipc_timestamp hostname logger_timestamp` as floats (the CARMEN logger).
    Float,
    /// `sec hostname usec` as integers (accepted by CSM).
    Integer,
}

/// What went wrong on a line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CarmenErrorKind {
    /// The file could not be opened or read (or decompressed); the text is the OS/codec message.
    Io(io::ErrorKind, String),
    /// The configuration was invalid.
    Config(ConfigError),
    /// The line is not UTF-8 (CARMEN logs are ASCII).
    NotUtf8,
    /// The line is longer than [`MAX_LINE_BYTES`].
    LineTooLong,
    /// The message has the wrong number of fields.
    FieldCount {
        /// Message type.
        message: String,
        /// Fields expected, including the type and the timestamp tail.
        expected: usize,
        /// Fields found.
        found: usize,
    },
    /// A field that should be a number is not.
    BadNumber {
        /// Name of the field.
        field: &'static str,
        /// The offending token (at most 32 characters).
        token: String,
    },
    /// A pose, angle or timestamp field is NaN or infinite.
    NotFinite {
        /// Name of the field.
        field: &'static str,
    },
}

/// An error of the CARMEN reader, with its position.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CarmenError {
    /// The file, when read from one.
    pub path: Option<PathBuf>,
    /// 1-based line number; 0 for errors before the first line (opening the file).
    pub line: u64,
    /// What went wrong.
    pub kind: CarmenErrorKind,
}

impl fmt::Display for CarmenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.path {
            Some(p) => write!(f, "{}:{}: ", p.display(), self.line)?,
            None => write!(f, "line {}: ", self.line)?,
        }
        match &self.kind {
            CarmenErrorKind::Io(_, m) => write!(f, "read error: {m}"),
            CarmenErrorKind::Config(e) => write!(f, "{e}"),
            CarmenErrorKind::NotUtf8 => write!(f, "line is not UTF-8 text"),
            CarmenErrorKind::LineTooLong => {
                write!(f, "line longer than {MAX_LINE_BYTES} bytes")
            }
            CarmenErrorKind::FieldCount {
                message,
                expected,
                found,
            } => write!(f, "{message}: expected {expected} fields, found {found}"),
            CarmenErrorKind::BadNumber { field, token } => {
                write!(f, "field {field}: {token:?} is not a number")
            }
            CarmenErrorKind::NotFinite { field } => write!(f, "field {field} is not finite"),
        }
    }
}

impl std::error::Error for CarmenError {}

/// Wraps `input` in a bzip2 or gzip decoder when its first bytes are `BZh` or `1f 8b`
/// (concatenated streams are read through); plain text otherwise.
pub fn decompress<R: Read + Send + 'static>(input: R) -> io::Result<Box<dyn BufRead + Send>> {
    let mut br = BufReader::with_capacity(1 << 16, input);
    let head = br.fill_buf()?;
    if head.starts_with(b"BZh") {
        Ok(Box::new(BufReader::with_capacity(
            1 << 16,
            bzip2::read::MultiBzDecoder::new(br),
        )))
    } else if head.starts_with(&[0x1f, 0x8b]) {
        Ok(Box::new(BufReader::with_capacity(
            1 << 16,
            flate2::read::MultiGzDecoder::new(br),
        )))
    } else {
        Ok(Box::new(br))
    }
}

/// A streaming CARMEN log reader: an iterator of records, one line in memory at a time.
pub struct CarmenReader<R> {
    input: R,
    path: Option<PathBuf>,
    config: CarmenConfig,
    line_no: u64,
    buf: Vec<u8>,
    done: bool,
    front_offset_m: f64,
    rear_offset_m: f64,
    summary: ReadSummary,
    float_style: u64,
    integer_style: u64,
}

impl CarmenReader<Box<dyn BufRead + Send>> {
    /// Opens a log file (plain, bzip2 or gzip).
    pub fn open(path: &Path, config: CarmenConfig) -> Result<Self, CarmenError> {
        let err = |e: io::Error| CarmenError {
            path: Some(path.to_path_buf()),
            line: 0,
            kind: CarmenErrorKind::Io(e.kind(), e.to_string()),
        };
        let file = File::open(path).map_err(err)?;
        let input = decompress(file).map_err(err)?;
        let mut r = CarmenReader::new(input, config)?;
        r.path = Some(path.to_path_buf());
        Ok(r)
    }
}

impl<R: BufRead> CarmenReader<R> {
    /// A reader over already decompressed text.
    pub fn new(input: R, config: CarmenConfig) -> Result<Self, CarmenError> {
        config.validate().map_err(|e| CarmenError {
            path: None,
            line: 0,
            kind: CarmenErrorKind::Config(e),
        })?;
        Ok(CarmenReader {
            input,
            path: None,
            config,
            line_no: 0,
            buf: Vec::with_capacity(4096),
            done: false,
            front_offset_m: 0.0,
            rear_offset_m: 0.0,
            summary: ReadSummary::default(),
            float_style: 0,
            integer_style: 0,
        })
    }

    /// Sets the file name used in error messages.
    pub fn with_path(mut self, path: impl Into<PathBuf>) -> Self {
        self.path = Some(path.into());
        self
    }

    /// The current line number (1-based; the line last read).
    pub fn line(&self) -> u64 {
        self.line_no
    }

    /// The timestamp style found so far: the style of the majority of scan and odometry lines,
    /// `None` before the first one.
    pub fn timestamp_style(&self) -> Option<TimestampStyle> {
        if self.float_style + self.integer_style == 0 {
            None
        } else if self.float_style >= self.integer_style {
            Some(TimestampStyle::Float)
        } else {
            Some(TimestampStyle::Integer)
        }
    }

    /// Counts so far, with a note on the timestamp style.
    pub fn summary(&self) -> ReadSummary {
        let mut s = self.summary.clone();
        if self.float_style + self.integer_style > 0 {
            s.notes.push(format!(
                "timestamps: {} float-style lines, {} integer-style lines",
                self.float_style, self.integer_style
            ));
        }
        s
    }

    fn error(&self, kind: CarmenErrorKind) -> CarmenError {
        CarmenError {
            path: self.path.clone(),
            line: self.line_no,
            kind,
        }
    }

    /// Reads one line into `buf` (without the newline). `Ok(false)` at the end of input; a
    /// line longer than [`MAX_LINE_BYTES`] is consumed and reported as too long.
    fn read_line(&mut self) -> io::Result<Option<bool>> {
        self.buf.clear();
        let mut any = false;
        let mut too_long = false;
        loop {
            let chunk = self.input.fill_buf()?;
            if chunk.is_empty() {
                return Ok(if any { Some(too_long) } else { None });
            }
            any = true;
            let (part, used, end) = match chunk.iter().position(|&b| b == b'\n') {
                Some(i) => (&chunk[..i], i + 1, true),
                None => (chunk, chunk.len(), false),
            };
            if !too_long {
                if self.buf.len() + part.len() > MAX_LINE_BYTES {
                    too_long = true;
                    self.buf.clear();
                } else {
                    self.buf.extend_from_slice(part);
                }
            }
            self.input.consume(used);
            if end {
                return Ok(Some(too_long));
            }
        }
    }

    fn next_record(&mut self) -> Option<Result<LogRecord, CarmenError>> {
        while !self.done {
            let too_long = match self.read_line() {
                Ok(Some(t)) => t,
                Ok(None) => {
                    self.done = true;
                    return None;
                }
                Err(e) => {
                    // A decoder error (truncated or corrupt archive) ends the stream.
                    self.done = true;
                    self.line_no += 1;
                    self.summary.errors += 1;
                    return Some(Err(self.error(CarmenErrorKind::Io(e.kind(), e.to_string()))));
                }
            };
            self.line_no += 1;
            if too_long {
                self.summary.errors += 1;
                return Some(Err(self.error(CarmenErrorKind::LineTooLong)));
            }
            let buf = std::mem::take(&mut self.buf);
            let res = match std::str::from_utf8(&buf) {
                Ok(text) => self.parse_line(text),
                Err(_) => Err(CarmenErrorKind::NotUtf8),
            };
            self.buf = buf;
            match res {
                Ok(Some(rec)) => {
                    match rec {
                        LogRecord::Scan(_) => self.summary.scans += 1,
                        LogRecord::Odometry(_) => self.summary.odometry += 1,
                    }
                    return Some(Ok(rec));
                }
                Ok(None) => continue,
                Err(kind) => {
                    self.summary.errors += 1;
                    return Some(Err(self.error(kind)));
                }
            }
        }
        None
    }

    /// Parses one line: `Ok(None)` for comments, blank lines and skipped messages.
    fn parse_line(&mut self, text: &str) -> Result<Option<LogRecord>, CarmenErrorKind> {
        let text = text.trim();
        if text.is_empty() || text.starts_with('#') {
            return Ok(None);
        }
        let tok: Vec<&str> = text.split_ascii_whitespace().collect();
        let name = tok[0];
        match name {
            "FLASER" | "RLASER" => self.parse_old_laser(&tok).map(Some),
            "ROBOTLASER1" | "ROBOTLASER2" => self.parse_new_laser(&tok, true).map(Some),
            "RAWLASER1" | "RAWLASER2" | "RAWLASER3" | "RAWLASER4" => {
                self.parse_new_laser(&tok, false).map(Some)
            }
            "ODOM" => self.parse_odom(&tok).map(Some),
            "PARAM" => {
                self.parse_param(&tok);
                Ok(None)
            }
            _ => {
                let n: String = name.chars().take(32).collect();
                self.summary.skip(&n);
                Ok(None)
            }
        }
    }

    fn parse_param(&mut self, tok: &[&str]) {
        if tok.len() >= 3 {
            let v = tok[2].parse::<f64>().ok().filter(|v| v.is_finite());
            match (tok[1], v) {
                ("robot_frontlaser_offset", Some(v)) => {
                    self.front_offset_m = v;
                    return;
                }
                ("robot_rearlaser_offset", Some(v)) => {
                    self.rear_offset_m = v;
                    return;
                }
                _ => {}
            }
        }
        self.summary.skip("PARAM");
    }

    /// The `ipc_timestamp host logger_timestamp` tail of a line.
    fn parse_tail(&mut self, tok: &[&str]) -> Result<(f64, Option<f64>), CarmenErrorKind> {
        let n = tok.len();
        let (ipc, log) = (tok[n - 3], tok[n - 1]);
        let is_int = |s: &str| {
            let d = s.strip_prefix('-').unwrap_or(s);
            !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit())
        };
        if is_int(ipc) && is_int(log) {
            let sec: i64 = ipc.parse().map_err(|_| bad("ipc_timestamp", ipc))?;
            let usec: i64 = log.parse().map_err(|_| bad("logger_timestamp", log))?;
            self.integer_style += 1;
            Ok((sec as f64 + usec as f64 * 1e-6, None))
        } else {
            let t = finite(ipc, "ipc_timestamp")?;
            let l = finite(log, "logger_timestamp")?;
            self.float_style += 1;
            Ok((t, Some(l)))
        }
    }

    fn parse_old_laser(&mut self, tok: &[&str]) -> Result<LogRecord, CarmenErrorKind> {
        let name = tok[0];
        if tok.len() < 2 {
            return Err(count(name, 2, tok.len()));
        }
        let n = count_field(tok[1], "num_readings")?;
        let expected = n.saturating_add(11);
        if tok.len() != expected {
            return Err(count(name, expected, tok.len()));
        }
        let ranges = parse_ranges(&tok[2..2 + n])?;
        let p = &tok[2 + n..];
        let logged = pose(&p[0..3], ["x", "y", "theta"])?;
        let odom = pose(&p[3..6], ["odom_x", "odom_y", "odom_theta"])?;
        let (stamp, logger_stamp) = self.parse_tail(tok)?;
        let (angle_min, angle_increment) = self.config.old_style_angles.angles(n);
        let (source, laser_offset) = if name == "FLASER" {
            (
                ScanSource::FrontLaser,
                Pose2::new(self.front_offset_m, 0.0, 0.0),
            )
        } else {
            // The rear laser looks backwards; its offset is logged along the robot's x axis.
            (
                ScanSource::RearLaser,
                Pose2::new(self.rear_offset_m, 0.0, std::f64::consts::PI),
            )
        };
        Ok(LogRecord::Scan(ScanRecord {
            stamp,
            logger_stamp,
            source,
            angle_min,
            angle_increment,
            range_min: self.config.range_min_m,
            range_max: self.config.old_style_range_max_m,
            ranges,
            intensities: Vec::new(),
            laser_offset,
            odom: Some(odom),
            logged_pose: Some(logged),
        }))
    }

    /// `ROBOTLASERk` (`with_poses`) or `RAWLASERk`.
    fn parse_new_laser(
        &mut self,
        tok: &[&str],
        with_poses: bool,
    ) -> Result<LogRecord, CarmenErrorKind> {
        let name = tok[0];
        // type, laser_type, start, fov, res, max_range, accuracy, remission_mode, n.
        if tok.len() < 9 {
            return Err(count(name, 9, tok.len()));
        }
        let n = count_field(tok[8], "num_readings")?;
        let after = 9usize.saturating_add(n);
        // Poses (6) + tv rv fsd ssd turn_axis (5) for ROBOTLASER; timestamp tail (3).
        let trailer = if with_poses { 14 } else { 3 };
        if tok.len() < after.saturating_add(trailer) {
            return Err(count(name, after.saturating_add(trailer + 1), tok.len()));
        }
        let rest = tok.len() - after;
        // The remission count may be missing: infer it from the number of fields.
        let (m, rem_start) = if rest == trailer {
            (0, after)
        } else {
            let m = count_field(tok[after], "num_remissions")?;
            if rest != m.saturating_add(1 + trailer) {
                return Err(count(
                    name,
                    after.saturating_add(m).saturating_add(1 + trailer),
                    tok.len(),
                ));
            }
            (m, after + 1)
        };
        let angle_min = finite(tok[2], "start_angle")?;
        let _fov = finite(tok[3], "field_of_view")?;
        let angle_increment = finite(tok[4], "angular_resolution")?;
        let range_max = finite(tok[5], "maximum_range")?;
        let ranges = parse_ranges(&tok[9..after])?;
        let intensities = parse_ranges(&tok[rem_start..rem_start + m])?;
        let (stamp, logger_stamp) = self.parse_tail(tok)?;
        let digit = name.as_bytes()[name.len() - 1] - b'0';
        let (source, laser_offset, odom, logged_pose) = if with_poses {
            let p = &tok[rem_start + m..];
            let laser = pose(
                &p[0..3],
                ["laser_pose_x", "laser_pose_y", "laser_pose_theta"],
            )?;
            let robot = pose(
                &p[3..6],
                ["robot_pose_x", "robot_pose_y", "robot_pose_theta"],
            )?;
            (
                ScanSource::RobotLaser(digit),
                robot.between(&laser),
                Some(robot),
                Some(laser),
            )
        } else {
            (ScanSource::RawLaser(digit), Pose2::IDENTITY, None, None)
        };
        Ok(LogRecord::Scan(ScanRecord {
            stamp,
            logger_stamp,
            source,
            angle_min,
            angle_increment,
            range_min: self.config.range_min_m,
            range_max,
            ranges,
            intensities,
            laser_offset,
            odom,
            logged_pose,
        }))
    }

    fn parse_odom(&mut self, tok: &[&str]) -> Result<LogRecord, CarmenErrorKind> {
        // ODOM x y theta tv rv accel + tail; some writers omit accel.
        if tok.len() != 10 && tok.len() != 9 {
            return Err(count("ODOM", 10, tok.len()));
        }
        let p = pose(&tok[1..4], ["x", "y", "theta"])?;
        let tv = finite(tok[4], "tv")?;
        let rv = finite(tok[5], "rv")?;
        let (stamp, logger_stamp) = self.parse_tail(tok)?;
        Ok(LogRecord::Odometry(OdomRecord {
            stamp,
            logger_stamp,
            pose: p,
            tv: Some(tv),
            rv: Some(rv),
            covariance: None,
        }))
    }
}

fn bad(field: &'static str, token: &str) -> CarmenErrorKind {
    CarmenErrorKind::BadNumber {
        field,
        token: token.chars().take(32).collect(),
    }
}

fn count(message: &str, expected: usize, found: usize) -> CarmenErrorKind {
    CarmenErrorKind::FieldCount {
        message: message.chars().take(32).collect(),
        expected,
        found,
    }
}

fn count_field(s: &str, field: &'static str) -> Result<usize, CarmenErrorKind> {
    s.parse::<usize>().map_err(|_| bad(field, s))
}

fn finite(s: &str, field: &'static str) -> Result<f64, CarmenErrorKind> {
    let v: f64 = s.parse().map_err(|_| bad(field, s))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(CarmenErrorKind::NotFinite { field })
    }
}

fn pose(t: &[&str], names: [&'static str; 3]) -> Result<Pose2, CarmenErrorKind> {
    Ok(Pose2::new(
        finite(t[0], names[0])?,
        finite(t[1], names[1])?,
        finite(t[2], names[2])?,
    ))
}

/// Ranges may be anything numeric (non-finite ones are invalid readings, kept as logged).
fn parse_ranges(t: &[&str]) -> Result<Vec<f32>, CarmenErrorKind> {
    t.iter()
        .map(|s| s.parse::<f32>().map_err(|_| bad("range", s)))
        .collect()
}

impl<R: BufRead> Iterator for CarmenReader<R> {
    type Item = Result<LogRecord, CarmenError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_record()
    }
}

impl<R: BufRead> crate::record::LogReader for CarmenReader<R> {
    fn next_record(&mut self) -> Option<Result<LogRecord, crate::LogError>> {
        CarmenReader::next_record(self).map(|r| r.map_err(crate::LogError::Carmen))
    }

    fn summary(&self) -> ReadSummary {
        CarmenReader::summary(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Vec<Result<LogRecord, CarmenError>> {
        CarmenReader::new(text.as_bytes(), CarmenConfig::default())
            .unwrap()
            .collect()
    }

    #[test]
    fn old_style_angles() {
        let (a0, d) = OldStyleAngles::LmsRaster.angles(180);
        assert!((a0 + std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!((d - 1f64.to_radians()).abs() < 1e-15);
        let (_, d) = OldStyleAngles::Span180.angles(180);
        assert!((d - std::f64::consts::PI / 179.0).abs() < 1e-15);
        let (_, d) = OldStyleAngles::LmsRaster.angles(361);
        assert!((d - 0.5f64.to_radians()).abs() < 1e-15);
    }

    #[test]
    fn tail_styles() {
        let r = read(
            "ODOM 1 2 0.5 0.1 0.2 0 100 host 250000\nODOM 1 2 0.5 0.1 0.2 0 100.5 host 3.25\n",
        );
        let s: Vec<f64> = r.iter().map(|r| r.as_ref().unwrap().stamp()).collect();
        assert_eq!(s, vec![100.25, 100.5]);
    }
}
