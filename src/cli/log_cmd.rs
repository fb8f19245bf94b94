//! The log subcommands: `fourbar report FILE.mcap` and the hidden `fourbar __log-selftest`.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use clap::Args;

use fourbar::error::Error;
use fourbar::log::{LogError, LoggerOptions, report, selftest};

/// Arguments of `fourbar report`.
#[derive(Debug, Clone, Args)]
pub struct ReportArgs {
    /// The run log (`.mcap`) to summarize.
    pub file: PathBuf,
    /// Show every iteration, not only 1, 2, 5, 10, 20, 50, … and the last.
    #[arg(long)]
    pub all: bool,
    /// Also print the stored configuration text.
    #[arg(long)]
    pub config: bool,
}

/// Arguments of the hidden `fourbar __log-selftest` (crash-safety tests, throughput runs).
#[derive(Debug, Clone, Args)]
pub struct SelftestArgs {
    /// The log file to write.
    #[arg(long)]
    pub path: PathBuf,
    /// How long to log at 1 kHz, s (SIGINT ends it early with a complete file).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Instead of pacing at 1 kHz, push this many samples as fast as the writer takes them and
    /// print the throughput.
    #[arg(long)]
    pub flood: Option<u64>,
    /// Flush period, ms (default: the logger's 500).
    #[arg(long)]
    pub flush_ms: Option<u64>,
    /// Crash-test hook: write each flush page by page, pausing this long before each piece, µs.
    #[arg(long)]
    pub slow_writes_us: Option<u64>,
}

/// A log that cannot be read is bad input (exit code 2); one that cannot be written, a failure
/// while running (1).
fn to_error(e: &LogError, reading: bool) -> Error {
    let path = e
        .path()
        .map_or_else(|| "log".to_string(), |p| p.display().to_string());
    // The application's error already says "cannot read"/"cannot write".
    let reason = e.reason();
    if reading {
        Error::Io { path, reason }
    } else {
        Error::Write { path, reason }
    }
}

fn stdout_error(e: &std::io::Error) -> Error {
    Error::Write {
        path: "stdout".into(),
        reason: e.to_string(),
    }
}

/// Runs `fourbar report`.
///
/// # Errors
/// [`Error::Io`] (exit code 2) naming the file when the log cannot be read, is not a run log of a
/// format this version reads, or is damaged (then after printing what precedes the damage).
pub fn run_report(args: &ReportArgs) -> Result<(), Error> {
    let report = report::summarize(&args.file).map_err(|e| to_error(&e, true))?;
    let mut out = std::io::stdout().lock();
    report
        .print(&mut out, args.all)
        .map_err(|e| stdout_error(&e))?;
    if args.config {
        let text = report.log.config_toml.as_deref().unwrap_or("");
        writeln!(out, "--- stored configuration ---\n{text}").map_err(|e| stdout_error(&e))?;
    }
    // A damaged log is bad input even when what precedes the damage could be shown.
    if let Some(reason) = &report.log.truncated {
        out.flush().map_err(|e| stdout_error(&e))?;
        return Err(Error::Io {
            path: args.file.display().to_string(),
            reason: format!("damaged log ({reason}); shown above: what precedes the damage"),
        });
    }
    Ok(())
}

/// Runs `fourbar __log-selftest`.
///
/// # Errors
/// [`Error::Write`] when the log cannot be written.
pub fn run_selftest(args: &SelftestArgs) -> Result<(), Error> {
    let mut out = std::io::stdout().lock();
    if let Some(n) = args.flood {
        let f = selftest::flood(&args.path, n).map_err(|e| to_error(&e, false))?;
        let per_s = f.log.messages as f64 / f.wall_s;
        writeln!(
            out,
            "{} sample records: push {:.1} ns each; written in {:.3} s = {per_s:.0} messages/s, \
             {:.1} MB/s of file, {:.1} bytes/record, {} dropped",
            f.log.messages,
            f.push_ns,
            f.wall_s,
            f.log.bytes as f64 / f.wall_s / 1e6,
            f.log.bytes as f64 / f.log.messages.max(1) as f64,
            f.log.dropped
        )
        .map_err(|e| stdout_error(&e))?;
        return Ok(());
    }
    let mut options = LoggerOptions::default();
    if let Some(ms) = args.flush_ms {
        options.flush_period = Duration::from_millis(ms);
    }
    options.slow_writes = args.slow_writes_us.map(Duration::from_micros);
    let stop = crate::signal::install_sigint_flag().map_err(|e| to_error(&e, false))?;
    selftest::run_with(&args.path, args.seconds, options, &stop, &mut out)
        .map_err(|e| to_error(&e, false))?;
    Ok(())
}
