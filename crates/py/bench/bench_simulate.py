"""Binding overhead: the thesis scenario run from Python vs the same run inside Rust, and
vectorised inverse dynamics over 10⁶ states.

    python crates/py/bench/bench_simulate.py [--iterations 200] [--repeats 5]

One `fourbar.simulate` call: 200 ILC cycles of 3000 samples (the thesis scenario, default
configuration), configuration parsed and validated, GIL released, metrics handed to numpy.
The Rust reference (`_bench_simulate_rust`) times `fourbar::runner::run` on the same
configuration entirely inside Rust. Reported: the median of each and their ratio (target
≤ 1.2), then the ns per state of `Robot.inverse_dynamics` on 10⁶ random states.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import fourbar
from fourbar import _fourbar


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--keep-series", action="store_true")
    args = ap.parse_args()
    simulation = {"iterations": args.iterations}
    sections = {"simulation": simulation}

    # Interleave the two measurements so that load from other processes hits both alike.
    py_times, rust_times = [], []
    fourbar.simulate(simulation=simulation, keep_series=args.keep_series)  # warm-up
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        fourbar.simulate(simulation=simulation, keep_series=args.keep_series)
        py_times.append(time.perf_counter() - t0)
        rust_times += _fourbar._bench_simulate_rust(None, sections, args.keep_series, 1)
    py_med, rust_med = statistics.median(py_times), statistics.median(rust_times)
    print(
        f"simulate, thesis scenario, {args.iterations} iterations"
        f"{' (series kept)' if args.keep_series else ''}: "
        f"Python {py_med * 1e3:.1f} ms, Rust {rust_med * 1e3:.1f} ms "
        f"(medians of {args.repeats}), ratio {py_med / rust_med:.3f}"
    )

    robot = fourbar.Robot()
    rng = np.random.default_rng(1)
    n = 1_000_000
    theta = rng.uniform(-np.pi, np.pi, n)
    speed = rng.uniform(-15, 15, n)
    acc = rng.uniform(-100, 100, n)
    robot.inverse_dynamics(theta[:1000], speed[:1000], acc[:1000])
    best, best_rust = float("inf"), float("inf")
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        robot.inverse_dynamics(theta, speed, acc)
        best = min(best, time.perf_counter() - t0)
        best_rust = min(best_rust, _fourbar._bench_inverse_dynamics_rust(theta, speed, acc))
    print(
        f"inverse_dynamics over {n} states: {best * 1e9 / n:.1f} ns per state from Python, "
        f"{best_rust * 1e9 / n:.1f} ns in a plain Rust loop (best of {args.repeats}), "
        f"ratio {best / best_rust:.3f}"
    )


if __name__ == "__main__":
    main()
