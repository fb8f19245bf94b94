"""fourbar.plot draws the data it is given; fourbar.figures writes every thesis figure."""

import matplotlib

matplotlib.use("Agg")

from pathlib import Path  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import fourbar  # noqa: E402
import fourbar.figures  # noqa: E402
import fourbar.plot  # noqa: E402


@pytest.fixture(scope="module")
def run3() -> fourbar.SimResult:
    return fourbar.simulate(iterations=3, keep_series=True)


def test_trajectory_plots_the_sampled_cycle() -> None:
    fig = fourbar.plot.trajectory(fourbar.IlcCycle(), cycles=2)
    pos, vel, acc = (ax.lines[0].get_ydata() for ax in fig.axes)
    sp = fourbar.IlcCycle().sampled(0.001, 2)
    np.testing.assert_array_equal(pos, sp.pos_rad)
    np.testing.assert_array_equal(acc, sp.acc_rad_s2)
    assert fig.axes[2].get_xlabel() == "time (s)"
    plt.close(fig)


def test_required_torque_is_motor_side_inverse_dynamics() -> None:
    robot = fourbar.Robot()
    fig = fourbar.plot.required_torque(robot)
    y = np.asarray(fig.axes[0].lines[0].get_ydata())
    sp = fourbar.IlcCycle().sampled()
    np.testing.assert_allclose(y, robot.inverse_dynamics(sp.pos_rad, sp.vel_rad_s, sp.acc_rad_s2) / 4)
    assert "mN·m" in fig.axes[0].get_title()
    plt.close(fig)


def test_error_plots_use_the_rows_they_name(run3: fourbar.SimResult) -> None:
    fig = fourbar.plot.first_vs_last(run3)
    first, last = (np.asarray(l.get_ydata()) for l in fig.axes[0].lines)
    np.testing.assert_array_equal(first, run3.error_rad[0])
    np.testing.assert_array_equal(last, run3.error_rad[2])
    plt.close(fig)
    fig = fourbar.plot.cycle_error(run3, 2)
    np.testing.assert_array_equal(fig.axes[0].lines[0].get_ydata(), run3.error_rad[1])
    plt.close(fig)
    fig = fourbar.plot.run_error(run3)
    y = np.asarray(fig.axes[0].lines[0].get_ydata())
    assert np.count_nonzero(np.isfinite(y)) == run3.error_rad.size
    plt.close(fig)
    with pytest.raises(ValueError, match=r"iteration 9 was not kept"):
        fourbar.plot.cycle_error(run3, 9)


def test_per_iteration_plots_compare_results(run3: fourbar.SimResult) -> None:
    other = fourbar.simulate(ilc={"kp": 0.05}, iterations=3)
    fig = fourbar.plot.rms_per_iteration({"a": run3, "b": other})
    a, b = fig.axes[0].lines
    np.testing.assert_array_equal(a.get_ydata(), run3.rms_rad)
    np.testing.assert_array_equal(b.get_ydata(), other.rms_rad)
    assert fig.axes[0].get_yscale() == "log"
    plt.close(fig)
    fig = fourbar.plot.max_per_iteration(run3, log=False)
    np.testing.assert_array_equal(fig.axes[0].lines[0].get_ydata(), run3.max_abs_rad)
    plt.close(fig)


def test_figures_writes_every_png(tmp_path: Path) -> None:
    assert fourbar.figures.main([str(tmp_path), "--iterations", "2"]) == 0
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(names) == 12, names
    for p in tmp_path.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_figures_run_reproduce_cases() -> None:
    cases = fourbar.figures.THESIS_CASES
    assert sorted(cases) == sorted(fourbar.figures._KEYS.values())
    for sections in cases.values():
        assert sections["simulation"]["timing"] == "continuous"
        assert sections["simulation"]["integrator"] == "rk8"
        assert sections["ilc"]["injection"] == "serial_position"
        assert sections["ilc"]["q_filter"] == "none"
    assert cases["pd_kp0.2_kd0.2"]["ilc"]["law"] == "pd"
    assert cases["pd_kp0.2_kd0.2"]["ilc"]["derivative"] == "backward_difference"
    assert cases["p_kp0.5"]["ilc"]["kp"] == 0.5
    assert cases["ct_exact"]["controller"]["model_error"]["link1_inertia_offset_kgm2"] == 0.0
    assert cases["ct_perturbed"]["controller"]["model_error"]["link1_inertia_offset_kgm2"] > 0.0
    # The same configuration the CLI's `fourbar config` validation accepts.
    for sections in cases.values():
        fourbar.config(sections)


def test_figures_without_matplotlib_names_the_extra(tmp_path: Path) -> None:
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "import fourbar.figures\n"
        f"sys.exit(fourbar.figures.main([{str(tmp_path)!r}, '--iterations', '1']))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "pip install './crates/py[plot]'" in lines[0]
    assert not list(tmp_path.glob("*.png"))
