//! The experiment runner: K cycles of the ILC trajectory on the simulated plant under computed
//! torque with a (possibly perturbed) controller model, with the timing, integrator,
//! operation and plant effects of a [`Config`].
//!
//! Memory does not grow with K: per-iteration metrics stream to a [`RunSink`]; whole time
//! series are kept only with [`RunOptions::keep_series`], as iterations × samples matrices in
//! row-major `Vec<f64>` (handed to numpy without copying).
//!
//! ```
//! use fourbar::config::Config;
//! use fourbar::runner::{RunOptions, run};
//!
//! let mut cfg = Config::default();
//! cfg.simulation.iterations = 3;
//! let result = run(&cfg, &RunOptions::default(), &mut ()).unwrap();
//! assert_eq!(result.completed_iterations, 3);
//! // Learning lowers the error from the first iteration (computed torque alone) on.
//! let m = result.metrics;
//! assert!(m[2].rms_rad < 0.5 * m[0].rms_rad);
//! ```

use std::sync::atomic::{AtomicBool, Ordering};

use fourbar_core::params::RobotParams;
use fourbar_core::{FourBarModel, Model, ModelError, Plant};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::config::{Config, Operation, Timing};
use crate::controller::{Controller, CycleSummary, ScaledModel, StepOutput};
use crate::error::Error;

/// How to run (what the configuration does not say).
#[derive(Clone, Copy, Debug, Default)]
pub struct RunOptions<'a> {
    /// Keep every sample of every iteration in [`RunResult::series`] (memory grows with K).
    pub keep_series: bool,
    /// Do not keep [`RunResult::metrics`] (only the sink sees them): constant memory in K.
    pub drop_metrics: bool,
    /// Checked at every sample; when set, the run stops and returns the cycles it completed
    /// (a cycle in progress is dropped), with [`RunResult::cancelled`] set.
    pub cancel: Option<&'a AtomicBool>,
}

/// The iterations the summary table shows.
pub const TABLE_ITERATIONS: [usize; 8] = [1, 2, 5, 10, 20, 50, 100, 200];

/// The metrics of one iteration (cycle).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IterationMetrics {
    /// 1-based iteration.
    pub iteration: usize,
    /// RMS of the true error θd − θ over the cycle (eq 5.1), rad.
    pub rms_rad: f64,
    /// Max |θd − θ| over the cycle, rad.
    pub max_abs_rad: f64,
    /// RMS of the measured error the learner saw (with noise and quantisation), rad.
    pub rms_measured_rad: f64,
    /// Max |measured error|, rad.
    pub max_abs_measured_rad: f64,
    /// Max |τ_link| applied to the plant, N·m.
    pub max_abs_tau_link_nm: f64,
    /// Max |τ_motor| applied to the plant, N·m.
    pub max_abs_tau_motor_nm: f64,
    /// RMS of the learned correction applied during the cycle (rad, or N·m for parallel).
    pub rms_correction: f64,
    /// Samples saturated by the controller's or the motor's torque limit.
    pub saturated_samples: usize,
    /// The learner's state after this cycle's update.
    pub learning: ilc::LearningState,
    /// The watchdog's action at this cycle's end, if any (its iteration numbers are the `ilc`
    /// crate's, 0-based: add 1 to compare with [`IterationMetrics::iteration`]).
    pub watchdog: Option<ilc::WatchdogEvent>,
}

/// One sample, for sinks that log per-sample data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleRecord {
    /// 1-based iteration.
    pub iteration: usize,
    /// Simulated time since the start of the run, s.
    pub t_s: f64,
    /// The true plant angle, rad.
    pub theta_rad: f64,
    /// The true plant velocity, rad/s.
    pub theta_d_rad_s: f64,
    /// The measured angle the controller saw, rad.
    pub measured_theta_rad: f64,
    /// The measured velocity the controller saw, rad/s.
    pub measured_theta_d_rad_s: f64,
    /// Link-side torque applied to the plant (after the motor's saturation), N·m.
    pub applied_tau_link_nm: f64,
    /// Everything the controller computed.
    pub step: StepOutput,
}

/// What a run is, for sinks (the logger stores it with the log).
#[derive(Clone, Copy, Debug)]
pub struct RunInfo<'a> {
    /// The whole configuration.
    pub config: &'a Config,
    /// Samples per cycle.
    pub samples_per_cycle: usize,
    /// The feedback gains in use.
    pub gains: fourbar_core::PidGains,
}

