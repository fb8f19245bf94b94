//! The text form of an [`Analysis`]: a header with the verdict, then the frequency-domain,
//! lifted-system and prediction sections.

use std::fmt::Write as _;

use super::{Analysis, Band, FrequencyReport, LiftedReport, Prediction, converged};

impl Analysis {
    /// The report as text.
    #[must_use]
    pub fn text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "fourbar analyze: {}", self.description);
        let _ = writeln!(
            s,
            "linearised along the nominal first cycle ({} samples at {} s): RMS {:.4e} rad, \
             max |e| {:.4e} rad, {} saturated samples",
            self.samples,
            self.period_s,
            self.first_rms_rad,
            self.first_max_abs_rad,
            self.saturated_samples
        );
        let _ = writeln!(s, "verdict: {}", self.verdict);
        frequency_section(&mut s, &self.frequency, self.learning);
        lifted_section(&mut s, &self.lifted, self.samples);
        prediction_section(&mut s, &self.prediction);
        s
    }
}

fn frequency_section(s: &mut String, f: &FrequencyReport, learning: bool) {
    let _ = writeln!(
        s,
        "\nfrequency domain (T frozen at points of the cycle, DFT bins of the cycle):"
    );
    let _ = writeln!(
        s,
        "  max |Q(1-L*T)|, cycle-mean T:  {:.6} at {:.2} Hz",
        f.max_gain_mean, f.max_gain_mean_hz
    );
    let _ = writeln!(
        s,
        "  max |Q(1-L*T)|, worst point:   {:.6} at {:.2} Hz, t = {:.3} s",
        f.max_gain_worst, f.max_gain_worst_hz, f.max_gain_worst_t_s
    );
    let _ = writeln!(
        s,
        "  growing bands (mean T):  {}",
        bands(&f.growing_bands_mean)
    );
    let _ = writeln!(
        s,
        "  growing bands (worst):   {}",
        bands(&f.growing_bands_worst)
    );
    let _ = writeln!(
        s,
        "  iterations until the growing bins reach iteration 1's RMS: {} (mean T), {} (worst)",
        never_or(f.iterations_to_divergence_mean),
        never_or(f.iterations_to_divergence_worst)
    );
    let converged_error = match f.converged_rms_rad {
        Some(v) => format!("{v:.4e} rad RMS"),
        None if learning => "n/a (some bin grows)".to_owned(),
        None => "n/a (no learning)".to_owned(),
    };
    let _ = writeln!(
        s,
        "  converged error E∞ = (1-Q)/(1-Q(1-LT))·E1: {converged_error}"
    );
}

fn lifted_section(s: &mut String, l: &LiftedReport, samples: usize) {
    let _ = writeln!(s, "\nlifted system (N = {samples}):");
    let _ = writeln!(
        s,
        "  spectral radius of Q(I-LP): {:.6} ({})",
        l.spectral_radius,
        if l.spectral_radius_exact {
            "exact: lower-triangular map".to_owned()
        } else {
            estimate(l.spectral_radius_convergence)
        }
    );
    if let (Some(r), Some(c)) = (
        l.spectral_radius_carry_over,
        l.spectral_radius_carry_over_convergence,
    ) {
        let _ = writeln!(
            s,
            "  with the state carried between cycles: {r:.6} ({})",
            estimate(c)
        );
    }
    let _ = writeln!(
        s,
        "  ||Q(I-LP)||_2 = {:.6} (power iteration, last change {:.1e}{})",
        l.norm2,
        l.norm2_convergence,
        if converged(l.norm2_convergence) {
            ""
        } else {
            ": NOT CONVERGED, raise --norm-iterations"
        }
    );
    if let Some(v) = l.error_norm2 {
        let _ = writeln!(s, "  ||I-PL||_2 (error domain, Q = 1) = {v:.6}");
    }
}

fn prediction_section(s: &mut String, p: &Prediction) {
    let _ = writeln!(
        s,
        "\nlinear prediction ({} iterations with the learner):",
        p.iterations.len()
    );
    let _ = writeln!(
        s,
        "  {:>9}  {:>12}  {:>10}  {:>12}",
        "iteration", "RMS [rad]", "RMS/RMS1", "max|e| [rad]"
    );
    let first = p.iterations.first().map_or(1.0, |x| x.rms_rad);
    let last = p.iterations.len();
    for it in &p.iterations {
        if crate::runner::TABLE_ITERATIONS.contains(&it.iteration) || it.iteration == last {
            let _ = writeln!(
                s,
                "  {:>9}  {:>12.4e}  {:>10.3e}  {:>12.4e}",
                it.iteration,
                it.rms_rad,
                it.rms_rad / first,
                it.max_abs_rad
            );
        }
    }
    let _ = writeln!(
        s,
        "  min RMS {:.4e} rad at iteration {}; RMS above iteration 1's from: {}; max |e| from: {}",
        p.min_rms_rad,
        p.min_rms_iteration,
        never_or(p.divergence_rms_iteration),
        never_or(p.divergence_max_iteration)
    );
}

/// Up to six bands, then their count.
fn bands(b: &[Band]) -> String {
    if b.is_empty() {
        return "none".to_owned();
    }
    let mut t = String::new();
    for (i, band) in b.iter().take(6).enumerate() {
        if i > 0 {
            t.push_str(", ");
        }
        let _ = write!(
            t,
            "{:.2}-{:.2} Hz (max {:.4} at {:.2} Hz)",
            band.from_hz, band.to_hz, band.max_gain, band.at_hz
        );
    }
    if b.len() > 6 {
        let _ = write!(t, ", … ({} bands)", b.len());
    }
    t
}

/// How far a power iteration got.
fn estimate(change: f64) -> String {
    if converged(change) {
        format!("power-iteration estimate, last change {change:.1e}")
    } else {
        format!(
            "power-iteration estimate NOT CONVERGED (last change {change:.1e}); raise \
             --radius-iterations"
        )
    }
}

/// An iteration number, or "never".
fn never_or<T: ToString>(v: Option<T>) -> String {
    v.map_or_else(|| "never".to_owned(), |k| k.to_string())
}
