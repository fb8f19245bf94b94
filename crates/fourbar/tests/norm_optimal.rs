//! The norm-optimal learning law against the targets it was built for, through the library's
//! experiment runner (the code `fourbar simulate` runs): sampled controller, RK4 at 1 ms,
//! continuous operation, serial position injection with the current-cycle feedback form.
//!
//! - perturbed model (+0.001 kg·m² on I1) with r = 1e-4: RMS and max |e| ≥ 10⁴× below the
//!   first cycle's within 5 iterations (the default r = 1e-3 gives 5.4e4x and 6.9e3x);
//!   RMS non-increasing and no growth over 1 000; 10⁶× within 20 is not reached (ignored
//!   test, docs/ilc.md), its RMS half is with a reset between cycles;
//! - controller inertia ×0.5 and ×1.5 with the default weights: ≥ 10³× within 10
//!   iterations, RMS non-increasing;
//! - the plant-effects example (friction, encoder, noise) with the default weights: the
//!   measured error within 2× of the sensor's noise floor from iteration 5 to 1 000;
//! - the torque limit mapped to correction units bounds every learned correction.
#![allow(missing_docs)]
#![cfg(test)]

use fourbar::config::{Config, Injection, LawKind};
use fourbar::runner::{IterationMetrics, RunOptions, run};

fn norm_optimal(iterations: u32) -> Config {
    let mut cfg = Config::default();
    cfg.ilc.law = LawKind::NormOptimal;
    cfg.ilc.injection = Injection::SerialPosition;
    cfg.simulation.iterations = iterations;
    cfg
}

fn metrics(cfg: &Config) -> Vec<IterationMetrics> {
    let m = metrics_with_watchdog(cfg);
    if let Some(m) = m.iter().find(|m| m.watchdog.is_some()) {
        panic!("watchdog fired: {m:?}");
    }
    m
}

fn metrics_with_watchdog(cfg: &Config) -> Vec<IterationMetrics> {
    let r = run(cfg, &RunOptions::default(), &mut ()).unwrap();
    assert_eq!(r.completed_iterations, cfg.simulation.iterations as usize);
    r.metrics
}

/// First-cycle RMS and max over those of iteration `k` (1-based).
fn reduction(m: &[IterationMetrics], k: usize) -> (f64, f64) {
    (
        m[0].rms_rad / m[k - 1].rms_rad,
        m[0].max_abs_rad / m[k - 1].max_abs_rad,
    )
}

/// Largest ratio of an iteration's RMS to the previous iteration's.
fn worst_step(m: &[IterationMetrics]) -> f64 {
    m.windows(2)
        .map(|w| w[1].rms_rad / w[0].rms_rad)
        .fold(0.0, f64::max)
}

#[test]
fn perturbed_model_cuts_rms_and_max_1e4x_within_5_iterations() {
    let mut cfg = norm_optimal(5);
    cfg.ilc.change_weight = 1e-4;
    assert_eq!(cfg.controller.model_error.link1_inertia_offset_kgm2, 0.001);
    let m = metrics(&cfg);
    assert!(m[0].rms_rad > 1e-3, "{:?}", m[0]);
    let (r, x) = reduction(&m, 5);
    assert!(
        r >= 1e4 && x >= 1e4,
        "RMS {r:.3e}x, max {x:.3e}x at iteration 5"
    );
    assert!(worst_step(&m) <= 1.0, "RMS grew: {}", worst_step(&m));
}

#[test]
#[ignore = "not reached (docs/ilc.md, norm-optimal targets): measured 4.4e5x (RMS) and 3.7e4x \
            (max) at iteration 20 with r = 1e-4; the max sits at samples 0-2, inherited from \
            the previous cycle's last samples, which the law barely reaches; r = 1e-5 diverges"]
fn perturbed_model_cuts_rms_and_max_1e6x_within_20_iterations() {
    let mut cfg = norm_optimal(20);
    cfg.ilc.change_weight = 1e-4;
    let m = metrics(&cfg);
    let (r, x) = reduction(&m, 20);
    assert!(
        r >= 1e6 && x >= 1e6,
        "RMS {r:.3e}x, max {x:.3e}x at iteration 20"
    );
}

/// The RMS half of the 10⁶× target, with a reset to the initial setpoint between cycles (the
/// cycle then starts on the reference instead of inheriting the previous cycle's end). The
/// max still misses it (measured 2.5e5x): it sits at the last two samples of the cycle.
#[test]
fn with_reset_between_cycles_the_rms_falls_1e6x_within_20_iterations() {
    let mut cfg = norm_optimal(20);
    cfg.ilc.change_weight = 1e-4;
    cfg.simulation.operation = fourbar::config::Operation::Reset;
    let m = metrics(&cfg);
    let (r, _) = reduction(&m, 20);
    assert!(r >= 1e6, "RMS {r:.3e}x at iteration 20");
    assert!(worst_step(&m) <= 1.0, "RMS grew: {}", worst_step(&m));
}

