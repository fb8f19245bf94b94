"""The Robot binding: construction, errors, and the model checked against independent
formulations (geometry of the closed chain, F̄ = ½ M̄′ θ̇², energy balance)."""

import math
import pickle
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import fourbar

# Thesis Table 2.1 in SI (docs/model.md), typed in independently of the Rust defaults.
TABLE_2_1: dict[str, Any] = {
    "d1_m": 0.06858,
    "d2_m": 0.149225,
    "d3_m": 0.1143,
    "l_m": 0.149225,
    "lc1_m": 0.029748,
    "lc2_m": 0.0746125,
    "lc3_m": 0.05354,
    "m1_kg": 0.088,
    "m2_kg": 0.166,
    "m3_kg": 0.138,
    "i1_kgm2": 6.449e-5,
    "i2_kgm2": 4.63e-4,
    "i3_kgm2": 2.265e-4,
}

angles = st.floats(-10.0, 10.0, allow_nan=False)
speeds = st.floats(-30.0, 30.0, allow_nan=False)
accels = st.floats(-2000.0, 2000.0, allow_nan=False)


def test_defaults_are_table_2_1(robot: fourbar.Robot) -> None:
    params = robot.params
    for key, value in TABLE_2_1.items():
        assert params[key] == value, key
    assert params["transmission_ratio"] == 4.0
    assert params["branch"] == "up"
    assert robot.grashof == "crank_rocker"
    assert robot == fourbar.Robot(**TABLE_2_1)


def test_keyword_parameters_and_repr() -> None:
    r = fourbar.Robot(d1_m=0.07, branch="down")
    assert r.params["d1_m"] == 0.07
    assert r.params["branch"] == "down"
    assert repr(r) == "Robot(d1_m=0.07, branch='down')"
    assert r != fourbar.Robot()


