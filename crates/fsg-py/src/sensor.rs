//! The LMS 200 sensor model (`fsg_core::sensor`, paper §II).

use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use fsg_core::sensor::{BiasCorrection, FieldOfView, RangeMode, Resolution, Variant};
use fsg_core::{Pose2, Scan, SensorConfig, SensorModel};

use crate::config::PySensorConfig;
use crate::errors::config_err;

pub(crate) fn parse_range_mode(s: &str) -> PyResult<RangeMode> {
    Ok(match s {
        "8m" => RangeMode::Mm8,
        "16m" => RangeMode::Mm16,
        "32m" => RangeMode::Mm32,
        "80m" => RangeMode::Cm80,
        _ => {
            return Err(PyValueError::new_err(format!(
                "range_mode must be '8m', '16m', '32m' or '80m', not {s:?}"
            )))
        }
    })
}

/// The smallest LMS 200 range mode ('8m', '16m', '32m', '80m') whose ranges reach `limit_m` (m,
/// the exclusive upper limit of a log's valid ranges: a LaserScan's range_max, CARMEN's 81.83 m);
/// '80m' for any larger or non-finite limit. `fsg-cli replay` uses it when no mode is given.
#[pyfunction]
pub fn range_mode_covering(limit_m: f64) -> &'static str {
    range_mode_name(RangeMode::covering(limit_m))
}

/// The Python name of a range mode ('8m', '16m', '32m', '80m').
pub(crate) fn range_mode_name(mode: RangeMode) -> &'static str {
    match mode {
        RangeMode::Mm8 => "8m",
        RangeMode::Mm16 => "16m",
        RangeMode::Mm32 => "32m",
        RangeMode::Cm80 => "80m",
    }
}

fn parse_variant(fov: u32, resolution: f64) -> PyResult<Variant> {
    let field_of_view = match fov {
        100 => FieldOfView::Deg100,
        180 => FieldOfView::Deg180,
        _ => {
            return Err(PyValueError::new_err(format!(
                "field_of_view must be 100 or 180 (deg), not {fov}"
            )))
        }
    };
    let resolution = if resolution == 1.0 {
        Resolution::Deg1
    } else if resolution == 0.5 {
        Resolution::Deg0_5
    } else if resolution == 0.25 {
        Resolution::Deg0_25
    } else {
        return Err(PyValueError::new_err(format!(
            "resolution must be 1, 0.5 or 0.25 (deg), not {resolution}"
        )));
    };
    Ok(Variant {
        field_of_view,
        resolution,
    })
}

/// Points (N, 2), covariances (N, 2, 2) and the validity mask (N,) of a converted scan.
type Converted<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray1<bool>>,
);

/// The LMS 200 uncertainty model of the paper, section II.
#[pyclass(name = "SensorModel", module = "fsgslam._native", frozen)]
pub struct PySensorModel {
    pub(crate) inner: SensorModel,
}

#[pymethods]
impl PySensorModel {
    #[new]
    #[pyo3(signature = (range_mode = "8m", field_of_view = 180, resolution = 0.5, bias_correction = true, sigma_phi_deg = 0.0083, min_range_m = 0.05, sigma_r_scale = 1.0))]
    fn new(
        range_mode: &str,
        field_of_view: u32,
        resolution: f64,
        bias_correction: bool,
        sigma_phi_deg: f64,
        min_range_m: f64,
        sigma_r_scale: f64,
    ) -> PyResult<Self> {
        let config = SensorConfig {
            range_mode: parse_range_mode(range_mode)?,
            variant: parse_variant(field_of_view, resolution)?,
            bias: if bias_correction {
                BiasCorrection::Paper
            } else {
                BiasCorrection::None
            },
            sigma_phi_deg,
            min_range_m,
            sigma_r_scale,
        };
        Ok(PySensorModel {
            inner: SensorModel::new(config).map_err(config_err)?,
        })
    }

    /// The model of a SensorConfig.
    #[staticmethod]
    fn from_config(py: Python<'_>, config: PyRef<'_, PySensorConfig>) -> PyResult<Self> {
        Ok(PySensorModel {
            inner: SensorModel::new(config.to_rust(py)?).map_err(config_err)?,
        })
    }

    /// The configuration.
    #[getter]
    fn config(&self, py: Python<'_>) -> PyResult<PySensorConfig> {
        PySensorConfig::from_rust(py, self.inner.config())
    }

    /// Bias correction Δr' of eq. (1) (m) at raw range `raw_m` (m).
    fn bias_m(&self, raw_m: f64) -> f64 {
        self.inner.bias_m(raw_m)
    }

    /// Range standard deviation σ_r of eq. (3) (m) at raw range `raw_m` (m).
    fn sigma_r_m(&self, raw_m: f64) -> f64 {
        self.inner.sigma_r_m(raw_m)
    }

    /// Bearing standard deviation σ_φ of eq. (4) (rad).
    #[getter]
    fn sigma_phi_rad(&self) -> f64 {
        self.inner.sigma_phi_rad()
    }

    /// Number of beams of the configured variant.
    #[getter]
    fn beam_count(&self) -> usize {
        self.inner.config().variant.beam_count()
    }

    /// Converts ranges (m, 1-D float64) into points (N, 2) in m, covariances (N, 2, 2) in m² and a
    /// validity mask (N,), in the sensor frame.
    fn convert<'py>(
        &self,
        py: Python<'py>,
        ranges: PyReadonlyArray1<'py, f64>,
        angle_min: f64,
        angle_increment: f64,
    ) -> PyResult<Converted<'py>> {
        let r = ranges
            .as_slice()
            .map_err(|_| PyValueError::new_err("ranges must be a contiguous 1-D float64 array"))?;
        let mut scan = Scan::with_capacity(r.len());
        scan.fill_from_ranges(
            &self.inner,
            &Pose2::IDENTITY,
            r,
            angle_min,
            angle_increment,
            0.0,
        )
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let n = scan.len();
        let mut points = Array2::<f64>::zeros((n, 2));
        let mut covs = Array3::<f64>::zeros((n, 2, 2));
        for (i, b) in scan.beams().iter().enumerate() {
            points[[i, 0]] = b.point.x;
            points[[i, 1]] = b.point.y;
            for (j, k) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                covs[[i, j, k]] = b.covariance[(j, k)];
            }
        }
        let valid = PyArray1::<bool>::from_iter(py, scan.beams().iter().map(|b| b.is_valid()));
        let (points, covs) = (points.into_pyarray(py), covs.into_pyarray(py));
        Ok((points, covs, valid))
    }
}
