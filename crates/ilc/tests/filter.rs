//! Zero-phase Q filters: symmetry, gain at the cutoff, agreement with the analytic Butterworth
//! and Gaussian responses, edges, and properties (constants pass, linearity).
#![allow(clippy::needless_range_loop, missing_docs)]
#![cfg(test)]

mod common;

use common::{TS, butterworth_q};
use core::f64::consts::{FRAC_1_SQRT_2, PI};
use ilc::{Edge, IlcError, MAX_GAUSSIAN_HALF_TAPS, QFilter, ZeroPhaseFilter};
use proptest::prelude::*;

fn filt(spec: QFilter, x: &mut [f64], edge: Edge) {
    let f = ZeroPhaseFilter::new(spec, TS).unwrap();
    let mut scratch = vec![0.0; x.len()];
    f.apply(x, &mut scratch, edge).unwrap();
}

const SPECS: [QFilter; 5] = [
    QFilter::Butterworth {
        cutoff_hz: 20.0,
        order: 2,
    },
    QFilter::Butterworth {
        cutoff_hz: 35.0,
        order: 4,
    },
    QFilter::Butterworth {
        cutoff_hz: 8.0,
        order: 8,
    },
    QFilter::Gaussian { cutoff_hz: 20.0 },
    QFilter::Gaussian { cutoff_hz: 3.0 },
];

#[test]
fn impulse_response_is_symmetric_so_phase_is_zero() {
    for spec in SPECS {
        // Periodic is an exact circular convolution; Hold is symmetric once the tails have
        // died out before reaching the ends (its constant extension of the forward pass's
        // unsettled end is not), hence the longer buffer and looser bound.
        for (edge, n, tol) in [(Edge::Periodic, 1201, 1e-12), (Edge::Hold, 6001, 1e-9)] {
            let c = n / 2;
            let mut x = vec![0.0; n];
            x[c] = 1.0;
            filt(spec, &mut x, edge);
            let peak = x[c];
            assert!(peak > 0.0);
            for k in 1..c {
                assert!(
                    (x[c + k] - x[c - k]).abs() < tol * peak,
                    "{spec:?} {edge:?} k={k}: {} vs {}",
                    x[c + k],
                    x[c - k]
                );
            }
            // The centre is the largest tap (a low-pass, not a delay).
            assert!(x.iter().all(|&v| v <= peak));
        }
        // Periodic: an impulse at sample 0 spreads symmetrically around the wrap.
        let n = 600;
        let mut x = vec![0.0; n];
        x[0] = 1.0;
        filt(spec, &mut x, Edge::Periodic);
        for k in 1..n / 2 {
            assert!((x[k] - x[n - k]).abs() < 1e-12 * x[0], "{spec:?} k={k}");
        }
    }
}

#[test]
fn butterworth_response_matches_the_analytic_magnitude_and_is_minus_3_db_at_cutoff() {
    for order in [2u8, 4, 6, 8] {
        for fc in [1.0, 12.5, 60.0, 300.0] {
            let f = ZeroPhaseFilter::new(
                QFilter::Butterworth {
                    cutoff_hz: fc,
                    order,
                },
                TS,
            )
            .unwrap();
            assert!(
                (f.frequency_response(fc) - FRAC_1_SQRT_2).abs() < 1e-10,
                "order {order} fc {fc}"
            );
            assert!((f.frequency_response(0.0) - 1.0).abs() < 1e-9);
            for k in 0..=100 {
                let fr = 5.0 * f64::from(k);
                let want = butterworth_q(fr, fc, order);
                assert!(
                    (f.frequency_response(fr) - want).abs() < 1e-9,
                    "order {order} fc {fc} f {fr}"
                );
            }
        }
    }
}

#[test]
fn gaussian_response_matches_exp_and_is_minus_3_db_at_cutoff() {
    for fc in [2.0, 10.0, 40.0] {
        let f = ZeroPhaseFilter::new(QFilter::Gaussian { cutoff_hz: fc }, TS).unwrap();
        assert!(
            (f.frequency_response(fc) - FRAC_1_SQRT_2).abs() < 1e-6,
            "fc {fc}"
        );
        for k in 0..=40 {
            let fr = fc * f64::from(k) / 10.0;
            let want = (-(2f64.ln() / 2.0) * (fr / fc).powi(2)).exp();
            assert!(
                (f.frequency_response(fr) - want).abs() < 1e-6,
                "fc {fc} f {fr}"
            );
        }
        assert_eq!(f.taps() % 2, 1);
    }
}

#[test]
fn periodic_filtering_of_a_dft_bin_scales_it_by_the_response_without_phase_shift() {
    // 1000 samples = 1 s: bin k is k Hz. A cosine at the cutoff comes out ×1/√2, in phase.
    let n = 1000;
    for (spec, fc) in [
        (
            QFilter::Butterworth {
                cutoff_hz: 20.0,
                order: 4,
            },
            20.0,
        ),
        (QFilter::Gaussian { cutoff_hz: 20.0 }, 20.0),
    ] {
        for f_hz in [3.0, fc, 45.0] {
            let x: Vec<f64> = (0..n)
                .map(|i| (2.0 * PI * f_hz * i as f64 * TS + 0.3).cos())
                .collect();
            let mut y = x.clone();
            filt(spec, &mut y, Edge::Periodic);
            let g = match spec {
                QFilter::Butterworth { order, .. } => butterworth_q(f_hz, fc, order),
                _ => (-(2f64.ln() / 2.0) * (f_hz / fc).powi(2)).exp(),
            };
            for (xi, yi) in x.iter().zip(&y) {
                assert!(
                    (yi - g * xi).abs() < 2e-6,
                    "{spec:?} f {f_hz}: {yi} vs {}",
                    g * xi
                );
            }
        }
    }
}

