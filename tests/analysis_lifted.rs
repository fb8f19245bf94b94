//! The lifted operators of `fourbar::analysis` against independent formulations: adjoints by
//! the inner-product identity, the law operator against the `ilc` learner itself, and the
//! linearised loop against finite differences of the nonlinear runner.
#![allow(clippy::needless_range_loop, missing_docs)]
#![cfg(test)]

use fourbar::analysis::lifted::{LawOperator, LearningMap, LiftedPlant};
use fourbar::analysis::linear::{DIM, LinearCycle, S_PREV_OUTPUT};
use fourbar::config::{Config, Derivative, Edge, Injection, LawKind, QFilter};
use fourbar::controller::Learner;

/// A short cycle keeps the debug-build tests fast: 0.2-s dwells, 0.3-s moves (1.4 s, 1400
/// samples), the thesis robot and controller otherwise.
fn short_cycle() -> Config {
    let mut cfg = Config::default();
    cfg.trajectory.dwell_s = 0.2;
    cfg.trajectory.move_s = 0.3;
    cfg
}

fn pseudo_random(n: usize, seed: f64) -> Vec<f64> {
    (0..n)
        .map(|i| ((i as f64 + 1.0) * seed).sin() * 1e-3)
        .collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[test]
fn plant_adjoint_satisfies_inner_product_identity() {
    for injection in [
        Injection::SerialPosition,
        Injection::SerialFull,
        Injection::ParallelTorque,
    ] {
        for delay in [false, true] {
            let mut cfg = short_cycle();
            cfg.ilc.injection = injection;
            cfg.ilc.kc = 0.1;
            cfg.simulation.plant.one_sample_delay = delay;
            let lin = LinearCycle::new(&cfg).unwrap();
            let n = lin.samples;
            let a = pseudo_random(n, 0.731);
            let (wp, wv) = (pseudo_random(n, 1.37), pseudo_random(n, 2.11));
            let (mut yp, mut yv) = (vec![0.0; n], vec![0.0; n]);
            lin.simulate(&a, [0.0; DIM], &mut yp, &mut yv);
            let mut g = vec![0.0; n];
            lin.adjoint(&wp, &wv, &mut g);
            let lhs = dot(&yp, &wp) + dot(&yv, &wv);
            let rhs = dot(&a, &g);
            assert!(
                (lhs - rhs).abs() <= 1e-9 * lhs.abs().max(rhs.abs()),
                "{injection:?} delay {delay}: {lhs} vs {rhs}"
            );
        }
    }
}

fn law_config(derivative: Derivative, edge: Edge, lead: u32, q: QFilter) -> Config {
    let mut cfg = short_cycle();
    cfg.ilc.law = LawKind::Pid;
    cfg.ilc.kp = 0.3;
    cfg.ilc.kd = 0.02;
    cfg.ilc.ki = 0.5;
    cfg.ilc.derivative = derivative;
    cfg.ilc.edge = edge;
    cfg.ilc.lead_samples = lead;
    cfg.ilc.q_filter = q;
    cfg
}

#[test]
fn law_operator_matches_the_learner_and_its_transpose() {
    let n = 400;
    for derivative in [
        Derivative::BackwardDifference,
        Derivative::CentralDifference,
        Derivative::PerSampleDifference,
        Derivative::MeasuredVelocityError,
    ] {
        for edge in [Edge::Periodic, Edge::Hold] {
            for lead in [0, 3] {
                let cfg = law_config(derivative, edge, lead, QFilter::None);
                let mut ic = cfg.ilc.to_ilc(0.001);
                ic.watchdog.enabled = false;
                let op = LawOperator::new(&ic, n).unwrap();
                let (e, ed) = (pseudo_random(n, 0.9), pseudo_random(n, 0.3));
                let mut out = vec![0.0; n];
                op.apply(&e, &ed, &mut out);
                // The learner from a zero correction: u_1 = L e.
                let mut learner = Box::new(Learner::empty());
                learner.configure(ic, n).unwrap();
                for i in 0..n {
                    learner.record(i, e[i], ed[i]).unwrap();
                }
                learner.end_cycle().unwrap();
                for (i, (a, b)) in out.iter().zip(learner.corrections()).enumerate() {
                    assert!(
                        (a - b).abs() <= 1e-12 * b.abs().max(1e-3),
                        "{derivative:?} {edge:?} lead {lead} sample {i}: {a} vs {b}"
                    );
                }
                let g = pseudo_random(n, 1.7);
                let (mut ge, mut gv) = (vec![0.0; n], vec![0.0; n]);
                op.transpose(&g, &mut ge, &mut gv);
                let lhs = dot(&out, &g);
                let rhs = dot(&e, &ge) + dot(&ed, &gv);
                assert!(
                    (lhs - rhs).abs() <= 1e-10 * lhs.abs().max(rhs.abs()),
                    "{derivative:?} {edge:?} lead {lead}: {lhs} vs {rhs}"
                );
            }
        }
    }
}

#[test]
fn learning_map_transpose_with_periodic_q() {
    let mut cfg = law_config(
        Derivative::BackwardDifference,
        Edge::Periodic,
        2,
        QFilter::Butterworth {
            cutoff_hz: 30.0,
            order: 4,
        },
    );
    cfg.ilc.injection = Injection::SerialFull;
    let lin = LinearCycle::new(&cfg).unwrap();
    let n = lin.samples;
    let op = LawOperator::new(&cfg.ilc.to_ilc(0.001), n).unwrap();
    for periodic in [false, true] {
        let map = LearningMap {
            plant: LiftedPlant {
                model: &lin,
                periodic,
            },
            law: &op,
        };
        let (a, g) = (pseudo_random(n, 0.41), pseudo_random(n, 2.9));
        let (mut aa, mut atg) = (vec![0.0; n], vec![0.0; n]);
        map.apply(&a, &mut aa);
        map.transpose(&g, &mut atg);
        let (lhs, rhs) = (dot(&aa, &g), dot(&a, &atg));
        assert!(
            (lhs - rhs).abs() <= 1e-8 * lhs.abs().max(rhs.abs()),
            "periodic {periodic}: {lhs} vs {rhs}"
        );
    }
}

/// The nominal cycle of the linearisation and the runner's first iteration are the same
/// simulation: they must agree to round-off.
fn runner_series(cfg: &Config, iterations: u32) -> fourbar::runner::Series {
    let mut c = cfg.clone();
    c.simulation.iterations = iterations;
    c.ilc.watchdog.enabled = false;
    c.log.enabled = false;
    let r = fourbar::runner::run(
        &c,
        &fourbar::runner::RunOptions {
            keep_series: true,
            ..Default::default()
        },
        &mut (),
    )
    .unwrap();
    r.series.unwrap()
}

/// Finite differences of the nonlinear runner: iteration 2 minus iteration 1 of a small-gain
/// P-type law (every cycle from rest, so both start from the same state) is the response to
/// the correction the learner formed, `a₂ = kp·e₁`; the lifted model must predict it.
fn relative_residual(name: &str, mut cfg: Config, kp: f64) -> f64 {
    cfg.ilc.law = LawKind::P;
    cfg.ilc.kp = kp;
    cfg.ilc.q_filter = QFilter::None;
    cfg.simulation.operation = fourbar::config::Operation::Reset;
    let s = runner_series(&cfg, 2);
    let lin = LinearCycle::new(&cfg).unwrap();
    let n = lin.samples;
    assert_eq!(s.samples, n);
    // The nominal is the runner's first iteration.
    for i in 0..n {
        let (a, b) = (lin.nominal.theta_rad[i], s.theta_rad[i]);
        assert!(
            (a - b).abs() <= 1e-9,
            "{name}: nominal θ at {i}: {a} vs {b}"
        );
    }
    // The correction of iteration 2 from the runner's recorded error of iteration 1.
    let recorded: Vec<f64> = (0..n)
        .map(|i| {
            let measured = if lin.delay {
                if i == 0 {
                    s.theta_rad[0]
                } else {
                    s.theta_rad[i - 1]
                }
            } else {
                s.theta_rad[i]
            };
            s.desired_rad[i] - measured
        })
        .collect();
    let op = LawOperator::new(&cfg.ilc.to_ilc(lin.ts_s), n).unwrap();
    let mut a2 = vec![0.0; n];
    op.apply(&recorded, &vec![0.0; n], &mut a2);
    let (mut yp, mut yv) = (vec![0.0; n], vec![0.0; n]);
    // A reset restarts plant and integral, not the learner: its current-cycle term starts
    // iteration 2 from iteration 1's last recorded error.
    let mut x0 = [0.0; DIM];
    x0[S_PREV_OUTPUT] = -recorded[n - 1];
    lin.simulate(&a2, x0, &mut yp, &mut yv);
    // Runner: δθ of iteration 2 against iteration 1, at the recorded output.
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..n {
        let j = if lin.delay { i.saturating_sub(1) } else { i };
        let d = if lin.delay && i == 0 {
            0.0
        } else {
            s.theta_rad[n + j] - s.theta_rad[j]
        };
        num += (d - yp[i]).powi(2);
        den += d * d;
    }
    assert!(den > 0.0, "{name}: the correction moved nothing");
    (num / den).sqrt()
}

/// The residual must be small and second order: a tenth of the gain gives about a tenth of
/// the relative residual (a first-order modelling error would not shrink).
fn check_against_runner(name: &str, cfg: Config, kp: f64, tol: f64) {
    let r1 = relative_residual(name, cfg.clone(), kp);
    let r2 = relative_residual(name, cfg, 0.1 * kp);
    eprintln!("{name}: relative residual {r1:.3e} at kp {kp}, {r2:.3e} at kp/10");
    assert!(
        r1 < tol,
        "{name}: ‖Δθ_runner − P a₂‖/‖Δθ_runner‖ = {r1:.3e} at kp {kp}"
    );
    assert!(
        r2 < 0.2 * r1,
        "{name}: residual {r2:.3e} at kp/10 vs {r1:.3e}: not second order"
    );
}

#[test]
fn lifted_plant_matches_finite_differences_of_the_runner() {
    let base = short_cycle();
    // kp = 0.01 keeps a₂ ≈ 3e-4 rad; measured residuals 1.3e-4 to 2.4e-3 (parallel, a larger
    // correction), each ten times smaller at kp/10.
    check_against_runner("sampled rk4 serial position", base.clone(), 0.01, 2e-3);
    let mut c = base.clone();
    c.ilc.injection = Injection::SerialFull;
    check_against_runner("sampled serial full", c, 0.01, 2e-3);
    let mut c = base.clone();
    c.ilc.injection = Injection::ParallelTorque;
    // N·m per rad: about M̄·Kp·0.01.
    check_against_runner("sampled parallel torque", c, 0.2, 5e-3);
    let mut c = base.clone();
    c.simulation.timing = fourbar::config::Timing::Continuous;
    c.simulation.integrator = fourbar_core::Integrator::Rk8;
    check_against_runner("continuous rk8 serial position", c, 0.01, 2e-3);
    let mut c = base.clone();
    c.simulation.plant.one_sample_delay = true;
    c.simulation.substeps = 2;
    check_against_runner("sampled, one-sample delay, 2 substeps", c, 0.01, 2e-3);
    let mut c = base;
    c.ilc.kc = 0.2;
    check_against_runner("sampled with a current-cycle term", c, 0.01, 2e-3);
}
