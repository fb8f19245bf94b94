//! Timing of the learner's two paths and of one norm-optimal update at the thesis's cycle
//! (3 s at 1 kHz, N = 3000).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use core::f64::consts::PI;
use criterion::{Criterion, criterion_group, criterion_main};
use ilc::{IlcConfig, LawConfig, Learner, LtvSample, NormOptimal, NormOptimalConfig, QFilter};
use std::hint::black_box;

const N: usize = 3000;

fn learner(q: QFilter) -> Box<Learner<N>> {
    let mut l = Box::new(Learner::<N>::empty());
    let cfg = IlcConfig {
        q_filter: q,
        ..IlcConfig::with_law(LawConfig::p_type(0.5).with_lead(20))
    };
    l.configure(cfg, N).unwrap();
    for i in 0..N {
        l.record(i, (i as f64 * 0.01).sin() * 1e-3, 0.0).unwrap();
    }
    l
}

fn benches(c: &mut Criterion) {
    let mut l = learner(QFilter::None);
    let mut i = 0usize;
    c.bench_function(
        "one ILC sample: correction(i) read + record(i, e, ė)",
        |b| {
            b.iter(|| {
                i = (i + 1) % N;
                let u = l.correction(black_box(i));
                l.record(i, black_box(1e-4) - u * 1e-9, 0.0).unwrap();
                u
            })
        },
    );
    for (name, q) in [
        ("end_cycle N=3000, P-type + lead, no Q", QFilter::None),
        (
            "end_cycle N=3000, P-type + lead, Butterworth order 4 at 20 Hz (periodic)",
            QFilter::Butterworth {
                cutoff_hz: 20.0,
                order: 4,
            },
        ),
        (
            "end_cycle N=3000, P-type + lead, Gaussian at 20 Hz (69 taps)",
            QFilter::Gaussian { cutoff_hz: 20.0 },
        ),
    ] {
        let mut l = learner(q);
        c.bench_function(name, |b| {
            // The error buffer is left as is, so every call learns from the same cycle.
            b.iter(|| l.end_cycle().unwrap())
        });
    }
}

/// A computed-torque-like closed loop (θ, θ̇, ∫e; PID at 10 Hz, ζ = 0.7, Euler at 1 ms) whose
/// inertia ratio varies ±30 % along the cycle: one stored sample per time step.
fn ltv_loop() -> Vec<LtvSample<3>> {
    let (ts, wn) = (1e-3, 2.0 * PI * 10.0);
    let (kp, kd, ki) = (wn * wn, 1.4 * wn, 0.1 * wn * wn * wn);
    (0..N)
        .map(|t| {
            let gamma = 1.0 + 0.3 * (2.0 * PI * t as f64 / N as f64).sin();
            LtvSample {
                a: [
                    [1.0, ts, 0.0],
                    [-ts * gamma * kp, 1.0 - ts * gamma * kd, ts * gamma * ki],
                    [-ts, 0.0, 1.0],
                ],
                b: [0.0, ts * gamma * kp, ts],
                c: [1.0, 0.0, 0.0],
                d: 0.0,
            }
        })
        .collect()
}

fn norm_optimal_benches(c: &mut Criterion) {
    let mut slot = Box::<NormOptimal<N, 3>>::new_uninit();
    NormOptimal::init_in_place(&mut slot);
    // SAFETY: init_in_place initialised every field.
    let mut learner: Box<NormOptimal<N, 3>> = unsafe { slot.assume_init() };
    let model = ltv_loop();
    let error: Vec<f64> = (0..N).map(|i| (i as f64 * 0.01).sin() * 1e-3).collect();
    for (name, config) in [
        (
            "norm-optimal update N=3000, n=3: backward Riccati/costate + forward pass, stored LTV model",
            NormOptimalConfig::DEFAULT,
        ),
        (
            "norm-optimal update N=3000, n=3, stored LTV model, projected onto ±1e-4",
            NormOptimalConfig {
                correction_limit: Some(1e-4),
                ..NormOptimalConfig::DEFAULT
            },
        ),
    ] {
        learner.configure(config, N).unwrap();
        let mut correction = vec![0.0; N];
        c.bench_function(name, |b| {
            // The same measured error every call; the correction keeps learning from it,
            // which does not change the work done.
            b.iter(|| {
                learner
                    .update(model.as_slice(), black_box(&error), &mut correction, None)
                    .unwrap()
            })
        });
    }
}

criterion_group!(ilc_benches, benches, norm_optimal_benches);
criterion_main!(ilc_benches);
