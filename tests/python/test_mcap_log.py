"""Run logs read by the Python ``mcap`` library (the reader users and Foxglove-side tools use).

Drives the ``fourbar`` binary's hidden ``__log-selftest`` subcommand, which logs a paced 1 kHz
load whose values follow simple formulas (``crates/fourbar/src/log/selftest.rs``), then:

* kills it with SIGKILL and checks that the file opens with ``mcap.reader.make_reader`` and holds
  every sample up to about one second before the kill, exactly;
* interrupts it with SIGINT and checks that the file is complete (summary, statistics);
* checks ``fourbar report`` on those files and on a damaged one (exit code 2, one line).

The binary is looked up in ``$FOURBAR_BIN``, then ``$CARGO_TARGET_DIR`` and ``target/`` (debug
and release); without one the tests are skipped with the reason shown.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any, Iterator, Optional

import pytest

mcap_reader = pytest.importorskip("mcap.reader", reason="the Python `mcap` package is not installed")
mcap_protobuf = pytest.importorskip(
    "mcap_protobuf.decoder", reason="the Python `mcap-protobuf-support` package is not installed"
)

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = "/fourbar/sample"
ITERATION = "/fourbar/iteration"


def _find_binary() -> Optional[Path]:
    env = os.environ.get("FOURBAR_BIN")
    if env:
        return Path(env) if Path(env).is_file() else None
    dirs = []
    if os.environ.get("CARGO_TARGET_DIR"):
        dirs.append(Path(os.environ["CARGO_TARGET_DIR"]))
    dirs.append(ROOT / "target")
    found = [d / p / "fourbar" for d in dirs for p in ("debug", "release")]
    found = [f for f in found if f.is_file()]
    if not found:
        return None
    # The most recently built one is the one that matches the sources.
    return max(found, key=lambda f: f.stat().st_mtime)


def _binary_or_skip() -> Path:
    binary = _find_binary()
    if binary is None and os.environ.get("FOURBAR_BIN"):
        pytest.skip(f"FOURBAR_BIN={os.environ['FOURBAR_BIN']} is not a file")
    if binary is None:
        pytest.skip(
            "fourbar binary not built (cargo build --bin fourbar), or set FOURBAR_BIN; "
            f"looked in $CARGO_TARGET_DIR and {ROOT / 'target'}"
        )
    probe = subprocess.run(
        [str(binary), "__log-selftest", "--help"], capture_output=True, text=True, check=False
    )
    if probe.returncode != 0:
        pytest.skip(f"{binary} has no __log-selftest subcommand (stale build?)")
    return binary


class Child:
    """A running ``fourbar __log-selftest``, started when its log file exists."""

    def __init__(self, binary: Path, path: Path) -> None:
        self.proc = subprocess.Popen(
            [str(binary), "__log-selftest", "--path", str(path), "--seconds", "30"],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        assert line.startswith("logging to "), f"unexpected first line {line!r}"
        self.started = time.monotonic()

    def signal(self, sig: int) -> float:
        """Sends `sig` and returns the seconds since logging started."""
        elapsed = time.monotonic() - self.started
        self.proc.send_signal(sig)
        return elapsed

    def wait(self) -> int:
        self.proc.communicate(timeout=30)
        return self.proc.returncode


def _messages(path: Path) -> Iterator[tuple[Any, Any, Any]]:
    with path.open("rb") as f:
        reader = mcap_reader.make_reader(f)
        yield from reader.iter_messages()


# Fields of the protobuf sample record, in field-number order (crates/fourbar/src/log/records.rs).
SAMPLE_FIELDS = [
    "t_s", "iteration", "sample", "desired_rad", "desired_vel_rad_s", "reference_rad",
    "measured_rad", "measured_vel_rad_s", "error_rad", "tau_link_nm", "tau_motor_nm",
    "correction", "acc_ff_rad_s2", "p_rad_s2", "i_rad_s2", "d_rad_s2", "u_rad_s2", "saturated",
]


def _decode(schema: Any, channel: Any, message: Any) -> dict[str, Any]:
    """A message as a dict: JSON parsed, protobuf decoded from the schema stored in the file."""
    if channel.message_encoding == "json":
        value: dict[str, Any] = json.loads(message.data)
        return value
    decoder = mcap_protobuf.DecoderFactory().decoder_for(channel.message_encoding, schema)
    assert decoder is not None, channel.topic
    msg = decoder(message.data)
    return {f.name: getattr(msg, f.name) for f in msg.DESCRIPTOR.fields}


def _samples(path: Path) -> list[dict[str, Any]]:
    return [_decode(s, c, m) for s, c, m in _messages(path) if c.topic == SAMPLE]


def _check_samples(samples: list[dict[str, Any]]) -> None:
    """Sample k must be the selftest's: t_s = k/1000, error_rad = k*1e-6, ... (recomputed here)."""
    for k, s in enumerate(samples):
        x = float(k)
        assert s["t_s"] == x / 1000.0, k
        assert s["sample"] == k % 1000
        assert s["iteration"] == k // 1000 + 1
        assert s["error_rad"] == x * 1e-6
        assert s["measured_rad"] == -x * 1e-3
        assert s["saturated"] == (k % 2 == 1)


