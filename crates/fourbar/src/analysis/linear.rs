//! The closed loop linearised along the nominal cycle: a linear time-varying (LTV) discrete
//! system, one state-transition matrix per control period, from the learned correction (at its
//! injection point) to the output the learner records.
//!
//! With computed torque on a perturbed model the error dynamics are not linear time-invariant:
//! the ratio M̄_ctrl(θ1)/M̄_true(θ1) and the mismatch of F̄ vary along the cycle. Around the
//! nominal closed-loop trajectory (iteration 1, correction 0) the deviations δx obey
//!
//! `δx_{i+1} = Φ_i δx_i + Γ_i δu_i`,  `δy_i = C δx_i`,
//!
//! with `δx = [δθ1, δθ̇1, δz, δθ1_prev, δθ̇1_prev, δy_prev]` (z = ∫(r − θ1)dt the PID integral;
//! the `_prev` states hold the delayed measurement when `one_sample_delay` is set; `y_prev` is
//! the last recorded output, which the current-cycle term kc feeds back) and
//! `δu = [δr, δṙ, δr̈, δτ_ff]` the four places a correction can enter. Φ_i and Γ_i come from the
//! tangent-linear (variational) equations integrated with the runner's own integrator and step
//! alongside the nominal state, so they are the exact derivative of the discretised loop (up to
//! the central differences of M̄, F̄ used for ∂θ̈/∂θ and ∂τ/∂θ). Saturated samples get zero
//! gain (the clamp's derivative); noise and quantisation are not part of the linear model.

// Small dense matrix algebra reads most plainly with row/column indices.
#![allow(clippy::needless_range_loop)]

use fourbar_core::trajectory::{Setpoint, Trajectory};
use fourbar_core::{Model, ModelError};
use ilc::{Complex, Edge, Injection};
use nalgebra::{SMatrix, SVector};

use crate::config::{Config, Timing};
use crate::controller::Controller;
use crate::error::Error;

/// Dimension of the linearised state.
pub const DIM: usize = 6;
/// Number of input channels.
pub const CHANNELS: usize = 4;

/// State index: δθ1.
pub const S_THETA: usize = 0;
/// State index: δθ̇1.
pub const S_THETA_D: usize = 1;
/// State index: δz (PID integral).
pub const S_INTEGRAL: usize = 2;
/// State index: δθ1 of the previous sample (delayed measurement).
pub const S_PREV_THETA: usize = 3;
/// State index: δθ̇1 of the previous sample (delayed measurement).
pub const S_PREV_THETA_D: usize = 4;
/// State index: the last recorded output (for the current-cycle term).
pub const S_PREV_OUTPUT: usize = 5;

/// Input channel: position reference, rad.
pub const U_POS: usize = 0;
/// Input channel: velocity reference, rad/s.
pub const U_VEL: usize = 1;
/// Input channel: acceleration reference, rad/s².
pub const U_ACC: usize = 2;
/// Input channel: feedforward torque, link side, N·m.
pub const U_TAU: usize = 3;

type Mat = [[f64; DIM]; DIM];
type InMat = [[f64; CHANNELS]; DIM];

/// The nominal first cycle the model is linearised along (correction 0, from rest).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Nominal {
    /// True angle θ1 at each sample, rad.
    pub theta_rad: Vec<f64>,
    /// True velocity at each sample, rad/s.
    pub theta_d_rad_s: Vec<f64>,
    /// The error the learner records, θd − θ1_measured, rad (the "R − D" of docs/ilc.md).
    pub error_rad: Vec<f64>,
    /// The velocity error the learner records, θ̇d − θ̇1_measured, rad/s.
    pub error_rate_rad_s: Vec<f64>,
    /// Link torque applied at each sample (sampled timing: held; continuous: at the sample), N·m.
    pub tau_link_nm: Vec<f64>,
    /// Samples where a torque limit clipped the command (their loop gain is 0 in the model).
    pub saturated_samples: usize,
}

