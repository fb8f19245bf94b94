//! `fourbar.Mechanism`: a one-degree-of-freedom model built from a URDF or MJCF file by the
//! `prototype` crate (thesis chapter 3), with the same vectorised dynamics as `Robot`.

use std::path::PathBuf;
use std::sync::Arc;

use fourbar_core::Model;
use prototype::planar::PlanarModel;
use pyo3::prelude::*;
use pyo3::types::PyType;

use crate::error::{Error, no_panic};
use crate::robot::{ArrayArg, single};
use crate::vectorize::evaluate;

/// A mechanism model built from a URDF or MJCF file (``Mechanism.from_file(path)``):
/// reduced dynamics about its actuated joint, every method vectorised like ``Robot``'s.
/// ``examples/fourbar.urdf`` describes the thesis robot and reproduces ``Robot()``.
#[pyclass(frozen, module = "fourbar._fourbar", name = "Mechanism")]
pub struct PyMechanism {
    model: Arc<PlanarModel>,
    path: String,
}

impl PyMechanism {
    fn eval<'py, const N: usize>(
        &self,
        py: Python<'py>,
        names: [&'static str; N],
        inputs: [ArrayArg<'_>; N],
        f: impl Fn(&PlanarModel, [f64; N]) -> Result<f64, fourbar_core::ModelError> + Send + Sync,
    ) -> PyResult<Bound<'py, PyAny>> {
        let views = inputs.each_ref().map(|a| a.as_array());
        let m = Arc::clone(&self.model);
        let out = py.detach(|| no_panic(|| evaluate(names, views, |x| Ok([f(&m, x)?]))))?;
        single(py, out)
    }
}

#[pymethods]
impl PyMechanism {
    /// Loads a URDF (``.urdf``) or MJCF (``.xml``) description.
    #[classmethod]
    fn from_file(_cls: &Bound<'_, PyType>, path: PathBuf) -> Result<Self, Error> {
        let shown = path.display().to_string();
        if !path.exists() {
            return Err(Error::FileNotFound { path: shown });
        }
        let model = prototype::load(&path).map_err(|e| Error::Config {
            message: e.to_string(),
        })?;
        Ok(Self {
            model: Arc::new(model),
            path: shown,
        })
    }

    /// The file the model was built from.
    #[getter]
    fn path(&self) -> &str {
        &self.path
    }

    /// Motor turns per turn of the actuated joint.
    #[getter]
    fn transmission_ratio(&self) -> f64 {
        self.model.transmission_ratio()
    }

    /// Reduced inertia M̄ at the actuated joint, kg·m².
    fn mass<'py>(&self, py: Python<'py>, theta1_rad: ArrayArg<'_>) -> PyResult<Bound<'py, PyAny>> {
        self.eval(py, ["theta1_rad"], [theta1_rad], |m, [t]| {
            Ok(m.reduced(t, 0.0)?.mass_kgm2)
        })
    }

    /// Velocity-product term F̄(θ1, θ̇1), N·m.
    fn bias<'py>(
        &self,
        py: Python<'py>,
        theta1_rad: ArrayArg<'_>,
        theta1d_rad_s: ArrayArg<'_>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.eval(
            py,
            ["theta1_rad", "theta1d_rad_s"],
            [theta1_rad, theta1d_rad_s],
            |m, [t, td]| Ok(m.reduced(t, td)?.bias_nm),
        )
    }

    /// Inverse dynamics: link-side torque at the actuated joint, N·m.
    fn inverse_dynamics<'py>(
        &self,
        py: Python<'py>,
        theta1_rad: ArrayArg<'_>,
        theta1d_rad_s: ArrayArg<'_>,
        theta1dd_rad_s2: ArrayArg<'_>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.eval(
            py,
            ["theta1_rad", "theta1d_rad_s", "theta1dd_rad_s2"],
            [theta1_rad, theta1d_rad_s, theta1dd_rad_s2],
            |m, [t, td, tdd]| m.inverse_dynamics(t, td, tdd),
        )
    }

    /// Forward dynamics: acceleration of the actuated joint for a link-side torque, rad/s².
    fn forward_dynamics<'py>(
        &self,
        py: Python<'py>,
        theta1_rad: ArrayArg<'_>,
        theta1d_rad_s: ArrayArg<'_>,
        tau_link_nm: ArrayArg<'_>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.eval(
            py,
            ["theta1_rad", "theta1d_rad_s", "tau_link_nm"],
            [theta1_rad, theta1d_rad_s, tau_link_nm],
            |m, [t, td, tau]| m.forward_dynamics(t, td, tau),
        )
    }

    fn __repr__(&self) -> String {
        format!("Mechanism.from_file({:?})", self.path)
    }
}
