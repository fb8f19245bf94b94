"""fourbar.identify on a log of the `fourbar` binary (FOURBAR_BIN, set by scripts/test-python):
a plant with hidden parameters on an exciting trajectory, compared with the plant's own base
parameters, and the refusal of a log without per-sample records."""

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import fourbar

HIDDEN = """
[controller.model_error]
link1_inertia_offset_kgm2 = 0.0

[simulation]
iterations = 3

[simulation.plant.robot]
m1_kg = 0.0968
m2_kg = 0.1494
m3_kg = 0.1518
i2_kgm2 = 3.704e-4
rotor_inertia_kgm2 = 2e-6
viscous_nms_per_rad = 0.004
coulomb_nm = 0.008
"""


def _binary() -> str:
    found = os.environ.get("FOURBAR_BIN") or shutil.which("fourbar")
    if not found:
        pytest.skip("set FOURBAR_BIN to the `fourbar` binary (scripts/test-python does)")
    return found


def _log(d: Path, text: str) -> Path:
    cfg = d / "run.toml"
    cfg.write_text(text + f'\n[log]\ndirectory = "{d / "runs"}"\nsample_every_iterations = 1\n')
    subprocess.run([_binary(), "simulate", "--config", str(cfg), "--quiet"], check=True, capture_output=True)
    (log,) = sorted((d / "runs").glob("*.mcap"))
    return log


@pytest.fixture(scope="module")
def identified(tmp_path_factory: pytest.TempPathFactory) -> fourbar.Identification:
    d = tmp_path_factory.mktemp("identify")
    trajectory = subprocess.run(
        [_binary(), "trajectory", "--exciting"], check=True, capture_output=True, text=True
    ).stdout
    return fourbar.identify(_log(d, HIDDEN + "\n" + trajectory))


def test_estimates_match_the_hidden_plant(identified: fourbar.Identification) -> None:
    r = identified
    p = len(r.names)
    assert r.estimate.shape == r.std_dev.shape == (p,)
    assert r.covariance.shape == (p, p)
    np.testing.assert_allclose(np.sqrt(np.diag(r.covariance)), r.std_dev, rtol=1e-12)
    # The plant's friction, written in the hidden robot above, is recovered within 0.5 %.
    named = dict(zip(r.names, r.estimate))
    assert abs(named["b"] - 0.004) <= 0.005 * 0.004
    assert abs(named["tc"] - 0.008) <= 0.005 * 0.008
    assert r.condition_number < 100
    assert not r.warnings
    assert "[robot]" in r.robot_toml
    assert r.robot["viscous_nms_per_rad"] == pytest.approx(named["b"])


def test_fit_plot(identified: fourbar.Identification) -> None:
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    fig = identified.plot()
    assert fig.axes[0].get_ylabel() == "link torque (N·m)"
    assert len(fig.axes[0].lines) == 2
    assert np.sqrt(np.mean((identified.measured_nm - identified.predicted_nm) ** 2)) == pytest.approx(
        identified.residual_rms_nm
    )


def test_a_log_without_samples_is_refused(tmp_path: Path) -> None:
    cfg = tmp_path / "nosamples.toml"
    cfg.write_text(f'[simulation]\niterations = 1\n\n[log]\ndirectory = "{tmp_path}"\nper_sample = false\n')
    subprocess.run([_binary(), "simulate", "--config", str(cfg), "--quiet"], check=True, capture_output=True)
    (bare,) = sorted(tmp_path.glob("*.mcap"))
    with pytest.raises(fourbar.ConfigError, match="no per-sample records"):
        fourbar.identify(bare)
    with pytest.raises(FileNotFoundError):
        fourbar.identify(tmp_path / "missing.mcap")
