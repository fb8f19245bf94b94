//! `fourbar report FILE.mcap`: the per-iteration summary of a run log, printed back.
//!
//! A damaged log is still summarized up to the damage, with a warning line; the command then
//! fails with exit code 2 (see `cli.rs`), as for any bad input.

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use super::LogError;
use super::read::{ReadOptions, RunLog, read_log};
use super::records::IterationRecord;

/// What `fourbar report` prints, gathered from one log.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// The log read (metrics only: no samples or timing).
    pub log: RunLog,
}

/// Reads the metadata and iteration metrics of `path`.
pub fn summarize(path: impl AsRef<Path>) -> Result<Report, LogError> {
    Ok(Report {
        log: read_log(path, &ReadOptions::metrics_only())?,
    })
}

/// The iterations the short table shows: 1, 2, 5, 10, 20, 50, … and the last one.
pub fn is_headline_iteration(iteration: u32, last: u32) -> bool {
    if iteration == last {
        return true;
    }
    let mut decade = 1_u32;
    loop {
        if [decade, 2 * decade, 5 * decade].contains(&iteration) {
            return true;
        }
        match decade.checked_mul(10) {
            Some(d) if d <= iteration => decade = d,
            _ => return false,
        }
    }
}

/// Unix seconds as `YYYY-MM-DDTHH:MM:SSZ` (`?` outside jiff's years −9999..=9999).
pub fn utc_stamp(unix_s: i64) -> String {
    jiff::Timestamp::from_second(unix_s).map_or_else(|_| "?".to_string(), |t| t.to_string())
}

/// The current UTC time as `YYYYMMDDTHHMMSSZ`, for log file names.
pub fn utc_file_stamp_now() -> String {
    file_stamp(jiff::Timestamp::now())
}

fn file_stamp(t: jiff::Timestamp) -> String {
    t.strftime("%Y%m%dT%H%M%SZ").to_string()
}

fn config_summary(text: &str) -> String {
    let lines = text.lines().count();
    match text.parse::<toml::Table>() {
        Ok(table) => {
            // Sorted, so the summary does not depend on whether toml's `preserve_order`
            // feature is on (Cargo unifies it in from the Python binding).
            let mut entries: Vec<_> = table.iter().collect();
            entries.sort_by(|a, b| a.0.cmp(b.0));
            let keys: Vec<String> = entries
                .into_iter()
                .map(|(k, v)| {
                    if v.is_table() {
                        format!("[{k}]")
                    } else {
                        k.clone()
                    }
                })
                .collect();
            if keys.is_empty() {
                format!("{lines} lines, empty")
            } else {
                format!("{lines} lines: {}", keys.join(" "))
            }
        }
        Err(_) => format!("{lines} lines (not valid TOML)"),
    }
}

/// Scientific notation with a signed two-digit exponent (`1.2346e-03`), as C's `%e` prints it;
/// Rust's `{:e}` would print `1.2346e-3`.
pub fn sci(x: f64, digits: usize) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let s = format!("{x:.digits$e}");
    match s.split_once('e') {
        Some((mantissa, exp)) => {
            let (sign, digits) = exp.strip_prefix('-').map_or(("+", exp), |d| ("-", d));
            format!("{mantissa}e{sign}{digits:0>2}")
        }
        None => s,
    }
}

fn row(out: &mut impl Write, r: &IterationRecord) -> io::Result<()> {
    writeln!(
        out,
        "{:>9}  {:>12}  {:>12}  {:>10}  {:>10}  {}",
        r.iteration,
        sci(r.rms_rad, 4),
        sci(r.max_abs_rad, 4),
        sci(r.rms_ratio, 3),
        sci(r.max_ratio, 3),
        r.watchdog_event.as_str()
    )
}

impl Report {
    /// The log file.
    pub fn path(&self) -> &PathBuf {
        &self.log.path
    }

