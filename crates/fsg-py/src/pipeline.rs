//! The SLAM pipeline (`fsg_core::pipeline`): one `step` per scan.

use numpy::{PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use fsg_core::global::graph::EdgeKind;
use fsg_core::global::hierarchy::CloseReport;
use fsg_core::map_consistency::{ConsistencyConfig, MapRecorder, OccupancyConfig};
use fsg_core::odometry::altodom::IncrementSource;
use fsg_core::pipeline::{EkfStep, Pipeline, PipelineConfig, ScanEstimate, StepOutput};
use fsg_core::{Pose2, Segment};

use crate::config::{parse_system, PyPipelineConfig};
use crate::convert::{
    describe, mat3_array, pose_arg, pose_array, segment_arrays, slice_or_copy, words_arg, Ranges,
    SegmentArrays,
};
use crate::errors::{config_err, input_err_with_causes};
use crate::grid::PyFuzzyGrid;

/// The estimate of the robot at one scan.
#[pyclass(name = "Estimate", module = "fsgslam._native", frozen)]
pub struct PyEstimate {
    pub(crate) inner: ScanEstimate,
}

#[pymethods]
impl PyEstimate {
    /// Index of the scan in the input, from 0.
    #[getter]
    fn index(&self) -> u64 {
        self.inner.index
    }
    /// Time stamp of the scan (s).
    #[getter]
    fn stamp(&self) -> f64 {
        self.inner.stamp
    }
    /// True for a feature scan (an EKF step).
    #[getter]
    fn feature(&self) -> bool {
        self.inner.feature
    }
    /// Robot pose `[x, y, phi]` in the frame of the first pose (m, m, rad), shape (3,).
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        pose_array(py, &self.inner.pose)
    }
    /// Additive covariance of the pose (m², m·rad, rad²), shape (3, 3). With local maps
    /// (hierarchical SLAM) it is the uncertainty relative to the local map's base.
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        mat3_array(py, &self.inner.covariance)
    }
    /// Index of the local map the scan belongs to (0 with the paper's single map).
    #[getter]
    fn local_map(&self) -> u32 {
        self.inner.local_map
    }
    /// The pose `[x, y, phi]` in its local map's base frame (m, m, rad), shape (3,); equal to
    /// `pose` with one map. `Pipeline.smoothed_pose` puts it on the base's final estimate.
    #[getter]
    fn local_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        pose_array(py, &self.inner.local_pose)
    }
    fn __repr__(&self) -> String {
        let p = self.inner.pose;
        format!(
            "Estimate(index={}, stamp={}, feature={}, pose=[{}, {}, {}], local_map={})",
            self.inner.index,
            self.inner.stamp,
            if self.inner.feature { "True" } else { "False" },
            p.x,
            p.y,
            p.phi,
            self.inner.local_map
        )
    }
}

/// What the EKF step of a feature scan did.
#[pyclass(name = "EkfStep", module = "fsgslam._native", frozen)]
pub struct PyEkfStep {
    inner: EkfStep,
}

