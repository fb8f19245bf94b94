//! The controller step shared by the offline simulation and the real-time loop: reference
//! sampling from precomputed cycle tables, the learned correction at its injection point,
//! computed torque with the controller's (possibly perturbed) model, saturation, and the
//! between-cycle learning update.
//!
//! [`Controller::step`] never allocates, locks or does I/O: every buffer is sized once in
//! [`Controller::new`] from the cycle length, and the learning update in
//! [`Controller::end_cycle`] works in place on those buffers.
//!
//! ```
//! use fourbar::config::Config;
//! use fourbar::controller::Controller;
//! use fourbar::fourbar_core::dynamics::FourBarModel;
//!
//! let cfg = Config::default();
//! let model = FourBarModel::new(cfg.robot).unwrap();
//! let mut c = Controller::new(model, &cfg, 1).unwrap();
//! assert_eq!(c.samples_per_cycle(), 3000);
//! // At rest on the initial setpoint the exact reference needs no learned correction
//! // and the PID terms vanish.
//! let out = c.step(0, 0.0, 0.0).unwrap();
//! assert_eq!(out.error_rad, 0.0);
//! assert_eq!(out.terms.p_rad_s2, 0.0);
//! ```

use fourbar_core::Model;
use fourbar_core::ModelError;
use fourbar_core::control::{ComputedTorque, CtOptions, CtTerms, PidGains};
use fourbar_core::trajectory::{IlcCycle, Setpoint, Trajectory};

use crate::config::{AntiWindup, Config, CtLaw, Injection, samples_per_cycle};
use crate::error::Error;

/// A model whose reduced inertia and bias are scaled by a constant: the controller's
/// "inertia off by ±x %" model error. Scaling every mass and inertia of a mechanism scales
/// M̄(θ1) and F̄(θ1, θ̇1) by the same factor (both are linear in the inertial parameters).
#[derive(Clone, Copy, Debug)]
pub struct ScaledModel<M> {
    /// The model being scaled.
    pub inner: M,
    /// The factor on M̄ and F̄ (1 = unchanged). Friction is not scaled.
    pub inertia_scale: f64,
}

impl<M: Model> Model for ScaledModel<M> {
    #[inline]
    fn reduced(
        &self,
        theta1_rad: f64,
        theta1d_rad_s: f64,
    ) -> Result<fourbar_core::Reduced, ModelError> {
        let mut r = self.inner.reduced(theta1_rad, theta1d_rad_s)?;
        r.mass_kgm2 *= self.inertia_scale;
        r.bias_nm *= self.inertia_scale;
        Ok(r)
    }

    #[inline]
    fn transmission_ratio(&self) -> f64 {
        self.inner.transmission_ratio()
    }
}

/// The desired trajectory of one cycle sampled on a fixed grid of `points_per_sample` points
/// per control period, so the controller reads it instead of evaluating polynomials.
#[derive(Clone, Debug)]
pub struct ReferenceTable {
    trajectory: IlcCycle,
    period_s: f64,
    points_per_sample: usize,
    pos_rad: Vec<f64>,
    vel_rad_s: Vec<f64>,
    acc_rad_s2: Vec<f64>,
}

impl ReferenceTable {
    /// Tabulates `samples` control periods of `trajectory` at `points_per_sample` points per
    /// period (1 for sampled timing, 2 per integrator step for RK4 stages in continuous timing).
    #[must_use]
    pub fn new(
        trajectory: IlcCycle,
        period_s: f64,
        samples: usize,
        points_per_sample: usize,
    ) -> Self {
        let pps = points_per_sample.max(1);
        let len = samples * pps + 1;
        let (mut pos, mut vel, mut acc) = (
            Vec::with_capacity(len),
            Vec::with_capacity(len),
            Vec::with_capacity(len),
        );
        #[allow(clippy::cast_precision_loss)]
        let dt = period_s / pps as f64;
        for j in 0..len {
            #[allow(clippy::cast_precision_loss)]
            let s = trajectory.sample(j as f64 * dt);
            pos.push(s.pos_rad);
            vel.push(s.vel_rad_s);
            acc.push(s.acc_rad_s2);
        }
        Self {
            trajectory,
            period_s,
            points_per_sample: pps,
            pos_rad: pos,
            vel_rad_s: vel,
            acc_rad_s2: acc,
        }
    }

