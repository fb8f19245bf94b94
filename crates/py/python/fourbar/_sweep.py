"""Parameter studies: a grid or a Monte Carlo sample over configuration fields, one row per
run, executed on all local cores by the native executor or on a Dask cluster.

The spec is the one ``fourbar sweep SPEC.toml`` reads (docs/sweeps.md): a ``base``
configuration layer plus a ``grid`` or a ``monte_carlo`` table. The runs are numbered; a run's
values are a function of its number only, so the rows do not depend on where, in which batch
or in which order a run is executed.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Dict, Iterable, List, Mapping, Optional, Sequence, Union

from . import _fourbar
from ._extras import require

if TYPE_CHECKING:
    import pandas

__all__ = ["Grid", "MonteCarlo", "sweep", "sweep_spec", "main"]

#: The optional per-run columns ``keep`` may ask for.
KEEP_COLUMNS = ("rms_rad",)

#: The summary columns after ``run`` and the swept fields, in order (the native sweep's, as
#: ``fourbar sweep`` writes them, without the optional ones).
SUMMARY_COLUMNS = tuple(c for c in _fourbar._SWEEP_SUMMARY_COLUMNS if c not in KEEP_COLUMNS)


@dataclass(frozen=True)
class Grid:
    """Every combination of the values: dotted field name → values, the last field varying
    fastest (row-major in the order given).

    >>> Grid({"ilc.kp": [0.1, 0.2], "controller.model_error.inertia_scale": [0.5, 1.0, 1.5]}).spec()
    {'grid': {'ilc.kp': [0.1, 0.2], 'controller.model_error.inertia_scale': [0.5, 1.0, 1.5]}}
    """

    fields: Mapping[str, Sequence[Any]]

    def spec(self) -> Dict[str, Any]:
        """The ``grid`` table of a spec."""
        return {"grid": {name: [_plain(v) for v in values] for name, values in self.fields.items()}}


@dataclass(frozen=True)
class MonteCarlo:
    """``n`` runs, each field drawn from its distribution with the generator seeded by ``seed``
    and the run's number. A distribution is a dict: ``{"dist": "uniform", "low": a, "high": b}``,
    ``normal`` (``mean``, ``std``), ``log_uniform`` (``low``, ``high``), ``uniform_int``
    (``low``, ``high``, both included) or ``choice`` (``values``).

    >>> MonteCarlo({"ilc.kp": {"dist": "uniform", "low": 0.05, "high": 0.3}}, n=100, seed=1).spec()["monte_carlo"]["n"]
    100
    """

    fields: Mapping[str, Mapping[str, Any]]
    n: int
    seed: int = 0

    def spec(self) -> Dict[str, Any]:
        """The ``monte_carlo`` table of a spec."""
        fields = {
            name: {k: ([_plain(x) for x in v] if k == "values" else _plain(v)) for k, v in d.items()}
            for name, d in self.fields.items()
        }
        return {"monte_carlo": {"n": int(self.n), "seed": int(self.seed), "fields": fields}}


Space = Union[Grid, MonteCarlo, Mapping[str, Sequence[Any]]]
Base = Union[Mapping[str, Any], str, "os.PathLike[str]", None]


def _plain(v: Any) -> Any:
    """numpy scalars as the Python values they hold (the native module takes plain values)."""
    item = getattr(v, "item", None)
    if callable(item) and not isinstance(v, (str, bytes)):
        return item()
    return v


def _spec(space: Space, base: Base) -> Dict[str, Any]:
    if isinstance(space, (Grid, MonteCarlo)):
        spec = space.spec()
    elif isinstance(space, Mapping):
        spec = Grid(space).spec()
    else:
        raise TypeError(
            f"space must be fourbar.Grid, fourbar.MonteCarlo or a dict of field → values, not {type(space).__name__}"
        )
    if base is None:
        spec["base"] = {}
    elif isinstance(base, Mapping):
        spec["base"] = dict(base)
    else:
        # A configuration file: its effective configuration (relative paths resolved).
        from ._api import config

        spec["base"] = config(base)[0]
    return spec


def sweep(
    space: Space,
    *,
    base: Base = None,
    iterations: Optional[int] = None,
    client: Any = None,
    keep: Iterable[str] = (),
    batch_size: Optional[int] = None,
    threads: Optional[int] = None,
) -> "pandas.DataFrame":
    """Runs a parameter study and returns one row per run, sorted by run number.

    ``space`` is a :class:`Grid` (or a plain dict of dotted field name → values) or a
    :class:`MonteCarlo` sample; ``base`` the configuration every run starts from (a dict of
    sections, a TOML file, or ``None`` for the defaults); ``iterations`` overrides
    ``simulation.iterations``. Field names are the configuration's dotted names
    (``ilc.kp``, ``controller.model_error.inertia_scale``, ``simulation.plant.seed``,
    ``ilc.law``…); an unknown name or a value the configuration refuses raises
    ``ConfigError`` naming the field before any run starts.

    Without ``client`` the runs are spread over ``threads`` native threads (default: one per
    core; the GIL is released). With a ``dask.distributed.Client`` they are batched
    (``batch_size`` runs per task, default a quarter of an even share per worker thread) and
    executed on the cluster's workers; a batch lost with its worker is run again, and every
    run appears exactly once. The rows are the same, bit for bit, either way.

    Columns: ``run``, one per swept field, then ``completed_iterations``, ``first_rms_rad``,
    ``last_rms_rad``, ``min_rms_rad``, ``max_abs_rad``, ``last_over_first``,
    ``iterations_to_10x`` and ``iterations_to_100x`` (first iteration at or below a tenth /
    hundredth of the first RMS; ``<NA>`` if never), ``watchdog_events``, ``final_state`` (the
    learner's), ``diverged`` (a watchdog fired, the simulation failed, or the last RMS is above
    the first), ``error`` (why the run failed, else missing: a failed run is a row) and, with
    ``keep=("rms_rad",)``, the per-iteration RMS as an array per row.

    >>> import fourbar
    >>> df = fourbar.sweep({"ilc.kp": [0.1, 0.2]}, iterations=3)
    >>> list(df["run"]), list(df["ilc.kp"]), list(df["completed_iterations"])
    ([0, 1], [0.1, 0.2], [3, 3])
    >>> bool((df["last_over_first"] < 1).all())
    True
    """
    return sweep_spec(
        _spec(space, base),
        iterations=iterations,
        client=client,
        keep=keep,
        batch_size=batch_size,
        threads=threads,
    )


def sweep_spec(
    spec: Mapping[str, Any],
    *,
    origin: str = "sweep spec",
    iterations: Optional[int] = None,
    client: Any = None,
    keep: Iterable[str] = (),
    batch_size: Optional[int] = None,
    threads: Optional[int] = None,
) -> "pandas.DataFrame":
    """:func:`sweep` of a spec as a dict (the tables of a spec file: ``base``, ``grid`` or
    ``monte_carlo``); ``origin`` names it in errors."""
    import pandas as pd

    keep = (keep,) if isinstance(keep, str) else tuple(keep)
    unknown = [k for k in keep if k not in KEEP_COLUMNS]
    if unknown:
        raise ValueError(f"keep: unknown column {unknown[0]!r}, expected one of {', '.join(KEEP_COLUMNS)}")
    keep_rms = "rms_rad" in keep
    if batch_size is not None and batch_size < 1:
        raise ValueError(f"batch_size must be at least 1, got {batch_size}")
    if threads is not None and threads < 1:
        raise ValueError(f"threads must be at least 1, got {threads}")
    spec = dict(spec)
    if client is None:
        columns = _fourbar._sweep(spec, None, origin, iterations, threads, keep_rms)
        return _frame(pd, [columns], keep_rms)
    require("dask.distributed", "fourbar.sweep(client=...)", "dask")
    n, _fields = _fourbar._sweep_info(spec, origin, iterations)
    if batch_size is None:
        workers = sum(client.nthreads().values()) or 1
        batch_size = max(1, math.ceil(n / (4 * workers)))
    batches = [list(range(i, min(i + batch_size, n))) for i in range(0, n, batch_size)]
    return _frame(pd, _gather(client, spec, origin, iterations, threads or 1, keep_rms, batches, n), keep_rms)


def _run_batch(
    spec: Dict[str, Any],
    indices: List[int],
    origin: str,
    iterations: Optional[int],
    threads: int,
    keep_rms: bool,
) -> Dict[str, Any]:
    """A Dask task: the runs ``indices`` of ``spec`` on the worker, by the native executor."""
    return _fourbar._sweep(spec, indices, origin, iterations, threads, keep_rms)


def _gather(
    client: Any,
    spec: Dict[str, Any],
    origin: str,
    iterations: Optional[int],
    threads: int,
    keep_rms: bool,
    batches: List[List[int]],
    n: int,
) -> List[Dict[str, Any]]:
    distributed = require("dask.distributed", "fourbar.sweep(client=...)", "dask")
    futures = client.map(
        _run_batch,
        [spec] * len(batches),
        batches,
        [origin] * len(batches),
        [iterations] * len(batches),
        [threads] * len(batches),
        [keep_rms] * len(batches),
        pure=False,
    )
    seen: set[int] = set()
    parts: List[Dict[str, Any]] = []
    for _future, columns in distributed.as_completed(futures, with_results=True):
        # Each run is taken once, whichever attempt of its batch delivered it first.
        fresh = [i for i, run in enumerate(columns["index"]) if int(run) not in seen]
        if not fresh:
            continue
        seen.update(int(columns["index"][i]) for i in fresh)
        parts.append(_select(columns, fresh))
    if len(seen) != n:
        missing = sorted(set(range(n)) - seen)
        raise RuntimeError(f"the cluster returned {len(seen)} of {n} runs (missing: {missing[:10]})")
    return parts


def _select(columns: Dict[str, Any], rows: List[int]) -> Dict[str, Any]:
    if len(rows) == len(columns["index"]):
        return columns
    out: Dict[str, Any] = {}
    for name, col in columns.items():
        if name == "fields":
            out[name] = col
        elif name == "params":
            out[name] = [[c[i] for i in rows] for c in col]
        elif isinstance(col, list):
            out[name] = [col[i] for i in rows]
        else:
            out[name] = col[rows]
    return out


def _frame(pd: Any, parts: List[Dict[str, Any]], keep_rms: bool) -> "pandas.DataFrame":
    """One frame from the column batches, sorted by run: the same construction whatever the
    executor, so that the frames are identical."""
    import numpy as np

    fields: List[str] = parts[0]["fields"]

    def cat(name: str) -> Any:
        cols = [p[name] for p in parts]
        if isinstance(cols[0], list):
            return [x for c in cols for x in c]
        return np.concatenate(cols)

    run = cat("index")
    order = np.argsort(run, kind="stable")

    def take(values: Any) -> Any:
        if isinstance(values, list):
            return [values[i] for i in order]
        return values[order]

    data: Dict[str, Any] = {"run": take(run)}
    for k, name in enumerate(fields):
        data[name] = take([x for p in parts for x in p["params"][k]])
    for name in SUMMARY_COLUMNS:
        values = take(cat(name))
        if name.startswith("iterations_to_"):
            values = pd.array(values, dtype="Int64")
        elif name in ("final_state", "error"):
            values = pd.array(values, dtype=object)
        data[name] = values
    if keep_rms:
        data["rms_rad"] = pd.array(take(cat("rms_rad")), dtype=object)
    frame: "pandas.DataFrame" = pd.DataFrame(data)
    return frame


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m fourbar.sweep``: a spec file on the local cores or on a Dask scheduler, to
    CSV or Parquet."""
    parser = argparse.ArgumentParser(
        prog="python -m fourbar.sweep",
        description="Run a sweep spec (the TOML file `fourbar sweep` reads) locally on all cores, "
        "or on a Dask cluster with --scheduler; one row per run.",
    )
    parser.add_argument("spec", metavar="SPEC.toml", help="the sweep spec")
    parser.add_argument("--output", "-o", required=True, metavar="FILE", help="FILE.csv or FILE.parquet")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler, e.g. tcp://HOST:8786")
    parser.add_argument("--iterations", type=int, metavar="K", help="iterations of every run")
    parser.add_argument("--threads", type=int, metavar="N", help="native threads (per task with --scheduler)")
    parser.add_argument("--batch-size", type=int, metavar="N", help="runs per Dask task")
    args = parser.parse_args(argv)
    out = os.fspath(args.output)
    suffix = os.path.splitext(out)[1].lower()
    prog = "python -m fourbar.sweep"
    if suffix not in (".csv", ".parquet"):
        print(f"{prog}: error: --output: `{out}` must end in .csv or .parquet", file=sys.stderr)
        return 2
    try:
        spec = _fourbar._sweep_spec(args.spec)
        if suffix == ".parquet":
            require("pyarrow", "Parquet output", "parquet")
        client = None
        if args.scheduler:
            distributed = require("dask.distributed", "--scheduler", "dask")
            client = distributed.Client(args.scheduler)
        try:
            df = sweep_spec(
                spec,
                origin=args.spec,
                iterations=args.iterations,
                client=client,
                batch_size=args.batch_size,
                threads=args.threads,
            )
        finally:
            if client is not None:
                client.close()
    except (ValueError, OSError, ImportError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    if suffix == ".parquet":
        df.to_parquet(out, index=False)
    else:
        df.to_csv(out, index=False)
    failed = int(df["error"].notna().sum())
    if failed:
        print(f"{failed} of {len(df)} runs failed (their reasons are in the `error` column of {out})", file=sys.stderr)
    return 0
