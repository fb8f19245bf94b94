"""fourbar.analyze: the convergence analysis of `fourbar analyze`, configured like simulate."""

from pathlib import Path

import numpy as np
import pytest

import fourbar


@pytest.fixture(scope="module")
def analysis() -> fourbar.Analysis:
    return fourbar.analyze(ilc={"kp": 0.05, "q_filter": "none"}, iterations=10, radius_iterations=50, norm_iterations=30)


def test_report_layout(analysis: fourbar.Analysis) -> None:
    a = analysis
    assert set(a.data) >= {"frequency", "lifted", "prediction", "verdict", "first_rms_rad"}
    assert a.verdict == a.data["verdict"] and a.verdict in a.text
    assert a.text.startswith("fourbar analyze:")
    np.testing.assert_array_equal(a.predicted_iteration, np.arange(1, 11))
    assert a.predicted_rms_rad.shape == a.predicted_max_abs_rad.shape == (10,)
    assert a.frequency_hz.shape == a.gain_worst.shape == a.gain_mean.shape
    assert np.all(a.gain_worst >= a.gain_mean - 1e-12)
    assert "[ilc]" in a.config_toml and "kp = 0.05" in a.config_toml
    assert repr(a).startswith("Analysis(")


def test_nominal_cycle_is_the_runners_first_iteration(analysis: fourbar.Analysis) -> None:
    # The analysis linearises along the nominal first cycle: computed torque alone, which is
    # what the runner's iteration 1 does.
    r = fourbar.simulate(ilc={"kp": 0.05, "q_filter": "none"}, iterations=1)
    assert analysis.data["first_rms_rad"] == pytest.approx(float(r.rms_rad[0]), rel=1e-6)
    assert analysis.predicted_rms_rad[0] == pytest.approx(float(r.rms_rad[0]), rel=1e-6)


def test_prediction_follows_the_simulation_of_a_converging_law(analysis: fourbar.Analysis) -> None:
    r = fourbar.simulate(ilc={"kp": 0.05, "q_filter": "none"}, iterations=10)
    # Small-gain P-type: the linearised prediction tracks the nonlinear run closely.
    np.testing.assert_allclose(analysis.predicted_rms_rad, r.rms_rad, rtol=0.05)
    assert analysis.spectral_radius < 1


def test_analyze_errors() -> None:
    with pytest.raises(fourbar.ConfigError, match=r"unknown field `kpp`"):
        fourbar.analyze(ilc={"kpp": 1.0})
    with pytest.raises(fourbar.ConfigError, match=r"stride_samples must be >= 1"):
        fourbar.analyze(stride_samples=0)


def test_analyze_linearises_the_model_file() -> None:
    examples = Path(__file__).resolve().parents[3] / "examples"
    if not (examples / "slider_crank.urdf").exists():
        pytest.skip(f"{examples} not in this checkout")

    def first_rms(model_file: Path | None) -> float:
        a = fourbar.analyze(
            ilc={"kp": 0.05, "q_filter": "none"},
            iterations=3,
            radius_iterations=20,
            norm_iterations=10,
            model_file=model_file,
        )
        return float(a.data["first_rms_rad"])

    hand, urdf = first_rms(None), first_rms(examples / "fourbar.urdf")
    slider = first_rms(examples / "slider_crank.urdf")
    # The thesis robot's URDF is the hand-derived model to round-off; the slider-crank is not.
    assert urdf == pytest.approx(hand, rel=1e-8)
    assert slider != pytest.approx(hand, rel=1e-3)


def test_typed_fields_mirror_the_report(analysis: fourbar.Analysis) -> None:
    import dataclasses

    a = analysis
    assert a.first_rms_rad == a.data["first_rms_rad"] and a.samples == 3000
    assert a.lifted.spectral_radius == a.data["lifted"]["spectral_radius"] == a.spectral_radius
    assert a.frequency.max_gain_worst == a.max_gain_worst
    assert isinstance(a.frequency.rows[0], fourbar.FrequencyRow)
    assert isinstance(a.prediction.iterations[0], fourbar.PredictedIteration)
    assert a.prediction.iterations[-1].rms_rad == a.predicted_rms_rad[-1]
    # Every field of the Rust report has its attribute, and no attribute lacks its field.
    for cls, d in [
        (fourbar.LiftedReport, a.data["lifted"]),
        (fourbar.FrequencyReport, a.data["frequency"]),
        (fourbar.Prediction, a.data["prediction"]),
        (fourbar.FrequencyRow, a.data["frequency"]["rows"][0]),
    ]:
        assert {f.name for f in dataclasses.fields(cls)} == set(d), cls
    with pytest.raises(TypeError):
        fourbar.Analysis._from_report({**a.data, "unknown": 1}, a.text, a.config_toml)
