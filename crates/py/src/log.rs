//! `fourbar.read_log`: our MCAP run logs (read by the application's own reader, `fourbar::log`)
//! into the fields of a `SimResult`, the per-sample records as iterations × samples arrays.

use std::collections::BTreeMap;

use fourbar::config::Config;
use fourbar::log::LogError;
use fourbar::log::read::{ReadOptions, read_log};
use numpy::IntoPyArray;
use numpy::ndarray::Array2;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert::to_py;
use crate::error::{Error, no_panic};

pub(crate) fn log_error(e: LogError) -> Error {
    match e {
        LogError::Io {
            path,
            kind: std::io::ErrorKind::NotFound,
            ..
        } => Error::FileNotFound {
            path: path.display().to_string(),
        },
        LogError::Io { path, message, .. } => Error::Io {
            path: path.display().to_string(),
            message,
        },
        other => Error::Config {
            message: other.to_string(),
        },
    }
}

/// The per-sample fields of the log, in the order they are stored in the result.
const FIELDS: [&str; 16] = [
    "desired_rad",
    "desired_vel_rad_s",
    "reference_rad",
    "measured_rad",
    "measured_vel_rad_s",
    "error_rad",
    "tau_link_nm",
    "tau_motor_nm",
    "correction",
    "acc_ff_rad_s2",
    "p_rad_s2",
    "i_rad_s2",
    "d_rad_s2",
    "u_rad_s2",
    "saturated",
    "t_run_s",
];

fn sample_fields(s: &fourbar::log::SampleRecord) -> [f64; 16] {
    [
        s.desired_rad,
        s.desired_vel_rad_s,
        s.reference_rad,
        s.measured_rad,
        s.measured_vel_rad_s,
        s.error_rad,
        s.tau_link_nm,
        s.tau_motor_nm,
        s.correction,
        s.acc_ff_rad_s2,
        s.p_rad_s2,
        s.i_rad_s2,
        s.d_rad_s2,
        s.u_rad_s2,
        if s.saturated { 1.0 } else { 0.0 },
        s.t_s,
    ]
}

/// Reads the log at `path`; returns the fields of a `SimResult` as a dict.
#[pyfunction]
#[pyo3(signature = (path, samples = true))]
pub fn _read_log<'py>(py: Python<'py>, path: &str, samples: bool) -> PyResult<Bound<'py, PyDict>> {
    let options = ReadOptions {
        samples,
        timing: false,
    };
    let log = py.detach(|| no_panic(|| read_log(path, &options).map_err(log_error)))?;

    // The stored configuration, completed with defaults when it parses as ours.
    let text = log.config_toml.clone().unwrap_or_default();
    let cfg = Config::from_toml_str(&text, path).ok();
    let (config, config_toml) = match &cfg {
        Some(c) => (
            to_py(py, c)?,
            toml::to_string(c).unwrap_or_else(|_| text.clone()),
        ),
        None => {
            let raw = text
                .parse::<toml::Table>()
                .map(toml::Value::Table)
                .unwrap_or_else(|_| toml::Value::Table(toml::Table::new()));
            (to_py(py, &raw)?, text.clone())
        }
    };
    let period_s = cfg.as_ref().map_or(0.001, |c| c.simulation.period_s);

    let its = &log.iterations;
    let d = PyDict::new(py);
    d.set_item("config", config)?;
    d.set_item("config_toml", config_toml)?;
    let col = |f: &dyn Fn(&fourbar::log::IterationRecord) -> f64| {
        its.iter().map(f).collect::<Vec<f64>>().into_pyarray(py)
    };
    d.set_item(
        "iteration",
        its.iter()
            .map(|r| i64::from(r.iteration))
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    d.set_item("rms_rad", col(&|r| r.rms_rad))?;
    d.set_item("max_abs_rad", col(&|r| r.max_abs_rad))?;
    let events: Vec<Bound<'_, PyDict>> = its
        .iter()
        .filter(|r| r.watchdog_event != fourbar::log::WatchdogEvent::None)
        .map(|r| {
            let e = PyDict::new(py);
            e.set_item("iteration", r.iteration)?;
            e.set_item("event", r.watchdog_event.as_str())?;
            Ok(e)
        })
        .collect::<PyResult<_>>()?;
    d.set_item("watchdog_events", PyList::new(py, events)?.to_tuple())?;
    d.set_item("completed_iterations", its.len())?;
    d.set_item("cancelled", !log.finished)?;
    d.set_item("period_s", period_s)?;
    d.set_item("source", path)?;

    let spc_cfg = cfg.as_ref().and_then(|c| {
        fourbar::config::samples_per_cycle(c.trajectory.period_s(), c.simulation.period_s).ok()
    });
    let spc_seen = log.samples.iter().map(|s| s.sample as usize + 1).max();
    let spc = spc_cfg.or(spc_seen).unwrap_or(0);
    d.set_item("samples_per_cycle", spc)?;
    let t: Vec<f64> = (0..spc).map(|i| i as f64 * period_s).collect();
    d.set_item("t_s", t.into_pyarray(py))?;
    if log.samples.is_empty() || spc == 0 {
        d.set_item("series", py.None())?;
        d.set_item("series_iteration", py.None())?;
        d.set_item("desired_rad", py.None())?;
        return Ok(d);
    }
    // One row per iteration with samples (the first, the last and every n-th are logged),
    // in iteration order; a sample lost to a full queue stays NaN.
    let row_of: BTreeMap<u32, usize> = {
        let mut seen: Vec<u32> = log.samples.iter().map(|s| s.iteration).collect();
        seen.sort_unstable();
        seen.dedup();
        seen.into_iter()
            .enumerate()
            .map(|(row, it)| (it, row))
            .collect()
    };
    let rows = row_of.len();
    let mut data: Vec<Vec<f64>> = (0..FIELDS.len())
        .map(|_| vec![f64::NAN; rows * spc])
        .collect();
    for s in &log.samples {
        let (Some(&row), i) = (row_of.get(&s.iteration), s.sample as usize) else {
            continue;
        };
        if i >= spc {
            continue;
        }
        for (column, v) in data.iter_mut().zip(sample_fields(s)) {
            column[row * spc + i] = v;
        }
    }
    let series_its: Vec<i64> = row_of.keys().map(|&k| i64::from(k)).collect();
    d.set_item("series_iteration", series_its.into_pyarray(py))?;
    let series = PyDict::new(py);
    for (name, v) in FIELDS.iter().zip(data) {
        let a = Array2::from_shape_vec((rows, spc), v).map_err(|e| Error::Internal {
            message: e.to_string(),
        })?;
        series.set_item(*name, a.into_pyarray(py))?;
    }
    let desired = series.get_item("desired_rad")?;
    let first_row = match desired {
        Some(a) if rows > 0 => Some(a.get_item(0)?),
        _ => None,
    };
    d.set_item("desired_rad", first_row)?;
    d.set_item("series", series)?;
    Ok(d)
}
