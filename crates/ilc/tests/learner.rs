//! Learner API: sample-count checks, reads and records at the edges, metrics, watchdog rules,
//! freeze/rollback/resume, correction derivatives for serial full-reference injection.
#![allow(clippy::needless_range_loop, missing_docs)]
#![cfg(test)]

use core::f64::consts::PI;
use ilc::{
    CycleBuffer, Edge, IlcConfig, IlcError, Injection, LawConfig, Learner, LearningState, Measure,
    QFilter, Trigger, WatchdogAction, WatchdogConfig, Watched, rms_and_peak,
};
use proptest::prelude::*;

static BUFFER: CycleBuffer<16> = CycleBuffer::new();
static LEARNER: Learner<16> = Learner::empty();

#[test]
fn const_constructors_work_in_statics() {
    assert_eq!(BUFFER.capacity(), 16);
    assert_eq!(BUFFER.get(3), Some(0.0));
    assert_eq!(BUFFER.get(99), None);
    assert_eq!(LEARNER.correction(3), 0.0);
    assert_eq!(LEARNER.cycle_samples(), 0);
    let mut l = LEARNER.clone();
    assert_eq!(l.record(0, 1.0, 0.0), Err(IlcError::NotConfigured));
    assert_eq!(l.end_cycle(), Err(IlcError::NotConfigured));
    l.configure(IlcConfig::with_law(LawConfig::p_type(1.0)), 10)
        .unwrap();
    l.record(0, 1.0, 0.0).unwrap();
    l.end_cycle().unwrap();
    assert_eq!(l.correction(0), 1.0);
}

#[test]
fn cycle_length_is_checked_once_against_the_capacity() {
    let cfg = IlcConfig::default();
    assert_eq!(
        Learner::<100>::new(cfg, 101).unwrap_err(),
        IlcError::CycleLength {
            requested: 101,
            capacity: 100
        }
    );
    assert_eq!(
        Learner::<100>::new(cfg, 0).unwrap_err(),
        IlcError::CycleLength {
            requested: 0,
            capacity: 100
        }
    );
    let l = Learner::<100>::new(cfg, 60).unwrap();
    assert_eq!(l.cycle_samples(), 60);
    assert_eq!(l.corrections().len(), 60);
}

#[test]
fn invalid_configs_are_refused() {
    let bad_ts = IlcConfig {
        ts_s: -1.0,
        ..IlcConfig::default()
    };
    assert_eq!(
        Learner::<8>::new(bad_ts, 8).unwrap_err(),
        IlcError::InvalidParameter {
            name: "ts_s",
            value: -1.0
        }
    );
    let bad_kp = IlcConfig::with_law(LawConfig::p_type(f64::INFINITY));
    assert_eq!(
        Learner::<8>::new(bad_kp, 8).unwrap_err(),
        IlcError::InvalidParameter {
            name: "kp",
            value: f64::INFINITY
        }
    );
    for (wd, name, value) in [
        (
            WatchdogConfig {
                window_iterations: 0,
                ..WatchdogConfig::DEFAULT
            },
            "window_iterations",
            0.0,
        ),
        (
            WatchdogConfig {
                window_iterations: 65,
                ..WatchdogConfig::DEFAULT
            },
            "window_iterations",
            65.0,
        ),
        (
            WatchdogConfig {
                window_growth: 1.0,
                ..WatchdogConfig::DEFAULT
            },
            "window_growth",
            1.0,
        ),
        (
            WatchdogConfig {
                best_factor: 0.5,
                ..WatchdogConfig::DEFAULT
            },
            "best_factor",
            0.5,
        ),
        (
            WatchdogConfig {
                floor: -1.0,
                ..WatchdogConfig::DEFAULT
            },
            "floor",
            -1.0,
        ),
    ] {
        let cfg = IlcConfig {
            watchdog: wd,
            ..IlcConfig::default()
        };
        assert_eq!(
            Learner::<8>::new(cfg, 8).unwrap_err(),
            IlcError::InvalidParameter { name, value }
        );
    }
    let cfg = IlcConfig {
        q_filter: QFilter::Gaussian { cutoff_hz: 600.0 },
        ..IlcConfig::default()
    };
    assert_eq!(
        Learner::<8>::new(cfg, 8).unwrap_err(),
        IlcError::InvalidParameter {
            name: "cutoff_hz",
            value: 600.0
        }
    );
}