    /// Prints the report: run description, completeness and drops, configuration summary, message
    /// counts, then the iteration table (headline iterations, or every one with `all`; any
    /// iteration where the watchdog acted is always shown).
    pub fn print(&self, out: &mut impl Write, all: bool) -> io::Result<()> {
        let log = &self.log;
        let get = |k: &str| log.run.get(k).map(String::as_str).unwrap_or("?");
        writeln!(out, "log {}", log.path.display())?;
        let started = log
            .run
            .get("started_unix_s")
            .and_then(|s| s.parse::<i64>().ok())
            .map_or_else(|| "?".to_string(), utc_stamp);
        writeln!(
            out,
            "  run: `{}`, fourbar {}, log format {}, started {started}",
            get("command"),
            get("fourbar_version"),
            get("log_format")
        )?;
        match (&log.summary, log.dropped()) {
            (Some(s), dropped) => writeln!(
                out,
                "  finished cleanly: {} messages, {} dropped, {} s of logging",
                s.get("messages").map(String::as_str).unwrap_or("?"),
                dropped.map_or_else(|| "?".to_string(), |d| d.to_string()),
                s.get("wall_s").map(String::as_str).unwrap_or("?"),
            )?,
            (None, dropped) => writeln!(
                out,
                "  NOT finished (the run was killed or is still running): data up to the last \
                 flush; {} dropped as of then",
                dropped.map_or_else(|| "?".to_string(), |d| d.to_string()),
            )?,
        }
        if let Some(stop) = &log.stop {
            let get = |k: &str| stop.get(k).map(String::as_str).unwrap_or("?");
            writeln!(
                out,
                "  stop: {} ({} cycles, {} stale, {} overruns); drive safe: {}",
                match get("reason") {
                    "" => get("outcome").to_owned(),
                    r => format!("{}: {r}", get("outcome")),
                },
                get("cycles"),
                get("stale_cycles"),
                get("overruns"),
                get("drive_safe")
            )?;
            for line in get("drive_report").lines() {
                writeln!(out, "    {line}")?;
            }
        }
        if let Some(reason) = &log.truncated {
            writeln!(
                out,
                "  warning: the file is damaged past some point ({reason}); shown: what precedes it"
            )?;
        }
        match &log.config_toml {
            Some(text) => writeln!(out, "  config: {}", config_summary(text))?,
            None => writeln!(out, "  config: none stored")?,
        }
        let counts: Vec<String> = log
            .message_counts
            .iter()
            .map(|(t, n)| format!("{t} {n}"))
            .collect();
        writeln!(out, "  messages: {}", counts.join(", "))?;
        if log.iterations.is_empty() {
            writeln!(out, "  no iterations logged")?;
            return Ok(());
        }
        writeln!(
            out,
            "{:>9}  {:>12}  {:>12}  {:>10}  {:>10}  watchdog",
            "iteration", "rms_rad", "max_abs_rad", "rms_ratio", "max_ratio"
        )?;
        let last = log.iterations.last().map_or(0, |r| r.iteration);
        for r in &log.iterations {
            if all
                || is_headline_iteration(r.iteration, last)
                || r.watchdog_event != super::WatchdogEvent::None
            {
                row(out, r)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headline_iterations() {
        let shown: Vec<u32> = (1..=1000)
            .filter(|&i| is_headline_iteration(i, 1000))
            .collect();
        assert_eq!(shown, [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000].to_vec());
        let shown: Vec<u32> = (1..=37).filter(|&i| is_headline_iteration(i, 37)).collect();
        assert_eq!(shown, [1, 2, 5, 10, 20, 37].to_vec());
    }

    #[test]
    fn scientific_notation() {
        assert_eq!(sci(1.0, 4), "1.0000e+00");
        assert_eq!(sci(0.00123456, 4), "1.2346e-03");
        assert_eq!(sci(-2.5e12, 2), "-2.50e+12");
        assert_eq!(sci(1e-100, 1), "1.0e-100");
        assert_eq!(sci(0.0, 3), "0.000e+00");
        assert_eq!(sci(f64::NAN, 3), "NaN");
    }

    #[test]
    fn utc_stamps() {
        // Known instants: the epoch, 2000-02-29 (leap day), 2026-12-13 11:49:13.
        assert_eq!(utc_stamp(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc_stamp(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc_stamp(1_797_162_553), "2026-12-13T11:49:13Z");
        assert_eq!(utc_stamp(-1), "1969-12-31T23:59:59Z");
        assert_eq!(utc_stamp(i64::MAX), "?");
        let t = jiff::Timestamp::constant(1_797_162_553, 0);
        assert_eq!(file_stamp(t), "20261213T114913Z");
    }

    #[test]
    fn config_summaries() {
        assert_eq!(
            config_summary("seed = 3\n[robot]\nm1_kg = 1.0\n"),
            "3 lines: [robot] seed"
        );
        assert_eq!(config_summary("= nope"), "1 lines (not valid TOML)");
    }
}

/// A small text plot of the RMS error per iteration on a log scale (decades on the left,
/// iterations along the bottom), `height` rows by at most `width` columns; each column shows
/// the largest RMS of the iterations it covers. Empty if there is nothing finite and positive.
#[must_use]
pub fn rms_plot(rms_rad: &[f64], width: usize, height: usize) -> String {
    use std::fmt::Write as _;
    let logs: Vec<f64> = rms_rad
        .iter()
        .map(|&r| {
            if r > 0.0 && r.is_finite() {
                r.log10()
            } else {
                f64::NAN
            }
        })
        .collect();
    let (lo, hi) = logs
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() || width == 0 || height < 2 {
        return String::new();
    }
    let (lo, hi) = (lo.floor(), hi.ceil().max(lo.floor() + 1.0));
    let n = logs.len();
    let cols = width.min(n);
    let mut grid = vec![vec![' '; cols]; height];
    #[allow(clippy::needless_range_loop)] // c picks both the column and its iterations
    for c in 0..cols {
        let (a, b) = (c * n / cols, ((c + 1) * n / cols).max(c * n / cols + 1));
        let v = logs[a..b.min(n)]
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        if v.is_finite() {
            let row = (((hi - v) / (hi - lo)) * (height - 1) as f64).round() as usize;
            grid[row.min(height - 1)][c] = '*';
        }
    }
    let mut out = String::new();
    for (r, line) in grid.iter().enumerate() {
        let decade = hi - (hi - lo) * r as f64 / (height - 1) as f64;
        let label = if r == 0 || r == height - 1 || (decade - decade.round()).abs() < 1e-9 {
            format!("1e{:<3}", decade.round() as i64)
        } else {
            String::new()
        };
        let _ = writeln!(out, "{label:>6} |{}", line.iter().collect::<String>());
    }
    let _ = writeln!(out, "{:>6} +{}", "", "-".repeat(cols));
    let _ = writeln!(
        out,
        "{:>6}  1{:>w$}  RMS [rad] per iteration",
        "",
        n,
        w = cols.saturating_sub(1)
    );
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod plot_tests {
    use super::rms_plot;

    #[test]
    fn rms_plot_falls_one_row_per_decade_over_the_columns() {
        // 1e-1 .. 1e-8 over 8 iterations: one star per row, top-left to bottom-right.
        let rms: Vec<f64> = (1..=8).map(|k| 10_f64.powi(-k)).collect();
        let plot = rms_plot(&rms, 60, 8);
        let rows: Vec<&str> = plot.lines().collect();
        assert_eq!(rows.len(), 10, "{plot}");
        for (r, row) in rows[..8].iter().enumerate() {
            let bar = row.split_once('|').unwrap().1;
            assert_eq!(bar.find('*'), Some(r), "{plot}");
            assert_eq!(bar.matches('*').count(), 1, "{plot}");
        }
        assert!(rows[0].trim_start().starts_with("1e-1 "), "{plot}");
        assert!(rows[7].trim_start().starts_with("1e-8 "), "{plot}");
        assert!(rms_plot(&[], 60, 8).is_empty());
        assert!(rms_plot(&[f64::NAN, 0.0], 60, 8).is_empty());
    }
}
