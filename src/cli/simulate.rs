//! `fourbar simulate` (and `fourbar` without arguments): the ILC experiment on the simulated
//! robot, with a progress bar, a summary table, an optional metrics CSV and an MCAP log.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use super::parse_enum;
use fourbar::config::describe;
use fourbar::config::{
    Config, CtLaw, Derivative, Edge, Injection, LawKind, Operation, QFilter, Timing, WatchdogAction,
};
use fourbar::error::Error;
use fourbar::log::{
    IterationRecord, LogSender, Logger, RunInfo as LogRunInfo, SampleRecord as LogSample,
    WatchdogEvent as LogWatchdog,
};
use fourbar::runner::{
    IterationMetrics, RunOptions, RunResult, RunSink, SampleRecord, TABLE_ITERATIONS,
};
use fourbar_core::{Integrator, Model};

/// Arguments of `fourbar simulate`: every field of the configuration that an experiment varies,
/// as a flag that overrides the file (or the default).
#[derive(Debug, Default, Args)]
pub struct SimulateArgs {
    /// Configuration file; flags override its values.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Mechanism file (URDF `<robot>` or MJCF `<mujoco>`, told apart by the root element) for
    /// both the simulated plant and the controller, instead of the hand-derived four-bar
    /// (thesis 6.2.1); overrides the configuration's `model.file`. Plant effects and the
    /// controller's model error apply to it as to the hand model.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Number of ILC iterations (cycles).
    #[arg(long)]
    pub iterations: Option<u32>,
    /// Control period, s.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub period_s: Option<f64>,
    /// Integrator: rk4 or rk8.
    #[arg(long, value_parser = parse_enum::<Integrator>)]
    pub integrator: Option<Integrator>,
    /// Integrator steps per control period.
    #[arg(long)]
    pub substeps: Option<u32>,
    /// Controller timing: sampled or continuous.
    #[arg(long, value_parser = parse_enum::<Timing>)]
    pub timing: Option<Timing>,
    /// Operation: continuous (state carries over) or reset (every cycle from rest).
    #[arg(long, value_parser = parse_enum::<Operation>)]
    pub operation: Option<Operation>,

    /// Computed-torque law: pid or pd.
    #[arg(long, value_parser = parse_enum::<CtLaw>)]
    pub ct_law: Option<CtLaw>,
    /// Computed-torque response time Tr, s.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub response_time_s: Option<f64>,
    /// Overrides the computed-torque Kp, 1/s².
    #[arg(long, allow_negative_numbers = true)]
    pub ct_kp: Option<f64>,
    /// Overrides the computed-torque Ki, 1/s³.
    #[arg(long, allow_negative_numbers = true)]
    pub ct_ki: Option<f64>,
    /// Overrides the computed-torque Kd, 1/s.
    #[arg(long, allow_negative_numbers = true)]
    pub ct_kd: Option<f64>,
    /// Controller link-side torque limit, N·m.
    #[arg(long, value_name = "NM", allow_negative_numbers = true)]
    pub torque_limit_nm: Option<f64>,
    /// Added to link 1's inertia in the controller's model, kg·m² (thesis: 0.001; 0 = exact).
    #[arg(long, value_name = "KGM2", allow_negative_numbers = true)]
    pub inertia_offset_kgm2: Option<f64>,
    /// Scale of the controller model's inertia (0.5 = −50 %, 1.5 = +50 %).
    #[arg(long, allow_negative_numbers = true)]
    pub inertia_scale: Option<f64>,

    /// Learning law: none, p, pd or pid.
    #[arg(long, value_parser = parse_enum::<LawKind>)]
    pub law: Option<LawKind>,
    /// Proportional learning gain.
    #[arg(long, allow_negative_numbers = true)]
    pub kp: Option<f64>,
    /// Derivative learning gain.
    #[arg(long, allow_negative_numbers = true)]
    pub kd: Option<f64>,
    /// Integral learning gain, 1/s.
    #[arg(long, allow_negative_numbers = true)]
    pub ki: Option<f64>,
    /// Current-cycle (CITE) gain.
    #[arg(long, allow_negative_numbers = true)]
    pub kc: Option<f64>,
    /// Error derivative: measured_velocity_error, backward_difference, central_difference or
    /// per_sample_difference.
    #[arg(long, value_parser = parse_enum::<Derivative>)]
    pub derivative: Option<Derivative>,
    /// Phase lead, samples.
    #[arg(long)]
    pub lead_samples: Option<u32>,
    /// Injection: serial_position, serial_full or parallel_torque.
    #[arg(long, value_parser = parse_enum::<Injection>)]
    pub injection: Option<Injection>,
    /// Zero-phase Butterworth Q filter cutoff, Hz (0 = no Q filter).
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub q_cutoff_hz: Option<f64>,
    /// Butterworth order of the Q filter (2, 4, 6, 8).
    #[arg(long)]
    pub q_order: Option<u8>,
    /// Cycle edge handling: periodic or hold.
    #[arg(long, value_parser = parse_enum::<Edge>)]
    pub edge: Option<Edge>,
    /// Switch the convergence watchdog off.
    #[arg(long)]
    pub no_watchdog: bool,
    /// Errors at or below this never trigger the watchdog, rad.
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    pub watchdog_floor: Option<f64>,
    /// Watchdog action: freeze or rollback.
    #[arg(long, value_parser = parse_enum::<WatchdogAction>)]
    pub watchdog_action: Option<WatchdogAction>,

