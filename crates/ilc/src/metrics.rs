//! Per-iteration metrics of one recorded cycle.

/// What one cycle achieved. Errors are in the units of the recorded error (rad for a
/// position error), corrections in the units of the correction.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CycleMetrics {
    /// Iteration number k of the cycle these values describe (0 = first cycle, no learning yet).
    pub iteration: u32,
    /// Samples in the cycle, n of eq 5.1.
    pub samples: usize,
    /// RMS error, thesis eq 5.1: √(Σ e_i² / n).
    pub rms_error: f64,
    /// max |e_i| over the cycle (thesis Figure 5.10).
    pub max_abs_error: f64,
    /// Sample index of `max_abs_error` (first one on ties).
    pub max_abs_error_index: usize,
    /// RMS of the learned correction that was applied during the cycle.
    pub rms_correction: f64,
    /// max |u_i| of that correction.
    pub max_abs_correction: f64,
    /// Samples whose `record` call was refused (non-finite or out of range) this cycle.
    pub rejected_samples: u32,
}

impl CycleMetrics {
    /// Metrics of `error` and the `correction` that produced it.
    pub fn compute(iteration: u32, error: &[f64], correction: &[f64], rejected: u32) -> Self {
        let (rms_error, max_abs_error, max_abs_error_index) = rms_and_peak(error);
        let (rms_correction, max_abs_correction, _) = rms_and_peak(correction);
        Self {
            iteration,
            samples: error.len(),
            rms_error,
            max_abs_error,
            max_abs_error_index,
            rms_correction,
            max_abs_correction,
            rejected_samples: rejected,
        }
    }
}

/// (RMS per eq 5.1, max |x|, index of the first sample at the max). Zeros for an empty
/// slice. NaN samples never become the peak (they do poison the RMS).
pub fn rms_and_peak(x: &[f64]) -> (f64, f64, usize) {
    let mut sum_sq = 0.0;
    let (mut peak, mut at) = (0.0, 0);
    for (i, &v) in x.iter().enumerate() {
        sum_sq += v * v;
        let m = libm::fabs(v);
        // `>` (not f64::max) so a NaN never wins and the first of equal peaks is kept.
        if m > peak {
            (peak, at) = (m, i);
        }
    }
    if x.is_empty() {
        return (0.0, 0.0, 0);
    }
    (libm::sqrt(sum_sq / x.len() as f64), peak, at)
}
