# Hand-written stubs of the native module (crates/py/src), checked by `mypy.stubtest`.
from os import PathLike
from typing import Any, Literal, Mapping, Sequence, final

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str
__all__ = [
    "ConfigError",
    "FourbarModelError",
    "IlcCycle",
    "Kinematics",
    "Mechanism",
    "Poly7",
    "Robot",
    "Setpoints",
    "SimulationError",
    "__version__",
]

_Array = NDArray[np.float64]
_Branch = Literal["up", "down"]
_Shape = Literal["there_and_back", "full_rotation"]

class FourbarModelError(ValueError):
    """The model cannot be evaluated at a given state (unreachable, singular, non-finite)."""

class ConfigError(ValueError):
    """A parameter set or experiment configuration is invalid."""

class SimulationError(RuntimeError):
    """The simulation could not continue (unreachable state, divergence)."""

@final
class Kinematics:
    @property
    def theta2_rad(self) -> _Array: ...
    @property
    def theta3_rad(self) -> _Array: ...
    @property
    def b_m(self) -> _Array: ...
    @property
    def c_m(self) -> _Array: ...
    @property
    def closure_residual_m(self) -> _Array: ...
    @property
    def serial_margin_rad(self) -> _Array: ...
    @property
    def transmission_angle_rad(self) -> _Array: ...
    @property
    def parallel_margin_rad(self) -> _Array: ...
    @property
    def dtheta2(self) -> _Array: ...
    @property
    def dtheta3(self) -> _Array: ...
    @property
    def d2theta2(self) -> _Array: ...
    @property
    def d2theta3(self) -> _Array: ...

@final
class Setpoints:
    @property
    def t_s(self) -> _Array: ...
    @property
    def pos_rad(self) -> _Array: ...
    @property
    def vel_rad_s(self) -> _Array: ...
    @property
    def acc_rad_s2(self) -> _Array: ...
    @property
    def jerk_rad_s3(self) -> _Array: ...

@final
class Robot:
    def __new__(
        cls,
        *,
        d1_m: float = ...,
        d2_m: float = ...,
        d3_m: float = ...,
        l_m: float = ...,
        lc1_m: float = ...,
        lc2_m: float = ...,
        lc3_m: float = ...,
        m1_kg: float = ...,
        m2_kg: float = ...,
        m3_kg: float = ...,
        i1_kgm2: float = ...,
        i2_kgm2: float = ...,
        i3_kgm2: float = ...,
        transmission_ratio: float = ...,
        rotor_inertia_kgm2: float = ...,
        viscous_nms_per_rad: float = ...,
        coulomb_nm: float = ...,
        coulomb_smoothing_rad_s: float = ...,
        branch: _Branch = ...,
    ) -> Robot: ...
    @classmethod
    def from_toml(cls, path: str | PathLike[str]) -> Robot: ...
    @property
    def params(self) -> dict[str, Any]: ...
    @property
    def grashof(
        self,
    ) -> Literal[
        "crank_rocker", "double_crank", "double_rocker", "rocker_crank", "change_point", "non_grashof"
    ]: ...
    @property
    def transmission_ratio(self) -> float: ...
    def with_link1_inertia_offset(self, d_kgm2: float) -> Robot: ...
    def check_range(self, theta_min_rad: float, theta_max_rad: float) -> None: ...
    def kinematics(self, theta1_rad: ArrayLike) -> Kinematics: ...
    def mass(self, theta1_rad: ArrayLike) -> _Array: ...
    def bias(self, theta1_rad: ArrayLike, theta1d_rad_s: ArrayLike) -> _Array: ...
    def friction(self, theta1d_rad_s: ArrayLike) -> _Array: ...
    def inverse_dynamics(
        self, theta1_rad: ArrayLike, theta1d_rad_s: ArrayLike, theta1dd_rad_s2: ArrayLike
    ) -> _Array: ...
    def forward_dynamics(
        self, theta1_rad: ArrayLike, theta1d_rad_s: ArrayLike, tau_link_nm: ArrayLike
    ) -> _Array: ...
    def motor_torque(self, tau_link_nm: ArrayLike) -> _Array: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __getnewargs_ex__(self) -> tuple[tuple[()], dict[str, Any]]: ...

