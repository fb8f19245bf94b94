"""Every topic and field the shipped Foxglove layout (examples/foxglove/fourbar.json) refers to
exists in a log `fourbar simulate` writes: plot paths name a topic of the log and a field its
messages carry (JSON keys, or protobuf fields of the schema stored in the file), and the 3D
panel's topics are in the log.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest

mcap_reader = pytest.importorskip("mcap.reader", reason="the Python `mcap` package is not installed")
mcap_protobuf = pytest.importorskip(
    "mcap_protobuf.decoder", reason="the Python `mcap-protobuf-support` package is not installed"
)

from test_mcap_log import _binary_or_skip  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "examples" / "foxglove" / "fourbar.json"


def _fields_by_topic(path: Path) -> dict[str, set[str]]:
    fields: dict[str, set[str]] = {}
    factory = mcap_protobuf.DecoderFactory()
    with path.open("rb") as f:
        for schema, channel, message in mcap_reader.make_reader(f).iter_messages():
            if channel.topic in fields:
                continue
            if channel.message_encoding == "json":
                fields[channel.topic] = set(json.loads(message.data))
            else:
                msg = factory.decoder_for(channel.message_encoding, schema)(message.data)
                fields[channel.topic] = {fd.name for fd in msg.DESCRIPTOR.fields}
    return fields


def _referenced(layout: dict[str, Any]) -> tuple[list[str], list[str]]:
    paths, topics = [], []
    for panel_id, cfg in layout["configById"].items():
        kind = panel_id.split("!")[0]
        if kind == "Plot":
            paths += [p["value"] for p in cfg["paths"]]
        elif kind == "3D":
            topics += list(cfg["topics"])
        else:
            raise AssertionError(f"panel {panel_id}: the test does not know this kind")
    return paths, topics


def test_layout_references_exist_in_a_log(tmp_path: Path) -> None:
    binary = _binary_or_skip()
    out = subprocess.run(
        [str(binary), "simulate", "--iterations", "2", "--log-dir", str(tmp_path), "-q"],
        capture_output=True, text=True, check=False,
    )
    assert out.returncode == 0, out.stderr
    (log,) = tmp_path.glob("*.mcap")
    fields = _fields_by_topic(log)
    layout = json.loads(LAYOUT.read_text())
    paths, topics = _referenced(layout)
    assert paths and topics
    for p in paths:
        # /topic.field, optionally followed by a math modifier (.@log10).
        m = re.fullmatch(r"(/[\w/]+)\.(\w+)(\.@\w+)?", p)
        assert m, f"plot path {p!r} is not /topic.field"
        topic, field = m.group(1), m.group(2)
        assert topic in fields, f"{p}: no topic {topic} in the log ({sorted(fields)})"
        assert field in fields[topic], f"{p}: {topic} has no field {field} ({sorted(fields[topic])})"
    for t in topics:
        assert t in fields, f"3D topic {t} not in the log"
    # Every panel in configById is placed in the mosaic, and nothing else is.
    placed: list[str] = []

    def walk(node: Any) -> None:
        if isinstance(node, str):
            placed.append(node)
        else:
            walk(node["first"])
            walk(node["second"])

    walk(layout["layout"])
    assert sorted(placed) == sorted(layout["configById"])
