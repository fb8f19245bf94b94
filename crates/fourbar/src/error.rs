//! The application's error type: one enum, each variant carrying what a user needs to fix the
//! input, with a one-line message (`thiserror`), the underlying error as its `source()`, and the
//! exit code the CLI maps it to.

use std::fmt;

use fourbar_core::ModelError;

/// A configuration value that cannot be used.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConfigError {
    /// The file (or `--flag`, or "default") the value came from.
    pub origin: String,
    /// The dotted field name (`simulation.period_s`), empty when unknown.
    pub field: String,
    /// 1-based line and column in the file, when known.
    pub line_col: Option<(usize, usize)>,
    /// Why the value is refused.
    pub reason: String,
}

impl std::error::Error for ConfigError {}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let origin = if self.origin.is_empty() {
            "configuration"
        } else {
            &self.origin
        };
        match self.line_col {
            Some((line, col)) => write!(f, "{origin}:{line}:{col}: ")?,
            None => write!(f, "{origin}: ")?,
        }
        let reason = prototype::error::readable(&self.reason);
        if self.field.is_empty() {
            write!(f, "{reason}")
        } else {
            write!(f, "field `{}`: {reason}", self.field)
        }
    }
}

/// Everything the application can fail with.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration file or a command-line value is invalid.
    #[error(transparent)]
    Config(ConfigError),
    /// A file could not be read.
    #[error("{path}: cannot read: {reason}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's reason.
        reason: String,
    },
    /// An output could not be written.
    #[error("{path}: cannot write: {reason}")]
    Write {
        /// The file.
        path: String,
        /// The operating system's reason.
        reason: String,
    },
    /// The model could not be evaluated during a simulation.
    #[error("simulation failed at iteration {iteration}, sample {sample}: {source}")]
    Simulation {
        /// 1-based iteration (0 outside the ILC cycles, e.g. inverse dynamics).
        iteration: usize,
        /// Sample within the cycle.
        sample: usize,
        /// What the model reported.
        source: ModelError,
    },
    /// The drive stopped the run (bus fault, drive fault, …) after an orderly stop.
    #[error("drive stopped the run: {reason}")]
    Drive {
        /// The reason and the drive's account of its stop.
        reason: String,
    },
    /// A mechanism file was refused (exit code 2: bad input).
    #[error("{0}")]
    Model(#[source] prototype::ImportError),
    /// The run was cancelled (SIGINT) before it finished.
    #[error("cancelled after {completed} completed iterations")]
    Cancelled {
        /// Iterations completed.
        completed: usize,
    },
}

/// The signal that cancelled the run (0: none yet); the signal handlers store it.
#[must_use]
pub fn cancel_signal() -> &'static std::sync::Arc<std::sync::atomic::AtomicUsize> {
    static SIGNAL: std::sync::OnceLock<std::sync::Arc<std::sync::atomic::AtomicUsize>> =
        std::sync::OnceLock::new();
    SIGNAL.get_or_init(|| std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0)))
}

impl Error {
    /// The process exit code: 2 for bad input, 1 for a failure while running, 128 + the signal
    /// for a cancelled run (130 for SIGINT, 143 for SIGTERM).
    #[must_use]
    pub fn exit_code(&self) -> i32 {
        match self {
            Self::Config(_) | Self::Io { .. } | Self::Model(_) => 2,
            Self::Write { .. } | Self::Simulation { .. } | Self::Drive { .. } => 1,
            Self::Cancelled { .. } => {
                match cancel_signal().load(std::sync::atomic::Ordering::Relaxed) {
                    0 => 130,
                    s => 128 + i32::try_from(s).unwrap_or(2),
                }
            }
        }
    }

    /// A configuration error for a command-line flag.
    #[must_use]
    pub fn flag(flag: &str, reason: impl Into<String>) -> Self {
        Self::Config(ConfigError {
            origin: format!("--{flag}"),
            field: String::new(),
            line_col: None,
            reason: reason.into(),
        })
    }

    /// A configuration error naming the dotted `field` (`simulation.period_s`); the origin is
    /// left for the caller that knows the file to fill in.
    #[must_use]
    pub fn field(field: &str, reason: impl fmt::Display) -> Self {
        Self::Config(ConfigError {
            origin: String::new(),
            field: field.to_owned(),
            line_col: None,
            reason: reason.to_string(),
        })
    }
}

/// The text of a configuration or mechanism file a user names: a regular file of at most
/// [`prototype::input::MAX_TEXT_BYTES`].
///
/// # Errors
/// [`Error::Io`] naming the file and why it was not read.
pub fn read_text(path: &std::path::Path) -> Result<String, Error> {
    prototype::input::read_text(path, prototype::input::MAX_TEXT_BYTES).map_err(|e| Error::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

impl From<fourbar_core::ControlError> for Error {
    fn from(e: fourbar_core::ControlError) -> Self {
        crate::controller::control_error(&e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_error_is_one_line_with_position() {
        let e = Error::Config(ConfigError {
            origin: "a.toml".into(),
            field: "ilc.kp".into(),
            line_col: Some((3, 5)),
            reason: "must be >= 0, got -1".into(),
        });
        assert_eq!(
            e.to_string(),
            "a.toml:3:5: field `ilc.kp`: must be >= 0, got -1"
        );
        assert_eq!(e.exit_code(), 2);
    }

    #[test]
    fn wrapped_errors_are_the_source() {
        use std::error::Error as _;
        let model = ModelError::NonFinite;
        let e = Error::Simulation {
            iteration: 3,
            sample: 7,
            source: model,
        };
        assert_eq!(
            e.to_string(),
            format!("simulation failed at iteration 3, sample 7: {model}")
        );
        let source = e.source().map(ToString::to_string);
        assert_eq!(source, Some(model.to_string()));
        assert!(Error::Drive { reason: "x".into() }.source().is_none());
    }
}
