//! `fourbar simulate` (and `fourbar` without arguments): the ILC experiment on the simulated
//! robot, with a progress bar, a summary table, an optional metrics CSV and an MCAP log.

use std::fmt::Write as _;
use std::path::PathBuf;

use indicatif::{ProgressBar, ProgressStyle};

use fourbar::config::describe;
use fourbar::error::Error;
use fourbar::log::{Logger, RunInfo as LogRunInfo};
use fourbar::runner::{IterationMetrics, RunOptions, RunResult, TABLE_ITERATIONS};
use fourbar_core::Model;

mod args;
mod output;
mod progress;

pub use args::{SimulateArgs, effective_config};
use output::MetricsCsv;
pub use output::{METRICS_CSV_HEADER, metrics_csv, metrics_csv_row, summary_table};
use progress::{PLOT_ITERATIONS, Progress};

/// Runs `fourbar simulate`.
///
/// # Errors
/// Configuration, simulation or write errors; [`Error::Cancelled`] after SIGINT (the table,
/// CSV and log of the completed iterations are still written).
pub fn run(args: &SimulateArgs) -> Result<(), Error> {
    let cfg = effective_config(args)?;
    // Import the mechanism file (if any) before anything is written: a bad file is refused
    // with its line and reason, and no empty log is left behind.
    let (plant_model, controller_model) = fourbar::models::plant_and_controller(&cfg)?;
    let iterations = u64::from(cfg.simulation.iterations);
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(iterations);
        b.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} iterations {elapsed} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    };
    let cancel = crate::signal::install_sigint_flag().ok();
    let options = RunOptions {
        cancel: cancel.as_deref(),
        // The table and the CSV take the metrics as they come: memory stays flat in K.
        drop_metrics: true,
        ..RunOptions::default()
    };
    // Outputs are checked (and opened) before anything is computed.
    let csv = args
        .metrics_csv
        .as_deref()
        .map(MetricsCsv::create)
        .transpose()?;
    let pace = match (args.realtime_factor, &args.foxglove) {
        (Some(f), _) if !(f.is_finite() && f > 0.0) => {
            return Err(Error::flag(
                "realtime-factor",
                format!("must be a positive number (robot seconds per wall second), got {f}"),
            ));
        }
        (Some(f), _) => Some(f),
        (None, Some(_)) => Some(1.0),
        (None, None) => None,
    };
    // The server starts before the log, so a bad or busy address leaves no log behind.
    let live = args
        .foxglove
        .as_deref()
        .map(|addr| start_live(addr, "fourbar simulate"))
        .transpose()?;
    let (logger, sender) = if cfg.log.enabled {
        let path = log_path(&cfg.log.directory);
        create_log_dir(&cfg.log.directory)?;
        let config_toml = toml::to_string(&cfg).unwrap_or_default();
        let info = LogRunInfo::new("simulate").with("summary", describe(&cfg));
        let scene = fourbar::log::scene::source_for(&plant_model, &cfg);
        let (logger, tx) = Logger::create_live(
            &path,
            &config_toml,
            &info,
            fourbar::log::LoggerOptions {
                compress: !args.log_uncompressed,
                // Reproducible by rerunning: the OS's write-back suffices.
                sync_on_close: false,
                ..fourbar::log::LoggerOptions::default()
            },
            Some(scene),
            live.as_ref(),
        )
        .map_err(|e| Error::Write {
            path: path.display().to_string(),
            reason: e.reason(),
        })?;
        (Some(logger), Some(tx))
    } else {
        (None, None)
    };
    let mut progress = Progress {
        bar,
        first_rms: 1.0,
        first_max: 1.0,
        log: sender,
        per_sample: cfg.log.per_sample,
        ratio: plant_model.transmission_ratio(),
        cycle_s: cfg.trajectory.period_s(),
        every: cfg.log.sample_every_iterations.max(1) as usize,
        iterations: cfg.simulation.iterations as usize,
        table: Vec::with_capacity(TABLE_ITERATIONS.len() + 1),
        last: None,
        csv,
        plot_rms: Vec::new(),
        pace: pace.map(|f| (std::time::Instant::now(), f)),
    };
    eprintln!("{}", prototype::error::readable(&describe(&cfg)));
    let outcome = fourbar::runner::run_with_models(
        &cfg,
        plant_model,
        controller_model,
        &options,
        &mut progress,
    );
    progress.bar.finish_and_clear();
    // Close the log whatever happened, so the file is complete.
    drop(progress.log.take());
    let log_stats = match logger {
        Some(l) => {
            let path = l.path().to_path_buf();
            let stats = l.finish().map_err(|e| Error::Write {
                path: path.display().to_string(),
                reason: e.reason(),
            })?;
            Some((path, stats))
        }
        None => None,
    };
    let csv = progress.csv.take().map(MetricsCsv::finish);
    let result = outcome?;
    let mut table = std::mem::take(&mut progress.table);
    if let Some(last) = progress.last
        && table.last().is_none_or(|t| t.iteration != last.iteration)
    {
        table.push(last);
    }
    report(&table, &progress.plot_rms, &result)?;
    if let Some(csv) = csv {
        super::out(format_args!("metrics: {}\n", csv?.display()))?;
    }
    if let Some((path, stats)) = log_stats {
        // Display only: precision loss above 2^52 bytes is irrelevant.
        let mb = stats.bytes as f64 / 1e6;
        super::out(format_args!(
            "log: {} ({} messages, {} dropped, {mb:.1} MB)\n",
            path.display(),
            stats.messages,
            stats.dropped,
        ))?;
        if let Some(l) = &live {
            super::out(format_args!(
                "live: {} messages to subscribed clients on ws://{}\n",
                stats.live_published,
                l.local_addr()
            ))?;
        }
    }
    if let Some(l) = live {
        l.stop();
    }
    if result.cancelled {
        return Err(Error::Cancelled {
            completed: result.completed_iterations,
        });
    }
    Ok(())
}

