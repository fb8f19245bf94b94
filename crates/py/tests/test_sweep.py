"""fourbar.sweep: the frame of the native executor, the same frame from a real Dask
LocalCluster (2 worker processes), a worker killed mid-sweep, failed and diverging runs as rows,
and ``python -m fourbar.sweep``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pandas as pd
import pytest

import fourbar
from fourbar._extras import MissingExtra

distributed = pytest.importorskip("dask.distributed")

# 32 runs of 5 iterations: a grid over three fields.
SPACE = fourbar.Grid(
    {
        "ilc.kp": [0.05, 0.1, 0.2, 0.4],
        "controller.model_error.inertia_scale": [0.7, 1.0, 1.3, 1.6],
        "simulation.plant.seed": [1, 2],
    }
)
ITERATIONS = 5


def _cluster() -> Any:
    return distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0"
    )


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    with _cluster() as cluster, distributed.Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def local() -> pd.DataFrame:
    return fourbar.sweep(SPACE, iterations=ITERATIONS)


def test_local_frame(local: pd.DataFrame) -> None:
    assert len(local) == 32
    assert list(local.columns[:4]) == [
        "run",
        "ilc.kp",
        "controller.model_error.inertia_scale",
        "simulation.plant.seed",
    ]
    assert list(local["run"]) == list(range(32))
    # Row-major: the last field varies fastest.
    assert list(local["simulation.plant.seed"][:4]) == [1, 2, 1, 2]
    assert list(local["controller.model_error.inertia_scale"][:4]) == [0.7, 0.7, 1.0, 1.0]
    assert list(local["ilc.kp"][::8]) == [0.05, 0.1, 0.2, 0.4]
    assert (local["completed_iterations"] == ITERATIONS).all()
    assert local["error"].isna().all()
    np.testing.assert_array_equal(local["last_over_first"], local["last_rms_rad"] / local["first_rms_rad"])
    # A row is the run `fourbar.simulate` gives for the same configuration.
    row = local.iloc[13]
    r = fourbar.simulate(
        ilc={"kp": float(row["ilc.kp"])},
        controller={"model_error": {"inertia_scale": float(row["controller.model_error.inertia_scale"])}},
        seed=int(row["simulation.plant.seed"]),
        iterations=ITERATIONS,
    )
    assert row["first_rms_rad"] == r.rms_rad[0]
    assert row["last_rms_rad"] == r.rms_rad[-1]
    assert row["max_abs_rad"] == r.max_abs_rad.max()


def test_one_thread_gives_the_same_frame(local: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(fourbar.sweep(SPACE, iterations=ITERATIONS, threads=1), local, check_exact=True)


def test_local_cluster_gives_the_same_frame_bit_for_bit(client: Any, local: pd.DataFrame) -> None:
    for batch_size in (None, 3):
        df = fourbar.sweep(SPACE, iterations=ITERATIONS, client=client, batch_size=batch_size)
        pd.testing.assert_frame_equal(df, local, check_exact=True)


def test_monte_carlo_on_the_cluster_equals_local(client: Any) -> None:
    space = fourbar.MonteCarlo(
        {
            "ilc.kp": {"dist": "log_uniform", "low": 0.02, "high": 0.5},
            "simulation.plant.viscous_nms_per_rad": {"dist": "normal", "mean": 0.002, "std": 0.0005},
            "ilc.law": {"dist": "choice", "values": ["p", "pd"]},
        },
        n=12,
        seed=7,
    )
    here = fourbar.sweep(space, iterations=3, keep=("rms_rad",))
    there = fourbar.sweep(space, iterations=3, keep=("rms_rad",), client=client, batch_size=5)
    pd.testing.assert_frame_equal(
        here.drop(columns="rms_rad"), there.drop(columns="rms_rad"), check_exact=True
    )
    for a, b in zip(here["rms_rad"], there["rms_rad"]):
        np.testing.assert_array_equal(a, b)
        assert len(a) == 3
    assert set(here["ilc.law"]) == {"p", "pd"}


def test_a_worker_killed_mid_sweep(tmp_path: Path, local: pd.DataFrame) -> None:
    marker = tmp_path / "killed"
    attempts = tmp_path / "attempts"

    def plugin() -> Any:
        # Defined here so that it is pickled by value to the workers.
        plugin_base: Any = distributed.WorkerPlugin

        class KillOnce(plugin_base):  # type: ignore[misc]
            def setup(self, worker: Any) -> None:
                import fourbar._sweep as m

                run = m._run_batch
                if getattr(run, "kill_once", False):
                    return

                def first_attempt_dies(*args: Any) -> Any:
                    with open(attempts, "a") as f:
                        f.write(f"{args[1][0]}\n")
                    try:
                        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                    except FileExistsError:
                        return run(*args)
                    os.close(fd)
                    os._exit(1)

                first_attempt_dies.kill_once = True  # type: ignore[attr-defined]
                setattr(m, "_run_batch", first_attempt_dies)

        return KillOnce()

    with _cluster() as cluster, distributed.Client(cluster) as c:
        c.register_plugin(plugin())
        df = fourbar.sweep(SPACE, iterations=ITERATIONS, client=c, batch_size=4)
    assert marker.exists(), "no worker was killed"
    started = attempts.read_text().split()
    # 8 batches, one of them started twice (on the worker that died, then again).
    assert len(started) == 9 and len(set(started)) == 8, started
    pd.testing.assert_frame_equal(df, local, check_exact=True)


def test_a_diverging_run_is_a_row_with_its_reason() -> None:
    base = {"ilc": {"watchdog": {"enabled": False}}}
    df = fourbar.sweep({"ilc.kp": [0.2, 50.0]}, base=base, iterations=10)
    ok, bad = df.iloc[0], df.iloc[1]
    assert pd.isna(ok["error"]) and not ok["diverged"]
    assert bad["diverged"]
    assert "simulation failed at iteration" in bad["error"]
    assert bad["completed_iterations"] < 10
    # With the watchdog on, the learner is stopped instead: a completed run that diverged.
    df = fourbar.sweep({"ilc.kp": [50.0]}, iterations=10)
    row = df.iloc[0]
    assert pd.isna(row["error"]) and row["diverged"]
    assert row["watchdog_events"] >= 1 and row["final_state"] in ("frozen", "rolled_back")


def test_a_bad_field_is_refused_before_any_run(client: Any) -> None:
    with pytest.raises(fourbar.ConfigError, match=r"field `ilc\.kpp`: unknown field `kpp`"):
        fourbar.sweep({"ilc.kpp": [0.1]})
    with pytest.raises(fourbar.ConfigError, match=r"`ilc\.law`.*magic"):
        fourbar.sweep({"ilc.law": ["p", "magic"]}, client=client)
    with pytest.raises(fourbar.ConfigError, match=r"monte_carlo\.fields\.ilc\.kp"):
        fourbar.sweep(fourbar.MonteCarlo({"ilc.kp": {"dist": "uniform", "low": 1.0, "high": 0.5}}, n=3))
    with pytest.raises(ValueError, match="keep: unknown column 'series'"):
        fourbar.sweep({"ilc.kp": [0.1]}, keep=("series",))


def test_client_without_dask_is_a_one_line_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(MissingExtra) as e:
        fourbar.sweep({"ilc.kp": [0.1]}, client=object())
    assert "pip install './crates/py[dask]'" in str(e.value)
    assert "\n" not in str(e.value)


SPEC = """
[base.simulation]
iterations = 3
[grid]
"ilc.kp" = [0.1, 0.2]
"ilc.law" = ["p", "pd"]
"""


def _module(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "fourbar.sweep", *args], capture_output=True, text=True, timeout=120
    )


def test_python_m_fourbar_sweep(tmp_path: Path, client: Any) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    expected = fourbar.sweep({"ilc.kp": [0.1, 0.2], "ilc.law": ["p", "pd"]}, iterations=3)
    out = _module(str(spec), "--output", str(tmp_path / "rows.parquet"))
    assert out.returncode == 0, out.stderr
    got = pd.read_parquet(tmp_path / "rows.parquet")
    assert list(got.columns) == list(expected.columns)
    np.testing.assert_array_equal(got["last_rms_rad"], expected["last_rms_rad"])
    assert list(got["ilc.law"]) == ["p", "pd", "p", "pd"]
    scheduler = client.scheduler.address
    out = _module(str(spec), "--scheduler", scheduler, "--output", str(tmp_path / "rows.csv"))
    assert out.returncode == 0, out.stderr
    got = pd.read_csv(tmp_path / "rows.csv")
    np.testing.assert_array_equal(got["last_rms_rad"], expected["last_rms_rad"])


def test_python_m_fourbar_sweep_refuses_bad_input(tmp_path: Path) -> None:
    spec = tmp_path / "bad.toml"
    spec.write_text('[grid]\n"ilc.kpp" = [0.1]\n')
    for args in ([str(spec), "--output", str(tmp_path / "x.csv")], [str(spec), "--output", "x.txt"]):
        out = _module(*args)
        assert out.returncode == 2, out.stderr
        lines = [line for line in out.stderr.splitlines() if line.strip()]
        assert len(lines) == 1, out.stderr
        assert "Traceback" not in out.stderr
    assert "`ilc.kpp`" in _module(str(spec), "--output", str(tmp_path / "x.csv")).stderr
    assert not (tmp_path / "x.csv").exists()


def test_importing_the_command_module_keeps_sweep_callable() -> None:
    import importlib

    importlib.import_module("fourbar.sweep")
    df = fourbar.sweep({"ilc.kp": [0.1]}, iterations=2)
    assert list(df["run"]) == [0] and list(df["completed_iterations"]) == [2]


def test_robustness_map_draws_the_frame_and_the_predicted_boundary() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import fourbar.plot

    x, y = "ilc.kp", "controller.model_error.inertia_scale"
    df = fourbar.sweep({x: [0.05, 0.2, 3.0], y: [0.5, 1.0, 1.5]}, iterations=4)
    fig = fourbar.plot.robustness_map(df, x, y)
    ax = fig.axes[0]
    mesh = ax.collections[0]
    cells = np.asarray(mesh.get_array()).reshape(3, 3)  # rows: y, columns: x
    for _, row in df.iterrows():
        i = [0.5, 1.0, 1.5].index(row[y])
        j = [0.05, 0.2, 3.0].index(row[x])
        assert cells[i, j] == pytest.approx(row["last_over_first"], rel=1e-12)
    # kp = 3 diverges: the predicted radius is above 1 there and below 1 at kp = 0.05, so the
    # contour of 1 is drawn; the diverged runs are marked.
    radius = fourbar.plot.predicted_radius(x, [0.05, 3.0], y, [1.0])
    assert radius[0, 0] < 1.0 < radius[0, 1]
    assert df.loc[df[x] == 3.0, "diverged"].all() and not df.loc[df[x] == 0.05, "diverged"].any()
    assert ax.get_legend() is not None
    assert any(t.get_text() == "predicted ρ = 1" for t in ax.texts)
    with pytest.raises(ValueError, match="no column 'ilc.kd'"):
        fourbar.plot.robustness_map(df, "ilc.kd", y)
    plt.close("all")
