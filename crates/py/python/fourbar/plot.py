"""The thesis's figures (chapter 5) drawn with matplotlib from a :class:`~fourbar.SimResult`
(of :func:`fourbar.simulate` or :func:`fourbar.read_log`) or from the model itself.

Every function draws into ``ax`` (or a new figure when ``ax`` is ``None``) and returns the
:class:`~matplotlib.figure.Figure`. Nothing here picks a backend: scripts that only save
files should select ``Agg`` first (``python -m fourbar.figures`` does).

>>> import matplotlib
>>> matplotlib.use("Agg")
>>> import fourbar, fourbar.plot
>>> fig = fourbar.plot.trajectory(fourbar.IlcCycle(), cycles=2)        # Fig 5.3
>>> len(fig.axes)
3
>>> r = fourbar.simulate(iterations=3)
>>> ax = fourbar.plot.rms_per_iteration(r).axes[0]                      # Fig 5.9
>>> ax.get_ylabel()
'RMS error (rad)'
"""

from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Sequence, Union

import numpy as np
from numpy.typing import NDArray

from ._extras import require

require("matplotlib", "fourbar.plot", "plot")
import matplotlib.pyplot as plt  # noqa: E402  (after the check that names the extra)
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from ._fourbar import IlcCycle, Robot
from ._identification import Identification
from ._result import SimResult

__all__ = [
    "trajectory",
    "required_torque",
    "cycle_error",
    "run_error",
    "rms_per_iteration",
    "max_per_iteration",
    "first_vs_last",
    "cycle_of",
    "robot_of",
    "identification_fit",
    "robustness_map",
    "predicted_radius",
]

#: Nominal (continuous) torque of the thesis robot's motor, N·m (thesis 5.1.1).
MOTOR_NOMINAL_NM = 0.128

Results = Union[SimResult, Mapping[str, SimResult]]


def _axes(ax: Optional[Axes], figsize: tuple[float, float] = (7.0, 3.6)) -> tuple[Figure, Axes]:
    if ax is not None:
        fig = ax.get_figure()
        if not isinstance(fig, Figure):
            raise ValueError("ax must belong to a Figure")
        return fig, ax
    fig, new = plt.subplots(figsize=figsize, layout="constrained")
    return fig, new


def cycle_of(result: SimResult) -> IlcCycle:
    """The reference cycle of a result's configuration."""
    t = result.config.get("trajectory", {})
    return IlcCycle(
        theta0_rad=float(t.get("theta0_rad", 0.0)),
        thetaf_rad=float(t.get("thetaf_rad", np.pi)),
        dwell_s=float(t.get("dwell_s", 0.5)),
        move_s=float(t.get("move_s", 0.5)),
        shape=t.get("shape", "there_and_back"),
    )


def robot_of(result: SimResult) -> Robot:
    """The robot of a result's configuration (the plant's nominal parameters)."""
    return Robot(**dict(result.config.get("robot", {})))


def trajectory(
    source: Union[IlcCycle, SimResult, None] = None,
    *,
    cycles: int = 2,
    dt_s: float = 0.001,
    fig: Optional[Figure] = None,
) -> Figure:
    """Fig 5.3: position, velocity and acceleration of ``cycles`` successive cycles."""
    cycle = cycle_of(source) if isinstance(source, SimResult) else (source or IlcCycle())
    sp = cycle.sampled(dt_s, cycles)
    if fig is None:
        fig = plt.figure(figsize=(7.0, 6.0), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    rows = (
        (sp.pos_rad, "position (rad)"),
        (sp.vel_rad_s, "velocity (rad/s)"),
        (sp.acc_rad_s2, "acceleration (rad/s²)"),
    )
    for ax, (y, label) in zip(axes, rows):
        ax.plot(sp.t_s, y, lw=1.2)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"Reference trajectory, {cycles} cycles of {cycle.period_s:g} s")
    axes[-1].set_xlabel("time (s)")
    return fig


