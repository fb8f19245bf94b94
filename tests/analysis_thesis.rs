//! The thesis's chapter-5 cases (`fourbar reproduce`, full 3-s cycle, 200 iterations, the
//! stated choices): what `fourbar analyze` predicts next to what the runner simulates. Slow in
//! a debug build, so ignored by default; run it with
//! `cargo test --release --test analysis_thesis -- --ignored --nocapture` for the table.
#![allow(missing_docs)]
#![cfg(test)]

use fourbar::analysis::{AnalysisOptions, analyze};
use fourbar::config::{Config, LawKind};
use fourbar::reproduce::{CASES, Choices, case_config};
use fourbar::runner::{RunOptions, run};

fn first_above(v: &[f64]) -> Option<usize> {
    v.iter()
        .skip(1)
        .position(|x| *x > v[0] || x.is_nan())
        .map(|i| i + 2)
}

#[test]
#[ignore = "200 iterations of the full thesis cycle per case: run in release"]
fn thesis_cases_predicted_and_simulated() {
    let mut base = Config::default();
    base.log.enabled = false;
    let choices = Choices::default();
    println!(
        "| case | max|Q(1-LT)| (mean T / worst) | growing from | rho | ||Q(I-LP)||2 | \
         predicted RMS > RMS1 at (lifted / freq) | simulated RMS > RMS1 at | RMS1 | RMS200 \
         predicted | RMS200 simulated |"
    );
    for case in &CASES {
        let mut cfg = case_config(&base, case, &choices);
        cfg.ilc.watchdog.enabled = false;
        let a = analyze(&cfg, &AnalysisOptions::default()).unwrap();
        let sim = run(&cfg, &RunOptions::default(), &mut ());
        let sim_rms: Vec<f64> = match &sim {
            Ok(r) => r.metrics.iter().map(|m| m.rms_rad).collect(),
            Err(_) => Vec::new(),
        };
        let pred_rms: Vec<f64> = a.prediction.iterations.iter().map(|p| p.rms_rad).collect();
        let f = &a.frequency;
        let growing = f
            .growing_bands_mean
            .first()
            .map_or_else(|| "-".to_owned(), |b| format!("{:.2} Hz", b.from_hz));
        let opt = |v: Option<usize>| v.map_or_else(|| "never".to_owned(), |k| k.to_string());
        let sim_div = match &sim {
            Ok(_) => opt(first_above(&sim_rms)),
            Err(e) => format!("sim failed: {e}"),
        };
        println!(
            "| {} | {:.4} / {:.4} | {growing} | {:.4} | {:.4} | {} / {} | {sim_div} | {:.3e} | {:.3e} | {} |",
            case.name,
            f.max_gain_mean,
            f.max_gain_worst,
            a.lifted.spectral_radius,
            a.lifted.norm2,
            opt(a.prediction.divergence_rms_iteration),
            f.iterations_to_divergence_mean
                .map_or_else(|| "never".to_owned(), |k| k.to_string()),
            a.first_rms_rad,
            pred_rms.last().copied().unwrap_or(f64::NAN),
            sim_rms.last().map_or_else(
                || "-".to_owned(),
                |v| format!("{v:.3e} (it {})", sim_rms.len())
            ),
        );
        // The prediction follows the simulation while both are finite and the error is not
        // in round-off (exact-model CT alone).
        if case.law != LawKind::None && !sim_rms.is_empty() {
            for (k, (p, s)) in pred_rms.iter().zip(&sim_rms).enumerate().take(50) {
                if s.is_finite() && *s < 1.0 {
                    assert!(
                        (p / s - 1.0).abs() < 0.1,
                        "{} iteration {}: {p} vs {s}",
                        case.name,
                        k + 1
                    );
                }
            }
        }
    }
}
