//! Closed-loop learning against simulated plants: convergence, divergence caught by the
//! watchdog, and a Q-filtered phase-lead law whose error floor matches the frequency-domain
//! prediction computed independently here.
#![allow(clippy::needless_range_loop, missing_docs)]
#![cfg(test)]

mod common;

use common::*;
use ilc::{
    Complex, Edge, IlcConfig, LawConfig, Learner, LearningState, Measure, QFilter, Trigger,
    WatchdogAction, WatchdogConfig, ZeroPhaseFilter, analysis,
};

const NO_WATCHDOG: WatchdogConfig = WatchdogConfig {
    enabled: false,
    ..WatchdogConfig::DEFAULT
};

/// First-order closed loop without delay, T(z) = (1 − a)/(1 − a z⁻¹): Re(1/T) ≥ 1 at every
/// frequency, so P-type learning with 0 < kp < 2 contracts every frequency
/// (|1 − kp·T| < 1), the textbook case where small-gain P-type ILC really converges.
struct FirstOrder {
    a: f64,
    y: f64,
}

impl FirstOrder {
    fn step(&mut self, x: f64) -> f64 {
        self.y = self.a * self.y + (1.0 - self.a) * x;
        self.y
    }
}

#[test]
fn p_type_small_gain_converges_on_a_positive_real_loop() {
    let r = reference();
    let mut plant = FirstOrder { a: 0.95, y: 0.0 };
    let law = LawConfig::p_type(0.5);
    let mut learner: Learner<N> = Learner::new(IlcConfig::with_law(law), N).unwrap();
    // Analysis with the hand-derived T: worst |1 − kp T| is at Nyquist,
    // 1 − 0.5·(0.05/1.95) = 0.98718.
    let t_of = |f: f64| {
        let w = 2.0 * core::f64::consts::PI * f * TS;
        Complex::from(0.05) / (Complex::ONE - Complex::new(w.cos(), -w.sin()) * 0.95)
    };
    let worst =
        analysis::worst_case(&law, learner.filter(), TS, (0..=500).map(f64::from), t_of).unwrap();
    assert!((worst.learning_gain - (1.0 - 0.5 * 0.05 / 1.95)).abs() < 1e-12);
    assert_eq!(worst.freq_hz, 500.0);

    let mut rms = Vec::new();
    for _ in 0..60 {
        for (i, &ri) in r.iter().enumerate() {
            // y[i] depends on the input at i (no delay): read the correction, then measure.
            let y = plant.step(ri + learner.correction(i));
            learner.record(i, ri - y, 0.0).unwrap();
        }
        let rep = learner.end_cycle().unwrap();
        assert!(rep.event.is_none());
        rms.push(rep.metrics.rms_error);
    }
    for w in rms.windows(2) {
        assert!(w[1] < w[0], "RMS rose: {w:?}");
    }
    assert!(rms[59] < 1e-3 * rms[0], "{} vs {}", rms[59], rms[0]);
}

