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
//! # Norm-optimal learning
//!
//! With [`ControllerSettings::norm_optimal`] the between-cycle update is the norm-optimal law
//! ([`ilc::NormOptimal`]) on the loop the controller believes in: at [`Controller::init`] its
//! own `command` (law, limit, anti-windup), its model's RK4 step over one period with the
//! torque held and the forward-Euler integral are linearised by central differences at every
//! sample of the desired cycle ([`LoopSample`]). The plant is never consulted. The learner's
//! output is θ at the sample the error is recorded (no feedthrough: the torque computed at t
//! first moves θ at t + 1), so the first samples of a cycle are barely reachable from its own
//! correction; in continuous operation they inherit the previous cycle's end, and that is
//! where the residual error of the law sits after a few iterations.
//!
//! The update is computed in [`Controller::end_cycle`] (one backward pass, O(N·n³), n = 5) or,
//! in the current-cycle feedback form ([`ControllerSettings::norm_optimal_feedback`]), the
//! backward pass runs there and the change `v_t − k_t·(x_now − x_last)` is formed in the step
//! from the measured θ, θ̇ and the integral (a five-term dot product). The torque limit is
//! enforced by projection in correction units ([`Controller::norm_optimal_limit`]).
//!
//! RAM of the law on top of the rest: 248 B per sample of the controller's `NO` parameter (the
//! linearised loop 168 B, the learner's gains and change 56 B, the measured state 24 B):
//! 744 KB at 3 000, 4.1 MB at 16 384. `NO` defaults to 0, so a controller for the other laws
//! carries none of it.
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

use ilc::{
    CycleBuffer, IlcConfig, IlcError, Injection, Learner, LtvSample, LtvSystem, NormOptimal,
    NormOptimalConfig, NormOptimalReport,
};

use crate::control::{ComputedTorque, CtTerms, PidGains};
use crate::error::ModelError;
use crate::model::Model;
use crate::trajectory::{IlcCycle, Setpoint, Trajectory};

