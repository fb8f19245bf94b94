//! Timing of the learner's two paths at the thesis's cycle (3 s at 1 kHz, N = 3000).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use ilc::{IlcConfig, LawConfig, Learner, QFilter};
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

criterion_group!(ilc_benches, benches);
criterion_main!(ilc_benches);
