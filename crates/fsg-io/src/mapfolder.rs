//! A results folder as a map to localize on: the files a localization run loads, versioned.
//!
//! `map_folder.json` (the manifest) names the format and its version and the files:
//!
//! ```json
//! {
//!   "format": "fsgslam-map-folder",
//!   "version": 1,
//!   "frame": "map",
//!   "cloud": { "file": "map_cloud.bin", "points": 10345, "cell_m": 0.025 },
//!   "segments": "map.json",
//!   "grid": "map.yaml"
//! }
//! ```
//!
//! * `map_cloud.bin`: the map cloud (`fsg_core::localize::MapCloudBuilder`), binary,
//!   little-endian: the 8 bytes `FSGCLOUD`, the version (u32, 1), 4 zero bytes, the number of
//!   points `n` (u64), then `n` pairs of f64 `x, y` (m, frame `map`). Exactly `24 + 16 n`
//!   bytes; every value finite.
//! * `map.json`: the segment map with its covariances ([`crate::segmap`]), versioned itself.
//! * `map.yaml` + `map.pgm`: the occupancy grid (ROS map_server format), for navigation; the
//!   localizer does not need it, so it is named, not loaded.
//!
//! The loader refuses a folder without a manifest, another format, a version other than
//! [`VERSION`] (older or newer) and any file that is cut, padded or holds a non-finite value,
//! with a [`MapFolderError`] naming the file; it never panics on a file's content. Saving what
//! was loaded writes the same bytes.

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::Vector2;
use serde_json::{json, Value};

use crate::segmap::{self, SegmentMap, SegmentMapError};

/// The `format` field of the manifest.
pub const FORMAT: &str = "fsgslam-map-folder";
/// The version written, and the only one read.
pub const VERSION: u64 = 1;
/// The manifest's file name.
pub const MANIFEST: &str = "map_folder.json";
/// The cloud's file name.
pub const CLOUD_FILE: &str = "map_cloud.bin";
/// The segment map's file name.
pub const SEGMENTS_FILE: &str = "map.json";
/// The occupancy grid's file name (map_server YAML).
pub const GRID_FILE: &str = "map.yaml";
/// The first bytes of a cloud file.
pub const CLOUD_MAGIC: &[u8; 8] = b"FSGCLOUD";
/// The version of the cloud file's layout.
pub const CLOUD_VERSION: u32 = 1;
/// Largest cloud read (points): 10 million, 160 MB, far more than a building's map at 2.5 cm.
pub const MAX_CLOUD_POINTS: u64 = 10_000_000;

/// What localization needs of a mapping run.
#[derive(Debug, Clone, PartialEq)]
pub struct MapFolder {
    /// The map cloud in the frame `map` (m).
    pub cloud: Vec<Vector2<f64>>,
    /// The cloud's thinning cell (m), as built.
    pub cloud_cell_m: f64,
    /// The segment map with its covariances.
    pub segments: SegmentMap,
}

