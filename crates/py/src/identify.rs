//! `fourbar.identify`: the base dynamic parameters from a run log (`fourbar::identify`), as
//! numpy arrays and plain values for the `Identification` dataclass.

use fourbar::config::Config;
use fourbar::identify::{self, Options};
use fourbar::log::read::{ReadOptions, read_log};
use numpy::IntoPyArray;
use numpy::ndarray::Array2;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::to_py;
use crate::error::{Error, no_panic};

/// Identifies from the log at `path`; returns the fields of an `Identification` as a dict.
#[pyfunction]
#[pyo3(signature = (path, cutoff_hz = 10.0, decimation = 0))]
pub fn _identify<'py>(
    py: Python<'py>,
    path: &str,
    cutoff_hz: f64,
    decimation: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let id = py.detach(|| {
        no_panic(|| {
            let log = read_log(
                path,
                &ReadOptions {
                    samples: true,
                    timing: false,
                },
            )
            .map_err(crate::log::log_error)?;
            let cfg = match &log.config_toml {
                Some(text) => Config::from_toml_str(text, path).map_err(|e| Error::Config {
                    message: e.to_string(),
                })?,
                None => Config::default(),
            };
            let options = Options {
                cutoff_hz,
                decimation,
                ..Options::default()
            };
            identify::identify(&log.samples, &cfg, &options).map_err(|e| Error::Config {
                message: format!("{path}: {e}"),
            })
        })
    })?;
    let p = id.estimate.len();
    let d = PyDict::new(py);
    d.set_item("names", id.names.clone())?;
    d.set_item(
        "units",
        id.units.iter().map(|u| (*u).to_owned()).collect::<Vec<_>>(),
    )?;
    d.set_item("estimate", id.estimate.clone().into_pyarray(py))?;
    d.set_item("std_dev", id.std_dev.clone().into_pyarray(py))?;
    let cov = Array2::from_shape_fn((p, p), |(i, j)| id.covariance[(i, j)]);
    d.set_item("covariance", cov.into_pyarray(py))?;
    d.set_item("reference", id.reference.clone().into_pyarray(py))?;
    d.set_item("condition_number", id.condition_number)?;
    d.set_item("residual_rms_nm", id.residual_rms_nm)?;
    d.set_item("rows", id.rows)?;
    d.set_item("segments", id.segments)?;
    d.set_item("decimation", id.decimation)?;
    d.set_item("warnings", id.warnings.clone())?;
    d.set_item("robot", to_py(py, &id.robot)?)?;
    d.set_item("robot_toml", identify::robot_toml(&id, path))?;
    d.set_item("t_s", id.fit.t_s.clone().into_pyarray(py))?;
    d.set_item("measured_nm", id.fit.measured_nm.clone().into_pyarray(py))?;
    d.set_item("predicted_nm", id.fit.predicted_nm.clone().into_pyarray(py))?;
    Ok(d)
}