#[test]
fn unfiltered_p_type_diverges_and_the_watchdog_rolls_back() {
    let r = reference();
    let mut plant = SecondOrder::new(5.0, 0.7);
    settle(&mut plant, &r, 3);
    let law = LawConfig::p_type(1.0);

    // The analysis predicts growth: |1 − T| > 1 where T lags by more than 90° (above ~5 Hz).
    let filter = ZeroPhaseFilter::new(QFilter::None, TS).unwrap();
    let worst = analysis::worst_case(&law, &filter, TS, (1..=100).map(f64::from), |f| {
        plant.response(f)
    })
    .unwrap();
    assert!(worst.learning_gain > 1.2, "{worst:?}");

    // Without the watchdog: falls first, then grows by orders of magnitude (docs/ilc.md).
    {
        let mut p = plant;
        let cfg = IlcConfig {
            watchdog: NO_WATCHDOG,
            ..IlcConfig::with_law(law)
        };
        let mut l: Learner<N> = Learner::new(cfg, N).unwrap();
        let mut rms = Vec::new();
        let mut last_e = Vec::new();
        for _ in 0..60 {
            last_e = run_cycle(&mut p, &mut l, &r);
            rms.push(l.end_cycle().unwrap().metrics.rms_error);
        }
        assert!(rms[1] < 0.6 * rms[0]);
        assert!(rms[59] > 100.0 * rms[0], "{:?}", &rms[55..]);
        // The grown error sits where the analysis says |1 − LT| > 1.
        let spec = dft(&last_e);
        let (k_max, _) = spec[1..N / 2]
            .iter()
            .enumerate()
            .map(|(k, c)| (k + 1, c.norm()))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        let f = bin_hz(k_max, N);
        let at_peak = (Complex::ONE - plant.response(f)).norm();
        assert!(at_peak > 1.0, "dominant {f} Hz has |1 − T| = {at_peak}");
    }

    // With the default watchdog (window 10 × 1.25, best × 2, roll back).
    let mut l: Learner<N> = Learner::new(IlcConfig::with_law(law), N).unwrap();
    let mut reports = Vec::new();
    let mut event = None;
    for _ in 0..40 {
        let _ = run_cycle(&mut plant, &mut l, &r);
        let rep = l.end_cycle().unwrap();
        reports.push(rep);
        if rep.event.is_some() && event.is_none() {
            event = rep.event;
        }
    }
    let ev = event.expect("watchdog must fire");
    assert_eq!(ev.action, WatchdogAction::Rollback);
    let best = reports
        .iter()
        .take(ev.iteration as usize)
        .min_by(|a, b| a.metrics.rms_error.total_cmp(&b.metrics.rms_error))
        .unwrap();
    assert_eq!(ev.restored_iteration, best.metrics.iteration);
    match ev.trigger {
        Trigger::AboveBest { now, best: b, .. } => assert!(now > 2.0 * b),
        Trigger::WindowGrowth {
            now, then, window, ..
        } => {
            assert_eq!(window, 10);
            assert!(now > 1.25 * then);
        }
    }
    // Caught early: the error is at most 2.5 × the best, not the 100× of the unguarded run.
    assert!(reports[ev.iteration as usize].metrics.rms_error < 2.5 * best.metrics.rms_error);
    assert_eq!(l.state(), LearningState::RolledBack);
    assert_eq!(l.best_correction(), l.corrections());
    // After the rollback the correction is held: once the plant's transient from the
    // diverged cycle has died out (two cycles) every cycle repeats, with an error within 2 %
    // of the best cycle's (which ran with the tail of the cycle before it, not periodically).
    let after = &reports[ev.iteration as usize + 2..];
    assert!(after.len() > 20);
    for rep in after {
        assert!(rep.event.is_none());
        assert_eq!(rep.state, LearningState::RolledBack);
        let rel =
            (rep.metrics.rms_error - after[0].metrics.rms_error).abs() / after[0].metrics.rms_error;
        assert!(
            rel < 1e-9,
            "{} vs {}",
            rep.metrics.rms_error,
            after[0].metrics.rms_error
        );
    }
    let rel = (after[0].metrics.rms_error - best.metrics.rms_error).abs() / best.metrics.rms_error;
    assert!(
        rel < 0.02,
        "after rollback {} vs best {}",
        after[0].metrics.rms_error,
        best.metrics.rms_error
    );
}

