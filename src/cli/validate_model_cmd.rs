//! `fourbar validate-model FILE`: the command-line side of [`prototype::validate`].

use std::path::PathBuf;

use clap::Args;
use fourbar_core::Model;

use prototype::ImportError;
use prototype::validate::{SampleError, ValidateOptions, ValidationReport, against_thesis_robot};

/// Arguments of `fourbar validate-model`.
#[derive(Clone, Debug, Args)]
pub struct ValidateModelArgs {
    /// Mechanism file: URDF (`<robot>`, with `<loop_closure>`) or MJCF (`<mujoco>`).
    #[arg(value_name = "FILE")]
    pub file: PathBuf,
    /// Largest allowed |τ_imported − τ_hand| along the thesis cycle, N·m (link side).
    #[arg(long, value_name = "NM", default_value_t = 1e-9)]
    pub tolerance_nm: f64,
    /// Sample period along the cycle, s.
    #[arg(long, value_name = "S", default_value_t = 1e-3)]
    pub period_s: f64,
    /// Write both torques and their difference as CSV (thesis Fig 2.11–2.12) to FILE, or `-`
    /// for standard output.
    #[arg(long, value_name = "FILE|-")]
    pub csv: Option<PathBuf>,
}

/// Why `validate-model` did not pass.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CliError {
    /// The file could not be imported (exit code 2: bad input).
    #[error("{0}")]
    Import(#[source] ImportError),
    /// A bad option value (exit code 2).
    #[error("--{flag}: {reason}")]
    BadOption {
        /// The option.
        flag: &'static str,
        /// Why.
        reason: String,
    },
    /// A model failed along the cycle (exit code 1).
    #[error("validation failed: {0}")]
    Sample(#[source] SampleError),
    /// The models disagree beyond the tolerance (exit code 1).
    #[error("{}", mismatch_message(.0))]
    Mismatch(Box<ValidationReport>),
    /// The CSV could not be written (exit code 1).
    #[error("{path}: cannot write: {reason}")]
    Write {
        /// The file.
        path: String,
        /// The operating system's reason.
        reason: String,
    },
}

impl CliError {
    /// Process exit code: 2 for bad input, 1 for a failed validation or write.
    #[must_use]
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Import(_) | Self::BadOption { .. } => 2,
            Self::Sample(_) | Self::Mismatch(_) | Self::Write { .. } => 1,
        }
    }
}

/// The message of [`CliError::Mismatch`].
fn mismatch_message(r: &ValidationReport) -> String {
    if r.ratios_agree() {
        format!(
            "VALIDATION FAILED: the imported and hand-derived torques differ by up to \
             {:e} N·m at t = {} s, beyond the tolerance {:e} N·m",
            r.max_abs_difference_nm, r.at_t_s, r.tolerance_nm
        )
    } else {
        format!(
            "VALIDATION FAILED: transmission ratio {} in the file, {} in the \
             hand-derived model (torque difference up to {:e} N·m)",
            r.imported_ratio, r.hand_ratio, r.max_abs_difference_nm
        )
    }
}

impl From<ImportError> for CliError {
    fn from(e: ImportError) -> Self {
        Self::Import(e)
    }
}

/// The summary printed by `validate-model`.
#[must_use]
pub fn summary(file: &str, model: &prototype::PlanarModel, report: &ValidationReport) -> String {
    let input = model.joint_name(model.input_joint()).unwrap_or("?");
    format!(
        "imported model: {file} ({} movable joints, input \"{input}\", transmission ratio {})\n\
         hand-derived model: FourBarModel, thesis Table 2.1 (transmission ratio {})\n\
         thesis cycle: {} samples\n\
         peak |tau_link|: imported {:.9} N·m, hand-derived {:.9} N·m\n\
         max |difference|: {:e} N·m at t = {} s (tolerance {:e} N·m)\n\
         {}",
        model.joint_count(),
        model.transmission_ratio(),
        report.hand_ratio,
        report.samples.len(),
        report.peak_imported_nm,
        report.peak_hand_nm,
        report.max_abs_difference_nm,
        report.at_t_s,
        report.tolerance_nm,
        if report.passed() { "PASS" } else { "FAIL" }
    )
}

/// Writes to standard output; a failed write (`> /dev/full`) is an error, not a panic.
fn out(text: &str) -> Result<(), CliError> {
    use std::io::Write as _;
    let mut o = std::io::stdout().lock();
    o.write_all(text.as_bytes())
        .and_then(|()| o.flush())
        .map_err(|e| CliError::Write {
            path: "stdout".to_owned(),
            reason: e.to_string(),
        })
}

/// Runs `fourbar validate-model`: imports the file, compares, writes the CSV if asked, prints
/// the summary to standard output (standard error when the CSV goes to standard output).
///
/// # Errors
/// See [`CliError`]; [`CliError::exit_code`] gives the process status.
pub fn run(args: &ValidateModelArgs) -> Result<ValidationReport, CliError> {
    if !(args.tolerance_nm.is_finite() && args.tolerance_nm >= 0.0) {
        return Err(CliError::BadOption {
            flag: "tolerance-nm",
            reason: format!("must be a non-negative number, got {}", args.tolerance_nm),
        });
    }
    if !(args.period_s.is_finite() && args.period_s > 0.0) {
        return Err(CliError::BadOption {
            flag: "period-s",
            reason: format!("must be > 0, got {}", args.period_s),
        });
    }
    let options = ValidateOptions {
        tolerance_nm: args.tolerance_nm,
        period_s: args.period_s,
        ..ValidateOptions::default()
    };
    let samples = options.cycle.period_s() / args.period_s;
    if samples > prototype::validate::MAX_SAMPLES as f64 {
        return Err(CliError::BadOption {
            flag: "period-s",
            reason: format!(
                "{} s gives {samples:.3e} samples along the {} s cycle; at most {}",
                args.period_s,
                options.cycle.period_s(),
                prototype::validate::MAX_SAMPLES
            ),
        });
    }
    let model = prototype::load(&args.file).map_err(CliError::Import)?;
    let report = against_thesis_robot(&model, &options).map_err(CliError::Sample)?;
    let text = summary(&args.file.display().to_string(), &model, &report);
    match &args.csv {
        Some(path) if path.as_os_str() == "-" => {
            out(&report.to_csv())?;
            eprintln!("{text}");
        }
        Some(path) => {
            std::fs::write(path, report.to_csv()).map_err(|e| CliError::Write {
                path: path.display().to_string(),
                reason: e.to_string(),
            })?;
            out(&format!("{text}\n"))?;
        }
        None => out(&format!("{text}\n"))?,
    }
    if report.passed() {
        Ok(report)
    } else {
        Err(CliError::Mismatch(Box::new(report)))
    }
}
