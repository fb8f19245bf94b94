//! `fourbar.Robot`: the thesis four-bar model, every method vectorised over numpy arrays.

use std::path::PathBuf;

use fourbar_core::{FourBarModel, Model, RobotParams};
use numpy::ndarray::{ArrayD, ArrayViewD, Axis};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLikeDyn};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple, PyType};

use crate::convert::{from_py, from_toml, to_py, to_toml};
use crate::error::{Error, no_panic};
use crate::vectorize::evaluate;

/// An array argument: anything numpy can turn into a float64 array (scalars, lists, arrays of
/// any dtype that casts).
pub type ArrayArg<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;

/// Builds a validated model from TOML-shaped parameters.
pub fn params_from_toml(value: toml::Value, what: &str) -> Result<FourBarModel, Error> {
    model_of(from_toml(value, what)?, what)
}

/// Builds a validated model from parameters; `what` names them in errors.
fn model_of(params: RobotParams, what: &str) -> Result<FourBarModel, Error> {
    FourBarModel::new(params).map_err(|e| Error::Config {
        message: format!("{what}: {e}"),
    })
}

/// Hands an owned `[K, shape…]` result to numpy and returns its K rows as zero-copy views.
pub fn rows(py: Python<'_>, out: ArrayD<f64>) -> PyResult<Vec<Bound<'_, PyAny>>> {
    let k = out.len_of(Axis(0));
    let arr = out.into_pyarray(py).into_any();
    (0..k).map(|i| arr.get_item(i)).collect()
}

/// A single-output result, reshaped to the broadcast shape (no copy).
pub fn single<'py>(py: Python<'py>, out: ArrayD<f64>) -> PyResult<Bound<'py, PyAny>> {
    let shape = out.shape()[1..].to_vec();
    let out = out
        .into_shape_with_order(shape)
        .map_err(|e| Error::Internal {
            message: e.to_string(),
        })?;
    Ok(out.into_pyarray(py).into_any())
}

