//! `fourbar analyze`'s predictions against simulations with the runner (the nonlinear plant,
//! computed torque on the perturbed model). A shortened cycle (0.2-s dwells, 0.3-s moves:
//! 1400 samples) keeps the debug build fast; every other choice is the thesis's or the
//! default configuration's.
#![allow(clippy::needless_range_loop, missing_docs)]
#![cfg(test)]

use fourbar::analysis::{Analysis, AnalysisOptions, analyze};
use fourbar::config::{Config, Injection, LawKind, QFilter};
use fourbar::runner::{IterationMetrics, RunOptions, RunResult, run};

fn short_cycle() -> Config {
    let mut cfg = Config::default();
    cfg.trajectory.dwell_s = 0.2;
    cfg.trajectory.move_s = 0.3;
    cfg.log.enabled = false;
    cfg.ilc.watchdog.enabled = false;
    cfg
}

fn predict(cfg: &Config, iterations: usize) -> Analysis {
    analyze(
        cfg,
        &AnalysisOptions {
            stride_samples: 60,
            norm_iterations: 30,
            radius_iterations: 60,
            predict_iterations: Some(iterations),
        },
    )
    .unwrap()
}

fn simulate(cfg: &Config, iterations: u32, keep_series: bool) -> RunResult {
    let mut c = cfg.clone();
    c.simulation.iterations = iterations;
    run(
        &c,
        &RunOptions {
            keep_series,
            ..RunOptions::default()
        },
        &mut (),
    )
    .unwrap()
}

/// The thesis's P-type law: serial position injection, no Q filter.
fn p_type(kp: f64) -> Config {
    let mut cfg = short_cycle();
    cfg.ilc.law = LawKind::P;
    cfg.ilc.kp = kp;
    cfg.ilc.injection = Injection::SerialPosition;
    cfg.ilc.q_filter = QFilter::None;
    cfg
}

#[test]
fn predicted_monotonic_law_never_increases_the_error() {
    // P-type kp 0.3 with serial-full injection and no Q: the error-domain map of the lifted
    // (periodic) system has ‖I − PL‖₂ < 1, so the error must fall in the 2-norm (RMS) at
    // every iteration.
    let mut cfg = p_type(0.3);
    cfg.ilc.injection = Injection::SerialFull;
    let k = 20;
    let a = predict(&cfg, k);
    let norm = a.lifted.error_norm2.expect("error-domain norm for Q = 1");
    assert!(norm < 1.0, "‖I − PL‖₂ = {norm}");
    let r = simulate(&cfg, k as u32, false);
    for w in r.metrics.windows(2) {
        assert!(
            w[1].rms_rad <= w[0].rms_rad,
            "RMS rose from {:.4e} to {:.4e} at iteration {}",
            w[0].rms_rad,
            w[1].rms_rad,
            w[1].iteration
        );
    }
    assert!(r.metrics[k - 1].rms_rad < 0.01 * r.metrics[0].rms_rad);
}

