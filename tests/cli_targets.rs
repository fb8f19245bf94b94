//! The convergence targets of the default learning law, as tests with stated tolerances, run
//! through the library's experiment runner (the same code `fourbar simulate` runs):
//!
//! - perturbed model (thesis: +0.001 kg·m² on I1): RMS and max |e| fall ≥ 100× within 10
//!   iterations and never grow again over 1000 iterations (each iteration from the 20th on
//!   stays within 5 % of the best so far; no watchdog action);
//! - controller inertia −50 % and +50 %: the same ≥ 100× within 10 iterations, no growth over
//!   200 iterations;
//! - friction, encoder quantisation and measurement noise: RMS falls ≥ 10× and settles (the
//!   last 50 iterations within a factor 2 of each other);
//! - exact model, computed torque alone, continuous timing with RK8: the error stays at
//!   round-off (thesis Fig 5.5: 1e-14), while sampled timing leaves a ZOH error (docs/ilc.md
//!   choice 3).
#![allow(missing_docs)]
#![cfg(test)]

use fourbar::config::{Config, Integrator, LawKind, Timing};
use fourbar::runner::{IterationMetrics, RunOptions, run};

fn metrics(cfg: &Config) -> Vec<IterationMetrics> {
    let r = run(cfg, &RunOptions::default(), &mut ()).unwrap();
    assert_eq!(r.completed_iterations, cfg.simulation.iterations as usize);
    r.metrics
}

fn with_iterations(iterations: u32) -> Config {
    let mut cfg = Config::default();
    cfg.simulation.iterations = iterations;
    cfg
}

/// Ratios of iteration 1 to iteration 10.
fn reduction_at_10(m: &[IterationMetrics]) -> (f64, f64) {
    (
        m[0].rms_rad / m[9].rms_rad,
        m[0].max_abs_rad / m[9].max_abs_rad,
    )
}

/// Largest ratio of an iteration's RMS and max |e| to the best of the earlier ones, from
/// iteration `from` (1-based) on.
fn growth_after(m: &[IterationMetrics], from: usize) -> (f64, f64) {
    let (mut best_rms, mut best_max) = (f64::INFINITY, f64::INFINITY);
    let (mut g_rms, mut g_max) = (0.0_f64, 0.0_f64);
    for (k, x) in m.iter().enumerate() {
        assert!(x.rms_rad.is_finite() && x.max_abs_rad.is_finite());
        if k + 1 >= from {
            g_rms = g_rms.max(x.rms_rad / best_rms);
            g_max = g_max.max(x.max_abs_rad / best_max);
        }
        best_rms = best_rms.min(x.rms_rad);
        best_max = best_max.min(x.max_abs_rad);
    }
    (g_rms, g_max)
}

#[test]
fn default_law_cuts_rms_and_max_100x_within_10_iterations_and_never_grows_over_1000() {
    let cfg = with_iterations(1000);
    assert_eq!(cfg.controller.model_error.link1_inertia_offset_kgm2, 0.001);
    let m = metrics(&cfg);
    // Computed torque alone (iteration 1) with the perturbed model: a visible error.
    assert!(m[0].rms_rad > 1e-3, "{:?}", m[0]);
    let (r, x) = reduction_at_10(&m);
    assert!(
        r >= 100.0 && x >= 100.0,
        "RMS {r}x, max {x}x at iteration 10"
    );
    let (gr, gx) = growth_after(&m, 20);
    assert!(gr <= 1.05 && gx <= 1.05, "growth RMS {gr}, max {gx}");
    assert!(m.iter().all(|x| x.watchdog.is_none()));
    assert!(m.iter().all(|x| x.learning == ilc::LearningState::Learning));
}

fn robust(scale: f64) {
    let mut cfg = with_iterations(200);
    cfg.controller.model_error.link1_inertia_offset_kgm2 = 0.0;
    cfg.controller.model_error.inertia_scale = scale;
    let m = metrics(&cfg);
    let (r, x) = reduction_at_10(&m);
    assert!(
        r >= 100.0 && x >= 100.0,
        "scale {scale}: RMS {r}x, max {x}x at iteration 10"
    );
    let (gr, gx) = growth_after(&m, 20);
    assert!(gr <= 1.05 && gx <= 1.05, "scale {scale}: growth {gr} {gx}");
    assert!(m.iter().all(|x| x.watchdog.is_none()));
}

