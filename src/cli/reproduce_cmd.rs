//! `fourbar reproduce`: the thesis's chapter-5 cases as a markdown table, then the "beyond the
//! thesis" comparison of learning laws.

use std::path::PathBuf;

use clap::Args;
use fourbar_core::Integrator;

use super::parse_enum;
use fourbar::config::{Derivative, Injection, Operation, Timing};
use fourbar::error::Error;
use fourbar::reproduce::{Choices, beyond_markdown, markdown, run_all, run_beyond};

/// Arguments of `fourbar reproduce`. The defaults are the stated choices; the flags exist to
/// show how each unstated choice changes the verdicts, not to tune them.
#[derive(Debug, Default, Args)]
pub struct ReproduceArgs {
    /// Base configuration (robot, trajectory, controller); the cases set the rest.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Iterations per case, in both tables (the thesis: 200).
    #[arg(long)]
    pub iterations: Option<u32>,
    /// Injection: serial_position (default), serial_full or parallel_torque.
    #[arg(long, value_parser = parse_enum::<Injection>)]
    pub injection: Option<Injection>,
    /// PD derivative (default backward_difference).
    #[arg(long, value_parser = parse_enum::<Derivative>)]
    pub derivative: Option<Derivative>,
    /// Timing (default continuous).
    #[arg(long, value_parser = parse_enum::<Timing>)]
    pub timing: Option<Timing>,
    /// Integrator (default rk8).
    #[arg(long, value_parser = parse_enum::<Integrator>)]
    pub integrator: Option<Integrator>,
    /// Operation (default continuous).
    #[arg(long, value_parser = parse_enum::<Operation>)]
    pub operation: Option<Operation>,
    /// Only the thesis's cases (skip the "beyond the thesis" table).
    #[arg(long)]
    pub thesis_only: bool,
    /// Also write the markdown tables to this file.
    #[arg(long, value_name = "FILE")]
    pub output: Option<PathBuf>,
}

/// Runs `fourbar reproduce`.
///
/// # Errors
/// Configuration or write errors (a diverging case is a result, not an error).
pub fn run(args: &ReproduceArgs) -> Result<(), Error> {
    let base = super::load_config(args.config.as_deref())?;
    if let Some(path) = &args.output {
        super::check_output(path)?;
    }
    let d = Choices::default();
    let choices = Choices {
        injection: args.injection.unwrap_or(d.injection),
        derivative: args.derivative.unwrap_or(d.derivative),
        timing: args.timing.unwrap_or(d.timing),
        integrator: args.integrator.unwrap_or(d.integrator),
        operation: args.operation.unwrap_or(d.operation),
        iterations: args.iterations.unwrap_or(d.iterations),
    };
    let results = run_all(&base, &choices)?;
    let mut text = markdown(&results, &choices);
    if !args.thesis_only {
        let beyond = run_beyond(&base, choices.iterations)?;
        text.push('\n');
        text.push_str(&beyond_markdown(&beyond, &base, choices.iterations));
    }
    super::out(&text)?;
    if let Some(path) = &args.output {
        super::write_file(path, &text)?;
        super::out(format_args!("\nwrote {}\n", path.display()))?;
    }
    Ok(())
}