#[pymethods]
impl PyEkfStep {
    /// Index of the feature scan.
    #[getter]
    fn index(&self) -> u64 {
        self.inner.index
    }
    /// Time stamp of the feature scan (s).
    #[getter]
    fn stamp(&self) -> f64 {
        self.inner.stamp
    }
    /// Wall-clock time of prediction, association and update (s).
    #[getter]
    fn estimation_time_s(&self) -> f64 {
        self.inner.estimation_time_s
    }
    /// Increments of the interval from WLSM (count).
    #[getter]
    fn wlsm_increments(&self) -> u32 {
        self.inner.wlsm_increments
    }
    /// Increments of the interval from wheel odometry or the prior (count).
    #[getter]
    fn fallback_increments(&self) -> u32 {
        self.inner.fallback_increments
    }
    /// Extraction statistics (counts): valid, kept, groups, segments, lost.
    #[getter]
    fn extraction<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let e = &self.inner.extraction;
        let d = PyDict::new(py);
        d.set_item("valid", e.valid)?;
        d.set_item("kept", e.kept)?;
        d.set_item("groups", e.groups)?;
        d.set_item("segments", e.segments)?;
        d.set_item("lost", e.lost)?;
        Ok(d)
    }
    /// Data association and update: observations, matched, matching_ratio, ic_candidates,
    /// ambiguous, added, rejected_capacity, pruned, map_size (counts), nis (dimensionless),
    /// nis_dof, jcbb_nodes (counts), jcbb_budget_exhausted.
    #[getter]
    fn update<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let u = &self.inner.update;
        let d = PyDict::new(py);
        d.set_item("observations", u.observations)?;
        d.set_item("matched", u.matched)?;
        d.set_item("matching_ratio", u.matching_ratio)?;
        d.set_item("ic_candidates", u.ic_candidates)?;
        d.set_item("ambiguous", u.ambiguous)?;
        d.set_item("added", u.added)?;
        d.set_item("rejected_capacity", u.rejected_capacity)?;
        d.set_item("pruned", u.pruned)?;
        d.set_item("map_size", u.map_size)?;
        d.set_item("nis", u.nis)?;
        d.set_item("nis_dof", u.nis_dof)?;
        d.set_item("jcbb_nodes", u.jcbb_nodes)?;
        d.set_item("jcbb_budget_exhausted", u.jcbb_budget_exhausted)?;
        Ok(d)
    }
    /// True when the local map was closed after this step (hierarchical SLAM); the global
    /// level's report on it comes with `StepResult.closed_map`.
    #[getter]
    fn closed_map(&self) -> bool {
        self.inner.closed_map
    }
    fn __repr__(&self) -> String {
        format!(
            "EkfStep(index={}, observations={}, matched={}, map_size={})",
            self.inner.index,
            self.inner.update.observations,
            self.inner.update.matched,
            self.inner.update.map_size
        )
    }
}

/// The result of one step.
#[pyclass(name = "StepResult", module = "fsgslam._native", frozen)]
pub struct PyStepResult {
    /// Scans whose estimate became final with this step, in scan order (0, 1 or 2).
    #[pyo3(get)]
    estimates: Vec<Py<PyEstimate>>,
    /// The EKF step, when a feature scan was processed.
    #[pyo3(get)]
    ekf: Option<Py<PyEkfStep>>,
    /// Source of the increment that reached the current scan: 'wlsm', 'fused', 'wheel',
    /// 'prior' (paper mode) or None.
    #[pyo3(get)]
    increment_source: Option<&'static str>,
    report: Option<CloseReport>,
}

#[pymethods]
impl PyStepResult {
    /// The global level's work on a closed local map, taken at this step (hierarchical SLAM;
    /// at the closing, or `hierarchy.result_delay_s` later with the worker thread), else None:
    /// scan (index of the scan whose EKF step closed the map), new_map (index of the map
    /// started), candidates (older maps matched), loops_added, loops_rejected (loop edges
    /// switched off by the χ² gate, whole graph) (counts), best_score (dimensionless, 0
    /// without candidates) and optimization (None, or iterations (count), initial_cost and
    /// final_cost (dimensionless), converged), the keys of `fsg-cli`'s ekf_steps.json.
    #[getter]
    fn closed_map<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.report
            .as_ref()
            .map(|c| close_report(py, c))
            .transpose()
    }
    fn __len__(&self) -> usize {
        self.estimates.len()
    }
    fn __repr__(&self) -> String {
        format!(
            "StepResult(estimates={}, ekf={}, increment_source={:?})",
            self.estimates.len(),
            self.ekf.is_some(),
            self.increment_source
        )
    }
}

