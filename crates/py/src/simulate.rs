//! `fourbar.simulate`: the experiment runner of the `fourbar` application, configured by a
//! file, a dict and/or per-section keyword arguments, run without the GIL.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use fourbar::config::Config;
use fourbar::runner::{self, IterationMetrics, RunOptions, RunResult, RunSink};
use numpy::IntoPyArray;
use numpy::ndarray::Array2;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};

use crate::convert::{from_py, merge_into, to_py, to_toml};
use crate::error::{Error, no_panic};

/// The configuration sections a keyword argument may name: `Config`'s top-level tables.
fn section_names() -> Vec<String> {
    match to_toml(&Config::default()) {
        Ok(toml::Value::Table(t)) => t.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

pub(crate) fn app_error(e: fourbar::Error) -> Error {
    match e {
        fourbar::Error::Config(mut c) => {
            // A line and column would refer to the merged layers, not to what the caller
            // wrote; the dotted field name is what they need.
            c.line_col = None;
            Error::Config {
                message: c.to_string(),
            }
        }
        fourbar::Error::Io { path, reason } => {
            if std::path::Path::new(&path).exists() {
                Error::Io {
                    path,
                    message: reason,
                }
            } else {
                Error::FileNotFound { path }
            }
        }
        fourbar::Error::Simulation { .. } => Error::Simulation {
            message: e.to_string(),
        },
        other => Error::Internal {
            message: other.to_string(),
        },
    }
}

/// The effective configuration: `config` (None, a dict, or a TOML file path) with every
/// section in `sections` merged over it, deserialised and validated like a file.
pub fn build_config(
    config: Option<&Bound<'_, PyAny>>,
    sections: &Bound<'_, PyDict>,
) -> Result<(Config, String), Error> {
    let py = sections.py();
    let merged = PyDict::new(py);
    let origin = match config {
        None => "simulate() arguments".to_owned(),
        Some(c) => {
            let (layer, origin) = match c.cast::<PyDict>() {
                Ok(d) => (d.clone(), "config dict".to_owned()),
                Err(_) => file_layer(c)?,
            };
            merge_into(&merged, &layer, "")?;
            origin
        }
    };
    let known = section_names();
    for (key, value) in sections.iter() {
        let key: String = key.extract().map_err(|_| Error::Config {
            message: "section names must be strings".to_owned(),
        })?;
        if value.is_none() {
            continue;
        }
        if !known.contains(&key) {
            return Err(Error::Config {
                message: format!(
                    "unknown configuration section `{key}`, expected one of {}",
                    known.join(", ")
                ),
            });
        }
        let section = value.cast::<PyDict>().map_err(|_| Error::Config {
            message: format!("`{key}` must be a dict of that section's fields"),
        })?;
        let over = PyDict::new(py);
        over.set_item(&key, section).map_err(|e| Error::Internal {
            message: format!("cannot merge the configuration: {e}"),
        })?;
        merge_into(&merged, &over, "")?;
    }
    let cfg: Config = from_py(merged.as_any(), &origin)?;
    cfg.validate().map_err(|e| match e {
        fourbar::Error::Config(mut c) => {
            c.origin.clone_from(&origin);
            app_error(fourbar::Error::Config(c))
        }
        other => app_error(other),
    })?;
    // Store the complete effective configuration (every default spelled out).
    let full = toml::to_string(&cfg).map_err(|e| Error::Internal {
        message: format!("cannot format the configuration: {e}"),
    })?;
    Ok((cfg, full))
}

/// The layer of a configuration file named by `path`: its tables as dicts, and its name.
fn file_layer<'py>(path: &Bound<'py, PyAny>) -> Result<(Bound<'py, PyDict>, String), Error> {
    let py = path.py();
    let path: PathBuf = path.extract().map_err(|_| Error::Config {
        message: "config must be None, a dict, or the path of a TOML file".to_owned(),
    })?;
    let shown = path.display().to_string();
    let text = Error::read_text(&path, &shown)?;
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        let e = fourbar::config::toml_error(&text, &shown, &e);
        Error::Config {
            message: e.to_string(),
        }
    })?;
    let layer = to_py(py, &table)
        .and_then(|d| d.cast_into::<PyDict>().map_err(PyErr::from))
        .map_err(|e| Error::Internal {
            message: format!("cannot convert {shown}: {e}"),
        })?;
    Ok((layer, shown))
}

/// Checks for Ctrl-C every [`SIGNAL_CHECK`] or so, within cycles too (re-attaching to the
/// interpreter for a moment), so a long run started from Python stops promptly even when one
/// cycle takes long (many substeps).
struct SignalSink<'a> {
    cancel: &'a AtomicBool,
    interrupted: Option<PyErr>,
    samples: u32,
    last_check: std::time::Instant,
}

