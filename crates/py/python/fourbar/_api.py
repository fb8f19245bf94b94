"""The experiment runner and run logs, wrapped around the native module."""

from __future__ import annotations

import os
from typing import Any, Dict, Mapping, Optional, Tuple, Union

from . import _fourbar
from ._analysis import Analysis
from ._result import SimResult

__all__ = ["simulate", "config", "read_log", "analyze", "Analysis"]

ConfigSource = Union[Mapping[str, Any], str, "os.PathLike[str]", None]
Section = Optional[Mapping[str, Any]]


def _sections(
    robot: Section,
    trajectory: Section,
    controller: Section,
    ilc: Section,
    simulation: Section,
    iterations: Optional[int],
    seed: Optional[int],
    model: Section = None,
    model_file: Union[str, "os.PathLike[str]", None] = None,
) -> Dict[str, Any]:
    sections: Dict[str, Any] = {}
    if model_file is not None:
        # Absolute: a relative path would otherwise be resolved against no file.
        model = {**(model or {}), "file": os.path.abspath(os.fspath(model_file))}
    for name, value in (
        ("model", model),
        ("robot", robot),
        ("trajectory", trajectory),
        ("controller", controller),
        ("ilc", ilc),
        ("simulation", simulation),
    ):
        if value is not None:
            sections[name] = dict(value)
    # The shortcuts set their keys in the sections; the native module merges the sections over
    # the configuration (its one deep merge).
    if iterations is not None or seed is not None:
        sim: Dict[str, Any] = sections.setdefault("simulation", {})
        if iterations is not None:
            sim["iterations"] = iterations
        if seed is not None:
            sim["plant"] = {**dict(sim.get("plant") or {}), "seed": seed}
    return sections


def simulate(
    config: ConfigSource = None,
    *,
    robot: Section = None,
    trajectory: Section = None,
    controller: Section = None,
    ilc: Section = None,
    simulation: Section = None,
    model: Section = None,
    model_file: Union[str, "os.PathLike[str]", None] = None,
    iterations: Optional[int] = None,
    seed: Optional[int] = None,
    keep_series: bool = False,
) -> SimResult:
    """Runs the ILC experiment on the simulated robot and returns its :class:`SimResult`.

    The configuration is the one ``fourbar simulate`` reads: ``config`` is ``None`` (the
    thesis scenario), a dict, or the path of a TOML file; each keyword section (``robot``,
    ``trajectory``, ``controller``, ``ilc``, ``simulation``) is a dict merged over it key by
    key, with the same field names as the file (see :func:`config` for every field and its
    default); ``model`` (``{"file": path}``) replaces the hand-derived four-bar by a URDF/MJCF
    mechanism. ``iterations``, ``seed`` and ``model_file`` are shortcuts for
    ``simulation.iterations``, ``simulation.plant.seed`` and ``model.file``. With ``keep_series=True`` the result holds every sample of every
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
    sections = _sections(robot, trajectory, controller, ilc, simulation, iterations, seed, model, model_file)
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
    model: Section = None,
    model_file: Union[str, "os.PathLike[str]", None] = None,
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
    sections = _sections(robot, trajectory, controller, ilc, simulation, iterations, seed, model, model_file)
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


def analyze(
    config: ConfigSource = None,
    *,
    robot: Section = None,
    trajectory: Section = None,
    controller: Section = None,
    ilc: Section = None,
    simulation: Section = None,
    model: Section = None,
    model_file: Union[str, "os.PathLike[str]", None] = None,
    iterations: Optional[int] = None,
    seed: Optional[int] = None,
    stride_samples: int = 10,
    norm_iterations: int = 100,
    radius_iterations: int = 400,
    predict_iterations: Optional[int] = None,
) -> Analysis:
    """Predicts, before running, whether and how fast a learning law converges
    (``fourbar analyze``): the loop linearised along the nominal cycle, frequency factor
    |Q(1 − L·T)|, lifted spectral radius and 2-norms, iterations to divergence, converged error.

    Configured exactly like :func:`simulate`. Runs without the GIL.

    >>> import fourbar
    >>> a = fourbar.analyze(ilc={"kp": 0.05, "q_filter": "none"}, iterations=20)
    >>> a.predicted_rms_rad.shape
    (20,)
    >>> isinstance(a.verdict, str), a.prediction.iterations[0].iteration
    (True, 1)
    """
    sections = _sections(robot, trajectory, controller, ilc, simulation, iterations, seed, model, model_file)
    data, text, toml_text = _fourbar._analyze(
        config, sections, stride_samples, norm_iterations, radius_iterations, predict_iterations
    )
    return Analysis._from_report(data, text, toml_text)
