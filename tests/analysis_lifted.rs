//! The lifted operators of `fourbar::analysis` against independent formulations: adjoints by
//! the inner-product identity, the law operator against the `ilc` learner itself, and the
//! linearised loop against finite differences of the nonlinear runner.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use fourbar::analysis::lifted::{LawOperator, LearningMap, LiftedPlant};
use fourbar::analysis::linear::{DIM, LinearCycle};
use fourbar::config::{Config, Derivative, Edge, Injection, LawKind, QFilter};
use fourbar::controller::Learner;

/// A short cycle keeps the debug-build tests fast: 0.2-s dwells, 0.3-s moves (1.2 s, 1200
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
