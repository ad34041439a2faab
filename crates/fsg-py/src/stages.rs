//! Single stages: segment extraction (`fsg_core::frontend`) and WLSM matching
//! (`fsg_core::matching::wlsm`), one scan (pair) per call.

use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

use fsg_core::frontend::{ExtractorConfig, SegmentBuffer};
use fsg_core::matching::wlsm::{Match, Matcher, WlsmConfig};
use fsg_core::{Extractor, Pose2, Scan, SensorModel};

use crate::config::{PyExtractorConfig, PyWlsmConfig};
use crate::convert::{
    mat3_array, pose_arg, pose_array, segment_arrays, slice_or_copy, Ranges, SegmentArrays,
};
use crate::errors::{config_err, input_err};
use crate::grid::PyFuzzyGrid;
use crate::sensor::PySensorModel;

/// Fills a scan from a 1-D float array of ranges (robot frame = sensor frame).
fn fill(
    obj: &Bound<'_, PyAny>,
    name: &str,
    model: &SensorModel,
    angle_min: f64,
    angle_increment: f64,
) -> PyResult<Scan> {
    let ranges = Ranges::extract(obj, name)?;
    let mut scan;
    macro_rules! go {
        ($a:expr) => {{
            let r = slice_or_copy(&$a);
            scan = Scan::with_capacity(r.len());
            scan.fill_from_ranges(model, &Pose2::IDENTITY, &r, angle_min, angle_increment, 0.0)
        }};
    }
    match ranges {
        Ranges::F64(a) => go!(a),
        Ranges::F32(a) => go!(a),
    }
    .map_err(input_err)?;
    Ok(scan)
}

/// Extracts the line segments of one scan of ranges (m) at bearings
/// `angle_min + i·angle_increment` (rad), in the sensor frame. With `grid` (and the sensor's
/// world `pose` the grid was updated with) only supported points are used; the default
/// configuration is then the paper's, and without a grid the baseline's (raw scan).
/// Returns endpoints (N, 4) (m) and covariances (N, 2, 2) (m², m·rad, rad²).
#[pyfunction]
#[pyo3(signature = (ranges, angle_min, angle_increment, config = None, sensor = None, grid = None, pose = None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn extract_segments<'py>(
    py: Python<'py>,
    ranges: &Bound<'py, PyAny>,
    angle_min: f64,
    angle_increment: f64,
    config: Option<PyRef<'py, PyExtractorConfig>>,
    sensor: Option<PyRef<'py, PySensorModel>>,
    grid: Option<PyRef<'py, PyFuzzyGrid>>,
    pose: Option<&Bound<'py, PyAny>>,
) -> PyResult<SegmentArrays<'py>> {
    let model = sensor.map(|s| s.inner).unwrap_or_default();
    let config = match config {
        Some(c) => c.to_rust(py)?,
        None if grid.is_some() => ExtractorConfig::default(),
        None => ExtractorConfig::baseline(),
    };
    let pose = pose_arg(pose, "pose")?;
    if grid.is_some() != pose.is_some() {
        return Err(pyo3::exceptions::PyValueError::new_err(
            "grid and pose go together: the pose is the one the grid was updated with",
        ));
    }
    let scan = fill(ranges, "ranges", &model, angle_min, angle_increment)?;
    let mut extractor = Extractor::new(config, scan.len().max(1)).map_err(config_err)?;
    let mut out = SegmentBuffer::with_capacity(scan.len() / 2 + 1);
    let support = grid.as_ref().map(|g| g.inner()).zip(pose.as_ref());
    py.allow_threads(|| extractor.extract(&scan, support, &mut out))
        .map_err(input_err)?;
    Ok(segment_arrays(py, out.as_slice().iter().copied()))
}

/// The result of a WLSM match.
#[pyclass(name = "Match", module = "fsgslam._native", frozen)]
pub struct PyMatch {
    inner: Match,
}

#[pymethods]
impl PyMatch {
    /// Pose of the current scan in the reference scan's frame `[x, y, phi]` (m, m, rad).
    #[getter]
    fn displacement<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        pose_array(py, &self.inner.displacement)
    }
    /// Covariance of the displacement, inflated (m², m·rad, rad²), (3, 3).
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        mat3_array(py, &self.inner.covariance)
    }
    /// Covariance before inflation (m², m·rad, rad²), (3, 3).
    #[getter]
    fn raw_covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        mat3_array(py, &self.inner.raw_covariance)
    }
    /// Gauss–Newton iterations (count).
    #[getter]
    fn iterations(&self) -> u32 {
        self.inner.iterations
    }
    /// Accepted pairs (count).
    #[getter]
    fn pairs(&self) -> usize {
        self.inner.pairs
    }
    /// Valid current points (count).
    #[getter]
    fn current_points(&self) -> usize {
        self.inner.current_points
    }
    /// Mean χ² per pair (dimensionless).
    #[getter]
    fn mean_chi2(&self) -> f64 {
        self.inner.mean_chi2
    }
    /// RMS residual (m).
    #[getter]
    fn residual_rms_m(&self) -> f64 {
        self.inner.residual_rms_m
    }
    /// True when the iteration converged.
    #[getter]
    fn converged(&self) -> bool {
        self.inner.converged
    }
    /// True when a direction is unobservable.
    #[getter]
    fn degenerate(&self) -> bool {
        self.inner.degenerate
    }
    /// Ratio λ_min/λ_max of the scaled information (dimensionless).
    #[getter]
    fn information_ratio(&self) -> f64 {
        self.inner.information_ratio
    }
    fn __repr__(&self) -> String {
        let d = self.inner.displacement;
        format!(
            "Match(displacement=[{}, {}, {}], pairs={}, converged={})",
            d.x,
            d.y,
            d.phi,
            self.inner.pairs,
            if self.inner.converged {
                "True"
            } else {
                "False"
            }
        )
    }
}

/// WLSM: the pose of the `current` scan in the frame of the `reference` scan, both ranges (m)
/// at bearings `angle_min + i·angle_increment` (rad), from `initial_guess` (x m, y m, phi rad).
/// A failed match (too few points, no overlap) raises InputError.
#[pyfunction]
#[pyo3(signature = (reference, current, angle_min, angle_increment, initial_guess = None, config = None, sensor = None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn match_scans<'py>(
    py: Python<'py>,
    reference: &Bound<'py, PyAny>,
    current: &Bound<'py, PyAny>,
    angle_min: f64,
    angle_increment: f64,
    initial_guess: Option<&Bound<'py, PyAny>>,
    config: Option<PyRef<'py, PyWlsmConfig>>,
    sensor: Option<PyRef<'py, PySensorModel>>,
) -> PyResult<PyMatch> {
    let model = sensor.map(|s| s.inner).unwrap_or_default();
    let config = match config {
        Some(c) => c.to_rust(py)?,
        None => WlsmConfig::default(),
    };
    let guess = pose_arg(initial_guess, "initial_guess")?.unwrap_or(Pose2::IDENTITY);
    let a = fill(reference, "reference", &model, angle_min, angle_increment)?;
    let b = fill(current, "current", &model, angle_min, angle_increment)?;
    let mut matcher = Matcher::new(config, a.len().max(b.len()).max(1)).map_err(config_err)?;
    let m = py
        .allow_threads(|| matcher.match_scans(&a, &b, &guess))
        .map_err(input_err)?;
    Ok(PyMatch { inner: m })
}