/// Receives a run as it happens. Every method has an empty default; `()` is the sink that
/// ignores everything. The runner is generic over the sink, so per-sample calls are static
/// dispatch and cost nothing unless [`RunSink::wants_samples`] says so.
pub trait RunSink {
    /// Whether [`RunSink::on_sample`] should be called (asked once per run).
    fn wants_samples(&self) -> bool {
        false
    }
    /// Before the first cycle.
    fn on_start(&mut self, _info: &RunInfo<'_>) {}
    /// After every sample (only if [`RunSink::wants_samples`]). Must not block.
    fn on_sample(&mut self, _record: &SampleRecord) {}
    /// Before every sample, whatever [`RunSink::wants_samples`] says: the place to look for a
    /// cancellation that must be polled (a Python signal). Must be cheap.
    fn poll(&mut self) {}
    /// After every cycle: the place for a progress bar and for streaming metrics.
    fn on_iteration(&mut self, _metrics: &IterationMetrics) {}
    /// After the last cycle (also after a cancellation).
    fn on_finish(&mut self, _result: &RunResult) {}
}

impl RunSink for () {}

impl<S: RunSink + ?Sized> RunSink for &mut S {
    fn wants_samples(&self) -> bool {
        (**self).wants_samples()
    }
    fn on_start(&mut self, info: &RunInfo<'_>) {
        (**self).on_start(info);
    }
    fn on_sample(&mut self, record: &SampleRecord) {
        (**self).on_sample(record);
    }
    fn poll(&mut self) {
        (**self).poll();
    }
    fn on_iteration(&mut self, metrics: &IterationMetrics) {
        (**self).on_iteration(metrics);
    }
    fn on_finish(&mut self, result: &RunResult) {
        (**self).on_finish(result);
    }
}

/// Full time series of a run, iterations × samples, row-major (`index = k·samples + i`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    /// Rows (iterations completed).
    pub iterations: usize,
    /// Columns (samples per cycle).
    pub samples: usize,
    /// Time within the cycle, s (one row).
    pub t_s: Vec<f64>,
    /// Desired angle θd, rad (one row: every cycle is identical up to a full-rotation offset).
    pub desired_rad: Vec<f64>,
    /// True plant angle, rad.
    pub theta_rad: Vec<f64>,
    /// True plant velocity, rad/s.
    pub theta_d_rad_s: Vec<f64>,
    /// True error θd − θ, rad.
    pub error_rad: Vec<f64>,
    /// Position reference handed to computed torque, rad.
    pub reference_rad: Vec<f64>,
    /// Learned correction (rad, or N·m for parallel injection).
    pub correction: Vec<f64>,
    /// Link-side torque applied to the plant, N·m.
    pub tau_link_nm: Vec<f64>,
    /// Motor-side torque applied, N·m.
    pub tau_motor_nm: Vec<f64>,
}

impl Series {
    fn matrices(&mut self) -> [&mut Vec<f64>; SERIES_MATRICES] {
        [
            &mut self.theta_rad,
            &mut self.theta_d_rad_s,
            &mut self.error_rad,
            &mut self.reference_rad,
            &mut self.correction,
            &mut self.tau_link_nm,
            &mut self.tau_motor_nm,
        ]
    }
}

/// The outcome of a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunResult {
    /// Iterations completed.
    pub completed_iterations: usize,
    /// Whether the run stopped early on the cancellation flag.
    pub cancelled: bool,
    /// Samples per cycle.
    pub samples_per_cycle: usize,
    /// Per-iteration metrics (empty with [`RunOptions::drop_metrics`]).
    pub metrics: Vec<IterationMetrics>,
    /// First iteration's metrics.
    pub first: Option<IterationMetrics>,
    /// Last iteration's metrics.
    pub last: Option<IterationMetrics>,
    /// The iteration with the lowest RMS error.
    pub best: Option<IterationMetrics>,
    /// Every watchdog action (at most a few: each stops learning).
    pub watchdog_events: Vec<ilc::WatchdogEvent>,
    /// Full time series, with [`RunOptions::keep_series`].
    pub series: Option<Series>,
}

/// The controller's model: the robot with the configured model error.
///
/// # Errors
/// [`Error::Config`] when the perturbed parameters are not a valid robot.
pub fn controller_model(cfg: &Config) -> Result<ScaledModel<FourBarModel>, Error> {
    let p = cfg
        .robot
        .with_link1_inertia_offset(cfg.controller.model_error.link1_inertia_offset_kgm2);
    let inner = FourBarModel::new(p).map_err(|e| Error::field("controller.model_error", e))?;
    Ok(ScaledModel {
        inner,
        inertia_scale: cfg.controller.model_error.inertia_scale,
    })
}

/// The plant's parameters: `simulation.plant.robot` if set, else the robot, plus the plant
/// effects the controller does not know.
#[must_use]
pub fn plant_params(cfg: &Config) -> RobotParams {
    let e = &cfg.simulation.plant;
    let mut p = e.robot.unwrap_or(cfg.robot);
    p.viscous_nms_per_rad += e.viscous_nms_per_rad;
    p.coulomb_nm += e.coulomb_nm;
    p.rotor_inertia_kgm2 += e.rotor_inertia_kgm2;
    if p.coulomb_smoothing_rad_s == 0.0 {
        p.coulomb_smoothing_rad_s = e.coulomb_smoothing_rad_s;
    }
    p
}