    /// Plant viscous friction (unknown to the controller), N·m·s/rad.
    #[arg(long, allow_negative_numbers = true)]
    pub viscous_nms_per_rad: Option<f64>,
    /// Plant Coulomb friction (unknown to the controller), N·m.
    #[arg(long, allow_negative_numbers = true)]
    pub coulomb_nm: Option<f64>,
    /// Plant rotor inertia (unknown to the controller), motor side, kg·m².
    #[arg(long, allow_negative_numbers = true)]
    pub rotor_inertia_kgm2: Option<f64>,
    /// Encoder counts per motor revolution (0 = no quantisation).
    #[arg(long)]
    pub encoder_counts: Option<u32>,
    /// Angle measurement noise, standard deviation, rad.
    #[arg(long, allow_negative_numbers = true)]
    pub noise_std_rad: Option<f64>,
    /// Velocity measurement noise, standard deviation, rad/s.
    #[arg(long, allow_negative_numbers = true)]
    pub noise_std_rad_s: Option<f64>,
    /// Noise seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// The controller sees the previous sample's measurement (and its learner is told so).
    #[arg(long)]
    pub one_sample_delay: bool,
    /// Motor torque saturation, motor side, N·m.
    #[arg(long, value_name = "NM", allow_negative_numbers = true)]
    pub motor_torque_limit_nm: Option<f64>,

    /// Write one row per iteration to this CSV file.
    #[arg(long, value_name = "FILE")]
    pub metrics_csv: Option<PathBuf>,
    /// Do not write an MCAP log.
    #[arg(long)]
    pub no_log: bool,
    /// Directory of the MCAP log.
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
    /// Log only per-iteration metrics, no per-sample channels.
    #[arg(long)]
    pub no_samples: bool,
    /// Write the log's chunks uncompressed: about 1.5 times the file size, less of the writer
    /// thread's time (LZ4 is most of it).
    #[arg(long)]
    pub log_uncompressed: bool,
    /// Serve the run live over the Foxglove WebSocket protocol on ADDR (default
    /// 127.0.0.1:8765: loopback only unless another address is named), with the log's
    /// channels; open it in Foxglove or Lichtblick as a "Foxglove WebSocket" connection. The
    /// log's records go to it, so it needs the log (not with --no-log) and shows the
    /// iterations the log samples (log.sample_every_iterations).
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = fourbar::log::live::DEFAULT_ADDR,
        conflicts_with = "no_log"
    )]
    pub foxglove: Option<String>,
    /// Pace the simulation at F times real time (1: robot time runs as the wall clock; 2:
    /// twice as fast). Default: real time with --foxglove (unpaced, the run would be over
    /// before a viewer connects, and a client receives more than it can draw and drops most of
    /// it), as fast as possible without it. The results do not depend on it.
    #[arg(long, value_name = "F", allow_negative_numbers = true)]
    pub realtime_factor: Option<f64>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

