//! The `fourbar` command line (clap derive). Each subcommand lives in its own module with its
//! argument struct and a `run` function; adding one is one [`Command`] variant and one match arm
//! in [`run`].

use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand};
use serde::de::DeserializeOwned;

use fourbar::config::Config;
use fourbar::error::Error;

pub mod analyze_cmd;
pub mod config_cmd;
pub mod identify_cmd;
pub mod inverse_dynamics;
pub mod log_cmd;
pub mod reproduce_cmd;
pub mod simulate;
pub mod sweep_cmd;
pub mod validate_model_cmd;
pub mod virtual_drive_cmd;

/// Model-based and learning control of a four-bar parallel robot.
#[derive(Debug, Parser)]
#[command(name = "fourbar", version, about, long_about = None)]
pub struct Cli {
    /// What to do; without one, `simulate` with the defaults (the thesis scenario).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands.
// Parsed once per process: the size of the largest variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the ILC experiment on the simulated robot (the default).
    Simulate(simulate::SimulateArgs),
    /// Write the inverse dynamics of one ILC cycle as CSV (the thesis's Fig 5.4).
    InverseDynamics(inverse_dynamics::InverseDynamicsArgs),
    /// Print the configuration as commented TOML (the defaults, or a file's effective values).
    Config(config_cmd::ConfigArgs),
    /// Predict convergence of a learning law from the closed loop linearised along the cycle.
    Analyze(analyze_cmd::AnalyzeArgs),
    /// Run the thesis's cases (chapter 5) and the "beyond the thesis" comparison of learning
    /// laws, as markdown tables.
    Reproduce(reproduce_cmd::ReproduceArgs),
    /// Run the ILC cycles in real time: simulated plant, EtherCAT drive, or virtual drive.
    Run(crate::rt::cli::RunArgs),
    /// Serve the virtual EtherCAT servo drive on a network interface (needs CAP_NET_RAW).
    VirtualDrive(virtual_drive_cmd::VirtualDriveArgs),
    /// Print the per-iteration summary, stored configuration and drop count of a run log.
    Report(log_cmd::ReportArgs),
    /// Identify the robot's base dynamic parameters from a run log (per-sample records).
    Identify(identify_cmd::IdentifyArgs),
    /// Design a trajectory: `--exciting` optimises one for identification.
    Trajectory(identify_cmd::TrajectoryArgs),
    /// Compare a model built from a URDF/MJCF file with the hand-derived four-bar along the
    /// thesis cycle (thesis 2.6, Fig 2.11–2.12); fails (exit code 1) beyond the tolerance.
    ValidateModel(validate_model_cmd::ValidateModelArgs),
    /// Run a grid or Monte Carlo study of a spec on all cores, one CSV row per run.
    Sweep(sweep_cmd::SweepArgs),
    /// Log a paced test load (crash-safety tests, throughput runs).
    #[command(name = "__log-selftest", hide = true)]
    LogSelftest(log_cmd::SelftestArgs),
}

/// Why a command failed: the application's error, or a `validate-model` that did not pass.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// Configuration, input, simulation, drive or write errors.
    #[error(transparent)]
    App(Error),
    /// `validate-model`: a bad file or option, or models that disagree.
    #[error(transparent)]
    ValidateModel(validate_model_cmd::CliError),
}

impl CommandError {
    /// The process exit code: [`Error::exit_code`], or [`validate_model_cmd::CliError::exit_code`].
    #[must_use]
    pub fn exit_code(&self) -> i32 {
        match self {
            Self::App(e) => e.exit_code(),
            Self::ValidateModel(e) => i32::from(e.exit_code()),
        }
    }
}

impl From<Error> for CommandError {
    fn from(e: Error) -> Self {
        Self::App(e)
    }
}