/// The LTV model of one cycle.
#[derive(Clone, Debug)]
pub struct LinearCycle {
    /// Samples per cycle.
    pub samples: usize,
    /// Control period, s.
    pub ts_s: f64,
    /// Injection point.
    pub injection: Injection,
    /// Edge handling of the correction's differences ([`Injection::SerialFull`]).
    pub edge: Edge,
    /// The learner sees the previous sample's measurement.
    pub delay: bool,
    /// The nominal cycle.
    pub nominal: Nominal,
    /// The nominal state after the cycle minus the state it started from (rest, zero
    /// integral): the deviation a second cycle run back to back starts from even without a
    /// correction (the PID integral in particular decays slowly over short dwells).
    pub end_offset: [f64; DIM],
    phi: Vec<Mat>,
    gamma: Vec<InMat>,
}

/// Central difference step for an argument of size `x`.
fn fd_step(x: f64) -> f64 {
    1e-6 * x.abs().max(1.0)
}

/// What the linearisation needs of the loop: the plant, the controller the runner runs, and
/// the plant's motor limit.
struct Loop<P, C: Model> {
    plant: P,
    ctrl: Box<Controller<C>>,
    motor_limit_nm: f64,
}

/// Controller output at one measured state, with its partials.
#[derive(Clone, Copy, Debug)]
struct CtLin {
    /// Applied torque (both clamps), N·m.
    tau_nm: f64,
    saturated: bool,
    /// ∂τ/∂θ_meas, ∂τ/∂θ̇_meas, ∂τ/∂z, ∂τ/∂u (the four channels). Zero when saturated.
    d_theta: f64,
    d_theta_d: f64,
    d_integral: f64,
    d_u: [f64; CHANNELS],
    /// Whether conditional anti-windup holds the integral.
    hold_integral: bool,
}

impl<P: Model, C: Model> Loop<P, C> {
    /// The controller's command ([`Controller::command`], the step's own law, limit and
    /// anti-windup) at a measured state with a parallel feedforward `ff_nm`, then the motor's
    /// limit, with its partials.
    fn ct(
        &self,
        reference: &Setpoint,
        theta: f64,
        theta_d: f64,
        z: f64,
        ff_nm: f64,
    ) -> Result<CtLin, ModelError> {
        let c = self.ctrl.command(reference, ff_nm, theta, theta_d, z)?;
        let unsat = c.terms.tau_link_unsat_nm + ff_nm;
        let tau = c
            .tau_link_nm
            .clamp(-self.motor_limit_nm, self.motor_limit_nm);
        let saturated = tau != unsat;
        // Anti-windup looks at the controller's limit only (the motor's is the plant's).
        let hold_integral = c.integral_held;
        if saturated {
            return Ok(CtLin {
                tau_nm: tau,
                saturated,
                d_theta: 0.0,
                d_theta_d: 0.0,
                d_integral: 0.0,
                d_u: [0.0; CHANNELS],
                hold_integral,
            });
        }
        let m = c.terms.mass_kgm2;
        let g = self.ctrl.gains();
        let eval = |th: f64, thd: f64| -> Result<f64, ModelError> {
            Ok(self
                .ctrl
                .command(reference, ff_nm, th, thd, z)?
                .terms
                .tau_link_unsat_nm)
        };
        let (h1, h2) = (fd_step(theta), fd_step(theta_d));
        let d_theta = (eval(theta + h1, theta_d)? - eval(theta - h1, theta_d)?) / (2.0 * h1);
        let d_theta_d = (eval(theta, theta_d + h2)? - eval(theta, theta_d - h2)?) / (2.0 * h2);
        // τ = M̄_ctrl(θ)(r̈ + Kd(ṙ − θ̇) + Kp(r − θ) + Ki z) + F̄_ctrl: linear in r, ṙ, r̈, z
        // (thesis eq 2.84–2.89), so these partials are exact.
        Ok(CtLin {
            tau_nm: tau,
            saturated,
            d_theta,
            d_theta_d,
            d_integral: m * g.ki,
            d_u: [m * g.kp, m * g.kd, m, 1.0],
            hold_integral,
        })
    }

