//! The real-time loop: the same controller step (computed torque + ILC, [`fourbar::controller`])
//! as the offline simulation, run against a [`Drive`] at absolute-deadline periodic wake-ups.
//!
//! One cycle: sleep until the deadline → [`Drive::exchange`] (send the torque computed in the
//! previous cycle, receive the measurement) → [`Controller::step`] → log records into the
//! bounded queue of the MCAP logger (never waits; a full queue is counted). Nothing in the
//! cycle allocates, locks or does blocking I/O in this module; the EtherCAT drive's exchange is
//! one frame through ethercrab (see [`EthercatDrive`] for what that costs). After a cycle's
//! last step the learning update ([`Controller::end_cycle`]) runs on the same thread, in the
//! slack before the next deadline; it is timed, and one that ends past that deadline is
//! reported as late ([`UpdateTiming`], the timing record), never given extra time.
//!
//! The deadlines are `t0 + k·T` on the host's clock, or, when the drive reports where its
//! frame fell on its distributed clock ([`Measurement::dc`]), the drive's next SYNC0 pulse (plus
//! the configured shift) counted from that frame's answer: the loop then runs on the drive's
//! clock and cannot drift against it.
//!
//! The torque computed from the measurement of cycle `k` reaches the drive with the frame of
//! cycle `k + 1`, as on a real bus: the loop has a one-sample actuation delay, the same as the
//! offline simulation's `simulation.plant.one_sample_delay = true`, and [`SimDrive`] models it
//! the same way (it answers with the state before applying the new torque).
//!
//! ```
//! use fourbar::config::Config;
//! use fourbar_cli::rt::{RtOptions, SimDrive, run_loop};
//! let mut cfg = Config::default();
//! cfg.simulation.iterations = 2;
//! let ctrl = fourbar_cli::rt::controller_for(&cfg).unwrap();
//! let mut drive = SimDrive::new(&cfg, None).unwrap();
//! let opts = RtOptions { realtime: false, ..RtOptions::default() };
//! let s = run_loop(&cfg, ctrl, &mut drive, &opts, None, None).unwrap();
//! assert_eq!(s.cycles, 6000); // two 3-s thesis cycles at 1 kHz
//! // With the thesis's model error (I1 + 0.001 kg·m²) computed torque alone leaves about
//! // 1e-2 rad RMS; one learning update (P-type, serial) roughly halves it.
//! assert!(s.iterations[0].rms_rad > 5e-3 && s.iterations[0].rms_rad < 2e-2);
//! assert!(s.iterations[1].rms_rad < 0.7 * s.iterations[0].rms_rad);
//! ```

pub mod cli;
mod stale;
pub mod timing;

use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};

use ethercat_drive::master::{DcCycle, Master, MasterConfig, StopReport};
use ethercat_drive::units::DriveUnits;
use fourbar_core::{ModelError, Plant};

use fourbar::config::Config;
use fourbar::controller::{Controller, ScaledModel};
use fourbar::error::Error;
use fourbar::log::{
    IterationRecord, JitterHistogram, LogSender, SampleRecord, TimingRecord, WatchdogEvent,
};
use timing::{LatencyStats, LatencySummary, RtSetup, now_ns, setup_realtime, sleep_until, us};

/// A measurement returned by a drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Link angle, rad.
    pub theta_rad: f64,
    /// Link angular velocity, rad/s.
    pub theta_rad_s: f64,
    /// How many periods old the values are: 0 when measured for this cycle's frame; k when
    /// they were latched for the frame of k cycles before (a reply that came late, or the
    /// last good values repeated after a lost one).
    pub age_cycles: u32,
    /// Where this cycle's frame fell on the drive's distributed clock (EtherCAT in DC mode):
    /// the loop then schedules its next wake-up from it, to stay on the drive's SYNC0.
    pub dc: Option<DcCycle>,
}

/// Why a drive cannot go on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriveError {
    /// The EtherCAT master stopped the cyclic exchange.
    EtherCat(ethercat_drive::Error),
    /// The simulated plant failed.
    Plant(ModelError),
}

impl fmt::Display for DriveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DriveError::EtherCat(e) => write!(f, "{e}"),
            DriveError::Plant(e) => write!(f, "simulated plant: {e}"),
        }
    }
}