/// What is wrong with a map folder.
#[derive(Debug, Clone, PartialEq)]
pub enum MapFolderErrorKind {
    /// Reading or writing failed (a missing manifest is [`Self::NotAMapFolder`]).
    Io(std::io::ErrorKind, String),
    /// No manifest: a results folder written before map folders existed, or not a results
    /// folder at all.
    NotAMapFolder,
    /// The manifest is not JSON, or its `format` is not [`FORMAT`].
    NotAManifest(String),
    /// A format version this reader does not read.
    Version {
        /// The version in the file (`None` when missing or not an integer).
        found: Option<u64>,
        /// The version read.
        supported: u64,
    },
    /// A field of the manifest missing or malformed.
    Field {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
    /// The cloud file is malformed.
    Cloud(&'static str),
    /// The segment map.
    Segments(Box<SegmentMapError>),
}

/// An error naming the file.
#[derive(Debug, Clone, PartialEq)]
pub struct MapFolderError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub kind: MapFolderErrorKind,
}

impl fmt::Display for MapFolderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.kind {
            MapFolderErrorKind::Segments(e) => return write!(f, "{e}"),
            _ => write!(f, "{}: ", self.path.display())?,
        }
        match &self.kind {
            MapFolderErrorKind::Io(_, m) => write!(f, "{m}"),
            MapFolderErrorKind::NotAMapFolder => write!(
                f,
                "no {MANIFEST}: not a map folder (map it again with this version of fsgslam)"
            ),
            MapFolderErrorKind::NotAManifest(m) => {
                write!(f, "not a map-folder manifest ({m})")
            }
            MapFolderErrorKind::Version {
                found: Some(v),
                supported,
            } => write!(
                f,
                "map folder version {v}, this reader reads version {supported} only (map it \
                 again with this version of fsgslam)"
            ),
            MapFolderErrorKind::Version {
                found: None,
                supported,
            } => write!(
                f,
                "no integer \"version\" (this reader reads version {supported})"
            ),
            MapFolderErrorKind::Field { field, reason } => write!(f, "{field}: {reason}"),
            MapFolderErrorKind::Cloud(m) => write!(f, "map cloud: {m}"),
            MapFolderErrorKind::Segments(_) => unreachable!("returned above"),
        }
    }
}

impl std::error::Error for MapFolderError {}

/// The bytes of a cloud file.
pub fn cloud_bytes(cloud: &[Vector2<f64>]) -> Vec<u8> {
    let mut b = Vec::with_capacity(24 + 16 * cloud.len());
    b.extend_from_slice(CLOUD_MAGIC);
    b.extend_from_slice(&CLOUD_VERSION.to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes());
    b.extend_from_slice(&(cloud.len() as u64).to_le_bytes());
    for p in cloud {
        b.extend_from_slice(&p.x.to_le_bytes());
        b.extend_from_slice(&p.y.to_le_bytes());
    }
    b
}

/// The cloud of a cloud file's bytes.
pub fn parse_cloud(b: &[u8]) -> Result<Vec<Vector2<f64>>, &'static str> {
    if b.len() < 24 || &b[..8] != CLOUD_MAGIC {
        return Err("not a cloud file (no FSGCLOUD header)");
    }
    let word = |i: usize| u32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"));
    if word(8) != CLOUD_VERSION {
        return Err("cloud layout version other than 1");
    }
    if word(12) != 0 {
        return Err("reserved header bytes are not zero");
    }
    let n = u64::from_le_bytes(b[16..24].try_into().expect("8 bytes"));
    if n > MAX_CLOUD_POINTS {
        return Err("more points than the reader accepts (10 million)");
    }
    if (b.len() - 24) as u64 != 16 * n {
        return Err("the file's length does not match its point count (cut or padded)");
    }
    let f = |i: usize| f64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
    let mut out = Vec::with_capacity(n as usize);
    for k in 0..n as usize {
        let (x, y) = (f(24 + 16 * k), f(32 + 16 * k));
        if !(x.is_finite() && y.is_finite()) {
            return Err("a point is not finite");
        }
        out.push(Vector2::new(x, y));
    }
    Ok(out)
}

fn manifest(m: &MapFolder) -> Value {
    json!({
        "format": FORMAT,
        "version": VERSION,
        "frame": "map",
        "cloud": { "file": CLOUD_FILE, "points": m.cloud.len(), "cell_m": m.cloud_cell_m },
        "segments": SEGMENTS_FILE,
        "grid": GRID_FILE,
    })
}

fn io_error(path: &Path, e: &std::io::Error) -> MapFolderError {
    MapFolderError {
        path: path.to_path_buf(),
        kind: MapFolderErrorKind::Io(e.kind(), e.to_string()),
    }
}

