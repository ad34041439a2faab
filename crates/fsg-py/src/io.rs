//! Readers and writers (`fsg_io`): logs (CARMEN, MCAP) as numpy records, the relations metric,
//! TUM trajectories.

use std::path::PathBuf;
use std::sync::Mutex;

use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use fsg_core::Pose2;
use fsg_io::input::InputReport;
use fsg_io::prepare::{FedScan, LogScans, PrepareOptions, PreparedLog, ReadOptions};
use fsg_io::record::{LogReader, LogRecord, OdomRecord, ScanRecord, StampedPose};
use fsg_io::relations::{evaluate, read_relations, RelationsConfig, Stats};
use fsg_io::replay::FedStamps;
use fsg_io::LogError;

use crate::config::PyPipelineConfig;
use crate::convert::pose_array;
use crate::errors::{config_err, input_err};

/// One laser scan of a log.
#[pyclass(name = "ScanRecord", module = "fsgslam._native", frozen)]
pub struct PyScanRecord {
    inner: ScanRecord,
    fed_stamp: f64,
}

#[pymethods]
impl PyScanRecord {
    /// Time stamp (s), as logged.
    #[getter]
    fn stamp(&self) -> f64 {
        self.inner.stamp
    }
    /// The time to give `Pipeline.step` (s): `stamp`, held at the latest stamp of the log so
    /// far when it goes back (some logs, Intel's among them, have such stamps; the pipeline
    /// refuses time that decreases), as `fsg-cli replay` feeds it (`fsg_io::replay::FedStamps`;
    /// with `read_scans` and `prepare_log`, `fsg_io::prepare::LogScans`).
    #[getter]
    fn fed_stamp(&self) -> f64 {
        self.fed_stamp
    }
    /// Ranges (m), float32, shape (N,).
    #[getter]
    fn ranges<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.inner.ranges)
    }
    /// Intensities (sensor units), float32, shape (N,) or (0,).
    #[getter]
    fn intensities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.inner.intensities)
    }
    /// Bearing of the first beam (rad).
    #[getter]
    fn angle_min(&self) -> f64 {
        self.inner.angle_min
    }
    /// Bearing step (rad).
    #[getter]
    fn angle_increment(&self) -> f64 {
        self.inner.angle_increment
    }
    /// Shortest valid range (m).
    #[getter]
    fn range_min(&self) -> f64 {
        self.inner.range_min
    }
    /// Longest valid range (m).
    #[getter]
    fn range_max(&self) -> f64 {
        self.inner.range_max
    }
    /// Scanner pose in the robot frame `[x, y, phi]` (m, m, rad).
    #[getter]
    fn laser_offset<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        pose_array(py, &self.inner.laser_offset)
    }
    /// Cumulative wheel-odometry pose at the scan `[x, y, phi]` (m, m, rad), or None.
    #[getter]
    fn odometry<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.odom.map(|p| pose_array(py, &p))
    }
    /// Pose the logger recorded (e.g. a CARMEN robot_laser pose) (m, m, rad), or None.
    #[getter]
    fn logged_pose<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.logged_pose.map(|p| pose_array(py, &p))
    }
    fn __repr__(&self) -> String {
        format!(
            "ScanRecord(stamp={}, beams={})",
            self.inner.stamp,
            self.inner.ranges.len()
        )
    }
}

/// One odometry record of a log.
#[pyclass(name = "OdomRecord", module = "fsgslam._native", frozen)]
pub struct PyOdomRecord {
    inner: OdomRecord,
}

#[pymethods]
impl PyOdomRecord {
    /// Time stamp (s).
    #[getter]
    fn stamp(&self) -> f64 {
        self.inner.stamp
    }
    /// Cumulative odometry pose `[x, y, phi]` (m, m, rad).
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        pose_array(py, &self.inner.pose)
    }
    /// Translational velocity (m/s), or None.
    #[getter]
    fn tv(&self) -> Option<f64> {
        self.inner.tv
    }
    /// Rotational velocity (rad/s), or None.
    #[getter]
    fn rv(&self) -> Option<f64> {
        self.inner.rv
    }
    fn __repr__(&self) -> String {
        format!("OdomRecord(stamp={})", self.inner.stamp)
    }
}

/// An iterator over the records of a log: ScanRecord and OdomRecord, in file order.
#[pyclass(name = "LogReader", module = "fsgslam._native")]
pub struct PyLogReader {
    reader: Mutex<Box<dyn LogReader + Send>>,
    fed: FedStamps,
    skip_errors: bool,
    skipped: u64,
}