    /// Plant acceleration and its partials ∂θ̈/∂θ, ∂θ̈/∂θ̇, ∂θ̈/∂τ at (θ, θ̇, τ).
    fn plant(&self, theta: f64, theta_d: f64, tau: f64) -> Result<[f64; 4], ModelError> {
        let f = |th: f64, thd: f64| self.plant.forward_dynamics(th, thd, tau);
        let acc = f(theta, theta_d)?;
        let (h1, h2) = (fd_step(theta), fd_step(theta_d));
        let d_theta = (f(theta + h1, theta_d)? - f(theta - h1, theta_d)?) / (2.0 * h1);
        let d_theta_d = (f(theta, theta_d + h2)? - f(theta, theta_d - h2)?) / (2.0 * h2);
        let d_tau = 1.0 / self.plant.reduced(theta, theta_d)?.mass_kgm2;
        Ok([acc, d_theta, d_theta_d, d_tau])
    }
}

impl LinearCycle {
    /// Linearises the closed loop of `cfg` along its first cycle (correction 0, from rest,
    /// zero PID integral), with the plant and controller models the runner builds: the
    /// hand-derived four-bar, or the mechanism of `model.file` ([`crate::models`]).
    ///
    /// # Errors
    /// [`Error::Config`] for a configuration the runner would refuse; [`Error::Model`] for a
    /// mechanism file that cannot be imported; [`Error::Simulation`] (iteration 1) when the
    /// nominal cycle leaves the model's range.
    pub fn new(cfg: &Config) -> Result<Self, Error> {
        cfg.validate()?;
        let (plant, ctrl) = crate::models::plant_and_controller(cfg)?;
        let ratio = plant.transmission_ratio();
        let ctrl = crate::controller::build(ctrl, cfg)?;
        let sim = &cfg.simulation;
        let ts = sim.period_s;
        let n = ctrl.samples_per_cycle();
        let lp = Loop {
            ctrl,
            plant,
            motor_limit_nm: sim
                .plant
                .motor_torque_limit_nm
                .map_or(f64::INFINITY, |l| l * ratio),
        };
        let delay = sim.plant.one_sample_delay && sim.timing == Timing::Sampled;
        let kc = if cfg.ilc.law == crate::config::LawKind::None {
            0.0
        } else {
            cfg.ilc.kc
        };
        let main_channel = match cfg.ilc.injection {
            Injection::ParallelTorque => U_TAU,
            _ => U_POS,
        };
        let substeps = sim.substeps.max(1);
        let h = ts / f64::from(substeps);
        let traj = cfg.trajectory;
        let mut out = Self {
            samples: n,
            ts_s: ts,
            injection: cfg.ilc.injection,
            edge: cfg.ilc.edge,
            delay,
            nominal: Nominal::default(),
            end_offset: [0.0; DIM],
            phi: Vec::with_capacity(n),
            gamma: Vec::with_capacity(n),
        };
        let theta0 = traj.sample(0.0).pos_rad;
        // Nominal state: θ, θ̇, z, delayed measurement.
        let (mut th, mut thd, mut z) = (theta0, 0.0, 0.0);
        let (mut prev_th, mut prev_thd) = (theta0, 0.0);
        let sim_err = |i: usize, e: ModelError| Error::Simulation {
            iteration: 1,
            sample: i,
            source: e,
        };
        // The current-cycle term acts in the nominal cycle too: kc × the last recorded error.
        let mut last_error = 0.0;
        for i in 0..n {
            let t_i = i as f64 * ts;
            let desired = traj.sample(t_i);
            let current = kc * last_error;
            let (ref_shift, ff) = if main_channel == U_TAU {
                (0.0, current)
            } else {
                (current, 0.0)
            };
            let mut reference = desired;
            reference.pos_rad += ref_shift;
            let (thm, thdm) = if delay {
                (prev_th, prev_thd)
            } else {
                (th, thd)
            };
            let nom = &mut out.nominal;
            nom.theta_rad.push(th);
            nom.theta_d_rad_s.push(thd);
            nom.error_rad.push(desired.pos_rad - thm);
            last_error = desired.pos_rad - thm;
            nom.error_rate_rad_s.push(desired.vel_rad_s - thdm);
            let mut phi: Mat = [[0.0; DIM]; DIM];
            let mut gamma: InMat = [[0.0; CHANNELS]; DIM];
            // Which states the measurement is.
            let (m_pos, m_vel) = if delay {
                (S_PREV_THETA, S_PREV_THETA_D)
            } else {
                (S_THETA, S_THETA_D)
            };
            match sim.timing {
                Timing::Sampled => {
                    let c = lp
                        .ct(&reference, thm, thdm, z, ff)
                        .map_err(|e| sim_err(i, e))?;
                    nom.tau_link_nm.push(c.tau_nm);
                    nom.saturated_samples += usize::from(c.saturated);
                    // Plant over the period with τ held: [θ, θ̇, Ψ(2×2) row-major, ψ(2)].
                    let mut s = [0.0; 8];
                    s[0] = th;
                    s[1] = thd;
                    s[2] = 1.0;
                    s[5] = 1.0;
                    for k in 0..substeps {
                        s = sim
                            .integrator
                            .step(
                                |_t, x: &[f64; 8]| -> Result<[f64; 8], ModelError> {
                                    let [acc, a_th, a_thd, a_tau] =
                                        lp.plant(x[0], x[1], c.tau_nm)?;
                                    // d/dt Ψ = A Ψ, d/dt ψ = A ψ + [0, ∂θ̈/∂τ], A = [[0,1],[a_th,a_thd]].
                                    Ok([
                                        x[1],
                                        acc,
                                        x[4],
                                        x[5],
                                        a_th * x[2] + a_thd * x[4],
                                        a_th * x[3] + a_thd * x[5],
                                        x[7],
                                        a_th * x[6] + a_thd * x[7] + a_tau,
                                    ])
                                },
                                f64::from(k) * h,
                                &s,
                                h,
                            )
                            .map_err(|e| sim_err(i, e))?;
                    }
                    if !s.iter().all(|v| v.is_finite()) {
                        return Err(sim_err(i, ModelError::NonFinite));
                    }
                    let psi = [[s[2], s[3]], [s[4], s[5]]];
                    let psi_tau = [s[6], s[7]];
                    // δτ as a row over the state, and its input columns.
                    let mut dtau = [0.0; DIM];
                    dtau[m_pos] += c.d_theta;
                    dtau[m_vel] += c.d_theta_d;
                    dtau[S_INTEGRAL] += c.d_integral;
                    for r in 0..2 {
                        phi[r][S_THETA] = psi[r][0];
                        phi[r][S_THETA_D] = psi[r][1];
                        for (col, d) in dtau.iter().enumerate() {
                            phi[r][col] += psi_tau[r] * d;
                        }
                        for ch in 0..CHANNELS {
                            gamma[r][ch] = psi_tau[r] * c.d_u[ch];
                        }
                    }
                    // z_{i+1} = z_i + Ts (r_i − θ_meas,i) (the runner's forward Euler).
                    phi[S_INTEGRAL][S_INTEGRAL] = 1.0;
                    if !c.hold_integral {
                        phi[S_INTEGRAL][m_pos] -= ts;
                        gamma[S_INTEGRAL][U_POS] = ts;
                        z += (reference.pos_rad - thm) * ts;
                    }
                    prev_th = th;
                    prev_thd = thd;
                    th = s[0];
                    thd = s[1];
                }
                Timing::Continuous => {
                    let c0 = lp
                        .ct(&reference, th, thd, z, ff)
                        .map_err(|e| sim_err(i, e))?;
                    nom.tau_link_nm.push(c0.tau_nm);
                    nom.saturated_samples += usize::from(c0.saturated);
                    // [x(3), Φ(3×3) row-major, Γ(3×4) row-major].
                    let mut s = [0.0; 24];
                    s[0] = th;
                    s[1] = thd;
                    s[2] = z;
                    s[3] = 1.0;
                    s[7] = 1.0;
                    s[11] = 1.0;
                    for k in 0..substeps {
                        s = sim
                            .integrator
                            .step(
                                |t, x: &[f64; 24]| -> Result<[f64; 24], ModelError> {
                                    let mut r = traj.sample(t_i + t);
                                    r.pos_rad += ref_shift;
                                    let c = lp.ct(&r, x[0], x[1], x[2], ff)?;
                                    let [acc, a_th, a_thd, a_tau] =
                                        lp.plant(x[0], x[1], c.tau_nm)?;
                                    let zr = if c.hold_integral { 0.0 } else { 1.0 };
                                    // Jacobian of [θ̇, θ̈(θ, θ̇, τ(θ, θ̇, z)), r − θ].
                                    let j = [
                                        [0.0, 1.0, 0.0],
                                        [
                                            a_th + a_tau * c.d_theta,
                                            a_thd + a_tau * c.d_theta_d,
                                            a_tau * c.d_integral,
                                        ],
                                        [-zr, 0.0, 0.0],
                                    ];
                                    let mut b = [[0.0; CHANNELS]; 3];
                                    for ch in 0..CHANNELS {
                                        b[1][ch] = a_tau * c.d_u[ch];
                                    }
                                    b[2][U_POS] = zr;
                                    let mut d = [0.0; 24];
                                    d[0] = x[1];
                                    d[1] = acc;
                                    d[2] = zr * (r.pos_rad - x[0]);
                                    for row in 0..3 {
                                        for col in 0..3 {
                                            d[3 + 3 * row + col] = (0..3)
                                                .map(|k| j[row][k] * x[3 + 3 * k + col])
                                                .sum();
                                        }
                                        for ch in 0..CHANNELS {
                                            d[12 + 4 * row + ch] = (0..3)
                                                .map(|k| j[row][k] * x[12 + 4 * k + ch])
                                                .sum::<f64>()
                                                + b[row][ch];
                                        }
                                    }
                                    Ok(d)
                                },
                                f64::from(k) * h,
                                &s,
                                h,
                            )
                            .map_err(|e| sim_err(i, e))?;
                    }
                    if !s.iter().all(|v| v.is_finite()) {
                        return Err(sim_err(i, ModelError::NonFinite));
                    }
                    for row in 0..3 {
                        for col in 0..3 {
                            phi[row][col] = s[3 + 3 * row + col];
                        }
                        for ch in 0..CHANNELS {
                            gamma[row][ch] = s[12 + 4 * row + ch];
                        }
                    }
                    prev_th = th;
                    prev_thd = thd;
                    th = s[0];
                    thd = s[1];
                    z = s[2];
                }
            }
            // Bookkeeping states: the delayed measurement and the last recorded output.
            phi[S_PREV_THETA][S_THETA] = 1.0;
            phi[S_PREV_THETA_D][S_THETA_D] = 1.0;
            phi[S_PREV_OUTPUT][m_pos] = 1.0;
            // Current-cycle term: correction = learned + kc (θd − θ_meas)_{i−1}, so
            // δu_main = δa − kc δy_prev (the runner reads the correction before recording).
            if kc != 0.0 {
                for r in 0..DIM {
                    phi[r][S_PREV_OUTPUT] -= kc * gamma[r][main_channel];
                }
            }
            out.phi.push(phi);
            out.gamma.push(gamma);
        }
        // The measurement a back-to-back second cycle starts with: the last sample's (delay),
        // and the last recorded error −(θd − θ_meas) as the y_prev deviation.
        let last_error = out.nominal.error_rad.last().copied().unwrap_or(0.0);
        out.end_offset = [
            th - theta0,
            thd,
            z,
            if delay { prev_th - theta0 } else { 0.0 },
            if delay { prev_thd } else { 0.0 },
            -last_error,
        ];
        Ok(out)
    }