#[test]
fn peak_growth_alone_triggers_when_watching_peaks() {
    // Same diverging law, watching only the peak with the window rule.
    let r = reference();
    let mut plant = SecondOrder::new(5.0, 0.7);
    settle(&mut plant, &r, 3);
    let cfg = IlcConfig {
        watchdog: WatchdogConfig {
            watched: ilc::Watched::Peak,
            best_factor: 1e9,
            window_iterations: 3,
            window_growth: 1.1,
            action: WatchdogAction::Freeze,
            ..WatchdogConfig::DEFAULT
        },
        ..IlcConfig::with_law(LawConfig::p_type(1.0))
    };
    let mut l: Learner<N> = Learner::new(cfg, N).unwrap();
    let mut peaks = Vec::new();
    for _ in 0..40 {
        let _ = run_cycle(&mut plant, &mut l, &r);
        let rep = l.end_cycle().unwrap();
        peaks.push(rep.metrics.max_abs_error);
        if let Some(ev) = rep.event {
            let k = ev.iteration as usize;
            assert_eq!(
                ev.trigger,
                Trigger::WindowGrowth {
                    measure: Measure::Peak,
                    now: peaks[k],
                    then: peaks[k - 3],
                    window: 3
                }
            );
            assert!(peaks[k] > 1.1 * peaks[k - 3]);
            // First time the rule holds.
            for j in 3..k {
                assert!(peaks[j] <= 1.1 * peaks[j - 3]);
            }
            assert_eq!(ev.restored_iteration, ev.iteration);
            assert_eq!(l.state(), LearningState::Frozen);
            return;
        }
    }
    panic!("no event; peaks {peaks:?}");
}

/// Predicted converged error RMS for the serial loop y = T'(r + u), e = E0 − T'u with
/// E0 = (1 − T)R/(1 + kc T) and T' = T/(1 + kc T) (current-cycle term with no delay),
/// from E∞ = (1 − Q)/(1 − Q(1 − L T')) · E0 at every DFT bin and Parseval.
fn predicted_floor(
    r: &[f64],
    plant: &SecondOrder,
    kp: f64,
    lead: u32,
    kc: f64,
    fc: f64,
    order: u8,
) -> f64 {
    predicted_floor_with(r, plant, kp, lead, kc, |f| butterworth_q(f, fc, order))
}

/// As [`predicted_floor`] with any zero-phase Q given by its magnitude `q_of(f)`.
fn predicted_floor_with(
    r: &[f64],
    plant: &SecondOrder,
    kp: f64,
    lead: u32,
    kc: f64,
    q_of: impl Fn(f64) -> f64,
) -> f64 {
    let rs = dft(r);
    let n = r.len();
    let mut sum = 0.0;
    for (k, rk) in rs.iter().enumerate() {
        let f = bin_hz(k, n);
        let w = 2.0 * core::f64::consts::PI * f * TS;
        let t = plant.response(f);
        let one_plus = Complex::ONE + t * kc;
        let t_eff = t / one_plus;
        let e0 = (Complex::ONE - t) * *rk / one_plus;
        let l = Complex::new((w * f64::from(lead)).cos(), (w * f64::from(lead)).sin()) * kp;
        let q = q_of(f);
        let ratio = Complex::from(1.0 - q) / (Complex::ONE - (Complex::ONE - l * t_eff) * q);
        sum += (ratio * e0).norm().powi(2);
    }
    sum.sqrt() / n as f64
}

fn q_lead_case(kc: f64) -> (Vec<f64>, f64) {
    let r = reference();
    let mut plant = SecondOrder::new(5.0, 0.7);
    settle(&mut plant, &r, 3);
    let (kp, lead, fc, order) = (0.8, 30, 20.0, 4);
    let cfg = IlcConfig {
        q_filter: QFilter::Butterworth {
            cutoff_hz: fc,
            order,
        },
        edge: Edge::Periodic,
        ..IlcConfig::with_law(LawConfig::p_type(kp).with_lead(lead).with_current(kc))
    };
    let mut l: Learner<N> = Learner::new(cfg, N).unwrap();
    // Analysis through the crate's helpers: monotonic convergence predicted.
    let worst = analysis::worst_case(&cfg.law, l.filter(), TS, (1..=500).map(f64::from), |f| {
        analysis::with_current_term(plant.response(f), kc, f, TS, 0)
    })
    .unwrap();
    assert!(worst.learning_gain < 0.95, "{worst:?}");
    let mut rms = Vec::new();
    for _ in 0..80 {
        let _ = run_cycle(&mut plant, &mut l, &r);
        let rep = l.end_cycle().unwrap();
        assert!(rep.event.is_none(), "{rep:?}");
        rms.push(rep.metrics.rms_error);
    }
    (rms, predicted_floor(&r, &plant, kp, lead, kc, fc, order))
}

