//! Python bindings of fsgslam (`fsgslam._native`). They only convert and validate: every
//! algorithm lives in fsg-core (and fsg-sim, fsg-io).

#![deny(missing_docs)]

use pyo3::prelude::*;

mod config;
mod convert;
mod errors;
mod grid;
mod pipeline;
mod sensor;

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    config::register(m)?;
    m.add_class::<sensor::PySensorModel>()?;
    m.add_class::<grid::PyFuzzyGrid>()?;
    pipeline::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