    /// The state the learner's recorded position is read from.
    fn output_state(&self) -> usize {
        if self.delay { S_PREV_THETA } else { S_THETA }
    }

    /// The state the recorded velocity is read from.
    fn output_rate_state(&self) -> usize {
        if self.delay {
            S_PREV_THETA_D
        } else {
            S_THETA_D
        }
    }

    /// Index of sample `i` after the correction's edge extension (as the learner does it).
    fn edge_index(&self, i: isize) -> usize {
        self.edge.index(i, self.samples)
    }

    /// The input channels at sample `i` for a correction `a` (the learner's central
    /// differences for [`Injection::SerialFull`]).
    fn inputs(&self, a: &[f64], i: usize) -> [f64; CHANNELS] {
        let mut u = [0.0; CHANNELS];
        match self.injection {
            Injection::SerialPosition => u[U_POS] = a[i],
            Injection::ParallelTorque => u[U_TAU] = a[i],
            Injection::SerialFull => {
                let ii = i as isize;
                let (lo, mid, hi) = (a[self.edge_index(ii - 1)], a[i], a[self.edge_index(ii + 1)]);
                u[U_POS] = mid;
                u[U_VEL] = (hi - lo) / (2.0 * self.ts_s);
                u[U_ACC] = (hi - 2.0 * mid + lo) / (self.ts_s * self.ts_s);
            }
        }
        u
    }