@final
class Mechanism:
    @classmethod
    def from_file(cls, path: str | PathLike[str]) -> Mechanism: ...
    @property
    def path(self) -> str: ...
    @property
    def transmission_ratio(self) -> float: ...
    def mass(self, theta1_rad: ArrayLike) -> _Array: ...
    def bias(self, theta1_rad: ArrayLike, theta1d_rad_s: ArrayLike) -> _Array: ...
    def inverse_dynamics(
        self, theta1_rad: ArrayLike, theta1d_rad_s: ArrayLike, theta1dd_rad_s2: ArrayLike
    ) -> _Array: ...
    def forward_dynamics(
        self, theta1_rad: ArrayLike, theta1d_rad_s: ArrayLike, tau_link_nm: ArrayLike
    ) -> _Array: ...

@final
class Poly7:
    def __new__(
        cls, theta0_rad: float = 0.0, thetaf_rad: float = ..., duration_s: float = 0.5
    ) -> Poly7: ...
    @property
    def theta0_rad(self) -> float: ...
    @property
    def thetaf_rad(self) -> float: ...
    @property
    def duration_s(self) -> float: ...
    @property
    def peak_velocity_rad_s(self) -> float: ...
    def sample(self, t_s: ArrayLike) -> Setpoints: ...
    def sampled(self, dt_s: float = 0.001) -> Setpoints: ...
    def __getnewargs__(self) -> tuple[float, float, float]: ...

@final
class IlcCycle:
    def __new__(
        cls,
        theta0_rad: float = 0.0,
        thetaf_rad: float = ...,
        dwell_s: float = 0.5,
        move_s: float = 0.5,
        shape: _Shape = "there_and_back",
    ) -> IlcCycle: ...
    @property
    def theta0_rad(self) -> float: ...
    @property
    def thetaf_rad(self) -> float: ...
    @property
    def dwell_s(self) -> float: ...
    @property
    def move_s(self) -> float: ...
    @property
    def shape(self) -> _Shape: ...
    @property
    def period_s(self) -> float: ...
    def sample(self, t_s: ArrayLike) -> Setpoints: ...
    def sampled(self, dt_s: float = 0.001, cycles: int = 1) -> Setpoints: ...
    def __getnewargs__(self) -> tuple[float, float, float, float, str]: ...

def _simulate(
    config: Mapping[str, Any] | str | PathLike[str] | None = None,
    sections: Mapping[str, Any] | None = None,
    keep_series: bool = False,
) -> dict[str, Any]: ...
def _config(
    config: Mapping[str, Any] | str | PathLike[str] | None = None,
    sections: Mapping[str, Any] | None = None,
) -> tuple[dict[str, Any], str]: ...
def _bench_simulate_rust(
    config: Mapping[str, Any] | str | PathLike[str] | None = None,
    sections: Mapping[str, Any] | None = None,
    keep_series: bool = False,
    repeats: int = 1,
) -> list[float]: ...
def _thesis_cases() -> list[tuple[str, str, dict[str, Any]]]: ...
def _read_log(path: str, samples: bool = True) -> dict[str, Any]: ...
def _identify(path: str, cutoff_hz: float = 10.0, decimation: int = 0) -> dict[str, Any]: ...
def _bench_inverse_dynamics_rust(
    theta1_rad: NDArray[np.float64], theta1d_rad_s: NDArray[np.float64], theta1dd_rad_s2: NDArray[np.float64]
) -> float: ...
def _analyze(
    config: Mapping[str, Any] | str | PathLike[str] | None = None,
    sections: Mapping[str, Any] | None = None,
    stride_samples: int = 10,
    norm_iterations: int = 100,
    radius_iterations: int = 400,
    predict_iterations: int | None = None,
) -> tuple[dict[str, Any], str, str]: ...
_SWEEP_SUMMARY_COLUMNS: list[str]

def _sweep_spec(path: str | PathLike[str]) -> dict[str, Any]: ...
def _sweep_info(
    spec: Mapping[str, Any], origin: str = "sweep spec", iterations: int | None = None
) -> tuple[int, list[str]]: ...
def _sweep(
    spec: Mapping[str, Any],
    indices: Sequence[int] | None = None,
    origin: str = "sweep spec",
    iterations: int | None = None,
    threads: int | None = None,
    keep_rms: bool = False,
) -> dict[str, Any]: ...
