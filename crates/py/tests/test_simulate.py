"""fourbar.simulate / fourbar.config: configuration mapping, result layout, zero-copy series,
GIL release, pickling, interruption, and errors."""

import os
import pickle
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, List

import numpy as np
import pytest

import fourbar


@pytest.fixture(scope="module")
def run5() -> fourbar.SimResult:
    return fourbar.simulate(iterations=5, keep_series=True)


def test_result_layout(run5: fourbar.SimResult) -> None:
    r = run5
    assert r.completed_iterations == 5 and not r.cancelled
    np.testing.assert_array_equal(r.iteration, [1, 2, 3, 4, 5])
    assert r.rms_rad.dtype == np.float64 and r.rms_rad.shape == (5,)
    assert r.samples_per_cycle == 3000 and r.period_s == 0.001
    assert r.series is not None
    for name in ("theta_rad", "theta_d_rad_s", "error_rad", "reference_rad", "correction", "tau_link_nm", "tau_motor_nm"):
        a = r.series[name]
        assert a.shape == (5, 3000) and a.dtype == np.float64, name
        assert a.flags.c_contiguous
    np.testing.assert_array_equal(r.series_iteration, r.iteration)
    np.testing.assert_allclose(np.diff(r.t_s), 0.001, rtol=1e-9)
    # Thesis 5.1.2 gains for Tr = 0.25 s, derived by hand: λ = 6.27/0.25.
    lam = 6.27 / 0.25
    assert r.gains["kp"] == pytest.approx(3 * lam**2) and r.gains["kd"] == pytest.approx(3 * lam)
    assert r.learning_state == ("learning",) * 5
    assert "5 iterations × 3000 samples" in repr(r)


def test_series_are_handed_over_without_copy(run5: fourbar.SimResult) -> None:
    # The arrays do not own their memory: numpy wraps the Rust Vec (PySliceContainer).
    e = run5.error_rad
    assert not e.flags.owndata
    assert e.base is not None and "SliceContainer" in type(e.base).__name__


def test_metrics_agree_with_the_series(run5: fourbar.SimResult) -> None:
    e = run5.error_rad
    np.testing.assert_allclose(run5.rms_rad, np.sqrt(np.mean(e**2, axis=1)), rtol=1e-12)  # eq 5.1
    np.testing.assert_allclose(run5.max_abs_rad, np.max(np.abs(e), axis=1), rtol=1e-12)
    assert run5.series is not None
    np.testing.assert_allclose(run5.series["tau_motor_nm"], run5.series["tau_link_nm"] / 4.0, rtol=1e-12)
    # θd − θ with θd the reference cycle sampled by the trajectory binding.
    desired = fourbar.IlcCycle().sample(run5.t_s).pos_rad
    assert run5.desired_rad is not None
    np.testing.assert_allclose(run5.desired_rad, desired, atol=1e-12)
    np.testing.assert_allclose(e, desired - run5.series["theta_rad"], atol=1e-12)


def test_default_p_type_learning_lowers_the_error(run5: fourbar.SimResult) -> None:
    assert np.all(np.diff(run5.rms_rad) < 0)
    assert run5.rms_rad[-1] < 0.1 * run5.rms_rad[0]


def test_exact_model_continuous_timing_tracks_to_round_off() -> None:
    # Thesis Fig 5.5: with the exact model and continuous evaluation (Simulink ode8) the
    # computed-torque error is at the integrator's round-off.
    r = fourbar.simulate(
        controller={"model_error": {"link1_inertia_offset_kgm2": 0.0}},
        ilc={"law": "none"},
        simulation={"timing": "continuous", "integrator": "rk8"},
        iterations=1,
    )
    assert r.max_abs_rad[0] < 1e-9
    perturbed = fourbar.simulate(ilc={"law": "none"}, simulation={"timing": "continuous", "integrator": "rk8"}, iterations=1)
    assert perturbed.max_abs_rad[0] > 1e3 * r.max_abs_rad[0]


def test_sections_merge_over_a_file_and_shortcuts(tmp_path: Path) -> None:
    f = tmp_path / "exp.toml"
    f.write_text('[ilc]\nlaw = "pd"\nkp = 0.2\nkd = 0.1\n\n[simulation]\niterations = 7\n')
    cfg, text = fourbar.config(f, ilc={"kd": 0.3}, iterations=3, seed=9)
    assert cfg["ilc"]["law"] == "pd" and cfg["ilc"]["kp"] == 0.2 and cfg["ilc"]["kd"] == 0.3
    assert cfg["simulation"]["iterations"] == 3
    assert cfg["simulation"]["plant"]["seed"] == 9
    assert 'law = "pd"' in text
    # Same as a dict; None values mean "default".
    cfg2, _ = fourbar.config({"ilc": {"law": "pd", "kp": 0.2, "kd": 0.3, "ki": None}}, iterations=3, seed=9)
    assert cfg2 == cfg
    r = fourbar.simulate(f, iterations=2)
    assert r.completed_iterations == 2 and r.config["ilc"]["law"] == "pd"


