"""The norm-optimal law from Python: simulate and analyze know it, configured like any law."""

import numpy as np
import pytest

import fourbar

NORM_OPTIMAL = {"law": "norm_optimal", "injection": "serial_position"}


@pytest.fixture(scope="module")
def run() -> fourbar.SimResult:
    return fourbar.simulate(ilc=NORM_OPTIMAL, iterations=6)


def test_simulate_learns_with_the_norm_optimal_law(run: fourbar.SimResult) -> None:
    rms = run.rms_rad
    assert rms.shape == (6,)
    # The perturbed model (I1 + 0.001 kg·m²) with the default weights: measured 5.4e4x
    # below the first cycle's RMS by iteration 5, the RMS falling at every iteration.
    assert rms[0] / rms[4] >= 1e4
    assert np.all(np.diff(rms) <= 0.0)
    assert "norm_optimal" in run.config_toml


def test_the_weights_change_the_learning() -> None:
    # A larger change weight r learns more slowly (each direction shrinks by 1/(1 + σ²q/r)).
    slow = fourbar.simulate(ilc={**NORM_OPTIMAL, "change_weight": 1e-1}, iterations=3)
    fast = fourbar.simulate(ilc={**NORM_OPTIMAL, "change_weight": 1e-3}, iterations=3)
    assert fast.rms_rad[2] < 0.1 * slow.rms_rad[2]


def test_analyze_predicts_the_norm_optimal_contraction(run: fourbar.SimResult) -> None:
    a = fourbar.analyze(ilc=NORM_OPTIMAL, iterations=6, radius_iterations=8, norm_iterations=4)
    predicted = a.predicted_rms_rad
    assert predicted.shape == (6,)
    # Per-iteration contraction, prediction against the simulation, over the first five.
    p = predicted[1:] / predicted[:-1]
    s = run.rms_rad[1:] / run.rms_rad[:-1]
    np.testing.assert_allclose(p, s, rtol=0.10)


def test_bad_norm_optimal_settings_name_the_key() -> None:
    with pytest.raises(fourbar.ConfigError, match=r"ilc\.change_weight.*finite and > 0, got 0"):
        fourbar.simulate(ilc={**NORM_OPTIMAL, "change_weight": 0.0}, iterations=1)
    with pytest.raises(fourbar.ConfigError, match=r"ilc\.kc.*no current-cycle term"):
        fourbar.analyze(ilc={**NORM_OPTIMAL, "kc": 0.1})
