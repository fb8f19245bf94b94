//! `fourbar analyze`: the same flags as `fourbar simulate` (the configuration is shared), plus
//! the analysis's own options.

use clap::Args;

use crate::cli::simulate::{SimulateArgs, effective_config};
use fourbar::analysis::{AnalysisOptions, analyze_cancellable};
use fourbar::error::Error;

/// Arguments of `fourbar analyze`.
#[derive(Debug, Default, Args)]
pub struct AnalyzeArgs {
    /// The experiment, as for `fourbar simulate` (`--iterations` sets how many iterations the
    /// linear prediction runs; the log and CSV flags are ignored).
    #[command(flatten)]
    pub experiment: SimulateArgs,
    /// Print the report as JSON (with the per-frequency rows) instead of text.
    #[arg(long)]
    pub json: bool,
    /// Evaluate the frozen-coefficient transfer function at every N-th sample of the cycle.
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub stride: usize,
    /// Power iterations for the 2-norm.
    #[arg(long, value_name = "N", default_value_t = 100)]
    pub norm_iterations: usize,
    /// Power iterations for spectral-radius estimates.
    #[arg(long, value_name = "N", default_value_t = 400)]
    pub radius_iterations: usize,
}

/// Runs `fourbar analyze`.
///
/// # Errors
/// An invalid configuration ([`Error::Config`], exit code 2) or a nominal cycle that cannot be
/// simulated.
pub fn run(args: &AnalyzeArgs) -> Result<(), Error> {
    let cfg = effective_config(&args.experiment)?;
    let options = AnalysisOptions {
        stride_samples: args.stride,
        norm_iterations: args.norm_iterations,
        radius_iterations: args.radius_iterations,
        predict_iterations: None,
    };
    let cancel = crate::signal::install_sigint_flag().ok();
    let report = analyze_cancellable(&cfg, &options, cancel.as_deref())?;
    if args.json {
        crate::cli::out(format_args!("{}\n", report.json()?))
    } else {
        crate::cli::out(report.text())
    }
}