def required_torque(
    robot: Optional[Robot] = None,
    cycle: Optional[IlcCycle] = None,
    *,
    dt_s: float = 0.001,
    motor: bool = True,
    ax: Optional[Axes] = None,
) -> Figure:
    """Fig 5.4: the torque the model needs to follow one cycle (inverse dynamics).

    Motor side by default (τ_link / transmission ratio), as the thesis compares it with the
    motor's 128 mN·m nominal torque.
    """
    robot = robot or Robot()
    cycle = cycle or IlcCycle()
    sp = cycle.sampled(dt_s, 1)
    tau = robot.inverse_dynamics(sp.pos_rad, sp.vel_rad_s, sp.acc_rad_s2)
    if motor:
        tau = robot.motor_torque(tau)
    fig, ax = _axes(ax)
    ax.plot(sp.t_s, tau, lw=1.2)
    side = "motor" if motor else "link"
    peak = float(np.max(np.abs(tau)))
    ax.set_title(
        f"Required {side} torque (peak {1e3 * peak:.1f} mN·m"
        + (f", motor nominal {1e3 * MOTOR_NOMINAL_NM:.0f} mN·m)" if motor else ")")
    )
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{side} torque (N·m)")
    ax.grid(True, alpha=0.3)
    return fig


def cycle_error(
    result: SimResult,
    iteration: int = 1,
    *,
    ax: Optional[Axes] = None,
    label: Optional[str] = None,
) -> Figure:
    """Figs 5.5, 5.6: the position error θd − θ over one cycle (1-based ``iteration``;
    negative counts from the end)."""
    e = result.error_rad
    row = result.row(iteration)
    it = int(_kept(result)[row])
    fig, ax = _axes(ax)
    ax.plot(result.t_s, e[row], lw=1.0, label=label or f"iteration {it}")
    ax.set_xlabel("time in cycle (s)")
    ax.set_ylabel("position error (rad)")
    ax.set_title(f"Position error, iteration {it}")
    ax.grid(True, alpha=0.3)
    return fig