def _check_schema_and_encoding(path: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for schema, channel, message in _messages(path):
        assert schema is not None
        if channel.topic == SAMPLE:
            assert channel.message_encoding == "protobuf" and schema.encoding == "protobuf"
            assert list(_decode(schema, channel, message)) == SAMPLE_FIELDS
        else:
            assert channel.message_encoding == "json"
            assert schema.encoding == "jsonschema"
            doc = json.loads(schema.data)
            value = json.loads(message.data)
            # Optional fields (absent when they have no value) are in properties, not required.
            assert set(doc["required"]) <= set(value) <= set(doc["properties"]), channel.topic
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def _stored_config(path: Path) -> tuple[dict[str, str], Optional[bytes]]:
    with path.open("rb") as f:
        reader = mcap_reader.make_reader(f)
        run = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    with path.open("rb") as f:
        reader = mcap_reader.make_reader(f)
        configs = [a.data for a in reader.iter_attachments() if a.name == "config.toml"]
    return run.get("fourbar.run", {}), (configs[0] if configs else None)


def test_sigkill_leaves_a_readable_file(tmp_path: Path) -> None:
    binary = _binary_or_skip()
    path = tmp_path / "killed.mcap"
    child = Child(binary, path)
    time.sleep(2.5)
    killed_at = child.signal(signal.SIGKILL)
    child.wait()

    samples = _samples(path)
    _check_samples(samples)
    last_t = samples[-1]["t_s"] if samples else 0.0
    # Flushes every 0.5 s; 1.2 s of slack for a loaded machine ("lose at most about a second").
    assert last_t >= killed_at - 1.2, (last_t, killed_at)
    iterations = [json.loads(m.data) for _, c, m in _messages(path) if c.topic == ITERATION]
    assert [i["iteration"] for i in iterations] == list(range(1, len(iterations) + 1))
    assert iterations, "iteration 1 ends at t = 1 s"

    counts = _check_schema_and_encoding(path)
    assert counts[SAMPLE] == len(samples)
    run, config = _stored_config(path)
    assert run["command"] == "__log-selftest"
    assert config is not None and b"[selftest]" in config
    assert run["config_toml"].encode() == config

    # The linear reader, as a tool streaming the file would use it, sees the same messages.
    with path.open("rb") as f:
        stream = mcap_reader.NonSeekingReader(f)
        n = sum(1 for _, c, _ in stream.iter_messages() if c.topic == SAMPLE)
    assert n == len(samples)

    report = subprocess.run(
        [str(binary), "report", str(path)], capture_output=True, text=True, check=False
    )
    assert report.returncode == 0, report.stderr
    assert "NOT finished" in report.stdout
    assert f"/fourbar/sample {len(samples)}" in report.stdout


def test_sigint_finishes_the_file(tmp_path: Path) -> None:
    binary = _binary_or_skip()
    path = tmp_path / "interrupted.mcap"
    child = Child(binary, path)
    time.sleep(1.2)
    child.signal(signal.SIGINT)
    assert child.wait() == 0

    with path.open("rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, "a clean finish writes the summary section"
        assert summary.statistics is not None
        total = summary.statistics.message_count
        names = {m.name for m in reader.iter_metadata()}
    assert names == {"fourbar.run", "fourbar.summary"}
    counts = _check_schema_and_encoding(path)
    assert sum(counts.values()) == total
    samples = _samples(path)
    _check_samples(samples)
    assert len(samples) >= 500

    report = subprocess.run(
        [str(binary), "report", str(path)], capture_output=True, text=True, check=False
    )
    assert report.returncode == 0, report.stderr
    assert "finished cleanly" in report.stdout
    assert "0 dropped" in report.stdout


def test_report_on_a_damaged_file_is_one_error_line(tmp_path: Path) -> None:
    binary = _binary_or_skip()
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\xff" * 100)
    report = subprocess.run(
        [str(binary), "report", str(bad)], capture_output=True, text=True, check=False
    )
    assert report.returncode == 2
    lines = report.stderr.strip().splitlines()
    assert len(lines) == 1, report.stderr
    assert lines[0].startswith("error: ") and str(bad) in lines[0]