/// How often the run asks Python whether a signal arrived.
const SIGNAL_CHECK: std::time::Duration = std::time::Duration::from_millis(20);

impl SignalSink<'_> {
    fn check(&mut self) {
        self.last_check = std::time::Instant::now();
        if self.interrupted.is_none()
            && let Err(e) = Python::attach(|py| py.check_signals())
        {
            self.interrupted = Some(e);
            self.cancel.store(true, Ordering::Relaxed);
        }
    }
}

impl RunSink for SignalSink<'_> {
    fn poll(&mut self) {
        // The clock is read every 16 samples only: a few ns per sample.
        self.samples = self.samples.wrapping_add(1);
        if self.samples % 16 == 0 && self.last_check.elapsed() >= SIGNAL_CHECK {
            self.check();
        }
    }
    fn on_iteration(&mut self, _metrics: &IterationMetrics) {
        self.check();
    }
}

fn run_detached(py: Python<'_>, cfg: &Config, keep_series: bool) -> PyResult<RunResult> {
    let cancel = AtomicBool::new(false);
    let mut sink = SignalSink {
        cancel: &cancel,
        interrupted: None,
        samples: 0,
        last_check: std::time::Instant::now(),
    };
    let options = RunOptions {
        keep_series,
        drop_metrics: false,
        cancel: Some(&cancel),
    };
    let result =
        py.detach(|| no_panic(|| runner::run(cfg, &options, &mut sink).map_err(app_error)));
    if let Some(e) = sink.interrupted {
        return Err(e);
    }
    Ok(result?)
}

fn column<'py>(
    py: Python<'py>,
    metrics: &[IterationMetrics],
    f: impl Fn(&IterationMetrics) -> f64,
) -> Bound<'py, PyAny> {
    metrics
        .iter()
        .map(f)
        .collect::<Vec<_>>()
        .into_pyarray(py)
        .into_any()
}

/// A row-major iterations × samples `Vec` handed to numpy as a 2-D array, without a copy.
fn matrix(
    py: Python<'_>,
    rows: usize,
    cols: usize,
    v: Vec<f64>,
) -> Result<Bound<'_, PyAny>, Error> {
    let a = Array2::from_shape_vec((rows, cols), v).map_err(|e| Error::Internal {
        message: format!("series of the wrong length: {e}"),
    })?;
    Ok(a.into_pyarray(py).into_any())
}

