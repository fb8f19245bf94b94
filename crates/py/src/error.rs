//! The binding's one error type, converted to a Python exception only at the edge
//! (`impl From<Error> for PyErr`). Each variant names what was wrong and, where it helps, what
//! to do about it.

use fourbar_core::ModelError;
use pyo3::PyErr;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};

pyo3::create_exception!(
    fourbar,
    FourbarModelError,
    PyValueError,
    "The model cannot be evaluated at a given state (the linkage cannot close, a singular \
     configuration, a non-finite value). A subclass of ValueError."
);

pyo3::create_exception!(
    fourbar,
    ConfigError,
    PyValueError,
    "A parameter set or experiment configuration is invalid (unknown key, wrong type, value out \
     of range). A subclass of ValueError."
);

pyo3::create_exception!(
    fourbar,
    SimulationError,
    PyRuntimeError,
    "The simulation could not continue (the plant left the reachable range, or a value went \
     non-finite, typically a diverging learning law). A subclass of RuntimeError."
);

/// Everything that can go wrong in the binding.
///
/// Not `Copy`: configuration errors carry the parser's message, array errors the offending
/// multi-index.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The model failed at one element of a vectorised call.
    #[error("{source}{}{}", at_element(.index), unreachable_hint(.source))]
    Model {
        /// The model's error.
        source: ModelError,
        /// Multi-index of the failing element in the broadcast shape.
        index: Vec<usize>,
    },
    /// An input element was NaN or infinite.
    #[error(
        "{name}{} is {value}: inputs must be finite (drop or fill NaN/inf first)",
        index_text(.index)
    )]
    NonFinite {
        /// The argument's name.
        name: &'static str,
        /// Multi-index of the element in the argument's broadcast shape.
        index: Vec<usize>,
        /// The value found.
        value: f64,
    },
    /// Input shapes that numpy's broadcasting rules cannot combine.
    #[error(
        "input shapes {} cannot be broadcast together (numpy rules: trailing axes must be \
         equal or 1)",
        shapes_text(.shapes)
    )]
    Broadcast {
        /// The argument shapes, in call order.
        shapes: Vec<Vec<usize>>,
    },
    /// A parameter set or configuration was rejected.
    #[error("{message}")]
    Config {
        /// What was wrong, including the key or field.
        message: String,
    },
    /// A file named by the caller does not exist.
    #[error("no such file: {path:?}")]
    FileNotFound {
        /// The path as given.
        path: String,
    },
    /// Any other I/O error on a file named by the caller.
    #[error("cannot read {path:?}: {message}")]
    Io {
        /// The path as given.
        path: String,
        /// The operating system's message.
        message: String,
    },
    /// The simulation failed (the plant left the reachable range or went non-finite).
    #[error("{message}; lower the gains, enable the watchdog, or add a Q filter")]
    Simulation {
        /// The runner's message, with iteration and sample.
        message: String,
    },
    /// A Rust panic caught at the binding's edge: a bug in fourbar, never a user error.
    #[error("internal error in fourbar (a bug, please report it): {message}")]
    Internal {
        /// The panic message, if it was a string.
        message: String,
    },
}

/// A multi-index as `[1, 2]`, nothing for a scalar.
fn index_text(index: &[usize]) -> String {
    if index.is_empty() {
        return String::new();
    }
    let parts: Vec<String> = index.iter().map(ToString::to_string).collect();
    format!("[{}]", parts.join(", "))
}

/// Where a vectorised call failed, nothing for a scalar call.
fn at_element(index: &[usize]) -> String {
    if index.is_empty() {
        String::new()
    } else {
        format!(
            " (at element {} of the broadcast inputs)",
            index_text(index)
        )
    }
}

/// What to do about an unreachable state.
fn unreachable_hint(source: &ModelError) -> &'static str {
    if matches!(source, ModelError::Unreachable { .. }) {
        "; check the link lengths or keep theta1 inside the reachable range"
    } else {
        ""
    }
}

/// Argument shapes as `[2, 3], [4]`.
fn shapes_text(shapes: &[Vec<usize>]) -> String {
    let parts: Vec<String> = shapes.iter().map(|s| format!("{s:?}")).collect();
    parts.join(", ")
}

impl From<Error> for PyErr {
    fn from(e: Error) -> Self {
        let msg = e.to_string();
        match e {
            Error::Model { .. } | Error::NonFinite { .. } => FourbarModelError::new_err(msg),
            Error::Broadcast { .. } => PyValueError::new_err(msg),
            Error::Config { .. } => ConfigError::new_err(msg),
            Error::FileNotFound { .. } => PyFileNotFoundError::new_err(msg),
            Error::Io { .. } => PyOSError::new_err(msg),
            Error::Simulation { .. } => SimulationError::new_err(msg),
            Error::Internal { .. } => PyRuntimeError::new_err(msg),
        }
    }
}

impl Error {
    /// Reads a configuration or model file: a regular file of bounded size (a device such as
    /// `/dev/zero` would otherwise be read until memory runs out).
    pub(crate) fn read_text(path: &std::path::Path, shown: &str) -> Result<String, Self> {
        use prototype::input::{InputError, MAX_TEXT_BYTES, read_text};
        read_text(path, MAX_TEXT_BYTES).map_err(|e| match e {
            InputError::Io {
                kind: std::io::ErrorKind::NotFound,
                ..
            } => Self::FileNotFound {
                path: shown.to_owned(),
            },
            other => Self::Io {
                path: shown.to_owned(),
                message: other.to_string(),
            },
        })
    }
}

/// Runs `f`, turning a panic into [`Error::Internal`] so that no Rust panic reaches Python as a
/// `PanicException` (which derives from `BaseException` and escapes `except Exception`).
pub(crate) fn no_panic<T>(f: impl FnOnce() -> Result<T, Error>) -> Result<T, Error> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "non-string panic payload".to_owned());
            Err(Error::Internal { message })
        }
    }
}