/// A [`CloseReport`] as a dict (the keys of `fsg-cli`'s ekf_steps.json).
fn close_report<'py>(py: Python<'py>, c: &CloseReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("scan", c.scan)?;
    d.set_item("new_map", c.map)?;
    d.set_item("candidates", c.candidates)?;
    d.set_item("loops_added", c.loops_added)?;
    d.set_item("loops_rejected", c.loops_rejected)?;
    d.set_item("best_score", c.best_score)?;
    let o = c
        .optimization
        .map(|o| -> PyResult<Bound<'py, PyDict>> {
            let od = PyDict::new(py);
            od.set_item("iterations", o.iterations)?;
            od.set_item("initial_cost", o.initial_cost)?;
            od.set_item("final_cost", o.final_cost)?;
            od.set_item("converged", o.converged)?;
            Ok(od)
        })
        .transpose()?;
    d.set_item("optimization", o)?;
    Ok(d)
}

fn source_name(s: IncrementSource) -> &'static str {
    match s {
        IncrementSource::Wlsm => "wlsm",
        IncrementSource::Fused => "fused",
        IncrementSource::Wheel => "wheel",
        IncrementSource::Prior => "prior",
    }
}

fn step_result(py: Python<'_>, out: StepOutput) -> PyResult<PyStepResult> {
    let estimates = out
        .finished()
        .map(|e| Py::new(py, PyEstimate { inner: *e }))
        .collect::<PyResult<Vec<_>>>()?;
    let ekf = out
        .ekf
        .map(|e| Py::new(py, PyEkfStep { inner: e }))
        .transpose()?;
    Ok(PyStepResult {
        estimates,
        ekf,
        increment_source: out.increment_source.map(source_name),
        report: out.closed_map,
    })
}

/// A (K, 3) array of poses (m, m, rad).
fn poses_array<'py>(py: Python<'py>, poses: &[Pose2]) -> Bound<'py, PyArray2<f64>> {
    let a = numpy::ndarray::Array2::from_shape_fn((poses.len(), 3), |(i, j)| {
        let p = poses[i];
        [p.x, p.y, p.phi][j]
    });
    numpy::IntoPyArray::into_pyarray(a, py)
}