/// What the sampled controller does with the PID integral while the torque saturates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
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
    /// The norm-optimal law is configured but the cycle has more samples than its storage
    /// (the controller's `NO`) holds.
    NormOptimalTooLong {
        /// Samples the cycle needs.
        samples: usize,
        /// Samples the norm-optimal storage holds (`NO`).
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
    /// The controller's model could not be evaluated along the cycle (linearising it for the
    /// norm-optimal law).
    Model {
        /// Sample of the cycle where it failed.
        sample: usize,
        /// Why.
        error: ModelError,
    },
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
            Self::NormOptimalTooLong { samples, capacity } => write!(
                f,
                "the norm-optimal law needs storage for the cycle's {samples} samples; this \
                 controller holds {capacity} (its `NO` parameter)"
            ),
            Self::InvalidSetting { name, value } => {
                write!(f, "{name} = {value} is out of range")
            }
            Self::Ilc(e) => e.fmt(f),
            Self::Model { sample, error } => write!(
                f,
                "the controller's model cannot be linearised at sample {sample} of the cycle: \
                 {error}"
            ),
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
    /// `Some`: learn with the norm-optimal law on the controller's own model of the closed
    /// loop ([`NormOptimalLoop`]) instead of `ilc.law` and `ilc.q_filter` (the watchdog and the
    /// injection still apply). Its `correction_limit`, if set, is tightened to the torque
    /// limit mapped to correction units ([`Controller::norm_optimal_limit`]).
    pub norm_optimal: Option<NormOptimalConfig>,
    /// With `norm_optimal`: apply the optimal update in its current-cycle feedback form,
    /// `u_{k+1}[t] = u_k[t] + v_t − k_t·(x_{k+1}[t] − x_k[t])`, from the measured state
    /// (θ, θ̇, ∫e) of this cycle and the last, instead of the feedforward-only form computed
    /// between cycles. On the exact model the two agree; with model error the feedback acts on
    /// the real loop. Serial position and parallel torque injection, no measurement delay
    /// (otherwise the feedforward form is used).
    pub norm_optimal_feedback: bool,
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
            norm_optimal: None,
            norm_optimal_feedback: false,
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
            let s = trajectory.sample(j as f64 * period_s);
            self.pos_rad.set(j, s.pos_rad);
            self.vel_rad_s.set(j, s.vel_rad_s);
            self.acc_rad_s2.set(j, s.acc_rad_s2);
        }
    }

    /// The desired setpoint at sample `i`: from the table (no jerk: the controller does not
    /// use it) within the tabulated samples, evaluated from the trajectory past them.
    #[inline]
    fn at_sample(&self, i: usize) -> Setpoint {
        match (
            self.pos_rad.head(self.samples).get(i),
            self.vel_rad_s.head(self.samples).get(i),
            self.acc_rad_s2.head(self.samples).get(i),
        ) {
            (Some(&pos_rad), Some(&vel_rad_s), Some(&acc_rad_s2)) => Setpoint {
                pos_rad,
                vel_rad_s,
                acc_rad_s2,
                jerk_rad_s3: 0.0,
            },
            _ => self.trajectory.sample(i as f64 * self.period_s),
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
            return self.at_sample(i + r as usize);
        }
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
    /// The norm-optimal update's report (its predicted next-cycle error), when that law
    /// learned at this cycle's end.
    pub norm_optimal: Option<NormOptimalReport>,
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
///
/// `NO` is the storage of the norm-optimal law, in samples (0 by default: a controller for the
/// other laws does not carry its 248 B per sample; configuring the law then fails with
/// [`ControlError::NormOptimalTooLong`]).
#[derive(Clone, Debug)]
pub struct Controller<M: Model, const N: usize, const NO: usize = 0> {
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
    norm: NormOptimalStage<NO>,
}

impl<M: Model, const N: usize, const NO: usize> Controller<M, N, NO> {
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
            NormOptimalStage::<NO>::init_in_place(
                &mut *addr_of_mut!((*p).norm).cast::<MaybeUninit<NormOptimalStage<NO>>>(),
            );
            slot.assume_init_mut()
        };
        this.learner.configure(settings.ilc, samples)?;
        this.table
            .fill(settings.trajectory, settings.period_s, samples);
        if let Some(config) = settings.norm_optimal {
            if samples > NO {
                return Err(ControlError::NormOptimalTooLong {
                    samples,
                    capacity: NO,
                });
            }
            this.linearise()?;
            let mapped = this.norm_optimal_limit();
            let limit = match (config.correction_limit, mapped) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
            let config = NormOptimalConfig {
                correction_limit: limit,
                ..config
            };
            this.norm.learner.configure(config, samples)?;
            this.norm.active = true;
            this.norm.limit = limit.unwrap_or(f64::INFINITY);
            this.norm.feedback = settings.norm_optimal_feedback
                && settings.measurement_delay_samples == 0
                && settings.ilc.injection != Injection::SerialFull;
        }
        Ok(this)
    }

    /// Linearises one control period of the loop the controller believes in — its own
    /// `command` (law, limit, anti-windup), its model's RK4 step over the period with the
    /// torque held, and the forward-Euler integral — at every sample of the desired cycle
    /// (state on the desired trajectory, integral 0, no correction), by central differences.
    fn linearise(&mut self) -> Result<(), ControlError> {
        let mut peak_mass = 0.0_f64;
        for t in 0..self.samples {
            let d = self.table.at_sample(t);
            let x0 = [d.pos_rad, d.vel_rad_s, 0.0];
            let model_error = |error| ControlError::Model { sample: t, error };
            let mass = self
                .law
                .model()
                .reduced(d.pos_rad, d.vel_rad_s)
                .map_err(model_error)?
                .mass_kgm2;
            peak_mass = peak_mass.max(mass);
            let mut sample = LoopSample::ZERO;
            // Column j of A: the period's response to a nudge of state j.
            for (j, &x0j) in x0.iter().enumerate() {
                let h = fd_step(x0j);
                let a = self.model_period(&d, [0.0; 4], &nudged(x0, j, -h));
                let b = self.model_period(&d, [0.0; 4], &nudged(x0, j, h));
                let column =
                    central_difference(a.map_err(model_error)?, b.map_err(model_error)?, h);
                for (row, &v) in sample.a.iter_mut().zip(&column) {
                    *row = nudged(*row, j, v);
                }
            }
            // Column c of B: the response to a nudge of input channel c.
            let scales = [d.pos_rad, d.vel_rad_s, d.acc_rad_s2, 0.0];
            for (c, (column, &scale)) in sample.b.iter_mut().zip(&scales).enumerate() {
                let h = fd_step(scale);
                let a = self.model_period(&d, nudged([0.0; 4], c, -h), &x0);
                let b = self.model_period(&d, nudged([0.0; 4], c, h), &x0);
                *column = central_difference(a.map_err(model_error)?, b.map_err(model_error)?, h);
            }
            if !sample.is_finite() {
                return Err(model_error(ModelError::NonFinite));
            }
            let slot = self.norm.model.get_mut(t);
            // t < samples <= N: every sample has its slot.
            if let Some(slot) = slot {
                *slot = sample;
            }
        }
        self.norm.peak_mass_kgm2 = peak_mass;
        Ok(())
    }

    /// One control period of the controller's model of the loop from `x` = (θ, θ̇, ∫e) with
    /// the reference `desired` shifted by `channels` = (δpos, δvel, δacc, δτ_ff).
    fn model_period(
        &self,
        desired: &Setpoint,
        channels: [f64; 4],
        x: &[f64; 3],
    ) -> Result<[f64; 3], ModelError> {
        let mut r = *desired;
        r.pos_rad += channels[0];
        r.vel_rad_s += channels[1];
        r.acc_rad_s2 += channels[2];
        let cmd = self.command(&r, channels[3], x[0], x[1], x[2])?;
        let [theta, theta_d] =
            self.law
                .model()
                .step_rk4(x[0], x[1], cmd.tau_link_nm, self.period_s)?;
        Ok([theta, theta_d, x[2] + cmd.integral_rate_rad * self.period_s])
    }

    /// The torque limit in correction units, as the norm-optimal law enforces it (`None`
    /// without a limit): for parallel torque injection the limit itself, N·m; for serial
    /// injection limit / (Kp · max M̄) rad, the largest position correction whose proportional
    /// torque M̄(θ)·Kp·u stays within the limit everywhere on the cycle (the velocity and
    /// acceleration terms of serial-full injection and the correction's share of the
    /// integral are not bounded by it).
    #[must_use]
    pub fn norm_optimal_limit(&self) -> Option<f64> {
        let lim = self.saturation.limit_nm;
        if !lim.is_finite() {
            return None;
        }
        match self.injection {
            Injection::ParallelTorque => Some(lim),
            Injection::SerialPosition | Injection::SerialFull => {
                let k = self.law.gains().kp * self.norm.peak_mass_kgm2;
                (k > 0.0).then(|| lim / k)
            }
        }
    }

    /// The norm-optimal learner and the controller's linearised loop it learns with (`None`
    /// unless the settings chose that law).
    #[must_use]
    pub fn norm_optimal(&self) -> Option<NormOptimalLoop<'_, NO>> {
        self.norm.active.then(|| NormOptimalLoop {
            learner: &self.norm.learner,
            samples: &self.norm.model[..self.samples],
            injection: self.injection,
            period_s: self.period_s,
        })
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
        if self.norm.feedback {
            self.norm_optimal_feedback(sample_index, measured_theta_rad, measured_theta_d_rad_s);
        }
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

    /// The current-cycle form of the norm-optimal update at sample `i`: feeds the change of
    /// the measured state since the last cycle through the gains of the last backward pass,
    /// writes the correction for this sample into the learner (clamped to the limit), and
    /// keeps the state for the next cycle. A few multiply-adds, no allocation.
    #[inline(always)]
    fn norm_optimal_feedback(&mut self, sample_index: usize, theta_rad: f64, theta_d_rad_s: f64) {
        let i = if sample_index < self.samples {
            sample_index
        } else {
            sample_index % self.samples
        };
        // The position relative to the cycle (full rotations add a constant offset).
        let x = [
            theta_rad - self.position_offset_rad,
            theta_d_rad_s,
            self.integral_rad_s,
        ];
        let stage = &mut self.norm;
        let Some(prev) = stage.state.get_mut(i) else {
            return;
        };
        if stage.primed && self.learner.state() == ilc::LearningState::Learning {
            let z = [x[0] - prev[0], x[1] - prev[1], x[2] - prev[2], 0.0, 0.0];
            if let Some(delta) = stage.learner.feedback_change(i, &z) {
                let u = (self.learner.correction(i) + delta).clamp(-stage.limit, stage.limit);
                // A non-finite change is refused and the stored correction kept.
                let _refused = self.learner.set_correction(i, u);
            }
        }
        *prev = x;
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
        let mut norm_optimal = None;
        let report = if self.norm.active {
            let stage = &mut self.norm;
            let view = LoopView {
                samples: &stage.model[..self.samples],
                injection: self.injection,
                period_s: self.period_s,
            };
            let shifted = self.injection == Injection::SerialFull;
            let feedback = stage.feedback;
            let (learner, primed) = (&mut stage.learner, &mut stage.primed);
            self.learner.end_cycle_with(|e, u| {
                if feedback {
                    // The change is applied during the next cycle, from the measured state.
                    learner.compute_gains(&view, e, u)?;
                    *primed = true;
                    return Ok(());
                }
                // Serial-full's learned input at sample t is u[t+1] (see `LoopView`).
                if shifted {
                    u.rotate_left(1);
                }
                let r = learner.update(&view, e, u, None);
                if shifted {
                    u.rotate_right(1);
                }
                norm_optimal = Some(r?);
                Ok(())
            })?
        } else {
            self.learner.end_cycle()?
        };
        let summary = CycleSummary {
            iteration: self.iteration,
            report,
            saturated_samples: self.saturated,
            norm_optimal,
        };
        self.saturated = 0;
        self.position_offset_rad += self.advance_per_cycle_rad;
        Ok(summary)
    }
}

