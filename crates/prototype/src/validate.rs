//! Validation as the thesis did it (section 2.6, Fig 2.11–2.12): the torque an imported model
//! needs along the thesis cycle against the hand-derived [`FourBarModel`], sample by sample,
//! with the peak of each and the largest difference.

use std::fmt::Write as _;

use fourbar_core::{FourBarModel, IlcCycle, Model, ModelError, Trajectory};

/// What to compare and how strictly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValidateOptions {
    /// Largest allowed |τ_imported − τ_hand|, N·m (link side).
    pub tolerance_nm: f64,
    /// Sample period along the cycle, s.
    pub period_s: f64,
    /// The trajectory (default: the thesis 3-s cycle, 5.1.1).
    pub cycle: IlcCycle,
}

impl Default for ValidateOptions {
    fn default() -> Self {
        Self {
            tolerance_nm: 1e-9,
            period_s: 1e-3,
            cycle: IlcCycle::THESIS,
        }
    }
}

/// One sample of the comparison (one row of the CSV).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Time in the cycle, s.
    pub t_s: f64,
    /// θ1, rad.
    pub theta1_rad: f64,
    /// θ̇1, rad/s.
    pub theta1d_rad_s: f64,
    /// θ̈1, rad/s².
    pub theta1dd_rad_s2: f64,
    /// Link-side torque of the imported model, N·m.
    pub tau_imported_nm: f64,
    /// Link-side torque of the hand-derived model, N·m.
    pub tau_hand_nm: f64,
}

impl Sample {
    /// τ_imported − τ_hand, N·m (thesis Fig 2.12).
    #[must_use]
    pub fn difference_nm(&self) -> f64 {
        self.tau_imported_nm - self.tau_hand_nm
    }
}

/// The outcome of a comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct ValidationReport {
    /// Every sample, t = 0 to one period inclusive.
    pub samples: Vec<Sample>,
    /// max |τ_imported|, N·m.
    pub peak_imported_nm: f64,
    /// max |τ_hand|, N·m.
    pub peak_hand_nm: f64,
    /// max |τ_imported − τ_hand|, N·m.
    pub max_abs_difference_nm: f64,
    /// Where the largest difference occurs, s.
    pub at_t_s: f64,
    /// The tolerance used, N·m.
    pub tolerance_nm: f64,
    /// Transmission ratio of the imported model.
    pub imported_ratio: f64,
    /// Transmission ratio of the hand model.
    pub hand_ratio: f64,
}

impl ValidationReport {
    /// Whether the torque difference is within the tolerance and the transmission ratios agree
    /// (a different ratio would make every motor-side torque differ).
    #[must_use]
    pub fn passed(&self) -> bool {
        self.max_abs_difference_nm <= self.tolerance_nm && self.ratios_agree()
    }

    /// Whether the two transmission ratios agree to 1e-12 relative.
    #[must_use]
    pub fn ratios_agree(&self) -> bool {
        (self.imported_ratio - self.hand_ratio).abs() <= 1e-12 * self.hand_ratio.abs()
    }

    /// CSV of both torques and their difference: header
    /// `t_s,theta1_rad,theta1d_rad_s,theta1dd_rad_s2,tau_imported_nm,tau_hand_nm,difference_nm`.
    #[must_use]
    pub fn to_csv(&self) -> String {
        let mut s = String::with_capacity(self.samples.len() * 140);
        s.push_str(
            "t_s,theta1_rad,theta1d_rad_s,theta1dd_rad_s2,tau_imported_nm,tau_hand_nm,difference_nm\n",
        );
        for r in &self.samples {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{}",
                r.t_s,
                r.theta1_rad,
                r.theta1d_rad_s,
                r.theta1dd_rad_s2,
                r.tau_imported_nm,
                r.tau_hand_nm,
                r.difference_nm()
            );
        }
        s
    }
}

/// A model failure at one sample.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("the {model} model failed at t = {t_s} s: {source}")]
pub struct SampleError {
    /// Which model failed: "imported" or "hand-derived".
    pub model: &'static str,
    /// Time in the cycle, s.
    pub t_s: f64,
    /// The model's error.
    pub source: ModelError,
}

/// Most samples along the cycle `validate-model` evaluates (as many as a simulated cycle may
/// have): a tiny `--period-s` would otherwise allocate without bound.
pub const MAX_SAMPLES: usize = 16_384;

/// Compares `imported` with `hand` along `options.cycle`, sampled every `options.period_s`
/// (a non-positive period falls back to 1 ms).
///
/// # Errors
/// The first sample at which either model cannot be evaluated.
pub fn compare<A: Model, B: Model>(
    imported: &A,
    hand: &B,
    options: &ValidateOptions,
) -> Result<ValidationReport, SampleError> {
    let period = options.cycle.period_s();
    let dt = if options.period_s.is_finite() && options.period_s > 0.0 {
        options.period_s
    } else {
        1e-3
    };
    let n = (period / dt).round().max(1.0) as usize;
    let mut samples = Vec::with_capacity(n + 1);
    let mut report = ValidationReport {
        samples: Vec::new(),
        peak_imported_nm: 0.0,
        peak_hand_nm: 0.0,
        max_abs_difference_nm: 0.0,
        at_t_s: 0.0,
        tolerance_nm: options.tolerance_nm,
        imported_ratio: imported.transmission_ratio(),
        hand_ratio: hand.transmission_ratio(),
    };
    for i in 0..=n {
        let t_s = (i as f64 * dt).min(period);
        // t = T is the start of the next cycle.
        let sp = options.cycle.sample(if i == n { 0.0 } else { t_s });
        let tau = |m: &dyn Fn() -> Result<f64, ModelError>, model| {
            m().map_err(|source| SampleError { model, t_s, source })
        };
        let a = tau(
            &|| imported.inverse_dynamics(sp.pos_rad, sp.vel_rad_s, sp.acc_rad_s2),
            "imported",
        )?;
        let b = tau(
            &|| hand.inverse_dynamics(sp.pos_rad, sp.vel_rad_s, sp.acc_rad_s2),
            "hand-derived",
        )?;
        let s = Sample {
            t_s,
            theta1_rad: sp.pos_rad,
            theta1d_rad_s: sp.vel_rad_s,
            theta1dd_rad_s2: sp.acc_rad_s2,
            tau_imported_nm: a,
            tau_hand_nm: b,
        };
        report.peak_imported_nm = report.peak_imported_nm.max(a.abs());
        report.peak_hand_nm = report.peak_hand_nm.max(b.abs());
        let d = s.difference_nm().abs();
        // A NaN difference must fail the validation, so it wins over any number.
        if d.is_nan() || d > report.max_abs_difference_nm {
            report.max_abs_difference_nm = d;
            report.at_t_s = t_s;
        }
        samples.push(s);
    }
    report.samples = samples;
    Ok(report)
}

/// Compares an imported model with the hand-derived thesis robot (Table 2.1,
/// [`FourBarModel::thesis`]) along the thesis cycle.
///
/// # Errors
/// As [`compare`].
pub fn against_thesis_robot<A: Model>(
    imported: &A,
    options: &ValidateOptions,
) -> Result<ValidationReport, SampleError> {
    compare(imported, &FourBarModel::thesis(), options)
}
