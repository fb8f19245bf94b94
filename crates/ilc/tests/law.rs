//! Learning laws: each term against hand-computed increments, kd units per derivative form,
//! lead, integral, current-cycle term, and the frequency responses.
#![allow(clippy::needless_range_loop, missing_docs)]
#![cfg(test)]

use core::f64::consts::PI;
use ilc::{Complex, Derivative, Edge, IlcConfig, LawConfig, Learner};
use proptest::prelude::*;

const TS: f64 = 1e-3;
const N: usize = 64;

/// One cycle with errors `e` (and rates `ed`), then the correction the law learned from it.
fn learn_once(law: LawConfig, edge: Edge, e: &[f64], ed: &[f64]) -> Vec<f64> {
    let cfg = IlcConfig {
        edge,
        ..IlcConfig::with_law(law)
    };
    let mut l: Learner<N> = Learner::new(cfg, e.len()).unwrap();
    for (i, (&ei, &edi)) in e.iter().zip(ed).enumerate() {
        l.record(i, ei, edi).unwrap();
    }
    l.end_cycle().unwrap();
    l.corrections().to_vec()
}

fn ramp(slope: f64, n: usize) -> Vec<f64> {
    (0..n).map(|i| slope * i as f64 * TS).collect()
}

#[test]
fn p_type_adds_kp_times_the_error() {
    // Eq 4.1 with u_0 = 0: u_1 = kp e_0.
    let e: Vec<f64> = (0..N).map(|i| (i as f64 * 0.37).sin()).collect();
    let u = learn_once(LawConfig::p_type(0.05), Edge::Periodic, &e, &[0.0; N]);
    for (ui, ei) in u.iter().zip(&e) {
        assert_eq!(*ui, 0.05 * ei);
    }
}

#[test]
fn derivative_forms_and_the_units_of_kd() {
    // e = 2 rad/s · t on the interior. Divided differences give ė = 2 rad/s, so with kd = 0.2 s
    // the increment is 0.4 rad; the per-sample difference gives 2·Ts = 0.002 rad per sample,
    // so kd = 0.2 (dimensionless) adds 0.0004 rad — 1/Ts = 1000× less.
    let e = ramp(2.0, N);
    let ed = [2.0; N];
    let kd = 0.2;
    let cases = [
        (Derivative::BackwardDifference, 0.4),
        (Derivative::CentralDifference, 0.4),
        (Derivative::MeasuredVelocityError, 0.4),
        (Derivative::PerSampleDifference, 0.0004),
    ];
    for (d, want) in cases {
        let u = learn_once(LawConfig::pd_type(0.0, kd, d), Edge::Hold, &e, &ed);
        for (i, &ui) in u.iter().enumerate().take(N - 1).skip(1) {
            assert!((ui - want).abs() < 1e-12, "{d:?} sample {i}: {ui}");
        }
    }
    // Edges under Hold (sample −1 = sample 0, sample N = sample N−1): the backward difference
    // is 0 at the first sample, the central difference is halved at both ends.
    let u = learn_once(
        LawConfig::pd_type(0.0, kd, Derivative::BackwardDifference),
        Edge::Hold,
        &e,
        &ed,
    );
    assert_eq!(u[0], 0.0);
    let u = learn_once(
        LawConfig::pd_type(0.0, kd, Derivative::CentralDifference),
        Edge::Hold,
        &e,
        &ed,
    );
    assert!((u[0] - 0.2).abs() < 1e-12 && (u[N - 1] - 0.2).abs() < 1e-12);
    // Under Periodic the first backward difference sees the wrap: (e[0] − e[N−1]) / Ts.
    let u = learn_once(
        LawConfig::pd_type(0.0, kd, Derivative::BackwardDifference),
        Edge::Periodic,
        &e,
        &ed,
    );
    assert!((u[0] - kd * (0.0 - 2.0 * 63.0 * TS) / TS).abs() < 1e-9);
}

