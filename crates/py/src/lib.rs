#![doc = include_str!("../README.md")]

mod analyze;
mod convert;
mod error;
mod identify;
mod log;
mod mechanism;
mod robot;
mod simulate;
mod sweep;
mod trajectory;
pub mod vectorize;

pub use error::Error;

use pyo3::prelude::*;

/// The native module `fourbar._fourbar`; the public API is re-exported by the pure-Python
/// package `fourbar`.
#[pymodule]
#[pyo3(name = "_fourbar")]
fn fourbar_native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<robot::PyRobot>()?;
    m.add_class::<robot::Kinematics>()?;
    m.add_class::<mechanism::PyMechanism>()?;
    m.add_class::<trajectory::PyPoly7>()?;
    m.add_class::<trajectory::PyIlcCycle>()?;
    m.add_class::<trajectory::Setpoints>()?;
    // The `_`-prefixed hooks (used by the package and its benches) are set as attributes, not
    // added: `add_function` would list them in the module's public `__all__`.
    m.setattr("_simulate", wrap_pyfunction!(simulate::_simulate, m)?)?;
    m.setattr("_config", wrap_pyfunction!(simulate::_config, m)?)?;
    m.setattr(
        "_bench_simulate_rust",
        wrap_pyfunction!(simulate::_bench_simulate_rust, m)?,
    )?;
    m.setattr(
        "_thesis_cases",
        wrap_pyfunction!(simulate::_thesis_cases, m)?,
    )?;
    m.setattr("_sweep", wrap_pyfunction!(sweep::_sweep, m)?)?;
    m.setattr("_sweep_info", wrap_pyfunction!(sweep::_sweep_info, m)?)?;
    m.setattr("_sweep_spec", wrap_pyfunction!(sweep::_sweep_spec, m)?)?;
    // The summary columns of a sweep row, in order (`fourbar sweep`'s CSV header after the
    // run and its fields; the last, `rms_rad`, only on request).
    m.setattr(
        "_SWEEP_SUMMARY_COLUMNS",
        fourbar::sweep::SUMMARY_COLUMNS.to_vec(),
    )?;
    m.setattr("_read_log", wrap_pyfunction!(log::_read_log, m)?)?;
    m.setattr("_identify", wrap_pyfunction!(identify::_identify, m)?)?;
    m.setattr("_analyze", wrap_pyfunction!(analyze::_analyze, m)?)?;
    m.setattr(
        "_bench_inverse_dynamics_rust",
        wrap_pyfunction!(robot::_bench_inverse_dynamics_rust, m)?,
    )?;
    m.add(
        "SimulationError",
        m.py().get_type::<error::SimulationError>(),
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add(
        "FourbarModelError",
        m.py().get_type::<error::FourbarModelError>(),
    )?;
    m.add("ConfigError", m.py().get_type::<error::ConfigError>())?;
    Ok(())
}
