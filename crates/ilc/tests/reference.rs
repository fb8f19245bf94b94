//! `Learner::end_cycle` against a plain reference written here from the definitions: metrics
//! by a sequential sum and search, the law by index arithmetic on an extended error, the
//! Butterworth Q from its analog poles (bilinear pole mapping) run over a long periodic or
//! constant prefix, the Gaussian Q as a direct convolution, u̇ and ü by central differences.
//! The crate's optimised paths (fused passes, short periodic warm-up, slice-based edges) must
//! agree to round-off.
#![allow(missing_docs)]
#![cfg(test)]

use core::f64::consts::PI;
use ilc::{Derivative, Edge, IlcConfig, Injection, LawConfig, Learner, QFilter, WatchdogConfig};

const TS: f64 = 1e-3;
/// Agreement asked of the optimised path, relative to the largest value of the quantity.
const TOL: f64 = 1e-13;

/// Index of sample `i` of an `n`-sample cycle after extension.
fn ext(i: isize, n: usize, edge: Edge) -> usize {
    let n = n as isize;
    (match edge {
        Edge::Periodic => i.rem_euclid(n),
        Edge::Hold => i.clamp(0, n - 1),
    }) as usize
}

/// One section `g (1 + z⁻¹)² / (1 + a1 z⁻¹ + a2 z⁻²)` of a causal low-pass.
#[derive(Clone, Copy)]
struct Section {
    g: f64,
    a1: f64,
    a2: f64,
}

/// One-way Butterworth sections whose forward-backward response is −3 dB at `fc_hz`: analog
/// poles k·e^{j(π/2 + π(2i+1)/(2N))} (k prewarped and raised so |H|⁴ = 1/2 at fc), mapped
/// by z = (1 + p)/(1 − p), double zero at z = −1, gain for unit DC.
fn butterworth_sections(fc_hz: f64, order: usize) -> Vec<Section> {
    let k = (PI * fc_hz * TS).tan() / (2f64.sqrt() - 1.0).powf(1.0 / (2.0 * order as f64));
    (0..order / 2)
        .map(|i| {
            let ang = PI / 2.0 + PI * (2 * i + 1) as f64 / (2 * order) as f64;
            let (pr, pi) = (k * ang.cos(), k * ang.sin());
            // z = (1 + p)/(1 − p) for complex p = pr + j·pi.
            let (nr, ni) = (1.0 + pr, pi);
            let (dr, di) = (1.0 - pr, -pi);
            let d2 = dr * dr + di * di;
            let (zr, zi) = ((nr * dr + ni * di) / d2, (ni * dr - nr * di) / d2);
            let a1 = -2.0 * zr;
            let a2 = zr * zr + zi * zi;
            Section {
                g: (1.0 + a1 + a2) / 4.0,
                a1,
                a2,
            }
        })
        .collect()
}

/// Direct-form-I recursion of `s` over `x` from rest; returns every output.
fn run(s: Section, x: &[f64]) -> Vec<f64> {
    let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
    x.iter()
        .map(|&x0| {
            let y0 = s.g * (x0 + 2.0 * x1 + x2) - s.a1 * y1 - s.a2 * y2;
            (x2, x1, y2, y1) = (x1, x0, y1, y0);
            y0
        })
        .collect()
}

/// One causal pass of `s` over the cycle `x` with the extension before it made explicit: 40 000
/// samples of earlier periods (periodic) or of the first value (hold), then the cycle.
fn causal(s: Section, x: &[f64], edge: Edge) -> Vec<f64> {
    let n = x.len();
    let pre = 40_000;
    let long: Vec<f64> = (0..pre + n)
        .map(|j| {
            let i = j as isize - pre as isize;
            match edge {
                Edge::Periodic => x[ext(i, n, edge)],
                Edge::Hold => x[ext(i.max(0), n, edge)],
            }
        })
        .collect();
    run(s, &long)[pre..].to_vec()
}