#[test]
fn pid_type_integral_runs_from_the_cycle_start() {
    // Eq 1.2 with Φ = 0.1, Ψ = 3 /s, Γ = 0 on a constant error c: ∫₀ᵗ c dt = c·t.
    let c = 0.25;
    let u = learn_once(
        LawConfig::pid_type(0.1, 3.0, 0.0, Derivative::BackwardDifference),
        Edge::Periodic,
        &[c; N],
        &[0.0; N],
    );
    for (i, ui) in u.iter().enumerate() {
        let want = 0.1 * c + 3.0 * c * i as f64 * TS;
        assert!((ui - want).abs() < 1e-14, "{i}: {ui} vs {want}");
    }
    // Trapezoid rule is exact on a ramp: ∫₀ᵗ a τ dτ = a t²/2.
    let e = ramp(4.0, N);
    let u = learn_once(
        LawConfig::pid_type(0.0, 1.0, 0.0, Derivative::BackwardDifference),
        Edge::Periodic,
        &e,
        &[0.0; N],
    );
    for (i, ui) in u.iter().enumerate() {
        let t = i as f64 * TS;
        assert!((ui - 4.0 * t * t / 2.0).abs() < 1e-15);
    }
}

#[test]
fn lead_learns_from_later_samples_and_wraps_or_holds_at_the_end() {
    let e: Vec<f64> = (0..N).map(|i| i as f64).collect();
    let m = 5;
    let per = learn_once(
        LawConfig::p_type(1.0).with_lead(m),
        Edge::Periodic,
        &e,
        &[0.0; N],
    );
    let hold = learn_once(
        LawConfig::p_type(1.0).with_lead(m),
        Edge::Hold,
        &e,
        &[0.0; N],
    );
    for i in 0..N {
        assert_eq!(per[i], ((i + m as usize) % N) as f64);
        assert_eq!(hold[i], (i + m as usize).min(N - 1) as f64);
    }
}

#[test]
fn current_cycle_term_uses_the_latest_recorded_error_and_is_not_stored() {
    let law = LawConfig::p_type(0.5).with_current(0.3);
    let mut l: Learner<4> = Learner::new(IlcConfig::with_law(law), 4).unwrap();
    assert_eq!(l.correction(0), 0.0);
    l.record(0, 2.0, 0.0).unwrap();
    assert_eq!(l.correction(0), 0.3 * 2.0);
    l.record(1, -1.0, 0.0).unwrap();
    let t = l.correction_terms(1);
    assert_eq!((t.learned, t.current, t.total), (0.0, -0.3, -0.3));
    l.record(2, 0.0, 0.0).unwrap();
    l.record(3, 4.0, 0.0).unwrap();
    l.end_cycle().unwrap();
    // Learned part is kp·e only.
    assert_eq!(l.corrections(), &[1.0, -0.5, 0.0, 2.0]);
    // At the start of the next cycle the last error of the previous one (4.0) is still the
    // latest: continuous operation.
    assert_eq!(l.correction(0), 1.0 + 0.3 * 4.0);
}

fn close(a: Complex, b: Complex, tol: f64) -> bool {
    (a - b).norm() < tol
}

