//! The SLAM pipeline (`fsg_core::pipeline`): one `step` per scan.

use numpy::{PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use fsg_core::altodom::IncrementSource;
use fsg_core::pipeline::{EkfStep, Pipeline, PipelineConfig, ScanEstimate, StepOutput};

use crate::config::PyPipelineConfig;
use crate::convert::{
    describe, mat3_array, pose_arg, pose_array, segment_arrays, slice_or_copy, Ranges,
    SegmentArrays,
};
use crate::errors::{config_err, input_err};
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
    /// Additive covariance of the pose (m², m·rad, rad²), shape (3, 3).
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        mat3_array(py, &self.inner.covariance)
    }
    fn __repr__(&self) -> String {
        let p = self.inner.pose;
        format!(
            "Estimate(index={}, stamp={}, feature={}, pose=[{}, {}, {}])",
            self.inner.index,
            self.inner.stamp,
            if self.inner.feature { "True" } else { "False" },
            p.x,
            p.y,
            p.phi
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
    /// ambiguous, added, rejected_capacity, pruned, merged, map_size (counts), nis (dimensionless),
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
        d.set_item("merged", u.merged)?;
        d.set_item("map_size", u.map_size)?;
        d.set_item("nis", u.nis)?;
        d.set_item("nis_dof", u.nis_dof)?;
        d.set_item("jcbb_nodes", u.jcbb_nodes)?;
        d.set_item("jcbb_budget_exhausted", u.jcbb_budget_exhausted)?;
        Ok(d)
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
}

#[pymethods]
impl PyStepResult {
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
    })
}

/// Indices (K,), stamps (K,) (s), poses (K, 3) (m, m, rad) and the count of refused scans.
type ManyArrays<'py> = (
    Bound<'py, PyArray1<u64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    usize,
);

/// The whole SLAM pipeline of the paper (or the baseline).
#[pyclass(name = "Pipeline", module = "fsgslam._native")]
pub struct PyPipeline {
    inner: Pipeline,
}

#[pymethods]
impl PyPipeline {
    /// A pipeline for `config` (default: the paper's, or the baseline's with
    /// `mode="baseline"`). A `mode` that disagrees with `config.mode` is a ValueError.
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
                if let Some(m) = m {
                    let want = <fsg_core::Mode as crate::config::Mirror>::from_py(&m.into(), py)?;
                    if want != c.mode {
                        return Err(PyValueError::new_err(
                            "mode disagrees with config.mode: give one of them",
                        ));
                    }
                }
                c
            }
            (None, None | Some("paper")) => PipelineConfig::paper(),
            (None, Some("baseline")) => PipelineConfig::baseline(),
            (None, Some(m)) => {
                return Err(PyValueError::new_err(format!(
                    "mode must be 'paper' or 'baseline', not {m:?}"
                )))
            }
        };
        // Building allocates the whole EKF covariance: no GIL needed.
        let inner = py
            .allow_threads(|| Pipeline::new(config))
            .map_err(config_err)?;
        Ok(PyPipeline { inner })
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
        let out = match Ranges::extract(ranges, "ranges")? {
            Ranges::F64(a) => {
                let r = slice_or_copy(&a);
                py.allow_threads(|| {
                    inner.step_ranges(&r, angle_min, angle_increment, stamp, odometry)
                })
            }
            Ranges::F32(a) => {
                let r = slice_or_copy(&a);
                py.allow_threads(|| {
                    inner.step_ranges(&r, angle_min, angle_increment, stamp, odometry)
                })
            }
        }
        .map_err(input_err)?;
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
        let w: PyReadonlyArray1<'_, u16> = words.extract().map_err(|_| {
            PyValueError::new_err(format!(
                "words must be a 1-D numpy array of uint16, got {}",
                describe(words)
            ))
        })?;
        let w = slice_or_copy(&w);
        let inner = &mut self.inner;
        let out = py
            .allow_threads(|| inner.step_words(&w, stamp, odometry))
            .map_err(input_err)?;
        step_result(py, out)
    }

    /// Many scans in one call, without a Python round trip per scan: `scans` (M, N) of ranges
    /// (m, float64/float32, bearings from `angle_min` by `angle_increment` (rad)) or of LMS 200
    /// words (uint16), stamps (M,) (s), cumulative odometry (M, 3) (m, m, rad) or None.
    /// Refused scans are skipped (counted in the returned `skipped`). Returns
    /// `(indices (K,), stamps (K,), poses (K, 3), skipped)` of the estimates that became final.
    #[pyo3(signature = (scans, stamps, odometry = None, angle_min = 0.0, angle_increment = 0.0))]
    fn step_many<'py>(
        &mut self,
        py: Python<'py>,
        scans: &Bound<'py, PyAny>,
        stamps: PyReadonlyArray1<'py, f64>,
        odometry: Option<numpy::PyReadonlyArray2<'py, f64>>,
        angle_min: f64,
        angle_increment: f64,
    ) -> PyResult<ManyArrays<'py>> {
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
        let mut done: Vec<ScanEstimate> = Vec::with_capacity(m);
        let mut skipped = 0usize;
        let mut take = |r: Result<StepOutput, _>| match r {
            Ok(out) => done.extend(out.finished().copied()),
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
                        take(($step)(&mut *inner, r, stamps[i], pose_at(i)));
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
        let poses = numpy::ndarray::Array2::from_shape_fn((done.len(), 3), |(i, j)| {
            let p = done[i].pose;
            [p.x, p.y, p.phi][j]
        });
        Ok((
            PyArray1::from_vec(py, idx),
            PyArray1::from_vec(py, st),
            numpy::IntoPyArray::into_pyarray(poses, py),
            skipped,
        ))
    }

    /// Closes a feature scan still waiting at the end of the input; its estimate, or None.
    fn finish(&mut self) -> Option<PyEstimate> {
        self.inner.finish().map(|inner| PyEstimate { inner })
    }

    /// The map in the world frame: segment endpoints (N, 4) `[x0, y0, x1, y1]` (m) and the
    /// covariances (N, 2, 2) of their `(d_y, d_phi)` perturbations (m², m·rad, rad²).
    fn map_segments<'py>(&self, py: Python<'py>) -> SegmentArrays<'py> {
        let map = self.inner.ekf().map();
        segment_arrays(py, (0..map.len()).map(|j| map.feature_segment(j)))
    }

    /// The segments of the last feature scan in its robot frame, as `map_segments`.
    fn last_segments<'py>(&self, py: Python<'py>) -> SegmentArrays<'py> {
        segment_arrays(py, self.inner.last_segments().as_slice().iter().copied())
    }

    /// The EKF robot pose `[x, y, phi]` at the last EKF step (m, m, rad).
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