/// The fields of `fourbar.SimResult`, as a dict.
fn result_dict<'py>(
    py: Python<'py>,
    cfg: &Config,
    config_toml: &str,
    r: RunResult,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let m = &r.metrics;
    d.set_item("config", to_py(py, cfg)?)?;
    d.set_item("config_toml", config_toml)?;
    d.set_item(
        "iteration",
        m.iter()
            .map(|x| x.iteration as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    d.set_item("rms_rad", column(py, m, |x| x.rms_rad))?;
    d.set_item("max_abs_rad", column(py, m, |x| x.max_abs_rad))?;
    d.set_item("rms_measured_rad", column(py, m, |x| x.rms_measured_rad))?;
    d.set_item(
        "max_abs_measured_rad",
        column(py, m, |x| x.max_abs_measured_rad),
    )?;
    d.set_item(
        "max_abs_tau_link_nm",
        column(py, m, |x| x.max_abs_tau_link_nm),
    )?;
    d.set_item(
        "max_abs_tau_motor_nm",
        column(py, m, |x| x.max_abs_tau_motor_nm),
    )?;
    d.set_item("rms_correction", column(py, m, |x| x.rms_correction))?;
    d.set_item(
        "saturated_samples",
        m.iter()
            .map(|x| x.saturated_samples as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    let states: Vec<&str> = m.iter().map(|x| x.learning.as_str()).collect();
    d.set_item("learning_state", PyList::new(py, states)?.to_tuple())?;
    let events = r
        .watchdog_events
        .iter()
        .map(|e| to_py(py, e))
        .collect::<PyResult<Vec<_>>>()?;
    d.set_item("watchdog_events", PyList::new(py, events)?.to_tuple())?;
    d.set_item("completed_iterations", r.completed_iterations)?;
    d.set_item("cancelled", r.cancelled)?;
    d.set_item("samples_per_cycle", r.samples_per_cycle)?;
    d.set_item("period_s", cfg.simulation.period_s)?;
    let gains = fourbar::controller::gains_of(cfg);
    let g = PyDict::new(py);
    g.set_item("kp", gains.kp)?;
    g.set_item("ki", gains.ki)?;
    g.set_item("kd", gains.kd)?;
    d.set_item("gains", g)?;
    d.set_item("source", PyString::new(py, "simulate"))?;
    match r.series {
        Some(s) => {
            let (k, n) = (s.iterations, s.samples);
            d.set_item("t_s", s.t_s.into_pyarray(py))?;
            d.set_item("desired_rad", s.desired_rad.into_pyarray(py))?;
            let series = PyDict::new(py);
            for (name, v) in [
                ("theta_rad", s.theta_rad),
                ("theta_d_rad_s", s.theta_d_rad_s),
                ("error_rad", s.error_rad),
                ("reference_rad", s.reference_rad),
                ("correction", s.correction),
                ("tau_link_nm", s.tau_link_nm),
                ("tau_motor_nm", s.tau_motor_nm),
            ] {
                series.set_item(name, matrix(py, k, n, v)?)?;
            }
            d.set_item("series", series)?;
            let its: Vec<i64> = (1..=k as i64).collect();
            d.set_item("series_iteration", its.into_pyarray(py))?;
        }
        None => {
            let ts = cfg.simulation.period_s;
            let t: Vec<f64> = (0..r.samples_per_cycle).map(|i| i as f64 * ts).collect();
            d.set_item("t_s", t.into_pyarray(py))?;
            d.set_item("desired_rad", py.None())?;
            d.set_item("series", py.None())?;
            d.set_item("series_iteration", py.None())?;
        }
    }
    Ok(d)
}

/// Runs the experiment; see `fourbar.simulate` for the arguments. Returns the fields of a
/// `SimResult` as a dict.
#[pyfunction]
#[pyo3(signature = (config = None, sections = None, keep_series = false))]
pub fn _simulate<'py>(
    py: Python<'py>,
    config: Option<&Bound<'py, PyAny>>,
    sections: Option<&Bound<'py, PyDict>>,
    keep_series: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let empty = PyDict::new(py);
    let (cfg, text) = build_config(config, sections.unwrap_or(&empty))?;
    let result = run_detached(py, &cfg, keep_series)?;
    result_dict(py, &cfg, &text, result)
}

/// The effective configuration as ``(dict, toml_text)``, validated, every default filled in.
#[pyfunction]
#[pyo3(signature = (config = None, sections = None))]
pub fn _config<'py>(
    py: Python<'py>,
    config: Option<&Bound<'py, PyAny>>,
    sections: Option<&Bound<'py, PyDict>>,
) -> PyResult<(Bound<'py, PyAny>, String)> {
    let empty = PyDict::new(py);
    let (cfg, text) = build_config(config, sections.unwrap_or(&empty))?;
    Ok((to_py(py, &cfg)?, text))
}

/// `fourbar reproduce`'s thesis cases as `(name, thesis_reference, configuration)`, each
/// configuration the whole effective one (nested dicts) under reproduce's default choices —
/// one definition for the CLI table and the Python figures.
#[pyfunction]
pub fn _thesis_cases(
    py: Python<'_>,
) -> PyResult<Vec<(&'static str, &'static str, Bound<'_, PyAny>)>> {
    let base = Config::default();
    let choices = fourbar::reproduce::Choices::default();
    fourbar::reproduce::CASES
        .iter()
        .map(|case| {
            let cfg = fourbar::reproduce::case_config(&base, case, &choices);
            Ok((case.name, case.thesis, to_py(py, &cfg)?))
        })
        .collect()
}

/// Benchmark helper: runs the same experiment `repeats` times entirely in Rust (no Python
/// objects built) and returns the wall time of each run, s.
#[pyfunction]
#[pyo3(signature = (config = None, sections = None, keep_series = false, repeats = 1))]
pub fn _bench_simulate_rust<'py>(
    py: Python<'py>,
    config: Option<&Bound<'py, PyAny>>,
    sections: Option<&Bound<'py, PyDict>>,
    keep_series: bool,
    repeats: u32,
) -> PyResult<Vec<f64>> {
    let empty = PyDict::new(py);
    let (cfg, _) = build_config(config, sections.unwrap_or(&empty))?;
    let options = RunOptions {
        keep_series,
        ..RunOptions::default()
    };
    let times = py.detach(|| {
        no_panic(|| {
            let mut times = Vec::new();
            for _ in 0..repeats {
                let start = Instant::now();
                let r = runner::run(&cfg, &options, &mut ()).map_err(app_error)?;
                times.push(start.elapsed().as_secs_f64());
                drop(r);
            }
            Ok(times)
        })
    })?;
    Ok(times)
}
