"""Sweep throughput (a bench, not a test): 64 runs × 200 iterations of the thesis scenario
(a grid over the P-type gain and the controller's inertia error) with the native executor on
1 and on 2 threads, and on a dask.distributed LocalCluster of 2 worker processes (one thread
each) against the native executor on 2 threads. Prints the median wall time of each over
--repeats runs and the ratios the targets are stated in (benches/README.md):

    target/py-venv/bin/python benches/sweep.py [--repeats 3] [--runs 64] [--iterations 200]

Needs the package with its [dask] extra (scripts/test-python's venv has it).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from typing import Any, Callable, List

import numpy as np

import fourbar


def _median(f: Callable[[], Any], repeats: int) -> tuple[float, List[float], float]:
    """Median wall time, every wall time, and the median of this process's CPU time over the
    wall time (the cores it got: on a loaded machine less than the threads it ran)."""
    times = []
    cores = []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        f()
        wall = time.perf_counter() - t
        times.append(wall)
        cores.append((time.process_time() - c) / wall)
    return statistics.median(times), times, statistics.median(cores)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--runs", type=int, default=64)
    p.add_argument("--iterations", type=int, default=200)
    args = p.parse_args()
    side = int(round(args.runs**0.5))
    space = fourbar.Grid(
        {
            "ilc.kp": list(np.linspace(0.05, 0.3, side)),
            "controller.model_error.inertia_scale": list(np.linspace(0.7, 1.3, args.runs // side)),
        }
    )
    k = args.iterations
    print(f"load average before: {os.getloadavg()}")
    one, t1, c1 = _median(lambda: fourbar.sweep(space, iterations=k, threads=1), args.repeats)
    two, t2, c2 = _median(lambda: fourbar.sweep(space, iterations=k, threads=2), args.repeats)
    print(f"native, 1 thread : median {one:.2f} s  {[round(t, 2) for t in t1]}  cores used {c1:.2f}  CPU {one * c1:.2f} s")
    print(
        f"native, 2 threads: median {two:.2f} s  {[round(t, 2) for t in t2]}  cores used {c2:.2f}  CPU {two * c2:.2f} s  "
        f"speed-up {one / two:.2f}x (target >= 1.8x)"
    )
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0") as cluster:
        with Client(cluster) as client:
            # One warm-up sweep: the workers import fourbar on their first task.
            fourbar.sweep(fourbar.Grid({"ilc.kp": [0.1, 0.2]}), iterations=1, client=client)
            dask, td, _ = _median(lambda: fourbar.sweep(space, iterations=k, client=client), args.repeats)
    print(f"LocalCluster(2)  : median {dask:.2f} s  {[round(t, 2) for t in td]}  {dask / two:.2f}x the native 2-thread time (target <= 1.2x)")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
