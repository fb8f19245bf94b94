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

use crate::complex::Complex;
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
    let q = Complex::real(filter.frequency_response(freq_hz));
    let learning_map = q * (Complex::ONE - l * t);
    FrequencyPoint {
        freq_hz,
        l,
        q,
        t,
        learning_map,
        learning_gain: learning_map.abs(),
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
