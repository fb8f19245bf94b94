//! The controller that runs: reference sampling from a precomputed cycle table, the learned
//! correction at its injection point, computed torque with the controller's (possibly
//! perturbed) model, saturation with anti-windup, alignment of a delayed measurement, and the
//! between-cycle learning update. The offline simulation, the real-time loop with every
//! drive, the linearisation in the analysis, the Python bindings and firmware all run this
//! one type.
//!
//! Storage is fixed at compile time: `N` is the longest cycle, in samples. The step never
//! allocates, locks or does I/O, and the learning update in [`Controller::end_cycle`] works in
//! place on the same buffers. A controller of `N` samples is about `10·8·N` bytes (the
//! learner's seven cycle buffers and the reference table's three): construct it where it will
//! live with [`Controller::init`] — in a `static` or a heap block — rather than by value.
//!
//! ```
//! use core::mem::MaybeUninit;
//! use fourbar_core::controller::{Controller, ControllerSettings};
//! use fourbar_core::FourBarModel;
//!
//! // In firmware this would be a `static`; it is zero bytes in the image (.bss).
//! let mut slot = Box::new(MaybeUninit::<Controller<FourBarModel, 3000>>::uninit());
//! let settings = ControllerSettings::thesis();
//! let c = Controller::init(&mut slot, FourBarModel::thesis(), &settings).unwrap();
//! assert_eq!(c.samples_per_cycle(), 3000);
//! // At rest on the initial setpoint the exact reference needs no torque.
//! let out = c.step(0, 0.0, 0.0).unwrap();
//! assert_eq!((out.error_rad, out.tau_link_nm), (0.0, 0.0));
//! ```

use core::fmt;
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use ilc::{CycleBuffer, IlcConfig, IlcError, Injection, Learner};

use crate::control::{ComputedTorque, CtTerms, PidGains};
use crate::error::ModelError;
use crate::model::Model;
use crate::trajectory::{IlcCycle, Setpoint, Trajectory};

/// What the sampled controller does with the PID integral while the torque saturates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum AntiWindup {
    /// Integrate always.
    None,
    /// Conditional integration: stop integrating while the torque is saturated and the error
    /// would drive it further into saturation.
    #[default]
    Conditional,
}

/// The torque limit and what the integral does at it: the one saturation rule of the stack.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Saturation {
    /// Symmetric link-side torque limit, N·m (`f64::INFINITY`: none).
    pub limit_nm: f64,
    /// Integral handling at the limit.
    pub anti_windup: AntiWindup,
}

impl Saturation {
    /// No limit.
    pub const NONE: Self = Self {
        limit_nm: f64::INFINITY,
        anti_windup: AntiWindup::Conditional,
    };

    /// The torque after the limit, and whether the limit clipped it.
    #[inline]
    #[must_use]
    pub fn clip(&self, tau_nm: f64) -> (f64, bool) {
        let lim = self.limit_nm;
        let tau = tau_nm.clamp(-lim, lim);
        (tau, tau != tau_nm)
    }

    /// Whether the PID integral ∫(r − θ) dt stops for position error `error_rad` (reference
    /// minus measurement) when the command was `tau_nm`: under conditional anti-windup, while
    /// saturated and the error pushing further into the limit.
    #[inline]
    #[must_use]
    pub fn holds_integral(&self, error_rad: f64, tau_nm: f64, saturated: bool) -> bool {
        self.anti_windup == AntiWindup::Conditional && saturated && error_rad * tau_nm > 0.0
    }

    /// The rate of the PID integral: `error_rad`, or 0 while [`Saturation::holds_integral`].
    #[inline]
    #[must_use]
    pub fn integral_rate(&self, error_rad: f64, tau_nm: f64, saturated: bool) -> f64 {
        if self.holds_integral(error_rad, tau_nm, saturated) {
            0.0
        } else {
            error_rad
        }
    }
}

/// Why a controller could not be built or updated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ControlError {
    /// The cycle is not a whole number (≥ 2) of control periods.
    CycleNotWhole {
        /// Cycle length, s.
        cycle_s: f64,
        /// Control period, s.
        period_s: f64,
    },
    /// The cycle has more samples than the controller's storage holds.
    CycleTooLong {
        /// Cycle length, s.
        cycle_s: f64,
        /// Control period, s.
        period_s: f64,
        /// Samples the cycle needs.
        samples: usize,
        /// Samples the storage holds (`N`).
        capacity: usize,
    },
    /// A setting out of its range.
    InvalidSetting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The learner refused its configuration or a correction.
    Ilc(IlcError),
}