/// What executes the torque: the simulated plant or an EtherCAT servo drive.
pub trait Drive {
    /// One bus cycle: hand over `tau_link_nm` (link side, N·m) and return the measurement the
    /// drive had when it received it.
    ///
    /// # Errors
    /// [`DriveError`] when the drive cannot go on; the loop then calls [`Drive::stop`].
    fn exchange(&mut self, tau_link_nm: f64) -> Result<Measurement, DriveError>;

    /// The orderly stop (zero torque, power stage off); `reason` is `None` for a requested
    /// stop. Returns a readable account and whether the drive ended in a safe state.
    fn stop(&mut self, reason: Option<DriveError>) -> (String, bool);

    /// Short name for summaries.
    fn name(&self) -> &'static str;
}

/// The simulated plant (fourbar-core) as a drive, in the loop in real time.
///
/// Given the EtherCAT master's configuration, it quantises and clips as that drive would: the
/// angle to encoder counts, the velocity to counts/s, the torque to per mille of the torque
/// basis within the master's torque limit.
pub struct SimDrive {
    plant: Plant<fourbar::models::AnyModel>,
    dt_s: f64,
    substeps: u32,
    /// The drive's units and the master's torque limit, per mille.
    quantise: Option<(DriveUnits, u16)>,
}

impl SimDrive {
    /// The plant of `cfg` (robot + plant effects) at rest at the cycle's first setpoint; with
    /// `like`, quantised and clipped as the drive of that master configuration.
    ///
    /// # Errors
    /// [`Error::Config`] when the plant parameters are not a valid robot.
    pub fn new(cfg: &Config, like: Option<&MasterConfig>) -> Result<Self, Error> {
        let model = fourbar::models::plant_model(cfg)?;
        let theta0 = cfg.trajectory.theta0_rad;
        Ok(Self {
            plant: Plant::new(model, theta0, cfg.simulation.integrator),
            dt_s: cfg.simulation.period_s,
            substeps: cfg.simulation.substeps.max(1),
            quantise: like.map(|m| (m.units, m.torque_limit_per_mille)),
        })
    }

    /// The plant's true state (θ1 rad, θ̇1 rad/s).
    #[must_use]
    pub fn state(&self) -> (f64, f64) {
        (self.plant.theta1_rad, self.plant.theta1d_rad_s)
    }
}

impl Drive for SimDrive {
    fn exchange(&mut self, tau_link_nm: f64) -> Result<Measurement, DriveError> {
        let (theta, theta_d) = (self.plant.theta1_rad, self.plant.theta1d_rad_s);
        let (m, tau) = match &self.quantise {
            Some((u, limit_per_mille)) => {
                let m = Measurement {
                    theta_rad: u.counts_to_link_rad(u.link_rad_to_counts(theta)),
                    theta_rad_s: u
                        .counts_per_s_to_link_rad_s(u.link_rad_s_to_counts_per_s(theta_d)),
                    age_cycles: 0,
                    dc: None,
                };
                let cmd = u
                    .link_nm_to_command(tau_link_nm, *limit_per_mille)
                    .map_err(DriveError::EtherCat)?;
                (m, u.per_mille_to_link_nm(cmd.per_mille))
            }
            None => (
                Measurement {
                    theta_rad: theta,
                    theta_rad_s: theta_d,
                    age_cycles: 0,
                    dc: None,
                },
                tau_link_nm,
            ),
        };
        let h = self.dt_s / f64::from(self.substeps);
        for _ in 0..self.substeps {
            self.plant.step(tau, h).map_err(DriveError::Plant)?;
        }
        Ok(m)
    }

    fn stop(&mut self, reason: Option<DriveError>) -> (String, bool) {
        let why = reason.map_or_else(|| "on request".to_owned(), |e| e.to_string());
        (format!("simulated plant stopped {why}"), true)
    }

    fn name(&self) -> &'static str {
        "sim"
    }
}

/// An EtherCAT servo drive (real or virtual) through [`Master`].
///
/// One exchange is one LRW frame through ethercrab's PDU loop, polled on the loop thread, with
/// the TX/RX thread doing the socket I/O; a cycle waits at most half a period for its reply
/// (the master's module docs). What that costs outside this crate's control: the frame's
/// future is boxed (one allocation per cycle) so it can stay in flight across cycles; with
/// distributed clocks, ethercrab's `tx_rx_dc` with a timer registration per frame deadline
/// (async-io's timer queue, which may allocate). This module itself allocates nothing per
/// cycle.
pub struct EthercatDrive {
    master: Option<Master>,
    last_report: Option<StopReport>,
}

