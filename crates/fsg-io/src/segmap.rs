//! The segment map as a file that loads back (`map.json` of every results folder).
//!
//! ```json
//! {
//!   "format": "fsgslam-segment-map",
//!   "version": 1,
//!   "frame": "map",
//!   "units": "m, rad; covariance of (d_y, d_phi) in m^2, m*rad, rad^2",
//!   "segments": [
//!     { "location": [x, y, phi], "covariance": [[c_yy, c_yphi], [c_phiy, c_phiphi]],
//!       "extent": [s_min, s_max], "endpoints": [[ax, ay], [bx, by]], "points": 42 }
//!   ]
//! }
//! ```
//!
//! Each segment is the SPmodel of `algorithms.md` §7.3: the location of its frame E (x-axis
//! along the line, free space on the left), the 2×2 covariance of the perturbation
//! `(d_y, d_φ)`, and the extent `[s_min, s_max]` along E's x-axis. `endpoints` are redundant
//! (E ⊕ (s, 0)) and are written for other tools; the loader checks that they agree with the
//! location and extent (within [`ENDPOINT_TOLERANCE_M`]), so a hand-edited file that moves one
//! without the other is refused rather than read half-right. `points` is optional.
//!
//! The frame is the map frame W of the run (the initial robot pose). A localization run loads
//! it as part of the map folder ([`crate::mapfolder`]).

use std::fmt;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use fsg_core::{Pose2, Segment};
use nalgebra::Matrix2;
use serde_json::{json, Value};

/// The `format` field.
pub const FORMAT: &str = "fsgslam-segment-map";
/// The version written, and the only one read.
pub const VERSION: u64 = 1;
/// Largest disagreement between the written endpoints and `location ⊕ (s, 0)` (m): 1 µm, far
/// above the rounding of the 17-digit numbers `serde_json` writes.
pub const ENDPOINT_TOLERANCE_M: f64 = 1e-6;

/// A segment map: the frame name and the segments.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentMap {
    /// Frame of the segments (`map`).
    pub frame: String,
    /// The segments (m, rad; covariance in m², m·rad, rad²). `first_beam`/`last_beam` are not
    /// stored (0 when loaded); `points` is.
    pub segments: Vec<Segment>,
}

/// What is wrong with a segment-map file.
#[derive(Debug, Clone, PartialEq)]
pub enum SegmentMapErrorKind {
    /// Reading or writing failed.
    Io(std::io::ErrorKind, String),
    /// Not JSON (line and column of the error, 1-based).
    Json {
        /// Line.
        line: usize,
        /// Column.
        column: usize,
        /// What the parser said.
        message: String,
    },
    /// Not a segment map (`format` missing or different).
    NotASegmentMap,
    /// A version this reader does not know.
    Version(Value),
    /// A field missing or malformed: `segment` is `None` for a top-level field.
    Field {
        /// Index of the segment.
        segment: Option<usize>,
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
}

/// An error naming the file.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentMapError {
    /// The file (empty for a reader).
    pub path: PathBuf,
    /// What went wrong.
    pub kind: SegmentMapErrorKind,
}

impl fmt::Display for SegmentMapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: ", self.path.display())?;
        match &self.kind {
            SegmentMapErrorKind::Io(_, m) => write!(f, "{m}"),
            SegmentMapErrorKind::Json {
                line,
                column,
                message,
            } => write!(f, "not JSON at line {line}, column {column}: {message}"),
            SegmentMapErrorKind::NotASegmentMap => {
                write!(f, "not a segment map (\"format\" is not \"{FORMAT}\")")
            }
            SegmentMapErrorKind::Version(v) => {
                write!(f, "segment map version {v} (this reader knows {VERSION})")
            }
            SegmentMapErrorKind::Field {
                segment: Some(i),
                field,
                reason,
            } => write!(f, "segment {i}: {field}: {reason}"),
            SegmentMapErrorKind::Field {
                segment: None,
                field,
                reason,
            } => write!(f, "{field}: {reason}"),
        }
    }
}

impl std::error::Error for SegmentMapError {}

/// The JSON value of a map.
pub fn to_json(map: &SegmentMap) -> Value {
    json!({
        "format": FORMAT,
        "version": VERSION,
        "frame": map.frame,
        "units": "m, rad; covariance of (d_y, d_phi) in m^2, m*rad, rad^2",
        "segments": map.segments.iter().map(|s| {
            let (a, b) = s.endpoints();
            let c = &s.covariance;
            json!({
                "location": [s.location.x, s.location.y, s.location.phi],
                "covariance": [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]],
                "extent": [s.s_min, s.s_max],
                "endpoints": [[a.x, a.y], [b.x, b.y]],
                "points": s.points,
            })
        }).collect::<Vec<_>>(),
    })
}

