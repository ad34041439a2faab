//! Localization on a saved map (`fsg_core::localize`, the map folder of `fsg_io::mapfolder`).

use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use fsg_core::localize::{LocalizeEstimate, Localizer, LocalizerConfig};
use fsg_core::pipeline::PipelineConfig;
use fsg_core::{Pose2, System};

use crate::config::PyPipelineConfig;
use crate::convert::{mat3_array, pose_arg, pose_array, slice_or_copy, words_arg, Ranges};
use crate::errors::{input_err, input_err_with_causes};

/// The result of one scan on the saved map.
#[pyclass(name = "LocalizeResult", module = "fsgslam._native", frozen)]
pub struct PyLocalizeResult {
    inner: LocalizeEstimate,
}

#[pymethods]
impl PyLocalizeResult {
    /// Index of the scan (0-based).
    #[getter]
    fn index(&self) -> u64 {
        self.inner.index
    }

    /// Stamp of the scan (s).
    #[getter]
    fn stamp(&self) -> f64 {
        self.inner.stamp
    }

    /// 'lost', 'tracking' or 'relocalized'.
    #[getter]
    fn status(&self) -> &'static str {
        self.inner.status.name()
    }

    /// The robot pose in the map frame, (3,) (x m, y m, phi rad), or None when lost.
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.pose.map(|p| pose_array(py, &p))
    }

    /// Differential covariance of `pose` (3, 3) (m², m·rad, rad²); zero when lost or coasting.
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        mat3_array(py, &self.inner.covariance)
    }

    /// Whether the scan was matched against the map.
    #[getter]
    fn matched(&self) -> bool {
        self.inner.matched
    }

    /// Fraction of the scan's points explained by the map at the match, in [0, 1].
    #[getter]
    fn score(&self) -> f64 {
        self.inner.score
    }

    fn __repr__(&self) -> String {
        format!(
            "LocalizeResult(index={}, stamp={}, status={:?}, pose={:?}, score={:.3})",
            self.inner.index,
            self.inner.stamp,
            self.inner.status.name(),
            self.inner.pose.map(|p| (p.x, p.y, p.phi)),
            self.inner.score
        )
    }
}

/// Tracks the pose on the saved map of a results folder (`fsg-cli replay`/`demo`/`run`, or
/// `Pipeline.save_map`), without changing it; relocalizes over the whole map when it has no
/// pose or is lost.
#[pyclass(name = "Localizer", module = "fsgslam._native")]
pub struct PyLocalizer {
    inner: Localizer,
}

#[pymethods]
impl PyLocalizer {
    /// The localizer on the map folder `map_dir`, with the scanner set-up (sensor, mount,
    /// beams, support grid) of `config` (default: the default system's). A missing, damaged or
    /// other-version map folder raises InputError.
    #[new]
    #[pyo3(signature = (map_dir, config = None))]
    fn new(
        py: Python<'_>,
        map_dir: std::path::PathBuf,
        config: Option<PyRef<'_, PyPipelineConfig>>,
    ) -> PyResult<Self> {
        let config = match config {
            Some(c) => c.to_rust(py)?,
            None => PipelineConfig::for_system(System::default()),
        };
        let inner = py.allow_threads(|| {
            let map = fsg_io::mapfolder::load_map_folder(&map_dir)
                .map_err(|e| input_err_with_causes(&e))?;
            Localizer::new(LocalizerConfig::default(), &config, &map.cloud)
                .map_err(|e| input_err(format!("{}: {e}", map_dir.display())))
        })?;
        Ok(PyLocalizer { inner })
    }

    /// One scan of ranges (m; 1-D float64 or float32) at bearings
    /// `angle_min + i·angle_increment` (rad), stamp (s), cumulative odometry pose
    /// (x m, y m, phi rad) if any. A refused scan raises InputError.
    #[pyo3(signature = (ranges, angle_min, angle_increment, stamp, odometry = None))]
    fn step(
        &mut self,
        py: Python<'_>,
        ranges: &Bound<'_, PyAny>,
        angle_min: f64,
        angle_increment: f64,
        stamp: f64,
        odometry: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyLocalizeResult> {
        let odometry = pose_arg(odometry, "odometry")?;
        let inner = &mut self.inner;
        let r = match Ranges::extract(ranges, "ranges")? {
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
        };
        r.map(|inner| PyLocalizeResult { inner })
            .map_err(|e| input_err_with_causes(&e))
    }

    /// One scan of LMS 200 value words (1-D uint16), stamp (s), cumulative odometry pose if any.
    #[pyo3(signature = (words, stamp, odometry = None))]
    fn step_words(
        &mut self,
        py: Python<'_>,
        words: &Bound<'_, PyAny>,
        stamp: f64,
        odometry: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyLocalizeResult> {
        let odometry = pose_arg(odometry, "odometry")?;
        let w = words_arg(words)?;
        let w = slice_or_copy(&w);
        let inner = &mut self.inner;
        py.allow_threads(|| inner.step_words(&w, stamp, odometry))
            .map(|inner| PyLocalizeResult { inner })
            .map_err(|e| input_err_with_causes(&e))
    }

    /// Starts tracking from a known pose (x m, y m, phi rad) in the map frame instead of
    /// searching the whole map.
    fn set_pose(&mut self, pose: &Bound<'_, PyAny>) -> PyResult<()> {
        let p = pose_arg(Some(pose), "pose")?.unwrap_or(Pose2::IDENTITY);
        self.inner.set_pose(p);
        Ok(())
    }

    /// The pose being tracked (3,) (x m, y m, phi rad), or None when lost.
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.pose().map(|p| pose_array(py, &p))
    }

    /// Counters: scans, matched, lost_scans, losses, relocalizations, searches.
    fn counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.inner.counts();
        let d = PyDict::new(py);
        d.set_item("scans", c.scans)?;
        d.set_item("matched", c.matched)?;
        d.set_item("lost_scans", c.lost_scans)?;
        d.set_item("losses", c.losses)?;
        d.set_item("relocalizations", c.relocalizations)?;
        d.set_item("searches", c.searches)?;
        Ok(d)
    }
}