/// Runs a parsed command line.
///
/// # Errors
/// Whatever the subcommand fails with; [`CommandError::exit_code`] maps it to the process
/// status.
pub fn run(cli: Cli) -> Result<(), CommandError> {
    let outcome = match cli.command {
        None => simulate::run(&simulate::SimulateArgs::default()),
        Some(Command::Simulate(a)) => simulate::run(&a),
        Some(Command::InverseDynamics(a)) => inverse_dynamics::run(&a),
        Some(Command::Config(a)) => config_cmd::run(&a),
        Some(Command::Analyze(a)) => analyze_cmd::run(&a),
        Some(Command::Reproduce(a)) => reproduce_cmd::run(&a),
        Some(Command::Run(a)) => crate::rt::cli::run(&a),
        Some(Command::VirtualDrive(a)) => virtual_drive_cmd::run(&a),
        Some(Command::Report(a)) => log_cmd::run_report(&a),
        Some(Command::Identify(a)) => identify_cmd::run(&a),
        Some(Command::Trajectory(a)) => identify_cmd::run_trajectory(&a),
        Some(Command::Sweep(a)) => sweep_cmd::run(&a),
        Some(Command::LogSelftest(a)) => log_cmd::run_selftest(&a),
        Some(Command::ValidateModel(a)) => {
            return validate_model_cmd::run(&a)
                .map(drop)
                .map_err(CommandError::ValidateModel);
        }
    };
    outcome.map_err(CommandError::App)
}

/// The configuration of `--config FILE`, or the defaults.
///
/// # Errors
/// As [`Config::from_file`].
pub fn load_config(path: Option<&Path>) -> Result<Config, Error> {
    match path {
        Some(p) => Config::from_file(p),
        None => Ok(Config::default()),
    }
}

/// A clap value parser for any unit-variant enum of the configuration, by its file spelling
/// (`--timing continuous`, `--injection serial_full`).
///
/// # Errors
/// A message listing what was expected.
pub fn parse_enum<T: DeserializeOwned>(s: &str) -> Result<T, String> {
    T::deserialize(serde::de::value::StrDeserializer::<serde::de::value::Error>::new(s))
        .map_err(|e| e.to_string())
}

/// Where an output goes: a file, or stdout for `-`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Output {
    /// Standard output.
    Stdout,
    /// A file.
    File(PathBuf),
}

impl std::str::FromStr for Output {
    type Err = std::convert::Infallible;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(if s == "-" {
            Self::Stdout
        } else {
            Self::File(PathBuf::from(s))
        })
    }
}

/// Writes `text` to standard output and flushes it: a full disk or closed pipe behind stdout
/// (`> /dev/full`) is an [`Error::Write`], not a panic as with `print!`.
///
/// # Errors
/// [`Error::Write`] naming standard output.
pub fn out(text: impl std::fmt::Display) -> Result<(), Error> {
    use std::io::Write as _;
    let mut o = std::io::stdout().lock();
    write!(o, "{text}")
        .and_then(|()| o.flush())
        .map_err(|e| Error::Write {
            path: "stdout".to_owned(),
            reason: e.to_string(),
        })
}

/// Checks, before any computing, that `path` can be written: not a directory, its directory
/// creatable, the file openable for writing (it is created, not truncated).
///
/// # Errors
/// [`Error::Write`] naming the path and why.
pub fn check_output(path: &Path) -> Result<(), Error> {
    if path.is_dir() {
        return Err(Error::Write {
            path: path.display().to_string(),
            reason: "is a directory (name a file)".to_owned(),
        });
    }
    if let Some(dir) = path.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).map_err(|e| Error::Write {
            path: dir.display().to_string(),
            reason: e.to_string(),
        })?;
    }
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .map(drop)
        .map_err(|e| Error::Write {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
}

/// Writes `text` to a file, mapping the failure to [`Error::Write`].
///
/// # Errors
/// [`Error::Write`] naming the file.
pub fn write_file(path: &Path, text: &str) -> Result<(), Error> {
    if let Some(dir) = path.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).map_err(|e| Error::Write {
            path: dir.display().to_string(),
            reason: e.to_string(),
        })?;
    }
    std::fs::write(path, text).map_err(|e| Error::Write {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}