impl EthercatDrive {
    /// Wraps a started master (in OP, operation enabled).
    #[must_use]
    pub fn new(master: Master) -> Self {
        Self {
            master: Some(master),
            last_report: None,
        }
    }

    /// The master, while running.
    #[must_use]
    pub fn master(&self) -> Option<&Master> {
        self.master.as_ref()
    }

    /// The stop report, once stopped.
    #[must_use]
    pub fn report(&self) -> Option<&StopReport> {
        self.last_report.as_ref()
    }
}

impl Drive for EthercatDrive {
    fn exchange(&mut self, tau_link_nm: f64) -> Result<Measurement, DriveError> {
        let m = self
            .master
            .as_mut()
            .ok_or(DriveError::EtherCat(ethercat_drive::Error::TransportEnded))?;
        let fb = m.cycle(tau_link_nm).map_err(DriveError::EtherCat)?;
        Ok(Measurement {
            theta_rad: fb.theta_rad,
            theta_rad_s: fb.theta_rad_s,
            age_cycles: fb.age_cycles,
            dc: fb.dc,
        })
    }

    fn stop(&mut self, reason: Option<DriveError>) -> (String, bool) {
        let Some(m) = self.master.take() else {
            return ("EtherCAT master already stopped".to_owned(), true);
        };
        let reason = match reason {
            Some(DriveError::EtherCat(e)) => Some(e),
            // A controller or plant failure is not the bus's: stop on request.
            _ => None,
        };
        let report = m.stop(reason);
        let text = report.to_string();
        let safe = report.safe();
        self.last_report = Some(report);
        (text, safe)
    }

    fn name(&self) -> &'static str {
        "ethercat"
    }
}

/// The SCHED_FIFO priority a loop asks for unless told otherwise: above the threaded interrupt
/// handlers of a PREEMPT_RT kernel (50) and below the kernel's own watchdog and migration
/// threads (99). Not granted (no root, `CAP_SYS_NICE` or rtprio limit), the loop runs with
/// normal scheduling and says so.
pub const DEFAULT_FIFO_PRIORITY: i32 = 80;

/// Settings of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtOptions {
    /// Sleep until each deadline (false: run as fast as the drive answers — for tests whose
    /// drive runs in lock-step with the frames).
    pub realtime: bool,
    /// SCHED_FIFO priority (1–99) to request for the loop thread (and, by the callers that
    /// start a master, its TX/RX thread); `None`: normal scheduling.
    pub fifo_priority: Option<i32>,
    /// CPU to pin the loop thread to, if any.
    pub cpu: Option<usize>,
    /// Lock memory (mlockall) before the loop.
    pub lock_memory: bool,
    /// Log one [`SampleRecord`] per cycle.
    pub log_samples: bool,
    /// Log one [`TimingRecord`] per cycle.
    pub log_timing: bool,
    /// Cycles per logged [`JitterHistogram`].
    pub jitter_span_cycles: u32,
    /// Width of a histogram bucket, ns.
    pub jitter_bucket_ns: u32,
}

impl Default for RtOptions {
    fn default() -> Self {
        Self {
            realtime: true,
            fifo_priority: Some(DEFAULT_FIFO_PRIORITY),
            cpu: None,
            lock_memory: false,
            log_samples: true,
            log_timing: true,
            jitter_span_cycles: 1000,
            jitter_bucket_ns: 10_000,
        }
    }
}

/// Per-iteration result of the loop (thesis eq 5.1 on the measured error).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationResult {
    /// 1-based iteration.
    pub iteration: usize,
    /// RMS of θd − θ_measured over the cycle, rad.
    pub rms_rad: f64,
    /// max |θd − θ_measured|, rad.
    pub max_abs_rad: f64,
    /// Samples whose torque was saturated.
    pub saturated_samples: usize,
}

