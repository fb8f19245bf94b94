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
        let (rms_correction, max_abs_correction) = rms_and_max(correction);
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

/// (RMS per eq 5.1, max |x|, index of the max). Zeros for an empty slice.
///
/// Four interleaved partial sums and maxima (so the loop has no carried dependency on one
/// accumulator and vectorises), then a scan for the first sample at the peak: the index is the
/// same as a sequential "first strict maximum" search; the RMS can differ from a sequential
/// sum by round-off only. NaN samples never become the peak (they do poison the RMS).
pub fn rms_and_peak(x: &[f64]) -> (f64, f64, usize) {
    let (rms, peak) = rms_and_max(x);
    // The first sample whose |x| equals the peak is where a sequential search would have
    // stopped improving; a zero peak (all zeros or NaN) is reported at 0.
    let at = if peak > 0.0 {
        x.iter().position(|&v| libm::fabs(v) == peak).unwrap_or(0)
    } else {
        0
    };
    (rms, peak, at)
}

/// (RMS, max |x|) without the index search; zeros for an empty slice.
fn rms_and_max(x: &[f64]) -> (f64, f64) {
    if x.is_empty() {
        return (0.0, 0.0);
    }
    let mut sq = [0.0_f64; 4];
    let mut pk = [0.0_f64; 4];
    let chunks = x.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        if let [a, b, c, d] = *c {
            for (lane, v) in [a, b, c, d].into_iter().enumerate() {
                if let (Some(s), Some(p)) = (sq.get_mut(lane), pk.get_mut(lane)) {
                    *s += v * v;
                    let m = libm::fabs(v);
                    // `>` (not f64::max) so a NaN never wins, as in the sequential search.
                    *p = if m > *p { m } else { *p };
                }
            }
        }
    }
    let [s0, s1, s2, s3] = sq;
    let mut sum_sq = (s0 + s1) + (s2 + s3);
    let mut peak = pk.into_iter().fold(0.0, |p, m| if m > p { m } else { p });
    for &v in rest {
        sum_sq += v * v;
        let m = libm::fabs(v);
        if m > peak {
            peak = m;
        }
    }
    (libm::sqrt(sum_sq / x.len() as f64), peak)
}
