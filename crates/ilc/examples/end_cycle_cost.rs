//! Cost driver for [`ilc::Learner::end_cycle`] under the project's default law (the thesis
//! scenario of `crates/fourbar/src/config.rs`: P-type kp = 0.65, serial full injection,
//! zero-phase Butterworth Q 20 Hz order 2, periodic edges, watchdog floor 1e-10), N = 8192
//! capacity, 3000-sample cycles.
//!
//! Count instructions with callgrind; the difference of two cycle counts cancels set-up:
//!
//! ```text
//! cargo build --release -p ilc --example end_cycle_cost
//! valgrind --tool=callgrind --toggle-collect='*timed_end_cycle*' \
//!     target/release/examples/end_cycle_cost 10
//! ```
//!
//! Optional second argument: `hold` for [`ilc::Edge::Hold`].
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use ilc::{Edge, IlcConfig, Injection, LawConfig, Learner, QFilter, WatchdogConfig};
use std::hint::black_box;

const CAPACITY: usize = 8192;
const SAMPLES: usize = 3000;

/// The one call callgrind collects (`--toggle-collect`).
#[inline(never)]
fn timed_end_cycle(l: &mut Learner<CAPACITY>) -> ilc::CycleReport {
    l.end_cycle().expect("configured")
}

fn main() {
    let mut args = std::env::args().skip(1);
    let cycles: u32 = args.next().map_or(10, |a| a.parse().expect("cycle count"));
    let edge = match args.next().as_deref() {
        Some("hold") => Edge::Hold,
        _ => Edge::Periodic,
    };
    let config = IlcConfig {
        ts_s: 1e-3,
        law: LawConfig::p_type(0.65),
        q_filter: QFilter::Butterworth {
            cutoff_hz: 20.0,
            order: 2,
        },
        edge,
        injection: Injection::SerialFull,
        watchdog: WatchdogConfig {
            floor: 1e-10,
            ..WatchdogConfig::DEFAULT
        },
    };
    let mut l: Box<Learner<CAPACITY>> = Box::new(Learner::empty());
    l.configure(config, SAMPLES).expect("valid config");
    let mut sum = 0.0;
    for k in 0..cycles {
        // A shrinking error, so every cycle is a new best (the best-correction copy runs).
        let scale = 1e-3 * 0.97_f64.powi(k as i32);
        for i in 0..SAMPLES {
            let t = i as f64 / SAMPLES as f64;
            let e = scale
                * ((2.0 * std::f64::consts::PI * 3.0 * t).sin()
                    + 0.1 * (2.0 * std::f64::consts::PI * 400.0 * t).sin());
            l.record(i, e, 0.0).expect("in range");
        }
        let r = timed_end_cycle(black_box(&mut l));
        assert!(r.event.is_none(), "watchdog fired at cycle {k}");
        sum += r.metrics.rms_error;
    }
    println!(
        "{cycles} cycles, sum of RMS errors {sum:e}, u[0] = {:e}",
        l.corrections()[0]
    );
}
