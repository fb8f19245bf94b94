//! `fourbar sweep`: a grid or Monte Carlo study of a spec file on all local cores, one CSV row
//! per run, written in run index order as the runs finish.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use fourbar::error::Error;
use fourbar::sweep::{ExecOptions, SUMMARY_COLUMNS, Sweep, SweepRow, all_indices, execute};

/// Arguments of `fourbar sweep`.
#[derive(Debug, Args)]
#[command(
    after_help = "A spec is TOML: an optional [base] configuration layer (the tables of \
a configuration file) and either a [grid] of dotted field names and their values, e.g.\n\n  \
[grid]\n  \"ilc.kp\" = [0.1, 0.2, 0.4]\n  \"controller.model_error.inertia_scale\" = [0.5, 1.0, 1.5]\n\n\
(the cartesian product, the last field varying fastest) or a Monte Carlo sample:\n\n  \
[monte_carlo]\n  n = 200\n  seed = 1\n  [monte_carlo.fields]\n  \
\"ilc.kp\" = { dist = \"uniform\", low = 0.05, high = 0.3 }\n  \
\"simulation.plant.seed\" = { dist = \"uniform_int\", low = 0, high = 1000000 }\n\n\
Distributions: uniform (low, high), normal (mean, std), log_uniform (low, high), uniform_int \
(low, high), choice (values). Rows are written in run order as the runs finish. A run that \
fails is a row with its error; the exit code is 0 unless the spec or the output name is refused \
(2), the output cannot be written (1) or the sweep is interrupted (130). See docs/sweeps.md."
)]
pub struct SweepArgs {
    /// The sweep spec (TOML).
    #[arg(value_name = "SPEC.toml")]
    pub spec: PathBuf,
    /// Where the rows go: a .csv file (Parquet: `python -m fourbar.sweep`).
    #[arg(long, short, value_name = "FILE.csv")]
    pub output: PathBuf,
    /// Worker threads (default: one per core).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Iterations of every run (overrides `simulation.iterations` of the spec's base).
    #[arg(long, value_name = "K")]
    pub iterations: Option<u32>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

fn check_output(path: &Path) -> Result<(), Error> {
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("csv") => Ok(()),
        Some(e) if e.eq_ignore_ascii_case("parquet") => Err(Error::flag(
            "output",
            "this command writes .csv; for Parquet run `python -m fourbar.sweep SPEC.toml \
             --output FILE.parquet` (the Python package, with pandas and pyarrow)",
        )),
        _ => Err(Error::flag(
            "output",
            format!("`{}`: the file name must end in .csv", path.display()),
        )),
    }
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn param_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn record(row: &SweepRow) -> Vec<String> {
    let mut r = Vec::with_capacity(1 + row.params.len() + SUMMARY_COLUMNS.len());
    r.push(row.index.to_string());
    r.extend(row.params.iter().map(param_text));
    r.extend([
        row.completed_iterations.to_string(),
        opt(row.first_rms_rad),
        opt(row.last_rms_rad),
        opt(row.min_rms_rad),
        opt(row.max_abs_rad),
        opt(row.last_over_first),
        opt(row.iterations_to_10x),
        opt(row.iterations_to_100x),
        row.watchdog_events.to_string(),
        opt(row.final_state.map(ilc::LearningState::as_str)),
        row.diverged.to_string(),
        row.error.clone().unwrap_or_default(),
    ]);
    r
}

/// Runs `fourbar sweep`.
///
/// # Errors
/// [`Error::Config`] or [`Error::Io`] for a spec that is refused (before any run), [`Error::Write`]
/// when the output cannot be written, [`Error::Cancelled`] after SIGINT (the rows before the
/// first unfinished run are in the file).
pub fn run(args: &SweepArgs) -> Result<(), Error> {
    check_output(&args.output)?;
    let mut sweep = Sweep::from_file(&args.spec)?;
    if let Some(k) = args.iterations {
        sweep.set_iterations(k)?;
    }
    let write_err = |e: &dyn std::fmt::Display| Error::Write {
        path: args.output.display().to_string(),
        reason: e.to_string(),
    };
    let mut out = csv::Writer::from_path(&args.output).map_err(|e| write_err(&e))?;
    let mut header = vec!["run".to_owned()];
    header.extend(sweep.fields().iter().cloned());
    // The per-iteration RMS is a Python-only column (an array per row).
    header.extend(
        SUMMARY_COLUMNS
            .iter()
            .filter(|c| **c != "rms_rad")
            .map(|c| (*c).to_owned()),
    );
    out.write_record(&header).map_err(|e| write_err(&e))?;
    out.flush().map_err(|e| write_err(&e))?;

    let total = sweep.len() as u64;
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(total);
        b.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} runs {elapsed} (ETA {eta}) {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    };
    let cancel = crate::signal::install_sigint_flag().ok();
    let options = ExecOptions {
        threads: args.threads,
        keep_rms: false,
        cancel: cancel.as_deref(),
    };
    // Rows finish nearly in index order (runs start in that order); one that finishes early
    // waits here for those before it.
    let mut pending: BTreeMap<usize, SweepRow> = BTreeMap::new();
    let mut next = 0_usize;
    let mut failed = 0_usize;
    let mut write_failure: Option<Error> = None;
    let outcome = execute(&sweep, &all_indices(&sweep), &options, |row| {
        if row.error.is_some() {
            failed += 1;
            bar.set_message(format!("{failed} failed"));
        }
        bar.inc(1);
        pending.insert(row.index, row);
        while let Some(row) = pending.remove(&next) {
            next += 1;
            if write_failure.is_none()
                && let Err(e) = out
                    .write_record(record(&row))
                    .and_then(|()| Ok(out.flush()?))
            {
                write_failure = Some(write_err(&e));
            }
        }
    });
    bar.finish_and_clear();
    if let Some(e) = write_failure {
        return Err(e);
    }
    outcome?;
    if failed > 0 {
        eprintln!(
            "{failed} of {total} runs failed (their reasons are in the `error` column of {})",
            args.output.display()
        );
    }
    Ok(())
}