/// The plant's model.
///
/// # Errors
/// [`Error::Config`] when the plant parameters are not a valid robot.
pub fn plant_model(cfg: &Config) -> Result<FourBarModel, Error> {
    FourBarModel::new(plant_params(cfg)).map_err(|e| Error::field("simulation.plant", e))
}

/// Runs the experiment of `cfg` on the models it describes: the hand-derived four-bar of its
/// `robot` section, or the mechanism of its `model.file` ([`crate::models`]).
///
/// # Errors
/// [`Error::Config`] for a configuration the runner cannot use; [`Error::Simulation`] when the
/// model cannot be evaluated (the plant left the reachable range, or went non-finite).
pub fn run<S: RunSink>(
    cfg: &Config,
    options: &RunOptions<'_>,
    sink: &mut S,
) -> Result<RunResult, Error> {
    cfg.validate()?;
    // The hand-derived four-bar, or the model imported from `model.file` (thesis 6.2.1).
    let (plant, controller) = crate::models::plant_and_controller(cfg)?;
    run_with_models(cfg, plant, controller, options, sink)
}

/// Measurement of the plant state: noise, encoder quantisation, one-sample delay.
struct Sensor {
    rng: Xoshiro256PlusPlus,
    noise_pos: Option<Normal<f64>>,
    noise_vel: Option<Normal<f64>>,
    /// Quantisation step on the link side, rad (0 = none).
    step_rad: f64,
    period_s: f64,
    delay: bool,
    prev_quantised_rad: f64,
    delayed: (f64, f64),
    /// Noise drawn for the current period (held over it in continuous timing).
    n_pos: f64,
    n_vel: f64,
}

impl Sensor {
    /// `ratio`: the plant's transmission ratio (motor turns per link turn), which sets the
    /// encoder's link-side resolution; an imported model's may differ from `robot`'s.
    fn new(cfg: &Config, theta0_rad: f64, ratio: f64) -> Self {
        let p = &cfg.simulation.plant;
        let normal = |std: f64| {
            if std > 0.0 {
                Normal::new(0.0, std).ok()
            } else {
                None
            }
        };
        let step_rad = if p.encoder_counts_per_rev > 0 {
            core::f64::consts::TAU / (f64::from(p.encoder_counts_per_rev) * ratio)
        } else {
            0.0
        };
        let mut s = Self {
            rng: Xoshiro256PlusPlus::seed_from_u64(p.seed),
            noise_pos: normal(p.noise_std_rad),
            noise_vel: normal(p.noise_std_rad_s),
            step_rad,
            period_s: cfg.simulation.period_s,
            delay: p.one_sample_delay,
            prev_quantised_rad: 0.0,
            delayed: (theta0_rad, 0.0),
            n_pos: 0.0,
            n_vel: 0.0,
        };
        s.restart(theta0_rad);
        s
    }

    fn restart(&mut self, theta0_rad: f64) {
        self.prev_quantised_rad = self.quantise(theta0_rad);
        self.delayed = (self.prev_quantised_rad, 0.0);
    }

    #[inline]
    fn quantise(&self, theta_rad: f64) -> f64 {
        if self.step_rad > 0.0 {
            (theta_rad / self.step_rad).round() * self.step_rad
        } else {
            theta_rad
        }
    }

    /// Draws this period's noise.
    #[inline]
    fn draw(&mut self) {
        if let Some(d) = self.noise_pos {
            self.n_pos = d.sample(&mut self.rng);
        }
        if let Some(d) = self.noise_vel {
            self.n_vel = d.sample(&mut self.rng);
        }
    }

    /// The sampled measurement at a control instant: the angle with noise, quantised; the
    /// velocity as a drive computes it from a quantised encoder (backward difference) or with
    /// noise when there is no quantisation; then the optional one-sample delay.
    #[inline]
    fn sample(&mut self, theta_rad: f64, theta_d_rad_s: f64) -> (f64, f64) {
        self.draw();
        let q = self.quantise(theta_rad + self.n_pos);
        let v = if self.step_rad > 0.0 {
            (q - self.prev_quantised_rad) / self.period_s + self.n_vel
        } else {
            theta_d_rad_s + self.n_vel
        };
        self.prev_quantised_rad = q;
        if self.delay {
            core::mem::replace(&mut self.delayed, (q, v))
        } else {
            (q, v)
        }
    }

    /// The measurement at an integrator stage (continuous timing): this period's noise held,
    /// the angle quantised, the velocity from an ideal tachometer plus noise (a backward
    /// difference has no continuous-time meaning).
    #[inline]
    fn stage(&self, theta_rad: f64, theta_d_rad_s: f64) -> (f64, f64) {
        (
            self.quantise(theta_rad + self.n_pos),
            theta_d_rad_s + self.n_vel,
        )
    }
}