/// Central-difference step for an argument of size `x`.
fn fd_step(x: f64) -> f64 {
    1e-6 * libm::fabs(x).max(1.0)
}

/// `x` with `delta` added to its component `j` (`x` itself if there is none).
fn nudged<const K: usize>(mut x: [f64; K], j: usize, delta: f64) -> [f64; K] {
    for (i, v) in x.iter_mut().enumerate() {
        if i == j {
            *v += delta;
        }
    }
    x
}

/// (b − a) / 2h element-wise: the central difference of two responses.
fn central_difference<const K: usize>(a: [f64; K], b: [f64; K], h: f64) -> [f64; K] {
    let mut out = b;
    for (o, ai) in out.iter_mut().zip(a) {
        *o = (*o - ai) / (2.0 * h);
    }
    out
}

/// The controller's loop over one control period, linearised at one sample of the desired
/// cycle: `δx⁺ = a δx + Σ_c b[c] δu_c` with `δx = (δθ, δθ̇, δ∫e)` and the four places a
/// correction enters, `δu = (δpos, δvel, δacc, δτ_ff)` (rad, rad/s, rad/s², N·m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopSample {
    /// State transition, row-major.
    pub a: [[f64; 3]; 3],
    /// Input columns, one per channel: position, velocity, acceleration, torque.
    pub b: [[f64; 3]; 4],
}

