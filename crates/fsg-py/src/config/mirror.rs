//! The Rust configuration values in their Python form ([`Mirror`]), and the macro that makes a
//! configuration pyclass of a Rust struct (`config_class!`).

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use pyo3::IntoPyObjectExt;

use fsg_core::ekf::FeatureValidation;
use fsg_core::frontend::iepf::SplitMethod;
use fsg_core::matching::wlsm::CorrespondenceModel;
use fsg_core::odometry::altodom::LidarOnlyGuess;
use fsg_core::pipeline::{FeatureSchedule, Mode};
use fsg_core::sensor::{BiasCorrection, FieldOfView, RangeMode, Resolution};
use fsg_core::Pose2;

/// A Rust configuration value and its Python form.
pub(crate) trait Mirror: Sized {
    /// The Python-side type stored in the pyclass field.
    type Py;
    /// Rust → Python.
    fn to_py(&self, py: Python<'_>) -> PyResult<Self::Py>;
    /// Python → Rust, with a ValueError for a value that has no Rust form.
    fn from_py(p: &Self::Py, py: Python<'_>) -> PyResult<Self>;
    /// The value in `to_dict()` (nested configurations become dicts).
    fn dict_value(p: &Self::Py, py: Python<'_>) -> PyResult<PyObject>;
}

macro_rules! plain_mirror {
    ($($t:ty),*) => {$(
        impl Mirror for $t {
            type Py = $t;
            fn to_py(&self, _py: Python<'_>) -> PyResult<$t> {
                Ok(*self)
            }
            fn from_py(p: &$t, _py: Python<'_>) -> PyResult<$t> {
                Ok(*p)
            }
            fn dict_value(p: &$t, py: Python<'_>) -> PyResult<PyObject> {
                p.into_py_any(py)
            }
        }
    )*};
}
plain_mirror!(f64, u32, u64, usize, bool);

/// Enums without data, as strings.
macro_rules! str_mirror {
    ($t:ty, $field:literal { $($v:path => $s:literal),* $(,)? }) => {
        impl Mirror for $t {
            type Py = String;
            fn to_py(&self, _py: Python<'_>) -> PyResult<String> {
                Ok(match self { $($v => $s,)* }.to_string())
            }
            fn from_py(p: &String, _py: Python<'_>) -> PyResult<$t> {
                match p.as_str() {
                    $($s => Ok($v),)*
                    other => Err(PyValueError::new_err(format!(
                        concat!($field, " must be one of ", $("'", $s, "' ",)* "not {:?}"),
                        other
                    ))),
                }
            }
            fn dict_value(p: &String, py: Python<'_>) -> PyResult<PyObject> {
                p.into_py_any(py)
            }
        }
    };
}
str_mirror!(RangeMode, "range_mode" {
    RangeMode::Mm8 => "8m", RangeMode::Mm16 => "16m", RangeMode::Mm32 => "32m", RangeMode::Cm80 => "80m",
});
str_mirror!(BiasCorrection, "bias" { BiasCorrection::Paper => "paper", BiasCorrection::None => "none" });
str_mirror!(SplitMethod, "method" { SplitMethod::Iepf => "iepf", SplitMethod::SplitAndMerge => "split-and-merge" });
str_mirror!(CorrespondenceModel, "model" {
    CorrespondenceModel::PointToLine => "point-to-line", CorrespondenceModel::Uniform => "uniform",
});
str_mirror!(LidarOnlyGuess, "lidar_only_guess" {
    LidarOnlyGuess::ConstantIncrement => "constant-increment",
    LidarOnlyGuess::ConstantVelocity => "constant-velocity", LidarOnlyGuess::Identity => "identity",
});
str_mirror!(Mode, "mode" { Mode::Paper => "paper", Mode::Baseline => "baseline" });

impl Mirror for FieldOfView {
    type Py = u32;
    fn to_py(&self, _py: Python<'_>) -> PyResult<u32> {
        Ok(match self {
            FieldOfView::Deg100 => 100,
            FieldOfView::Deg180 => 180,
        })
    }
    fn from_py(p: &u32, _py: Python<'_>) -> PyResult<Self> {
        match p {
            100 => Ok(FieldOfView::Deg100),
            180 => Ok(FieldOfView::Deg180),
            _ => Err(PyValueError::new_err(format!(
                "field_of_view must be 100 or 180 (deg), not {p}"
            ))),
        }
    }
    fn dict_value(p: &u32, py: Python<'_>) -> PyResult<PyObject> {
        p.into_py_any(py)
    }
}

impl Mirror for Resolution {
    type Py = f64;
    fn to_py(&self, _py: Python<'_>) -> PyResult<f64> {
        Ok(match self {
            Resolution::Deg1 => 1.0,
            Resolution::Deg0_5 => 0.5,
            Resolution::Deg0_25 => 0.25,
        })
    }
    fn from_py(p: &f64, _py: Python<'_>) -> PyResult<Self> {
        if *p == 1.0 {
            Ok(Resolution::Deg1)
        } else if *p == 0.5 {
            Ok(Resolution::Deg0_5)
        } else if *p == 0.25 {
            Ok(Resolution::Deg0_25)
        } else {
            Err(PyValueError::new_err(format!(
                "resolution must be 1, 0.5 or 0.25 (deg), not {p}"
            )))
        }
    }
    fn dict_value(p: &f64, py: Python<'_>) -> PyResult<PyObject> {
        p.into_py_any(py)
    }
}

/// A pose as an `(x, y, phi)` tuple (m, m, rad).
impl Mirror for Pose2 {
    type Py = (f64, f64, f64);
    fn to_py(&self, _py: Python<'_>) -> PyResult<(f64, f64, f64)> {
        Ok((self.x, self.y, self.phi))
    }
    fn from_py(p: &(f64, f64, f64), _py: Python<'_>) -> PyResult<Self> {
        Ok(Pose2::new(p.0, p.1, p.2))
    }
    fn dict_value(p: &(f64, f64, f64), py: Python<'_>) -> PyResult<PyObject> {
        p.into_py_any(py)
    }
}

/// `("every", n)`, `("interval", seconds)` or `("travel", metres, radians)`.
impl Mirror for FeatureSchedule {
    type Py = PyObject;
    fn to_py(&self, py: Python<'_>) -> PyResult<PyObject> {
        match *self {
            FeatureSchedule::EveryScans(n) => ("every", n).into_py_any(py),
            FeatureSchedule::Interval(s) => ("interval", s).into_py_any(py),
            FeatureSchedule::Travel { metres, radians } => {
                ("travel", metres, radians).into_py_any(py)
            }
        }
    }
    fn from_py(p: &PyObject, py: Python<'_>) -> PyResult<Self> {
        let bad = || {
            PyValueError::new_err(
                "schedule must be ('every', n), ('interval', seconds) or ('travel', metres, radians)",
            )
        };
        let t = p.bind(py).downcast::<PyTuple>().map_err(|_| bad())?;
        let kind: String = t.get_item(0).and_then(|k| k.extract()).map_err(|_| bad())?;
        match (kind.as_str(), t.len()) {
            ("every", 2) => Ok(FeatureSchedule::EveryScans(t.get_item(1)?.extract()?)),
            ("interval", 2) => Ok(FeatureSchedule::Interval(t.get_item(1)?.extract()?)),
            ("travel", 3) => Ok(FeatureSchedule::Travel {
                metres: t.get_item(1)?.extract()?,
                radians: t.get_item(2)?.extract()?,
            }),
            _ => Err(bad()),
        }
    }
    fn dict_value(p: &PyObject, py: Python<'_>) -> PyResult<PyObject> {
        Ok(p.clone_ref(py))
    }
}

/// `"off"` or `("tentative", confirm_after, max_age)`.
impl Mirror for FeatureValidation {
    type Py = PyObject;
    fn to_py(&self, py: Python<'_>) -> PyResult<PyObject> {
        match *self {
            FeatureValidation::Off => "off".into_py_any(py),
            FeatureValidation::Tentative {
                confirm_after,
                max_age,
            } => ("tentative", confirm_after, max_age).into_py_any(py),
        }
    }
    fn from_py(p: &PyObject, py: Python<'_>) -> PyResult<Self> {
        let b = p.bind(py);
        if b.extract::<String>().is_ok_and(|s| s == "off") {
            return Ok(FeatureValidation::Off);
        }
        match b.extract::<(String, u32, u32)>() {
            Ok((k, confirm_after, max_age)) if k == "tentative" => {
                Ok(FeatureValidation::Tentative {
                    confirm_after,
                    max_age,
                })
            }
            _ => Err(PyValueError::new_err(
                "validation must be 'off' or ('tentative', confirm_after, max_age)",
            )),
        }
    }
    fn dict_value(p: &PyObject, py: Python<'_>) -> PyResult<PyObject> {
        Ok(p.clone_ref(py))
    }
}

/// The Python name of a field: its Rust name, or the alias of a Python keyword.
macro_rules! py_name {
    ($f:ident) => {
        stringify!($f)
    };
    ($f:ident, $alias:literal) => {
        $alias
    };
}

/// A configuration pyclass mirroring a Rust struct. `validate` is an expression of the Rust
/// value `$v` returning `Result<(), fsg_core::ConfigError>`.
macro_rules! config_class {
    (
        $(#[doc = $doc:literal])*
        $py:ident = $name:literal mirrors $rust:ident, validate |$v:ident| $validate:expr;
        { $( $(#[doc = $fdoc:literal])* $f:ident $(as $alias:literal)? : $rt:ty ),* $(,)? }
        $($extra:tt)*
    ) => {
        $(#[doc = $doc])*
        #[pyclass(name = $name, module = "fsgslam._native")]
        pub struct $py {
            $( $(#[doc = $fdoc])* #[pyo3(get, set $(, name = $alias)?)] pub(crate) $f: <$rt as Mirror>::Py, )*
        }

        impl $py {
            /// The Python form of a Rust value.
            pub(crate) fn from_rust(py: Python<'_>, r: &$rust) -> PyResult<Self> {
                Ok($py { $( $f: Mirror::to_py(&r.$f, py)?, )* })
            }
            /// The Rust value (not validated).
            pub(crate) fn to_rust(&self, py: Python<'_>) -> PyResult<$rust> {
                Ok($rust { $( $f: <$rt as Mirror>::from_py(&self.$f, py)?, )* })
            }
            /// The Rust value, validated.
            pub(crate) fn to_valid(&self, py: Python<'_>) -> PyResult<$rust> {
                let $v = self.to_rust(py)?;
                $validate.map_err(config_err)?;
                Ok($v)
            }
            const FIELDS: &'static [&'static str] = &[$(py_name!($f $(, $alias)?)),*];
        }

        impl Mirror for $rust {
            type Py = Py<$py>;
            fn to_py(&self, py: Python<'_>) -> PyResult<Py<$py>> {
                Py::new(py, $py::from_rust(py, self)?)
            }
            fn from_py(p: &Py<$py>, py: Python<'_>) -> PyResult<Self> {
                p.borrow(py).to_rust(py)
            }
            fn dict_value(p: &Py<$py>, py: Python<'_>) -> PyResult<PyObject> {
                Ok(p.borrow(py).to_dict(py)?.into_any().unbind())
            }
        }

        #[pymethods]
        impl $py {
            /// The defaults, with any field given by keyword; validated.
            #[new]
            #[pyo3(signature = (**kwargs))]
            fn py_new(py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                let obj = Bound::new(py, $py::from_rust(py, &<$rust>::default())?)?;
                if let Some(kw) = kwargs {
                    for (k, v) in kw.iter() {
                        let key: String = k.extract()?;
                        if !Self::FIELDS.contains(&key.as_str()) {
                            return Err(PyTypeError::new_err(format!(
                                concat!($name, "() has no field {:?}"), key
                            )));
                        }
                        obj.setattr(key.as_str(), v)?;
                    }
                }
                obj.borrow().to_valid(py)?;
                let r = obj.borrow().to_rust(py)?;
                $py::from_rust(py, &r)
            }

            /// Checks every field; raises ConfigError (or ValueError for a value with no Rust
            /// form).
            fn validate(&self, py: Python<'_>) -> PyResult<()> {
                self.to_valid(py).map(|_| ())
            }

            /// Every field, nested configurations as dicts.
            fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                let d = PyDict::new(py);
                $( d.set_item(py_name!($f $(, $alias)?), <$rt as Mirror>::dict_value(&self.$f, py)?)?; )*
                Ok(d)
            }

            fn __eq__(&self, py: Python<'_>, other: PyRef<'_, Self>) -> PyResult<bool> {
                Ok(self.to_rust(py)? == other.to_rust(py)?)
            }

            fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
                let d = self.to_dict(py)?;
                let parts: Vec<String> = d
                    .iter()
                    .map(|(k, v)| Ok(format!("{}={}", k, v.repr()?)))
                    .collect::<PyResult<_>>()?;
                Ok(format!(concat!($name, "({})"), parts.join(", ")))
            }

            $($extra)*
        }
    };
}