/// Running per-cycle statistics of the true error and the applied torque.
#[derive(Clone, Copy, Debug, Default)]
struct Stats {
    sum_sq: f64,
    max_abs: f64,
    max_tau: f64,
    max_tau_motor: f64,
    saturated: usize,
    samples: usize,
}

impl Stats {
    #[inline]
    fn add(&mut self, e: f64, tau: f64, tau_motor: f64, saturated: bool) {
        self.sum_sq += e * e;
        self.max_abs = self.max_abs.max(e.abs());
        self.max_tau = self.max_tau.max(tau.abs());
        self.max_tau_motor = self.max_tau_motor.max(tau_motor.abs());
        self.saturated += usize::from(saturated);
        self.samples += 1;
    }

    fn metrics(&self, s: &CycleSummary) -> IterationMetrics {
        let n = self.samples.max(1) as f64;
        let m = &s.report.metrics;
        IterationMetrics {
            iteration: s.iteration,
            rms_rad: (self.sum_sq / n).sqrt(),
            max_abs_rad: self.max_abs,
            rms_measured_rad: m.rms_error,
            max_abs_measured_rad: m.max_abs_error,
            max_abs_tau_link_nm: self.max_tau,
            max_abs_tau_motor_nm: self.max_tau_motor,
            rms_correction: m.rms_correction,
            saturated_samples: self.saturated,
            learning: s.report.state,
            watchdog: s.report.event,
        }
    }
}

/// Appends one sample to the series.
struct Recorder {
    series: Series,
}

/// The per-sample matrices of [`Series`] (7 of them, iterations × samples).
const SERIES_MATRICES: usize = 7;

/// The machine's physical memory, bytes (`None` when the system does not say).
fn physical_memory_bytes() -> Option<u64> {
    // SAFETY: sysconf has no preconditions; it returns -1 for an unknown name.
    let (pages, page) = unsafe {
        (
            libc::sysconf(libc::_SC_PHYS_PAGES),
            libc::sysconf(libc::_SC_PAGESIZE),
        )
    };
    let pages = u64::try_from(pages).ok()?;
    let page = u64::try_from(page).ok()?;
    pages.checked_mul(page)
}

/// Refuses, before the run, to keep more than the machine's memory: the per-iteration
/// metrics (unless dropped) and, with [`RunOptions::keep_series`], every sample.
fn check_kept_memory(options: &RunOptions<'_>, iterations: usize, n: usize) -> Result<(), Error> {
    let mut bytes: u128 = 0;
    let mut what = Vec::new();
    if !options.drop_metrics {
        bytes += (iterations as u128) * (core::mem::size_of::<IterationMetrics>() as u128);
        what.push("per-iteration metrics");
    }
    if options.keep_series {
        bytes += (iterations as u128) * (n as u128) * (SERIES_MATRICES as u128) * 8;
        what.push("every sample");
    }
    let Some(memory) = physical_memory_bytes() else {
        return Ok(());
    };
    if bytes > u128::from(memory) {
        let gb = |b: u128| b as f64 / 1e9;
        return Err(Error::field(
            "simulation.iterations",
            format!(
                "keeping {} of {iterations} iterations needs {:.1} GB, more than this machine's \
                 {:.1} GB of memory (run fewer iterations, or keep less)",
                what.join(" and "),
                gb(bytes),
                gb(u128::from(memory))
            ),
        ));
    }
    Ok(())
}

impl Recorder {
    fn new(samples: usize, iterations: usize, period_s: f64) -> Self {
        let cap = samples * iterations;
        let mut series = Series {
            iterations: 0,
            samples,
            ..Series::default()
        };
        for v in series.matrices() {
            v.reserve_exact(cap);
        }
        {
            series.t_s = (0..samples).map(|i| i as f64 * period_s).collect();
        }
        Self { series }
    }

    /// Drops the samples of a cycle in progress (a cancelled run keeps whole cycles only).
    fn drop_partial_cycle(&mut self) {
        let keep = self.series.iterations * self.series.samples;
        for v in self.series.matrices() {
            v.truncate(keep);
        }
        if keep == 0 {
            self.series.desired_rad.clear();
        }
    }

    #[inline]
    fn push(&mut self, r: &SampleRecord, tau_motor_nm: f64) {
        let s = &mut self.series;
        if s.iterations == 0 && s.desired_rad.len() < s.samples {
            s.desired_rad.push(r.step.desired.pos_rad);
        }
        s.theta_rad.push(r.theta_rad);
        s.theta_d_rad_s.push(r.theta_d_rad_s);
        s.error_rad.push(r.step.desired.pos_rad - r.theta_rad);
        s.reference_rad.push(r.step.reference.pos_rad);
        s.correction.push(r.step.correction);
        s.tau_link_nm.push(r.applied_tau_link_nm);
        s.tau_motor_nm.push(tau_motor_nm);
    }
}