/// Everything the loop reports.
#[derive(Debug, Clone)]
pub struct RtSummary {
    /// Drive used.
    pub drive: &'static str,
    /// Completed iterations.
    pub iterations: Vec<IterationResult>,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose measurement was not this cycle's (a late reply, or a tolerated lost frame):
    /// the controller got it predicted forward.
    pub stale_cycles: u64,
    /// Wake-latency statistics (all zero when `realtime` was off).
    pub latency: LatencySummary,
    /// With distributed clocks: where the frames passed the drive in its SYNC0 period, ns
    /// (in `p50_ns`, `p99_ns`, `min_ns`, `max_ns`; steady while the loop follows the drive).
    pub sync0_offset: Option<LatencySummary>,
    /// Real-time set-up achieved.
    pub setup: RtSetup,
    /// Why the loop stopped early (`None`: all iterations done, or interrupted).
    pub stop_reason: Option<String>,
    /// Whether Ctrl-C (the cancel flag) stopped it.
    pub interrupted: bool,
    /// The drive's account of its stop.
    pub drive_report: String,
    /// Whether the drive ended in a safe state.
    pub drive_safe: bool,
    /// Log records dropped because the queue was full.
    pub log_dropped: u64,
    /// The between-cycle learning updates, timed on the control thread.
    pub learning_updates: UpdateTiming,
}

/// Durations of the between-cycle learning updates ([`Controller::end_cycle`]) on the control
/// thread, and how many ended after the next step's deadline.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UpdateTiming {
    /// Updates run.
    pub count: u64,
    /// Longest, ns.
    pub max_ns: u64,
    /// Sum of all, ns (mean = total / count).
    pub total_ns: u64,
    /// Updates that ended after the next step's deadline (real-time only): that step ran late.
    pub late: u64,
}

impl UpdateTiming {
    fn record(&mut self, duration_ns: u64, late: bool) {
        self.count += 1;
        self.max_ns = self.max_ns.max(duration_ns);
        self.total_ns = self.total_ns.saturating_add(duration_ns);
        self.late += u64::from(late);
    }
}

impl fmt::Display for UpdateTiming {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        #[allow(clippy::cast_precision_loss)]
        let mean_ns = if self.count == 0 {
            0.0
        } else {
            self.total_ns as f64 / self.count as f64
        };
        #[allow(clippy::cast_precision_loss)]
        let max_us = self.max_ns as f64 / 1e3;
        write!(
            f,
            "learning updates: {}, mean {:.1} µs, max {:.1} µs; {} late (ended after the next \
             step's deadline)",
            self.count,
            mean_ns / 1e3,
            max_us,
            self.late
        )
    }
}

impl fmt::Display for RtSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "drive: {}; {}", self.drive, self.setup)?;
        writeln!(
            f,
            "{:>9} {:>14} {:>14} {:>9}",
            "iteration", "rms_rad", "max_abs_rad", "saturated"
        )?;
        for it in &self.iterations {
            writeln!(
                f,
                "{:>9} {:>14.6e} {:>14.6e} {:>9}",
                it.iteration, it.rms_rad, it.max_abs_rad, it.saturated_samples
            )?;
        }
        writeln!(
            f,
            "cycles: {} (stale measurements: {}); {}",
            self.cycles, self.stale_cycles, self.latency
        )?;
        if let Some(o) = &self.sync0_offset {
            writeln!(
                f,
                "frames after SYNC0 (distributed clocks, {} cycles): min {:.1} µs, p50 {:.1} µs, \
                 p99 {:.1} µs, max {:.1} µs",
                o.cycles,
                us(o.min_ns),
                us(o.p50_ns),
                us(o.p99_ns),
                us(o.max_ns)
            )?;
        }
        writeln!(f, "{}", self.learning_updates)?;
        if self.log_dropped > 0 {
            writeln!(f, "log records dropped (queue full): {}", self.log_dropped)?;
        }
        if self.interrupted {
            writeln!(f, "interrupted (Ctrl-C): orderly stop")?;
        }
        if let Some(r) = &self.stop_reason {
            writeln!(f, "stopped early: {r}")?;
        }
        write!(f, "{}", self.drive_report)
    }
}

/// The controller of `cfg` (its model with the configured model error), sampled timing.
///
/// # Errors
/// [`Error::Config`] as [`fourbar::controller::build`].
pub fn controller_for(
    cfg: &Config,
) -> Result<Box<Controller<ScaledModel<fourbar::models::AnyModel>>>, Error> {
    fourbar::controller::build(fourbar::models::controller_model(cfg)?, cfg)
}

fn watchdog_event(s: &fourbar::controller::CycleSummary) -> WatchdogEvent {
    match s.report.event.map(|e| e.action) {
        None => WatchdogEvent::None,
        Some(ilc::WatchdogAction::Freeze) => WatchdogEvent::Frozen,
        Some(ilc::WatchdogAction::Rollback) => WatchdogEvent::RolledBack,
    }
}

