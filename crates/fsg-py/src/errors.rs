//! The exception hierarchy: `FsgError` ⊃ `ConfigError` (a parameter out of its domain),
//! `InputError` (data refused: a scan, a stamp, a file). Wrong shapes and dtypes of numpy
//! arguments raise the built-in `ValueError`.

use pyo3::prelude::*;

pyo3::create_exception!(
    _native,
    FsgError,
    pyo3::exceptions::PyException,
    "Base class of fsgslam errors."
);
pyo3::create_exception!(
    _native,
    ConfigError,
    FsgError,
    "A parameter out of its domain."
);
pyo3::create_exception!(
    _native,
    InputError,
    FsgError,
    "Input data refused: a scan, a time stamp, a pose, a log or relations file."
);

/// A configuration error of fsg-core.
pub(crate) fn config_err(e: fsg_core::ConfigError) -> PyErr {
    ConfigError::new_err(e.to_string())
}

/// Any refused input.
pub(crate) fn input_err(e: impl std::fmt::Display) -> PyErr {
    InputError::new_err(e.to_string())
}

/// A refused input whose error has causes: the message, then each cause (`outer: inner`).
pub(crate) fn input_err_with_causes(e: &dyn std::error::Error) -> PyErr {
    InputError::new_err(fsg_core::error_with_causes(e))
}

/// Registers the exceptions.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    for (name, t) in [
        ("FsgError", py.get_type::<FsgError>()),
        ("ConfigError", py.get_type::<ConfigError>()),
        ("InputError", py.get_type::<InputError>()),
    ] {
        // Tracebacks name the module the user imports, not the crate's `_native`.
        t.setattr("__module__", "fsgslam")?;
        m.add(name, t)?;
    }
    Ok(())
}