impl SimulateArgs {
    /// Applies the flags to `cfg`.
    pub fn apply(&self, cfg: &mut Config) {
        fourbar::models::apply_flag(cfg, self.model.as_deref());
        let s = &mut cfg.simulation;
        set(&mut s.iterations, self.iterations);
        set(&mut s.period_s, self.period_s);
        set(&mut s.integrator, self.integrator);
        set(&mut s.substeps, self.substeps);
        set(&mut s.timing, self.timing);
        set(&mut s.operation, self.operation);
        let p = &mut s.plant;
        set(&mut p.viscous_nms_per_rad, self.viscous_nms_per_rad);
        set(&mut p.coulomb_nm, self.coulomb_nm);
        set(&mut p.rotor_inertia_kgm2, self.rotor_inertia_kgm2);
        set(&mut p.encoder_counts_per_rev, self.encoder_counts);
        set(&mut p.noise_std_rad, self.noise_std_rad);
        set(&mut p.noise_std_rad_s, self.noise_std_rad_s);
        set(&mut p.seed, self.seed);
        if self.one_sample_delay {
            // The delay is a property of the drive the controller is told about.
            p.one_sample_delay = true;
            cfg.controller.measurement_delay_samples = 1;
        }
        if self.motor_torque_limit_nm.is_some() {
            p.motor_torque_limit_nm = self.motor_torque_limit_nm;
        }
        let c = &mut cfg.controller;
        set(&mut c.law, self.ct_law);
        set(&mut c.response_time_s, self.response_time_s);
        for (dst, v) in [
            (&mut c.kp, self.ct_kp),
            (&mut c.ki, self.ct_ki),
            (&mut c.kd, self.ct_kd),
        ] {
            if v.is_some() {
                *dst = v;
            }
        }
        if self.torque_limit_nm.is_some() {
            c.torque_limit_link_nm = self.torque_limit_nm;
        }
        set(
            &mut c.model_error.link1_inertia_offset_kgm2,
            self.inertia_offset_kgm2,
        );
        set(&mut c.model_error.inertia_scale, self.inertia_scale);
        let l = &mut cfg.ilc;
        set(&mut l.law, self.law);
        set(&mut l.kp, self.kp);
        set(&mut l.kd, self.kd);
        set(&mut l.ki, self.ki);
        set(&mut l.kc, self.kc);
        set(&mut l.derivative, self.derivative);
        set(&mut l.lead_samples, self.lead_samples);
        set(&mut l.injection, self.injection);
        set(&mut l.edge, self.edge);
        match (self.q_cutoff_hz, self.q_order, l.q_filter) {
            (Some(0.0), _, _) => l.q_filter = QFilter::None,
            (Some(cutoff_hz), order, QFilter::Butterworth { order: o, .. }) => {
                l.q_filter = QFilter::Butterworth {
                    cutoff_hz,
                    order: order.unwrap_or(o),
                };
            }
            (Some(cutoff_hz), order, _) => {
                l.q_filter = QFilter::Butterworth {
                    cutoff_hz,
                    order: order.unwrap_or(2),
                };
            }
            (None, Some(order), QFilter::Butterworth { cutoff_hz, .. }) => {
                l.q_filter = QFilter::Butterworth { cutoff_hz, order };
            }
            _ => {}
        }
        if self.no_watchdog {
            l.watchdog.enabled = false;
        }
        set(&mut l.watchdog.action, self.watchdog_action);
        set(&mut l.watchdog.floor, self.watchdog_floor);
        if self.no_samples {
            cfg.log.per_sample = false;
        }
        if self.no_log {
            cfg.log.enabled = false;
        }
        if let Some(d) = &self.log_dir {
            cfg.log.directory = d.display().to_string();
        }
    }
}

fn set<T: Copy>(dst: &mut T, v: Option<T>) {
    if let Some(v) = v {
        *dst = v;
    }
}

/// The configuration of a command line: the file (validated as the file), then the flags
/// (validated as the command line).
///
/// # Errors
/// The first invalid value, naming the file or "command line".
pub fn effective_config(args: &SimulateArgs) -> Result<Config, Error> {
    let mut cfg = super::load_config(args.config.as_deref())?;
    args.apply(&mut cfg);
    // As `--law p --kd 0.5` is refused: a learning gain the chosen law does not use.
    if cfg.ilc.law == LawKind::None {
        for (flag, v) in [("kp", args.kp), ("kd", args.kd), ("ki", args.ki)] {
            if let Some(v) = v
                && v != 0.0
            {
                return Err(Error::flag(
                    flag,
                    format!("law \"none\" has no {flag} term (got {v}); choose --law p, pd or pid"),
                ));
            }
        }
    }
    cfg.validate().map_err(|mut e| {
        if let Error::Config(c) = &mut e {
            c.origin = "command line".to_owned();
        }
        e
    })?;
    Ok(cfg)
}

/// The sink of `fourbar simulate`: a progress bar and, optionally, the MCAP log.
struct Progress {
    bar: ProgressBar,
    first_rms: f64,
    first_max: f64,
    log: Option<LogSender>,
    per_sample: bool,
    ratio: f64,
    cycle_s: f64,
    every: usize,
    iterations: usize,
    /// The rows of the summary table (iterations of [`TABLE_ITERATIONS`]) and the last one:
    /// memory does not grow with the iterations.
    table: Vec<IterationMetrics>,
    last: Option<IterationMetrics>,
    csv: Option<MetricsCsv>,
    /// Every iteration's RMS for the terminal plot, up to [`PLOT_ITERATIONS`] (8 bytes each).
    plot_rms: Vec<f64>,
    /// Real-time pacing: the wall-clock start and the factor (robot seconds per wall second).
    pace: Option<(std::time::Instant, f64)>,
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
const PLOT_ITERATIONS: usize = 100_000;

/// The metrics CSV, written row by row as iterations complete (opened before the run, so a
/// path that cannot be written is refused before any computing).
struct MetricsCsv {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    first: Option<(f64, f64)>,
    error: Option<std::io::Error>,
}

impl MetricsCsv {
    fn create(path: &std::path::Path) -> Result<Self, Error> {
        super::check_output(path)?;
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

    fn row(&mut self, m: &IterationMetrics) {
        let (r1, m1) = *self.first.get_or_insert((m.rms_rad, m.max_abs_rad));
        self.write(&metrics_csv_row(m, r1, m1));
    }

    fn finish(mut self) -> Result<PathBuf, Error> {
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
            state_name(m.learning)
        );
    }
    out
}

/// Lower-case name of a learning state.
#[must_use]
pub fn state_name(s: ilc::LearningState) -> &'static str {
    match s {
        ilc::LearningState::Learning => "learning",
        ilc::LearningState::Frozen => "frozen",
        ilc::LearningState::RolledBack => "rolled_back",
    }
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
            state_name(m.learning)
        );
    }
    s
}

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
