//! `fourbar.analyze`: the convergence analysis of `fourbar analyze`, configured like
//! `fourbar.simulate`, returned as nested Python data plus the text report.

use fourbar::analysis::{AnalysisOptions, analyze};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::to_py;
use crate::error::{Error, no_panic};
use crate::simulate::{app_error, build_config};

/// Runs the analysis; returns `(report dict, text report, effective config TOML)`.
#[pyfunction]
#[pyo3(signature = (
    config = None,
    sections = None,
    stride_samples = 10,
    norm_iterations = 100,
    radius_iterations = 400,
    predict_iterations = None,
))]
pub fn _analyze<'py>(
    py: Python<'py>,
    config: Option<&Bound<'py, PyAny>>,
    sections: Option<&Bound<'py, PyDict>>,
    stride_samples: usize,
    norm_iterations: usize,
    radius_iterations: usize,
    predict_iterations: Option<usize>,
) -> PyResult<(Bound<'py, PyAny>, String, String)> {
    if stride_samples == 0 {
        return Err(Error::Config {
            message: "stride_samples must be >= 1".to_owned(),
        }
        .into());
    }
    let empty = PyDict::new(py);
    let (cfg, text) = build_config(config, sections.unwrap_or(&empty))?;
    let options = AnalysisOptions {
        stride_samples,
        norm_iterations,
        radius_iterations,
        predict_iterations,
    };
    let (value, report) = py.detach(|| {
        no_panic(|| {
            let a = analyze(&cfg, &options).map_err(app_error)?;
            let report = a.text();
            Ok((a, report))
        })
    })?;
    Ok((to_py(py, &value)?, report, text))
}