/// Runs `cfg.simulation.iterations` ILC cycles of `ctrl` against `drive` (see the module
/// docs), then stops the drive in order. Applies the real-time settings of `opts` to the
/// calling thread. `cancel` (Ctrl-C) triggers the same orderly stop.
///
/// # Errors
/// [`Error::Simulation`] when the controller's model fails at a measured state (the drive is
/// stopped first). A drive stop is not an error here: it is in [`RtSummary::stop_reason`].
// The loop takes the controller over (it runs it until the drive stops); boxed because it is
// 1.3 MB, which must not be moved through the stack.
#[allow(clippy::boxed_local)]
pub fn run_loop<M: fourbar_core::Model, D: Drive>(
    cfg: &Config,
    mut ctrl: Box<Controller<M>>,
    drive: &mut D,
    opts: &RtOptions,
    mut log: Option<&mut LogSender>,
    cancel: Option<&AtomicBool>,
) -> Result<RtSummary, Error> {
    let period_s = ctrl.period_s();
    let period_ns = (period_s * 1e9).round() as u64;
    let n = ctrl.samples_per_cycle();
    let iterations = cfg.simulation.iterations as usize;
    let setup = if opts.realtime {
        setup_realtime(opts.fifo_priority, opts.cpu, opts.lock_memory)
    } else {
        RtSetup::default()
    };
    let mut stats = LatencyStats::new();
    let mut sync0 = LatencyStats::new();
    let mut hist = JitterHistogram::new(opts.jitter_bucket_ns);
    // Grows as cycles complete (a few dozen bytes each, seconds apart in real time): reserving
    // `iterations` up front aborts for a large count before the first cycle.
    let mut results = Vec::new();
    let mut tau = 0.0;
    let mut cycle: u64 = 0;
    let mut stale: u64 = 0;
    let mut predictor = stale::StalePredictor::default();
    let mut stop_reason: Option<DriveError> = None;
    let mut model_failure: Option<Error> = None;
    let mut interrupted = false;
    let mut updates = UpdateTiming::default();
    // The timing record of a cycle's last step waits for the update that follows it.
    let mut last_timing: Option<TimingRecord> = None;
    let t0 = now_ns() + period_ns;
    let mut deadline = t0;

    'outer: for k in 1..=iterations {
        for i in 0..n {
            if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
                interrupted = true;
                break 'outer;
            }
            let latency_ns = if opts.realtime {
                sleep_until(deadline);
                now_ns() as i64 - deadline as i64
            } else {
                0
            };
            let woke = now_ns();
            let m = match drive.exchange(tau) {
                Ok(m) => m,
                Err(e) => {
                    stop_reason = Some(e);
                    break 'outer;
                }
            };
            let answered = now_ns();
            if let Some(dc) = m.dc {
                sync0.record(i64::try_from(dc.sync0_offset_ns).unwrap_or(i64::MAX), false);
            }
            stale += u64::from(m.age_cycles > 0);
            // An old measurement (a late or lost reply): the controller gets the prediction.
            let (theta_rad, theta_rad_s) =
                predictor.state(m.theta_rad, m.theta_rad_s, m.age_cycles, period_s);
            let out = match ctrl.step(i, theta_rad, theta_rad_s) {
                Ok(o) => o,
                Err(source) => {
                    model_failure = Some(Error::Simulation {
                        iteration: k,
                        sample: i,
                        source,
                    });
                    break 'outer;
                }
            };
            tau = out.tau_link_nm;
            predictor.commanded(out.terms.u_rad_s2);
            let done = now_ns();
            // On the host's clock, or, with distributed clocks, on the drive's: the next cycle
            // starts where the drive's next SYNC0 pulse (plus the shift) falls, measured from
            // this frame's pass through the drive. The host's clock then never drifts against
            // the drive's, as it would on its own period (a quartz is off by up to ~100 ppm).
            let next_deadline = match m.dc {
                Some(dc) => answered + dc.next_cycle_in_ns,
                None => deadline + period_ns,
            };
            let overrun = opts.realtime && done > next_deadline;
            let t_ns = deadline.saturating_sub(t0);
            if let Some(tx) = log.as_deref_mut() {
                if opts.log_samples {
                    tx.send(SampleRecord {
                        t_s: cycle as f64 * period_s,
                        iteration: k as u32,
                        sample: i as u32,
                        desired_rad: out.desired.pos_rad,
                        desired_vel_rad_s: out.desired.vel_rad_s,
                        reference_rad: out.reference.pos_rad,
                        measured_rad: theta_rad,
                        measured_vel_rad_s: theta_rad_s,
                        error_rad: out.error_rad,
                        tau_link_nm: out.tau_link_nm,
                        tau_motor_nm: out.tau_motor_nm,
                        correction: out.correction,
                        acc_ff_rad_s2: out.terms.acc_ff_rad_s2,
                        p_rad_s2: out.terms.p_rad_s2,
                        i_rad_s2: out.terms.i_rad_s2,
                        d_rad_s2: out.terms.d_rad_s2,
                        u_rad_s2: out.terms.u_rad_s2,
                        saturated: out.saturated,
                    });
                }
                if opts.log_timing && opts.realtime {
                    let record = TimingRecord {
                        t_ns,
                        cycle,
                        wake_latency_ns: latency_ns,
                        compute_ns: done - woke,
                        overrun,
                        measurement_age_cycles: m.age_cycles,
                        sync0_offset_ns: m.dc.map(|d| d.sync0_offset_ns),
                        learning_update_ns: None,
                        learning_update_late: None,
                    };
                    if i + 1 == n {
                        last_timing = Some(record);
                    } else {
                        tx.send(record);
                    }
                }
            }
            if opts.realtime {
                stats.record(latency_ns, overrun);
                hist.record(latency_ns);
                if hist.cycles >= u64::from(opts.jitter_span_cycles.max(1)) {
                    hist.t_ns = t_ns;
                    if let Some(tx) = log.as_deref_mut() {
                        tx.send(hist);
                    }
                    hist = JitterHistogram::new(opts.jitter_bucket_ns);
                }
                // Keep the absolute schedule; if far behind (a stall of 10+ periods), re-anchor
                // instead of running a burst of catch-up cycles.
                deadline = next_deadline;
                let now = now_ns();
                if now > deadline + 10 * period_ns {
                    deadline = now + period_ns;
                }
            }
            cycle += 1;
        }
        // The update runs here, on the control thread, in the slack between the last step
        // (its torque is already computed and goes out with the next frame) and the next
        // deadline, which stays where it is: an update that overruns it is counted as late
        // and the next step runs as soon as it ends (docs/embedded.md).
        let update_start = now_ns();
        let ended = ctrl.end_cycle();
        let update_end = now_ns();
        let update_ns = update_end - update_start;
        let late = opts.realtime && update_end > deadline;
        updates.record(update_ns, late);
        if let (Some(mut record), Some(tx)) = (last_timing.take(), log.as_deref_mut()) {
            record.learning_update_ns = Some(update_ns);
            record.learning_update_late = Some(late);
            tx.send(record);
        }
        let summary = match ended {
            Ok(s) => s,
            Err(e) => {
                model_failure = Some(e.into());
                break 'outer;
            }
        };
        let m = &summary.report.metrics;
        let first = results
            .first()
            .map_or((m.rms_error, m.max_abs_error), |r: &IterationResult| {
                (r.rms_rad, r.max_abs_rad)
            });
        results.push(IterationResult {
            iteration: summary.iteration,
            rms_rad: m.rms_error,
            max_abs_rad: m.max_abs_error,
            saturated_samples: summary.saturated_samples,
        });
        if let Some(tx) = log.as_deref_mut() {
            tx.send(IterationRecord {
                t_s: cycle as f64 * period_s,
                iteration: summary.iteration as u32,
                rms_rad: m.rms_error,
                max_abs_rad: m.max_abs_error,
                rms_ratio: m.rms_error / first.0,
                max_ratio: m.max_abs_error / first.1,
                watchdog_event: watchdog_event(&summary),
            });
        }
    }
    if opts.realtime && hist.cycles > 0 {
        if let Some(tx) = log.as_deref_mut() {
            hist.t_ns = deadline.saturating_sub(t0);
            tx.send(hist);
        }
    }
    let (drive_report, drive_safe) = drive.stop(stop_reason);
    if let Some(e) = model_failure {
        return Err(e);
    }
    Ok(RtSummary {
        drive: drive.name(),
        iterations: results,
        cycles: cycle,
        stale_cycles: stale,
        latency: stats.summary(),
        sync0_offset: Some(sync0.summary()).filter(|s| s.cycles > 0),
        setup,
        stop_reason: stop_reason.map(|e| e.to_string()),
        interrupted,
        drive_report,
        drive_safe,
        log_dropped: log.map_or(0, |tx| tx.dropped()),
        learning_updates: updates,
    })
}
