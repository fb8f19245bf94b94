//! The simulated robot: the state (θ1, θ̇1, t) of a [`Model`] advanced by a fixed-step
//! integrator under a torque held constant over each step (zero-order hold, as a drive
//! applies a sampled torque command).

use crate::error::ModelError;
use crate::integrate::Integrator;
use crate::model::Model;

/// A simulated one-degree-of-freedom plant.
#[derive(Clone, Copy, Debug)]
pub struct Plant<M: Model> {
    /// The plant's dynamics (the "true" robot).
    pub model: M,
    /// Input angle θ1, rad.
    pub theta1_rad: f64,
    /// Input velocity θ̇1, rad/s.
    pub theta1d_rad_s: f64,
    /// Simulated time, s.
    pub t_s: f64,
    /// The method used by [`Plant::step`].
    pub integrator: Integrator,
}

impl<M: Model> Plant<M> {
    /// A plant at rest at `theta1_rad`, t = 0.
    pub fn new(model: M, theta1_rad: f64, integrator: Integrator) -> Self {
        Self {
            model,
            theta1_rad,
            theta1d_rad_s: 0.0,
            t_s: 0.0,
            integrator,
        }
    }

    /// The state as `[θ1, θ̇1]`.
    #[must_use]
    pub fn state(&self) -> [f64; 2] {
        [self.theta1_rad, self.theta1d_rad_s]
    }

    /// θ̈1 (rad/s²) that `tau_link_nm` would produce at the current state.
    ///
    /// # Errors
    /// As [`Model::forward_dynamics`].
    pub fn acceleration_rad_s2(&self, tau_link_nm: f64) -> Result<f64, ModelError> {
        self.model
            .forward_dynamics(self.theta1_rad, self.theta1d_rad_s, tau_link_nm)
    }

    /// Advances the state by `dt_s` with the link-side torque `tau_link_nm` held constant.
    /// On error the state is unchanged.
    ///
    /// # Errors
    /// [`ModelError::NonFinite`] for a non-finite torque or step, or a model error at any
    /// integrator stage (for instance [`ModelError::Unreachable`]).
    pub fn step(&mut self, tau_link_nm: f64, dt_s: f64) -> Result<(), ModelError> {
        if !tau_link_nm.is_finite() || !dt_s.is_finite() {
            return Err(ModelError::NonFinite);
        }
        let x = match self.integrator {
            Integrator::Rk4 => {
                self.model
                    .step_rk4(self.theta1_rad, self.theta1d_rad_s, tau_link_nm, dt_s)?
            }
            Integrator::Rk8 => step(
                &self.model,
                Integrator::Rk8,
                self.state(),
                tau_link_nm,
                dt_s,
            )?,
        };
        if !(x[0].is_finite() && x[1].is_finite()) {
            return Err(ModelError::NonFinite);
        }
        self.theta1_rad = flush_tiny(x[0]);
        self.theta1d_rad_s = flush_tiny(x[1]);
        self.t_s += dt_s;
        Ok(())
    }
}

/// One step of `integrator` of size `h_s` of θ̈1 = [`Model::forward_dynamics`] under the
/// link torque `tau_link_nm` held constant, from `state` = `[θ1, θ̇1]`; returns the new
/// `[θ1, θ̇1]`. The plant's step, and the controller's one-period prediction of its model.
///
/// # Errors
/// As [`Model::reduced`], at any stage.
#[inline]
pub fn step<M: Model + ?Sized>(
    model: &M,
    integrator: Integrator,
    state: [f64; 2],
    tau_link_nm: f64,
    h_s: f64,
) -> Result<[f64; 2], ModelError> {
    integrator.step(
        |_t, x: &[f64; 2]| -> Result<[f64; 2], ModelError> {
            Ok([x[1], model.forward_dynamics(x[0], x[1], tau_link_nm)?])
        },
        0.0,
        &state,
        h_s,
    )
}

/// Magnitudes below this (rad, rad/s) are set to zero in the simulated state.
///
/// A plant held at rest decays towards zero exponentially; after tens of simulated seconds the
/// state and its squares reach the subnormal range (below 2.2e-308), where the processor's
/// floating-point unit is several times slower (measured here: one RK4 step of the four-bar
/// 1.07 µs instead of 0.13 µs). 1e-150 keeps every square normal and is far below any
/// physical meaning.
pub const TINY_STATE: f64 = 1e-150;

/// `x`, or 0 when |x| < [`TINY_STATE`].
#[inline]
#[must_use]
pub fn flush_tiny(x: f64) -> f64 {
    if x.abs() < TINY_STATE { 0.0 } else { x }
}