#[test]
fn q_filtered_phase_lead_converges_monotonically_to_the_predicted_floor() {
    let (rms, floor) = q_lead_case(0.0);
    for w in rms.windows(2) {
        assert!(w[1] <= w[0] * (1.0 + 1e-9), "RMS rose: {w:?}");
    }
    assert!(rms[79] < 1e-3 * rms[0]);
    let rel = (rms[79] - floor).abs() / floor;
    assert!(rel < 1e-3, "final {} vs predicted {floor} ({rel})", rms[79]);
}

#[test]
fn current_cycle_term_converges_to_the_floor_predicted_with_the_effective_plant() {
    let (rms, floor) = q_lead_case(0.5);
    for w in rms.windows(2) {
        assert!(w[1] <= w[0] * (1.0 + 1e-9), "RMS rose: {w:?}");
    }
    let rel = (rms[79] - floor).abs() / floor;
    assert!(rel < 1e-3, "final {} vs predicted {floor} ({rel})", rms[79]);
    // The current-cycle feedback already lowers the first (unlearned) cycle's error.
    let (no_cite, _) = q_lead_case(0.0);
    assert!(rms[0] < no_cite[0]);
}

#[test]
fn designed_lead_and_q_converge_monotonically_on_the_plant() {
    let r = reference();
    let mut plant = SecondOrder::new(5.0, 0.7);
    settle(&mut plant, &r, 3);
    let spec = analysis::DesignSpec::default();
    let design = analysis::design_lead_and_q(&spec, TS, |f| plant.response(f)).unwrap();
    let QFilter::Butterworth { cutoff_hz, order } = design.q_filter else {
        panic!("{design:?}");
    };
    assert!(design.law.lead_samples > 0 && cutoff_hz > 5.0, "{design:?}");
    // Independent check of the claim on a fine grid, with the analytic Butterworth magnitude.
    for k in 1..=5000 {
        let f = f64::from(k) * 0.1;
        let w = 2.0 * core::f64::consts::PI * f * TS;
        let lead = f64::from(design.law.lead_samples);
        let l = Complex::new((w * lead).cos(), (w * lead).sin()) * spec.kp;
        let g = butterworth_q(f, cutoff_hz, order) * (Complex::ONE - l * plant.response(f)).norm();
        assert!(g <= 0.95 + 1e-3, "{f} Hz: {g}");
    }
    let cfg = IlcConfig {
        q_filter: design.q_filter,
        ..IlcConfig::with_law(design.law)
    };
    let mut l: Learner<N> = Learner::new(cfg, N).unwrap();
    // Between cycles, u_{k+1} − u_k = Q(1 − LT)(u_k − u_{k−1}), so the cycle-to-cycle change
    // of the error contracts by at least the designed max |Q(1 − LT)| ≤ 0.95 every iteration
    // (the error itself approaches its floor, not necessarily monotonically in RMS).
    let mut prev: Option<Vec<f64>> = None;
    let mut change = Vec::new();
    let mut rms = Vec::new();
    let mut peak = Vec::new();
    for _ in 0..150 {
        let e = run_cycle(&mut plant, &mut l, &r);
        let rep = l.end_cycle().unwrap();
        assert!(rep.event.is_none());
        rms.push(rep.metrics.rms_error);
        peak.push(rep.metrics.max_abs_error);
        if let Some(p) = &prev {
            let d: Vec<f64> = e.iter().zip(p).map(|(a, b)| a - b).collect();
            change.push(common::rms(&d));
        }
        prev = Some(e);
    }
    for w in change.windows(2).filter(|w| w[0] > 1e-12) {
        assert!(w[1] <= 0.96 * w[0], "change did not contract: {w:?}");
    }
    let floor = predicted_floor(
        &r,
        &plant,
        spec.kp,
        design.law.lead_samples,
        0.0,
        cutoff_hz,
        order,
    );
    let rel = (rms[149] - floor).abs() / floor;
    assert!(rel < 1e-2, "final {} vs predicted {floor}", rms[149]);
    assert!(
        rms[149] < 1e-2 * rms[0] && peak[149] < 2e-2 * peak[0],
        "{} {}",
        rms[149],
        peak[149]
    );
    eprintln!(
        "design {design:?}\nrms {:.3e} -> {:.3e} (floor {floor:.3e}), peak {:.3e} -> {:.3e}",
        rms[0], rms[149], peak[0], peak[149]
    );
}

