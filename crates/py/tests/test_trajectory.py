"""Trajectories sampled to numpy, checked against the closed-form seventh-degree
polynomial of docs/model.md (eq 2.72 corrected) and the 3-s cycle of thesis 5.1.1."""

import math
import pickle

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import fourbar


def test_poly7_matches_closed_form_and_its_derivatives() -> None:
    tf = 0.5
    move = fourbar.Poly7(0.2, 2.0, tf)
    t = np.linspace(0.0, tf, 501)
    sp = move.sample(t)
    s = t / tf
    poly = np.polynomial.Polynomial([0, 0, 0, 0, 35, -84, 70, -20])
    np.testing.assert_array_equal(sp.t_s, t)
    np.testing.assert_allclose(sp.pos_rad, 0.2 + 1.8 * poly(s), atol=1e-14)
    np.testing.assert_allclose(sp.vel_rad_s, 1.8 * poly.deriv(1)(s) / tf, atol=1e-12)
    np.testing.assert_allclose(sp.acc_rad_s2, 1.8 * poly.deriv(2)(s) / tf**2, atol=1e-10)
    np.testing.assert_allclose(sp.jerk_rad_s3, 1.8 * poly.deriv(3)(s) / tf**3, atol=1e-8)
    assert move.peak_velocity_rad_s == pytest.approx(1.8 * 35 / (16 * tf))


def test_poly7_rests_outside_the_move() -> None:
    sp = fourbar.Poly7(0.0, math.pi, 0.5).sample([-1.0, 0.0, 0.5, 3.0])
    np.testing.assert_array_equal(sp.pos_rad, [0.0, 0.0, math.pi, math.pi])
    np.testing.assert_array_equal(sp.vel_rad_s, 0.0)
    np.testing.assert_array_equal(sp.acc_rad_s2, 0.0)


def test_ilc_cycle_segments_follow_thesis_5_1_1() -> None:
    cyc = fourbar.IlcCycle()
    assert cyc.period_s == 3.0 and cyc.shape == "there_and_back"
    # dwell [0, 0.5), move up [0.5, 1), dwell [1, 2), move back [2, 2.5), dwell [2.5, 3)
    t = np.array([0.25, 0.75, 1.5, 2.25, 2.75, 3.75, 4.5])
    sp = cyc.sample(t)
    expected = [0.0, math.pi / 2, math.pi, math.pi / 2, 0.0, math.pi / 2, math.pi]
    np.testing.assert_allclose(sp.pos_rad, expected, atol=1e-14)
    assert sp.vel_rad_s[1] == pytest.approx(35 * math.pi / 8)
    assert sp.vel_rad_s[3] == pytest.approx(-35 * math.pi / 8)


def test_full_rotation_accumulates_two_pi_per_cycle() -> None:
    cyc = fourbar.IlcCycle(shape="full_rotation")
    sp = cyc.sample([0.25, 2.75, 3.25, 6.25])
    np.testing.assert_allclose(sp.pos_rad, [0.0, 2 * math.pi, 2 * math.pi, 4 * math.pi], atol=1e-12)


def test_sampled_grid_is_one_ms_over_whole_cycles() -> None:
    sp = fourbar.IlcCycle().sampled(0.001, cycles=2)
    assert sp.t_s.shape == (6000,)
    assert sp.t_s[1] == 0.001 and sp.t_s[-1] == pytest.approx(5.999)
    # Two identical cycles (Fig 5.3).
    np.testing.assert_allclose(sp.pos_rad[:3000], sp.pos_rad[3000:], atol=1e-12)
    assert fourbar.Poly7().sampled(0.01).t_s.shape == (50,)


@given(st.floats(-100.0, 100.0, allow_nan=False))
def test_cycle_is_periodic_and_bounded(t: float) -> None:
    cyc = fourbar.IlcCycle()
    a, b = cyc.sample(t), cyc.sample(t + cyc.period_s)
    assert float(a.pos_rad) == pytest.approx(float(b.pos_rad), abs=1e-9)
    assert -1e-12 <= float(a.pos_rad) <= math.pi + 1e-12


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: fourbar.Poly7(0.0, 1.0, 0.0), r"Poly7: parameter `duration_s` must be > 0"),
        (lambda: fourbar.Poly7(float("nan"), 1.0, 1.0), r"`theta0_rad` must be finite"),
        (lambda: fourbar.IlcCycle(dwell_s=-1.0), r"`dwell_s` must be >= 0"),
        (lambda: fourbar.IlcCycle(shape="zigzag"), r'shape must be "there_and_back" or "full_rotation"'),  # type: ignore[arg-type]
        (lambda: fourbar.IlcCycle().sampled(0.0), r"dt_s must be finite and > 0"),
    ],
)
def test_invalid_trajectories_raise_config_error(make: object, message: str) -> None:
    with pytest.raises(fourbar.ConfigError, match=message):
        make()  # type: ignore[operator]


def test_nan_time_raises_value_error() -> None:
    with pytest.raises(ValueError, match=r"t_s\[1\] is NaN"):
        fourbar.IlcCycle().sample([0.0, float("nan")])


def test_trajectories_pickle_and_repr() -> None:
    cyc = fourbar.IlcCycle(dwell_s=0.25, shape="full_rotation")
    back = pickle.loads(pickle.dumps(cyc))
    assert repr(back) == repr(cyc) == (
        "IlcCycle(theta0_rad=0.0, thetaf_rad=3.141592653589793, dwell_s=0.25, move_s=0.5, shape='full_rotation')"
    )
    mv = pickle.loads(pickle.dumps(fourbar.Poly7(0.0, 1.0, 2.0)))
    assert repr(mv) == "Poly7(theta0_rad=0.0, thetaf_rad=1.0, duration_s=2.0)"
