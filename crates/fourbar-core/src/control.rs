//! Computed-torque (feedback-linearising) control of the input joint, thesis 2.5.
//!
//! With the reduced model τ = M̄(θ1) θ̈1 + F̄(θ1, θ̇1) + τ_f(θ̇1), the law (eq 2.76)
//!
//! τ = M̄(θ1)·u + F̄(θ1, θ̇1) + τ_f(θ̇1)
//!
//! cancels the nonlinear dynamics when the model is exact, leaving θ̈1 = u (eq 2.77). The
//! outer loop is PD (eq 2.78) or PID (eq 2.84) on the error e = θd − θ1:
//!
//! u = θ̈d + Kd (θ̇d − θ̇1) + Kp e + Ki ∫e dt,
//!
//! so the error obeys ë + Kd ė + Kp e + Ki ∫e = 0 (eq 2.85), whose poles the gains place.
//! Each evaluation returns every term ([`CtTerms`]) so logs can show each.

use crate::error::ModelError;
use crate::model::Model;
use crate::trajectory::Setpoint;

/// Gains of the outer loop, on the joint error (rad), giving an acceleration (rad/s²).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct PidGains {
    /// Proportional gain Kp, 1/s².
    pub kp: f64,
    /// Integral gain Ki, 1/s³.
    pub ki: f64,
    /// Derivative gain Kd, 1/s.
    pub kd: f64,
}

impl PidGains {
    /// PID gains placing a triple pole at −λ with λ = 6.27/Tr (eq 2.86–2.89): Kp = 3λ²,
    /// Ki = λ³, Kd = 3λ, i.e. (s + λ)³ = s³ + Kd s² + Kp s + Ki. Zero overshoot with response
    /// time `tr_s`. Thesis 5.1.2: Tr = 0.25 s gives λ = 25.08, Kp = 1887.0192,
    /// Ki = 15775.480512, Kd = 75.24.
    #[must_use]
    pub fn pid_from_response_time(tr_s: f64) -> Self {
        let lambda = 6.27 / tr_s;
        Self {
            kp: 3.0 * lambda * lambda,
            ki: lambda * lambda * lambda,
            kd: 3.0 * lambda,
        }
    }

    /// PD gains placing a double pole at −λ with λ = 4.73/Tr (eq 2.81–2.83): Kp = λ²,
    /// Kd = 2λ, Ki = 0.
    #[must_use]
    pub fn pd_from_response_time(tr_s: f64) -> Self {
        let lambda = 4.73 / tr_s;
        Self {
            kp: lambda * lambda,
            ki: 0.0,
            kd: 2.0 * lambda,
        }
    }
}

/// Every term of one computed-torque evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CtTerms {
    /// Acceleration feedforward θ̈d, rad/s².
    pub acc_ff_rad_s2: f64,
    /// Proportional term Kp·(θd − θ1), rad/s².
    pub p_rad_s2: f64,
    /// Integral term Ki·∫(θd − θ1)dt, rad/s².
    pub i_rad_s2: f64,
    /// Derivative term Kd·(θ̇d − θ̇1), rad/s².
    pub d_rad_s2: f64,
    /// Commanded acceleration u = acc_ff + p + i + d (eq 2.84), rad/s².
    pub u_rad_s2: f64,
    /// M̄(θ1) of the controller's model at the measured θ1, kg·m².
    pub mass_kgm2: f64,
    /// F̄(θ1, θ̇1) of the controller's model at the measured state, N·m.
    pub bias_nm: f64,
    /// Model friction compensation at the measured θ̇1, N·m.
    pub friction_nm: f64,
    /// τ = M̄ u + F̄ + τ_f (eq 2.76), N·m, link side, before any feedforward or torque limit
    /// ([`crate::controller::Saturation`] applies the limit).
    pub tau_link_unsat_nm: f64,
}

/// The computed-torque law over any [`Model`] (exact or perturbed): a pure function of the
/// reference, the measured state and the error integral. The integral, the torque limit and
/// the learned correction belong to [`crate::controller::Controller`].
#[derive(Clone, Copy, Debug)]
pub struct ComputedTorque<M: Model> {
    model: M,
    gains: PidGains,
}

impl<M: Model> ComputedTorque<M> {
    /// The law with these gains over `model`.
    pub const fn new(model: M, gains: PidGains) -> Self {
        Self { model, gains }
    }

    /// The law at one state: `reference` is (θd, θ̇d, θ̈d), `theta1_rad`/`theta1d_rad_s` the
    /// measurement, `integral_rad_s` = ∫(θd − θ1)dt (rad·s).
    ///
    /// # Errors
    /// [`ModelError::NonFinite`] for a non-finite reference or integral; any error of the model
    /// at the measured state.
    #[inline]
    pub fn evaluate(
        &self,
        reference: &Setpoint,
        theta1_rad: f64,
        theta1d_rad_s: f64,
        integral_rad_s: f64,
    ) -> Result<CtTerms, ModelError> {
        if !(reference.pos_rad.is_finite()
            && reference.vel_rad_s.is_finite()
            && reference.acc_rad_s2.is_finite()
            && integral_rad_s.is_finite())
        {
            return Err(ModelError::NonFinite);
        }
        let g = &self.gains;
        let acc_ff_rad_s2 = reference.acc_rad_s2;
        let p_rad_s2 = g.kp * (reference.pos_rad - theta1_rad);
        let i_rad_s2 = g.ki * integral_rad_s;
        // Derivative of the error (not of the measurement): the reference is smooth (C³),
        // so there is no derivative kick to avoid, and eq 2.84 uses θ̇d − θ̇1.
        let d_rad_s2 = g.kd * (reference.vel_rad_s - theta1d_rad_s);
        let u_rad_s2 = acc_ff_rad_s2 + p_rad_s2 + i_rad_s2 + d_rad_s2;
        let r = self.model.reduced(theta1_rad, theta1d_rad_s)?;
        // eq 2.76 with the model friction compensated as well.
        Ok(CtTerms {
            acc_ff_rad_s2,
            p_rad_s2,
            i_rad_s2,
            d_rad_s2,
            u_rad_s2,
            mass_kgm2: r.mass_kgm2,
            bias_nm: r.bias_nm,
            friction_nm: r.friction_nm,
            tau_link_unsat_nm: r.torque_nm(u_rad_s2),
        })
    }

    /// The controller's model.
    pub const fn model(&self) -> &M {
        &self.model
    }

    /// The gains.
    #[must_use]
    pub const fn gains(&self) -> &PidGains {
        &self.gains
    }
}
