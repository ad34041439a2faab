//! numpy ↔ Rust conversions and shape/dtype checks (ValueError on a mismatch).

use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use fsg_core::{Pose2, Segment};
use nalgebra::Matrix3;

/// A 1-D float range array, read in place when contiguous.
pub(crate) enum Ranges<'py> {
    /// float64.
    F64(PyReadonlyArray1<'py, f64>),
    /// float32 (as the log readers give).
    F32(PyReadonlyArray1<'py, f32>),
}

impl<'py> Ranges<'py> {
    /// Accepts a 1-D float64 or float32 array; anything else is a ValueError.
    pub(crate) fn extract(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Self> {
        if let Ok(a) = obj.extract::<PyReadonlyArray1<'py, f64>>() {
            return Ok(Ranges::F64(a));
        }
        if let Ok(a) = obj.extract::<PyReadonlyArray1<'py, f32>>() {
            return Ok(Ranges::F32(a));
        }
        Err(PyValueError::new_err(format!(
            "{name} must be a 1-D numpy array of float64 or float32 (m), got {}",
            describe(obj)
        )))
    }
}

/// A 1-D uint16 array of LMS 200 value words, read in place when contiguous; anything else is a
/// ValueError.
pub(crate) fn words_arg<'py>(words: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArray1<'py, u16>> {
    words.extract().map_err(|_| {
        PyValueError::new_err(format!(
            "words must be a 1-D numpy array of uint16, got {}",
            describe(words)
        ))
    })
}

/// "ndarray of shape (…) and dtype …" or the Python type.
pub(crate) fn describe(obj: &Bound<'_, PyAny>) -> String {
    if let Ok(a) = obj.downcast::<numpy::PyUntypedArray>() {
        format!("an array of shape {:?} and dtype {}", a.shape(), a.dtype())
    } else {
        obj.get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into())
    }
}

/// A contiguous view, or a copy of a strided array.
pub(crate) fn slice_or_copy<'a, T: numpy::Element + Copy>(
    a: &'a PyReadonlyArray1<'_, T>,
) -> std::borrow::Cow<'a, [T]> {
    match a.as_slice() {
        Ok(s) => std::borrow::Cow::Borrowed(s),
        Err(_) => std::borrow::Cow::Owned(a.as_array().iter().copied().collect()),
    }
}

/// A pose from an optional length-3 sequence (x m, y m, phi rad).
pub(crate) fn pose_arg(obj: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<Pose2>> {
    let Some(o) = obj else { return Ok(None) };
    if o.is_none() {
        return Ok(None);
    }
    // Fast path: a float64 array of 3 (what the readers and the simulator give).
    if let Ok(a) = o.extract::<PyReadonlyArray1<'_, f64>>() {
        let a = a.as_array();
        if a.len() == 3 {
            return Ok(Some(Pose2::new(a[0], a[1], a[2])));
        }
    }
    let v: Vec<f64> = o.extract().map_err(|_| {
        PyValueError::new_err(format!(
            "{name} must be a sequence (x, y, phi) of 3 floats, got {}",
            describe(o)
        ))
    })?;
    if v.len() != 3 {
        return Err(PyValueError::new_err(format!(
            "{name} must have 3 elements (x, y, phi), not {}",
            v.len()
        )));
    }
    Ok(Some(Pose2::new(v[0], v[1], v[2])))
}

/// `[x, y, phi]` as a (3,) array.
pub(crate) fn pose_array<'py>(py: Python<'py>, p: &Pose2) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, &[p.x, p.y, p.phi])
}

/// A 3×3 matrix as a (3, 3) array.
pub(crate) fn mat3_array<'py>(py: Python<'py>, m: &Matrix3<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((3, 3), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// Endpoints (N, 4) `[x0, y0, x1, y1]` (m) and covariances (N, 2, 2) of `(d_y, d_φ)` (m², m·rad,
/// rad²) of segments.
pub(crate) type SegmentArrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray3<f64>>);

/// Segments as arrays.
pub(crate) fn segment_arrays<'py>(
    py: Python<'py>,
    segs: impl ExactSizeIterator<Item = Segment>,
) -> SegmentArrays<'py> {
    let n = segs.len();
    let mut ends = Array2::<f64>::zeros((n, 4));
    let mut covs = Array3::<f64>::zeros((n, 2, 2));
    for (i, s) in segs.enumerate() {
        let (a, b) = s.endpoints();
        ends[[i, 0]] = a.x;
        ends[[i, 1]] = a.y;
        ends[[i, 2]] = b.x;
        ends[[i, 3]] = b.y;
        for (j, k) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
            covs[[i, j, k]] = s.covariance[(j, k)];
        }
    }
    (ends.into_pyarray(py), covs.into_pyarray(py))
}