def test_every_section_is_exposed() -> None:
    cfg, _ = fourbar.config()
    assert set(cfg) >= {"robot", "trajectory", "controller", "ilc", "simulation", "log", "model"}
    assert cfg["robot"] == fourbar.Robot().params


@pytest.mark.parametrize(
    ("kwargs", "exc", "message"),
    [
        ({"ilc": {"kpp": 1.0}}, fourbar.ConfigError, r"field `ilc.kpp`: unknown field `kpp`, expected one of"),
        ({"ilc": {"kp": -1.0}}, fourbar.ConfigError, r"field `ilc.kp`: .*>= 0, got -1"),
        ({"simulation": {"integrator": "euler"}}, fourbar.ConfigError, r"unknown variant `euler`, expected `rk4` or `rk8`"),
        ({"robot": {"d1_m": 1.0}}, fourbar.ConfigError, r"robot"),
        ({"config": {"bogus": {}}}, fourbar.ConfigError, r"unknown field `bogus`"),
        ({"config": "missing-file.toml"}, FileNotFoundError, r"missing-file.toml"),
        ({"config": 42}, fourbar.ConfigError, r"config must be None, a dict, or the path"),
        ({"ilc": {"kp": object()}}, fourbar.ConfigError, r"field `ilc.kp`: .*object"),
    ],
)
def test_invalid_configurations_raise(kwargs: dict[str, object], exc: type[Exception], message: str) -> None:
    with pytest.raises(exc, match=message):
        fourbar.simulate(**kwargs)  # type: ignore[arg-type]


def test_metrics_only_without_series() -> None:
    r = fourbar.simulate(iterations=2)
    assert r.series is None and r.series_iteration is None and r.desired_rad is None
    assert r.t_s.shape == (3000,)
    with pytest.raises(ValueError, match=r"keep_series=True"):
        r.error_rad


def test_result_pickles(run5: fourbar.SimResult) -> None:
    back = pickle.loads(pickle.dumps(run5))
    np.testing.assert_array_equal(back.error_rad, run5.error_rad)
    assert back.config == run5.config


def _rms_last(kp: float) -> float:
    return float(fourbar.simulate(ilc={"kp": kp}, iterations=3).rms_rad[-1])


def test_process_pool() -> None:
    with ProcessPoolExecutor(max_workers=2) as pool:
        a, b = pool.map(_rms_last, [0.1, 0.5])
    assert a == _rms_last(0.1) and b == _rms_last(0.5)


def test_gil_is_released_while_simulating() -> None:
    # If the run held the GIL, this thread could not count while it runs.
    done = threading.Event()
    counts = 0

    def run() -> None:
        # Long enough (~0.1 s in release, more in debug) that a counting thread shows whether
        # it could run meanwhile; 20 iterations became too short once the simulation got faster.
        fourbar.simulate(iterations=200)
        done.set()

    t = threading.Thread(target=run)
    t.start()
    time.sleep(0.01)
    while not done.is_set():
        counts += 1
        time.sleep(0)
    t.join()
    assert counts > 100


def _interrupted_after(delay_s: float, **kwargs: Any) -> float:
    """Sends a real SIGINT to this process after `delay_s` during `simulate(**kwargs)`; returns
    the seconds from the signal to the KeyboardInterrupt."""
    # A process started in the background by a non-interactive shell inherits SIGINT ignored
    # (POSIX), and Python then installs no KeyboardInterrupt handler: neither Ctrl-C nor
    # _thread.interrupt_main would interrupt anything. Install Python's default for the test.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    sent: List[float] = []

    def fire() -> None:
        sent.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(delay_s, fire)
    try:
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            fourbar.simulate(**kwargs)
        return time.perf_counter() - sent[0]
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)


def test_ctrl_c_interrupts_between_cycles() -> None:
    assert _interrupted_after(0.3, iterations=100_000) < 60


def test_model_file_replaces_the_hand_derived_model() -> None:
    urdf = Path(__file__).resolve().parents[3] / "examples" / "fourbar.urdf"
    if not urdf.exists():
        pytest.skip(f"{urdf} not in this checkout")
    cfg, _ = fourbar.config(model_file=urdf)
    assert cfg["model"]["file"] == str(urdf)
    # The thesis robot's URDF reproduces the hand-derived model: same first-cycle error.
    a = fourbar.simulate(model_file=urdf, iterations=2)
    b = fourbar.simulate(iterations=2)
    np.testing.assert_allclose(a.rms_rad, b.rms_rad, rtol=1e-3)
    with pytest.raises(fourbar.ConfigError, match=r"unknown configuration section `modle`"):
        fourbar._fourbar._simulate(None, {"modle": {}})
