//! The run's sink: the progress bar, the MCAP log records, the rows kept for the summary
//! table and the metrics CSV, real-time pacing.

use indicatif::ProgressBar;

use super::output::MetricsCsv;
use fourbar::config::WatchdogAction;
use fourbar::log::{
    IterationRecord, LogSender, SampleRecord as LogSample, WatchdogEvent as LogWatchdog,
};
use fourbar::runner::{IterationMetrics, RunSink, SampleRecord, TABLE_ITERATIONS};

/// The sink of `fourbar simulate`: a progress bar and, optionally, the MCAP log.
pub(super) struct Progress {
    pub(super) bar: ProgressBar,
    pub(super) first_rms: f64,
    pub(super) first_max: f64,
    pub(super) log: Option<LogSender>,
    pub(super) per_sample: bool,
    pub(super) ratio: f64,
    pub(super) cycle_s: f64,
    pub(super) every: usize,
    pub(super) iterations: usize,
    /// The rows of the summary table (iterations of [`TABLE_ITERATIONS`]) and the last one:
    /// memory does not grow with the iterations.
    pub(super) table: Vec<IterationMetrics>,
    pub(super) last: Option<IterationMetrics>,
    pub(super) csv: Option<MetricsCsv>,
    /// Every iteration's RMS for the terminal plot, up to [`PLOT_ITERATIONS`] (8 bytes each).
    pub(super) plot_rms: Vec<f64>,
    /// Real-time pacing: the wall-clock start and the factor (robot seconds per wall second).
    pub(super) pace: Option<(std::time::Instant, f64)>,
}

impl Progress {
    /// Sleeps until the wall clock has caught up with robot time `t_s` (at the pace's factor).
    /// Sleeps of less than 2 ms are saved up, so a 1 kHz run sleeps about every other sample.
    fn pace(&self, t_s: f64) {
        let Some((start, factor)) = self.pace else {
            return;
        };
        let due = std::time::Duration::try_from_secs_f64(t_s / factor).unwrap_or_default();
        let ahead = due.saturating_sub(start.elapsed());
        if ahead >= std::time::Duration::from_millis(2) {
            std::thread::sleep(ahead);
        }
    }
}

/// Runs longer than this get no terminal plot, so memory stays flat in the iterations.
pub(super) const PLOT_ITERATIONS: usize = 100_000;

impl RunSink for Progress {
    fn wants_samples(&self) -> bool {
        (self.log.is_some() && self.per_sample) || self.pace.is_some()
    }

    fn on_sample(&mut self, r: &SampleRecord) {
        self.pace(r.t_s);
        if !self.per_sample {
            return;
        }
        let k = r.iteration;
        if !(k == 1 || k % self.every == 0 || k == self.iterations) {
            return;
        }
        let Some(tx) = self.log.as_mut() else {
            return;
        };
        let s = &r.step;
        // Offline the simulation outruns the writer: wait for room rather than drop records.
        tx.send_wait(LogSample {
            t_s: r.t_s,
            iteration: u32::try_from(r.iteration).unwrap_or(u32::MAX),
            sample: u32::try_from(s.sample_index).unwrap_or(u32::MAX),
            desired_rad: s.desired.pos_rad,
            desired_vel_rad_s: s.desired.vel_rad_s,
            reference_rad: s.reference.pos_rad,
            measured_rad: r.measured_theta_rad,
            measured_vel_rad_s: r.measured_theta_d_rad_s,
            error_rad: s.desired.pos_rad - r.theta_rad,
            tau_link_nm: r.applied_tau_link_nm,
            tau_motor_nm: r.applied_tau_link_nm / self.ratio,
            correction: s.correction,
            acc_ff_rad_s2: s.terms.acc_ff_rad_s2,
            p_rad_s2: s.terms.p_rad_s2,
            i_rad_s2: s.terms.i_rad_s2,
            d_rad_s2: s.terms.d_rad_s2,
            u_rad_s2: s.terms.u_rad_s2,
            saturated: s.saturated,
        });
    }

    fn on_iteration(&mut self, m: &IterationMetrics) {
        if m.iteration == 1 {
            self.first_rms = m.rms_rad;
            self.first_max = m.max_abs_rad;
        }
        if let Some(tx) = self.log.as_mut() {
            let event = match m.watchdog.map(|e| e.action) {
                Some(WatchdogAction::Rollback) => LogWatchdog::RolledBack,
                Some(WatchdogAction::Freeze) => LogWatchdog::Frozen,
                None => LogWatchdog::None,
            };
            let t_s = m.iteration as f64 * self.cycle_s;
            tx.send_wait(IterationRecord {
                t_s,
                iteration: u32::try_from(m.iteration).unwrap_or(u32::MAX),
                rms_rad: m.rms_rad,
                max_abs_rad: m.max_abs_rad,
                rms_ratio: m.rms_rad / self.first_rms,
                max_ratio: m.max_abs_rad / self.first_max,
                watchdog_event: event,
            });
        }
        if TABLE_ITERATIONS.contains(&m.iteration) {
            self.table.push(*m);
        }
        self.last = Some(*m);
        if self.plot_rms.len() < PLOT_ITERATIONS {
            self.plot_rms.push(m.rms_rad);
        }
        if let Some(csv) = self.csv.as_mut() {
            csv.row(m);
        }
        self.bar.inc(1);
        if m.iteration % 10 == 0 || m.iteration == 1 {
            self.bar.set_message(format!(
                "RMS {:.3e} rad ({:.1e} of iteration 1)",
                m.rms_rad,
                m.rms_rad / self.first_rms
            ));
        }
    }
}
