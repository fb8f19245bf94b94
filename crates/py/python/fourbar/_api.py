"""The experiment runner and run logs, wrapped around the native module."""

from __future__ import annotations

import os
from typing import Any, Dict, Mapping, Optional, Tuple, Union

from . import _fourbar
from ._result import SimResult

__all__ = ["simulate", "config", "read_log"]

ConfigSource = Union[Mapping[str, Any], str, "os.PathLike[str]", None]
Section = Optional[Mapping[str, Any]]


def _merge(base: Dict[str, Any], over: Mapping[str, Any]) -> Dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _merge(dict(out[k]), v)
        else:
            out[k] = v
    return out


def _sections(
    robot: Section,
    trajectory: Section,
    controller: Section,
    ilc: Section,
    simulation: Section,
    iterations: Optional[int],
    seed: Optional[int],
) -> Dict[str, Any]:
    sections: Dict[str, Any] = {}
    for name, value in (
        ("robot", robot),
        ("trajectory", trajectory),
        ("controller", controller),
        ("ilc", ilc),
        ("simulation", simulation),
    ):
        if value is not None:
            sections[name] = dict(value)
    shortcut: Dict[str, Any] = {}
    if iterations is not None:
        shortcut["iterations"] = iterations
    if seed is not None:
        shortcut["plant"] = {"seed": seed}
    if shortcut:
        sections["simulation"] = _merge(sections.get("simulation", {}), shortcut)
    return sections


def simulate(
    config: ConfigSource = None,
    *,
    robot: Section = None,
    trajectory: Section = None,
    controller: Section = None,
    ilc: Section = None,
    simulation: Section = None,
    iterations: Optional[int] = None,
    seed: Optional[int] = None,
    keep_series: bool = False,
) -> SimResult:
    """Runs the ILC experiment on the simulated robot and returns its :class:`SimResult`.

    The configuration is the one ``fourbar simulate`` reads: ``config`` is ``None`` (the
    thesis scenario), a dict, or the path of a TOML file; each keyword section (``robot``,
    ``trajectory``, ``controller``, ``ilc``, ``simulation``) is a dict merged over it key by
    key, with the same field names as the file (see :func:`config` for every field and its
    default). ``iterations`` and ``seed`` are shortcuts for ``simulation.iterations`` and
    ``simulation.plant.seed``. With ``keep_series=True`` the result holds every sample of every
    cycle as (iterations × samples) arrays.

    The run releases the GIL, so threads and process pools run experiments in parallel; Ctrl-C
    stops it between cycles (``KeyboardInterrupt``).

    Raises ``ConfigError`` (a ``ValueError``) naming the field for an invalid configuration,
    ``FileNotFoundError`` for a missing file, ``SimulationError`` (a ``RuntimeError``) when
    the plant leaves the reachable range or diverges.

    >>> import fourbar
    >>> pd = {"law": "pd", "kp": 0.2, "kd": 0.2, "derivative": "per_sample_difference"}
    >>> r = fourbar.simulate(ilc=pd, iterations=5)
    >>> r.rms_rad.shape, r.completed_iterations
    ((5,), 5)
    >>> bool(r.rms_rad[-1] < 0.5 * r.rms_rad[0])    # learning cuts the error
    True
    >>> r = fourbar.simulate(iterations=2, keep_series=True)
    >>> r.error_rad.shape                           # iterations × samples (3 s at 1 kHz)
    (2, 3000)
    """
    sections = _sections(robot, trajectory, controller, ilc, simulation, iterations, seed)
    fields = _fourbar._simulate(config, sections, keep_series)
    return SimResult(**fields)


def config(
    config: ConfigSource = None,
    *,
    robot: Section = None,
    trajectory: Section = None,
    controller: Section = None,
    ilc: Section = None,
    simulation: Section = None,
    iterations: Optional[int] = None,
    seed: Optional[int] = None,
) -> Tuple[Dict[str, Any], str]:
    """The effective configuration ``simulate`` would run, as ``(dict, toml_text)``.

    Validated like ``simulate``'s, with every default filled in: the place to look up a
    field's name.

    >>> import fourbar
    >>> cfg, text = fourbar.config(ilc={"kp": 0.05})
    >>> cfg["ilc"]["kp"], cfg["simulation"]["iterations"], cfg["controller"]["law"]
    (0.05, 200, 'pid')
    >>> "[ilc]" in text
    True
    """
    sections = _sections(robot, trajectory, controller, ilc, simulation, iterations, seed)
    return _fourbar._config(config, sections)


def read_log(path: Union[str, "os.PathLike[str]"], *, samples: bool = True) -> SimResult:
    """Reads a run log (MCAP, written by ``fourbar simulate``/``fourbar run``).

    Returns a :class:`SimResult` with the per-iteration metrics, the stored configuration and,
    when the log has per-sample records (and ``samples`` is true), the time series as
    (iterations × samples) arrays under the log's field names. A log cut short (a killed run)
    is read up to its last complete cycle.

    Raises ``FileNotFoundError``, or ``ValueError`` for a file that is not one of our logs.
    """
    fields = _fourbar._read_log(os.fspath(path), samples)
    return SimResult(**fields)