#[test]
fn default_law_survives_controller_inertia_minus_50_percent() {
    robust(0.5);
}

#[test]
fn default_law_survives_controller_inertia_plus_50_percent() {
    robust(1.5);
}

#[test]
fn default_law_with_friction_quantisation_and_noise_cuts_rms_10x_and_settles() {
    let mut cfg = with_iterations(150);
    let p = &mut cfg.simulation.plant;
    // Friction of a few per cent of the peak torque (0.04 N·m), a 16384-count motor encoder
    // (9.6e-5 rad at the link through the 1:4 pulley), 2e-5 rad of angle noise.
    p.viscous_nms_per_rad = 1e-4;
    p.coulomb_nm = 1e-3;
    p.encoder_counts_per_rev = 16_384;
    p.noise_std_rad = 2e-5;
    p.seed = 7;
    // Noise makes the measured error fluctuate at its floor; that is not growth.
    cfg.ilc.watchdog.floor = 1e-4;
    let m = metrics(&cfg);
    let last = &m[m.len() - 50..];
    let ratio = m[0].rms_rad / last[49].rms_rad;
    assert!(ratio >= 10.0, "RMS only {ratio}x lower");
    let hi = last.iter().map(|x| x.rms_rad).fold(0.0, f64::max);
    let lo = last.iter().map(|x| x.rms_rad).fold(f64::INFINITY, f64::min);
    assert!(hi <= 2.0 * lo, "not settled: RMS between {lo} and {hi}");
    // The measured error the learner sees includes the quantisation and noise.
    assert!(last[49].rms_measured_rad > last[49].rms_rad);
}

fn exact_ct(timing: Timing, integrator: Integrator) -> IterationMetrics {
    let mut cfg = with_iterations(2);
    cfg.ilc.law = LawKind::None;
    cfg.controller.model_error.link1_inertia_offset_kgm2 = 0.0;
    cfg.simulation.timing = timing;
    cfg.simulation.integrator = integrator;
    metrics(&cfg)[1]
}

#[test]
fn exact_model_ct_error_is_round_off_with_continuous_timing_only() {
    // Thesis Fig 5.5 reports 1e-14: the error dynamics start at zero and nothing excites them
    // except the integrator's truncation error.
    let c8 = exact_ct(Timing::Continuous, Integrator::Rk8);
    assert!(c8.max_abs_rad < 1e-12, "{c8:?}");
    // RK4's truncation error at 1 ms is larger but still far below any physical effect.
    let c4 = exact_ct(Timing::Continuous, Integrator::Rk4);
    assert!(c4.max_abs_rad < 1e-7, "{c4:?}");
    // Holding the torque over the 1-ms sample is a model error in itself: ~1e-3 rad.
    let s4 = exact_ct(Timing::Sampled, Integrator::Rk4);
    assert!(s4.max_abs_rad > 1e-5, "{s4:?}");
}

#[test]
fn every_plant_effect_at_once_with_the_delay_known_to_the_learner() {
    let mut cfg = with_iterations(60);
    let p = &mut cfg.simulation.plant;
    p.viscous_nms_per_rad = 1e-4;
    p.coulomb_nm = 1e-3;
    p.rotor_inertia_kgm2 = 1e-5;
    p.encoder_counts_per_rev = 16_384;
    p.noise_std_rad = 2e-5;
    p.one_sample_delay = true;
    p.motor_torque_limit_nm = Some(0.128);
    cfg.controller.measurement_delay_samples = 1;
    cfg.ilc.watchdog.floor = 1e-4;
    let m = metrics(&cfg);
    let ratio = m[0].rms_rad / m[59].rms_rad;
    assert!(ratio >= 10.0, "RMS only {ratio}x lower");
    // Without telling the learner about the delay it learns the lag instead: it compares
    // θd(t) with θ(t − Ts) and converges to a one-sample lag (~θ̇·Ts), far above the floor.
    cfg.controller.measurement_delay_samples = 0;
    let blind = metrics(&cfg);
    assert!(blind[59].rms_rad > 10.0 * m[59].rms_rad);
}
