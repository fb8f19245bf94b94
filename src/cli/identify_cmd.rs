//! `fourbar identify LOG.mcap`: the robot's base dynamic parameters from a run log, and
//! `fourbar trajectory --exciting`: an exciting trajectory for such a run.

use std::path::{Path, PathBuf};

use clap::Args;

use fourbar::config::Config;
use fourbar::error::{ConfigError, Error};
use fourbar::identify::{self, IdentifyError, Options, exciting};
use fourbar::log::read::{ReadOptions, read_log};
use fourbar_core::trajectory::{CycleShape, IlcCycle};

/// Arguments of `fourbar identify`.
#[derive(Debug, Clone, Args)]
pub struct IdentifyArgs {
    /// The run log (`.mcap`), written with `log.per_sample = true`.
    pub file: PathBuf,
    /// Write the identified robot as a configuration file (`[robot]` and an exact controller
    /// model) that `simulate --config` and `run --config` read.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// −3 dB frequency of the zero-phase Butterworth low-pass on angle and torque, Hz.
    #[arg(long, default_value_t = Options::default().cutoff_hz)]
    pub cutoff_hz: f64,
    /// Keep every n-th sample after filtering (0: about twice the cutoff).
    #[arg(long, default_value_t = 0)]
    pub decimation: usize,
}

/// Arguments of `fourbar trajectory`.
#[derive(Debug, Clone, Args)]
pub struct TrajectoryArgs {
    /// Optimise an exciting trajectory for identification (the only kind so far).
    #[arg(long, required = true)]
    pub exciting: bool,
    /// The configuration: its robot gives the torque, its trajectory the period
    /// (4·dwell + 2·move) and θ0, its torque limit (controller's, else the plant motor's,
    /// else 0.512 N·m link side, the thesis motor's nominal torque through the 1:4 pulley).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Lowest angle, rad (default θ0 − π/2).
    #[arg(long, allow_hyphen_values = true)]
    pub theta_min_rad: Option<f64>,
    /// Highest angle, rad (default θ0 + π/2).
    #[arg(long, allow_hyphen_values = true)]
    pub theta_max_rad: Option<f64>,
    /// Seed of the random search.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

fn bad(path: &Path, e: &IdentifyError) -> Error {
    Error::Config(ConfigError {
        origin: path.display().to_string(),
        field: String::new(),
        line_col: None,
        reason: e.to_string(),
    })
}

/// Runs `fourbar identify`.
///
/// # Errors
/// Exit code 2 for a log that cannot be read or identified from, 1 when the output cannot be
/// written.
pub fn run(a: &IdentifyArgs) -> Result<(), Error> {
    let log = read_log(
        &a.file,
        &ReadOptions {
            samples: true,
            timing: false,
        },
    )
    .map_err(|e| Error::Io {
        path: a.file.display().to_string(),
        reason: e.reason(),
    })?;
    let origin = format!("{} (stored configuration)", a.file.display());
    let cfg = match &log.config_toml {
        Some(text) => Config::from_toml_str(text, &origin)?,
        None => Config::default(),
    };
    let options = Options {
        cutoff_hz: a.cutoff_hz,
        decimation: a.decimation,
        ..Options::default()
    };
    let id = identify::identify(&log.samples, &cfg, &options).map_err(|e| bad(&a.file, &e))?;
    print!("{}", identify::report(&id));
    if let Some(out) = &a.output {
        let text = identify::robot_toml(&id, &a.file.display().to_string());
        std::fs::write(out, text).map_err(|e| Error::Write {
            path: out.display().to_string(),
            reason: e.to_string(),
        })?;
        println!("robot: {}", out.display());
    }
    Ok(())
}

/// Runs `fourbar trajectory --exciting`: prints the `[trajectory]` table to paste.
///
/// # Errors
/// Exit code 2 for a configuration or limits that leave no feasible trajectory.
pub fn run_trajectory(a: &TrajectoryArgs) -> Result<(), Error> {
    let cfg = match &a.config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    let tr = cfg.trajectory;
    let ratio = cfg.robot.transmission_ratio;
    let torque_limit_link_nm = cfg.torque_limit_link_nm(ratio);
    let half = core::f64::consts::FRAC_PI_2;
    let limits = exciting::Limits {
        period_s: tr.period_s(),
        theta0_rad: tr.theta0_rad,
        theta_min_rad: a.theta_min_rad.unwrap_or(tr.theta0_rad - half),
        theta_max_rad: a.theta_max_rad.unwrap_or(tr.theta0_rad + half),
        torque_limit_link_nm,
    };
    let origin = a
        .config
        .as_ref()
        .map_or_else(|| "trajectory".to_owned(), |p| p.display().to_string());
    let ex =
        exciting::optimise(&cfg.robot, &limits, a.seed).map_err(|e| bad(Path::new(&origin), &e))?;
    let out = IlcCycle {
        shape: CycleShape::Exciting,
        exciting: ex.series,
        ..tr
    };
    #[derive(serde::Serialize)]
    struct File {
        trajectory: IlcCycle,
    }
    println!(
        "# exciting trajectory: condition number {:.2} of the base regressor, peak link torque \
         {:.4} N·m (limit {:.4}), θ in [{:.4}, {:.4}] rad, period {} s",
        ex.condition_number,
        ex.peak_torque_link_nm,
        torque_limit_link_nm,
        ex.range_rad.0,
        ex.range_rad.1,
        limits.period_s
    );
    print!(
        "{}",
        toml::to_string(&File { trajectory: out }).unwrap_or_default()
    );
    Ok(())
}
