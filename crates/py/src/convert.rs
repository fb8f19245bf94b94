//! Python objects ⇄ the serde types, through `pythonize`: dicts of keyword arguments, dicts
//! and TOML files all reach the same serde structs (with their `deny_unknown_fields` and
//! defaults, floats that may be NaN or ±inf for the validators to name) and produce the same
//! error messages; structs come back as dicts.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde::de::DeserializeOwned;

use crate::error::Error;

/// Converts a serialisable value (a configuration, parameters, a report, a TOML table) to
/// Python objects: structs and maps become dicts, sequences lists, `None` stays `None`.
///
/// # Errors
/// Only if Python fails to allocate.
pub fn to_py<'py, T: serde::Serialize + ?Sized>(
    py: Python<'py>,
    value: &T,
) -> PyResult<Bound<'py, PyAny>> {
    pythonize::pythonize(py, value).map_err(PyErr::from)
}

/// Deserialises `T` from Python objects (dicts, lists, str, bool, int, float and numpy
/// scalars); `origin` names the source in errors.
///
/// # Errors
/// [`Error::Config`] naming the origin, the dotted field and serde's reason (unknown field
/// with the list of known ones, wrong type, unknown variant, …).
pub fn from_py<T: DeserializeOwned>(obj: &Bound<'_, PyAny>, origin: &str) -> Result<T, Error> {
    let mut de = pythonize::Depythonizer::from_object(obj);
    serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let field = e.path().to_string();
        let field = if field == "." { String::new() } else { field };
        Error::Config {
            message: fourbar::error::ConfigError {
                origin: origin.to_owned(),
                field,
                line_col: None,
                reason: e.inner().to_string().trim().to_owned(),
            }
            .to_string(),
        }
    })
}

/// Merges the dict `over` into `base`, a dict of our own: dicts merge key by key, anything else
/// replaces, and `None` entries are left out (they mean "the default"). `path` names `over`
/// in errors. The one merge of the configuration's layers.
///
/// # Errors
/// [`Error::Config`] for a key that is not a string.
pub fn merge_into(
    base: &Bound<'_, PyDict>,
    over: &Bound<'_, PyDict>,
    path: &str,
) -> Result<(), Error> {
    let py_error = |e: PyErr| Error::Internal {
        message: format!("cannot merge the configuration: {e}"),
    };
    for (k, v) in over.iter() {
        let key: String = k.extract().map_err(|_| Error::Config {
            message: format!(
                "{}: keys must be strings, got {k}",
                if path.is_empty() { "<config>" } else { path }
            ),
        })?;
        if v.is_none() {
            continue;
        }
        let sub_path = if path.is_empty() {
            key.clone()
        } else {
            format!("{path}.{key}")
        };
        match v.cast::<PyDict>() {
            Ok(over_sub) => {
                let existing = base.get_item(&key).map_err(py_error)?;
                let sub = match existing.as_ref().and_then(|b| b.cast::<PyDict>().ok()) {
                    Some(b) => b.clone(),
                    None => {
                        let fresh = PyDict::new(base.py());
                        base.set_item(&key, &fresh).map_err(py_error)?;
                        fresh
                    }
                };
                merge_into(&sub, over_sub, &sub_path)?;
            }
            Err(_) => base.set_item(&key, v).map_err(py_error)?,
        }
    }
    Ok(())
}

/// Serialises `value` to a TOML value.
///
/// # Errors
/// [`Error::Internal`] if serde cannot represent it (a bug: our structs are all TOML-able).
pub fn to_toml<T: serde::Serialize>(value: &T) -> Result<toml::Value, Error> {
    toml::Value::try_from(value).map_err(|e| Error::Internal {
        message: format!("cannot serialise to TOML: {e}"),
    })
}

/// Deserialises `T` from a TOML value; `what` names it in errors.
///
/// # Errors
/// [`Error::Config`] with serde's message (unknown field with the list of known ones, wrong
/// type, …).
pub fn from_toml<T: serde::de::DeserializeOwned>(
    value: toml::Value,
    what: &str,
) -> Result<T, Error> {
    T::deserialize(value).map_err(|e| Error::Config {
        message: format!("{what}: {}", e.to_string().trim()),
    })
}