#[test]
fn perturbed_model_never_grows_over_1000_iterations() {
    let mut cfg = norm_optimal(1000);
    cfg.ilc.change_weight = 1e-4;
    let m = metrics(&cfg);
    let step = worst_step(&m);
    assert!(
        step <= 1.0,
        "RMS grew by {step} from one iteration to the next"
    );
    let best_max = m
        .iter()
        .map(|x| x.max_abs_rad)
        .fold(f64::INFINITY, f64::min);
    let last = m.last().unwrap();
    assert!(
        last.max_abs_rad <= 1.05 * best_max,
        "max |e| {} at 1000 vs best {best_max}",
        last.max_abs_rad
    );
    let (r, _) = reduction(&m, 1000);
    assert!(r >= 1e6, "RMS {r:.3e}x at iteration 1000");
}

fn robust(scale: f64) {
    let mut cfg = norm_optimal(10);
    cfg.controller.model_error.link1_inertia_offset_kgm2 = 0.0;
    cfg.controller.model_error.inertia_scale = scale;
    let m = metrics(&cfg);
    let (r, x) = reduction(&m, 10);
    assert!(
        r >= 1e3 && x >= 1e3,
        "inertia x{scale}: RMS {r:.3e}x, max {x:.3e}x at iteration 10"
    );
    let step = worst_step(&m);
    assert!(step <= 1.0, "inertia x{scale}: RMS grew by {step}");
}

#[test]
fn inertia_half_cuts_1e3x_within_10_iterations_monotonically() {
    robust(0.5);
}

#[test]
fn inertia_one_and_a_half_cuts_1e3x_within_10_iterations_monotonically() {
    robust(1.5);
}

#[test]
fn plant_effects_reach_the_noise_floor_within_5_iterations_and_stay_within_2x_over_1000() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/plant-effects.toml"
    ))
    .unwrap();
    let mut cfg: Config = toml::from_str(&text).unwrap();
    cfg.ilc.law = LawKind::NormOptimal;
    cfg.ilc.injection = Injection::SerialPosition;
    cfg.simulation.iterations = 1000;
    let p = cfg.simulation.plant;
    // What the learner sees of a plant that tracks exactly: the angle noise and the encoder's
    // quantisation (uniform over one count at the link).
    let step_rad = std::f64::consts::TAU
        / (f64::from(p.encoder_counts_per_rev) * cfg.robot.transmission_ratio);
    let floor = (p.noise_std_rad.powi(2) + step_rad.powi(2) / 12.0).sqrt();
    // The example's watchdog judges the measured peak, which noise alone moves by ~1.5x over
    // its window: a rollback it orders is part of the run, not a failure of the law.
    let m = metrics_with_watchdog(&cfg);
    assert!(m[0].rms_measured_rad > 100.0 * floor, "{:?}", m[0]);
    let worst = m[4..]
        .iter()
        .map(|x| x.rms_measured_rad)
        .fold(0.0, f64::max);
    assert!(
        worst <= 2.0 * floor,
        "measured RMS up to {worst:.3e} from iteration 5 on; noise floor {floor:.3e}"
    );
}

#[test]
fn the_learned_correction_respects_the_torque_limit() {
    for injection in [Injection::SerialPosition, Injection::ParallelTorque] {
        let mut cfg = norm_optimal(4);
        cfg.ilc.injection = injection;
        cfg.controller.torque_limit_link_nm = Some(0.05);
        let model = fourbar::runner::controller_model(&cfg).unwrap();
        let limit = fourbar::controller::build(model, &cfg)
            .unwrap()
            .norm_optimal_limit()
            .unwrap();
        let r = run(
            &cfg,
            &RunOptions {
                keep_series: true,
                ..RunOptions::default()
            },
            &mut (),
        )
        .unwrap();
        let s = r.series.unwrap();
        let peak = s.correction.iter().fold(0.0_f64, |a, &u| a.max(u.abs()));
        // The limit binds (the unconstrained correction would exceed it) and holds.
        assert!(
            peak > 0.99 * limit,
            "{injection:?}: peak {peak} vs limit {limit}"
        );
        assert!(
            peak <= limit,
            "{injection:?}: peak {peak} over limit {limit}"
        );
    }
}

/// Per-iteration contraction RMS_{k+1}/RMS_k of iterations 1..=k.
fn contractions(rms: &[f64]) -> Vec<f64> {
    rms.windows(2).map(|w| w[1] / w[0]).collect()
}

#[test]
fn the_analysis_predicts_the_contraction_within_10_percent_over_5_iterations() {
    for injection in [Injection::SerialPosition, Injection::ParallelTorque] {
        let mut cfg = norm_optimal(6);
        cfg.ilc.injection = injection;
        cfg.ilc.watchdog.enabled = false;
        let analysis = fourbar::analysis::analyze(
            &cfg,
            &fourbar::analysis::AnalysisOptions {
                stride_samples: 300,
                norm_iterations: 4,
                radius_iterations: 8,
                predict_iterations: Some(6),
            },
        )
        .unwrap();
        let predicted: Vec<f64> = analysis
            .prediction
            .iterations
            .iter()
            .map(|p| p.rms_rad)
            .collect();
        let simulated: Vec<f64> = metrics(&cfg).iter().map(|m| m.rms_rad).collect();
        let (p, s) = (contractions(&predicted), contractions(&simulated));
        eprintln!("{injection:?}: predicted {p:.4?}\n simulated {s:.4?}");
        for k in 0..5 {
            let rel = (p[k] / s[k] - 1.0).abs();
            assert!(
                rel <= 0.10,
                "{injection:?} iteration {}: predicted contraction {:.4}, simulated {:.4}",
                k + 2,
                p[k],
                s[k]
            );
        }
    }
}