    /// The state deviation after sample `i` from `x` under correction `a`: Φ_i·x + Γ_i·u_i.
    fn advance(&self, i: usize, x: &[f64; DIM], a: &[f64]) -> [f64; DIM] {
        let u = self.inputs(a, i);
        let (phi, gamma) = (&self.phi[i], &self.gamma[i]);
        let mut nx = [0.0; DIM];
        for (r, v) in nx.iter_mut().enumerate() {
            let mut acc = 0.0;
            for c in 0..DIM {
                acc += phi[r][c] * x[c];
            }
            for ch in 0..CHANNELS {
                acc += gamma[r][ch] * u[ch];
            }
            *v = acc;
        }
        nx
    }

    /// Simulates the linear model over one cycle from the state `x0` with correction `a`:
    /// writes the recorded-position deviation δy (rad) and velocity deviation (rad/s) per sample
    /// and returns the state after the cycle (for continuous operation).
    pub fn simulate(
        &self,
        a: &[f64],
        x0: [f64; DIM],
        y_pos: &mut [f64],
        y_vel: &mut [f64],
    ) -> [f64; DIM] {
        let (op, ov) = (self.output_state(), self.output_rate_state());
        let mut x = x0;
        for i in 0..self.samples {
            y_pos[i] = x[op];
            y_vel[i] = x[ov];
            x = self.advance(i, &x, a);
        }
        x
    }