def run_error(result: SimResult, *, ax: Optional[Axes] = None) -> Figure:
    """Figs 5.7, 5.8: the position error over the whole run, cycle after cycle."""
    e = result.error_rad
    k, n = e.shape
    its = _kept(result)
    t = ((its[:, None] - 1) * (n * result.period_s) + result.t_s[None, :]).ravel()
    fig, ax = _axes(ax)
    # Rows not kept (logs sample every n-th cycle) leave gaps rather than joined lines.
    y = np.concatenate([e, np.full((k, 1), np.nan)], axis=1).ravel()
    t = np.concatenate([t.reshape(k, n), np.full((k, 1), np.nan)], axis=1).ravel()
    ax.plot(t, y, lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position error (rad)")
    ax.set_title(f"Position error over {result.completed_iterations} iterations")
    ax.grid(True, alpha=0.3)
    return fig


def _per_iteration(
    results: Results,
    metric: str,
    ylabel: str,
    title: str,
    ax: Optional[Axes],
    log: bool,
) -> Figure:
    items = results.items() if isinstance(results, Mapping) else [(None, results)]
    fig, ax = _axes(ax)
    for label, r in items:
        y: NDArray[np.float64] = getattr(r, metric)
        ax.plot(r.iteration, y, marker="." if y.size <= 50 else None, lw=1.2, label=label)
    if log:
        ax.set_yscale("log")
    if isinstance(results, Mapping):
        ax.legend()
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    return fig


def rms_per_iteration(
    results: Results, *, ax: Optional[Axes] = None, log: bool = True, title: str = "RMS position error per iteration"
) -> Figure:
    """Figs 5.9, 5.12 (one result) and 5.14 (a mapping label → result, compared):
    RMS of the error of each cycle (thesis eq 5.1)."""
    return _per_iteration(results, "rms_rad", "RMS error (rad)", title, ax, log)


def max_per_iteration(
    results: Results, *, ax: Optional[Axes] = None, log: bool = True, title: str = "Maximum |error| per iteration"
) -> Figure:
    """Fig 5.10: the maximum absolute error of each cycle."""
    return _per_iteration(results, "max_abs_rad", "max |error| (rad)", title, ax, log)


def first_vs_last(
    result: SimResult,
    *,
    ax: Optional[Axes] = None,
    iterations: Sequence[int] = (1, -1),
    title: Optional[str] = None,
) -> Figure:
    """Figs 5.11, 5.13: the error of the first and the last cycle on one plot."""
    fig, ax = _axes(ax)
    for it in iterations:
        row = result.row(it)
        ax.plot(result.t_s, result.error_rad[row], lw=1.0, label=f"iteration {int(_kept(result)[row])}")
    ax.legend()
    ax.set_xlabel("time in cycle (s)")
    ax.set_ylabel("position error (rad)")
    ax.set_title(title or "Error of the first and the last cycle")
    ax.grid(True, alpha=0.3)
    return fig


def _kept(result: SimResult) -> NDArray[np.int64]:
    its = result.series_iteration
    return its if its is not None else result.iteration


def identification_fit(result: "Identification", *, ax: Optional[Axes] = None) -> Figure:
    """Measured (filtered) against predicted link torque at the rows of an identification
    (:func:`fourbar.identify`), with the residual RMS in the title."""
    fig, ax = _axes(ax)
    ax.plot(result.t_s, result.measured_nm, lw=1.0, label="measured (filtered)")
    ax.plot(result.t_s, result.predicted_nm, lw=1.0, ls="--", label="identified model")
    ax.legend()
    ax.set_xlabel("time (s)")
    ax.set_ylabel("link torque (N·m)")
    ax.set_title(f"Identification fit: residual RMS {result.residual_rms_nm:.3g} N·m")
    return fig


def _with_field(base: Optional[Mapping[str, Any]], path: str, value: Any) -> Dict[str, Any]:
    """A copy of the configuration dict ``base`` with the dotted field ``path`` set."""
    import copy

    cfg: Dict[str, Any] = copy.deepcopy(dict(base or {}))
    node = cfg
    *parents, leaf = path.split(".")
    for name in parents:
        node = node.setdefault(name, {})
    node[leaf] = value
    return cfg


def predicted_radius(
    x: str,
    xs: Sequence[Any],
    y: str,
    ys: Sequence[Any],
    *,
    base: Optional[Mapping[str, Any]] = None,
) -> NDArray[np.float64]:
    """The spectral radius :func:`fourbar.analyze` predicts for the learning map (the one with
    the state carried from cycle to cycle in continuous operation, else the lifted map's) at
    every (``y``, ``x``) pair of values: a ``len(ys) × len(xs)`` array; above 1 the error is
    predicted to grow. NaN where the analysis refuses the configuration."""
    from ._api import analyze

    out = np.full((len(ys), len(xs)), np.nan)
    for i, yv in enumerate(ys):
        for j, xv in enumerate(xs):
            cfg = _with_field(_with_field(base, x, _plain(xv)), y, _plain(yv))
            try:
                a = analyze(cfg, stride_samples=30, norm_iterations=20, radius_iterations=60)
            except (ValueError, RuntimeError):
                continue
            lifted = a.lifted
            r = lifted.spectral_radius_carry_over
            out[i, j] = lifted.spectral_radius if r is None else r
    return out


def _plain(v: Any) -> Any:
    item = getattr(v, "item", None)
    return item() if callable(item) and not isinstance(v, str) else v


def _edges(values: NDArray[np.float64], log: bool) -> NDArray[np.float64]:
    """Cell edges around sorted centres (geometric midpoints on a log axis)."""
    v = np.log(values) if log else values
    if len(v) == 1:
        e = np.array([v[0] - 0.5, v[0] + 0.5]) if not log else np.array([v[0] - 0.1, v[0] + 0.1])
    else:
        mid = (v[1:] + v[:-1]) / 2
        e = np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])
    return np.exp(e) if log else e


def _log_spaced(values: NDArray[np.float64]) -> bool:
    return bool(len(values) > 2 and values[0] > 0 and values[-1] / values[0] >= 10.0)


