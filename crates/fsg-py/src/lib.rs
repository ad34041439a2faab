//! Python bindings of fsgslam (`fsgslam._native`). They only convert and validate: every
//! algorithm lives in fsg-core (and fsg-sim, fsg-io).

#![deny(missing_docs)]

use pyo3::prelude::*;

mod config;
mod convert;
mod errors;
mod grid;
mod io;
mod localize;
mod pipeline;
mod sensor;
mod sim;
mod stages;

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    config::register(m)?;
    m.add_class::<sensor::PySensorModel>()?;
    m.add_function(wrap_pyfunction!(sensor::range_mode_covering, m)?)?;
    m.add_class::<grid::PyFuzzyGrid>()?;
    pipeline::register(m)?;
    m.add_class::<stages::PyMatch>()?;
    m.add_function(wrap_pyfunction!(stages::extract_segments, m)?)?;
    m.add_function(wrap_pyfunction!(stages::match_scans, m)?)?;
    m.add_class::<io::PyScanRecord>()?;
    m.add_class::<io::PyOdomRecord>()?;
    m.add_class::<io::PyLogReader>()?;
    m.add_function(wrap_pyfunction!(io::read_log, m)?)?;
    m.add_class::<io::PyScanReader>()?;
    m.add_function(wrap_pyfunction!(io::read_scans, m)?)?;
    m.add_class::<io::PyPreparedLog>()?;
    m.add_function(wrap_pyfunction!(io::prepare_log, m)?)?;
    m.add_function(wrap_pyfunction!(io::scan_rate_hz, m)?)?;
    m.add_class::<io::PyRangeModeInference>()?;
    m.add_function(wrap_pyfunction!(io::infer_range_mode, m)?)?;
    m.add("RANGE_PROBE_SCANS", fsg_io::rangemode::PROBE_SCANS)?;
    m.add_function(wrap_pyfunction!(io::measure_range_noise, m)?)?;
    m.add("NOISE_PROBE_SCANS", fsg_io::noise::PROBE_SCANS)?;
    m.add_function(wrap_pyfunction!(io::relations_error, m)?)?;
    m.add_function(wrap_pyfunction!(io::write_tum, m)?)?;
    m.add_function(wrap_pyfunction!(io::read_tum, m)?)?;
    m.add_function(wrap_pyfunction!(io::write_mcap_scans, m)?)?;
    m.add_class::<localize::PyLocalizer>()?;
    m.add_class::<localize::PyLocalizeResult>()?;
    m.add_class::<sim::PyFrame>()?;
    m.add_class::<sim::PySimulation>()?;
    m.add_function(wrap_pyfunction!(sim::scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(sim::simulate, m)?)?;
    let systems: Vec<&str> = fsg_core::System::ALL.iter().map(|s| s.name()).collect();
    m.add("SYSTEMS", pyo3::types::PyTuple::new(m.py(), systems)?)?;
    m.add("DEFAULT_SYSTEM", fsg_core::System::default().name())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