fn reference_filter(q: QFilter, x: &[f64], edge: Edge) -> Vec<f64> {
    let n = x.len();
    match q {
        QFilter::None => x.to_vec(),
        QFilter::Butterworth { cutoff_hz, order } => {
            let mut y = x.to_vec();
            for s in butterworth_sections(cutoff_hz, usize::from(order)) {
                y = causal(s, &y, edge);
                y.reverse();
                y = causal(s, &y, edge);
                y.reverse();
            }
            y
        }
        QFilter::Gaussian { cutoff_hz } => {
            let sigma = 2f64.ln().sqrt() / (2.0 * PI * cutoff_hz * TS);
            let half = (5.0 * sigma).ceil() as isize;
            let w: Vec<f64> = (-half..=half)
                .map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp())
                .collect();
            let sum: f64 = w.iter().sum();
            (0..n as isize)
                .map(|i| {
                    (-half..=half)
                        .zip(&w)
                        .map(|(k, wk)| wk / sum * x[ext(i + k, n, edge)])
                        .sum()
                })
                .collect()
        }
    }
}

/// `Q(u + L e)` from the definitions of `LawConfig`.
fn reference_learn(cfg: &IlcConfig, u: &[f64], e: &[f64], ed: &[f64]) -> Vec<f64> {
    let n = u.len();
    let (law, edge) = (cfg.law, cfg.edge);
    let at = |i: isize| e[ext(i, n, edge)];
    let mut integral = vec![0.0; n];
    for j in 1..n {
        integral[j] = integral[j - 1] + TS / 2.0 * (e[j] + e[j - 1]);
    }
    let inc: Vec<f64> = (0..n as isize)
        .map(|j| {
            let d = match law.derivative {
                Derivative::MeasuredVelocityError => ed[j as usize],
                Derivative::BackwardDifference => (at(j) - at(j - 1)) / TS,
                Derivative::CentralDifference => (at(j + 1) - at(j - 1)) / (2.0 * TS),
                Derivative::PerSampleDifference => at(j) - at(j - 1),
            };
            law.kp * at(j) + law.kd * d + law.ki * integral[j as usize]
        })
        .collect();
    let m = law.lead_samples as isize;
    let v: Vec<f64> = (0..n)
        .map(|i| u[i] + inc[ext(i as isize + m, n, edge)])
        .collect();
    reference_filter(cfg.q_filter, &v, edge)
}

fn max_abs(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |m, v| m.max(v.abs()))
}

/// max |a − b| ≤ tol, with a message naming what differs.
fn close(what: &str, cycle: usize, a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len());
    let worst = a
        .iter()
        .zip(b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max);
    assert!(
        worst <= tol,
        "{what}, cycle {cycle}: max difference {worst:e} > {tol:e}"
    );
}

/// Runs `cycles` cycles of synthetic, shrinking errors through the learner and the reference
/// side by side and compares everything `end_cycle` produces.
fn check(cfg: IlcConfig, n: usize, cycles: usize) {
    let mut l: Box<Learner<8192>> = Box::new(Learner::empty());
    l.configure(cfg, n).unwrap();
    let mut u = vec![0.0; n];
    for k in 0..cycles {
        let scale = 1e-3 * 0.8f64.powi(k as i32);
        let e: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / n as f64;
                let ripple = ((i * 7919 + k * 31) % 101) as f64 / 101.0 - 0.5;
                scale
                    * ((2.0 * PI * 3.0 * t).sin()
                        + 0.2 * (2.0 * PI * 90.0 * t).cos()
                        + 0.05 * ripple
                        + 0.3 * t)
            })
            .collect();
        let ed: Vec<f64> = e.iter().map(|v| 40.0 * v).collect();
        for i in 0..n {
            l.record(i, e[i], ed[i]).unwrap();
        }
        let report = l.end_cycle().unwrap();
        assert!(report.event.is_none(), "cycle {k}: the watchdog fired");

        // Metrics: sequential sum, first strict maximum.
        let m = report.metrics;
        let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        let (mut peak, mut at) = (0.0, 0);
        for (i, v) in e.iter().enumerate() {
            if v.abs() > peak {
                (peak, at) = (v.abs(), i);
            }
        }
        assert!(
            (m.rms_error - rms(&e)).abs() <= TOL * rms(&e),
            "cycle {k}: rms"
        );
        assert_eq!(
            (m.max_abs_error, m.max_abs_error_index),
            (peak, at),
            "cycle {k}"
        );
        assert!((m.rms_correction - rms(&u)).abs() <= TOL * rms(&u).max(1e-300));
        assert_eq!(m.max_abs_correction, max_abs(&u), "cycle {k}");
        assert_eq!((report.best_iteration, m.iteration), (k as u32, k as u32));

        // The correction of this cycle became the best; the next one is Q(u + L e).
        close("best correction", k, l.best_correction(), &u, 0.0);
        let next = reference_learn(&cfg, &u, &e, &ed);
        let scale_u = max_abs(&next);
        close("correction", k, l.corrections(), &next, TOL * scale_u);
        // Central differences of the stored correction; a difference δ in u moves u̇ by up to
        // δ/Ts and ü by up to 4δ/Ts², so the tolerances scale accordingly.
        let rate: Vec<f64> = (0..n as isize)
            .map(|i| (next[ext(i + 1, n, cfg.edge)] - next[ext(i - 1, n, cfg.edge)]) / (2.0 * TS))
            .collect();
        let accel: Vec<f64> = (0..n as isize)
            .map(|i| {
                (next[ext(i + 1, n, cfg.edge)] - 2.0 * next[i as usize]
                    + next[ext(i - 1, n, cfg.edge)])
                    / (TS * TS)
            })
            .collect();
        close("rate", k, l.correction_rates(), &rate, TOL * scale_u / TS);
        close(
            "accel",
            k,
            l.correction_accels(),
            &accel,
            4.0 * TOL * scale_u / (TS * TS),
        );
        u = next;
        // Continue from the learner's own correction so differences do not pile up.
        u.copy_from_slice(l.corrections());
    }
}