/// Runs `evaluate` without the GIL, panics turned into errors.
fn run<const N: usize, const K: usize>(
    py: Python<'_>,
    names: [&'static str; N],
    inputs: [ArrayViewD<'_, f64>; N],
    f: impl Fn([f64; N]) -> Result<[f64; K], fourbar_core::ModelError> + Send,
) -> Result<ArrayD<f64>, Error> {
    py.detach(|| no_panic(|| evaluate(names, inputs, f)))
}

/// The four-bar robot of the thesis (or any parameter set), built from keyword arguments.
///
/// Every keyword is a field of the Rust `RobotParams` in SI units, with thesis Table 2.1 as the
/// default: ``d1_m, d2_m, d3_m, l_m, lc1_m, lc2_m, lc3_m, m1_kg, m2_kg, m3_kg, i1_kgm2,
/// i2_kgm2, i3_kgm2, transmission_ratio, rotor_inertia_kgm2, viscous_nms_per_rad, coulomb_nm,
/// coulomb_smoothing_rad_s, branch`` (``"up"`` or ``"down"``). Unknown keywords and parameter
/// sets that cannot close raise ``ConfigError`` (a ``ValueError``).
///
/// All model methods accept scalars or arrays of any shape, broadcast together by numpy's
/// rules, and return float64 arrays of the broadcast shape (0-d for scalars). NaN or infinite
/// inputs, and states where the chain cannot close, raise ``FourbarModelError``
/// (a ``ValueError``) naming the element.
#[pyclass(frozen, module = "fourbar._fourbar", name = "Robot")]
pub struct PyRobot {
    pub(crate) model: FourBarModel,
}

#[pymethods]
impl PyRobot {
    #[new]
    #[pyo3(signature = (**params))]
    fn new(params: Option<&Bound<'_, PyDict>>) -> Result<Self, Error> {
        let what = "Robot parameters";
        let params = match params {
            Some(d) => from_py(d.as_any(), what)?,
            None => RobotParams::default(),
        };
        Ok(Self {
            model: model_of(params, what)?,
        })
    }

    /// The robot described by a TOML file: either bare ``RobotParams`` keys, or an experiment
    /// configuration whose ``[robot]`` table is used.
    #[classmethod]
    fn from_toml(_cls: &Bound<'_, PyType>, path: PathBuf) -> Result<Self, Error> {
        let shown = path.display().to_string();
        let text = Error::read_text(&path, &shown)?;
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| Error::Config {
            message: format!("{shown}: {}", e.to_string().trim()),
        })?;
        let value = match table.remove("robot") {
            Some(robot @ toml::Value::Table(_)) => robot,
            Some(_) => {
                return Err(Error::Config {
                    message: format!("{shown}: `robot` must be a table"),
                });
            }
            None => toml::Value::Table(table),
        };
        Ok(Self {
            model: params_from_toml(value, &shown)?,
        })
    }

    /// The parameters as a dict (keyword names of the constructor).
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, self.model.params())
    }

    /// Grashof class of the linkage: ``"crank_rocker"`` for the thesis robot.
    #[getter]
    fn grashof(&self) -> &'static str {
        use fourbar_core::Grashof as G;
        match self.model.params().grashof() {
            G::CrankRocker => "crank_rocker",
            G::DoubleCrank => "double_crank",
            G::DoubleRocker => "double_rocker",
            G::RockerCrank => "rocker_crank",
            G::ChangePoint => "change_point",
            _ => "non_grashof",
        }
    }

    /// Motor turns per link turn (4 for the thesis's 1:4 pulley).
    #[getter]
    fn transmission_ratio(&self) -> f64 {
        self.model.transmission_ratio()
    }

    /// A copy with ``d_kgm2`` added to link 1's inertia (the thesis's model perturbation is
    /// +0.001 kg·m², section 5.1.2).
    fn with_link1_inertia_offset(&self, d_kgm2: f64) -> Result<Self, Error> {
        let p = self.model.params().with_link1_inertia_offset(d_kgm2);
        Ok(Self {
            model: FourBarModel::new(p).map_err(|e| Error::Config {
                message: format!("with_link1_inertia_offset({d_kgm2}): {e}"),
            })?,
        })
    }

    /// Raises ``ConfigError`` unless the chain closes everywhere in ``[theta_min_rad,
    /// theta_max_rad]``.
    fn check_range(&self, theta_min_rad: f64, theta_max_rad: f64) -> Result<(), Error> {
        self.model
            .params()
            .check_range(theta_min_rad, theta_max_rad)
            .map_err(|e| Error::Config {
                message: e.to_string(),
            })
    }

    /// Position kinematics and the velocity/acceleration ratios at ``theta1_rad``.
    fn kinematics(&self, py: Python<'_>, theta1_rad: ArrayArg<'_>) -> PyResult<Kinematics> {
        let m = self.model;
        let out = run(py, ["theta1_rad"], [theta1_rad.as_array()], move |[t]| {
            let r = m.ratios(t)?;
            let p = r.position;
            Ok([
                p.theta2_rad,
                p.theta3_rad,
                p.b_m[0],
                p.b_m[1],
                p.c_m[0],
                p.c_m[1],
                p.closure_residual_m,
                p.serial_margin_rad,
                p.transmission_angle_rad,
                p.parallel_margin_rad,
                r.dtheta2,
                r.dtheta3,
                r.d2theta2,
                r.d2theta3,
            ])
        })?;
        let np = py.import("numpy")?;
        let arr = out.into_pyarray(py).into_any();
        let row = |i: usize| -> PyResult<Py<PyAny>> { Ok(arr.get_item(i)?.unbind()) };
        // Points as (..., 2): the x/y rows moved to the last axis (a view, no copy).
        let point = |i: usize| -> PyResult<Py<PyAny>> {
            let slice = pyo3::types::PySlice::new(py, i as isize, i as isize + 2, 1);
            let rows = arr.get_item(slice)?;
            Ok(np.call_method1("moveaxis", (rows, 0, -1))?.unbind())
        };
        Ok(Kinematics {
            theta2_rad: row(0)?,
            theta3_rad: row(1)?,
            b_m: point(2)?,
            c_m: point(4)?,
            closure_residual_m: row(6)?,
            serial_margin_rad: row(7)?,
            transmission_angle_rad: row(8)?,
            parallel_margin_rad: row(9)?,
            dtheta2: row(10)?,
            dtheta3: row(11)?,
            d2theta2: row(12)?,
            d2theta3: row(13)?,
        })
    }

    /// Reduced inertia M̄(θ1) at the input joint, kg·m² (link side, with reflected rotor
    /// inertia).
    fn mass<'py>(&self, py: Python<'py>, theta1_rad: ArrayArg<'_>) -> PyResult<Bound<'py, PyAny>> {
        let m = self.model;
        let out = run(py, ["theta1_rad"], [theta1_rad.as_array()], move |[t]| {
            Ok([m.mass_kgm2(t)?])
        })?;
        single(py, out)
    }

    /// Velocity-product term F̄(θ1, θ̇1), N·m (thesis eq 2.63, corrected).
    fn bias<'py>(
        &self,
        py: Python<'py>,
        theta1_rad: ArrayArg<'_>,
        theta1d_rad_s: ArrayArg<'_>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = self.model;
        let out = run(
            py,
            ["theta1_rad", "theta1d_rad_s"],
            [theta1_rad.as_array(), theta1d_rad_s.as_array()],
            move |[t, td]| Ok([m.reduced(t, td)?.bias_nm]),
        )?;
        single(py, out)
    }

    /// Friction torque at θ̇1, N·m (link side, viscous + Coulomb of the parameters).
    fn friction<'py>(
        &self,
        py: Python<'py>,
        theta1d_rad_s: ArrayArg<'_>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = self.model;
        let out = run(
            py,
            ["theta1d_rad_s"],
            [theta1d_rad_s.as_array()],
            move |[td]| Ok([m.friction_nm(td)]),
        )?;
        single(py, out)
    }

    /// Inverse dynamics: link-side torque τ = M̄ θ̈1 + F̄ + friction, N·m.
    fn inverse_dynamics<'py>(
        &self,
        py: Python<'py>,
        theta1_rad: ArrayArg<'_>,
        theta1d_rad_s: ArrayArg<'_>,
        theta1dd_rad_s2: ArrayArg<'_>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = self.model;
        let out = run(
            py,
            ["theta1_rad", "theta1d_rad_s", "theta1dd_rad_s2"],
            [
                theta1_rad.as_array(),
                theta1d_rad_s.as_array(),
                theta1dd_rad_s2.as_array(),
            ],
            move |[t, td, tdd]| Ok([m.inverse_dynamics(t, td, tdd)?]),
        )?;
        single(py, out)
    }

    /// Forward dynamics: θ̈1 produced by the link-side torque ``tau_link_nm``, rad/s².
    fn forward_dynamics<'py>(
        &self,
        py: Python<'py>,
        theta1_rad: ArrayArg<'_>,
        theta1d_rad_s: ArrayArg<'_>,
        tau_link_nm: ArrayArg<'_>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = self.model;
        let out = run(
            py,
            ["theta1_rad", "theta1d_rad_s", "tau_link_nm"],
            [
                theta1_rad.as_array(),
                theta1d_rad_s.as_array(),
                tau_link_nm.as_array(),
            ],
            move |[t, td, tau]| Ok([m.forward_dynamics(t, td, tau)?]),
        )?;
        single(py, out)
    }

    /// Motor-side torque for a link-side torque: τ_link / transmission_ratio, N·m.
    fn motor_torque<'py>(
        &self,
        py: Python<'py>,
        tau_link_nm: ArrayArg<'_>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = self.model;
        let out = run(
            py,
            ["tau_link_nm"],
            [tau_link_nm.as_array()],
            move |[tau]| Ok([m.motor_torque_nm(tau)]),
        )?;
        single(py, out)
    }

    fn __repr__(&self) -> String {
        let p = self.model.params();
        if *p == RobotParams::THESIS {
            "Robot()  # thesis Table 2.1".to_owned()
        } else {
            let v = to_toml(p).ok();
            let mut parts = Vec::new();
            if let (Some(toml::Value::Table(t)), Ok(toml::Value::Table(d))) =
                (v, to_toml(&RobotParams::THESIS))
            {
                for (k, x) in &t {
                    if d.get(k) != Some(x) {
                        match x {
                            toml::Value::Float(f) => parts.push(format!("{k}={f:?}")),
                            toml::Value::String(s) => parts.push(format!("{k}='{s}'")),
                            other => parts.push(format!("{k}={other}")),
                        }
                    }
                }
            }
            format!("Robot({})", parts.join(", "))
        }
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<Self>()
            .is_ok_and(|o| o.get().model.params() == self.model.params())
    }

    /// Pickling (process pools): rebuilt from its parameters.
    fn __getnewargs_ex__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyAny>)> {
        Ok((PyTuple::empty(py), self.params(py)?))
    }
}