impl fmt::Display for ControlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::CycleNotWhole { cycle_s, period_s } => write!(
                f,
                "the cycle of {cycle_s} s is not a whole number (>= 2) of control periods of \
                 {period_s} s ({} periods)",
                cycle_s / period_s
            ),
            Self::CycleTooLong {
                cycle_s,
                period_s,
                samples,
                capacity,
            } => write!(
                f,
                "the cycle of {cycle_s} s at {period_s} s per sample has {samples} samples; the \
                 learning buffers hold at most {capacity}"
            ),
            Self::InvalidSetting { name, value } => {
                write!(f, "{name} = {value} is out of range")
            }
            Self::Ilc(e) => e.fmt(f),
        }
    }
}

impl core::error::Error for ControlError {}

impl From<IlcError> for ControlError {
    fn from(e: IlcError) -> Self {
        Self::Ilc(e)
    }
}

/// Samples in a cycle of `cycle_s` at `period_s` per sample.
///
/// # Errors
/// [`ControlError::CycleNotWhole`] unless the cycle is a whole number (≥ 2) of periods
/// (to 1e-9 relative).
pub fn samples_per_cycle(cycle_s: f64, period_s: f64) -> Result<usize, ControlError> {
    let n = cycle_s / period_s;
    let rounded = libm::round(n);
    if !(n.is_finite() && rounded >= 2.0 && libm::fabs(n - rounded) <= 1e-9 * rounded) {
        return Err(ControlError::CycleNotWhole { cycle_s, period_s });
    }
    // `rounded` is finite, >= 2 and far below usize::MAX for any real experiment.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    Ok(rounded as usize)
}

/// Everything the controller is configured with (the model aside).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerSettings {
    /// The cycle to track.
    pub trajectory: IlcCycle,
    /// Control period, s.
    pub period_s: f64,
    /// Outer-loop gains of computed torque.
    pub gains: PidGains,
    /// Torque limit and anti-windup.
    pub saturation: Saturation,
    /// Samples by which the measurement lags the plant: the learner compares it with the
    /// desired trajectory of that earlier instant.
    pub measurement_delay_samples: usize,
    /// The learning law, Q filter, watchdog, and where the correction enters the loop
    /// ([`IlcConfig::injection`]).
    pub ilc: IlcConfig,
}

impl ControllerSettings {
    /// The thesis scenario at 1 kHz: PID computed torque with Tr = 0.25 s, no torque limit,
    /// and [`IlcConfig::DEFAULT`] (no learning until `ilc.law` is set).
    #[must_use]
    pub fn thesis() -> Self {
        Self {
            trajectory: IlcCycle::THESIS,
            period_s: 1e-3,
            gains: PidGains::pid_from_response_time(0.25),
            saturation: Saturation::NONE,
            measurement_delay_samples: 0,
            ilc: IlcConfig {
                ts_s: 1e-3,
                ..IlcConfig::DEFAULT
            },
        }
    }
}

/// The desired trajectory of one cycle sampled once per control period, so the step reads it
/// instead of evaluating polynomials.
#[derive(Clone, Debug)]
struct ReferenceTable<const N: usize> {
    trajectory: IlcCycle,
    period_s: f64,
    samples: usize,
    pos_rad: CycleBuffer<N>,
    vel_rad_s: CycleBuffer<N>,
    acc_rad_s2: CycleBuffer<N>,
}

impl<const N: usize> ReferenceTable<N> {
    /// Tabulates the first `samples` (≤ N) control periods of `trajectory`.
    fn fill(&mut self, trajectory: IlcCycle, period_s: f64, samples: usize) {
        self.trajectory = trajectory;
        self.period_s = period_s;
        self.samples = samples.min(N);
        for j in 0..self.samples {
            #[allow(clippy::cast_precision_loss)]
            let s = trajectory.sample(j as f64 * period_s);
            self.pos_rad.set(j, s.pos_rad);
            self.vel_rad_s.set(j, s.vel_rad_s);
            self.acc_rad_s2.set(j, s.acc_rad_s2);
        }
    }

