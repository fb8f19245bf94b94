//! Python objects ⇄ TOML values: the one interchange format for parameters and configuration,
//! so keyword arguments, dicts and TOML files all go through the same serde structs (with
//! their `deny_unknown_fields` and defaults) and produce the same error messages.
//! TOML rather than JSON because TOML floats hold NaN and ±inf, which then reach the
//! validators and get a message naming the field.

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use crate::error::Error;

/// Converts a Python value (dict, list/tuple, str, bool, int, float; `None` entries of a dict
/// are dropped, meaning "use the default") to a TOML value; `path` names it in errors.
///
/// # Errors
/// [`Error::Config`] for an unsupported type or a non-string key.
pub fn py_to_toml(obj: &Bound<'_, PyAny>, path: &str) -> Result<toml::Value, Error> {
    let bad = |what: String| Error::Config {
        message: format!(
            "{}: {what}",
            if path.is_empty() { "<config>" } else { path }
        ),
    };
    // bool before int: Python's bool is a subclass of int.
    if obj.is_instance_of::<PyBool>() {
        return obj
            .extract::<bool>()
            .map(toml::Value::Boolean)
            .map_err(|e| bad(e.to_string()));
    }
    if obj.is_instance_of::<PyInt>() {
        return match obj.extract::<i64>() {
            Ok(i) => Ok(toml::Value::Integer(i)),
            Err(_) => Err(bad("integer out of the 64-bit range".to_owned())),
        };
    }
    if obj.is_instance_of::<PyFloat>() {
        return obj
            .extract::<f64>()
            .map(toml::Value::Float)
            .map_err(|e| bad(e.to_string()));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return s
            .extract::<String>()
            .map(toml::Value::String)
            .map_err(|e| bad(e.to_string()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut table = toml::Table::new();
        for (k, v) in d.iter() {
            let key: String = k
                .extract()
                .map_err(|_| bad(format!("keys must be strings, got {k}")))?;
            if v.is_none() {
                continue;
            }
            let sub = if path.is_empty() {
                key.clone()
            } else {
                format!("{path}.{key}")
            };
            table.insert(key, py_to_toml(&v, &sub)?);
        }
        return Ok(toml::Value::Table(table));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut items = Vec::new();
        for (i, v) in obj.try_iter().map_err(|e| bad(e.to_string()))?.enumerate() {
            let v = v.map_err(|e| bad(e.to_string()))?;
            items.push(py_to_toml(&v, &format!("{path}[{i}]"))?);
        }
        return Ok(toml::Value::Array(items));
    }
    // numpy scalars: np.int64 has __index__, np.float32 only __float__.
    if let Ok(i) = obj
        .call_method0("__index__")
        .and_then(|i| i.extract::<i64>())
    {
        return Ok(toml::Value::Integer(i));
    }
    if let Ok(f) = obj
        .call_method0("__float__")
        .and_then(|f| f.extract::<f64>())
    {
        return Ok(toml::Value::Float(f));
    }
    let ty = obj
        .get_type()
        .name()
        .map_or_else(|_| "?".to_owned(), |n| n.to_string());
    Err(bad(format!(
        "unsupported value of type {ty} (use dict, list, str, bool, int or float)"
    )))
}

/// Converts a TOML value to the corresponding Python object (tables become dicts).
///
/// # Errors
/// Only if Python fails to allocate.
pub fn toml_to_py<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => PyString::new(py, s).into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => PyFloat::new(py, *f).into_any(),
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Datetime(d) => PyString::new(py, &d.to_string()).into_any(),
        toml::Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| toml_to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, toml_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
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