/// Kinematics at each θ1 (arrays of the input's shape; points have a trailing axis of 2).
#[pyclass(frozen, module = "fourbar._fourbar")]
pub struct Kinematics {
    /// θ2, angle of link 2 relative to link 1, rad.
    #[pyo3(get)]
    theta2_rad: Py<PyAny>,
    /// θ3, absolute angle of link 3 at P = (−l, 0), rad.
    #[pyo3(get)]
    theta3_rad: Py<PyAny>,
    /// Joint B (end of link 1), m, shape (..., 2).
    #[pyo3(get)]
    b_m: Py<PyAny>,
    /// Joint C (links 2 and 3), m, shape (..., 2).
    #[pyo3(get)]
    c_m: Py<PyAny>,
    /// Loop-closure residual, m (round-off for a correct solution).
    #[pyo3(get)]
    closure_residual_m: Py<PyAny>,
    /// Distance of θ2 from the serial singularities 0 and π, rad.
    #[pyo3(get)]
    serial_margin_rad: Py<PyAny>,
    /// Transmission angle at C, rad.
    #[pyo3(get)]
    transmission_angle_rad: Py<PyAny>,
    /// Distance of the transmission angle from the parallel singularities 0 and π, rad.
    #[pyo3(get)]
    parallel_margin_rad: Py<PyAny>,
    /// dθ2/dθ1.
    #[pyo3(get)]
    dtheta2: Py<PyAny>,
    /// dθ3/dθ1.
    #[pyo3(get)]
    dtheta3: Py<PyAny>,
    /// d²θ2/dθ1², 1/rad.
    #[pyo3(get)]
    d2theta2: Py<PyAny>,
    /// d²θ3/dθ1², 1/rad.
    #[pyo3(get)]
    d2theta3: Py<PyAny>,
}