#[test]
fn reads_past_the_cycle_hold_the_last_sample_and_records_are_refused() {
    let mut l: Learner<8> = Learner::new(IlcConfig::with_law(LawConfig::p_type(1.0)), 5).unwrap();
    for (i, e) in [1.0, 2.0, 3.0, 4.0, 5.0].into_iter().enumerate() {
        l.record(i, e, 0.0).unwrap();
    }
    assert_eq!(
        l.record(5, 9.0, 0.0),
        Err(IlcError::SampleIndex {
            index: 5,
            samples: 5
        })
    );
    assert_eq!(
        l.record(2, f64::NAN, 0.0),
        Err(IlcError::NonFinite { index: 2 })
    );
    assert_eq!(
        l.record(3, 4.0, f64::INFINITY),
        Err(IlcError::NonFinite { index: 3 })
    );
    let rep = l.end_cycle().unwrap();
    assert_eq!(rep.metrics.rejected_samples, 3);
    // Non-finite samples were stored as 0: no learning there.
    assert_eq!(l.corrections(), &[1.0, 2.0, 0.0, 0.0, 5.0]);
    assert_eq!(l.correction(5), 5.0);
    assert_eq!(l.correction(usize::MAX), 5.0);
    assert_eq!(l.correction_terms(7).rate_per_s, 0.0);
    // The rejected count restarts each cycle.
    for i in 0..5 {
        l.record(i, 0.0, 0.0).unwrap();
    }
    assert_eq!(l.end_cycle().unwrap().metrics.rejected_samples, 0);
}

#[test]
fn metrics_by_hand() {
    let mut l: Learner<4> = Learner::new(IlcConfig::with_law(LawConfig::p_type(1.0)), 4).unwrap();
    l.load_correction(&[0.5, -0.5, 0.5, -0.5]).unwrap();
    for (i, e) in [3.0, -4.0, 0.0, 4.0].into_iter().enumerate() {
        l.record(i, e, 0.0).unwrap();
    }
    let m = l.end_cycle().unwrap().metrics;
    // Eq 5.1: √((9 + 16 + 0 + 16)/4) = √10.25.
    assert_eq!(m.rms_error, 10.25f64.sqrt());
    assert_eq!(m.max_abs_error, 4.0);
    assert_eq!(m.max_abs_error_index, 1);
    assert_eq!(m.rms_correction, 0.5);
    assert_eq!(m.max_abs_correction, 0.5);
    assert_eq!((m.iteration, m.samples), (0, 4));
    assert_eq!(l.iteration(), 1);
    assert_eq!(
        l.load_correction(&[1.0; 3]),
        Err(IlcError::LengthMismatch {
            expected: 4,
            got: 3
        })
    );
    assert_eq!(
        l.load_correction(&[1.0, f64::NAN, 0.0, 0.0]),
        Err(IlcError::NonFinite { index: 1 })
    );
}

/// Runs cycles whose error is the constant `c` at every sample (so RMS = peak = |c|).
fn drive(l: &mut Learner<4>, errors: &[f64]) -> Vec<ilc::CycleReport> {
    errors
        .iter()
        .map(|&c| {
            for i in 0..4 {
                l.record(i, c, 0.0).unwrap();
            }
            l.end_cycle().unwrap()
        })
        .collect()
}

fn learner(wd: WatchdogConfig) -> Learner<4> {
    Learner::new(
        IlcConfig {
            watchdog: wd,
            ..IlcConfig::with_law(LawConfig::p_type(1.0))
        },
        4,
    )
    .unwrap()
}