def robustness_map(
    df: Any,
    x: str,
    y: str,
    value: str = "last_over_first",
    *,
    boundary: bool = True,
    ax: Optional[Axes] = None,
    base: Optional[Mapping[str, Any]] = None,
    mark: Optional[str] = "diverged",
) -> Figure:
    """A heatmap of ``value`` over two swept fields of a :func:`fourbar.sweep` frame (log
    colour scale; runs that failed are grey), with the boundary :func:`fourbar.analyze`
    predicts drawn over it: the contour where :func:`predicted_radius` crosses 1 (``base`` is
    the sweep's base configuration, for the analysis). Several rows per cell (other swept
    fields, Monte Carlo repeats) are averaged geometrically. Cells where the boolean column
    ``mark`` holds for any row (by default ``diverged``: a watchdog fired, the run failed, or
    its error grew) get a white ×, so that a run the watchdog rolled back to its best
    iteration (last/first RMS below 1) still shows.

    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import fourbar, fourbar.plot
    >>> df = fourbar.sweep({"ilc.kp": [0.1, 0.3], "controller.model_error.inertia_scale": [0.8, 1.2]}, iterations=3)
    >>> fig = fourbar.plot.robustness_map(df, "ilc.kp", "controller.model_error.inertia_scale", boundary=False)
    >>> fig.axes[0].get_xlabel()
    'ilc.kp'
    """
    import matplotlib.colors as mcolors

    for name in (x, y, value):
        if name not in df.columns:
            raise ValueError(f"robustness_map: no column {name!r} in the frame (columns: {', '.join(map(str, df.columns))})")
    xs = np.array(sorted(df[x].unique()), dtype=float)
    ys = np.array(sorted(df[y].unique()), dtype=float)
    v = np.asarray(df[value], dtype=float)
    v = np.where(np.isfinite(v) & (v > 0), v, np.nan)
    logv = np.log(v)
    grid = np.full((len(ys), len(xs)), np.nan)
    xi = np.searchsorted(xs, np.asarray(df[x], dtype=float))
    yi = np.searchsorted(ys, np.asarray(df[y], dtype=float))
    for i in range(len(ys)):
        for j in range(len(xs)):
            cell = logv[(yi == i) & (xi == j)]
            cell = cell[np.isfinite(cell)]
            if len(cell):
                grid[i, j] = np.exp(cell.mean())
    fig, ax = _axes(ax, figsize=(6.4, 4.8))
    xlog, ylog = _log_spaced(xs), _log_spaced(ys)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.75")
    finite = grid[np.isfinite(grid)]
    norm = mcolors.LogNorm(vmin=float(finite.min()), vmax=float(finite.max())) if len(finite) else None
    mesh = ax.pcolormesh(_edges(xs, xlog), _edges(ys, ylog), np.ma.masked_invalid(grid), cmap=cmap, norm=norm, shading="flat")
    fig.colorbar(mesh, ax=ax, label=value)
    if xlog:
        ax.set_xscale("log")
    if ylog:
        ax.set_yscale("log")
    if mark is not None and mark in df.columns:
        flagged = np.asarray(df[mark], dtype=bool)
        cells = {(int(a), int(b)) for a, b, f in zip(xi, yi, flagged) if f}
        if cells:
            ax.scatter(
                [xs[j] for j, _ in cells], [ys[i] for _, i in cells], marker="x", s=14, c="white", linewidths=0.8, label=mark
            )
            ax.legend(loc="upper left", fontsize=8, framealpha=0.6)
    if boundary and len(xs) > 1 and len(ys) > 1:
        radius = predicted_radius(x, list(xs), y, list(ys), base=base)
        if np.nanmin(radius) < 1.0 < np.nanmax(radius):
            cs = ax.contour(xs, ys, radius, levels=[1.0], colors="white", linewidths=2.0)
            ax.clabel(cs, fmt={1.0: "predicted ρ = 1"}, fontsize=8)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    return fig
