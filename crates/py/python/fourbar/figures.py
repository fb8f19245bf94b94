"""Writes the thesis's chapter-5 figures as PNG files: ``python -m fourbar.figures OUTDIR``.

The runs are ``fourbar reproduce``'s cases, taken from the same Rust definition
(:data:`THESIS_CASES`): Table 2.1 robot, the 3-s cycle, PID computed torque with Tr = 0.25 s,
the controller's model perturbed by +0.001 kg·m² on link 1 (except Fig 5.5), 200 iterations,
1-ms control period, and the choices the thesis leaves open as ``reproduce`` states them — the
controller evaluated continuously with an eighth-order Runge–Kutta integrator, the correction
added to the position reference only, the PD law's ė as the backward difference divided by
Ts, no Q filter, no watchdog. Each figure's title names the reading it shows. Needs matplotlib
(``pip install './crates/py[plot]'``).
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Dict, List, Optional

from . import _api
from . import _fourbar
from ._extras import MissingExtra, require
from ._fourbar import SimulationError
from ._result import SimResult

__all__ = ["THESIS_CASES", "main", "write_figures"]


#: ``fourbar reproduce``'s name of each case → the short key the figures use.
_KEYS = {
    "CT alone, exact model": "ct_exact",
    "CT alone, perturbed model": "ct_perturbed",
    "P-type kp = 0.5": "p_kp0.5",
    "P-type kp = 0.05": "p_kp0.05",
    "PD-type kp = kd = 0.2": "pd_kp0.2_kd0.2",
}

#: The runs behind the figures, ``fourbar reproduce``'s cases: key → the whole effective
#: configuration (nested dicts, as :func:`fourbar.config` returns it).
THESIS_CASES: Dict[str, Dict[str, Any]] = {
    _KEYS[name]: sections for name, _thesis, sections in _fourbar._thesis_cases()
}

#: The reading of the choices the thesis leaves open, for the figures' titles.
READING = "reproduce's reading: continuous CT, RK8, position injection, ė backward difference / Ts"


def _run(sections: Dict[str, Any], iterations: int) -> Optional[SimResult]:
    its = 1 if sections["ilc"]["law"] == "none" else iterations
    try:
        return _api.simulate(sections, iterations=its, keep_series=True)
    except SimulationError as e:
        print(f"warning: {e}", file=sys.stderr)
        return None


def write_figures(outdir: Path, iterations: int = 200, jobs: int = 2) -> List[Path]:
    """Runs the thesis cases (in parallel threads: the runs release the GIL) and writes every
    figure into ``outdir``; returns the files written."""
    require("matplotlib", "fourbar.figures", "plot").use("Agg")
    import matplotlib.pyplot as plt

    from . import plot

    outdir.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {k: pool.submit(_run, v, iterations) for k, v in THESIS_CASES.items()}
        runs = {k: f.result() for k, f in futures.items()}

    written: List[Path] = []

    def save(fig: Any, name: str) -> None:
        engine = fig.get_layout_engine()
        if engine is not None:
            # Room below the axes for the caption (constrained layout would fill it).
            engine.set(rect=(0.0, 0.04, 1.0, 0.96))
        fig.text(0.99, 0.005, READING, ha="right", va="bottom", fontsize=7, color="0.4")
        path = outdir / f"{name}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)

    save(plot.trajectory(cycles=2), "fig5_3_trajectory")
    save(plot.required_torque(), "fig5_4_required_torque")
    titles = {
        "ct_exact": ("fig5_5_error_ct", "Computed torque, exact model"),
        "ct_perturbed": ("fig5_6_error_ct_perturbed", "Computed torque, model +0.001 kg·m² on link 1"),
    }
    for key, (name, title) in titles.items():
        r = runs[key]
        if r is not None:
            fig = plot.cycle_error(r, 1)
            fig.axes[0].set_title(f"{title}: position error of one cycle")
            save(fig, name)
    for key, name, kp in (("p_kp0.5", "fig5_7_error_p_kp0.5", 0.5), ("p_kp0.05", "fig5_8_error_p_kp0.05", 0.05)):
        r = runs[key]
        if r is not None:
            fig = plot.run_error(r)
            fig.axes[0].set_title(f"P-type ILC, kp = {kp}: position error over {r.completed_iterations} cycles")
            save(fig, name)
    p, pd = runs["p_kp0.05"], runs["pd_kp0.2_kd0.2"]
    if p is not None:
        save(plot.rms_per_iteration(p, title="P-type ILC, kp = 0.05: RMS error per iteration"), "fig5_9_rms_p")
        save(plot.max_per_iteration(p, title="P-type ILC, kp = 0.05: max |error| per iteration"), "fig5_10_max_p")
        save(plot.first_vs_last(p, title="P-type ILC, kp = 0.05: first and last cycle"), "fig5_11_first_last_p")
    if pd is not None:
        save(plot.rms_per_iteration(pd, title="PD-type ILC, kp = kd = 0.2: RMS error per iteration"), "fig5_12_rms_pd")
        save(plot.first_vs_last(pd, title="PD-type ILC, kp = kd = 0.2: first and last cycle"), "fig5_13_first_last_pd")
    compare = {
        label: r
        for label, r in (("P, kp = 0.05", p), ("PD, kp = kd = 0.2", pd), ("P, kp = 0.5", runs["p_kp0.5"]))
        if r is not None
    }
    if compare:
        save(plot.rms_per_iteration(compare, title="RMS error: P-type vs PD-type ILC"), "fig5_14_rms_compare")
    return written


def main(argv: Optional[List[str]] = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(prog="python -m fourbar.figures", description=__doc__.splitlines()[0])
    parser.add_argument("outdir", type=Path, help="directory for the PNG files (created)")
    parser.add_argument("--iterations", type=int, default=200, help="ILC iterations (thesis: 200)")
    parser.add_argument("--jobs", type=int, default=2, help="runs in parallel (threads)")
    args = parser.parse_args(argv)
    try:
        written = write_figures(args.outdir, args.iterations, args.jobs)
    except MissingExtra as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
