//! Frequency-domain convergence analysis (Bristow, Tharayil & Alleyne, IEEE CSM 2006).
//!
//! Definitions, with ω = 2π·f·Ts and z = e^{jω}:
//! - `T(z)`: closed-loop map from the correction (where [`crate::Injection`] puts it) to the
//!   output. Supplied by the caller from its model; this crate knows nothing of the robot.
//! - `L(z)`: the learning law, [`LawConfig::frequency_response`].
//! - `Q(z)`: the zero-phase filter, [`ZeroPhaseFilter::frequency_response`] (real).
//! - Learning map `Q(1 − L·T)`: the factor by which the error (and correction) component at f
//!   changes per iteration. Sufficient condition for monotonic convergence:
//!   `max_f |Q(1 − L·T)| < 1`. Where `|1 − L·T| > 1` without Q, the error grows there
//!   every iteration (the classic late divergence).
//! - Converged error ratio `E∞/E₀ = (1 − Q) / (1 − Q(1 − L·T))`, E₀ the error with no
//!   learning.
//!
//! For cycles run back to back with [`crate::Edge::Periodic`], these are exact at the cycle's
//! DFT bins once the plant has reached its periodic steady state.

use crate::Complex;
use crate::filter::ZeroPhaseFilter;
use crate::law::LawConfig;

/// Analysis at one frequency.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FrequencyPoint {
    /// Frequency, Hz.
    pub freq_hz: f64,
    /// L(e^{jω}).
    pub l: Complex,
    /// Q(e^{jω}) (imaginary part 0).
    pub q: Complex,
    /// T(e^{jω}) as supplied.
    pub t: Complex,
    /// Q(1 − L·T).
    pub learning_map: Complex,
    /// |Q(1 − L·T)|: < 1 means this frequency converges monotonically.
    pub learning_gain: f64,
    /// (1 − Q)/(1 − Q(1 − L·T)): converged error over error without learning.
    pub converged_error_ratio: Complex,
}

/// Evaluates the law and filter at `freq_hz` against the caller's `t`. `filter` must be
/// designed for the same Ts as `ts_s`.
pub fn analyse(
    law: &LawConfig,
    filter: &ZeroPhaseFilter,
    ts_s: f64,
    freq_hz: f64,
    t: Complex,
) -> FrequencyPoint {
    let l = law.frequency_response(freq_hz, ts_s);
    let q = Complex::from(filter.frequency_response(freq_hz));
    let learning_map = q * (Complex::ONE - l * t);
    FrequencyPoint {
        freq_hz,
        l,
        q,
        t,
        learning_map,
        learning_gain: learning_map.norm(),
        converged_error_ratio: (Complex::ONE - q) / (Complex::ONE - learning_map),
    }
}

/// The frequency with the largest `|Q(1 − L·T)|` among `freqs_hz`, with `t_of(f)` giving
/// T(e^{j2πfTs}). `None` for an empty set of frequencies.
pub fn worst_case(
    law: &LawConfig,
    filter: &ZeroPhaseFilter,
    ts_s: f64,
    freqs_hz: impl IntoIterator<Item = f64>,
    mut t_of: impl FnMut(f64) -> Complex,
) -> Option<FrequencyPoint> {
    let mut worst: Option<FrequencyPoint> = None;
    for f in freqs_hz {
        let p = analyse(law, filter, ts_s, f, t_of(f));
        if worst.is_none_or(|w| p.learning_gain > w.learning_gain) {
            worst = Some(p);
        }
    }
    worst
}

/// The map the learner sees when the current-cycle term `kc` is active: with the correction
/// `u + kc·z^{−d}·e` and `e = r − T·(…)`, the map from the learned u to the output becomes
/// `T / (1 + kc·z^{−d}·T)`. `delay_samples` d = 0 if the caller records sample i before
/// reading `correction(i)`, 1 if it reads first.
pub fn with_current_term(
    t: Complex,
    kc: f64,
    freq_hz: f64,
    ts_s: f64,
    delay_samples: u32,
) -> Complex {
    let w = 2.0 * core::f64::consts::PI * freq_hz * ts_s;
    let delay = Complex::cis(-w * f64::from(delay_samples));
    t / (Complex::ONE + delay * t * kc)
}