impl LoopSample {
    /// All zeros.
    pub const ZERO: Self = Self {
        a: [[0.0; 3]; 3],
        b: [[0.0; 3]; 4],
    };

    fn is_finite(&self) -> bool {
        self.a
            .iter()
            .chain(&self.b)
            .flatten()
            .all(|v| v.is_finite())
    }
}

/// States of the norm-optimal model: (δθ, δθ̇, δ∫e) and, for serial-full injection, the
/// correction at the current and the previous sample.
pub const NORM_OPTIMAL_STATES: usize = 5;

/// The controller's linearised loop as the norm-optimal learner sees it, from the correction
/// at its injection point to θ (`y_t = δθ_t`, no feedthrough: the torque computed at t first
/// moves θ at t + 1).
///
/// Serial-full injection feeds u̇[t] = (u[t+1] − u[t−1])/(2Ts) and ü[t] = (u[t+1] − 2u[t] +
/// u[t−1])/Ts², so the loop at t depends on u[t+1]: the learned input at sample t is then
/// w_t = u[t+1], with u[t] and u[t−1] carried as two extra states. The other injections use
/// u[t] and leave those states at zero.
#[derive(Clone, Copy, Debug)]
struct LoopView<'a> {
    samples: &'a [LoopSample],
    injection: Injection,
    period_s: f64,
}