/// Starts the live server of `--foxglove ADDR` and says where it listens.
///
/// # Errors
/// An address that is not one, or cannot be served (in use, not this host's): bad input.
pub fn start_live(addr: &str, name: &str) -> Result<fourbar::log::live::LiveServer, Error> {
    let live = fourbar::log::live::LiveServer::start(addr, name)
        .map_err(|r| Error::flag("foxglove", r))?;
    eprintln!(
        "live: Foxglove WebSocket on ws://{} (open it in Foxglove or Lichtblick)",
        live.local_addr()
    );
    Ok(live)
}

/// A fresh log path under `dir`: `simulate-<UTC time>-<pid>.mcap`.
fn log_path(dir: &str) -> PathBuf {
    PathBuf::from(dir).join(format!(
        "simulate-{}-{}.mcap",
        fourbar::log::report::utc_file_stamp_now(),
        std::process::id()
    ))
}

/// Creates the log directory; a path that exists but is not a directory is named as such
/// (`create_dir_all` would only say "File exists").
///
/// # Errors
/// [`Error::Write`] naming the directory.
pub fn create_log_dir(dir: &str) -> Result<(), Error> {
    let p = std::path::Path::new(dir);
    if p.exists() && !p.is_dir() {
        return Err(Error::Write {
            path: dir.to_owned(),
            reason: "not a directory (the log directory must be one)".to_owned(),
        });
    }
    std::fs::create_dir_all(p).map_err(|e| Error::Write {
        path: dir.to_owned(),
        reason: e.to_string(),
    })
}

fn report(table: &[IterationMetrics], rms: &[f64], result: &RunResult) -> Result<(), Error> {
    let mut text = summary_table(table);
    // The plot only for a person at a terminal (not in pipes, files or dumb terminals), and
    // only when every iteration's RMS was kept (see `PLOT_ITERATIONS`).
    if std::io::IsTerminal::is_terminal(&std::io::stdout())
        && std::env::var("TERM").is_ok_and(|t| t != "dumb")
        && rms.len() < PLOT_ITERATIONS
    {
        text.push_str(&fourbar::log::report::rms_plot(rms, 60, 8));
    }
    for e in &result.watchdog_events {
        let _ = writeln!(
            text,
            "watchdog at iteration {}: {:?}; {:?} (restored iteration {})",
            e.iteration + 1,
            e.trigger,
            e.action,
            e.restored_iteration + 1
        );
    }
    super::out(text)
}