/// How the controller and the plant meet within one control period: chosen once per run, so
/// the per-sample loop is monomorphised for it.
trait Period<P: Model, C: Model> {
    /// The measurement at the sample instant and the controller's step on it (recording the
    /// error for the learner).
    fn control(
        &mut self,
        ctrl: &mut Controller<C>,
        sensor: &mut Sensor,
        plant: &Plant<P>,
        i: usize,
    ) -> Result<(StepOutput, f64, f64), ModelError>;

    /// The plant over the period, from the applied torque `tau` (sampled) or with the
    /// controller evaluated at every integrator stage (continuous).
    fn advance(
        &mut self,
        ctrl: &Controller<C>,
        sensor: &Sensor,
        plant: &mut Plant<P>,
        i: usize,
        tau: f64,
    ) -> Result<(), ModelError>;

    /// Back to a zero PID integral (operation with a reset between cycles).
    fn restart(&mut self) {}
}

/// Sampled timing: the torque is computed at the sample instant and held over the period
/// (zero-order hold, as a real controller does); the integral advances by forward Euler.
struct Sampled {
    substeps: u32,
    h_s: f64,
}

impl<P: Model, C: Model> Period<P, C> for Sampled {
    #[inline(always)]
    fn control(
        &mut self,
        ctrl: &mut Controller<C>,
        sensor: &mut Sensor,
        plant: &Plant<P>,
        i: usize,
    ) -> Result<(StepOutput, f64, f64), ModelError> {
        let (tm, tdm) = sensor.sample(plant.theta1_rad, plant.theta1d_rad_s);
        Ok((ctrl.step(i, tm, tdm)?, tm, tdm))
    }

    #[inline(always)]
    fn advance(
        &mut self,
        _ctrl: &Controller<C>,
        _sensor: &Sensor,
        plant: &mut Plant<P>,
        _i: usize,
        tau: f64,
    ) -> Result<(), ModelError> {
        for _ in 0..self.substeps {
            plant.step(tau, self.h_s)?;
        }
        Ok(())
    }
}

/// Continuous timing: the controller is evaluated at every integrator stage (the thesis's
/// Simulink setup), the PID integral is a third ODE state, this period's noise is held.
struct Continuous {
    substeps: u32,
    h_s: f64,
    period_s: f64,
    integrator: fourbar_core::Integrator,
    motor_limit_link_nm: f64,
    integral_rad_s: f64,
}

impl<P: Model, C: Model> Period<P, C> for Continuous {
    #[inline(always)]
    fn control(
        &mut self,
        ctrl: &mut Controller<C>,
        sensor: &mut Sensor,
        plant: &Plant<P>,
        i: usize,
    ) -> Result<(StepOutput, f64, f64), ModelError> {
        sensor.draw();
        let (tm, tdm) = sensor.stage(plant.theta1_rad, plant.theta1d_rad_s);
        ctrl.set_integral(self.integral_rad_s);
        Ok((ctrl.observe(i, tm, tdm)?, tm, tdm))
    }

    #[inline(always)]
    fn advance(
        &mut self,
        ctrl: &Controller<C>,
        sensor: &Sensor,
        plant: &mut Plant<P>,
        i: usize,
        _tau: f64,
    ) -> Result<(), ModelError> {
        let lim = self.motor_limit_link_nm;
        let model = &plant.model;
        let mut x = [plant.theta1_rad, plant.theta1d_rad_s, self.integral_rad_s];
        for s in 0..self.substeps {
            x = self.integrator.step(
                |t, y: &[f64; 3]| -> Result<[f64; 3], ModelError> {
                    let (ym, ydm) = sensor.stage(y[0], y[1]);
                    let o = ctrl.evaluate(i, t, ym, ydm, y[2])?;
                    let acc = model.forward_dynamics(y[0], y[1], o.tau_link_nm.clamp(-lim, lim))?;
                    Ok([y[1], acc, o.integral_rate_rad])
                },
                f64::from(s) * self.h_s,
                &x,
                self.h_s,
            )?;
        }
        if !x.iter().all(|v| v.is_finite()) {
            return Err(ModelError::NonFinite);
        }
        // As Plant::step: no subnormal state when the plant comes to rest.
        plant.theta1_rad = fourbar_core::plant::flush_tiny(x[0]);
        plant.theta1d_rad_s = fourbar_core::plant::flush_tiny(x[1]);
        plant.t_s += self.period_s;
        self.integral_rad_s = x[2];
        Ok(())
    }

    fn restart(&mut self) {
        self.integral_rad_s = 0.0;
    }
}

