"""The 3D scene of a `fourbar simulate` log, decoded with Foxglove's published protobuf schemas
(``foxglove-schemas-protobuf``), placed where ``fourbar inverse-dynamics`` puts the linkage.

For the hand-derived four-bar the desired ("ghost") linkage of each scene must have
B = d1 e(θ1) and C = B + d2 e(θ1 + θ2) = P + d3 e(θ3), P = (−l, 0), with θ1, θ2, θ3 the
inverse-dynamics rows of the same sample, to 1e-9 m. For the slider-crank file the scene has
a slider (a cube) whose travel follows the inverse-dynamics theta3 column.

The binary is looked up as in test_mcap_log.py; without one the tests are skipped.
"""

from __future__ import annotations

import csv
import io
import math
import subprocess
import tomllib
from pathlib import Path
from typing import Any

import pytest

mcap_reader = pytest.importorskip("mcap.reader", reason="the Python `mcap` package is not installed")
scene_pb2 = pytest.importorskip(
    "foxglove_schemas_protobuf.SceneUpdate_pb2",
    reason="the Python `foxglove-schemas-protobuf` package is not installed",
)
mcap_protobuf = pytest.importorskip(
    "mcap_protobuf.decoder", reason="the Python `mcap-protobuf-support` package is not installed"
)

from test_mcap_log import _binary_or_skip  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TOL_M = 1e-9


def _simulate(binary: Path, tmp: Path, *extra: str) -> Path:
    out = subprocess.run(
        [str(binary), "simulate", "--iterations", "2", "--log-dir", str(tmp), "-q", *extra],
        capture_output=True, text=True, check=False,
    )
    assert out.returncode == 0, out.stderr
    logs = sorted(tmp.glob("*.mcap"))
    assert len(logs) == 1, logs
    return logs[0]


def _inverse_dynamics(binary: Path, *extra: str) -> list[dict[str, float]]:
    out = subprocess.run(
        [str(binary), "inverse-dynamics", *extra], capture_output=True, text=True, check=True
    )
    return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(io.StringIO(out.stdout))]


def _read(path: Path) -> tuple[dict[int, Any], dict[int, Any], str]:
    """Scenes (published schema) and samples (schema stored in the file) by log time."""
    scenes: dict[int, Any] = {}
    samples: dict[int, Any] = {}
    config = ""
    factory = mcap_protobuf.DecoderFactory()
    with path.open("rb") as f:
        reader = mcap_reader.make_reader(f)
        for schema, channel, message in reader.iter_messages():
            if channel.topic == "/fourbar/scene":
                assert schema.name == "foxglove.SceneUpdate" and schema.encoding == "protobuf"
                update = scene_pb2.SceneUpdate()
                update.ParseFromString(message.data)
                scenes[message.log_time] = update
            elif channel.topic == "/fourbar/sample":
                decoder = factory.decoder_for(channel.message_encoding, schema)
                samples[message.log_time] = decoder(message.data)
    with path.open("rb") as f:
        for a in mcap_reader.make_reader(f).iter_attachments():
            if a.name == "config.toml":
                config = a.data.decode()
    return scenes, samples, config


def _entity(update: Any, name: str) -> Any:
    found = [e for e in update.entities if e.id == name]
    assert len(found) == 1, [e.id for e in update.entities]
    return found[0]


def _segments(entity: Any) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    pts = [(p.x, p.y) for p in entity.lines[0].points]
    return [(pts[i], pts[i + 1]) for i in range(0, len(pts), 2)]


def test_four_bar_scene_matches_inverse_dynamics(tmp_path: Path) -> None:
    binary = _binary_or_skip()
    path = _simulate(binary, tmp_path)
    scenes, samples, config = _read(path)
    robot = tomllib.loads(config)["robot"]
    d1, d2, d3, l = robot["d1_m"], robot["d2_m"], robot["d3_m"], robot["l_m"]
    rows = _inverse_dynamics(binary)
    # About 50 scenes per second of robot time over the two logged 3 s iterations.
    assert 250 <= len(scenes) <= 350, len(scenes)
    checked = 0
    for t, update in scenes.items():
        k = samples[t].sample
        row = rows[k]
        th1, th2, th3 = row["theta1"], row["theta2"], row["theta3"]
        assert samples[t].desired_rad == th1
        ground, crank, coupler, rocker = _segments(_entity(update, "desired"))
        b = (d1 * math.cos(th1), d1 * math.sin(th1))
        c = (b[0] + d2 * math.cos(th1 + th2), b[1] + d2 * math.sin(th1 + th2))
        c_rocker = (-l + d3 * math.cos(th3), d3 * math.sin(th3))
        for got, want in [
            (ground[0], (0.0, 0.0)), (ground[1], (-l, 0.0)), (crank[1], b), (coupler[0], b),
            (coupler[1], c), (rocker[0], (-l, 0.0)), (rocker[1], c_rocker), (rocker[1], c),
        ]:
            assert math.dist(got, want) <= TOL_M, (t, got, want)
        # The measured linkage closes too (the two tips at C coincide), and the torque arrow
        # sits at the crank tip.
        _, m_crank, m_coupler, m_rocker = _segments(_entity(update, "measured"))
        assert math.dist(m_coupler[1], m_rocker[1]) <= TOL_M
        arrow = _entity(update, "torque").arrows[0].pose.position
        assert math.dist((arrow.x, arrow.y), m_crank[1]) <= TOL_M
        checked += 1
    assert checked == len(scenes)


def test_slider_crank_scene_has_a_slider(tmp_path: Path) -> None:
    binary = _binary_or_skip()
    model = ROOT / "examples" / "slider_crank.urdf"
    if not model.is_file():
        pytest.skip(f"{model} is not in the repository")
    path = _simulate(binary, tmp_path, "--model", str(model))
    scenes, samples, _ = _read(path)
    rows = _inverse_dynamics(binary, "--model", str(model))
    assert scenes
    travel = []
    for t, update in scenes.items():
        desired = _entity(update, "desired")
        assert len(desired.cubes) == 1, "one slider"
        # The slider block sits where the rod ends (the rod's end point is on the block).
        block = desired.cubes[0].pose.position
        ends = [q for seg in _segments(desired) for q in seg]
        assert min(math.dist((block.x, block.y), q) for q in ends) <= TOL_M
        travel.append(((block.x, block.y), rows[samples[t].sample]["theta3"]))
    # The block moves along a line by as much as the slider coordinate changes.
    (p0, s0), (p1, s1) = min(travel, key=lambda x: x[1]), max(travel, key=lambda x: x[1])
    assert s1 - s0 > 1e-3
    assert abs(math.dist(p0, p1) - (s1 - s0)) <= 1e-6


def test_animate_writes_a_gif_of_the_last_logged_iteration(tmp_path: Path) -> None:
    binary = _binary_or_skip()
    animate = pytest.importorskip("fourbar.animate", reason="the fourbar Python package is not installed")
    image = pytest.importorskip("PIL.Image", reason="Pillow (matplotlib's) is not installed")
    path = _simulate(binary, tmp_path)
    out = tmp_path / "run.gif"
    frames = animate.animate(path, out, fps=10)
    # 10 frames per second of the 3 s cycle.
    assert 28 <= frames <= 32, frames
    with image.open(out) as im:
        assert im.n_frames == frames
    # A bad iteration is one error line and exit 2.
    assert animate.main([str(path), str(tmp_path / "x.gif"), "--iteration", "5"]) == 2
    assert not (tmp_path / "x.gif").exists()
