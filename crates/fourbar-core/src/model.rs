//! The model interface shared by the controller, the simulated plant, the virtual drive and
//! Python: any one-degree-of-freedom mechanism whose reduced dynamics are
//! `τ_link = M̄(θ1)·θ̈1 + F̄(θ1, θ̇1) + τ_friction(θ̇1)`.

use crate::error::ModelError;

/// The reduced dynamics of a one-degree-of-freedom mechanism at one state, all about the
/// actuated (input) joint, link side of the transmission.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Reduced {
    /// Reduced (generalised) inertia M̄(θ1) seen at the input joint, kg·m², including any
    /// reflected rotor/pulley inertia. Always > 0 for a valid state.
    pub mass_kgm2: f64,
    /// Velocity-product (Coriolis/centrifugal) term F̄(θ1, θ̇1), N·m at the input joint
    /// (thesis eq 2.63, corrected). For one coordinate with no potential, F̄ = ½·dM̄/dθ1·θ̇1².
    pub bias_nm: f64,
    /// Friction torque opposing the motion (viscous + Coulomb), N·m at the input joint.
    pub friction_nm: f64,
}

impl Reduced {
    /// Inverse dynamics: the link-side torque that produces `theta1dd_rad_s2` at this state.
    #[inline]
    #[must_use]
    pub fn torque_nm(&self, theta1dd_rad_s2: f64) -> f64 {
        self.mass_kgm2 * theta1dd_rad_s2 + self.bias_nm + self.friction_nm
    }

    /// Forward dynamics: the acceleration that `tau_link_nm` produces at this state.
    #[inline]
    #[must_use]
    pub fn acceleration_rad_s2(&self, tau_link_nm: f64) -> f64 {
        (tau_link_nm - self.bias_nm - self.friction_nm) / self.mass_kgm2
    }
}

/// A one-degree-of-freedom mechanism model: the hand-derived four-bar
/// ([`crate::FourBarModel`]), a perturbed copy of it, or a model built from a mechanism file.
///
/// Implementations must not allocate, lock or perform I/O in these methods, and must take
/// bounded time: they run inside the 1-kHz control step.
pub trait Model {
    /// Reduced dynamics at the state (θ1 in rad, θ̇1 in rad/s).
    ///
    /// # Errors
    /// A [`ModelError`] when the state is not reachable (the chain cannot close) or singular.
    fn reduced(&self, theta1_rad: f64, theta1d_rad_s: f64) -> Result<Reduced, ModelError>;

    /// Motor turns per link turn of the transmission (4 for the thesis's 1:4 pulley):
    /// `τ_motor = τ_link / ratio`, `θ_motor = θ_link · ratio`.
    fn transmission_ratio(&self) -> f64;

    /// Inverse dynamics: link-side torque τ_link (N·m) for the motion (θ1, θ̇1, θ̈1).
    ///
    /// # Errors
    /// As [`Model::reduced`].
    #[inline]
    fn inverse_dynamics(
        &self,
        theta1_rad: f64,
        theta1d_rad_s: f64,
        theta1dd_rad_s2: f64,
    ) -> Result<f64, ModelError> {
        Ok(self
            .reduced(theta1_rad, theta1d_rad_s)?
            .torque_nm(theta1dd_rad_s2))
    }

    /// Forward dynamics: θ̈1 (rad/s²) produced by link-side torque `tau_link_nm`.
    ///
    /// # Errors
    /// As [`Model::reduced`].
    #[inline]
    fn forward_dynamics(
        &self,
        theta1_rad: f64,
        theta1d_rad_s: f64,
        tau_link_nm: f64,
    ) -> Result<f64, ModelError> {
        Ok(self
            .reduced(theta1_rad, theta1d_rad_s)?
            .acceleration_rad_s2(tau_link_nm))
    }

    /// Motor-side torque for a link-side torque.
    #[inline]
    fn motor_torque_nm(&self, tau_link_nm: f64) -> f64 {
        tau_link_nm / self.transmission_ratio()
    }

    /// One classical RK4 step of size `h_s` under the link torque `tau_link_nm` held constant,
    /// from (θ1, θ̇1); returns the new `[θ1, θ̇1]`. The default is the generic
    /// [`crate::plant::step`]; a model may evaluate the four stages together, returning the
    /// same step up to round-off (the four-bar shares one `sincos` among them).
    ///
    /// # Errors
    /// As [`Model::reduced`], at any stage.
    #[inline]
    fn step_rk4(
        &self,
        theta1_rad: f64,
        theta1d_rad_s: f64,
        tau_link_nm: f64,
        h_s: f64,
    ) -> Result<[f64; 2], ModelError> {
        crate::plant::step(
            self,
            crate::Integrator::Rk4,
            [theta1_rad, theta1d_rad_s],
            tau_link_nm,
            h_s,
        )
    }
}

impl<M: Model + ?Sized> Model for &M {
    #[inline]
    fn reduced(&self, theta1_rad: f64, theta1d_rad_s: f64) -> Result<Reduced, ModelError> {
        (**self).reduced(theta1_rad, theta1d_rad_s)
    }
    #[inline]
    fn transmission_ratio(&self) -> f64 {
        (**self).transmission_ratio()
    }
    #[inline]
    fn step_rk4(
        &self,
        theta1_rad: f64,
        theta1d_rad_s: f64,
        tau: f64,
        h_s: f64,
    ) -> Result<[f64; 2], ModelError> {
        (**self).step_rk4(theta1_rad, theta1d_rad_s, tau, h_s)
    }
}