/// Runs the experiment of `cfg` with explicit plant and controller models (a model built from a
/// mechanism file, say). The configuration's `robot` section is then not used (the encoder's
/// resolution follows the plant model's transmission ratio); validation of `cfg` is the
/// caller's job.
///
/// # Errors
/// As [`run`].
pub fn run_with_models<P: Model, C: Model, S: RunSink>(
    cfg: &Config,
    plant_model: P,
    controller_model: C,
    options: &RunOptions<'_>,
    sink: &mut S,
) -> Result<RunResult, Error> {
    let sim = &cfg.simulation;
    let substeps = sim.substeps.max(1);
    let h_s = sim.period_s / f64::from(substeps);
    let motor_limit_link_nm = sim
        .plant
        .motor_torque_limit_nm
        .map_or(f64::INFINITY, |l| l * plant_model.transmission_ratio());
    let ctrl = crate::controller::build(controller_model, cfg)?;
    match sim.timing {
        Timing::Sampled => run_loop(
            cfg,
            plant_model,
            ctrl,
            Sampled { substeps, h_s },
            options,
            sink,
        ),
        Timing::Continuous => run_loop(
            cfg,
            plant_model,
            ctrl,
            Continuous {
                substeps,
                h_s,
                period_s: sim.period_s,
                integrator: sim.integrator,
                motor_limit_link_nm,
                integral_rad_s: 0.0,
            },
            options,
            sink,
        ),
    }
}

/// The loop over cycles and samples: controller, plant and sink, with the timing `period`.
fn run_loop<P: Model, C: Model, T: Period<P, C>, S: RunSink>(
    cfg: &Config,
    plant_model: P,
    mut ctrl: Box<Controller<C>>,
    mut period: T,
    options: &RunOptions<'_>,
    sink: &mut S,
) -> Result<RunResult, Error> {
    let sim = &cfg.simulation;
    let period_s = sim.period_s;
    let n = ctrl.samples_per_cycle();
    let iterations = sim.iterations as usize;
    let theta0 = ctrl.desired(0).pos_rad;
    let mut plant = Plant::new(plant_model, theta0, sim.integrator);
    let ratio = plant.model.transmission_ratio();
    let mut sensor = Sensor::new(cfg, theta0, ratio);
    let motor_limit_link_nm = sim
        .plant
        .motor_torque_limit_nm
        .map_or(f64::INFINITY, |l| l * ratio);

    check_kept_memory(options, iterations, n)?;
    let wants_samples = sink.wants_samples();
    let mut recorder = options
        .keep_series
        .then(|| Recorder::new(n, iterations, period_s));
    let mut result = RunResult {
        samples_per_cycle: n,
        ..RunResult::default()
    };
    sink.on_start(&RunInfo {
        config: cfg,
        samples_per_cycle: n,
        gains: ctrl.gains(),
    });

    let sim_error = |iteration: usize, sample: usize, source: ModelError| Error::Simulation {
        iteration,
        sample,
        source,
    };
    let cancelled = || options.cancel.is_some_and(|c| c.load(Ordering::Relaxed));
    'cycles: for k in 1..=iterations {
        if k > 1 && sim.operation == Operation::Reset {
            plant.theta1_rad = theta0;
            plant.theta1d_rad_s = 0.0;
            ctrl.restart();
            period.restart();
            sensor.restart(theta0);
        }
        let mut stats = Stats::default();
        let t_cycle0 = (k - 1) as f64 * n as f64 * period_s;
        for i in 0..n {
            // At every sample, not only between cycles: a cycle can take long (many substeps,
            // a long cycle), and Ctrl-C must answer within a fraction of a second.
            sink.poll();
            if cancelled() {
                result.cancelled = true;
                if let Some(r) = recorder.as_mut() {
                    r.drop_partial_cycle();
                }
                break 'cycles;
            }
            let theta = plant.theta1_rad;
            let theta_d = plant.theta1d_rad_s;
            let (out, tm, tdm) = period
                .control(&mut ctrl, &mut sensor, &plant, i)
                .map_err(|e| sim_error(k, i, e))?;
            let tau = out
                .tau_link_nm
                .clamp(-motor_limit_link_nm, motor_limit_link_nm);
            stats.add(
                out.desired.pos_rad - theta,
                tau,
                tau / ratio,
                out.saturated || tau != out.tau_link_nm,
            );
            if wants_samples || recorder.is_some() {
                let record = SampleRecord {
                    iteration: k,
                    t_s: t_cycle0 + i as f64 * period_s,
                    theta_rad: theta,
                    theta_d_rad_s: theta_d,
                    measured_theta_rad: tm,
                    measured_theta_d_rad_s: tdm,
                    applied_tau_link_nm: tau,
                    step: out,
                };
                if wants_samples {
                    sink.on_sample(&record);
                }
                if let Some(r) = recorder.as_mut() {
                    r.push(&record, tau / ratio);
                }
            }
            period
                .advance(&ctrl, &sensor, &mut plant, i, tau)
                .map_err(|e| sim_error(k, i, e))?;
        }
        let summary = ctrl.end_cycle()?;
        let metrics = stats.metrics(&summary);
        if let Some(r) = recorder.as_mut() {
            r.series.iterations = k;
        }
        result.record(metrics, options);
        sink.on_iteration(&metrics);
    }
    result.series = recorder.map(|r| r.series);
    sink.on_finish(&result);
    Ok(result)
}

