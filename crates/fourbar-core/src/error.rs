//! Errors of the model core: one `Copy` enum per concern, values carried, hand-written `Display`.

use core::fmt;

/// A state at which the model cannot be evaluated.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum ModelError {
    /// The closed chain cannot be assembled at this input angle.
    Unreachable {
        /// The input angle, rad.
        theta1_rad: f64,
    },
    /// The constraint Jacobian is singular (parallel singularity) at this input angle.
    Singular {
        /// The input angle, rad.
        theta1_rad: f64,
    },
    /// A state component was NaN or infinite.
    NonFinite,
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Unreachable { theta1_rad } => {
                write!(f, "the linkage cannot close at theta1 = {theta1_rad} rad")
            }
            Self::Singular { theta1_rad } => write!(
                f,
                "the constraint Jacobian is singular (parallel singularity) at theta1 = {theta1_rad} rad"
            ),
            Self::NonFinite => write!(f, "a state value is NaN or infinite"),
        }
    }
}

impl core::error::Error for ModelError {}
