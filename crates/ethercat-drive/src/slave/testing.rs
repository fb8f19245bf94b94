//! Small plants for tests and examples that need no four-bar model.

use super::PlantModel;
use fourbar_core::ModelError;

/// A rigid inertia on the link side with exact integration: J·θ̈ = τ. With constant torque
/// over a step, θ and θ̇ follow closed-form expressions, so tests can check the drive's
/// unit chain against hand-derived numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertiaPlant {
    /// Link-side inertia, kg·m².
    pub inertia_kgm2: f64,
    /// Motor turns per link turn.
    pub ratio: f64,
    /// Link angle, rad.
    pub theta1_rad: f64,
    /// Link velocity, rad/s.
    pub theta1d_rad_s: f64,
}

impl InertiaPlant {
    /// At rest at θ₁ = 0.
    pub fn new(inertia_kgm2: f64, ratio: f64) -> Self {
        Self {
            inertia_kgm2,
            ratio,
            theta1_rad: 0.0,
            theta1d_rad_s: 0.0,
        }
    }
}

impl PlantModel for InertiaPlant {
    fn step(&mut self, tau_link_nm: f64, dt_s: f64) -> Result<(), ModelError> {
        let acc = tau_link_nm / self.inertia_kgm2;
        if !acc.is_finite() {
            return Err(ModelError::NonFinite);
        }
        self.theta1_rad += self.theta1d_rad_s * dt_s + 0.5 * acc * dt_s * dt_s;
        self.theta1d_rad_s += acc * dt_s;
        Ok(())
    }
    fn theta1_rad(&self) -> f64 {
        self.theta1_rad
    }
    fn theta1d_rad_s(&self) -> f64 {
        self.theta1d_rad_s
    }
    fn transmission_ratio(&self) -> f64 {
        self.ratio
    }
}