/// A (K, 3) float64 array argument as poses (m, m, rad).
fn poses_arg(a: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Pose2>> {
    let bad = || {
        PyValueError::new_err(format!(
            "{name} must be a (K, 3) array of float64 (m, m, rad), got {}",
            describe(a)
        ))
    };
    let arr: numpy::PyReadonlyArray2<'_, f64> = a.extract().map_err(|_| bad())?;
    let arr = arr.as_array();
    if arr.ncols() != 3 {
        return Err(bad());
    }
    Ok(arr
        .rows()
        .into_iter()
        .map(|r| Pose2::new(r[0], r[1], r[2]))
        .collect())
}

/// The whole SLAM pipeline of the paper (one EKF map, or local maps under a pose graph), or the
/// baseline.
#[pyclass(name = "Pipeline", module = "fsgslam._native")]
pub struct PyPipeline {
    inner: Pipeline,
    /// What `occupancy_grid` needs of every scan.
    recorder: MapRecorder,
}

#[pymethods]
impl PyPipeline {
    /// A pipeline for `config`, else for the system `mode` names: 'hierarchical' (the default
    /// system, `DEFAULT_SYSTEM`, as in `fsg-cli`: local maps under a pose graph with loop
    /// closing), 'paper' (the paper's single EKF map) or 'baseline'. A `mode` that disagrees with the system of `config`
    /// (`PipelineConfig.system`) is a ValueError.
    #[new]
    #[pyo3(signature = (config = None, mode = None))]
    fn new(
        py: Python<'_>,
        config: Option<PyRef<'_, PyPipelineConfig>>,
        mode: Option<&str>,
    ) -> PyResult<Self> {
        let config = match (config, mode) {
            (Some(c), m) => {
                let c = c.to_rust(py)?;
                if let Some(m) = m.map(parse_system).transpose()? {
                    if m != c.system() {
                        return Err(PyValueError::new_err(format!(
                            "mode {:?} disagrees with the configuration's system {:?}: \
                             give one of them",
                            m.name(),
                            c.system().name()
                        )));
                    }
                }
                c
            }
            (None, m) => {
                PipelineConfig::for_system(m.map(parse_system).transpose()?.unwrap_or_default())
            }
        };
        // Building allocates the whole EKF covariance: no GIL needed.
        let inner = py
            .allow_threads(|| Pipeline::new(config))
            .map_err(config_err)?;
        Ok(PyPipeline {
            inner,
            recorder: MapRecorder::new(),
        })
    }

    /// One scan of ranges (m; 1-D float64 or float32; NaN, inf and the range mode's error
    /// codes are invalid beams) at bearings `angle_min + i·angle_increment` (rad), time stamp
    /// `stamp` (s), with the cumulative wheel-odometry pose `odometry` (x m, y m, phi rad) if
    /// any. Returns the estimates that became final; a refused scan raises InputError and the
    /// pipeline stays usable (the scan keeps its index).
    #[pyo3(signature = (ranges, angle_min, angle_increment, stamp, odometry = None))]
    fn step(
        &mut self,
        py: Python<'_>,
        ranges: &Bound<'_, PyAny>,
        angle_min: f64,
        angle_increment: f64,
        stamp: f64,
        odometry: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyStepResult> {
        let odometry = pose_arg(odometry, "odometry")?;
        let inner = &mut self.inner;
        let recorder = &mut self.recorder;
        let out = match Ranges::extract(ranges, "ranges")? {
            Ranges::F64(a) => {
                let r = slice_or_copy(&a);
                py.allow_threads(|| {
                    let out = inner.step_ranges(&r, angle_min, angle_increment, stamp, odometry);
                    if let Ok(o) = &out {
                        recorder.record(inner, o);
                    }
                    out
                })
            }
            Ranges::F32(a) => {
                let r = slice_or_copy(&a);
                py.allow_threads(|| {
                    let out = inner.step_ranges(&r, angle_min, angle_increment, stamp, odometry);
                    if let Ok(o) = &out {
                        recorder.record(inner, o);
                    }
                    out
                })
            }
        }
        .map_err(|e| input_err_with_causes(&e))?;
        step_result(py, out)
    }

    /// One scan of LMS 200 value words (1-D uint16) in the configured range mode and variant,
    /// time stamp `stamp` (s), cumulative odometry pose (x m, y m, phi rad) if any.
    #[pyo3(signature = (words, stamp, odometry = None))]
    fn step_words(
        &mut self,
        py: Python<'_>,
        words: &Bound<'_, PyAny>,
        stamp: f64,
        odometry: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyStepResult> {
        let odometry = pose_arg(odometry, "odometry")?;
        let w = words_arg(words)?;
        let w = slice_or_copy(&w);
        let inner = &mut self.inner;
        let recorder = &mut self.recorder;
        let out = py
            .allow_threads(|| {
                let out = inner.step_words(&w, stamp, odometry);
                if let Ok(o) = &out {
                    recorder.record(inner, o);
                }
                out
            })
            .map_err(|e| input_err_with_causes(&e))?;
        step_result(py, out)
    }

    /// Many scans in one call, without a Python round trip per scan: `scans` (M, N) of ranges
    /// (m, float64/float32, bearings from `angle_min` by `angle_increment` (rad)) or of LMS 200
    /// words (uint16), stamps (M,) (s), cumulative odometry (M, 3) (m, m, rad) or None.
    /// Refused scans are skipped (counted in the returned `skipped`). Returns
    /// `(indices (K,), stamps (K,), poses (K, 3), skipped)` of the estimates that became final;
    /// with `local=True` also `local_maps (K,)` and `local_poses (K, 3)` (m, m, rad), for
    /// `to_world` once the run is over (hierarchical SLAM).
    #[pyo3(signature = (scans, stamps, odometry = None, angle_min = 0.0, angle_increment = 0.0, *, local = false))]
    #[allow(clippy::too_many_arguments)]
    fn step_many<'py>(
        &mut self,
        py: Python<'py>,
        scans: &Bound<'py, PyAny>,
        stamps: PyReadonlyArray1<'py, f64>,
        odometry: Option<numpy::PyReadonlyArray2<'py, f64>>,
        angle_min: f64,
        angle_increment: f64,
        local: bool,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let stamps = stamps.as_array();
        let m = stamps.len();
        let odo = odometry.as_ref().map(|o| o.as_array());
        if let Some(o) = &odo {
            if o.shape() != [m, 3] {
                return Err(PyValueError::new_err(format!(
                    "odometry must have shape ({m}, 3), not {:?}",
                    o.shape()
                )));
            }
        }
        let pose_at = |i: usize| {
            odo.as_ref()
                .map(|o| fsg_core::Pose2::new(o[[i, 0]], o[[i, 1]], o[[i, 2]]))
        };
        let shape_err = |what: &str| {
            PyValueError::new_err(format!(
                "scans must be an ({m}, N) array of float64, float32 or uint16, got {what}"
            ))
        };
        let inner = &mut self.inner;
        let recorder = &mut self.recorder;
        let mut done: Vec<ScanEstimate> = Vec::with_capacity(m);
        let mut skipped = 0usize;
        let mut take = |p: &Pipeline, r: Result<StepOutput, _>| match r {
            Ok(out) => {
                recorder.record(p, &out);
                done.extend(out.finished().copied())
            }
            Err(_) => skipped += 1,
        };
        macro_rules! run {
            ($t:ty, $step:expr) => {{
                let a: numpy::PyReadonlyArray2<'py, $t> = scans.extract()?;
                let a = a.as_array();
                if a.nrows() != m {
                    return Err(shape_err(&describe(scans)));
                }
                py.allow_threads(|| {
                    let mut row = Vec::with_capacity(a.ncols());
                    for i in 0..m {
                        let r = a.row(i);
                        // C-contiguous rows are read in place.
                        let r = match r.as_slice() {
                            Some(r) => r,
                            None => {
                                row.clear();
                                row.extend(r.iter().copied());
                                &row[..]
                            }
                        };
                        #[allow(clippy::redundant_closure_call)]
                        let out = ($step)(&mut *inner, r, stamps[i], pose_at(i));
                        take(&*inner, out);
                    }
                })
            }};
        }
        if scans.extract::<numpy::PyReadonlyArray2<'py, f64>>().is_ok() {
            run!(f64, |p: &mut Pipeline, r: &[f64], t, o| p.step_ranges(
                r,
                angle_min,
                angle_increment,
                t,
                o
            ));
        } else if scans.extract::<numpy::PyReadonlyArray2<'py, f32>>().is_ok() {
            run!(f32, |p: &mut Pipeline, r: &[f32], t, o| p.step_ranges(
                r,
                angle_min,
                angle_increment,
                t,
                o
            ));
        } else if scans.extract::<numpy::PyReadonlyArray2<'py, u16>>().is_ok() {
            run!(u16, |p: &mut Pipeline, r: &[u16], t, o| p
                .step_words(r, t, o));
        } else {
            return Err(shape_err(&describe(scans)));
        }
        let idx: Vec<u64> = done.iter().map(|e| e.index).collect();
        let st: Vec<f64> = done.iter().map(|e| e.stamp).collect();
        let poses: Vec<Pose2> = done.iter().map(|e| e.pose).collect();
        let mut items: Vec<Bound<'py, PyAny>> = vec![
            PyArray1::from_vec(py, idx).into_any(),
            PyArray1::from_vec(py, st).into_any(),
            poses_array(py, &poses).into_any(),
            skipped.into_pyobject(py)?.into_any(),
        ];
        if local {
            let maps: Vec<u32> = done.iter().map(|e| e.local_map).collect();
            let locals: Vec<Pose2> = done.iter().map(|e| e.local_pose).collect();
            items.push(PyArray1::from_vec(py, maps).into_any());
            items.push(poses_array(py, &locals).into_any());
        }
        PyTuple::new(py, items)
    }

    /// The global occupancy grid of the scans so far (`docs/occupancy.md`), every scan (but the
    /// feature scans) cast from its final pose (`smoothed_pose`), only the beams the support
    /// grid held as static adding hits: `(data, origin, resolution)` with `data` (H, W) int8 in
    /// the `nav_msgs/OccupancyGrid` convention (100 occupied, 0 free, −1 unknown; row 0 at the
    /// lowest y, column 0 at the lowest x), `origin` `(x, y)` (m) the outer corner of cell
    /// (0, 0), `resolution` the cell size (m). Without any scan, `data` is (0, 0).
    fn occupancy_grid<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let g = py
            .allow_threads(|| {
                self.recorder.occupancy(
                    &self.inner,
                    &ConsistencyConfig::default(),
                    &OccupancyConfig::default(),
                )
            })
            .map_err(config_err)?;
        let data =
            numpy::ndarray::Array2::from_shape_vec((g.height as usize, g.width as usize), g.data)
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let items: Vec<Bound<'py, PyAny>> = vec![
            numpy::PyArray2::from_owned_array(py, data).into_any(),
            PyTuple::new(py, [g.origin[0], g.origin[1]])?.into_any(),
            g.resolution.into_pyobject(py)?.into_any(),
        ];
        PyTuple::new(py, items)
    }

    /// Writes the map folder a `Localizer` loads into `map_dir` (created if missing): the map
    /// cloud of every kept scan at its final pose (only static beams), the segment map, and
    /// the versioned manifest (`fsg_io::mapfolder`). Returns the cloud's point count.
    fn save_map(&self, py: Python<'_>, map_dir: std::path::PathBuf) -> PyResult<usize> {
        py.allow_threads(|| {
            let config = fsg_core::localize::MapCloudConfig::default();
            let cloud = self
                .recorder
                .cloud(&self.inner, &config)
                .map_err(config_err)?;
            let n = cloud.len();
            let folder = fsg_io::mapfolder::MapFolder {
                cloud,
                cloud_cell_m: config.cell_m,
                segments: fsg_io::segmap::SegmentMap {
                    frame: "map".into(),
                    segments: self.inner.world_map().collect(),
                },
            };
            fsg_io::mapfolder::save_map_folder(&map_dir, &folder)
                .map_err(|e| crate::errors::input_err_with_causes(&e))?;
            Ok(n)
        })
    }

    /// Closes a feature scan still waiting at the end of the input; its estimate, or None. The
    /// global level's last result is taken first; InputError when it failed, the feature scan
    /// then still pending (a second call gives its estimate).
    fn finish(&mut self, py: Python<'_>) -> PyResult<Option<PyEstimate>> {
        let inner = &mut self.inner;
        py.allow_threads(|| inner.finish())
            .map(|e| e.map(|inner| PyEstimate { inner }))
            .map_err(|e| input_err_with_causes(&e))
    }

    /// The map in the world frame: segment endpoints (N, 4) `[x0, y0, x1, y1]` (m) and the
    /// covariances (N, 2, 2) of their `(d_y, d_phi)` perturbations (m², m·rad, rad²). With local
    /// maps, every map's features on its base as the global level has it now (covariances
    /// relative to that base), map after map, as `fsg-cli` writes map.json.
    fn map_segments<'py>(&self, py: Python<'py>) -> SegmentArrays<'py> {
        let all: Vec<Segment> = self.inner.world_map().collect();
        segment_arrays(py, all.into_iter())
    }

    /// The final pose `[x, y, phi]` of a scan estimate (m, m, rad), shape (3,): its local pose
    /// on its map's base as the global level has it now, with its share of the correction at
    /// the map's end, so that the trajectory is continuous across bases (the estimate's own
    /// pose with one map). After the last scan this is the smoothed trajectory `fsg-cli` writes.
    fn smoothed_pose<'py>(
        &self,
        py: Python<'py>,
        estimate: PyRef<'_, PyEstimate>,
    ) -> Bound<'py, PyArray1<f64>> {
        pose_array(py, &self.inner.smoothed_pose(&estimate.inner))
    }

    /// `smoothed_pose` of every estimate of a sequence, as a (K, 3) array (m, m, rad).
    fn smoothed_poses<'py>(
        &self,
        py: Python<'py>,
        estimates: Vec<PyRef<'_, PyEstimate>>,
    ) -> Bound<'py, PyArray2<f64>> {
        let p: Vec<Pose2> = estimates
            .iter()
            .map(|e| self.inner.smoothed_pose(&e.inner))
            .collect();
        poses_array(py, &p)
    }

    /// Poses given in local maps' frames, in the world frame under the current global estimate:
    /// `local_maps` (K,) integer map indices and `local_poses` (K, 3) (m, m, rad), as
    /// `step_many(..., local=True)` returns them; a (K, 3) array (m, m, rad). With one map the
    /// poses come back unchanged (map 0 is the world). An unknown map index is a ValueError.
    fn to_world<'py>(
        &self,
        py: Python<'py>,
        local_maps: numpy::PyReadonlyArray1<'py, i64>,
        local_poses: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let maps = local_maps.as_array();
        let locals = poses_arg(local_poses, "local_poses")?;
        if maps.len() != locals.len() {
            return Err(PyValueError::new_err(format!(
                "local_maps has {} elements and local_poses {} rows",
                maps.len(),
                locals.len()
            )));
        }
        let n = self.inner.hierarchy().map_or(1, |h| h.maps());
        let out = maps
            .iter()
            .zip(&locals)
            .map(|(&m, l)| {
                if m < 0 || m as usize >= n {
                    return Err(PyValueError::new_err(format!(
                        "local map {m} does not exist ({n} maps)"
                    )));
                }
                Ok(match self.inner.hierarchy() {
                    Some(h) => h.to_world(m as usize, l),
                    None => *l,
                })
            })
            .collect::<PyResult<Vec<Pose2>>>()?;
        Ok(poses_array(py, &out))
    }

    /// The bases of the local maps `[x, y, phi]` in the world frame under the current global
    /// estimate (M, 3) (m, m, rad), the current map's last; one row of zeros with one map.
    fn local_map_bases<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        match self.inner.hierarchy() {
            Some(h) => poses_array(py, h.graph().nodes()),
            None => poses_array(py, &[Pose2::IDENTITY]),
        }
    }

    /// The cloud of local map `i` (P, 2) in the world frame under the current global estimate
    /// (m): the points the loop closing matches. An empty (0, 2) array with one map; an unknown
    /// map is a ValueError.
    fn local_map_cloud<'py>(
        &self,
        py: Python<'py>,
        i: usize,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let Some(h) = self.inner.hierarchy() else {
            return Ok(numpy::IntoPyArray::into_pyarray(
                numpy::ndarray::Array2::<f64>::zeros((0, 2)),
                py,
            ));
        };
        if i >= h.maps() {
            return Err(PyValueError::new_err(format!(
                "local map {i} does not exist ({} maps)",
                h.maps()
            )));
        }
        let base = h.base(i);
        let c = h.cloud(i);
        let a = numpy::ndarray::Array2::from_shape_fn((c.len(), 2), |(k, j)| {
            base.transform_point(&c[k])[j]
        });
        Ok(numpy::IntoPyArray::into_pyarray(a, py))
    }

    /// The loop edges of the global level: `(from (L,), to (L,), measurements (L, 3), active
    /// (L,), chi2 (L,))` — map indices, the measured base of `to` seen from `from` `[x, y, phi]`
    /// (m, m, rad), whether the edge is in use (False: switched off as a false closure), and
    /// its `rᵀ Ω r` at the current estimate (dimensionless; χ²₃ for a correct edge). Empty
    /// arrays with one map.
    fn loop_edges<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let (edges, chi2): (Vec<_>, Vec<f64>) = match self.inner.hierarchy() {
            Some(h) => {
                let g = h.graph();
                (0..g.edges().len())
                    .filter(|&e| g.edges()[e].kind == EdgeKind::Loop)
                    .map(|e| (g.edges()[e], g.edge_chi2(e)))
                    .unzip()
            }
            None => (Vec::new(), Vec::new()),
        };
        let from: Vec<u64> = edges.iter().map(|e| e.from as u64).collect();
        let to: Vec<u64> = edges.iter().map(|e| e.to as u64).collect();
        let z: Vec<Pose2> = edges.iter().map(|e| e.measurement).collect();
        let active: Vec<bool> = edges.iter().map(|e| e.active).collect();
        PyTuple::new(
            py,
            [
                PyArray1::from_vec(py, from).into_any(),
                PyArray1::from_vec(py, to).into_any(),
                poses_array(py, &z).into_any(),
                PyArray1::from_vec(py, active).into_any(),
                PyArray1::from_vec(py, chi2).into_any(),
            ],
        )
    }

    /// The global level's report on every closing whose result was taken (a list of dicts,
    /// the keys of `StepResult.closed_map`), in order; after `finish`, one per closed map.
    /// Empty with the paper's single map.
    fn close_reports<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let Some(g) = self.inner.global_level() else {
            return Ok(Vec::new());
        };
        g.reports().iter().map(|c| close_report(py, c)).collect()
    }

    /// Statistics of the local maps and the global level, as `fsg-cli` writes them in
    /// summary.json: maps (local maps, the current one included), loop_edges (in use),
    /// loop_edges_rejected (switched off as false closures), sequential_edges (counts) and full
    /// (the global level has no room for another map). None with the paper's single map.
    fn hierarchy_stats<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(h) = self.inner.hierarchy() else {
            return Ok(None);
        };
        let count = |kind: EdgeKind, active: bool| h.edge_count(kind, active);
        let d = PyDict::new(py);
        d.set_item("maps", h.maps())?;
        d.set_item("loop_edges", count(EdgeKind::Loop, true))?;
        d.set_item("loop_edges_rejected", count(EdgeKind::Loop, false))?;
        d.set_item(
            "sequential_edges",
            count(EdgeKind::Sequential, true) + count(EdgeKind::Sequential, false),
        )?;
        d.set_item("full", h.is_full())?;
        Ok(Some(d))
    }

    /// The segments of the last feature scan in its robot frame, as `map_segments`.
    fn last_segments<'py>(&self, py: Python<'py>) -> SegmentArrays<'py> {
        segment_arrays(py, self.inner.last_segments().as_slice().iter().copied())
    }

    /// The EKF robot pose `[x, y, phi]` at the last EKF step (m, m, rad), in the current local
    /// map's base frame with local maps.
    #[getter]
    fn robot<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        pose_array(py, &self.inner.ekf().robot())
    }

    /// Number of scans given so far (refused ones included).
    #[getter]
    fn scans(&self) -> u64 {
        self.inner.scans()
    }

    /// A copy of the configuration.
    #[getter]
    fn config(&self, py: Python<'_>) -> PyResult<PyPipelineConfig> {
        PyPipelineConfig::from_rust(py, self.inner.config())
    }

    /// A snapshot (copy) of the fuzzy support grid (paper mode).
    fn grid(&self) -> PyFuzzyGrid {
        PyFuzzyGrid::from_grid(self.inner.grid().clone())
    }
}

/// Registers the pipeline classes.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEstimate>()?;
    m.add_class::<PyEkfStep>()?;
    m.add_class::<PyStepResult>()?;
    m.add_class::<PyPipeline>()?;
    Ok(())
}
