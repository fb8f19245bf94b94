//! One ILC update between cycles (`Learner::end_cycle`: metrics, watchdog, `u ← Q(u + L e)`,
//! and the correction's rate and acceleration for serial-full injection) on the thesis's
//! 3000-sample cycle, for each learning law and Q filter.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::f64::consts::TAU;

use criterion::{Criterion, criterion_group, criterion_main};
use fourbar::ilc::{Derivative, IlcConfig, Injection, LawConfig, Learner, LearningState, QFilter};

const N: usize = 3000;

/// A learner for `law` and `q` with one recorded cycle of a smooth error (a few mrad, the
/// size computed torque with the thesis's model error leaves).
fn learner(law: LawConfig, q: QFilter) -> Box<Learner<N>> {
    let mut l = Box::new(Learner::<N>::empty());
    let cfg = IlcConfig {
        q_filter: q,
        // The runner's default injection: the correction's rate and acceleration are formed
        // too, so this is the whole between-cycle work of `fourbar simulate`.
        injection: Injection::SerialFull,
        ..IlcConfig::with_law(law)
    };
    l.configure(cfg, N).unwrap();
    for i in 0..N {
        let w = TAU * 3.0 * i as f64 / N as f64;
        l.record(i, 2e-3 * w.sin(), 2e-3 * TAU * w.cos()).unwrap();
    }
    l
}

fn updates(c: &mut Criterion) {
    let laws = [
        ("P kp=0.5", LawConfig::p_type(0.5)),
        (
            "PD kp=kd=0.2 backward difference",
            LawConfig::pd_type(0.2, 0.2, Derivative::BackwardDifference),
        ),
        (
            "PID kp=0.5 ki=1 kd=0.01",
            LawConfig::pid_type(0.5, 1.0, 0.01, Derivative::BackwardDifference),
        ),
        (
            "P kp=0.5 + lead 20 + current kc=0.1",
            LawConfig::p_type(0.5).with_lead(20).with_current(0.1),
        ),
    ];
    let filters = [
        ("no Q", QFilter::None),
        (
            "Butterworth order 2 at 20 Hz",
            QFilter::Butterworth {
                cutoff_hz: 20.0,
                order: 2,
            },
        ),
    ];
    let extra_filters = [
        (
            "Butterworth order 8 at 20 Hz",
            QFilter::Butterworth {
                cutoff_hz: 20.0,
                order: 8,
            },
        ),
        ("Gaussian at 20 Hz", QFilter::Gaussian { cutoff_hz: 20.0 }),
    ];
    let mut cases = Vec::new();
    for (ln, law) in laws {
        for (fname, q) in filters {
            cases.push((format!("{ln}, {fname}"), law, q));
        }
    }
    for (fname, q) in extra_filters {
        cases.push((format!("{}, {fname}", laws[0].0), laws[0].1, q));
    }
    let mut g = c.benchmark_group("ilc_update");
    for (name, law, q) in cases {
        let mut l = learner(law, q);
        // The error buffer is left as is, so every call learns from the same recorded cycle;
        // a constant error never looks like growth to the watchdog, so each call does the
        // whole update (checked below).
        g.bench_function(format!("one end_cycle, N=3000, serial-full: {name}"), |b| {
            b.iter(|| l.end_cycle().unwrap());
        });
        assert_eq!(
            l.state(),
            LearningState::Learning,
            "{name}: the watchdog stopped learning"
        );
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = common::fast();
    targets = updates
}
criterion_main!(benches);