def test_unknown_parameter_names_the_known_ones() -> None:
    with pytest.raises(fourbar.ConfigError, match=r"unknown field `d5_m`, expected one of .*`d1_m`"):
        fourbar.Robot(d5_m=0.1)  # type: ignore[call-arg]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"d1_m": float("nan")}, r"`d1_m` must be finite, got NaN"),
        ({"m2_kg": -1.0}, r"`m2_kg` must be > 0, got -1"),
        ({"d1_m": 1.0}, r"cannot close at any input angle"),
        ({"branch": "sideways"}, r"unknown variant `sideways`"),
    ],
)
def test_invalid_parameters_raise_value_error(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        fourbar.Robot(**kwargs)  # type: ignore[arg-type]


def test_perturbation_adds_to_link1_inertia(robot: fourbar.Robot) -> None:
    pert = robot.with_link1_inertia_offset(0.001)
    assert pert.params["i1_kgm2"] == pytest.approx(6.449e-5 + 0.001, rel=1e-15)
    # I1 enters M̄ with coefficient 1 (link 1 turns at θ̇1): M̄ grows by exactly 0.001.
    theta = np.linspace(0, 2 * np.pi, 7)
    np.testing.assert_allclose(pert.mass(theta) - robot.mass(theta), 0.001, rtol=1e-9)


def test_from_toml_accepts_bare_params_and_experiment_configs(tmp_path: Path) -> None:
    bare = tmp_path / "robot.toml"
    bare.write_text("d1_m = 0.07\nbranch = 'down'\n")
    assert fourbar.Robot.from_toml(bare) == fourbar.Robot(d1_m=0.07, branch="down")
    cfg = tmp_path / "experiment.toml"
    cfg.write_text("[robot]\nm1_kg = 0.1\n\n[ilc]\nkp = 0.05\n")
    assert fourbar.Robot.from_toml(str(cfg)).params["m1_kg"] == 0.1
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nd1 = 0.07\n")
    with pytest.raises(fourbar.ConfigError, match=r"bad.toml: unknown field `d1`"):
        fourbar.Robot.from_toml(bad)
    with pytest.raises(FileNotFoundError, match=r"no such file: .*missing.toml"):
        fourbar.Robot.from_toml(tmp_path / "missing.toml")


def test_pickle_round_trip() -> None:
    r = fourbar.Robot(d1_m=0.07, coulomb_nm=0.01)
    assert pickle.loads(pickle.dumps(r)) == r


def test_kinematics_closes_the_chain_independently(robot: fourbar.Robot) -> None:
    theta1 = np.linspace(-np.pi, 3 * np.pi, 1001)
    k = robot.kinematics(theta1)
    p = TABLE_2_1
    pivot = np.array([-p["l_m"], 0.0])
    b = p["d1_m"] * np.stack([np.cos(theta1), np.sin(theta1)], axis=-1)
    np.testing.assert_allclose(k.b_m, b, atol=1e-15)
    # |C − B| = d2 and |C − P| = d3 from the returned points alone.
    np.testing.assert_allclose(np.linalg.norm(k.c_m - k.b_m, axis=-1), p["d2_m"], rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(k.c_m - pivot, axis=-1), p["d3_m"], rtol=1e-12)
    # The angles reproduce the points: φ2 = θ1 + θ2 points from B to C, θ3 from P to C.
    phi2 = theta1 + k.theta2_rad
    c_from_2 = b + p["d2_m"] * np.stack([np.cos(phi2), np.sin(phi2)], axis=-1)
    c_from_3 = pivot + p["d3_m"] * np.stack([np.cos(k.theta3_rad), np.sin(k.theta3_rad)], axis=-1)
    np.testing.assert_allclose(c_from_2, k.c_m, atol=1e-14)
    np.testing.assert_allclose(c_from_3, k.c_m, atol=1e-14)
    # "Up" branch: C above the ground line for the whole rotation.
    assert np.all(k.c_m[:, 1] > 0)
    assert np.all(k.closure_residual_m < 1e-15)
    assert np.all((k.serial_margin_rad >= 0) & (k.serial_margin_rad <= np.pi / 2))


def test_velocity_ratios_match_finite_differences(robot: fourbar.Robot) -> None:
    theta1 = np.linspace(0.1, 6.0, 50)
    h = 1e-6
    k, kp, km = (robot.kinematics(theta1 + d) for d in (0.0, h, -h))
    np.testing.assert_allclose(k.dtheta3, (kp.theta3_rad - km.theta3_rad) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(k.dtheta2, (kp.theta2_rad - km.theta2_rad) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(k.d2theta3, (kp.dtheta3 - km.dtheta3) / (2 * h), atol=1e-5)


def test_bias_is_half_mass_derivative_times_speed_squared(robot: fourbar.Robot) -> None:
    # One coordinate, no potential: F̄ = ½ dM̄/dθ1 · θ̇1² (docs/model.md), M̄′ by central differences.
    theta1 = np.linspace(0.0, 2 * np.pi, 73)
    h = 1e-6
    dm = (robot.mass(theta1 + h) - robot.mass(theta1 - h)) / (2 * h)
    for speed in (0.5, 3.0, -7.0):
        np.testing.assert_allclose(robot.bias(theta1, speed), 0.5 * dm * speed**2, rtol=1e-6, atol=1e-12)


def test_mass_is_positive_over_a_turn(robot: fourbar.Robot) -> None:
    m = robot.mass(np.linspace(0, 2 * np.pi, 3601))
    assert np.all(m > 0)
    # At least link 1's own inertia about O, and the coupler/rocker add to it.
    j1 = TABLE_2_1["i1_kgm2"] + TABLE_2_1["m1_kg"] * TABLE_2_1["lc1_m"] ** 2
    assert m.min() > j1


def test_thesis_required_motor_torque_is_below_40_mnm(robot: fourbar.Robot) -> None:
    # Thesis 5.1.1 / Fig 5.4: the 3-s cycle needs less than 0.04 N·m at the motor (1:4 pulley).
    s = fourbar.IlcCycle().sampled(0.001)
    tau = robot.inverse_dynamics(s.pos_rad, s.vel_rad_s, s.acc_rad_s2)
    motor = robot.motor_torque(tau)
    np.testing.assert_array_equal(motor, tau / 4.0)
    assert 0.01 < np.abs(motor).max() < 0.04


def test_power_balance_along_the_move(robot: fourbar.Robot) -> None:
    # τ θ̇ = d/dt(½ M̄ θ̇²): the work done equals the kinetic energy gained.
    s = fourbar.Poly7(0.0, np.pi, 0.5).sample(np.linspace(0.0, 0.25, 20001))
    tau = robot.inverse_dynamics(s.pos_rad, s.vel_rad_s, s.acc_rad_s2)
    power = tau * s.vel_rad_s
    work = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(s.t_s)))  # trapezoid rule
    energy = 0.5 * robot.mass(s.pos_rad[-1]) * s.vel_rad_s[-1] ** 2
    assert work == pytest.approx(float(energy), rel=1e-6)


@given(angles, speeds, accels)
def test_inverse_then_forward_returns_the_acceleration(theta: float, speed: float, acc: float) -> None:
    robot = fourbar.Robot(viscous_nms_per_rad=0.002, coulomb_nm=0.003, coulomb_smoothing_rad_s=0.05)
    tau = robot.inverse_dynamics(theta, speed, acc)
    back = robot.forward_dynamics(theta, speed, tau)
    assert float(back) == pytest.approx(acc, rel=1e-9, abs=1e-9)


@given(hnp.mutually_broadcastable_shapes(num_shapes=3, max_dims=4, max_side=4))
def test_results_have_the_broadcast_shape(shapes: hnp.BroadcastableShapes) -> None:
    robot = fourbar.Robot()
    rng = np.random.default_rng(0)
    a, b, c = (rng.uniform(-3, 3, size=s) for s in shapes.input_shapes)
    tau = robot.inverse_dynamics(a, b, c)
    assert isinstance(tau, np.ndarray)
    assert tau.dtype == np.float64
    assert tau.shape == shapes.result_shape
    # Each element equals the scalar evaluation at the broadcast inputs.
    ab, bb, cb = np.broadcast_arrays(a, b, c)
    for idx in list(np.ndindex(shapes.result_shape))[:5]:
        assert tau[idx] == robot.inverse_dynamics(ab[idx], bb[idx], cb[idx])


def test_scalar_inputs_give_0d_arrays(robot: fourbar.Robot) -> None:
    m = robot.mass(0.3)
    assert isinstance(m, np.ndarray) and m.shape == () and m.dtype == np.float64
    assert robot.kinematics(0.3).c_m.shape == (2,)


def test_non_contiguous_fortran_and_integer_inputs(robot: fourbar.Robot) -> None:
    base = np.linspace(-3, 3, 24).reshape(4, 6)
    expected = robot.mass(base)
    np.testing.assert_array_equal(robot.mass(np.asfortranarray(base)), expected)
    np.testing.assert_array_equal(robot.mass(base[:, ::2]), expected[:, ::2])
    np.testing.assert_array_equal(robot.mass(base.T), expected.T)
    np.testing.assert_array_equal(robot.mass([0, 1, 2]), robot.mass([0.0, 1.0, 2.0]))
    assert robot.mass(np.zeros((0, 3))).shape == (0, 3)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_raises_value_error_naming_the_element(robot: fourbar.Robot, bad: float) -> None:
    theta = np.zeros((2, 3))
    theta[1, 2] = bad
    with pytest.raises(ValueError, match=r"theta1_rad\[1, 2\] is (NaN|inf|-inf): inputs must be finite"):
        robot.mass(theta)
    with pytest.raises(fourbar.FourbarModelError, match=r"theta1d_rad_s\[1\] is"):
        robot.inverse_dynamics(0.0, [0.0, bad], 0.0)


def test_incompatible_shapes_raise_value_error(robot: fourbar.Robot) -> None:
    with pytest.raises(ValueError, match=r"cannot be broadcast together"):
        robot.inverse_dynamics(np.zeros(3), np.zeros(4), 0.0)


def test_unreachable_state_is_reported() -> None:
    # Ground link long: |B − P| = l ∓ d1 must not exceed d2 + d3 = 0.2 m, so the chain closes
    # near θ1 = π (|B − P| = 0.19 m) but not at θ1 = 0 (0.31 m).
    r = fourbar.Robot(d1_m=0.06, d2_m=0.1, d3_m=0.1, l_m=0.25, lc2_m=0.05)
    assert float(r.mass(math.pi)) > 0
    with pytest.raises(fourbar.FourbarModelError, match=r"cannot close at theta1 = 0 rad \(at element \[1\]"):
        r.mass([math.pi, 0.0])
    with pytest.raises(fourbar.ConfigError, match=r"cannot close"):
        r.check_range(0.0, math.pi)
    r.check_range(math.pi - 0.1, math.pi + 0.1)


def test_threads_share_the_model(robot: fourbar.Robot) -> None:
    # The GIL is released during evaluation; concurrent calls must still give exact results.
    theta = np.linspace(0, 6, 200_000)
    expected = robot.inverse_dynamics(theta, 1.0, 2.0)
    results: list[np.ndarray] = []

    def work() -> None:
        results.append(robot.inverse_dynamics(theta, 1.0, 2.0))

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 4
    for r in results:
        np.testing.assert_array_equal(r, expected)
