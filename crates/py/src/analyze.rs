//! `fourbar.analyze`: the convergence analysis of `fourbar analyze`, configured like
//! `fourbar.simulate`, returned as nested Python data plus the text report.

use fourbar::analysis::{AnalysisOptions, analyze};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyList, PyString};

use crate::error::{Error, no_panic};
use crate::simulate::{app_error, build_config};

/// JSON value → Python object. `null` (an absent `Option`, or a non-finite float, which
/// serde_json cannot write) becomes `None`; the array properties of `fourbar.Analysis` turn it
/// into NaN.
fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        serde_json::Value::Null => py.None().into_bound(py),
        serde_json::Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        serde_json::Value::Number(n) => match n.as_i64() {
            Some(i) => i.into_pyobject(py)?.into_any(),
            None => PyFloat::new(py, n.as_f64().unwrap_or(f64::NAN)).into_any(),
        },
        serde_json::Value::String(s) => PyString::new(py, s).into_any(),
        serde_json::Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| json_to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        serde_json::Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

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
            let v = serde_json::to_value(&a).map_err(|e| Error::Internal {
                message: format!("cannot serialise the analysis: {e}"),
            })?;
            Ok((v, a.text()))
        })
    })?;
    Ok((json_to_py(py, &value)?, report, text))
}
