//! The hidden plant and the sample sink shared by the identification tests.

use fourbar::config::Config;
use fourbar::fourbar_core::RobotParams;
use fourbar::log::SampleRecord as LogSample;
use fourbar::runner::{RunSink, SampleRecord};

/// Collects every sample as the log records it.
#[derive(Default)]
pub struct Samples(pub Vec<LogSample>);

impl RunSink for Samples {
    fn wants_samples(&self) -> bool {
        true
    }
    fn on_sample(&mut self, r: &SampleRecord) {
        self.0.push(LogSample {
            t_s: r.t_s,
            iteration: u32::try_from(r.iteration).unwrap(),
            sample: u32::try_from(r.step.sample_index).unwrap(),
            measured_rad: r.measured_theta_rad,
            measured_vel_rad_s: r.measured_theta_d_rad_s,
            tau_link_nm: r.applied_tau_link_nm,
            ..LogSample::default()
        });
    }
}

/// The hidden plant: masses ±10 %, coupler inertia −20 %, a rotor, viscous and Coulomb
/// friction.
pub fn hidden() -> RobotParams {
    let t = RobotParams::THESIS;
    RobotParams {
        m1_kg: t.m1_kg * 1.1,
        m2_kg: t.m2_kg * 0.9,
        m3_kg: t.m3_kg * 1.1,
        i2_kgm2: t.i2_kgm2 * 0.8,
        rotor_inertia_kgm2: 2e-6,
        viscous_nms_per_rad: 0.004,
        coulomb_nm: 0.008,
        ..t
    }
}

/// The controller knows Table 2.1 exactly (no model error of its own); the plant is hidden.
pub fn hidden_plant_config() -> Config {
    let mut cfg = Config::default();
    cfg.controller.model_error.link1_inertia_offset_kgm2 = 0.0;
    cfg.simulation.plant.robot = Some(hidden());
    cfg
}
