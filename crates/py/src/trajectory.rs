//! `fourbar.Poly7` and `fourbar.IlcCycle`: the thesis's reference trajectories sampled to
//! numpy arrays.

use fourbar_core::{CycleShape, IlcCycle, Poly7, Setpoint, Trajectory};
use numpy::ndarray::{ArrayD, ArrayViewD, IxDyn};
use pyo3::prelude::*;

use crate::error::Error;
use crate::robot::{ArrayArg, rows};
use crate::vectorize::evaluate;

/// Samples `traj` at every element of `t`, without the GIL.
fn sample_at<'py, T: Trajectory + Copy + Send + Sync>(
    py: Python<'py>,
    traj: T,
    t: ArrayViewD<'_, f64>,
) -> PyResult<Setpoints> {
    let t_owned = t.to_owned();
    let out = py.detach(|| {
        crate::error::no_panic(|| {
            evaluate(["t_s"], [t], move |[t]| {
                let s: Setpoint = traj.sample(t);
                Ok([s.pos_rad, s.vel_rad_s, s.acc_rad_s2, s.jerk_rad_s3])
            })
        })
    })?;
    Setpoints::new(py, t_owned, out)
}

/// Time samples `k·dt_s` for `k = 0 .. round(duration_s / dt_s)` (end excluded).
fn grid(duration_s: f64, dt_s: f64) -> Result<ArrayD<f64>, Error> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(Error::Config {
            message: format!("dt_s must be finite and > 0, got {dt_s}"),
        });
    }
    let n = (duration_s / dt_s).round();
    if !(1.0..=1e9).contains(&n) {
        return Err(Error::Config {
            message: format!(
                "{duration_s} s at dt_s = {dt_s} s is {n} samples: choose 1 to 1e9 samples"
            ),
        });
    }
    let n = n as usize;
    Ok(ArrayD::from_shape_fn(IxDyn(&[n]), |i| i[0] as f64 * dt_s))
}

/// Samples of a reference: ``t_s`` and the position, velocity, acceleration and jerk at each
/// time (arrays of the shape of ``t_s``).
#[pyclass(frozen, module = "fourbar._fourbar")]
pub struct Setpoints {
    /// Times of the samples, s.
    #[pyo3(get)]
    t_s: Py<PyAny>,
    /// Position θ1, rad.
    #[pyo3(get)]
    pos_rad: Py<PyAny>,
    /// Velocity θ̇1, rad/s.
    #[pyo3(get)]
    vel_rad_s: Py<PyAny>,
    /// Acceleration θ̈1, rad/s².
    #[pyo3(get)]
    acc_rad_s2: Py<PyAny>,
    /// Jerk, rad/s³.
    #[pyo3(get)]
    jerk_rad_s3: Py<PyAny>,
}

impl Setpoints {
    fn new(py: Python<'_>, t: ArrayD<f64>, out: ArrayD<f64>) -> PyResult<Self> {
        use numpy::IntoPyArray;
        let r = rows(py, out)?;
        let [pos, vel, acc, jerk] =
            <[Bound<'_, PyAny>; 4]>::try_from(r).map_err(|_| Error::Internal {
                message: "sampler returned the wrong number of rows".to_owned(),
            })?;
        Ok(Self {
            t_s: t.into_pyarray(py).into_any().unbind(),
            pos_rad: pos.unbind(),
            vel_rad_s: vel.unbind(),
            acc_rad_s2: acc.unbind(),
            jerk_rad_s3: jerk.unbind(),
        })
    }
}

#[pymethods]
impl Setpoints {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let shape = self.t_s.bind(py).getattr("shape")?.repr()?.to_string();
        Ok(format!("Setpoints(shape={shape})"))
    }
}

/// The rest-to-rest seventh-degree polynomial move (thesis 2.4, eq 2.65–2.74 corrected):
/// θ(t) = θ0 + (θf − θ0)(35s⁴ − 84s⁵ + 70s⁶ − 20s⁷), s = t/duration_s; at rest before 0 and
/// after ``duration_s``.
#[pyclass(frozen, module = "fourbar._fourbar", name = "Poly7")]
pub struct PyPoly7 {
    inner: Poly7,
}

#[pymethods]
impl PyPoly7 {
    #[new]
    #[pyo3(signature = (theta0_rad = 0.0, thetaf_rad = core::f64::consts::PI, duration_s = 0.5))]
    fn new(theta0_rad: f64, thetaf_rad: f64, duration_s: f64) -> Result<Self, Error> {
        let inner = Poly7::new(theta0_rad, thetaf_rad, duration_s);
        inner.validate().map_err(|e| Error::Config {
            message: format!("Poly7: {e}"),
        })?;
        Ok(Self { inner })
    }

    /// Start angle, rad.
    #[getter]
    fn theta0_rad(&self) -> f64 {
        self.inner.theta0_rad
    }
    /// End angle, rad.
    #[getter]
    fn thetaf_rad(&self) -> f64 {
        self.inner.thetaf_rad
    }
    /// Duration of the move, s.
    #[getter]
    fn duration_s(&self) -> f64 {
        self.inner.duration_s
    }
    /// Peak velocity (at mid-move), rad/s: (θf − θ0)·35/(16·duration_s).
    #[getter]
    fn peak_velocity_rad_s(&self) -> f64 {
        self.inner.peak_velocity_rad_s()
    }