#[pymethods]
impl PyLogReader {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<PyObject>> {
        loop {
            let reader = self
                .reader
                .get_mut()
                .map_err(|_| input_err("reader poisoned"))?;
            let rec = py.allow_threads(|| reader.next_record());
            match rec {
                None => return Ok(None),
                Some(Ok(LogRecord::Scan(s))) => {
                    let fed_stamp = self.fed.feed(s.stamp);
                    let record = PyScanRecord {
                        inner: s,
                        fed_stamp,
                    };
                    return Ok(Some(Py::new(py, record)?.into_any()));
                }
                Some(Ok(LogRecord::Odometry(o))) => {
                    return Ok(Some(Py::new(py, PyOdomRecord { inner: o })?.into_any()))
                }
                Some(Err(e)) if self.skip_errors => {
                    let _ = e;
                    self.skipped += 1;
                }
                Some(Err(e)) => return Err(input_err(e)),
            }
        }
    }

    /// Records refused so far (with `skip_errors=True`) (count).
    #[getter]
    fn skipped(&self) -> u64 {
        self.skipped
    }

    /// The reader's counts so far: scans, odometry, errors, and skipped records by kind.
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self
            .reader
            .lock()
            .map_err(|_| input_err("reader poisoned"))?
            .summary();
        let d = PyDict::new(py);
        d.set_item("scans", s.scans)?;
        d.set_item("odometry", s.odometry)?;
        d.set_item("errors", s.errors)?;
        d.set_item("skipped", s.skipped.into_iter().collect::<Vec<_>>())?;
        d.set_item("notes", s.notes)?;
        Ok(d)
    }
}

/// Opens a log (CARMEN .clf/.clf.bz2/.clf.gz, or MCAP) and iterates its scan and odometry
/// records. Bad records are skipped (counted in `skipped`) unless `skip_errors=False`, which
/// raises InputError at the first. A file that cannot be opened raises InputError.
#[pyfunction]
#[pyo3(signature = (path, skip_errors = true))]
pub(crate) fn read_log(path: PathBuf, skip_errors: bool) -> PyResult<PyLogReader> {
    if !path.exists() {
        return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
            "{}: no such file",
            path.display()
        )));
    }
    let reader = fsg_io::open_log(&path, &fsg_io::OpenOptions::default()).map_err(input_err)?;
    Ok(PyLogReader {
        reader: Mutex::new(reader),
        fed: FedStamps::new(),
        skip_errors,
        skipped: 0,
    })
}

/// The counts of an input report by kind, as in `summary.json`'s `input_report`.
fn report_dict<'py>(py: Python<'py>, r: &InputReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, n) in r.counts() {
        d.set_item(k, n)?;
    }
    d.set_item("total", r.total())?;
    Ok(d)
}

/// The next scan of `scans`, read without the GIL; with `skip_errors`, records that fail are
/// counted in `skipped` and passed over, else the first one raises InputError.
fn next_scan(
    py: Python<'_>,
    scans: &mut Mutex<impl Iterator<Item = Result<FedScan, LogError>> + Send>,
    skip_errors: bool,
    skipped: &mut u64,
) -> PyResult<Option<PyScanRecord>> {
    let scans = scans.get_mut().map_err(|_| input_err("reader poisoned"))?;
    loop {
        match py.allow_threads(|| scans.next()) {
            None => return Ok(None),
            Some(Ok(s)) => {
                return Ok(Some(PyScanRecord {
                    inner: s.scan,
                    fed_stamp: s.fed_stamp,
                }))
            }
            Some(Err(_)) if skip_errors => *skipped += 1,
            Some(Err(e)) => return Err(input_err(e)),
        }
    }
}

/// Checks that `path` exists (a FileNotFoundError otherwise).
fn existing(path: &std::path::Path) -> PyResult<()> {
    if path.exists() {
        return Ok(());
    }
    Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
        "{}: no such file",
        path.display()
    )))
}

/// An iterator over the scans of a log with their odometry: a scan's own (CARMEN), else the
/// odometry records interpolated at its stamp (ROS MCAP: nav_msgs/Odometry or /tf, and CARMEN
/// logs whose scans carry a held copy of the latest ODOM line: `fsg_io::retime`), and the time
/// to feed it at (`fed_stamp`), by the reader chain of `fsg-cli replay`
/// (`fsg_io::prepare::LogScans`).
#[pyclass(name = "ScanReader", module = "fsgslam._native")]
pub struct PyScanReader {
    reader: Mutex<LogScans>,
    skip_errors: bool,
    skipped: u64,
}