/// Writes a map (pretty JSON).
pub fn write_segment_map<W: Write>(w: W, map: &SegmentMap) -> std::io::Result<()> {
    serde_json::to_writer_pretty(w, &to_json(map)).map_err(std::io::Error::other)
}

/// Writes a map to a file.
pub fn save_segment_map(path: &Path, map: &SegmentMap) -> Result<(), SegmentMapError> {
    let io = |e: std::io::Error| SegmentMapError {
        path: path.to_path_buf(),
        kind: SegmentMapErrorKind::Io(e.kind(), e.to_string()),
    };
    let f = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(f);
    write_segment_map(&mut w, map).map_err(io)?;
    w.flush().map_err(io)
}

/// Loads a map file.
pub fn load_segment_map(path: &Path) -> Result<SegmentMap, SegmentMapError> {
    let f = std::fs::File::open(path).map_err(|e| SegmentMapError {
        path: path.to_path_buf(),
        kind: SegmentMapErrorKind::Io(e.kind(), e.to_string()),
    })?;
    read_segment_map(std::io::BufReader::new(f)).map_err(|e| SegmentMapError {
        path: path.to_path_buf(),
        ..e
    })
}

fn numbers<const N: usize>(v: Option<&Value>) -> Option<[f64; N]> {
    let a = v?.as_array()?;
    if a.len() != N {
        return None;
    }
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(a) {
        *o = x.as_f64()?;
    }
    out.iter().all(|x| x.is_finite()).then_some(out)
}

