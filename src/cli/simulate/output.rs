//! What `fourbar simulate` prints and writes: the summary table and the metrics CSV.

use std::fmt::Write as _;
use std::path::PathBuf;

use fourbar::error::Error;
use fourbar::runner::{IterationMetrics, TABLE_ITERATIONS};

/// The summary table: iterations 1, 2, 5, 10, 20, 50, 100, 200 (those run, plus the last),
/// RMS and max |e| in rad and their ratios to iteration 1. `metrics` holds at least those
/// iterations, in order, starting with iteration 1 (every iteration, or only those shown).
#[must_use]
pub fn summary_table(metrics: &[IterationMetrics]) -> String {
    let mut out = String::new();
    let Some(first) = metrics.first() else {
        return out;
    };
    let _ = writeln!(
        out,
        "{:>9}  {:>12}  {:>10}  {:>12}  {:>10}  learning",
        "iteration", "RMS [rad]", "RMS/RMS1", "max|e| [rad]", "max/max1"
    );
    let last = metrics.last().map_or(0, |m| m.iteration);
    for m in metrics
        .iter()
        .filter(|m| TABLE_ITERATIONS.contains(&m.iteration) || m.iteration == last)
    {
        let _ = writeln!(
            out,
            "{:>9}  {:>12.4e}  {:>10.3e}  {:>12.4e}  {:>10.3e}  {}",
            m.iteration,
            m.rms_rad,
            m.rms_rad / first.rms_rad,
            m.max_abs_rad,
            m.max_abs_rad / first.max_abs_rad,
            m.learning.as_str()
        );
    }
    out
}

/// The metrics CSV's header line.
pub const METRICS_CSV_HEADER: &str = "iteration,rms_rad,max_abs_rad,rms_ratio,max_ratio,rms_measured_rad,max_abs_measured_rad,\
     max_abs_tau_link_nm,max_abs_tau_motor_nm,rms_correction,saturated_samples,learning\n";

/// The metrics CSV: [`METRICS_CSV_HEADER`], then one row per iteration.
#[must_use]
pub fn metrics_csv(metrics: &[IterationMetrics]) -> String {
    let mut s = String::from(METRICS_CSV_HEADER);
    let (r1, m1) = metrics
        .first()
        .map_or((1.0, 1.0), |m| (m.rms_rad, m.max_abs_rad));
    for m in metrics {
        s.push_str(&metrics_csv_row(m, r1, m1));
    }
    s
}

/// One row of the metrics CSV; `r1`, `m1`: iteration 1's RMS and max |e|.
#[must_use]
pub fn metrics_csv_row(m: &IterationMetrics, r1: f64, m1: f64) -> String {
    let mut s = String::new();
    {
        let _ = writeln!(
            s,
            "{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{}",
            m.iteration,
            m.rms_rad,
            m.max_abs_rad,
            m.rms_rad / r1,
            m.max_abs_rad / m1,
            m.rms_measured_rad,
            m.max_abs_measured_rad,
            m.max_abs_tau_link_nm,
            m.max_abs_tau_motor_nm,
            m.rms_correction,
            m.saturated_samples,
            m.learning.as_str()
        );
    }
    s
}

/// The metrics CSV, written row by row as iterations complete (opened before the run, so a
/// path that cannot be written is refused before any computing).
pub(super) struct MetricsCsv {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    first: Option<(f64, f64)>,
    error: Option<std::io::Error>,
}

impl MetricsCsv {
    pub(super) fn create(path: &std::path::Path) -> Result<Self, Error> {
        super::super::check_output(path)?;
        let file = std::fs::File::create(path).map_err(|e| Error::Write {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        let mut csv = Self {
            path: path.to_path_buf(),
            out: std::io::BufWriter::new(file),
            first: None,
            error: None,
        };
        csv.write(METRICS_CSV_HEADER);
        Ok(csv)
    }

    fn write(&mut self, line: &str) {
        use std::io::Write as _;
        if self.error.is_none()
            && let Err(e) = self.out.write_all(line.as_bytes())
        {
            self.error = Some(e);
        }
    }

    pub(super) fn row(&mut self, m: &IterationMetrics) {
        let (r1, m1) = *self.first.get_or_insert((m.rms_rad, m.max_abs_rad));
        self.write(&metrics_csv_row(m, r1, m1));
    }

    pub(super) fn finish(mut self) -> Result<PathBuf, Error> {
        use std::io::Write as _;
        let flushed = self.out.flush();
        match self.error.take().map_or(flushed, Err) {
            Ok(()) => Ok(self.path),
            Err(e) => Err(Error::Write {
                path: self.path.display().to_string(),
                reason: e.to_string(),
            }),
        }
    }
}
