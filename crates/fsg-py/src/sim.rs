//! The simulator (`fsg_sim`): preset scenarios and frames with their ground truth.

use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use fsg_sim::{BeamLabel, Frame, Scenario, Simulator};

use crate::config::{parse_system, PyPipelineConfig, PySensorConfig};
use crate::convert::pose_array;
use crate::errors::config_err;

/// One simulated scan with its ground truth.
#[pyclass(name = "Frame", module = "fsgslam._native", frozen)]
pub struct PyFrame {
    inner: Frame,
}

#[pymethods]
impl PyFrame {
    /// Index of the frame, from 0.
    #[getter]
    fn index(&self) -> u32 {
        self.inner.index
    }
    /// Time stamp (s): the middle of the sweep.
    #[getter]
    fn stamp(&self) -> f64 {
        self.inner.stamp
    }
    /// LMS 200 value words in the scenario's range mode (uint16, one per beam).
    #[getter]
    fn words<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u16>> {
        PyArray1::from_slice(py, &self.inner.words)
    }
    /// True robot pose at the stamp `[x, y, phi]` in the world (m, m, rad).
    #[getter]
    fn true_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        pose_array(py, &self.inner.true_pose)
    }
    /// Cumulative wheel-odometry pose with the scenario's odometry errors (m, m, rad).
    #[getter]
    fn odometry<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        pose_array(py, &self.inner.odometry)
    }
    /// What every beam hit: 0 a wall, 1 a person, 2 a mixed pixel, 3 no return (int8).
    #[getter]
    fn labels<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i8>> {
        PyArray1::from_iter(
            py,
            self.inner.labels.iter().map(|l| match l {
                BeamLabel::Static { .. } => 0i8,
                BeamLabel::Dynamic { .. } => 1,
                BeamLabel::MixedPixel => 2,
                BeamLabel::NoReturn => 3,
            }),
        )
    }
    fn __repr__(&self) -> String {
        format!(
            "Frame(index={}, stamp={})",
            self.inner.index, self.inner.stamp
        )
    }
}

/// A deterministic simulation of a preset scenario; iterate it for its frames.
#[pyclass(name = "Simulation", module = "fsgslam._native")]
pub struct PySimulation {
    sim: Simulator,
    frame: Frame,
}

#[pymethods]
impl PySimulation {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<PyFrame>> {
        let (sim, frame) = (&mut self.sim, &mut self.frame);
        if py.allow_threads(|| sim.next_frame(frame)) {
            Ok(Some(PyFrame {
                inner: self.frame.clone(),
            }))
        } else {
            Ok(None)
        }
    }

    /// Scenario name.
    #[getter]
    fn name(&self) -> String {
        self.sim.scenario().name.clone()
    }

    /// One-line description of the scenario.
    #[getter]
    fn description(&self) -> String {
        self.sim.scenario().description.clone()
    }

    /// Number of frames of the whole run.
    #[getter]
    fn frame_count(&self) -> u32 {
        self.sim.frame_count()
    }

    /// Scan rate delivered to the pipeline (Hz).
    #[getter]
    fn scan_rate_hz(&self) -> f64 {
        self.sim.scenario().effective_scan_rate_hz()
    }

    /// The scanner's configuration.
    #[getter]
    fn sensor(&self, py: Python<'_>) -> PyResult<PySensorConfig> {
        PySensorConfig::from_rust(py, &self.sim.scenario().sensor)
    }

    /// The world's walls as endpoints (W, 4) `[x0, y0, x1, y1]` (m), in the world frame.
    fn walls<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let w = &self.sim.scenario().world.walls;
        let a = numpy::ndarray::Array2::from_shape_fn((w.len(), 4), |(i, j)| {
            [w[i].a.x, w[i].a.y, w[i].b.x, w[i].b.y][j]
        });
        numpy::IntoPyArray::into_pyarray(a, py)
    }

    /// The pipeline configuration for this scenario, as `fsg-cli demo --mode M` builds it: the
    /// system `mode` names ('hierarchical', the default system when None, as in `fsg-cli demo`;
    /// 'paper', the paper's single EKF map, or 'baseline') with the scenario's sensor, mount
    /// and nominal odometry noise, and the grid's per-update evidence scaled to the scenario's
    /// scan rate.
    #[pyo3(signature = (mode = None))]
    fn pipeline_config(&self, py: Python<'_>, mode: Option<&str>) -> PyResult<PyPipelineConfig> {
        let system = mode.map(parse_system).transpose()?.unwrap_or_default();
        let c = self
            .sim
            .scenario()
            .configure(fsg_core::PipelineConfig::for_system(system));
        PyPipelineConfig::from_rust(py, &c)
    }
}

/// The names of the preset scenarios.
#[pyfunction]
pub(crate) fn scenarios() -> Vec<&'static str> {
    fsg_sim::SCENARIOS.to_vec()
}

/// A simulation of preset `scenario` (see `scenarios()`) with random seed `seed`: the same
/// seed gives the same frames, bit for bit.
#[pyfunction]
#[pyo3(signature = (scenario, seed = 1))]
pub(crate) fn simulate(scenario: &str, seed: u64) -> PyResult<PySimulation> {
    let sc = Scenario::preset(scenario).ok_or_else(|| {
        PyValueError::new_err(format!(
            "unknown scenario {scenario:?}; known: {}",
            fsg_sim::SCENARIOS.join(", ")
        ))
    })?;
    let beams = sc.sensor.variant.beam_count();
    let sim = Simulator::try_new(sc, seed).map_err(config_err)?;
    Ok(PySimulation {
        sim,
        frame: Frame::with_capacity(beams),
    })
}