#[test]
fn frequency_responses_by_hand() {
    let nyq = 0.5 / TS;
    let quarter = 0.25 / TS; // ω = π/2
    let kd = 0.2;
    let at = |law: LawConfig, f| law.frequency_response(f, TS);
    assert!(close(
        at(LawConfig::p_type(0.7), 123.0),
        Complex::from(0.7),
        1e-15
    ));
    // Backward difference at Nyquist: (1 − (−1))/Ts = 2000 /s.
    assert!(close(
        at(
            LawConfig::pd_type(0.0, kd, Derivative::BackwardDifference),
            nyq
        ),
        Complex::from(kd * 2000.0),
        1e-9
    ));
    // Per-sample difference at Nyquist: 2, i.e. 1/Ts = 1000× smaller.
    assert!(close(
        at(
            LawConfig::pd_type(0.0, kd, Derivative::PerSampleDifference),
            nyq
        ),
        Complex::from(kd * 2.0),
        1e-12
    ));
    // Central difference: j sin(ω)/Ts → j·1000 at ω = π/2, 0 at Nyquist.
    assert!(close(
        at(
            LawConfig::pd_type(0.0, kd, Derivative::CentralDifference),
            quarter
        ),
        Complex::new(0.0, kd * 1000.0),
        1e-9
    ));
    assert!(
        at(
            LawConfig::pd_type(0.0, kd, Derivative::CentralDifference),
            nyq
        )
        .norm()
            < 1e-9
    );
    // Measured velocity error: ideal j·2πf.
    assert!(close(
        at(
            LawConfig::pd_type(0.0, kd, Derivative::MeasuredVelocityError),
            10.0
        ),
        Complex::new(0.0, kd * 2.0 * PI * 10.0),
        1e-12
    ));
    // Lead of one sample at ω = π/2: e^{jπ/2} = j.
    assert!(close(
        at(LawConfig::p_type(1.0).with_lead(1), quarter),
        Complex::new(0.0, 1.0),
        1e-12
    ));
    // Trapezoid integral at ω = π/2: (Ts/2)(1 − j)/(1 + j) = −j·Ts/2.
    assert!(close(
        at(
            LawConfig::pid_type(0.0, 1.0, 0.0, Derivative::BackwardDifference),
            quarter
        ),
        Complex::new(0.0, -TS / 2.0),
        1e-15
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Under periodic edges, a law applied to a cosine at a DFT bin gives Re(L·X): the
    /// time-domain update and the frequency response agree (integral excluded: it restarts
    /// every cycle and is not shift-invariant).
    #[test]
    fn time_domain_law_matches_its_frequency_response(
        kp in -2.0f64..2.0, kd in -0.01f64..0.01, lead in 0u32..20, bin in 1usize..32,
        phase in 0.0f64..6.3,
        d in prop_oneof![Just(Derivative::BackwardDifference), Just(Derivative::CentralDifference),
                         Just(Derivative::PerSampleDifference)]) {
        let f = bin as f64 / (N as f64 * TS);
        let w = 2.0 * PI * f * TS;
        let e: Vec<f64> = (0..N).map(|i| (w * i as f64 + phase).cos()).collect();
        let law = LawConfig { lead_samples: lead, ..LawConfig::pd_type(kp, kd, d) };
        let u = learn_once(law, Edge::Periodic, &e, &[0.0; N]);
        let l = law.frequency_response(f, TS);
        for (i, ui) in u.iter().enumerate() {
            let want = (Complex::cis(w * i as f64 + phase) * l).re;
            prop_assert!((ui - want).abs() < 1e-9 * (1.0 + l.norm()), "{i}: {ui} vs {want}");
        }
    }
}

#[test]
fn current_term_map_by_hand() {
    // At Nyquist z⁻¹ = −1: with one sample of delay T' = T/(1 − kc T); without, T/(1 + kc T).
    let t = Complex::new(0.5, -0.25);
    let kc = 0.4;
    let nyq = 0.5 / TS;
    let d1 = ilc::analysis::with_current_term(t, kc, nyq, TS, 1);
    let d0 = ilc::analysis::with_current_term(t, kc, nyq, TS, 0);
    assert!(close(d1, t / (Complex::ONE - t * kc), 1e-12));
    assert!(close(d0, t / (Complex::ONE + t * kc), 1e-15));
}

#[test]
fn design_spec_is_validated() {
    use ilc::{
        IlcError,
        analysis::{DesignSpec, design_lead_and_q},
    };
    let t = |_f: f64| Complex::ONE;
    for (spec, name, value) in [
        (
            DesignSpec {
                kp: 0.0,
                ..DesignSpec::default()
            },
            "kp",
            0.0,
        ),
        (
            DesignSpec {
                margin: 1.0,
                ..DesignSpec::default()
            },
            "margin",
            1.0,
        ),
        (
            DesignSpec {
                freq_step_hz: 600.0,
                ..DesignSpec::default()
            },
            "freq_step_hz",
            600.0,
        ),
    ] {
        assert_eq!(
            design_lead_and_q(&spec, TS, t).unwrap_err(),
            IlcError::InvalidParameter { name, value }
        );
    }
    // T = 1 everywhere: P-type with kp = 0.5 contracts every frequency by 0.5 without lead or
    // Q; the highest cutoff tried (0.9 × Nyquist) is accepted.
    let d = design_lead_and_q(&DesignSpec::default(), TS, t).unwrap();
    assert_eq!(d.law, LawConfig::p_type(0.5));
    assert_eq!(d.learnable_hz, 500.0);
    assert!(d.worst.learning_gain <= 0.5 + 1e-12);
    // A plant that inverts sign at every frequency cannot be learned with any lead: refused.
    let bad = design_lead_and_q(
        &DesignSpec {
            max_lead_samples: 3,
            ..DesignSpec::default()
        },
        TS,
        |_| Complex::from(-1.0),
    );
    assert_eq!(
        bad.unwrap_err(),
        IlcError::NoRobustDesign {
            learnable_hz: 0.5,
            margin: 0.05
        }
    );
}