impl LtvSystem<NORM_OPTIMAL_STATES> for LoopView<'_> {
    fn sample(&self, t: usize) -> Option<LtvSample<NORM_OPTIMAL_STATES>> {
        let s = self.samples.get(t)?;
        let mut m = LtvSample::<NORM_OPTIMAL_STATES>::ZERO;
        for (row, s_row) in m.a.iter_mut().zip(&s.a) {
            for (dst, &v) in row.iter_mut().zip(s_row) {
                *dst = v;
            }
        }
        m.c[0] = 1.0;
        let [pos, vel, acc, tau] = s.b;
        match self.injection {
            Injection::SerialPosition => m.b[..3].copy_from_slice(&pos),
            Injection::ParallelTorque => m.b[..3].copy_from_slice(&tau),
            Injection::SerialFull => {
                let (k_vel, k_acc) = (0.5 / self.period_s, 1.0 / (self.period_s * self.period_s));
                // Rows 0–2: w_t = u[t+1] enters through b, u[t] and u[t−1] through columns 3, 4.
                let rows = m.b.iter_mut().zip(m.a.iter_mut());
                for ((b_i, a_row), ((&pos_i, &vel_i), &acc_i)) in
                    rows.zip(pos.iter().zip(&vel).zip(&acc))
                {
                    let [_, _, _, a_i3, a_i4] = a_row;
                    *b_i = k_vel * vel_i + k_acc * acc_i;
                    *a_i3 = pos_i - 2.0 * k_acc * acc_i;
                    *a_i4 = -k_vel * vel_i + k_acc * acc_i;
                }
                m.b[3] = 1.0;
                m.a[4][3] = 1.0;
            }
        }
        Some(m)
    }
}

/// The norm-optimal learner of a controller with the linearised loop it learns with
/// ([`Controller::norm_optimal`]): for analysis and tests.
#[derive(Clone, Copy, Debug)]
pub struct NormOptimalLoop<'a, const N: usize> {
    /// The learner (weights, limit, gains of the last update).
    pub learner: &'a NormOptimal<N, NORM_OPTIMAL_STATES>,
    /// The controller's loop at each sample of the cycle.
    pub samples: &'a [LoopSample],
    /// Injection point.
    pub injection: Injection,
    /// Control period, s.
    pub period_s: f64,
}

impl<const N: usize> LtvSystem<NORM_OPTIMAL_STATES> for NormOptimalLoop<'_, N> {
    fn sample(&self, t: usize) -> Option<LtvSample<NORM_OPTIMAL_STATES>> {
        LoopView {
            samples: self.samples,
            injection: self.injection,
            period_s: self.period_s,
        }
        .sample(t)
    }
}

/// The norm-optimal law's state: the learner's gains and the controller's linearised loop,
/// one [`LoopSample`] per sample (168 B), the learner's 56 B and the measured state's 24 B per
/// sample.
#[derive(Clone, Debug)]
struct NormOptimalStage<const N: usize> {
    active: bool,
    feedback: bool,
    /// Gains of a backward pass are in place (feedback form).
    primed: bool,
    limit: f64,
    peak_mass_kgm2: f64,
    /// Measured (θ, θ̇, ∫e) at each sample of the last cycle (feedback form).
    state: [[f64; 3]; N],
    learner: NormOptimal<N, NORM_OPTIMAL_STATES>,
    model: [LoopSample; N],
}

impl<const N: usize> NormOptimalStage<N> {
    fn init_in_place(slot: &mut MaybeUninit<Self>) -> &mut Self {
        let p = slot.as_mut_ptr();
        // SAFETY: every field is written once through a raw pointer into `slot`; the model
        // array is written element by element within its length; the learner is initialised
        // by its own in-place constructor. Afterwards every field is initialised.
        unsafe {
            addr_of_mut!((*p).active).write(false);
            addr_of_mut!((*p).feedback).write(false);
            addr_of_mut!((*p).primed).write(false);
            addr_of_mut!((*p).limit).write(f64::INFINITY);
            addr_of_mut!((*p).peak_mass_kgm2).write(0.0);
            let state = addr_of_mut!((*p).state).cast::<[f64; 3]>();
            for t in 0..N {
                state.add(t).write([0.0; 3]);
            }
            NormOptimal::<N, NORM_OPTIMAL_STATES>::init_in_place(
                &mut *addr_of_mut!((*p).learner)
                    .cast::<MaybeUninit<NormOptimal<N, NORM_OPTIMAL_STATES>>>(),
            );
            let model = addr_of_mut!((*p).model).cast::<LoopSample>();
            for t in 0..N {
                model.add(t).write(LoopSample::ZERO);
            }
            slot.assume_init_mut()
        }
    }
}

#[cfg(feature = "alloc")]
impl<M: Model, const N: usize, const NO: usize> Controller<M, N, NO> {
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