#[test]
fn gaussian_q_with_lead_converges_to_the_predicted_floor() {
    let r = reference();
    let mut plant = SecondOrder::new(5.0, 0.7);
    settle(&mut plant, &r, 3);
    let (kp, lead, fc) = (0.8, 30, 15.0);
    let cfg = IlcConfig {
        q_filter: QFilter::Gaussian { cutoff_hz: fc },
        ..IlcConfig::with_law(LawConfig::p_type(kp).with_lead(lead))
    };
    let run = |cfg: IlcConfig, plant: &mut SecondOrder| {
        let mut l: Learner<N> = Learner::new(cfg, N).unwrap();
        let worst = l
            .analyse_worst((1..=500).map(f64::from), |f| plant.response(f))
            .unwrap();
        assert!(worst.learning_gain < 0.75, "{worst:?}");
        let reports: Vec<_> = (0..100)
            .map(|_| {
                let _ = run_cycle(plant, &mut l, &r);
                l.end_cycle().unwrap()
            })
            .collect();
        reports
    };
    let reports = run(cfg, &mut plant.clone());
    assert!(reports.iter().all(|r| r.event.is_none()));
    let rms: Vec<f64> = reports.iter().map(|r| r.metrics.rms_error).collect();
    // Gaussian response from its formula, exp(−(ln 2/2)(f/fc)²).
    let q_of = |f: f64| (-(2f64.ln() / 2.0) * (f / fc).powi(2)).exp();
    let floor = predicted_floor_with(&r, &plant, kp, lead, 0.0, q_of);
    let rel = (rms[99] - floor).abs() / floor;
    assert!(rel < 1e-3, "final {} vs predicted {floor}", rms[99]);
    assert!(rms[99] < 2e-2 * rms[0]);
    // The approach is not monotonic: the error undershoots the floor (around iteration 7)
    // and climbs back to it, its peak by about 31 % over 10 iterations.
    let (k_min, min) = rms
        .iter()
        .copied()
        .enumerate()
        .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
    assert!(
        min < 0.9 * floor && k_min < 20,
        "min {min} at {k_min}, floor {floor}"
    );
    // A tighter window rule (1.25) mistakes that climb for divergence and rolls back to the
    // undershooting cycle's correction, which then holds an error below the floor.
    let tight = IlcConfig {
        watchdog: WatchdogConfig {
            window_growth: 1.25,
            ..WatchdogConfig::DEFAULT
        },
        ..cfg
    };
    let reports = run(tight, &mut plant);
    let ev = reports.iter().find_map(|r| r.event).unwrap();
    assert!(matches!(
        ev.trigger,
        Trigger::WindowGrowth {
            measure: Measure::Peak,
            ..
        }
    ));
    assert!(reports[99].metrics.rms_error < floor);
}
