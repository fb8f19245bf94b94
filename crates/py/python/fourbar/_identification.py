"""The result of :func:`fourbar.identify`: base dynamic parameters from a run log."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping, Optional, Tuple, Union

import numpy as np
from numpy.typing import NDArray

from . import _fourbar

if TYPE_CHECKING:  # matplotlib is an optional extra
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["Identification", "identify"]

_F = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Identification:
    """Base parameters identified by weighted least squares (docs/identification.md).

    Base parameter ``j`` is the combination of standard parameters named ``names[j]``
    (``"J1 + 0.36·J3 + 16·Jr + 0.0047·m2"``), in ``units[j]``.
    """

    #: Each base parameter as its combination of standard parameters.
    names: Tuple[str, ...]
    #: SI unit of each.
    units: Tuple[str, ...]
    #: Weighted least-squares estimates.
    estimate: _F
    #: Their standard deviations.
    std_dev: _F
    #: Their covariance, (p, p).
    covariance: _F
    #: The base parameters of the log's ``[robot]`` (the reference, e.g. CAD values).
    reference: _F
    #: Condition number of the base regressor, columns normalised.
    condition_number: float
    #: RMS of measured − predicted torque, N·m.
    residual_rms_nm: float
    #: Regression rows, contiguous segments, decimation used.
    rows: int
    segments: int
    decimation: int
    #: Badly excited parameters and mapping notes.
    warnings: Tuple[str, ...]
    #: A ``[robot]`` table with these base parameters (the rest from the reference).
    robot: Mapping[str, Any]
    #: The same as a configuration file (``fourbar simulate --config`` reads it).
    robot_toml: str
    #: Time of each row, s.
    t_s: _F
    #: Filtered measured link torque of each row, N·m.
    measured_nm: _F
    #: The identified model's torque of each row, N·m.
    predicted_nm: _F

    def plot(self, ax: Optional["Axes"] = None) -> "Figure":
        """Measured against predicted torque: :func:`fourbar.plot.identification_fit`."""
        from .plot import identification_fit

        return identification_fit(self, ax=ax)


def identify(
    log: Union[str, "os.PathLike[str]"], *, cutoff_hz: float = 10.0, decimation: int = 0
) -> Identification:
    """Identifies the robot's base dynamic parameters from a run log written with per-sample
    records (``log.per_sample = true``), as ``fourbar identify LOG`` does.

    ``cutoff_hz`` is the zero-phase low-pass on torque and regressor; ``decimation`` keeps
    every n-th row (0: about twice the cutoff). Raises ``FileNotFoundError`` for a missing log
    and :class:`fourbar.ConfigError` (a ``ValueError``) for one that cannot be identified
    from (no samples, too few, a motion that excites nothing).
    """
    d = _fourbar._identify(os.fspath(log), cutoff_hz, decimation)
    d["names"] = tuple(d["names"])
    d["units"] = tuple(d["units"])
    d["warnings"] = tuple(d["warnings"])
    return Identification(**d)