fn config(law: LawConfig, q_filter: QFilter, edge: Edge) -> IlcConfig {
    IlcConfig {
        ts_s: TS,
        law,
        q_filter,
        edge,
        injection: Injection::SerialFull,
        watchdog: WatchdogConfig {
            floor: 1e-10,
            ..WatchdogConfig::DEFAULT
        },
    }
}

/// The project's default law (crates/fourbar/src/config.rs `IlcSection::default` through
/// `to_ilc`) on the thesis cycle: P-type kp = 0.65, Butterworth order 2 at 20 Hz, periodic,
/// 3000 samples.
#[test]
fn default_law_matches_the_reference() {
    let q = QFilter::Butterworth {
        cutoff_hz: 20.0,
        order: 2,
    };
    check(config(LawConfig::p_type(0.65), q, Edge::Periodic), 3000, 5);
}

#[test]
fn fourth_order_hold_edges_with_lead_match_the_reference() {
    let q = QFilter::Butterworth {
        cutoff_hz: 35.0,
        order: 4,
    };
    check(
        config(LawConfig::p_type(0.5).with_lead(15), q, Edge::Hold),
        1200,
        4,
    );
}

/// 257 samples: shorter than the sixth-order sections' warm-up, so it wraps several periods.
#[test]
fn sixth_order_periodic_pd_central_on_a_short_cycle_matches_the_reference() {
    let q = QFilter::Butterworth {
        cutoff_hz: 50.0,
        order: 6,
    };
    let law = LawConfig::pd_type(0.5, 0.002, Derivative::CentralDifference).with_lead(3);
    check(config(law, q, Edge::Periodic), 257, 4);
}

#[test]
fn gaussian_hold_pid_matches_the_reference() {
    let law = LawConfig::pid_type(0.4, 1.0, 0.001, Derivative::BackwardDifference).with_lead(30);
    check(
        config(law, QFilter::Gaussian { cutoff_hz: 40.0 }, Edge::Hold),
        1500,
        3,
    );
}

/// Lead longer than the cycle (it wraps) and the measured velocity error as ė.
#[test]
fn gaussian_periodic_measured_derivative_long_lead_matches_the_reference() {
    let law = LawConfig::pd_type(0.4, 0.001, Derivative::MeasuredVelocityError).with_lead(1700);
    check(
        config(law, QFilter::Gaussian { cutoff_hz: 25.0 }, Edge::Periodic),
        1500,
        3,
    );
}

#[test]
fn unfiltered_per_sample_difference_hold_matches_the_reference() {
    let law = LawConfig::pd_type(0.4, 0.1, Derivative::PerSampleDifference).with_lead(2000);
    check(config(law, QFilter::None, Edge::Hold), 700, 3);
}