#[test]
fn above_best_rolls_back_to_the_correction_of_the_best_cycle() {
    let wd = WatchdogConfig {
        window_iterations: 64,
        ..WatchdogConfig::DEFAULT
    };
    let mut l = learner(wd);
    // kp = 1: u_1 = 1, u_2 = 1.5, u_3 = 1.75; cycle 3's error 0.6 > 2 × 0.25 (cycle 2).
    let reps = drive(&mut l, &[1.0, 0.5, 0.25, 0.6, 9.0]);
    assert!(reps[..3].iter().all(|r| r.event.is_none()));
    let ev = reps[3].event.unwrap();
    assert_eq!(ev.iteration, 3);
    assert_eq!(
        ev.trigger,
        Trigger::AboveBest {
            measure: Measure::Rms,
            now: 0.6,
            best: 0.25,
            best_iteration: 2
        }
    );
    assert_eq!(ev.action, WatchdogAction::Rollback);
    assert_eq!(ev.restored_iteration, 2);
    assert_eq!(l.corrections(), &[1.5; 4]);
    assert_eq!(reps[3].state, LearningState::RolledBack);
    assert_eq!((reps[3].best_iteration, reps[3].best_rms_error), (2, 0.25));
    // Frozen afterwards: no more updates, no more events, even at 9.0.
    assert!(reps[4].event.is_none());
    assert_eq!(l.corrections(), &[1.5; 4]);
    // Resume: learning restarts from the restored correction.
    l.resume();
    drive(&mut l, &[0.1]);
    assert_eq!(l.corrections(), &[1.6; 4]);
}

#[test]
fn window_growth_is_strict_and_compares_w_iterations_back() {
    let wd = WatchdogConfig {
        window_iterations: 2,
        window_growth: 1.5,
        best_factor: 100.0,
        action: WatchdogAction::Freeze,
        ..WatchdogConfig::DEFAULT
    };
    let mut l = learner(wd);
    // 1.5 = 1.5 × 1.0 exactly: no trigger; 1.51 > 1.5 × 1.0 (two back): trigger.
    let reps = drive(&mut l, &[1.0, 1.0, 1.5, 1.51]);
    assert!(reps[..3].iter().all(|r| r.event.is_none()));
    let ev = reps[3].event.unwrap();
    assert_eq!(
        ev.trigger,
        Trigger::WindowGrowth {
            measure: Measure::Rms,
            now: 1.51,
            then: 1.0,
            window: 2
        }
    );
    assert_eq!(
        (ev.action, ev.restored_iteration),
        (WatchdogAction::Freeze, 3)
    );
    // Freeze keeps the correction that produced the growth: 1 + 1 + 1.5 = 3.5.
    assert_eq!(l.corrections(), &[3.5; 4]);
    assert_eq!(l.state(), LearningState::Frozen);
}

#[test]
fn floor_disabled_and_peak_only_configurations() {
    // Below the floor nothing triggers.
    let mut l = learner(WatchdogConfig {
        floor: 1e-3,
        ..WatchdogConfig::DEFAULT
    });
    let reps = drive(&mut l, &[1e-5, 1e-6, 9e-4]);
    assert!(reps.iter().all(|r| r.event.is_none()));
    // Disabled: never.
    let mut l = learner(WatchdogConfig {
        enabled: false,
        ..WatchdogConfig::DEFAULT
    });
    assert!(
        drive(&mut l, &[1.0, 0.1, 100.0])
            .iter()
            .all(|r| r.event.is_none())
    );
    assert_eq!(l.state(), LearningState::Learning);
    // Peak only ignores RMS growth without peak growth: error [p, 0, 0, 0] vs [p, p, p, p].
    let mut l = learner(WatchdogConfig {
        watched: Watched::Peak,
        ..WatchdogConfig::DEFAULT
    });
    for c in [[1.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]] {
        for (i, e) in c.into_iter().enumerate() {
            l.record(i, e, 0.0).unwrap();
        }
        assert!(l.end_cycle().unwrap().event.is_none());
    }
    // ... while RMS only fires on the same data (RMS doubled: 0.5 → 1.0 > 2 × 0.5 is false;
    // use 0.5 → 1.0 with best_factor 1.9).
    let mut l = learner(WatchdogConfig {
        watched: Watched::Rms,
        best_factor: 1.9,
        ..WatchdogConfig::DEFAULT
    });
    let mut last = None;
    for c in [[1.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]] {
        for (i, e) in c.into_iter().enumerate() {
            l.record(i, e, 0.0).unwrap();
        }
        last = l.end_cycle().unwrap().event;
    }
    assert_eq!(
        last.unwrap().trigger,
        Trigger::AboveBest {
            measure: Measure::Rms,
            now: 1.0,
            best: 0.5,
            best_iteration: 0
        }
    );
}

