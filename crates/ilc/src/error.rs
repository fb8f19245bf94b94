//! The crate's single error type.

use core::fmt;

/// Everything that can go wrong in this crate. `Copy`, and every variant carries the values
/// that made it fail so a log line can say what to change.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum IlcError {
    /// The trajectory's samples per cycle do not fit the buffers: `requested` is 0 or larger
    /// than the compile-time capacity `N`.
    CycleLength {
        /// Samples per cycle asked for (from the trajectory: period / Ts).
        requested: usize,
        /// Buffer capacity `N` of the learner.
        capacity: usize,
    },
    /// A sample index at or past the configured cycle length was recorded.
    SampleIndex {
        /// The offending index.
        index: usize,
        /// Configured samples per cycle.
        samples: usize,
    },
    /// A recorded error or error derivative was NaN or infinite; the sample was stored as 0.
    NonFinite {
        /// Sample index of the rejected value.
        index: usize,
    },
    /// A configuration value is out of its documented range.
    InvalidParameter {
        /// Field name as written in the config struct.
        name: &'static str,
        /// The rejected value (integers are converted to f64).
        value: f64,
    },
    /// The Gaussian Q filter needs more taps than the fixed kernel storage holds (its cutoff is
    /// too low for the sample period).
    KernelTooLong {
        /// Half-kernel length the cutoff needs.
        half_taps: usize,
        /// [`crate::MAX_GAUSSIAN_HALF_TAPS`].
        max: usize,
    },
    /// A slice handed to the learner has the wrong length.
    LengthMismatch {
        /// Configured samples per cycle.
        expected: usize,
        /// Length of the slice given.
        got: usize,
    },
    /// [`crate::analysis::design_lead_and_q`] found no Q cutoff above one grid step meeting
    /// the margin.
    NoRobustDesign {
        /// First frequency where |1 − L·T| exceeds 1 − margin with the best lead, Hz.
        learnable_hz: f64,
        /// The margin asked for.
        margin: f64,
    },
    /// The learner was built with [`crate::Learner::empty`] (or
    /// [`crate::NormOptimal::empty`]) and never configured.
    NotConfigured,
    /// The caller's [`crate::LtvSystem`] returned no model at this sample; the norm-optimal
    /// update changed nothing.
    ModelUnavailable {
        /// Sample index within the cycle.
        sample: usize,
    },
    /// The norm-optimal update met a non-finite value at this sample (in the error, the
    /// correction, the model, or the computed step, or a Riccati pivot that is not positive);
    /// the correction was left unchanged.
    NonFiniteUpdate {
        /// Sample index within the cycle.
        sample: usize,
    },
}

impl fmt::Display for IlcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::CycleLength {
                requested,
                capacity,
            } => write!(
                f,
                "cycle of {requested} samples does not fit the learner (capacity {capacity}, minimum 1); \
                 check the trajectory period and sample period, or raise N"
            ),
            Self::SampleIndex { index, samples } => write!(
                f,
                "sample index {index} is outside the cycle of {samples} samples"
            ),
            Self::NonFinite { index } => {
                write!(
                    f,
                    "non-finite error recorded at sample {index}; stored as 0"
                )
            }
            Self::InvalidParameter { name, value } => {
                write!(f, "ILC parameter `{name}` = {value} is out of range")
            }
            Self::KernelTooLong { half_taps, max } => write!(
                f,
                "Gaussian Q filter needs {half_taps} half-taps but at most {max} fit; raise cutoff_hz"
            ),
            Self::LengthMismatch { expected, got } => write!(
                f,
                "slice of {got} samples given where the cycle has {expected}"
            ),
            Self::NoRobustDesign {
                learnable_hz,
                margin,
            } => write!(
                f,
                "no lead/Q design meets margin {margin}: learning contracts only below \
                 {learnable_hz} Hz; lower kp or check T"
            ),
            Self::NotConfigured => write!(f, "ILC learner used before configure()"),
            Self::ModelUnavailable { sample } => write!(
                f,
                "the closed-loop model is not available at sample {sample}; correction unchanged"
            ),
            Self::NonFiniteUpdate { sample } => write!(
                f,
                "norm-optimal update: non-finite error, correction or model at sample {sample}; \
                 correction unchanged"
            ),
        }
    }
}

impl core::error::Error for IlcError {}