#[pymethods]
impl PyScanReader {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<PyScanRecord>> {
        next_scan(py, &mut self.reader, self.skip_errors, &mut self.skipped)
    }

    /// Records refused so far (with `skip_errors=True`) (count).
    #[getter]
    fn skipped(&self) -> u64 {
        self.skipped
    }

    /// What the input dropped or repaired so far, by kind (counts): 'bad_lines',
    /// 'bad_values', 'stamps_back', 'stamps_repeated', 'telegrams_lost', 'read_errors',
    /// 'total', as `fsg-cli replay` reports them in summary.json.
    fn input_report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = self
            .reader
            .lock()
            .map_err(|_| input_err("reader poisoned"))?;
        report_dict(py, r.report())
    }
}

/// Opens a log like `read_log` and iterates its scans only, each with its odometry (its own,
/// or the log's odometry records interpolated at its stamp, also in place of its own when that
/// is a held copy of the last record and the stamps are acquisition times; None where there is
/// none within 0.5 s) and `fed_stamp`, the time `Pipeline.step` takes. Bad records are skipped
/// (counted) unless `skip_errors=False`.
#[pyfunction]
#[pyo3(signature = (path, skip_errors = true))]
pub(crate) fn read_scans(path: PathBuf, skip_errors: bool) -> PyResult<PyScanReader> {
    existing(&path)?;
    let reader = LogScans::open(&path, &ReadOptions::default()).map_err(input_err)?;
    Ok(PyScanReader {
        reader: Mutex::new(reader),
        skip_errors,
        skipped: 0,
    })
}

/// A log made ready for `Pipeline.step` as `fsg-cli replay` makes it (`fsg_io::prepare`).
/// `config` is the system's configuration with the grid's evidence scaled to the log's scan
/// rate (first 50 scans), the range mode inferred from the first scans' ranges unless given
/// (`inference`), σ_r scaled to the range noise the first scans' matches show, and the first
/// scan's laser offset as the mount; iterating gives every scan (`ScanRecord`) with its
/// odometry (None when lidar-only), the no-return readings marked and `fed_stamp`, a time that
/// never goes back. Read once, as a stream.
#[pyclass(name = "PreparedLog", module = "fsgslam._native")]
pub struct PyPreparedLog {
    log: Mutex<PreparedLog>,
    path: String,
    config: Py<PyPipelineConfig>,
    started: bool,
    skip_errors: bool,
    skipped: u64,
}