/// Reads a map from JSON text.
pub fn read_segment_map<R: Read>(r: R) -> Result<SegmentMap, SegmentMapError> {
    let err = |kind| SegmentMapError {
        path: PathBuf::new(),
        kind,
    };
    let v: Value = serde_json::from_reader(r).map_err(|e| {
        err(if e.is_io() {
            SegmentMapErrorKind::Io(std::io::ErrorKind::Other, e.to_string())
        } else {
            SegmentMapErrorKind::Json {
                line: e.line(),
                column: e.column(),
                message: e.to_string(),
            }
        })
    })?;
    if v.get("format").and_then(Value::as_str) != Some(FORMAT) {
        return Err(err(SegmentMapErrorKind::NotASegmentMap));
    }
    match v.get("version") {
        Some(x) if x.as_u64() == Some(VERSION) => {}
        other => {
            return Err(err(SegmentMapErrorKind::Version(
                other.cloned().unwrap_or(Value::Null),
            )))
        }
    }
    let field = |segment, field, reason| {
        err(SegmentMapErrorKind::Field {
            segment,
            field,
            reason,
        })
    };
    let frame = v
        .get("frame")
        .and_then(Value::as_str)
        .ok_or_else(|| field(None, "frame", "missing or not a string"))?
        .to_owned();
    let list = v
        .get("segments")
        .and_then(Value::as_array)
        .ok_or_else(|| field(None, "segments", "missing or not an array"))?;
    let mut segments = Vec::with_capacity(list.len());
    for (i, s) in list.iter().enumerate() {
        let f = |name, reason| field(Some(i), name, reason);
        let [x, y, phi] = numbers::<3>(s.get("location"))
            .ok_or_else(|| f("location", "must be [x, y, phi] of finite numbers"))?;
        let [s_min, s_max] = numbers::<2>(s.get("extent"))
            .ok_or_else(|| f("extent", "must be [s_min, s_max] of finite numbers"))?;
        if s_min > s_max {
            return Err(f("extent", "s_min > s_max"));
        }
        let rows = s
            .get("covariance")
            .and_then(Value::as_array)
            .filter(|r| r.len() == 2)
            .ok_or_else(|| f("covariance", "must be a 2×2 array"))?;
        let r0 = numbers::<2>(rows.first())
            .ok_or_else(|| f("covariance", "must be a 2×2 array of finite numbers"))?;
        let r1 = numbers::<2>(rows.get(1))
            .ok_or_else(|| f("covariance", "must be a 2×2 array of finite numbers"))?;
        let c = Matrix2::new(r0[0], r0[1], r1[0], r1[1]);
        let scale = c[(0, 0)].abs().max(c[(1, 1)].abs()).max(f64::MIN_POSITIVE);
        if (c[(0, 1)] - c[(1, 0)]).abs() > 1e-9 * scale {
            return Err(f("covariance", "not symmetric"));
        }
        if c[(0, 0)] < 0.0 || c[(1, 1)] < 0.0 || c.determinant() < -1e-12 * scale * scale {
            return Err(f("covariance", "not positive semi-definite"));
        }
        let points = match s.get("points") {
            None => 0,
            Some(p) => p
                .as_u64()
                .and_then(|p| u32::try_from(p).ok())
                .ok_or_else(|| f("points", "must be a count"))?,
        };
        let seg = Segment {
            location: Pose2::new(x, y, phi),
            covariance: c,
            s_min,
            s_max,
            points,
            first_beam: 0,
            last_beam: 0,
        };
        if let Some(e) = s.get("endpoints") {
            let arr = e.as_array().filter(|a| a.len() == 2);
            let a = arr.and_then(|a| numbers::<2>(a.first()));
            let b = arr.and_then(|a| numbers::<2>(a.get(1)));
            let (Some(a), Some(b)) = (a, b) else {
                return Err(f(
                    "endpoints",
                    "must be [[ax, ay], [bx, by]] of finite numbers",
                ));
            };
            let (ea, eb) = seg.endpoints();
            let off = (ea.x - a[0])
                .hypot(ea.y - a[1])
                .max((eb.x - b[0]).hypot(eb.y - b[1]));
            if off > ENDPOINT_TOLERANCE_M {
                return Err(f(
                    "endpoints",
                    "disagree with location and extent (location ⊕ (s, 0))",
                ));
            }
        }
        segments.push(seg);
    }
    Ok(SegmentMap { frame, segments })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> SegmentMap {
        let seg = |x, y, phi, a, b, c: [f64; 3]| Segment {
            location: Pose2::new(x, y, phi),
            covariance: Matrix2::new(c[0], c[1], c[1], c[2]),
            s_min: a,
            s_max: b,
            points: 17,
            first_beam: 0,
            last_beam: 0,
        };
        SegmentMap {
            frame: "map".into(),
            segments: vec![
                seg(1.0, 2.0, 0.3, -0.5, 1.25, [1e-4, 2e-6, 3e-5]),
                seg(-3.1, 0.7, -2.9, -2.0, -0.1, [4e-3, -1e-5, 1e-4]),
            ],
        }
    }

    fn load_text(text: &str) -> Result<SegmentMap, SegmentMapError> {
        read_segment_map(text.as_bytes())
    }

    #[test]
    fn round_trip_is_exact() {
        let m = map();
        let mut buf = Vec::new();
        write_segment_map(&mut buf, &m).unwrap();
        assert_eq!(read_segment_map(&buf[..]).unwrap(), m);
    }

    #[test]
    fn bad_files_give_typed_errors() {
        let good = to_json(&map());
        let with = |f: &dyn Fn(&mut Value)| {
            let mut v = good.clone();
            f(&mut v);
            load_text(&v.to_string()).unwrap_err().kind
        };
        assert!(matches!(
            load_text("{\"format\": ").unwrap_err().kind,
            SegmentMapErrorKind::Json { line: 1, .. }
        ));
        assert_eq!(
            with(&|v| v["format"] = json!("other")),
            SegmentMapErrorKind::NotASegmentMap
        );
        assert_eq!(
            with(&|v| v["version"] = json!(2)),
            SegmentMapErrorKind::Version(json!(2))
        );
        let field = |k: SegmentMapErrorKind| match k {
            SegmentMapErrorKind::Field { segment, field, .. } => (segment, field),
            other => panic!("{other:?}"),
        };
        assert_eq!(
            field(with(&|v| v["segments"][1]["location"][2] = json!("x"))),
            (Some(1), "location")
        );
        assert_eq!(
            field(with(&|v| v["segments"][0]["extent"] = json!([2.0, 1.0]))),
            (Some(0), "extent")
        );
        assert_eq!(
            field(with(&|v| v["segments"][0]["covariance"][0][1] = json!(0.5))),
            (Some(0), "covariance")
        );
        assert_eq!(
            field(with(
                &|v| v["segments"][1]["covariance"] = json!([[-1.0, 0.0], [0.0, 1.0]])
            )),
            (Some(1), "covariance")
        );
        assert_eq!(
            field(with(&|v| v["segments"][0]["endpoints"][0][0] = json!(9.0))),
            (Some(0), "endpoints")
        );
        assert_eq!(
            field(with(&|v| {
                v.as_object_mut().unwrap().remove("segments");
            })),
            (None, "segments")
        );
        // Optional fields may go.
        let mut v = good.clone();
        v["segments"][0]
            .as_object_mut()
            .unwrap()
            .remove("endpoints");
        v["segments"][0].as_object_mut().unwrap().remove("points");
        let m = load_text(&v.to_string()).unwrap();
        assert_eq!(m.segments[0].points, 0);
        assert_eq!(m.segments[0].location, map().segments[0].location);
    }

    #[test]
    fn load_names_the_file() {
        let e = load_segment_map(Path::new("/nonexistent/map.json")).unwrap_err();
        assert!(e.to_string().starts_with("/nonexistent/map.json: "), "{e}");
    }
}
