//! The application's controller: fourbar-core's no_std [`fourbar_core::Controller`] with the
//! storage the application supports ([`MAX_CYCLE_SAMPLES`]), built from a [`Config`] in a
//! heap block of its own. The step, saturation, anti-windup and learning update are the
//! core crate's; this module only maps the configuration onto them.
//!
//! ```
//! use fourbar::config::Config;
//! use fourbar::controller;
//! use fourbar_core::FourBarModel;
//!
//! let cfg = Config::default();
//! let model = FourBarModel::new(cfg.robot).unwrap();
//! let mut c = controller::build(model, &cfg).unwrap();
//! assert_eq!(c.samples_per_cycle(), 3000);
//! // At rest on the initial setpoint the exact reference needs no learned correction
//! // and the PID terms vanish.
//! let out = c.step(0, 0.0, 0.0).unwrap();
//! assert_eq!(out.error_rad, 0.0);
//! assert_eq!(out.terms.p_rad_s2, 0.0);
//! ```

use fourbar_core::Model;
use fourbar_core::ModelError;
use fourbar_core::control::PidGains;
use fourbar_core::controller::{ControlError, ControllerSettings, Saturation};

pub use fourbar_core::controller::{CycleSummary, StepOutput};

use crate::config::{Config, CtLaw};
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

/// Largest cycle the learning buffers hold, samples (16 384: the thesis's 3-s cycle at 4 kHz
/// is 12 000, 16.4 s fit at 1 kHz). The controller is about 5.4 MB at this size with the
/// norm-optimal law's storage, on the heap.
pub const MAX_CYCLE_SAMPLES: usize = 16_384;

/// The controller the application runs: every law, cycles up to [`MAX_CYCLE_SAMPLES`].
pub type Controller<M> = fourbar_core::Controller<M, MAX_CYCLE_SAMPLES, MAX_CYCLE_SAMPLES>;

/// The learner the controller uses.
pub type Learner = ilc::Learner<MAX_CYCLE_SAMPLES>;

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

/// The controller settings of a configuration.
#[must_use]
pub fn settings_of(cfg: &Config) -> ControllerSettings {
    let period_s = cfg.simulation.period_s;
    ControllerSettings {
        trajectory: cfg.trajectory,
        period_s,
        gains: gains_of(cfg),
        saturation: Saturation {
            limit_nm: cfg.controller.torque_limit_link_nm.unwrap_or(f64::INFINITY),
            anti_windup: cfg.controller.anti_windup,
        },
        measurement_delay_samples: cfg.controller.measurement_delay_samples as usize,
        ilc: cfg.ilc.to_ilc(period_s),
        norm_optimal: cfg.ilc.to_norm_optimal(),
        norm_optimal_feedback: cfg.ilc.norm_optimal_feedback,
    }
}

/// Builds the controller for `cfg` around the controller's `model` (already perturbed as the
/// caller wants), in a heap block of its own.
///
/// # Errors
/// [`Error::Config`] naming the field when the cycle is not a whole number of control
/// periods, does not fit the learning buffers ([`MAX_CYCLE_SAMPLES`]), or the learning law is
/// invalid.
pub fn build<M: Model>(model: M, cfg: &Config) -> Result<Box<Controller<M>>, Error> {
    Controller::new_boxed(model, &settings_of(cfg)).map_err(|e| control_error(&e))
}

/// The configuration field a controller error is about, with its message.
#[must_use]
pub fn control_error(e: &ControlError) -> Error {
    let field = match e {
        ControlError::CycleNotWhole { .. } => "simulation.period_s",
        ControlError::CycleTooLong { .. } | ControlError::NormOptimalTooLong { .. } => "trajectory",
        ControlError::InvalidSetting { name, .. } => match *name {
            "period_s" => "simulation.period_s",
            "torque_limit_link_nm" => "controller.torque_limit_link_nm",
            _ => "controller",
        },
        ControlError::Ilc(_) => "ilc",
        ControlError::Model { .. } => "controller",
    };
    Error::field(field, e)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::config::{AntiWindup, Injection};
    use fourbar_core::FourBarModel;

    #[test]
    fn the_configuration_maps_onto_the_controller() {
        let mut cfg = Config::default();
        cfg.controller.torque_limit_link_nm = Some(0.5);
        cfg.controller.anti_windup = AntiWindup::None;
        cfg.controller.measurement_delay_samples = 2;
        cfg.ilc.injection = Injection::ParallelTorque;
        let s = settings_of(&cfg);
        assert_eq!(s.saturation.limit_nm, 0.5);
        assert_eq!(s.saturation.anti_windup, AntiWindup::None);
        assert_eq!(s.measurement_delay_samples, 2);
        assert_eq!(s.ilc.injection, Injection::ParallelTorque);
        assert_eq!(s.gains, gains_of(&cfg));
        let c = build(FourBarModel::new(cfg.robot).unwrap(), &cfg).unwrap();
        assert_eq!(c.injection(), Injection::ParallelTorque);
        assert_eq!(c.saturation().limit_nm, 0.5);
        // No limit configured: none applied.
        assert_eq!(
            settings_of(&Config::default()).saturation.limit_nm,
            f64::INFINITY
        );
    }

    #[test]
    fn a_cycle_beyond_the_buffers_names_the_field_and_the_numbers() {
        let mut cfg = Config::default();
        cfg.simulation.period_s = 1e-4; // 30 000 samples
        let e = build(FourBarModel::new(cfg.robot).unwrap(), &cfg)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("trajectory"), "{e}");
        assert!(e.contains("30000 samples"), "{e}");
        assert!(e.contains("at most 16384"), "{e}");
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