#[pymethods]
impl PyPreparedLog {
    fn __iter__(mut slf: PyRefMut<'_, Self>) -> PyResult<PyRefMut<'_, Self>> {
        if slf.started {
            return Err(pyo3::exceptions::PyRuntimeError::new_err(format!(
                "{}: a prepared log is read once; prepare it again",
                slf.path
            )));
        }
        slf.started = true;
        Ok(slf)
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<PyScanRecord>> {
        self.started = true;
        next_scan(py, &mut self.log, self.skip_errors, &mut self.skipped)
    }

    /// The log's path.
    #[getter]
    fn path(&self) -> &str {
        &self.path
    }

    /// The configuration to build the pipeline with (one object: changes to it stay).
    #[getter]
    fn config(&self, py: Python<'_>) -> Py<PyPipelineConfig> {
        self.config.clone_ref(py)
    }

    /// What the range-mode inference found in the first scans.
    #[getter]
    fn inference(&self) -> PyResult<PyRangeModeInference> {
        let log = self.log.lock().map_err(|_| input_err("reader poisoned"))?;
        Ok(PyRangeModeInference {
            inner: log.preparation().range_mode.clone(),
        })
    }

    /// The log's scan rate (Hz; NaN when it cannot be told) the grid's evidence was scaled to.
    #[getter]
    fn scan_rate_hz(&self) -> PyResult<f64> {
        let log = self.log.lock().map_err(|_| input_err("reader poisoned"))?;
        Ok(log.preparation().scan_rate_hz)
    }

    /// Records refused so far (with `skip_errors=True`) (count).
    #[getter]
    fn skipped(&self) -> u64 {
        self.skipped
    }

    /// What the input dropped or repaired so far, by kind (counts), as `ScanReader.input_report`.
    fn input_report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let log = self.log.lock().map_err(|_| input_err("reader poisoned"))?;
        report_dict(py, log.scans().report())
    }
}

/// The log at `path` made ready for `Pipeline.step` as `fsg-cli replay` makes it
/// (`PreparedLog`): `mode` names the system (None: the default, 'hierarchical'; 'paper' or
/// 'baseline'), `range_mode` overrides the inferred one, `feature_every` is the feature
/// schedule (scans). Bad records are skipped (counted) unless `skip_errors=False`. A log
/// without a scan raises InputError.
#[pyfunction]
#[pyo3(signature = (path, mode = None, lidar_only = false, range_mode = None, feature_every = 10, skip_errors = true))]
pub(crate) fn prepare_log(
    py: Python<'_>,
    path: PathBuf,
    mode: Option<&str>,
    lidar_only: bool,
    range_mode: Option<&str>,
    feature_every: u32,
    skip_errors: bool,
) -> PyResult<PyPreparedLog> {
    let system = mode
        .map(crate::config::parse_system)
        .transpose()?
        .unwrap_or_default();
    if lidar_only && system.needs_odometry() {
        return Err(PyValueError::new_err(format!(
            "the {system} needs wheel odometry: lidar_only goes with mode='{}' or '{}'",
            fsg_core::System::Hierarchical,
            fsg_core::System::Paper
        )));
    }
    existing(&path)?;
    let mut config = fsg_core::PipelineConfig::for_system(system);
    if let Some(m) = range_mode {
        config.sensor.range_mode = crate::sensor::parse_range_mode(m)?;
    }
    config.schedule = fsg_core::pipeline::FeatureSchedule::EveryScans(feature_every);
    let options = PrepareOptions {
        infer_range_mode: range_mode.is_none(),
        lidar_only,
        ..PrepareOptions::inferred()
    };
    let log = py
        .allow_threads(|| PreparedLog::open(&path, config, &options))
        .map_err(input_err)?;
    if !log.has_scans() {
        return Err(input_err(format!(
            "{}: no laser scan in the log",
            path.display()
        )));
    }
    let config = Py::new(py, PyPipelineConfig::from_rust(py, log.config())?)?;
    Ok(PyPreparedLog {
        log: Mutex::new(log),
        path: path.display().to_string(),
        config,
        started: false,
        skip_errors,
        skipped: 0,
    })
}

/// Stamps (N,) (s) and poses (N, 3) (m, m, rad) as a trajectory.
fn trajectory(stamps: &Bound<'_, PyAny>, poses: &Bound<'_, PyAny>) -> PyResult<Vec<StampedPose>> {
    let bad = |what: &str| PyValueError::new_err(what.to_string());
    let t: PyReadonlyArray1<'_, f64> = stamps
        .extract()
        .map_err(|_| bad("stamps must be a 1-D float64 array (s)"))?;
    let p: PyReadonlyArray2<'_, f64> = poses
        .extract()
        .map_err(|_| bad("poses must be an (N, 3) float64 array (x m, y m, phi rad)"))?;
    let (t, p) = (t.as_array(), p.as_array());
    if p.ncols() != 3 || p.nrows() != t.len() {
        return Err(PyValueError::new_err(format!(
            "poses must have shape ({}, 3) to match stamps, not {:?}",
            t.len(),
            p.shape()
        )));
    }
    Ok((0..t.len())
        .map(|i| StampedPose::new(t[i], Pose2::new(p[[i, 0]], p[[i, 1]], p[[i, 2]])))
        .collect())
}

fn stats<'py>(py: Python<'py>, s: &Stats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("count", s.count)?;
    d.set_item("mean", s.mean)?;
    d.set_item("std", s.std)?;
    d.set_item("max", s.max)?;
    Ok(d)
}

