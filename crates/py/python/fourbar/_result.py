"""The result of a run, from :func:`fourbar.simulate` or :func:`fourbar.read_log`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Tuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["SimResult"]

_F = NDArray[np.float64]
_I = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class SimResult:
    """Per-iteration metrics of a run and, when kept, its time series.

    Arrays of per-iteration metrics have one entry per completed iteration (cycle), in the
    order of :attr:`iteration` (1-based). :attr:`series` maps a signal name to a 2-D float64
    array of shape ``(rows, samples_per_cycle)``, one row per iteration of
    :attr:`series_iteration`, built by Rust and handed to numpy without a copy; it is ``None`` unless the run kept its series (``keep_series=True``, or a
    log written with per-sample records).

    Series of :func:`fourbar.simulate`: ``theta_rad``, ``theta_d_rad_s`` (true plant state),
    ``error_rad`` (θd − θ), ``reference_rad`` (handed to computed torque), ``correction``
    (learned; rad, or N·m for parallel injection), ``tau_link_nm``, ``tau_motor_nm``.
    Series of :func:`fourbar.read_log`: the log's per-sample fields (``desired_rad``,
    ``measured_rad``, ``error_rad``, ``tau_motor_nm``, …).

    A plain dataclass of numpy arrays: picklable, so results come back from process pools.
    """

    #: The complete effective configuration (every section, every default spelled out).
    config: Mapping[str, Any]
    #: The same configuration as TOML text (what ``fourbar simulate --config`` reads).
    config_toml: str
    #: 1-based iteration numbers.
    iteration: _I
    #: RMS of the true error over each cycle (thesis eq 5.1), rad.
    rms_rad: _F
    #: Max |error| over each cycle, rad.
    max_abs_rad: _F
    #: Time within the cycle of each sample, s.
    t_s: _F
    #: Control period, s.
    period_s: float
    #: Samples per cycle.
    samples_per_cycle: int
    #: Iterations completed.
    completed_iterations: int
    #: Whether the run stopped early (Ctrl-C).
    cancelled: bool = False
    #: RMS of the measured error the learner saw (noise, quantisation), rad.
    rms_measured_rad: Optional[_F] = None
    #: Max |measured error|, rad.
    max_abs_measured_rad: Optional[_F] = None
    #: Max |τ_link| applied per cycle, N·m.
    max_abs_tau_link_nm: Optional[_F] = None
    #: Max |τ_motor| applied per cycle, N·m.
    max_abs_tau_motor_nm: Optional[_F] = None
    #: RMS of the learned correction per cycle.
    rms_correction: Optional[_F] = None
    #: Samples saturated by a torque limit, per cycle.
    saturated_samples: Optional[_I] = None
    #: The learner's state after each cycle: ``"learning"``, ``"frozen"``, ``"rolled_back"``.
    learning_state: Tuple[str, ...] = ()
    #: Every watchdog action, as dicts.
    watchdog_events: Tuple[Mapping[str, Any], ...] = ()
    #: Computed-torque gains in use (``kp``, ``ki``, ``kd``).
    gains: Mapping[str, float] = field(default_factory=dict)
    #: Desired angle θd over one cycle, rad (``None`` without series).
    desired_rad: Optional[_F] = None
    #: Signal name → (rows, samples) array, or ``None``.
    series: Optional[Mapping[str, _F]] = None
    #: The iteration of each row of :attr:`series` (all iterations for ``simulate``; a log
    #: keeps samples of the first, the last and every ``log.sample_every_iterations``-th).
    series_iteration: Optional[_I] = None
    #: ``"simulate"``, or the path of the log it was read from.
    source: str = "simulate"

    @property
    def error_rad(self) -> _F:
        """The error θd − θ of every cycle, shape ``(iterations, samples)``.

        Raises ``ValueError`` if the series were not kept.
        """
        return self.signal("error_rad")

    def row(self, iteration: int) -> int:
        """The row of :attr:`series` holding 1-based ``iteration`` (negative: from the end of
        the rows kept)."""
        its = self.series_iteration
        if self.series is None or its is None:
            self.signal("error_rad")  # raises the "no time series" error
            raise AssertionError("unreachable")
        if iteration < 0:
            if -iteration > its.size:
                raise ValueError(f"only {its.size} cycles were kept, cannot take {iteration}")
            return its.size + iteration
        hits = np.flatnonzero(its == iteration)
        if hits.size == 0:
            kept = ", ".join(str(int(i)) for i in its[:12]) + (", ..." if its.size > 12 else "")
            raise ValueError(f"iteration {iteration} was not kept; kept: {kept}")
        return int(hits[0])

    def signal(self, name: str) -> _F:
        """The series ``name`` (iterations × samples), with a clear error if absent."""
        if self.series is None:
            raise ValueError(
                "this result has no time series: run fourbar.simulate(..., keep_series=True) "
                "or log with per_sample = true"
            )
        try:
            return self.series[name]
        except KeyError:
            raise KeyError(
                f"no series {name!r}; available: {', '.join(sorted(self.series))}"
            ) from None

    def __repr__(self) -> str:
        rms = self.rms_rad
        first = f"{rms[0]:.3g}" if rms.size else "-"
        last = f"{rms[-1]:.3g}" if rms.size else "-"
        kept = "with series" if self.series is not None else "metrics only"
        return (
            f"SimResult({self.completed_iterations} iterations × {self.samples_per_cycle} samples, "
            f"rms {first} → {last} rad, {kept}, source={self.source!r})"
        )
