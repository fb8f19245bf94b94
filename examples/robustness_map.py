"""The robustness map of docs/sweeps.md and the README: P-type learning gain × the
controller's inertia error, 20 × 20 runs of 30 iterations, coloured by last/first RMS, with
the convergence boundary ``fourbar analyze`` predicts drawn over it.

    python examples/robustness_map.py [OUT.png] [--scheduler tcp://HOST:8786]
"""

import argparse
import time

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

import fourbar  # noqa: E402
import fourbar.plot  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out", nargs="?", default="docs/robustness-map.png")
    parser.add_argument("--scheduler")
    args = parser.parse_args()
    x, y = "ilc.kp", "controller.model_error.inertia_scale"
    space = fourbar.Grid({x: np.geomspace(0.02, 4.0, 20), y: np.linspace(0.3, 2.0, 20)})
    client = None
    if args.scheduler:
        from dask.distributed import Client

        client = Client(args.scheduler)
    t = time.perf_counter()
    df = fourbar.sweep(space, iterations=30, client=client)
    print(f"{len(df)} runs in {time.perf_counter() - t:.1f} s, {int(df['error'].notna().sum())} failed")
    t = time.perf_counter()
    fig = fourbar.plot.robustness_map(df, x, y)
    print(f"boundary (400 analyses) in {time.perf_counter() - t:.1f} s")
    fig.axes[0].set_title("P-type ILC: last/first RMS after 30 iterations")
    fig.savefig(args.out, dpi=110, bbox_inches="tight")
    print(args.out)


if __name__ == "__main__":
    main()