    /// [`LinearCycle::simulate`] with a correction formed during the cycle: before sample
    /// `i` is applied, `update(i, x, a)` may rewrite `a[i]` from the state deviation `x` at
    /// that sample (the norm-optimal law's current-cycle feedback form). For injections
    /// that read only `a[i]` at sample i (serial position, parallel torque).
    pub fn simulate_with(
        &self,
        a: &mut [f64],
        x0: [f64; DIM],
        y_pos: &mut [f64],
        y_vel: &mut [f64],
        mut update: impl FnMut(usize, &[f64; DIM], &mut [f64]),
    ) -> [f64; DIM] {
        let (op, ov) = (self.output_state(), self.output_rate_state());
        let mut x = x0;
        for i in 0..self.samples {
            y_pos[i] = x[op];
            y_vel[i] = x[ov];
            update(i, &x, a);
            x = self.advance(i, &x, a);
        }
        x
    }

    /// The adjoint of [`LinearCycle::simulate`] from `x0 = 0`: for output weights `w_pos`,
    /// `w_vel`, writes `g = Pᵀ w` (the gradient of Σ w·δy with respect to the correction).
    pub fn adjoint(&self, w_pos: &[f64], w_vel: &[f64], g: &mut [f64]) {
        g.iter_mut().for_each(|v| *v = 0.0);
        let _ = self.adjoint_accumulate(Some((w_pos, w_vel)), [0.0; DIM], g);
    }