    /// The desired setpoint at sample `i` (< samples; no jerk: the controller does not use it).
    #[inline]
    fn at_sample(&self, i: usize) -> Setpoint {
        Setpoint {
            pos_rad: self.pos_rad.get(i),
            vel_rad_s: self.vel_rad_s.get(i),
            acc_rad_s2: self.acc_rad_s2.get(i),
            jerk_rad_s3: 0.0,
        }
    }

    /// The desired setpoint `offset_s` after sample `i`: from the table when the instant is a
    /// sample instant, evaluated from the trajectory otherwise (integrator stages).
    #[inline]
    fn at(&self, i: usize, offset_s: f64) -> Setpoint {
        if offset_s == 0.0 {
            return self.at_sample(i);
        }
        let f = offset_s / self.period_s;
        let r = libm::round(f);
        if libm::fabs(f - r) < 1e-9 && r >= 0.0 {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let j = i + r as usize;
            if j < self.samples {
                return self.at_sample(j);
            }
            #[allow(clippy::cast_precision_loss)]
            return self.trajectory.sample(j as f64 * self.period_s);
        }
        #[allow(clippy::cast_precision_loss)]
        self.trajectory.sample(i as f64 * self.period_s + offset_s)
    }
}

/// The summary [`Controller::end_cycle`] returns for the cycle just finished.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleSummary {
    /// 1-based iteration that just ended.
    pub iteration: usize,
    /// The learner's report: metrics of the measured error θd − θ_measured (eq 5.1), the
    /// watchdog's event and the learning state after the update.
    pub report: ilc::CycleReport,
    /// Samples whose torque was saturated.
    pub saturated_samples: usize,
}

/// The command for one reference and measurement ([`Controller::command`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// The computed-torque terms (before the feedforward and the limit).
    pub terms: CtTerms,
    /// Link-side torque after the feedforward and the limit, N·m.
    pub tau_link_nm: f64,
    /// Whether the limit clipped it.
    pub saturated: bool,
    /// Whether anti-windup holds the PID integral.
    pub integral_held: bool,
    /// The rate of the PID integral: r − θ_measured, or 0 while held, rad.
    pub integral_rate_rad: f64,
}

/// Everything one controller evaluation computed: each term, so logs can show them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutput {
    /// Sample index within the cycle.
    pub sample_index: usize,
    /// The desired trajectory θd at this instant.
    pub desired: Setpoint,
    /// The reference handed to computed torque (desired plus a serial correction).
    pub reference: Setpoint,
    /// The learned correction at this sample: rad (serial) or N·m (parallel).
    pub correction: f64,
    /// Position error against the desired trajectory, θd − θ_measured, rad.
    pub error_rad: f64,
    /// Velocity error against the desired trajectory, θ̇d − θ̇_measured, rad/s.
    pub error_rad_s: f64,
    /// The computed-torque terms (before the parallel feedforward and the limit).
    pub terms: CtTerms,
    /// Parallel-injection feedforward torque, link side, N·m (0 for serial injection).
    pub tau_feedforward_nm: f64,
    /// The commanded link-side torque after saturation, N·m.
    pub tau_link_nm: f64,
    /// The same at the motor, N·m.
    pub tau_motor_nm: f64,
    /// Whether the torque limit clipped the command.
    pub saturated: bool,
    /// The rate of the PID integral this command implies (r − θ_measured, or 0 while
    /// anti-windup holds it), rad.
    pub integral_rate_rad: f64,
}

/// The controller: computed torque with ILC over cycles of at most `N` samples.
#[derive(Clone, Debug)]
pub struct Controller<M: Model, const N: usize> {
    law: ComputedTorque<M>,
    saturation: Saturation,
    injection: Injection,
    delay_samples: usize,
    period_s: f64,
    advance_per_cycle_rad: f64,
    samples: usize,
    position_offset_rad: f64,
    integral_rad_s: f64,
    iteration: usize,
    saturated: usize,
    table: ReferenceTable<N>,
    learner: Learner<N>,
}