#[test]
fn correction_contracts_when_predicted() {
    // Every cycle from rest (the lifted model is then exact, not quasi-static), P-type kp 0.3
    // on the position reference with a 5-Hz zero-phase Butterworth Q: ‖Q(I − LP)‖₂ < 1
    // promises a contracting correction, ‖a_{k+1} − a_k‖ falling at every iteration.
    let mut cfg = p_type(0.3);
    cfg.simulation.operation = fourbar::config::Operation::Reset;
    cfg.ilc.q_filter = QFilter::Butterworth {
        cutoff_hz: 5.0,
        order: 4,
    };
    let k = 12;
    let a = predict(&cfg, k);
    assert!(a.lifted.norm2 < 1.0, "‖Q(I−LP)‖₂ = {}", a.lifted.norm2);
    let r = simulate(&cfg, k as u32, true);
    let s = r.series.unwrap();
    let n = s.samples;
    let row = |it: usize| &s.correction[(it - 1) * n..it * n];
    let step = |it: usize| -> f64 {
        row(it + 1)
            .iter()
            .zip(row(it))
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    for it in 1..k - 1 {
        assert!(
            step(it + 1) <= step(it),
            "correction step grew from {:.4e} to {:.4e} at iteration {}",
            step(it),
            step(it + 1),
            it + 1
        );
    }
}

/// DFT magnitude of one cycle at bin k.
fn bin(x: &[f64], k: usize) -> f64 {
    let n = x.len();
    let (mut re, mut im) = (0.0, 0.0);
    for (i, v) in x.iter().enumerate() {
        let ang = -2.0 * std::f64::consts::PI * ((k * i) % n) as f64 / n as f64;
        re += v * ang.cos();
        im += v * ang.sin();
    }
    re.hypot(im)
}

fn divergence_iteration(m: &[IterationMetrics]) -> Option<usize> {
    m.iter()
        .skip(1)
        .find(|x| x.rms_rad > m[0].rms_rad)
        .map(|x| x.iteration)
}

#[test]
fn p_type_half_gain_grows_where_and_when_predicted() {
    // Thesis Fig 5.7's law (kp = 0.5, serial position, unfiltered): the analysis predicts
    // growth above ~7 Hz, fastest near 14 Hz, the RMS passing iteration 1's at about
    // iteration 54 (linear prediction) or 62 (frequency estimate with the cycle-mean T).
    let cfg = p_type(0.5);
    let k = 70;
    let a = predict(&cfg, k);
    let f = &a.frequency;
    assert!(f.max_gain_mean > 1.0 && a.lifted.norm2 > 1.0);
    let band = f.growing_bands_mean.first().expect("a growing band");
    let predicted_lifted = a
        .prediction
        .divergence_rms_iteration
        .expect("predicted divergence");
    let predicted_freq = f.iterations_to_divergence_mean.expect("frequency estimate");

    let r = simulate(&cfg, k as u32, true);
    let simulated = divergence_iteration(&r.metrics).expect("simulated divergence");
    // Stated factors: the linear prediction within ±15 %, the frequency estimate within 2×.
    let ratio = predicted_lifted as f64 / simulated as f64;
    assert!(
        (0.85..=1.15).contains(&ratio),
        "lifted {predicted_lifted} vs simulated {simulated}"
    );
    let ratio = predicted_freq as f64 / simulated as f64;
    assert!(
        (0.5..=2.0).contains(&ratio),
        "frequency {predicted_freq} vs simulated {simulated}"
    );

    // Where it grows: over the last 20 iterations, the bin whose amplitude grew most is in the
    // predicted band, and its measured growth per iteration matches the predicted gain.
    let s = r.series.unwrap();
    let n = s.samples;
    let row = |it: usize| &s.error_rad[(it - 1) * n..it * n];
    let (late, early) = (row(k), row(k - 20));
    let mut best = (0, 0.0);
    for kb in 1..=n / 4 {
        let growth = bin(late, kb) - bin(early, kb);
        if growth > best.1 {
            best = (kb, growth);
        }
    }
    let row_of = |kb: usize| &f.rows[kb];
    let fastest_hz = row_of(best.0).freq_hz;
    assert!(
        (band.from_hz..=band.to_hz).contains(&fastest_hz),
        "fastest growth at {fastest_hz} Hz, predicted band {}-{} Hz",
        band.from_hz,
        band.to_hz
    );
    let measured = (bin(late, best.0) / bin(early, best.0)).powf(1.0 / 20.0);
    let predicted = row_of(best.0).gain_mean;
    assert!(
        (measured - predicted).abs() < 0.02,
        "growth per iteration at {fastest_hz} Hz: measured {measured:.4}, predicted {predicted:.4}"
    );
}

#[test]
fn q_filtered_law_settles_at_the_predicted_floor() {
    // The default law settles near 9.5e-5 rad RMS on this cycle by iteration 30.
    let cfg = short_cycle();
    let k = 35;
    let a = predict(&cfg, k);
    let r = simulate(&cfg, k as u32, false);
    let sim = r.metrics[k - 1].rms_rad;
    // It is a floor: the last five iterations agree within 1 %.
    for m in &r.metrics[k - 5..] {
        assert!(
            (m.rms_rad / sim - 1.0).abs() < 0.01,
            "{:.4e} vs {sim:.4e}",
            m.rms_rad
        );
    }
    let lifted = a.prediction.final_rms_rad;
    let formula = a
        .frequency
        .converged_rms_rad
        .expect("E∞ where it converges");
    // Stated tolerances: the linear prediction within 3 %; docs/ilc.md's E∞ formula with the
    // cycle-mean frozen T (an LTI approximation of an LTV loop) within a factor 1.5.
    assert!(
        (lifted / sim - 1.0).abs() < 0.03,
        "lifted floor {lifted:.4e} vs simulated {sim:.4e}"
    );
    assert!(
        (1.0 / 1.5..=1.5).contains(&(formula / sim)),
        "E∞ {formula:.4e} vs simulated {sim:.4e}"
    );
}

#[test]
fn small_gain_p_type_prediction_tracks_the_simulation() {
    // Thesis kp = 0.05: slow fall, growth predicted only after hundreds of iterations.
    let cfg = p_type(0.05);
    let k = 30;
    let a = predict(&cfg, k);
    let r = simulate(&cfg, k as u32, false);
    for (p, m) in a.prediction.iterations.iter().zip(&r.metrics) {
        assert!(
            (p.rms_rad / m.rms_rad - 1.0).abs() < 0.01,
            "iteration {}: predicted {:.4e}, simulated {:.4e}",
            p.iteration,
            p.rms_rad,
            m.rms_rad
        );
    }
    let kdiv = a
        .frequency
        .iterations_to_divergence_mean
        .expect("slow growth");
    assert!(kdiv > 200, "{kdiv}");
}