    /// Adds to `g` the gradient with respect to the correction of `Σ w·δy + λ_endᵀ x_N` (from
    /// `x0 = 0`; `w = None` for no output weights) and returns `λ_0`, the gradient with respect
    /// to the initial state.
    pub fn adjoint_accumulate(
        &self,
        w: Option<(&[f64], &[f64])>,
        lam_end: [f64; DIM],
        g: &mut [f64],
    ) -> [f64; DIM] {
        let (op, ov) = (self.output_state(), self.output_rate_state());
        let mut lam = lam_end;
        for i in (0..self.samples).rev() {
            let (phi, gamma) = (&self.phi[i], &self.gamma[i]);
            // ∂J/∂u_i = Γ_iᵀ λ_{i+1}
            let mut gu = [0.0; CHANNELS];
            for (ch, v) in gu.iter_mut().enumerate() {
                *v = (0..DIM).map(|r| gamma[r][ch] * lam[r]).sum();
            }
            // λ_i = Φ_iᵀ λ_{i+1} + Cᵀ w_i
            let mut nl = [0.0; DIM];
            for (c, v) in nl.iter_mut().enumerate() {
                *v = (0..DIM).map(|r| phi[r][c] * lam[r]).sum();
            }
            if let Some((wp, wv)) = w {
                nl[op] += wp[i];
                nl[ov] += wv[i];
            }
            lam = nl;
            match self.injection {
                Injection::SerialPosition => g[i] += gu[U_POS],
                Injection::ParallelTorque => g[i] += gu[U_TAU],
                Injection::SerialFull => {
                    let ii = i as isize;
                    let (lo, hi) = (self.edge_index(ii - 1), self.edge_index(ii + 1));
                    let (v, acc) = (
                        gu[U_VEL] / (2.0 * self.ts_s),
                        gu[U_ACC] / (self.ts_s * self.ts_s),
                    );
                    g[i] += gu[U_POS] - 2.0 * acc;
                    g[hi] += v + acc;
                    g[lo] += -v + acc;
                }
            }
        }
        lam
    }

    /// First Markov parameter: the deviation of the recorded position (rad) and velocity
    /// (rad/s) per unit correction at sample `i`, at the first sample where it shows: i + 1,
    /// one more with the delay, one less for [`Injection::SerialFull`] (whose central
    /// differences put a_i into the input of sample i − 1).
    #[must_use]
    pub fn first_markov(&self, i: usize) -> (f64, f64) {
        match self.injection {
            Injection::SerialPosition | Injection::ParallelTorque => {
                let ch = if self.injection == Injection::ParallelTorque {
                    U_TAU
                } else {
                    U_POS
                };
                let g = &self.gamma[i];
                (g[S_THETA][ch], g[S_THETA_D][ch])
            }
            Injection::SerialFull => {
                if i == 0 {
                    return (0.0, 0.0);
                }
                let g = &self.gamma[i - 1];
                let (v, a) = (0.5 / self.ts_s, 1.0 / (self.ts_s * self.ts_s));
                (
                    g[S_THETA][U_VEL] * v + g[S_THETA][U_ACC] * a,
                    g[S_THETA_D][U_VEL] * v + g[S_THETA_D][U_ACC] * a,
                )
            }
        }
    }

    /// Frozen-coefficient transfer function at sample `i`: `T_i(z) = C (zI − Φ_i)⁻¹ Γ_i(z)` from
    /// the correction to the recorded position at `freq_hz`, with Γ_i(z) the injection's input
    /// composition (central differences z − z⁻¹ and z − 2 + z⁻¹ for [`Injection::SerialFull`]).
    #[must_use]
    pub fn frozen_response(&self, i: usize, freq_hz: f64) -> Complex {
        let w = 2.0 * core::f64::consts::PI * freq_hz * self.ts_s;
        let z = Complex::cis(w);
        let zi = Complex::cis(-w);
        let (phi, gamma) = (&self.phi[i], &self.gamma[i]);
        let ts = self.ts_s;
        let col = |r: usize| -> Complex {
            match self.injection {
                Injection::SerialPosition => Complex::from(gamma[r][U_POS]),
                Injection::ParallelTorque => Complex::from(gamma[r][U_TAU]),
                Injection::SerialFull => {
                    Complex::from(gamma[r][U_POS])
                        + (z - zi) * (gamma[r][U_VEL] / (2.0 * ts))
                        + (z + zi - Complex::from(2.0)) * (gamma[r][U_ACC] / (ts * ts))
                }
            }
        };
        // zI − Φ_i, solved by LU with partial pivoting.
        let a = SMatrix::<Complex, DIM, DIM>::from_fn(|r, c| {
            let diagonal = if r == c { z } else { Complex::ZERO };
            diagonal - phi[r][c]
        });
        let b = SVector::<Complex, DIM>::from_fn(|r, _| col(r));
        match a.lu().solve(&b) {
            Some(x) => x[self.output_state()],
            None => Complex::new(f64::INFINITY, 0.0),
        }
    }
}
