//! The fuzzy support grid (`fsg_core::frontend::grid`, paper §III) with numpy views of its sets.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use fsg_core::frontend::grid::{FuzzyGrid, GridConfig};
use fsg_core::{Pose2, Scan};
use nalgebra::Vector2;

use crate::config::PyGridConfig;
use crate::convert::{pose_arg, slice_or_copy, Ranges};
use crate::errors::{config_err, input_err};
use crate::sensor::PySensorModel;

/// The local fuzzy support grid: sets E (empty), O (occupied), A (ambiguous),
/// I (indeterminate) and S (support) over a square window that follows the sensor.
#[pyclass(name = "FuzzyGrid", module = "fsgslam._native")]
pub struct PyFuzzyGrid {
    grid: FuzzyGrid,
    scan: Scan,
}

impl PyFuzzyGrid {
    pub(crate) fn from_grid(grid: FuzzyGrid) -> Self {
        PyFuzzyGrid {
            grid,
            scan: Scan::with_capacity(0),
        }
    }

    /// The grid, for the extractor.
    pub(crate) fn inner(&self) -> &FuzzyGrid {
        &self.grid
    }
}

#[pymethods]
impl PyFuzzyGrid {
    /// An empty grid (default configuration when `config` is None).
    #[new]
    #[pyo3(signature = (config = None))]
    fn new(py: Python<'_>, config: Option<PyRef<'_, PyGridConfig>>) -> PyResult<Self> {
        let c = match config {
            Some(c) => c.to_rust(py)?,
            None => GridConfig::default(),
        };
        Ok(Self::from_grid(FuzzyGrid::new(c).map_err(config_err)?))
    }

    /// Adds one scan: ranges (m, 1-D float64/float32) at bearings
    /// `angle_min + i·angle_increment` (rad), seen from the sensor pose `pose` (x m, y m,
    /// phi rad) in the world, corrected by `sensor` (default SensorModel()).
    #[pyo3(signature = (ranges, angle_min, angle_increment, pose, sensor = None))]
    fn update(
        &mut self,
        py: Python<'_>,
        ranges: &Bound<'_, PyAny>,
        angle_min: f64,
        angle_increment: f64,
        pose: &Bound<'_, PyAny>,
        sensor: Option<PyRef<'_, PySensorModel>>,
    ) -> PyResult<()> {
        let pose = pose_arg(Some(pose), "pose")?.expect("pose is not None");
        let model = sensor.map(|s| s.inner).unwrap_or_default();
        let ranges = Ranges::extract(ranges, "ranges")?;
        let (grid, scan) = (&mut self.grid, &mut self.scan);
        macro_rules! go {
            ($a:expr) => {{
                let r = slice_or_copy(&$a);
                if scan.capacity() < r.len() {
                    *scan = Scan::with_capacity(r.len());
                }
                py.allow_threads(|| {
                    scan.fill_from_ranges(
                        &model,
                        &Pose2::IDENTITY,
                        &r,
                        angle_min,
                        angle_increment,
                        0.0,
                    )
                    .map_err(|e| e.to_string())?;
                    grid.update(scan, &pose).map_err(|e| e.to_string())
                })
            }};
        }
        match ranges {
            Ranges::F64(a) => go!(a),
            Ranges::F32(a) => go!(a),
        }
        .map_err(input_err)
    }

    /// The sets as (H, W) float64 arrays, keys 'empty', 'occupied', 'ambiguous',
    /// 'indeterminate', 'support' (memberships in [0, 1]); row i is along world y, column j
    /// along world x, from `origin`. All zeros before the first update.
    fn sets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let v = self.grid.view();
        let n = v.cells_per_side();
        let mut arr: [Array2<f64>; 5] = std::array::from_fn(|_| Array2::zeros((n, n)));
        for row in 0..n {
            for col in 0..n {
                if let Some(s) = v.sets(col, row) {
                    for (a, x) in arr.iter_mut().zip([
                        s.empty,
                        s.occupied,
                        s.ambiguous,
                        s.indeterminate,
                        s.support,
                    ]) {
                        a[[row, col]] = x;
                    }
                }
            }
        }
        let d = PyDict::new(py);
        for (k, a) in ["empty", "occupied", "ambiguous", "indeterminate", "support"]
            .into_iter()
            .zip(arr)
        {
            let a: Bound<'py, PyArray2<f64>> = a.into_pyarray(py);
            d.set_item(k, a)?;
        }
        Ok(d)
    }

    /// World coordinates (m) of the window's lower-left corner; None before the first update.
    #[getter]
    fn origin(&self) -> Option<(f64, f64)> {
        self.grid.view().origin().map(|o| (o.x, o.y))
    }

    /// Cell size (m).
    #[getter]
    fn cell_size(&self) -> f64 {
        self.grid.view().cell_size()
    }

    /// Cells per side of the window (H = W).
    #[getter]
    fn cells_per_side(&self) -> usize {
        self.grid.view().cells_per_side()
    }

    /// Number of updates so far.
    #[getter]
    fn updates(&self) -> u64 {
        self.grid.updates()
    }

    /// Support μ_S at world point (x, y) (m); 0 outside the window.
    fn support_at(&self, x: f64, y: f64) -> f64 {
        self.grid.support_at(&Vector2::new(x, y))
    }

    /// The configuration.
    #[getter]
    fn config(&self, py: Python<'_>) -> PyResult<PyGridConfig> {
        PyGridConfig::from_rust(py, self.grid.config())
    }

    /// Forgets all evidence.
    fn clear(&mut self) {
        self.grid.clear();
    }
}
