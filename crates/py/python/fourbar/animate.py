"""Animates one logged iteration of a run log as a GIF: the linkage as measured (solid) and as
desired (grey ghost), with the tracking error below and a cursor at the frame's time.

    python -m fourbar.animate LOG.mcap OUT.gif [--iteration N] [--fps 25]

The linkage comes from the log's 3D scene (``/fourbar/scene``, ``foxglove.SceneUpdate``: the
positions the logger computed from the mechanism's kinematics, so imported mechanisms animate
too); the error from :func:`fourbar.read_log`. Needs ``matplotlib``, ``mcap`` and
``foxglove-schemas-protobuf`` (``pip install 'fourbar[animate]'``); Pillow (a matplotlib
dependency) writes the GIF.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Optional, Sequence


from ._api import read_log

Segments = list[tuple[tuple[float, float], tuple[float, float]]]


def _segments(entity: Any) -> Segments:
    pts = [(p.x, p.y) for p in entity.lines[0].points] if entity.lines else []
    return [(pts[i], pts[i + 1]) for i in range(0, len(pts) - 1, 2)]


def read_scenes(path: Path) -> list[tuple[float, Segments, Segments]]:
    """(seconds since the run's start, measured segments, desired segments) per scene."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        run = {m.name: m.metadata for m in reader.iter_metadata()}.get("fourbar.run", {})
    origin = int(run.get("log_time_origin_ns", "0"))
    out = []
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=["/fourbar/scene"]):
            update = SceneUpdate()
            update.ParseFromString(message.data)
            by_id = {e.id: e for e in update.entities}
            if "measured" not in by_id:
                continue
            desired = _segments(by_id["desired"]) if "desired" in by_id else []
            out.append(((message.log_time - origin) * 1e-9, _segments(by_id["measured"]), desired))
    return out


def animate(log: Path, out: Path, iteration: Optional[int] = None, fps: int = 25) -> int:
    """Writes the GIF; returns the number of frames. ``iteration`` defaults to the last logged."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    result = read_log(log)
    its = result.series_iteration
    if result.series is None or its is None or len(its) == 0:
        raise ValueError(f"{log}: the log has no per-sample records to animate")
    it = int(its[-1]) if iteration is None else iteration
    if it not in set(int(i) for i in its):
        raise ValueError(f"{log}: iteration {it} is not logged (logged: {', '.join(str(int(i)) for i in its)})")
    row = result.row(it)
    t_run = result.signal("t_run_s")[row]
    err = result.signal("error_rad")[row]
    t0, t1 = float(t_run[0]), float(t_run[-1])
    scenes = [s for s in read_scenes(log) if t0 - 1e-9 <= s[0] <= t1 + 1e-9]
    if not scenes:
        raise ValueError(f"{log}: no 3D scene in iteration {it} (a log of format 1 has none)")
    # One frame every 1/fps s of robot time.
    step = max(1, round((len(scenes) / max(t1 - t0, 1e-9)) / fps))
    scenes = scenes[::step]
    xs = [c for _, m, d in scenes for seg in m + d for p in seg for c in (p[0],)]
    ys = [c for _, m, d in scenes for seg in m + d for p in seg for c in (p[1],)]
    pad = 0.1 * max(max(xs) - min(xs), max(ys) - min(ys), 1e-3)

    fig, (ax, ax_e) = plt.subplots(2, 1, figsize=(5, 6), gridspec_kw={"height_ratios": [3, 1]})
    ax.set_aspect("equal")
    ax.set_xlim(min(xs) - pad, max(xs) + pad)
    ax.set_ylim(min(ys) - pad, max(ys) + pad)
    ax.set_title(f"iteration {it}: measured (blue), desired (grey)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ghost = [ax.plot([], [], color="0.6", lw=4, alpha=0.5)[0] for _ in scenes[0][2]]
    links = [ax.plot([], [], "o-", color="tab:blue", lw=2.5)[0] for _ in scenes[0][1]]
    if ghost:
        ghost[0].set_label("desired")
    if links:
        links[0].set_label("measured")
    ax.legend(loc="upper right", fontsize="small")
    ax_e.plot(t_run - t0, err, color="tab:red", lw=1)
    ax_e.set_xlabel("t in the cycle (s)")
    ax_e.set_ylabel("error (rad)")
    cursor = ax_e.axvline(0.0, color="k", lw=0.8)
    fig.tight_layout()

    def draw(k: int) -> list[Any]:
        t, measured, desired = scenes[k]
        for line, seg in zip(links, measured):
            line.set_data([seg[0][0], seg[1][0]], [seg[0][1], seg[1][1]])
        for line, seg in zip(ghost, desired):
            line.set_data([seg[0][0], seg[1][0]], [seg[0][1], seg[1][1]])
        cursor.set_xdata([t - t0, t - t0])
        return [*links, *ghost, cursor]

    anim = FuncAnimation(fig, draw, frames=len(scenes), blit=False)
    anim.save(str(out), writer=PillowWriter(fps=fps))
    plt.close(fig)
    return len(scenes)


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m fourbar.animate", description=__doc__.splitlines()[0])
    p.add_argument("log", type=Path)
    p.add_argument("out", type=Path, help="GIF to write")
    p.add_argument("--iteration", type=int, help="logged iteration (default: the last)")
    p.add_argument("--fps", type=int, default=25)
    a = p.parse_args(argv)
    if a.fps < 1:
        p.error("--fps must be at least 1")
    try:
        n = animate(a.log, a.out, a.iteration, a.fps)
    except (ValueError, FileNotFoundError, ImportError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {a.out} ({n} frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