    /// The desired setpoint at sample `i` (no jerk: the controller does not use it).
    #[inline]
    #[must_use]
    pub fn at_sample(&self, i: usize) -> Setpoint {
        let j = i * self.points_per_sample;
        Setpoint {
            pos_rad: self.pos_rad[j],
            vel_rad_s: self.vel_rad_s[j],
            acc_rad_s2: self.acc_rad_s2[j],
            jerk_rad_s3: 0.0,
        }
    }

    /// The desired setpoint `offset_s` after sample `i`: read from the table when the instant
    /// lies on its grid (every RK4 stage does), evaluated from the trajectory otherwise.
    #[inline]
    #[must_use]
    pub fn at(&self, i: usize, offset_s: f64) -> Setpoint {
        #[allow(clippy::cast_precision_loss)]
        let f = offset_s / self.period_s * self.points_per_sample as f64;
        let r = f.round();
        if (f - r).abs() < 1e-9 && r >= 0.0 {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let j = i * self.points_per_sample + r as usize;
            if j < self.pos_rad.len() {
                return Setpoint {
                    pos_rad: self.pos_rad[j],
                    vel_rad_s: self.vel_rad_s[j],
                    acc_rad_s2: self.acc_rad_s2[j],
                    jerk_rad_s3: 0.0,
                };
            }
        }
        #[allow(clippy::cast_precision_loss)]
        self.trajectory.sample(i as f64 * self.period_s + offset_s)
    }
}

/// Largest cycle the learning buffers hold, samples (16 384: the thesis's 3-s cycle at 4 kHz
/// is 12 000, 16.4 s fit at 1 kHz). The buffers are sized at compile time because the `ilc`
/// crate is no-alloc; the controller holds them on the heap (about 0.9 MB).
pub const MAX_CYCLE_SAMPLES: usize = 16_384;

/// The learner the controller uses.
pub type Learner = ilc::Learner<MAX_CYCLE_SAMPLES>;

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

/// Everything one controller step computed: each term, so logs can show them.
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
    /// The computed-torque terms (unsaturated: saturation is applied here, after the parallel
    /// feedforward).
    pub terms: CtTerms,
    /// Parallel-injection feedforward torque, link side, N·m (0 for serial injection).
    pub tau_feedforward_nm: f64,
    /// The commanded link-side torque after saturation, N·m.
    pub tau_link_nm: f64,
    /// The same at the motor, N·m.
    pub tau_motor_nm: f64,
    /// Whether the torque limit clipped the command.
    pub saturated: bool,
}

/// The controller: computed torque with ILC, one cycle of tables and learning buffers.
#[derive(Clone, Debug)]
pub struct Controller<M: Model> {
    ct: ComputedTorque<M>,
    gains: PidGains,
    table: ReferenceTable,
    learner: Box<Learner>,
    samples: usize,
    injection: Injection,
    torque_limit_link_nm: f64,
    anti_windup: AntiWindup,
    delay_samples: usize,
    period_s: f64,
    advance_per_cycle_rad: f64,
    position_offset_rad: f64,
    integral_rad_s: f64,
    iteration: usize,
    saturated: usize,
}

/// The computed-torque gains a configuration asks for.
#[must_use]
pub fn gains_of(cfg: &Config) -> PidGains {
    let c = &cfg.controller;
    let base = match c.law {
        CtLaw::Pid => PidGains::pid_from_response_time(c.response_time_s),
        CtLaw::Pd => PidGains::pd_from_response_time(c.response_time_s),
    };
    PidGains {
        kp: c.kp.unwrap_or(base.kp),
        ki: match c.law {
            CtLaw::Pid => c.ki.unwrap_or(base.ki),
            CtLaw::Pd => 0.0,
        },
        kd: c.kd.unwrap_or(base.kd),
    }
}