/// Writes the manifest, the cloud and the segment map into `dir` (created if missing). The
/// occupancy grid the manifest names is written beside them by the results writer.
pub fn save_map_folder(dir: &Path, m: &MapFolder) -> Result<(), MapFolderError> {
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, &e))?;
    let cloud = dir.join(CLOUD_FILE);
    std::fs::write(&cloud, cloud_bytes(&m.cloud)).map_err(|e| io_error(&cloud, &e))?;
    segmap::save_segment_map(&dir.join(SEGMENTS_FILE), &m.segments)
        .map_err(|e| segments_error(dir, e))?;
    let path = dir.join(MANIFEST);
    let mut text = serde_json::to_vec_pretty(&manifest(m)).expect("JSON of plain values");
    text.push(b'\n');
    let mut f = std::fs::File::create(&path).map_err(|e| io_error(&path, &e))?;
    f.write_all(&text).map_err(|e| io_error(&path, &e))
}

fn segments_error(dir: &Path, e: SegmentMapError) -> MapFolderError {
    MapFolderError {
        path: dir.join(SEGMENTS_FILE),
        kind: MapFolderErrorKind::Segments(Box::new(e)),
    }
}

/// Loads a map folder (the manifest, the cloud and the segment map).
pub fn load_map_folder(dir: &Path) -> Result<MapFolder, MapFolderError> {
    let path = dir.join(MANIFEST);
    let err = |kind| MapFolderError {
        path: path.clone(),
        kind,
    };
    let text = match std::fs::read(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(err(MapFolderErrorKind::NotAMapFolder))
        }
        Err(e) => return Err(io_error(&path, &e)),
    };
    let v: Value = serde_json::from_slice(&text)
        .map_err(|e| err(MapFolderErrorKind::NotAManifest(format!("not JSON: {e}"))))?;
    if v.get("format").and_then(Value::as_str) != Some(FORMAT) {
        return Err(err(MapFolderErrorKind::NotAManifest(format!(
            "\"format\" is not \"{FORMAT}\""
        ))));
    }
    let found = v.get("version").and_then(Value::as_u64);
    if found != Some(VERSION) {
        return Err(err(MapFolderErrorKind::Version {
            found,
            supported: VERSION,
        }));
    }
    let field = |field, reason| err(MapFolderErrorKind::Field { field, reason });
    let cloud = v.get("cloud").ok_or_else(|| field("cloud", "missing"))?;
    if cloud.get("file").and_then(Value::as_str) != Some(CLOUD_FILE) {
        return Err(field("cloud.file", "must be \"map_cloud.bin\""));
    }
    let points = cloud
        .get("points")
        .and_then(Value::as_u64)
        .ok_or_else(|| field("cloud.points", "missing or not an integer"))?;
    let cell = cloud
        .get("cell_m")
        .and_then(Value::as_f64)
        .filter(|c| c.is_finite() && *c > 0.0)
        .ok_or_else(|| field("cloud.cell_m", "missing or not a positive number"))?;
    if v.get("segments").and_then(Value::as_str) != Some(SEGMENTS_FILE) {
        return Err(field("segments", "must be \"map.json\""));
    }
    let cloud_path = dir.join(CLOUD_FILE);
    let bytes = std::fs::read(&cloud_path).map_err(|e| io_error(&cloud_path, &e))?;
    let cloud = parse_cloud(&bytes).map_err(|m| MapFolderError {
        path: cloud_path.clone(),
        kind: MapFolderErrorKind::Cloud(m),
    })?;
    if cloud.len() as u64 != points {
        return Err(field("cloud.points", "differs from the cloud file's count"));
    }
    let segments =
        segmap::load_segment_map(&dir.join(SEGMENTS_FILE)).map_err(|e| segments_error(dir, e))?;
    Ok(MapFolder {
        cloud,
        cloud_cell_m: cell,
        segments,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use fsg_core::{Pose2, Segment};
    use nalgebra::Matrix2;

    fn folder() -> MapFolder {
        let s = Segment {
            location: Pose2::new(1.0 / 3.0, -2.5, 0.7),
            covariance: Matrix2::new(1e-4, 2e-6, 2e-6, 3e-5),
            s_min: -0.4,
            s_max: 1.1,
            points: 42,
            first_beam: 0,
            last_beam: 0,
        };
        MapFolder {
            cloud: (0..500)
                .map(|k| Vector2::new(k as f64 * 0.0371 - 3.0, (k as f64).sin() * 1e-3 + 0.1))
                .collect(),
            cloud_cell_m: 0.025,
            segments: SegmentMap {
                frame: "map".into(),
                segments: vec![s],
            },
        }
    }

    fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
        [MANIFEST, CLOUD_FILE, SEGMENTS_FILE]
            .iter()
            .map(|f| (f.to_string(), std::fs::read(dir.join(f)).unwrap()))
            .collect()
    }

    #[test]
    fn save_load_save_gives_the_same_bytes() {
        let t = tempfile::tempdir().unwrap();
        let (a, b) = (t.path().join("a"), t.path().join("b"));
        let m = folder();
        save_map_folder(&a, &m).unwrap();
        let back = load_map_folder(&a).unwrap();
        assert_eq!(back.cloud, m.cloud, "the cloud bit for bit");
        save_map_folder(&b, &back).unwrap();
        assert_eq!(files(&a), files(&b));
        assert_eq!(load_map_folder(&b).unwrap(), back);
    }

    #[test]
    fn other_versions_and_damaged_files_are_refused() {
        let t = tempfile::tempdir().unwrap();
        let d = t.path();
        assert_eq!(
            load_map_folder(d).unwrap_err().kind,
            MapFolderErrorKind::NotAMapFolder
        );
        save_map_folder(d, &folder()).unwrap();
        let manifest = std::fs::read_to_string(d.join(MANIFEST)).unwrap();
        for (old, new, want) in [
            ("\"version\": 1", "\"version\": 0", Some(0)),
            ("\"version\": 1", "\"version\": 2", Some(2)),
            ("\"version\": 1", "\"version\": \"1\"", None),
        ] {
            std::fs::write(d.join(MANIFEST), manifest.replace(old, new)).unwrap();
            let e = load_map_folder(d).unwrap_err();
            assert_eq!(
                e.kind,
                MapFolderErrorKind::Version {
                    found: want,
                    supported: VERSION
                }
            );
            assert!(e.to_string().contains("version"), "{e}");
        }
        std::fs::write(d.join(MANIFEST), "{ not json").unwrap();
        assert!(matches!(
            load_map_folder(d).unwrap_err().kind,
            MapFolderErrorKind::NotAManifest(_)
        ));
        std::fs::write(d.join(MANIFEST), &manifest).unwrap();
        let good = std::fs::read(d.join(CLOUD_FILE)).unwrap();
        // Every cut of the cloud file, a padded one and a NaN: errors, never a panic.
        for n in [0, 7, 8, 23, 24, 25, good.len() - 1] {
            std::fs::write(d.join(CLOUD_FILE), &good[..n]).unwrap();
            assert!(matches!(
                load_map_folder(d).unwrap_err().kind,
                MapFolderErrorKind::Cloud(_)
            ));
        }
        let mut padded = good.clone();
        padded.push(0);
        assert!(parse_cloud(&padded).is_err());
        let mut nan = good.clone();
        nan[24..32].copy_from_slice(&f64::NAN.to_le_bytes());
        assert_eq!(parse_cloud(&nan).unwrap_err(), "a point is not finite");
        let mut huge = good.clone();
        huge[16..24].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(parse_cloud(&huge).is_err());
        let mut v2 = good.clone();
        v2[8] = 2;
        assert!(parse_cloud(&v2).is_err());
        // A count in the manifest that the file does not have.
        std::fs::write(d.join(CLOUD_FILE), cloud_bytes(&folder().cloud[..10])).unwrap();
        assert!(matches!(
            load_map_folder(d).unwrap_err().kind,
            MapFolderErrorKind::Field {
                field: "cloud.points",
                ..
            }
        ));
    }
}