/// The relations metric (Kümmerle et al. 2009) of a trajectory: stamps (N,) (s) and poses
/// (N, 3) against a relations file. Returns a dict: 'relations', 'unmatched' (counts),
/// 'translation_m' and 'rotation_deg' ({'count', 'mean', 'std', 'max'}), 'within_10s' (the
/// same figures over the relations with |t2 − t1| ≤ 10 s: 'relations', 'translation_m',
/// 'rotation_deg'), and the per-relation errors 'errors_translation_m', 'errors_rotation_deg'
/// (arrays).
#[pyfunction]
#[pyo3(signature = (relations_path, stamps, poses, tolerance_s = 1e-3))]
pub(crate) fn relations_error<'py>(
    py: Python<'py>,
    relations_path: PathBuf,
    stamps: &Bound<'py, PyAny>,
    poses: &Bound<'py, PyAny>,
    tolerance_s: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let traj = trajectory(stamps, poses)?;
    if !relations_path.exists() {
        return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
            "{}: no such file",
            relations_path.display()
        )));
    }
    let rel = read_relations(&relations_path).map_err(input_err)?;
    let config = RelationsConfig { tolerance_s };
    let r = py
        .allow_threads(|| evaluate(&rel, &traj, &config))
        .map_err(config_err)?;
    let d = PyDict::new(py);
    d.set_item("relations", r.errors.len())?;
    d.set_item("unmatched", r.unmatched.len())?;
    d.set_item("translation_m", stats(py, &r.translation_m)?)?;
    d.set_item("rotation_deg", stats(py, &r.rotation_deg)?)?;
    let short = PyDict::new(py);
    short.set_item("relations", r.short_translation_m.count)?;
    short.set_item("translation_m", stats(py, &r.short_translation_m)?)?;
    short.set_item("rotation_deg", stats(py, &r.short_rotation_deg)?)?;
    d.set_item("within_10s", short)?;
    let tr: Vec<f64> = r.errors.iter().map(|e| e.translation_m).collect();
    let ro: Vec<f64> = r.errors.iter().map(|e| e.rotation_deg).collect();
    d.set_item("errors_translation_m", PyArray1::from_vec(py, tr))?;
    d.set_item("errors_rotation_deg", PyArray1::from_vec(py, ro))?;
    Ok(d)
}

/// Writes a trajectory, stamps (N,) (s) and poses (N, 3) (m, m, rad), as a TUM file.
#[pyfunction]
pub(crate) fn write_tum(
    path: PathBuf,
    stamps: &Bound<'_, PyAny>,
    poses: &Bound<'_, PyAny>,
) -> PyResult<()> {
    let traj = trajectory(stamps, poses)?;
    let f = std::fs::File::create(&path)?;
    fsg_io::tum::write_tum(std::io::BufWriter::new(f), &traj).map_err(input_err)?;
    Ok(())
}

/// Stamps (N,) (s) and poses (N, 3) (m, m, rad).
type TrajectoryArrays<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, numpy::PyArray2<f64>>);

/// Reads a TUM trajectory: stamps (N,) (s) and poses (N, 3) (m, m, rad).
#[pyfunction]
pub(crate) fn read_tum<'py>(py: Python<'py>, path: PathBuf) -> PyResult<TrajectoryArrays<'py>> {
    let f = std::fs::File::open(&path)?;
    let traj = fsg_io::tum::read_tum(std::io::BufReader::new(f))
        .map_err(|e| input_err(e.in_file(&path)))?;
    let t: Vec<f64> = traj.iter().map(|s| s.stamp).collect();
    let p = numpy::ndarray::Array2::from_shape_fn((traj.len(), 3), |(i, j)| {
        let q = traj[i].pose;
        [q.x, q.y, q.phi][j]
    });
    Ok((
        PyArray1::from_vec(py, t),
        numpy::IntoPyArray::into_pyarray(p, py),
    ))
}

/// Writes scan records (as `read_log` gives them) to a ros2-profile MCAP file as
/// sensor_msgs/LaserScan messages on `topic`, in frame `frame_id` (zstd-compressed chunks).
#[pyfunction]
#[pyo3(signature = (path, scans, topic = "/scan", frame_id = "laser"))]
pub(crate) fn write_mcap_scans(
    py: Python<'_>,
    path: PathBuf,
    scans: Vec<PyRef<'_, PyScanRecord>>,
    topic: &str,
    frame_id: &str,
) -> PyResult<()> {
    use fsg_io::mcap::{msgs::LaserScan, McapWriter, WriterOptions};
    let msgs: Vec<LaserScan> = scans
        .iter()
        .map(|s| LaserScan::from_record(&s.inner, frame_id))
        .collect();
    py.allow_threads(|| {
        let mut w = McapWriter::create(&path, &WriterOptions::default())?;
        for m in &msgs {
            w.write_scan(topic, m)?;
        }
        w.finish()
    })
    .map_err(input_err)
}