impl<M: Model> Controller<M> {
    /// Builds the controller for `cfg` around the controller's `model` (already perturbed as
    /// the caller wants). `points_per_sample` is the reference table's resolution: 1 for
    /// sampled timing, 2 × integrator steps per period for RK4 stages in continuous timing.
    ///
    /// # Errors
    /// [`Error::Config`] when the cycle is not a whole number of control periods, does not fit
    /// the learning buffers ([`MAX_CYCLE_SAMPLES`]), or the learning law is invalid.
    pub fn new(model: M, cfg: &Config, points_per_sample: usize) -> Result<Self, Error> {
        let period_s = cfg.simulation.period_s;
        let n = samples_per_cycle(cfg.trajectory.period_s(), period_s)
            .map_err(|reason| Error::field("simulation.period_s", reason))?;
        if n > MAX_CYCLE_SAMPLES {
            return Err(Error::field(
                "trajectory",
                format!(
                    "the cycle of {} s at {period_s} s per sample has {n} samples; the learning \
                     buffers hold at most {MAX_CYCLE_SAMPLES}",
                    cfg.trajectory.period_s()
                ),
            ));
        }
        // Configured in place on the heap: the buffers are large (MAX_CYCLE_SAMPLES × 7
        // doubles), and a by-value `Learner::new` would put them on the stack.
        let mut learner = Box::new(Learner::empty());
        learner
            .configure(cfg.ilc.to_ilc(period_s), n)
            .map_err(|e| Error::field("ilc", e.to_string()))?;
        let gains = gains_of(cfg);
        let ct = ComputedTorque::new(
            model,
            gains,
            CtOptions {
                // Saturation happens here, after the parallel feedforward is added.
                torque_limit_link_nm: None,
                ..CtOptions::default()
            },
        );
        Ok(Self {
            ct,
            gains,
            table: ReferenceTable::new(cfg.trajectory, period_s, n, points_per_sample),
            learner,
            samples: n,
            injection: cfg.ilc.injection,
            torque_limit_link_nm: cfg.controller.torque_limit_link_nm.unwrap_or(f64::INFINITY),
            anti_windup: cfg.controller.anti_windup,
            delay_samples: cfg.controller.measurement_delay_samples as usize,
            period_s,
            advance_per_cycle_rad: cfg.trajectory.advance_per_cycle_rad(),
            position_offset_rad: 0.0,
            integral_rad_s: 0.0,
            iteration: 0,
            saturated: 0,
        })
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
        self.gains
    }

    /// The controller's model.
    #[must_use]
    pub fn model(&self) -> &M {
        self.ct.model()
    }