impl RunResult {
    /// Adds a finished iteration.
    fn record(&mut self, metrics: IterationMetrics, options: &RunOptions<'_>) {
        if let Some(e) = metrics.watchdog {
            self.watchdog_events.push(e);
        }
        if self.first.is_none() {
            self.first = Some(metrics);
        }
        if self.best.is_none_or(|b| metrics.rms_rad < b.rms_rad) {
            self.best = Some(metrics);
        }
        self.last = Some(metrics);
        self.completed_iterations = metrics.iteration;
        if !options.drop_metrics {
            self.metrics.push(metrics);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::config::LawKind;

    fn short(iterations: u32) -> Config {
        let mut cfg = Config::default();
        cfg.simulation.iterations = iterations;
        cfg
    }

    #[test]
    fn series_are_row_major_iterations_by_samples() {
        let cfg = short(2);
        let r = run(
            &cfg,
            &RunOptions {
                keep_series: true,
                ..RunOptions::default()
            },
            &mut (),
        )
        .unwrap();
        let s = r.series.unwrap();
        assert_eq!((s.iterations, s.samples), (2, 3000));
        assert_eq!(s.theta_rad.len(), 6000);
        assert_eq!(s.desired_rad.len(), 3000);
        for k in 0..2 {
            let row = &s.error_rad[k * 3000..(k + 1) * 3000];
            let sq: f64 = row.iter().map(|e| e * e).sum();
            let rms = (sq / 3000.0).sqrt();
            assert!((rms - r.metrics[k].rms_rad).abs() <= 1e-12 * rms);
            for i in [0, 1234, 2999] {
                let j = k * 3000 + i;
                assert_eq!(s.error_rad[j], s.desired_rad[i] - s.theta_rad[j]);
            }
        }
    }

    #[test]
    fn reset_operation_without_learning_repeats_every_cycle_exactly() {
        let mut cfg = short(3);
        cfg.ilc.law = LawKind::None;
        cfg.simulation.operation = Operation::Reset;
        let m = run(&cfg, &RunOptions::default(), &mut ()).unwrap().metrics;
        assert_eq!(m[0].rms_rad, m[1].rms_rad);
        assert_eq!(m[1].max_abs_rad, m[2].max_abs_rad);
    }

    #[test]
    fn cancellation_between_cycles_returns_what_was_done() {
        struct StopAfter<'a>(usize, &'a AtomicBool);
        impl RunSink for StopAfter<'_> {
            fn on_iteration(&mut self, m: &IterationMetrics) {
                if m.iteration == self.0 {
                    self.1.store(true, Ordering::Relaxed);
                }
            }
        }
        let flag = AtomicBool::new(false);
        let cfg = short(10);
        let r = run(
            &cfg,
            &RunOptions {
                cancel: Some(&flag),
                ..RunOptions::default()
            },
            &mut StopAfter(2, &flag),
        )
        .unwrap();
        assert!(r.cancelled);
        assert_eq!(r.completed_iterations, 2);
        assert_eq!(r.metrics.len(), 2);
    }

    #[test]
    fn a_kept_series_larger_than_memory_is_refused_before_running() {
        let cfg = short(u32::MAX);
        let keep = RunOptions {
            keep_series: true,
            ..RunOptions::default()
        };
        let e = run(&cfg, &keep, &mut ()).unwrap_err();
        let msg = e.to_string();
        assert_eq!(e.exit_code(), 2, "{msg}");
        // 4294967295 iterations x (3000 samples x 7 x 8 B + the metrics).
        assert!(msg.contains("needs 72"), "{msg}");
        assert!(msg.contains("GB of memory"), "{msg}");
    }