#[pymethods]
impl Kinematics {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let shape = self
            .theta2_rad
            .bind(py)
            .getattr("shape")?
            .repr()?
            .to_string();
        Ok(format!("Kinematics(shape={shape})"))
    }
}

/// Benchmark helper: inverse dynamics of the thesis robot at the given states (1-D arrays of
/// equal length) in a plain Rust loop over slices, no broadcasting; returns the wall time, s.
/// `fourbar.Robot.inverse_dynamics` on the same arrays, divided by this, is the binding's
/// overhead.
#[pyfunction]
pub fn _bench_inverse_dynamics_rust(
    py: Python<'_>,
    theta1_rad: numpy::PyReadonlyArray1<'_, f64>,
    theta1d_rad_s: numpy::PyReadonlyArray1<'_, f64>,
    theta1dd_rad_s2: numpy::PyReadonlyArray1<'_, f64>,
) -> PyResult<f64> {
    let (a, b, c) = (
        theta1_rad.as_slice()?,
        theta1d_rad_s.as_slice()?,
        theta1dd_rad_s2.as_slice()?,
    );
    let model = FourBarModel::thesis();
    let elapsed = py.detach(|| {
        no_panic(|| {
            let start = std::time::Instant::now();
            let mut out = vec![0.0; a.len()];
            for (o, ((&t, &td), &tdd)) in out.iter_mut().zip(a.iter().zip(b).zip(c)) {
                *o = model
                    .inverse_dynamics(t, td, tdd)
                    .map_err(|source| Error::Model {
                        source,
                        index: vec![],
                    })?;
            }
            let elapsed = start.elapsed().as_secs_f64();
            std::hint::black_box(out);
            Ok(elapsed)
        })
    })?;
    Ok(elapsed)
}