    /// The learner (corrections, errors, state).
    #[must_use]
    pub fn learner(&self) -> &Learner {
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
    /// [`Error::Config`] naming the length or the non-finite sample.
    pub fn load_correction(&mut self, u: &[f64]) -> Result<(), Error> {
        self.learner
            .load_correction(u)
            .map_err(|e| Error::field("correction", e.to_string()))
    }

    /// Restarts the cycle from its initial setpoint: zero integral, no full-rotation offset
    /// (for operation with a reset between cycles). The learned correction is kept.
    pub fn restart(&mut self) {
        self.integral_rad_s = 0.0;
        self.position_offset_rad = 0.0;
    }

    /// Desired, reference, correction and feedforward torque at `offset_s` after sample `i`
    /// (the correction is held over the control period).
    #[inline(always)]
    fn reference_at(&self, i: usize, offset_s: f64) -> (Setpoint, Setpoint, f64, f64) {
        let mut desired = if offset_s == 0.0 {
            self.table.at_sample(i)
        } else {
            self.table.at(i, offset_s)
        };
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
        let terms = self.ct.evaluate(
            &reference,
            measured_theta_rad,
            measured_theta_d_rad_s,
            integral_rad_s,
        )?;
        let unsat = terms.tau_link_unsat_nm + ff;
        let lim = self.torque_limit_link_nm;
        let tau = unsat.clamp(-lim, lim);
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
            tau_motor_nm: self.ct.model().motor_torque_nm(tau),
            saturated: tau != unsat,
        })
    }

    /// The rate of the PID integral for an evaluated output: r − θ, or 0 while conditional
    /// anti-windup holds it (saturated and the error pushing further into the limit).
    #[inline]
    #[must_use]
    pub fn integral_rate(&self, out: &StepOutput, measured_theta_rad: f64) -> f64 {
        let e = out.reference.pos_rad - measured_theta_rad;
        if self.anti_windup == AntiWindup::Conditional && out.saturated && e * out.tau_link_nm > 0.0
        {
            0.0
        } else {
            e
        }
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
        self.integral_rad_s += self.integral_rate(&out, measured_theta_rad) * self.period_s;
        Ok(out)
    }

    /// Ends the cycle: the learner's metrics of the measured error, its watchdog, and the
    /// learning update for the next cycle (in place, no allocation).
    ///
    /// # Errors
    /// [`Error::Config`] if the learner was not configured (cannot happen after
    /// [`Controller::new`]).
    pub fn end_cycle(&mut self) -> Result<CycleSummary, Error> {
        self.iteration += 1;
        let report = self
            .learner
            .end_cycle()
            .map_err(|e| Error::field("ilc", e.to_string()))?;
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::config::{LawKind, QFilter};
    use fourbar_core::FourBarModel;

    fn controller(injection: Injection) -> Controller<FourBarModel> {
        let mut cfg = Config::default();
        cfg.ilc.injection = injection;
        cfg.ilc.q_filter = QFilter::None;
        let model = FourBarModel::new(cfg.robot).unwrap();
        Controller::new(model, &cfg, 1).unwrap()
    }

    /// A smooth test correction, one value per sample.
    fn bump(n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let x = (i as f64 - 900.0) / 50.0;
                1e-3 * (-x * x).exp()
            })
            .collect()
    }

    #[test]
    fn serial_full_adds_the_correction_and_its_central_differences() {
        let mut c = controller(Injection::SerialFull);
        let u = bump(c.samples_per_cycle());
        c.load_correction(&u).unwrap();
        let i = 880;
        let ts = c.period_s();
        let d = c.desired(i);
        let out = c.evaluate(i, 0.0, d.pos_rad, d.vel_rad_s, 0.0).unwrap();
        assert_eq!(out.reference.pos_rad, d.pos_rad + u[i]);
        let rate = (u[i + 1] - u[i - 1]) / (2.0 * ts);
        let accel = (u[i + 1] - 2.0 * u[i] + u[i - 1]) / (ts * ts);
        assert!((out.reference.vel_rad_s - (d.vel_rad_s + rate)).abs() < 1e-12);
        assert!((out.reference.acc_rad_s2 - (d.acc_rad_s2 + accel)).abs() < 1e-9);
        // Measured on the desired state: the PID sees exactly the correction as its error.
        let g = c.gains();
        assert!((out.terms.p_rad_s2 - g.kp * u[i]).abs() < 1e-12);
        assert!((out.terms.d_rad_s2 - g.kd * rate).abs() < 1e-9);
        assert_eq!(out.tau_feedforward_nm, 0.0);
    }

    #[test]
    fn serial_position_leaves_velocity_and_acceleration_alone() {
        let mut c = controller(Injection::SerialPosition);
        let u = bump(c.samples_per_cycle());
        c.load_correction(&u).unwrap();
        let i = 900;
        let d = c.desired(i);
        let out = c.evaluate(i, 0.0, d.pos_rad, d.vel_rad_s, 0.0).unwrap();
        assert_eq!(out.reference.pos_rad, d.pos_rad + u[i]);
        assert_eq!(out.reference.vel_rad_s, d.vel_rad_s);
        assert_eq!(out.reference.acc_rad_s2, d.acc_rad_s2);
    }

    #[test]
    fn parallel_torque_adds_the_correction_to_the_computed_torque() {
        let mut c = controller(Injection::ParallelTorque);
        let u = bump(c.samples_per_cycle());
        c.load_correction(&u).unwrap();
        let i = 900;
        let d = c.desired(i);
        let out = c.evaluate(i, 0.0, d.pos_rad, d.vel_rad_s, 0.0).unwrap();
        assert_eq!(out.reference, out.desired);
        assert_eq!(out.tau_link_nm, out.terms.tau_link_unsat_nm + u[i]);
        assert_eq!(out.tau_motor_nm, out.tau_link_nm / 4.0);
    }

    #[test]
    fn on_the_reference_at_rest_the_step_needs_no_torque() {
        let mut c = controller(Injection::SerialFull);
        let out = c.step(0, 0.0, 0.0).unwrap();
        assert_eq!(out.error_rad, 0.0);
        assert_eq!(out.tau_link_nm, 0.0);
        assert_eq!(c.integral_rad_s(), 0.0);
    }

    #[test]
    fn torque_limit_clips_and_conditional_anti_windup_holds_the_integral() {
        let mut cfg = Config::default();
        cfg.ilc.law = LawKind::None;
        cfg.controller.torque_limit_link_nm = Some(1e-3);
        let model = FourBarModel::new(cfg.robot).unwrap();
        let mut c = Controller::new(model, &cfg, 1).unwrap();
        // 0.1 rad behind the reference at rest: Kp·0.1 ≈ 189 rad/s² needs far more than 1 mN·m.
        let out = c.step(0, -0.1, 0.0).unwrap();
        assert!(out.saturated);
        assert_eq!(out.tau_link_nm, 1e-3);
        assert_eq!(c.integral_rad_s(), 0.0);
        // Without anti-windup the integral grows by e·Ts.
        cfg.controller.anti_windup = AntiWindup::None;
        let mut c = Controller::new(model, &cfg, 1).unwrap();
        c.step(0, -0.1, 0.0).unwrap();
        assert!((c.integral_rad_s() - 0.1 * 1e-3).abs() < 1e-15);
    }

    #[test]
    fn reference_table_matches_the_trajectory_on_and_off_its_grid() {
        let cfg = Config::default();
        let t = ReferenceTable::new(cfg.trajectory, 1e-3, 3000, 2);
        for (i, off) in [(600, 0.0), (600, 0.5e-3), (700, 1e-3), (701, 0.3e-3)] {
            let a = t.at(i, off);
            let b = cfg.trajectory.sample(i as f64 * 1e-3 + off);
            assert!((a.pos_rad - b.pos_rad).abs() < 1e-12, "{i} {off}");
            assert!((a.vel_rad_s - b.vel_rad_s).abs() < 1e-9, "{i} {off}");
            assert!((a.acc_rad_s2 - b.acc_rad_s2).abs() < 1e-6, "{i} {off}");
        }
    }

    #[test]
    fn scaled_model_scales_inertia_and_bias_only() {
        let cfg = Config::default();
        let m = FourBarModel::new(cfg.robot).unwrap();
        let s = ScaledModel {
            inner: m,
            inertia_scale: 1.5,
        };
        let a = m.reduced(1.0, 3.0).unwrap();
        let b = s.reduced(1.0, 3.0).unwrap();
        assert_eq!(b.mass_kgm2, 1.5 * a.mass_kgm2);
        assert_eq!(b.bias_nm, 1.5 * a.bias_nm);
        assert_eq!(b.friction_nm, a.friction_nm);
    }
}
