//! `fourbar inverse-dynamics`: the torque one ILC cycle needs (the data of the thesis's Fig 5.4).

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;

use clap::Args;
use fourbar_core::{FourBarModel, Model, Trajectory};

use super::Output;
use crate::config::{Config, samples_per_cycle};
use crate::error::{ConfigError, Error};

/// Arguments of `fourbar inverse-dynamics`.
#[derive(Debug, Default, Args)]
pub struct InverseDynamicsArgs {
    /// Configuration file (robot and trajectory sections are used).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Sample period, s (default: simulation.period_s of the configuration, 0.001).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub period_s: Option<f64>,
    /// Where the CSV goes: a file, or `-` for stdout (the default; the peaks then go to stderr).
    #[arg(long, value_name = "FILE|-")]
    pub output: Option<Output>,
}

/// One row of the inverse-dynamics table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InverseDynamicsRow {
    /// Time in the cycle, s.
    pub t_s: f64,
    /// θ1, rad.
    pub theta1_rad: f64,
    /// θ̇1, rad/s.
    pub theta1d_rad_s: f64,
    /// θ̈1, rad/s².
    pub theta1dd_rad_s2: f64,
    /// θ2 (relative to link 1), rad.
    pub theta2_rad: f64,
    /// θ3 (absolute), rad.
    pub theta3_rad: f64,
    /// Link-side torque, N·m.
    pub tau_link_nm: f64,
    /// Motor-side torque, N·m.
    pub tau_motor_nm: f64,
}

/// The inverse dynamics of one cycle of `cfg.trajectory` for `cfg.robot`, sampled every
/// `period_s`.
///
/// # Errors
/// [`Error::Config`] for an invalid robot or period; [`Error::Simulation`] if the model cannot
/// be evaluated along the cycle.
pub fn inverse_dynamics(cfg: &Config, period_s: f64) -> Result<Vec<InverseDynamicsRow>, Error> {
    let bad = |reason: String| {
        Error::Config(ConfigError {
            origin: "--period-s".to_owned(),
            field: String::new(),
            line_col: None,
            reason,
        })
    };
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(bad(format!("the period must be > 0 s, got {period_s}")));
    }
    let n = samples_per_cycle(cfg.trajectory.period_s(), period_s).map_err(bad)?;
    let model = FourBarModel::new(cfg.robot).map_err(|e| {
        Error::Config(ConfigError {
            origin: String::new(),
            field: "robot".to_owned(),
            line_col: None,
            reason: e.to_string(),
        })
    })?;
    let mut rows = Vec::with_capacity(n + 1);
    for i in 0..=n {
        #[allow(clippy::cast_precision_loss)]
        let t_s = i as f64 * period_s;
        let fail = |source| Error::Simulation {
            iteration: 0,
            sample: i,
            source,
        };
        // The last row closes the cycle at t = T (the start of the next one).
        let sp = if i == n {
            cfg.trajectory.sample(0.0)
        } else {
            cfg.trajectory.sample(t_s)
        };
        let pos = model.kinematics(sp.pos_rad).map_err(fail)?;
        let tau = model
            .inverse_dynamics(sp.pos_rad, sp.vel_rad_s, sp.acc_rad_s2)
            .map_err(fail)?;
        rows.push(InverseDynamicsRow {
            t_s,
            theta1_rad: sp.pos_rad,
            theta1d_rad_s: sp.vel_rad_s,
            theta1dd_rad_s2: sp.acc_rad_s2,
            theta2_rad: pos.theta2_rad,
            theta3_rad: pos.theta3_rad,
            tau_link_nm: tau,
            tau_motor_nm: model.motor_torque_nm(tau),
        });
    }
    Ok(rows)
}

/// The CSV text of `rows`, header `t,theta1,theta1d,theta1dd,theta2,theta3,tau_link,tau_motor`.
#[must_use]
pub fn to_csv(rows: &[InverseDynamicsRow]) -> String {
    let mut s = String::with_capacity(rows.len() * 160);
    s.push_str("t,theta1,theta1d,theta1dd,theta2,theta3,tau_link,tau_motor\n");
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{}",
            r.t_s,
            r.theta1_rad,
            r.theta1d_rad_s,
            r.theta1dd_rad_s2,
            r.theta2_rad,
            r.theta3_rad,
            r.tau_link_nm,
            r.tau_motor_nm
        );
    }
    s
}

/// Runs `fourbar inverse-dynamics`.
///
/// # Errors
/// Configuration, model or write errors.
pub fn run(args: &InverseDynamicsArgs) -> Result<(), Error> {
    let cfg = super::load_config(args.config.as_deref())?;
    let period_s = args.period_s.unwrap_or(cfg.simulation.period_s);
    let rows = inverse_dynamics(&cfg, period_s)?;
    let csv = to_csv(&rows);
    let peak =
        |f: fn(&InverseDynamicsRow) -> f64| rows.iter().map(|r| f(r).abs()).fold(0.0, f64::max);
    let summary = format!(
        "peak |tau_link| = {:.6} N·m, peak |tau_motor| = {:.6} N·m ({} samples, period {period_s} s)",
        peak(|r| r.tau_link_nm),
        peak(|r| r.tau_motor_nm),
        rows.len()
    );
    match args.output.clone().unwrap_or(Output::Stdout) {
        Output::Stdout => {
            let mut out = std::io::stdout().lock();
            out.write_all(csv.as_bytes())
                .and_then(|()| out.flush())
                .map_err(|e| Error::Write {
                    path: "stdout".to_owned(),
                    reason: e.to_string(),
                })?;
            eprintln!("{summary}");
        }
        Output::File(path) => {
            super::write_file(&path, &csv)?;
            println!("{summary}");
            println!("wrote {}", path.display());
        }
    }
    Ok(())
}