/// Median scan rate (Hz) of a sequence of stamps (s); NaN when it cannot be told: the rate
/// `fsg-cli replay` scales the grid's evidence to (`fsg_io::replay::scan_rate_hz`).
#[pyfunction]
pub fn scan_rate_hz(stamps: PyReadonlyArray1<'_, f64>) -> f64 {
    fsg_io::replay::scan_rate_hz(stamps.as_array().iter().copied())
}

/// What the range-mode inference found in the first scans of a log (`fsg_io::rangemode`, as
/// `fsg-cli replay` infers it).
#[pyclass(name = "RangeModeInference", module = "fsgslam._native", frozen)]
pub struct PyRangeModeInference {
    inner: fsg_io::rangemode::RangeModeInference,
}

#[pymethods]
impl PyRangeModeInference {
    /// The range mode the log was most likely recorded in ('8m', '16m', '32m', '80m').
    #[getter]
    fn mode(&self) -> &'static str {
        crate::sensor::range_mode_name(self.inner.mode)
    }
    /// The smallest no-return reading (m), or None when no value was singled out.
    #[getter]
    fn no_return_m(&self) -> Option<f64> {
        self.inner.no_return.map(|n| n.threshold_decimal_m())
    }
    /// How the mode was found: 'error_code', 'writer_cap' or 'range_limit'.
    #[getter]
    fn basis(&self) -> &'static str {
        self.inner.basis.name()
    }
    /// The reasoning in one sentence.
    #[getter]
    fn reason(&self) -> &str {
        &self.inner.reason
    }
    /// Scans the inference looked at.
    #[getter]
    fn probe_scans(&self) -> usize {
        self.inner.probe_scans
    }
    /// A copy of `ranges` (m, float32) with the no-return readings that `range_mode` would
    /// take as ranges replaced by +inf; `range_mode` defaults to the inferred mode.
    #[pyo3(signature = (ranges, range_mode = None))]
    fn apply<'py>(
        &self,
        py: Python<'py>,
        ranges: PyReadonlyArray1<'_, f32>,
        range_mode: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let mode = match range_mode {
            Some(m) => crate::sensor::parse_range_mode(m)?,
            None => self.inner.mode,
        };
        let mut r = ranges.as_array().to_vec();
        if let Some(nr) = self.inner.no_return {
            nr.apply(&mut r, mode);
        }
        Ok(PyArray1::from_vec(py, r))
    }
    fn __repr__(&self) -> String {
        format!(
            "RangeModeInference(mode={:?}, no_return_m={}, basis={:?})",
            self.mode(),
            self.no_return_m()
                .map_or_else(|| "None".to_string(), |v| v.to_string()),
            self.basis()
        )
    }
}

/// Infers the range mode and the no-return value of a log from its first scans (pass the first
/// `RANGE_PROBE_SCANS`): the rule of `fsg-cli replay` (`fsg_io::rangemode::infer`).
#[pyfunction]
pub(crate) fn infer_range_mode(scans: Vec<PyRef<'_, PyScanRecord>>) -> PyRangeModeInference {
    PyRangeModeInference {
        inner: fsg_io::rangemode::infer(scans.iter().map(|s| &s.inner)),
    }
}

/// The range-noise scale of a log measured on its first scans (pass the first
/// `NOISE_PROBE_SCANS`), for `config.sensor.sigma_r_scale`: the rule of `fsg-cli replay`
/// (`fsg_io::noise::infer`). `config` is the run's configuration (its sensor with the range
/// mode the run uses, and its matcher), `range_mode` the log's inference (its no-return value
/// is never a range), `lidar_only` true to leave the scans' odometry out of the guesses.
#[pyfunction]
#[pyo3(signature = (scans, config, range_mode = None, lidar_only = false))]
pub(crate) fn measure_range_noise(
    py: Python<'_>,
    scans: Vec<PyRef<'_, PyScanRecord>>,
    config: &crate::config::PyPipelineConfig,
    range_mode: Option<PyRef<'_, PyRangeModeInference>>,
    lidar_only: bool,
) -> PyResult<f64> {
    let c = config.to_rust(py)?;
    Ok(fsg_io::noise::infer(
        scans.iter().map(|s| &s.inner),
        &c.sensor,
        &c.wlsm,
        range_mode.and_then(|r| r.inner.no_return),
        !lidar_only,
    )
    .scale)
}