#[test]
fn caller_freeze_holds_the_correction() {
    let mut l = learner(WatchdogConfig::DEFAULT);
    drive(&mut l, &[1.0]);
    l.freeze();
    drive(&mut l, &[1.0, 1.0]);
    assert_eq!(l.corrections(), &[1.0; 4]);
    assert_eq!(l.state(), LearningState::Frozen);
    l.reset();
    assert_eq!((l.iteration(), l.corrections()), (0, &[0.0; 4][..]));
}

#[test]
fn serial_full_derivatives_of_the_stored_correction() {
    // u = sin(ωt) at a DFT bin, periodic edges: the central differences are exactly
    // u̇ = sin(ωTs)/Ts · cos(ωt) and ü = −(2 − 2cos(ωTs))/Ts² · sin(ωt).
    const M: usize = 500;
    let ts = 1e-3;
    let f = 4.0; // 2 periods per 0.5-s cycle
    let w = 2.0 * PI * f * ts;
    let cfg = IlcConfig {
        injection: Injection::SerialFull,
        edge: Edge::Periodic,
        ..IlcConfig::default()
    };
    let mut l: Learner<M> = Learner::new(cfg, M).unwrap();
    let u: Vec<f64> = (0..M).map(|i| (w * i as f64).sin()).collect();
    l.load_correction(&u).unwrap();
    for i in 0..M {
        let t = l.correction_terms(i);
        let rate = w.sin() / ts * (w * i as f64).cos();
        let acc = -(2.0 - 2.0 * w.cos()) / (ts * ts) * (w * i as f64).sin();
        assert!((t.rate_per_s - rate).abs() < 1e-9, "{i}");
        assert!((t.accel_per_s2 - acc).abs() < 1e-6, "{i}");
        assert_eq!(t.learned, u[i]);
        // and within the central difference's relative error (ωTs)²/6 ≈ 1.05e-4 of the
        // continuous 2πf·cos(ωt) (amplitude 25.1 /s).
        assert!((t.rate_per_s - 2.0 * PI * f * (w * i as f64).cos()).abs() < 1.1e-4 * 25.2);
    }
    assert_eq!(l.correction_rates().len(), M);
    assert_eq!(l.correction_accels().len(), M);
}

#[test]
fn errors_display_their_values() {
    let s = format!(
        "{}",
        IlcError::CycleLength {
            requested: 3001,
            capacity: 3000
        }
    );
    assert!(s.contains("3001") && s.contains("3000"), "{s}");
    let s = format!(
        "{}",
        IlcError::InvalidParameter {
            name: "kp",
            value: 2.5
        }
    );
    assert!(s.contains("kp") && s.contains("2.5"), "{s}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// On the pass-through "plant" e_k = d − u_k, P-type gives e_k = (1 − kp)^k d exactly,
    /// so the RMS ratio per iteration is |1 − kp|.
    #[test]
    fn p_type_on_pass_through_contracts_by_one_minus_kp(
        kp in 0.05f64..1.95, d in prop::collection::vec(-1.0f64..1.0, 4)) {
        let wd = WatchdogConfig { enabled: false, ..WatchdogConfig::DEFAULT };
        let mut l: Learner<4> = Learner::new(IlcConfig { watchdog: wd, ..IlcConfig::with_law(LawConfig::p_type(kp)) }, 4).unwrap();
        let (rms0, _, _) = rms_and_peak(&d);
        for k in 0..6 {
            for (i, di) in d.iter().enumerate() {
                l.record(i, di - l.correction(i), 0.0).unwrap();
            }
            let m = l.end_cycle().unwrap().metrics;
            let want = (1.0 - kp).abs().powi(k) * rms0;
            prop_assert!((m.rms_error - want).abs() < 1e-12, "k={k}: {} vs {want}", m.rms_error);
        }
    }

    #[test]
    fn rms_and_peak_match_a_naive_computation(x in prop::collection::vec(-1e3f64..1e3, 1..200)) {
        let (rms, peak, at) = rms_and_peak(&x);
        let naive = (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
        prop_assert!((rms - naive).abs() <= 1e-12 * naive.max(1.0));
        prop_assert_eq!(peak, x[at].abs());
        prop_assert!(x.iter().all(|v| v.abs() <= peak));
    }
}