    #[test]
    fn cancellation_within_a_cycle_drops_the_partial_cycle() {
        struct StopAt<'a>(&'a AtomicBool);
        impl RunSink for StopAt<'_> {
            fn wants_samples(&self) -> bool {
                true
            }
            fn on_sample(&mut self, r: &SampleRecord) {
                if r.iteration == 2 && r.step.sample_index == 100 {
                    self.0.store(true, Ordering::Relaxed);
                }
            }
        }
        let flag = AtomicBool::new(false);
        let r = run(
            &short(5),
            &RunOptions {
                cancel: Some(&flag),
                keep_series: true,
                ..RunOptions::default()
            },
            &mut StopAt(&flag),
        )
        .unwrap();
        assert!(r.cancelled);
        assert_eq!((r.completed_iterations, r.metrics.len()), (1, 1));
        let s = r.series.unwrap();
        assert_eq!(
            (s.iterations, s.theta_rad.len(), s.tau_motor_nm.len()),
            (1, 3000, 3000)
        );
    }

    #[test]
    fn sinks_see_every_sample_only_when_they_ask() {
        #[derive(Default)]
        struct Count(usize, usize, bool);
        impl RunSink for Count {
            fn wants_samples(&self) -> bool {
                self.2
            }
            fn on_sample(&mut self, _r: &SampleRecord) {
                self.0 += 1;
            }
            fn on_iteration(&mut self, _m: &IterationMetrics) {
                self.1 += 1;
            }
        }
        let cfg = short(2);
        let mut c = Count(0, 0, true);
        run(&cfg, &RunOptions::default(), &mut c).unwrap();
        assert_eq!((c.0, c.1), (6000, 2));
        let mut c = Count(0, 0, false);
        run(&cfg, &RunOptions::default(), &mut c).unwrap();
        assert_eq!((c.0, c.1), (0, 2));
    }

    #[test]
    fn noise_is_reproducible_from_its_seed() {
        let mut cfg = short(2);
        cfg.simulation.plant.noise_std_rad = 1e-4;
        cfg.simulation.plant.encoder_counts_per_rev = 4096;
        let a = run(&cfg, &RunOptions::default(), &mut ()).unwrap().metrics;
        let b = run(&cfg, &RunOptions::default(), &mut ()).unwrap().metrics;
        assert_eq!(a, b);
        cfg.simulation.plant.seed = 2;
        let c = run(&cfg, &RunOptions::default(), &mut ()).unwrap().metrics;
        assert_ne!(a[1].rms_measured_rad, c[1].rms_measured_rad);
    }

    #[test]
    fn quantised_measurement_is_on_the_encoder_grid() {
        let mut cfg = Config::default();
        cfg.simulation.plant.encoder_counts_per_rev = 1000;
        let mut s = Sensor::new(&cfg, 0.0, cfg.robot.transmission_ratio);
        let step = core::f64::consts::TAU / 4000.0;
        let (q, v) = s.sample(0.3 * step + 2.0 * step, 0.0);
        assert!((q - 2.0 * step).abs() < 1e-15);
        // Backward difference of the quantised angle over one period.
        assert!((v - 2.0 * step / 1e-3).abs() < 1e-9);
    }

    #[test]
    fn one_sample_delay_returns_the_previous_measurement() {
        let mut cfg = Config::default();
        cfg.simulation.plant.one_sample_delay = true;
        let mut s = Sensor::new(&cfg, 0.0, cfg.robot.transmission_ratio);
        assert_eq!(s.sample(0.1, 1.0), (0.0, 0.0));
        assert_eq!(s.sample(0.2, 2.0), (0.1, 1.0));
    }

    #[test]
    fn motor_saturation_limits_the_applied_torque() {
        let mut cfg = short(1);
        cfg.simulation.plant.motor_torque_limit_nm = Some(0.005);
        let r = run(
            &cfg,
            &RunOptions {
                keep_series: true,
                ..RunOptions::default()
            },
            &mut (),
        )
        .unwrap();
        let m = r.metrics[0];
        assert!(m.max_abs_tau_motor_nm <= 0.005 + 1e-15);
        assert!(m.saturated_samples > 0);
        let s = r.series.unwrap();
        assert!(s.tau_link_nm.iter().all(|t| t.abs() <= 0.02 + 1e-15));
    }

    #[test]
    fn a_plant_robot_of_its_own_leaves_the_controller_on_the_robot_section() {
        let mut cfg = short(1);
        cfg.controller.model_error.link1_inertia_offset_kgm2 = 0.0;
        let plant = RobotParams {
            m2_kg: 0.2,
            viscous_nms_per_rad: 0.01,
            ..RobotParams::THESIS
        };
        cfg.simulation.plant.robot = Some(plant);
        cfg.simulation.plant.coulomb_nm = 0.003;
        let p = plant_params(&cfg);
        assert_eq!(p.m2_kg, 0.2);
        assert_eq!(p.viscous_nms_per_rad, 0.01);
        // The plant effects still add to the plant's robot.
        assert_eq!(p.coulomb_nm, 0.003);
        assert_eq!(controller_model(&cfg).unwrap().inner.params().m2_kg, 0.166);
        // Exact controller on the robot section, so the plant's difference shows as error
        // (2.2e-2 rad RMS against 2.1e-4 rad, the sampled loop's own, without the override).
        let with = run(&cfg, &RunOptions::default(), &mut ()).unwrap();
        cfg.simulation.plant.robot = None;
        cfg.simulation.plant.coulomb_nm = 0.0;
        let without = run(&cfg, &RunOptions::default(), &mut ()).unwrap();
        let (a, b) = (with.metrics[0].rms_rad, without.metrics[0].rms_rad);
        assert!(a > 10.0 * b, "{a:e} vs {b:e}");
        cfg.simulation.plant.robot = Some(RobotParams {
            m2_kg: -1.0,
            ..RobotParams::THESIS
        });
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("simulation.plant.robot.m2_kg"), "{e}");
    }
}