/// What [`design_lead_and_q`] searches over.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct DesignSpec {
    /// Proportional learning gain, dimensionless. Default 0.5.
    pub kp: f64,
    /// Leads tried: 0..=max_lead_samples. Default 100.
    pub max_lead_samples: u32,
    /// Butterworth order of the Q filter (2, 4, 6, 8). Default 4.
    pub order: u8,
    /// Frequency grid step, Hz; the grid is step, 2·step, … up to Nyquist. Default 0.5.
    pub freq_step_hz: f64,
    /// Required robustness: max |Q(1 − L·T)| ≤ 1 − margin over the grid. Default 0.05.
    pub margin: f64,
}

impl Default for DesignSpec {
    fn default() -> Self {
        Self {
            kp: 0.5,
            max_lead_samples: 100,
            order: 4,
            freq_step_hz: 0.5,
            margin: 0.05,
        }
    }
}

/// Result of [`design_lead_and_q`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Design {
    /// P-type law with the chosen lead.
    pub law: LawConfig,
    /// Zero-phase Butterworth Q with the chosen cutoff.
    pub q_filter: crate::QFilter,
    /// First grid frequency where |1 − L·T| > 1 − margin with the chosen lead, Hz (the
    /// band learned with the required margin; Nyquist if never).
    pub learnable_hz: f64,
    /// The worst grid point with the chosen law and Q.
    pub worst: FrequencyPoint,
}

/// Designs a robust P-type law with phase lead and a zero-phase Q (the remedy of docs/ilc.md):
/// picks the lead m that pushes the first frequency where |1 − kp·z^m·T| exceeds 1 − margin
/// as high as possible, then the highest Butterworth cutoff (starting at 0.9 × Nyquist,
/// lowered in 10 % steps) for which max |Q(1 − L·T)| ≤ 1 − margin on the grid. `t_of(f)` gives
/// T(e^{j2πfTs}) at any frequency in Hz. Fails with [`crate::IlcError::InvalidParameter`]
/// naming the spec field if an input is out of range, or [`crate::IlcError::NoRobustDesign`]
/// if no cutoff above one grid step meets the margin.
///
/// The verdict holds on the grid; pick `freq_step_hz` no coarser than the resonances of T.
pub fn design_lead_and_q(
    spec: &DesignSpec,
    ts_s: f64,
    mut t_of: impl FnMut(f64) -> Complex,
) -> Result<Design, crate::IlcError> {
    use crate::{IlcError, QFilter};
    let nyquist = 0.5 / ts_s;
    if !(ts_s.is_finite() && ts_s > 0.0) {
        return Err(IlcError::InvalidParameter {
            name: "ts_s",
            value: ts_s,
        });
    }
    if !(spec.freq_step_hz.is_finite() && spec.freq_step_hz > 0.0 && spec.freq_step_hz < nyquist) {
        return Err(IlcError::InvalidParameter {
            name: "freq_step_hz",
            value: spec.freq_step_hz,
        });
    }
    if !(spec.margin.is_finite() && (0.0..1.0).contains(&spec.margin)) {
        return Err(IlcError::InvalidParameter {
            name: "margin",
            value: spec.margin,
        });
    }
    if !(spec.kp.is_finite() && spec.kp > 0.0) {
        return Err(IlcError::InvalidParameter {
            name: "kp",
            value: spec.kp,
        });
    }
    let steps = libm::floor(nyquist / spec.freq_step_hz) as u32;
    let grid = move || (1..=steps).map(move |k| f64::from(k) * spec.freq_step_hz);

    let mut best_lead = 0;
    let mut best_f = 0.0;
    for m in 0..=spec.max_lead_samples {
        let law = LawConfig::p_type(spec.kp).with_lead(m);
        let first_bad = grid()
            .find(|&f| {
                (Complex::ONE - law.frequency_response(f, ts_s) * t_of(f)).norm()
                    > 1.0 - spec.margin
            })
            .unwrap_or(nyquist);
        if first_bad > best_f {
            best_f = first_bad;
            best_lead = m;
        }
    }
    let law = LawConfig::p_type(spec.kp).with_lead(best_lead);
    let mut cutoff = 0.9 * nyquist;
    while cutoff >= spec.freq_step_hz {
        let q_filter = QFilter::Butterworth {
            cutoff_hz: cutoff,
            order: spec.order,
        };
        let filter = ZeroPhaseFilter::new(q_filter, ts_s)?;
        if let Some(worst) = worst_case(&law, &filter, ts_s, grid(), &mut t_of) {
            if worst.learning_gain <= 1.0 - spec.margin {
                return Ok(Design {
                    law,
                    q_filter,
                    learnable_hz: best_f,
                    worst,
                });
            }
        }
        cutoff *= 0.9;
    }
    Err(IlcError::NoRobustDesign {
        learnable_hz: best_f,
        margin: spec.margin,
    })
}