#[test]
fn hold_edges_keep_a_step_free_of_wraparound() {
    // A signal that is 0 at the start and 1 at the end: Periodic sees a jump across the wrap
    // and smears it into both ends; Hold does not.
    let n = 500;
    let x: Vec<f64> = (0..n).map(|i| if i < n / 2 { 0.0 } else { 1.0 }).collect();
    let spec = QFilter::Butterworth {
        cutoff_hz: 10.0,
        order: 2,
    };
    let mut hold = x.clone();
    filt(spec, &mut hold, Edge::Hold);
    // What is left at the ends is the filter's tail 250 samples after the step (~e^{−13}).
    assert!(
        hold[0].abs() < 1e-4 && (hold[n - 1] - 1.0).abs() < 1e-4,
        "{} {}",
        hold[0],
        hold[n - 1]
    );
    let mut per = x.clone();
    filt(spec, &mut per, Edge::Periodic);
    assert!(per[0] > 0.05 && per[n - 1] < 0.95);
}

#[test]
fn invalid_specs_are_refused_with_their_values() {
    let e = ZeroPhaseFilter::new(
        QFilter::Butterworth {
            cutoff_hz: 500.0,
            order: 2,
        },
        TS,
    );
    assert_eq!(
        e.unwrap_err(),
        IlcError::InvalidParameter {
            name: "cutoff_hz",
            value: 500.0
        }
    );
    let e = ZeroPhaseFilter::new(
        QFilter::Butterworth {
            cutoff_hz: 10.0,
            order: 3,
        },
        TS,
    );
    assert_eq!(
        e.unwrap_err(),
        IlcError::InvalidParameter {
            name: "order",
            value: 3.0
        }
    );
    let e = ZeroPhaseFilter::new(
        QFilter::Butterworth {
            cutoff_hz: 10.0,
            order: 10,
        },
        TS,
    );
    assert_eq!(
        e.unwrap_err(),
        IlcError::InvalidParameter {
            name: "order",
            value: 10.0
        }
    );
    let e = ZeroPhaseFilter::new(QFilter::Gaussian { cutoff_hz: -1.0 }, TS);
    assert_eq!(
        e.unwrap_err(),
        IlcError::InvalidParameter {
            name: "cutoff_hz",
            value: -1.0
        }
    );
    let e = ZeroPhaseFilter::new(QFilter::None, 0.0);
    assert_eq!(
        e.unwrap_err(),
        IlcError::InvalidParameter {
            name: "ts_s",
            value: 0.0
        }
    );
    // σ = √ln2/(2π·0.1 Hz) = 1.325 s = 1325 samples → 6625 half taps.
    match ZeroPhaseFilter::new(QFilter::Gaussian { cutoff_hz: 0.1 }, TS) {
        Err(IlcError::KernelTooLong { half_taps, max }) => {
            assert_eq!(max, MAX_GAUSSIAN_HALF_TAPS);
            assert_eq!(half_taps, 6626);
        }
        other => panic!("{other:?}"),
    }
    let f = ZeroPhaseFilter::new(QFilter::Gaussian { cutoff_hz: 10.0 }, TS).unwrap();
    let mut x = [1.0; 8];
    let mut short = [0.0; 4];
    assert_eq!(
        f.apply(&mut x, &mut short, Edge::Hold),
        Err(IlcError::LengthMismatch {
            expected: 8,
            got: 4
        })
    );
}

fn spec_strategy() -> impl Strategy<Value = QFilter> {
    prop_oneof![
        (1.0f64..200.0, prop::sample::select(vec![2u8, 4, 6, 8]))
            .prop_map(|(cutoff_hz, order)| QFilter::Butterworth { cutoff_hz, order }),
        (1.0f64..100.0).prop_map(|cutoff_hz| QFilter::Gaussian { cutoff_hz }),
    ]
}

fn edge_strategy() -> impl Strategy<Value = Edge> {
    prop_oneof![Just(Edge::Periodic), Just(Edge::Hold)]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn filter_of_a_constant_is_the_constant(spec in spec_strategy(), edge in edge_strategy(),
                                            c in -1e3f64..1e3, n in 1usize..400) {
        let mut x = vec![c; n];
        filt(spec, &mut x, edge);
        for v in x {
            prop_assert!((v - c).abs() <= 1e-9 * c.abs().max(1.0), "{v} vs {c}");
        }
    }

    #[test]
    fn filter_is_linear(spec in spec_strategy(), edge in edge_strategy(),
                        x in prop::collection::vec(-1.0f64..1.0, 1..300),
                        a in -3.0f64..3.0, b in -3.0f64..3.0, seed in 0u64..1000) {
        let y: Vec<f64> = x.iter().enumerate()
            .map(|(i, v)| ((i as u64 * 2654435761 + seed) % 1000) as f64 / 500.0 - 1.0 + 0.1 * v)
            .collect();
        let mut combo: Vec<f64> = x.iter().zip(&y).map(|(p, q)| a * p + b * q).collect();
        let (mut fx, mut fy) = (x.clone(), y.clone());
        filt(spec, &mut fx, edge);
        filt(spec, &mut fy, edge);
        filt(spec, &mut combo, edge);
        for i in 0..x.len() {
            prop_assert!((combo[i] - (a * fx[i] + b * fy[i])).abs() < 1e-9);
        }
    }
}