impl<M: Model, const N: usize> Controller<M, N> {
    /// Builds the controller for `settings` around the controller's `model` in `slot`, without
    /// an `N`-sized temporary on the stack.
    ///
    /// # Errors
    /// [`ControlError::CycleNotWhole`] / [`ControlError::CycleTooLong`] when the cycle is not
    /// a whole number of periods or does not fit `N`; [`ControlError::InvalidSetting`] for a
    /// non-positive period or torque limit, or a non-finite gain;
    /// [`ControlError::Ilc`] for a learning configuration the learner refuses. On error the
    /// slot may be partly written and must not be assumed initialised.
    pub fn init<'a>(
        slot: &'a mut MaybeUninit<Self>,
        model: M,
        settings: &ControllerSettings,
    ) -> Result<&'a mut Self, ControlError> {
        let samples = Self::check(settings)?;
        let p = slot.as_mut_ptr();
        // SAFETY: every field is written once through a raw pointer into `slot` (no reference
        // to uninitialised memory is formed); the table's buffers are `f64` arrays, valid as
        // all-zero bytes, and the learner is initialised in place by its own constructor.
        // After the last write every field is initialised.
        let this = unsafe {
            addr_of_mut!((*p).law).write(ComputedTorque::new(model, settings.gains));
            addr_of_mut!((*p).saturation).write(settings.saturation);
            addr_of_mut!((*p).injection).write(settings.ilc.injection);
            addr_of_mut!((*p).delay_samples).write(settings.measurement_delay_samples);
            addr_of_mut!((*p).period_s).write(settings.period_s);
            addr_of_mut!((*p).advance_per_cycle_rad)
                .write(settings.trajectory.advance_per_cycle_rad());
            addr_of_mut!((*p).samples).write(samples);
            addr_of_mut!((*p).position_offset_rad).write(0.0);
            addr_of_mut!((*p).integral_rad_s).write(0.0);
            addr_of_mut!((*p).iteration).write(0);
            addr_of_mut!((*p).saturated).write(0);
            let t = addr_of_mut!((*p).table);
            addr_of_mut!((*t).trajectory).write(settings.trajectory);
            addr_of_mut!((*t).period_s).write(settings.period_s);
            addr_of_mut!((*t).samples).write(0);
            CycleBuffer::zero_in_place(addr_of_mut!((*t).pos_rad));
            CycleBuffer::zero_in_place(addr_of_mut!((*t).vel_rad_s));
            CycleBuffer::zero_in_place(addr_of_mut!((*t).acc_rad_s2));
            Learner::<N>::init_in_place(
                &mut *addr_of_mut!((*p).learner).cast::<MaybeUninit<Learner<N>>>(),
            );
            slot.assume_init_mut()
        };
        this.learner.configure(settings.ilc, samples)?;
        this.table
            .fill(settings.trajectory, settings.period_s, samples);
        Ok(this)
    }

    /// Checks `settings` against the storage; returns the samples per cycle.
    fn check(settings: &ControllerSettings) -> Result<usize, ControlError> {
        let period_s = settings.period_s;
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(ControlError::InvalidSetting {
                name: "period_s",
                value: period_s,
            });
        }
        let g = settings.gains;
        for (name, value) in [("kp", g.kp), ("ki", g.ki), ("kd", g.kd)] {
            if !value.is_finite() {
                return Err(ControlError::InvalidSetting { name, value });
            }
        }
        let limit = settings.saturation.limit_nm;
        if limit.is_nan() || limit <= 0.0 {
            return Err(ControlError::InvalidSetting {
                name: "torque_limit_link_nm",
                value: limit,
            });
        }
        let cycle_s = settings.trajectory.period_s();
        let samples = samples_per_cycle(cycle_s, period_s)?;
        if samples > N {
            return Err(ControlError::CycleTooLong {
                cycle_s,
                period_s,
                samples,
                capacity: N,
            });
        }
        Ok(samples)
    }

    /// Samples per cycle.
    #[must_use]
    pub fn samples_per_cycle(&self) -> usize {
        self.samples
    }

    /// Control period, s.
    #[must_use]
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The feedback gains in use.
    #[must_use]
    pub fn gains(&self) -> PidGains {
        *self.law.gains()
    }

    /// The torque limit and anti-windup rule.
    #[must_use]
    pub fn saturation(&self) -> Saturation {
        self.saturation
    }

    /// Where the learned correction enters.
    #[must_use]
    pub fn injection(&self) -> Injection {
        self.injection
    }

    /// The controller's model.
    #[must_use]
    pub fn model(&self) -> &M {
        self.law.model()
    }

    /// The learner (corrections, errors, state).
    #[must_use]
    pub fn learner(&self) -> &Learner<N> {
        &self.learner
    }

    /// The desired setpoint at sample `i` of the running cycle (with the full-rotation offset).
    #[must_use]
    pub fn desired(&self, i: usize) -> Setpoint {
        let mut d = self.table.at_sample(i % self.samples);
        d.pos_rad += self.position_offset_rad;
        d
    }

    /// The PID integral ∫(r − θ) dt, rad·s.
    #[must_use]
    pub fn integral_rad_s(&self) -> f64 {
        self.integral_rad_s
    }

    /// Sets the PID integral (continuous timing integrates it as an ODE state).
    pub fn set_integral(&mut self, integral_rad_s: f64) {
        self.integral_rad_s = integral_rad_s;
    }

    /// Replaces the learned correction (a warm start from an earlier run, or a test); `u` must
    /// have one finite value per sample of the cycle.
    ///
    /// # Errors
    /// [`ControlError::Ilc`] naming the length or the non-finite sample.
    pub fn load_correction(&mut self, u: &[f64]) -> Result<(), ControlError> {
        Ok(self.learner.load_correction(u)?)
    }

    /// Restarts the cycle from its initial setpoint: zero integral, no full-rotation offset
    /// (for operation with a reset between cycles). The learned correction is kept.
    pub fn restart(&mut self) {
        self.integral_rad_s = 0.0;
        self.position_offset_rad = 0.0;
    }

    /// The computed-torque law, the parallel feedforward, the limit and the anti-windup rule
    /// for a given reference (after injection): the part of the step the analysis
    /// differentiates. Pure.
    ///
    /// # Errors
    /// The controller model's [`ModelError`] at the measured state; [`ModelError::NonFinite`]
    /// for a non-finite reference or integral.
    #[inline(always)]
    pub fn command(
        &self,
        reference: &Setpoint,
        feedforward_nm: f64,
        measured_theta_rad: f64,
        measured_theta_d_rad_s: f64,
        integral_rad_s: f64,
    ) -> Result<Command, ModelError> {
        let terms = self.law.evaluate(
            reference,
            measured_theta_rad,
            measured_theta_d_rad_s,
            integral_rad_s,
        )?;
        let (tau_link_nm, saturated) = self
            .saturation
            .clip(terms.tau_link_unsat_nm + feedforward_nm);
        let e = reference.pos_rad - measured_theta_rad;
        let integral_held = self.saturation.holds_integral(e, tau_link_nm, saturated);
        Ok(Command {
            terms,
            tau_link_nm,
            saturated,
            integral_held,
            integral_rate_rad: if integral_held { 0.0 } else { e },
        })
    }

    /// Desired, reference, correction and feedforward torque at `offset_s` after sample `i`
    /// (the correction is held over the control period).
    #[inline(always)]
    fn reference_at(&self, i: usize, offset_s: f64) -> (Setpoint, Setpoint, f64, f64) {
        let mut desired = self.table.at(i, offset_s);
        desired.pos_rad += self.position_offset_rad;
        match self.injection {
            Injection::SerialPosition => {
                let a = self.learner.correction(i);
                let mut r = desired;
                r.pos_rad += a;
                (desired, r, a, 0.0)
            }
            Injection::SerialFull => {
                let c = self.learner.correction_terms(i);
                let mut r = desired;
                r.pos_rad += c.total;
                r.vel_rad_s += c.rate_per_s;
                r.acc_rad_s2 += c.accel_per_s2;
                (desired, r, c.total, 0.0)
            }
            Injection::ParallelTorque => {
                let a = self.learner.correction(i);
                (desired, desired, a, a)
            }
        }
    }

    /// Pure evaluation at `offset_s` after sample `i` with an explicit PID integral: used at
    /// every integrator stage in continuous timing. Records nothing.
    ///
    /// # Errors
    /// The controller model's [`ModelError`] at the measured state.
    #[inline(always)]
    pub fn evaluate(
        &self,
        sample_index: usize,
        offset_s: f64,
        measured_theta_rad: f64,
        measured_theta_d_rad_s: f64,
        integral_rad_s: f64,
    ) -> Result<StepOutput, ModelError> {
        // The index wraps only past the cycle's end: no integer division per sample.
        let i = if sample_index < self.samples {
            sample_index
        } else {
            sample_index % self.samples
        };
        let (desired, reference, correction, ff) = self.reference_at(i, offset_s);
        let Command {
            terms,
            tau_link_nm: tau,
            saturated,
            integral_rate_rad: rate,
            ..
        } = self.command(
            &reference,
            ff,
            measured_theta_rad,
            measured_theta_d_rad_s,
            integral_rad_s,
        )?;
        Ok(StepOutput {
            sample_index: i,
            desired,
            reference,
            correction,
            error_rad: desired.pos_rad - measured_theta_rad,
            error_rad_s: desired.vel_rad_s - measured_theta_d_rad_s,
            terms,
            tau_feedforward_nm: ff,
            tau_link_nm: tau,
            tau_motor_nm: self.law.model().motor_torque_nm(tau),
            saturated,
            integral_rate_rad: rate,
        })
    }

    /// Evaluates at sample `i` with the stored integral and records the measured error for the
    /// learning update, without advancing the integral (continuous timing advances it as an
    /// ODE state and sets it back with [`Controller::set_integral`]).
    ///
    /// # Errors
    /// The controller model's [`ModelError`].
    #[inline(always)]
    pub fn observe(
        &mut self,
        sample_index: usize,
        measured_theta_rad: f64,
        measured_theta_d_rad_s: f64,
    ) -> Result<StepOutput, ModelError> {
        let out = self.evaluate(
            sample_index,
            0.0,
            measured_theta_rad,
            measured_theta_d_rad_s,
            self.integral_rad_s,
        )?;
        let (j, e, e_d) = if self.delay_samples == 0 {
            (out.sample_index, out.error_rad, out.error_rad_s)
        } else {
            // The measurement shows the plant `delay` samples ago: compare it with the
            // desired trajectory of that instant (at the start of a cycle that instant is the
            // previous cycle's end, whose slot is refreshed before the next update).
            let n = self.samples;
            let d = self.delay_samples % n;
            let j = (out.sample_index + n - d) % n;
            let mut then = self.table.at_sample(j);
            then.pos_rad += self.position_offset_rad;
            if out.sample_index < d {
                then.pos_rad -= self.advance_per_cycle_rad;
            }
            (
                j,
                then.pos_rad - measured_theta_rad,
                then.vel_rad_s - measured_theta_d_rad_s,
            )
        };
        // A refused sample (non-finite) is stored as 0 and counted by the learner's metrics.
        let _refused = self.learner.record(j, e, e_d);
        self.saturated += usize::from(out.saturated);
        Ok(out)
    }

    /// One sampled control step: evaluate with the stored integral, record the error, then
    /// advance the integral by one period (forward Euler, with anti-windup). The torque is
    /// meant to be held until the next step.
    ///
    /// # Errors
    /// The controller model's [`ModelError`] at the measured state; the integral is then
    /// left unchanged.
    #[inline(always)]
    pub fn step(
        &mut self,
        sample_index: usize,
        measured_theta_rad: f64,
        measured_theta_d_rad_s: f64,
    ) -> Result<StepOutput, ModelError> {
        let out = self.observe(sample_index, measured_theta_rad, measured_theta_d_rad_s)?;
        self.integral_rad_s += out.integral_rate_rad * self.period_s;
        Ok(out)
    }

    /// Ends the cycle: the learner's metrics of the measured error, its watchdog, and the
    /// learning update for the next cycle (in place, no allocation).
    ///
    /// # Errors
    /// [`ControlError::Ilc`] if the learner was not configured (cannot happen after
    /// [`Controller::init`]).
    pub fn end_cycle(&mut self) -> Result<CycleSummary, ControlError> {
        self.iteration += 1;
        let report = self.learner.end_cycle()?;
        let summary = CycleSummary {
            iteration: self.iteration,
            report,
            saturated_samples: self.saturated,
        };
        self.saturated = 0;
        self.position_offset_rad += self.advance_per_cycle_rad;
        Ok(summary)
    }
}

#[cfg(feature = "alloc")]
impl<M: Model, const N: usize> Controller<M, N> {
    /// [`Controller::init`] into a heap block of its own.
    ///
    /// # Errors
    /// As [`Controller::init`].
    pub fn new_boxed(
        model: M,
        settings: &ControllerSettings,
    ) -> Result<alloc::boxed::Box<Self>, ControlError> {
        let mut slot = alloc::boxed::Box::<Self>::new_uninit();
        Self::init(&mut slot, model, settings)?;
        // SAFETY: `init` returned Ok, so every field of the slot is initialised.
        Ok(unsafe { slot.assume_init() })
    }
}
