//! `fourbar.sweep`'s native half: a spec (dict) checked once, and the runs of a list of
//! indices executed on a pool of threads without the GIL, returned as columns.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use fourbar::sweep::{ExecOptions, Sweep, SweepRow, SweepSpec, execute};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert::{from_py, to_py};
use crate::error::{Error, no_panic};
use crate::simulate::app_error;

fn config_error(e: fourbar::Error) -> Error {
    match e {
        // Keep the line and column: they refer to the spec file the caller wrote.
        fourbar::Error::Config(c) => Error::Config {
            message: c.to_string(),
        },
        other => app_error(other),
    }
}

fn checked(spec: &Bound<'_, PyAny>, origin: &str, iterations: Option<u32>) -> Result<Sweep, Error> {
    let spec: SweepSpec = from_py(spec, origin)?;
    let mut sweep = Sweep::new(spec, origin).map_err(config_error)?;
    if let Some(k) = iterations {
        sweep.set_iterations(k).map_err(config_error)?;
    }
    Ok(sweep)
}

/// A spec file as the dict `_sweep` takes (relative `base.model.file` resolved).
#[pyfunction]
pub fn _sweep_spec(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyAny>> {
    let spec = fourbar::sweep::read_spec(&path).map_err(config_error)?;
    to_py(py, &spec)
}

/// Checks a spec: `(number of runs, swept field names)`.
#[pyfunction]
#[pyo3(signature = (spec, origin = "sweep spec", iterations = None))]
pub fn _sweep_info(
    spec: &Bound<'_, PyAny>,
    origin: &str,
    iterations: Option<u32>,
) -> PyResult<(usize, Vec<String>)> {
    let sweep = checked(spec, origin, iterations)?;
    Ok((sweep.len(), sweep.fields().to_vec()))
}

/// How often the executor asks Python whether a signal arrived.
const SIGNAL_CHECK: std::time::Duration = std::time::Duration::from_millis(50);

/// Runs `indices` (all runs if None) of a spec on `threads` threads (None: one per core) and
/// returns the rows, sorted by index, as a dict of columns.
#[pyfunction]
#[pyo3(signature = (spec, indices = None, origin = "sweep spec", iterations = None, threads = None, keep_rms = false))]
pub fn _sweep<'py>(
    py: Python<'py>,
    spec: &Bound<'py, PyAny>,
    indices: Option<Vec<usize>>,
    origin: &str,
    iterations: Option<u32>,
    threads: Option<usize>,
    keep_rms: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let sweep = checked(spec, origin, iterations)?;
    let indices = indices.unwrap_or_else(|| fourbar::sweep::all_indices(&sweep));
    let cancel = AtomicBool::new(false);
    let mut interrupted: Option<PyErr> = None;
    let mut rows: Vec<SweepRow> = Vec::with_capacity(indices.len());
    let outcome = py.detach(|| {
        no_panic(|| {
            let options = ExecOptions {
                threads,
                keep_rms,
                cancel: Some(&cancel),
            };
            let mut last_check = std::time::Instant::now();
            execute(&sweep, &indices, &options, |row| {
                rows.push(row);
                if last_check.elapsed() >= SIGNAL_CHECK {
                    last_check = std::time::Instant::now();
                    if interrupted.is_none()
                        && let Err(e) = Python::attach(|py| py.check_signals())
                    {
                        interrupted = Some(e);
                        cancel.store(true, Ordering::Relaxed);
                    }
                }
            })
            .map_err(config_error)
        })
    });
    if let Some(e) = interrupted {
        return Err(e);
    }
    outcome?;
    rows.sort_by_key(|r| r.index);
    columns(py, &sweep, rows)
}

fn floats<'py>(
    py: Python<'py>,
    rows: &[SweepRow],
    f: impl Fn(&SweepRow) -> Option<f64>,
) -> Bound<'py, PyAny> {
    rows.iter()
        .map(|r| f(r).unwrap_or(f64::NAN))
        .collect::<Vec<_>>()
        .into_pyarray(py)
        .into_any()
}

fn ints<'py>(
    py: Python<'py>,
    rows: &[SweepRow],
    f: impl Fn(&SweepRow) -> usize,
) -> Bound<'py, PyAny> {
    rows.iter()
        .map(|r| i64::try_from(f(r)).unwrap_or(i64::MAX))
        .collect::<Vec<_>>()
        .into_pyarray(py)
        .into_any()
}

fn columns<'py>(
    py: Python<'py>,
    sweep: &Sweep,
    rows: Vec<SweepRow>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("fields", sweep.fields().to_vec())?;
    d.set_item("index", ints(py, &rows, |r| r.index))?;
    let params = PyList::empty(py);
    for k in 0..sweep.fields().len() {
        let column = PyList::empty(py);
        for r in &rows {
            match r.params.get(k) {
                Some(v) => column.append(to_py(py, v)?)?,
                None => column.append(py.None())?,
            }
        }
        params.append(column)?;
    }
    d.set_item("params", params)?;
    d.set_item(
        "completed_iterations",
        ints(py, &rows, |r| r.completed_iterations),
    )?;
    d.set_item("first_rms_rad", floats(py, &rows, |r| r.first_rms_rad))?;
    d.set_item("last_rms_rad", floats(py, &rows, |r| r.last_rms_rad))?;
    d.set_item("min_rms_rad", floats(py, &rows, |r| r.min_rms_rad))?;
    d.set_item("max_abs_rad", floats(py, &rows, |r| r.max_abs_rad))?;
    d.set_item("last_over_first", floats(py, &rows, |r| r.last_over_first))?;
    let opt_ints = |f: fn(&SweepRow) -> Option<usize>| rows.iter().map(f).collect::<Vec<_>>();
    d.set_item("iterations_to_10x", opt_ints(|r| r.iterations_to_10x))?;
    d.set_item("iterations_to_100x", opt_ints(|r| r.iterations_to_100x))?;
    d.set_item("watchdog_events", ints(py, &rows, |r| r.watchdog_events))?;
    d.set_item(
        "final_state",
        rows.iter()
            .map(|r| r.final_state.map(ilc::LearningState::as_str))
            .collect::<Vec<_>>(),
    )?;
    d.set_item(
        "diverged",
        rows.iter()
            .map(|r| r.diverged)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    d.set_item(
        "error",
        rows.iter().map(|r| r.error.clone()).collect::<Vec<_>>(),
    )?;
    if rows.iter().any(|r| r.rms_rad.is_some()) {
        let rms = PyList::empty(py);
        for r in rows {
            rms.append(r.rms_rad.unwrap_or_default().into_pyarray(py))?;
        }
        d.set_item("rms_rad", rms)?;
    }
    Ok(d)
}
