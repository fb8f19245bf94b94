//! Identification end to end through the real runner: a plant whose parameters the
//! controller does not know (masses ±10 %, coupler inertia −20 %, a rotor, viscous and Coulomb
//! friction) runs the exciting trajectory; the base parameters identified from its samples are
//! compared with the plant's own, and the identified model closes the loop.
#![allow(missing_docs)]
#![cfg(test)]

use fourbar::config::Config;
use fourbar::fourbar_core::regressor::standard_parameters;
use fourbar::fourbar_core::trajectory::CycleShape;
use fourbar::identify::{self, Identification, Options, exciting, structural_base};
use fourbar::log::SampleRecord as LogSample;
use fourbar::runner::{self, RunOptions};

#[path = "common/identify.rs"]
mod identify_common;
use identify_common::{Samples, hidden_plant_config};

/// The controller knows Table 2.1 exactly (no model error of its own); the plant is hidden.
fn base_config() -> Config {
    let mut cfg = hidden_plant_config();
    cfg.simulation.iterations = 3;
    cfg
}

fn exciting_config() -> Config {
    let mut cfg = base_config();
    let tr = cfg.trajectory;
    let limits = exciting::Limits {
        period_s: tr.period_s(),
        theta0_rad: tr.theta0_rad,
        theta_min_rad: tr.theta0_rad - core::f64::consts::FRAC_PI_2,
        theta_max_rad: tr.theta0_rad + core::f64::consts::FRAC_PI_2,
        torque_limit_link_nm: 0.512,
    };
    let ex = exciting::optimise(&cfg.robot, &limits, 1).unwrap();
    cfg.trajectory.shape = CycleShape::Exciting;
    cfg.trajectory.exciting = ex.series;
    cfg
}

fn run(cfg: &Config) -> (Vec<LogSample>, f64) {
    let mut sink = Samples::default();
    let result = runner::run(cfg, &RunOptions::default(), &mut sink).unwrap();
    (sink.0, result.first.unwrap().rms_rad)
}

/// The plant's base parameters, with the Coulomb smoothing the plant runs with.
fn true_base(cfg: &Config, id: &Identification) -> Vec<f64> {
    let plant = runner::plant_params(cfg);
    id.base.of_standard(&standard_parameters(&plant))
}

#[test]
fn noise_free_every_base_parameter_within_half_a_percent() {
    let cfg = exciting_config();
    let (samples, _) = run(&cfg);
    let id = identify::identify(&samples, &cfg, &Options::default()).unwrap();
    let truth = true_base(&cfg, &id);
    assert_eq!(
        id.estimate.len(),
        structural_base(&cfg.robot).unwrap().len()
    );
    for (j, truth) in truth.iter().enumerate() {
        let rel = (id.estimate[j] - truth).abs() / truth.abs();
        eprintln!(
            "{}: {:.6e} vs {:.6e} ({:.3e} rel, σ {:.2e})",
            id.names[j], id.estimate[j], truth, rel, id.std_dev[j]
        );
        assert!(rel < 0.005, "{}: {rel:.2e} relative error", id.names[j]);
    }
}

#[test]
fn with_noise_and_quantisation_within_three_sigma_and_five_percent() {
    let mut cfg = exciting_config();
    cfg.simulation.plant.encoder_counts_per_rev = 4096;
    cfg.simulation.plant.noise_std_rad = 2e-4;
    cfg.simulation.plant.noise_std_rad_s = 0.01;
    cfg.simulation.iterations = 5;
    let (samples, _) = run(&cfg);
    let id = identify::identify(&samples, &cfg, &Options::default()).unwrap();
    let truth = true_base(&cfg, &id);
    for (j, &truth) in truth.iter().enumerate() {
        let err = id.estimate[j] - truth;
        eprintln!(
            "{}: {:.6e} vs {:.6e} ({:.3e} rel, {:.2} σ)",
            id.names[j],
            id.estimate[j],
            truth,
            err / truth,
            err / id.std_dev[j]
        );
        assert!(
            err.abs() <= 3.0 * id.std_dev[j],
            "{}: {:.2} σ",
            id.names[j],
            err / id.std_dev[j]
        );
        assert!(
            err.abs() <= 0.05 * truth.abs(),
            "{}: {:.2e} relative",
            id.names[j],
            err / truth
        );
    }
}

#[test]
fn the_identified_model_cuts_the_first_cycle_error_tenfold() {
    // Identify on the exciting trajectory, then run the thesis cycle with Table 2.1 and with
    // the identified robot as the controller's model, on the same hidden plant.
    let cfg = exciting_config();
    let (samples, _) = run(&cfg);
    let id = identify::identify(&samples, &cfg, &Options::default()).unwrap();
    let mut thesis = base_config();
    thesis.simulation.iterations = 1;
    let (_, rms_table) = run(&thesis);
    let mut identified = thesis.clone();
    identified.robot = id.robot;
    let (_, rms_identified) = run(&identified);
    // For reference, the floor of the sampled loop: the plant's own parameters as the model.
    let mut exact = thesis.clone();
    exact.robot = runner::plant_params(&thesis);
    let (_, rms_exact) = run(&exact);
    eprintln!(
        "first-cycle RMS: Table 2.1 {rms_table:.3e} rad, identified {rms_identified:.3e} rad, \
         plant's own parameters {rms_exact:.3e} rad"
    );
    assert!(
        rms_identified * 10.0 <= rms_table,
        "{rms_identified:e} vs {rms_table:e}"
    );
}

#[test]
fn a_motion_at_rest_excites_nothing() {
    let mut cfg = base_config();
    cfg.trajectory.shape = CycleShape::Exciting; // all coefficients zero: rest at θ0
    let (samples, _) = run(&cfg);
    let e = identify::identify(&samples, &cfg, &Options::default()).unwrap_err();
    assert!(e.to_string().contains("does not excite"), "{e}");
}

#[test]
fn too_few_samples_are_refused() {
    let cfg = exciting_config();
    let (samples, _) = run(&cfg);
    let e = identify::identify(&samples[..500], &cfg, &Options::default()).unwrap_err();
    assert!(e.to_string().contains("too few samples"), "{e}");
    let e = identify::identify(&[], &cfg, &Options::default()).unwrap_err();
    assert!(e.to_string().contains("no per-sample records"), "{e}");
}

#[test]
fn a_run_on_a_mechanism_file_is_refused() {
    let cfg = exciting_config();
    let (samples, _) = run(&cfg);
    let mut on_file = cfg.clone();
    on_file.model.file = Some("fourbar.urdf".into());
    let e = identify::identify(&samples, &on_file, &Options::default()).unwrap_err();
    assert!(e.to_string().contains("mechanism file"), "{e}");
}
