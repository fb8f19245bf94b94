"""The convergence analysis report as typed dataclasses.

Each class mirrors the Rust struct of the same name in ``fourbar::analysis`` field for field;
building one from a report with a field more or less raises ``TypeError``, so the two cannot
drift apart silently.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, List, Mapping, Optional

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Analysis",
    "Band",
    "FrequencyReport",
    "FrequencyRow",
    "LiftedReport",
    "PredictedIteration",
    "Prediction",
]


@dataclass(frozen=True)
class Band:
    """A band of frequencies where the learning map grows."""

    #: Lowest frequency of the band, Hz.
    from_hz: float
    #: Highest frequency of the band, Hz.
    to_hz: float
    #: Largest |Q(1 − L·T)| in the band.
    max_gain: float
    #: Where it is largest, Hz.
    at_hz: float


@dataclass(frozen=True)
class FrequencyRow:
    """The learning map at one frequency (a DFT bin of the cycle)."""

    #: Frequency, Hz.
    freq_hz: float
    #: |Q(1 − L·T̄)| with the cycle-mean frozen T̄.
    gain_mean: float
    #: Worst |Q(1 − L·T_i)| over the cycle's points.
    gain_worst: float
    #: Time in the cycle of the worst point, s.
    worst_t_s: float
    #: Fraction of the cycle's points where |Q(1 − L·T_i)| > 1.
    growing_fraction: float
    #: |T̄|.
    t_mean_abs: float
    #: arg T̄, rad.
    t_mean_arg_rad: float
    #: |E₁| of the first iteration's error at this bin, rad (one-sided DFT amplitude / N).
    first_error_amplitude_rad: float


@dataclass(frozen=True)
class FrequencyReport:
    """Frequency-domain results."""

    #: max over bins and points of |Q(1 − L·T_i)|.
    max_gain_worst: float
    #: Where: frequency, Hz.
    max_gain_worst_hz: float
    #: Where: time in the cycle, s.
    max_gain_worst_t_s: float
    #: max over bins of |Q(1 − L·T̄)|.
    max_gain_mean: float
    #: Where, Hz.
    max_gain_mean_hz: float
    #: Bands where |Q(1 − L·T̄)| > 1.
    growing_bands_mean: List[Band]
    #: Bands where the worst-case gain > 1.
    growing_bands_worst: List[Band]
    #: Iterations to divergence from the growing bins of T̄ (``None``: none grows).
    iterations_to_divergence_mean: Optional[int]
    #: The same with the worst-case gains (a faster, pessimistic bound).
    iterations_to_divergence_worst: Optional[int]
    #: Predicted converged RMS error, rad (``None`` where some bin has |Q(1 − L T̄)| ≥ 1).
    converged_rms_rad: Optional[float]
    #: Per-bin rows.
    rows: List[FrequencyRow]

    @classmethod
    def _from_dict(cls, d: Mapping[str, Any]) -> FrequencyReport:
        return cls(
            **{
                **d,
                "growing_bands_mean": [Band(**b) for b in d["growing_bands_mean"]],
                "growing_bands_worst": [Band(**b) for b in d["growing_bands_worst"]],
                "rows": [FrequencyRow(**r) for r in d["rows"]],
            }
        )


@dataclass(frozen=True)
class LiftedReport:
    """Lifted-system results."""

    #: Spectral radius of Q(I − LP) (< 1: converges).
    spectral_radius: float
    #: Whether it is exact (lower-triangular map) or a power-iteration estimate.
    spectral_radius_exact: bool
    #: Convergence of the estimate (relative change; 0 when exact).
    spectral_radius_convergence: float
    #: Spectral radius with the state carried from cycle to cycle (continuous operation only).
    spectral_radius_carry_over: Optional[float]
    #: Convergence of that estimate.
    spectral_radius_carry_over_convergence: Optional[float]
    #: ‖Q(I − LP)‖₂.
    norm2: float
    #: Relative change of the norm estimate in its last power iteration.
    norm2_convergence: float
    #: ‖I − PL‖₂ (Q = 1 and a law on the position error only).
    error_norm2: Optional[float]


@dataclass(frozen=True)
class PredictedIteration:
    """One iteration of the lifted prediction."""

    #: 1-based iteration.
    iteration: int
    #: RMS of the recorded error, rad.
    rms_rad: float
    #: Max |recorded error|, rad.
    max_abs_rad: float


@dataclass(frozen=True)
class Prediction:
    """The lifted prediction: the linear model run with the learner."""

    #: Per-iteration metrics.
    iterations: List[PredictedIteration]
    #: First iteration whose RMS exceeds iteration 1's.
    divergence_rms_iteration: Optional[int]
    #: First iteration whose max |e| exceeds iteration 1's.
    divergence_max_iteration: Optional[int]
    #: Lowest RMS, rad.
    min_rms_rad: float
    #: Iteration of the lowest RMS.
    min_rms_iteration: int
    #: RMS of the last iteration, rad.
    final_rms_rad: float

    @classmethod
    def _from_dict(cls, d: Mapping[str, Any]) -> Prediction:
        return cls(**{**d, "iterations": [PredictedIteration(**i) for i in d["iterations"]]})


@dataclass(frozen=True, eq=False)
class Analysis:
    """The convergence analysis of ``fourbar analyze``, before running (see :func:`analyze`).

    The fields are those of the Rust report; the properties give the commonly plotted ones as
    arrays.
    """

    #: One line describing the configuration.
    description: str
    #: Samples per cycle.
    samples: int
    #: Control period, s.
    period_s: float
    #: Whether the law learns at all.
    learning: bool
    #: RMS of the nominal first-cycle error (computed torque alone), rad.
    first_rms_rad: float
    #: Its max |e|, rad.
    first_max_abs_rad: float
    #: Saturated samples of the nominal cycle.
    saturated_samples: int
    #: Frequency-domain results.
    frequency: FrequencyReport
    #: Lifted-system results.
    lifted: LiftedReport
    #: Lifted prediction.
    prediction: Prediction
    #: One-line verdict.
    verdict: str
    #: The report as ``fourbar analyze`` prints it.
    text: str
    #: The effective configuration analysed, as TOML.
    config_toml: str
    #: The whole report as nested dicts and lists (``None`` where the report has no value).
    data: Mapping[str, Any]

    @classmethod
    def _from_report(cls, data: Mapping[str, Any], text: str, config_toml: str) -> Analysis:
        fields = {
            **data,
            "frequency": FrequencyReport._from_dict(data["frequency"]),
            "lifted": LiftedReport(**data["lifted"]),
            "prediction": Prediction._from_dict(data["prediction"]),
        }
        return cls(**fields, text=text, config_toml=config_toml, data=data)

    @property
    def spectral_radius(self) -> float:
        """Spectral radius of the lifted learning map Q(I − LP) (< 1: converges)."""
        return self.lifted.spectral_radius

    @property
    def max_gain_worst(self) -> float:
        """max over frequency and over the cycle of |Q(1 − L·T)| (> 1: some band grows)."""
        return self.frequency.max_gain_worst

    @property
    def predicted_iteration(self) -> NDArray[np.int64]:
        """Iterations of the lifted prediction."""
        return np.array([i.iteration for i in self.prediction.iterations], dtype=np.int64)

    @property
    def predicted_rms_rad(self) -> NDArray[np.float64]:
        """Predicted RMS error per iteration, rad."""
        return np.array([i.rms_rad for i in self.prediction.iterations], dtype=np.float64)

    @property
    def predicted_max_abs_rad(self) -> NDArray[np.float64]:
        """Predicted max |error| per iteration, rad."""
        return np.array([i.max_abs_rad for i in self.prediction.iterations], dtype=np.float64)

    @property
    def frequency_hz(self) -> NDArray[np.float64]:
        """Frequencies of the frequency-domain rows, Hz."""
        return np.array([r.freq_hz for r in self.frequency.rows], dtype=np.float64)

    @property
    def gain_worst(self) -> NDArray[np.float64]:
        """|Q(1 − L·T)| at each frequency, worst over the cycle."""
        return np.array([r.gain_worst for r in self.frequency.rows], dtype=np.float64)

    @property
    def gain_mean(self) -> NDArray[np.float64]:
        """|Q(1 − L·T̄)| at each frequency with the cycle-mean T."""
        return np.array([r.gain_mean for r in self.frequency.rows], dtype=np.float64)

    def __repr__(self) -> str:
        return f"Analysis({self.verdict!r})"