    /// The move sampled at the times ``t_s`` (any shape).
    fn sample(&self, py: Python<'_>, t_s: ArrayArg<'_>) -> PyResult<Setpoints> {
        sample_at(py, self.inner, t_s.as_array())
    }

    /// The move sampled every ``dt_s`` from 0 over its duration (end excluded).
    #[pyo3(signature = (dt_s = 0.001))]
    fn sampled(&self, py: Python<'_>, dt_s: f64) -> PyResult<Setpoints> {
        let t = grid(self.inner.duration_s, dt_s)?;
        sample_at(py, self.inner, t.view())
    }

    fn __repr__(&self) -> String {
        format!(
            "Poly7(theta0_rad={:?}, thetaf_rad={:?}, duration_s={:?})",
            self.inner.theta0_rad, self.inner.thetaf_rad, self.inner.duration_s
        )
    }

    fn __getnewargs__(&self) -> (f64, f64, f64) {
        (
            self.inner.theta0_rad,
            self.inner.thetaf_rad,
            self.inner.duration_s,
        )
    }
}

fn shape_name(s: CycleShape) -> &'static str {
    match s {
        CycleShape::ThereAndBack => "there_and_back",
        CycleShape::FullRotation => "full_rotation",
        CycleShape::Exciting => "exciting",
    }
}

/// The periodic ILC reference of thesis 5.1.1 (Figure 5.3): dwell ``dwell_s`` at θ0, move to
/// θf in ``move_s``, dwell 2·``dwell_s``, move back (``"there_and_back"``) or on to θ0 + 2π
/// (``"full_rotation"``), dwell ``dwell_s``. Period 4·dwell_s + 2·move_s = 3 s by default.
/// Sampling wraps time periodically.
#[pyclass(frozen, module = "fourbar._fourbar", name = "IlcCycle")]
pub struct PyIlcCycle {
    inner: IlcCycle,
}

#[pymethods]
impl PyIlcCycle {
    #[new]
    #[pyo3(signature = (
        theta0_rad = 0.0,
        thetaf_rad = core::f64::consts::PI,
        dwell_s = 0.5,
        move_s = 0.5,
        shape = "there_and_back",
    ))]
    fn new(
        theta0_rad: f64,
        thetaf_rad: f64,
        dwell_s: f64,
        move_s: f64,
        shape: &str,
    ) -> Result<Self, Error> {
        let shape = match shape {
            "there_and_back" => CycleShape::ThereAndBack,
            "full_rotation" => CycleShape::FullRotation,
            other => {
                return Err(Error::Config {
                    message: format!(
                        "IlcCycle: shape must be \"there_and_back\" or \"full_rotation\", got {other:?}"
                    ),
                });
            }
        };
        let inner = IlcCycle {
            theta0_rad,
            thetaf_rad,
            dwell_s,
            move_s,
            shape,
            ..IlcCycle::THESIS
        };
        inner.validate().map_err(|e| Error::Config {
            message: format!("IlcCycle: {e}"),
        })?;
        Ok(Self { inner })
    }

    /// Rest angle at the start of the cycle, rad.
    #[getter]
    fn theta0_rad(&self) -> f64 {
        self.inner.theta0_rad
    }
    /// Angle reached by the first move, rad.
    #[getter]
    fn thetaf_rad(&self) -> f64 {
        self.inner.thetaf_rad
    }
    /// Dwell td, s.
    #[getter]
    fn dwell_s(&self) -> f64 {
        self.inner.dwell_s
    }
    /// Duration of each move, s.
    #[getter]
    fn move_s(&self) -> f64 {
        self.inner.move_s
    }
    /// ``"there_and_back"`` or ``"full_rotation"``.
    #[getter]
    fn shape(&self) -> &'static str {
        shape_name(self.inner.shape)
    }
    /// Period T = 4·dwell_s + 2·move_s, s.
    #[getter]
    fn period_s(&self) -> f64 {
        self.inner.period_s()
    }

    /// The cycle sampled at the times ``t_s`` (any shape; wraps periodically).
    fn sample(&self, py: Python<'_>, t_s: ArrayArg<'_>) -> PyResult<Setpoints> {
        sample_at(py, self.inner, t_s.as_array())
    }

    /// ``cycles`` periods sampled every ``dt_s`` from t = 0 (end excluded).
    #[pyo3(signature = (dt_s = 0.001, cycles = 1))]
    fn sampled(&self, py: Python<'_>, dt_s: f64, cycles: u32) -> PyResult<Setpoints> {
        let t = grid(self.inner.period_s() * f64::from(cycles), dt_s)?;
        sample_at(py, self.inner, t.view())
    }

    fn __repr__(&self) -> String {
        format!(
            "IlcCycle(theta0_rad={:?}, thetaf_rad={:?}, dwell_s={:?}, move_s={:?}, shape='{}')",
            self.inner.theta0_rad,
            self.inner.thetaf_rad,
            self.inner.dwell_s,
            self.inner.move_s,
            shape_name(self.inner.shape)
        )
    }

    fn __getnewargs__(&self) -> (f64, f64, f64, f64, &'static str) {
        (
            self.inner.theta0_rad,
            self.inner.thetaf_rad,
            self.inner.dwell_s,
            self.inner.move_s,
            shape_name(self.inner.shape),
        )
    }
}
