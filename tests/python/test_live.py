"""The live view of ``fourbar run --foxglove``: a Foxglove WebSocket client (Python
``websockets``) against the real binary. The client offers the subprotocols Foxglove and
Lichtblick offer, ``foxglove.websocket.v1`` and ``foxglove.sdk.v1`` (the same protocol under the
name the ``foxglove`` crate's server negotiates; it accepts no other).

- A client connects to ``fourbar run --drive sim --foxglove 127.0.0.1:PORT``, receives
  ``serverInfo`` and ``advertise`` (the log's topics, encodings and schemas), subscribes to every
  channel and gets messages that decode with the advertised schemas (protobuf through
  ``mcap-protobuf-support``, the scene also through ``foxglove-schemas-protobuf``, JSON) and
  equal the messages of the same log time in the run's log.
- A client that connects, subscribes and then never reads does not disturb the loop: the
  log loses nothing, the loop's wake-latency p99 stays within the noise of runs without a
  client, and the server dropped messages for that client rather than waiting for it.

The binary is looked up as in test_mcap_log.py; without one the tests are skipped.
"""

from __future__ import annotations

import asyncio
import base64
import json
import re
import socket
import statistics
import struct
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

websockets = pytest.importorskip("websockets", reason="the Python `websockets` package is not installed")
mcap_reader = pytest.importorskip("mcap.reader", reason="the Python `mcap` package is not installed")
mcap_records = pytest.importorskip("mcap.records")
scene_pb2 = pytest.importorskip(
    "foxglove_schemas_protobuf.SceneUpdate_pb2",
    reason="the Python `foxglove-schemas-protobuf` package is not installed",
)
mcap_protobuf = pytest.importorskip(
    "mcap_protobuf.decoder", reason="the Python `mcap-protobuf-support` package is not installed"
)

from test_mcap_log import _binary_or_skip  # noqa: E402

# What the viewers offer, and what the server picks.
OFFERED = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
SUBPROTOCOL = "foxglove.sdk.v1"
TOPICS = {"/fourbar/sample", "/fourbar/scene", "/fourbar/tf", "/fourbar/iteration", "/fourbar/timing",
          "/fourbar/jitter", "/fourbar/log_status", "/fourbar/limits"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Run:
    """``fourbar run --drive sim`` with its log and, if asked, the live server; started when
    the server listens (its address printed on stderr)."""

    def __init__(self, binary: Path, log: Path, *, live: bool, iterations: int = 1) -> None:
        self.port = _free_port() if live else None
        args = [str(binary), "run", "--drive", "sim", "--iterations", str(iterations), "--log", str(log)]
        if live:
            args += ["--foxglove", f"127.0.0.1:{self.port}"]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.stderr_head: list[str] = []
        if live:
            assert self.proc.stderr is not None
            for line in self.proc.stderr:
                self.stderr_head.append(line)
                if line.startswith("live: Foxglove WebSocket on ws://"):
                    break
            else:
                raise AssertionError(f"no live server announced: {''.join(self.stderr_head)}")
            assert f"ws://127.0.0.1:{self.port} " in self.stderr_head[-1], self.stderr_head

    def wait(self) -> tuple[str, str]:
        out, err = self.proc.communicate(timeout=60)
        err = "".join(self.stderr_head) + err
        assert self.proc.returncode == 0, err
        return out, err


def _p99_us(stdout: str) -> float:
    m = re.search(r"p99 ([0-9.]+) µs", stdout)
    assert m, stdout
    return float(m.group(1))


def _live_published(stderr: str) -> int:
    m = re.search(r"live: (\d+) messages to subscribed clients", stderr)
    assert m, stderr
    return int(m.group(1))


def _log_dropped(stderr: str) -> int:
    m = re.search(r"log: .* \((\d+) messages, (\d+) dropped\)", stderr)
    assert m, stderr
    return int(m.group(2))


def _log_messages(path: Path) -> tuple[dict[str, Any], dict[tuple[str, int], list[bytes]]]:
    """Schemas by topic and message payloads by (topic, log time) of a finished log."""
    schemas: dict[str, Any] = {}
    messages: dict[tuple[str, int], list[bytes]] = {}
    with path.open("rb") as f:
        for schema, channel, message in mcap_reader.make_reader(f).iter_messages():
            schemas[channel.topic] = (channel.message_encoding, schema)
            messages.setdefault((channel.topic, message.log_time), []).append(message.data)
    return schemas, messages


async def _client(port: int, seconds: float) -> tuple[dict, list[dict], list[tuple[int, int, bytes]]]:
    """Connects, subscribes to every advertised channel, collects binary messages."""
    server_info: dict = {}
    channels: list[dict] = []
    data: list[tuple[int, int, bytes]] = []
    async with websockets.connect(
        f"ws://127.0.0.1:{port}", subprotocols=OFFERED, max_size=None, open_timeout=10
    ) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        # serverInfo first, then advertise (possibly in batches) before any data.
        while {c["topic"] for c in channels} != TOPICS:
            msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
            if msg["op"] == "serverInfo":
                server_info = msg
            elif msg["op"] == "advertise":
                assert server_info, "advertise before serverInfo"
                channels += msg["channels"]
        subs = [{"id": i + 1, "channelId": c["id"]} for i, c in enumerate(channels)]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                msg = await asyncio.wait_for(ws.recv(), max(0.01, end - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(msg, bytes) and msg[0] == 0x01:
                sub_id, log_time = struct.unpack_from("<IQ", msg, 1)
                data.append((sub_id, log_time, msg[13:]))
    by_sub = {s["id"]: s["channelId"] for s in subs}
    return server_info, channels, [(by_sub[s], t, p) for s, t, p in data]


def test_live_client_gets_the_logs_messages(tmp_path: Path) -> None:
    binary = _binary_or_skip()
    log = tmp_path / "live.mcap"
    run = Run(binary, log, live=True, iterations=2)
    server_info, channels, data = asyncio.run(_client(run.port, 3.0))
    _, err = run.wait()
    assert server_info["name"] == "fourbar run", server_info

    schemas, logged = _log_messages(log)
    by_id = {c["id"]: c for c in channels}
    # Every channel is advertised as the log stores it.
    for c in channels:
        encoding, schema = schemas[c["topic"]]
        assert c["encoding"] == encoding, c
        assert c["schemaName"] == schema.name and c["schemaEncoding"] == schema.encoding, c
        advertised = base64.b64decode(c["schema"]) if encoding == "protobuf" else c["schema"].encode()
        assert advertised == schema.data, c["topic"]

    factory = mcap_protobuf.DecoderFactory()
    decoders = {}
    received: dict[str, int] = {}
    for channel_id, log_time, payload in data:
        c = by_id[channel_id]
        topic = c["topic"]
        received[topic] = received.get(topic, 0) + 1
        # The same log time in the log holds the same message.
        assert payload in logged.get((topic, log_time), []), (topic, log_time)
        if c["encoding"] == "protobuf":
            if topic not in decoders:
                schema = mcap_records.Schema(
                    id=1, name=c["schemaName"], encoding="protobuf", data=base64.b64decode(c["schema"])
                )
                decoders[topic] = factory.decoder_for("protobuf", schema)
            decoded = decoders[topic](payload)
            if topic == "/fourbar/sample":
                assert decoded.iteration >= 1 and abs(decoded.t_s * 1e9 - (log_time - _origin(log))) < 1.0
            if topic == "/fourbar/scene":
                update = scene_pb2.SceneUpdate()
                update.ParseFromString(payload)
                assert update.entities and update.entities[0].frame_id, update
        elif topic != "/fourbar/log_status":
            json.loads(payload)
    # 3 s of a 1 kHz loop: its samples and timing, the scene at 50 Hz (each within the
    # client's first second of connecting).
    for topic, least in (("/fourbar/sample", 2000), ("/fourbar/timing", 2000), ("/fourbar/scene", 100),
                         ("/fourbar/tf", 100)):
        assert received.get(topic, 0) >= least, (topic, received)
    assert _live_published(err) >= len(data)
    assert _log_dropped(err) == 0, err


def _origin(log: Path) -> int:
    with log.open("rb") as f:
        for m in mcap_reader.make_reader(f).iter_metadata():
            if m.name == "fourbar.run":
                return int(m.metadata["log_time_origin_ns"])
    raise AssertionError("no fourbar.run metadata")


class StalledClient:
    """A WebSocket client on a bare socket with a small receive buffer: handshake, read the
    advertisements, subscribe to everything, then read nothing until told to drain."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        self.sock.connect(("127.0.0.1", port))
        key = base64.b64encode(b"fourbar-live-tst").decode()
        self.sock.sendall(
            (f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
             f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
             f"Sec-WebSocket-Protocol: {', '.join(OFFERED)}\r\n\r\n").encode()
        )
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            self.buf += self._recv()
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        assert head.startswith(b"HTTP/1.1 101"), head
        channels: list[dict] = []
        while {c["topic"] for c in channels} != TOPICS:
            opcode, payload = self._frame()
            if opcode == 1:
                msg = json.loads(payload)
                if msg["op"] == "advertise":
                    channels += msg["channels"]
        subs = [{"id": i + 1, "channelId": c["id"]} for i, c in enumerate(channels)]
        self._send_text(json.dumps({"op": "subscribe", "subscriptions": subs}).encode())

    def _recv(self) -> bytes:
        chunk = self.sock.recv(65536)
        if not chunk:
            raise EOFError
        return chunk

    def _frame(self) -> tuple[int, bytes]:
        def need(n: int) -> None:
            while len(self.buf) < n:
                self.buf += self._recv()
        need(2)
        opcode, n = self.buf[0] & 0x0F, self.buf[1] & 0x7F
        at = 2
        if n == 126:
            need(4)
            n, at = struct.unpack_from(">H", self.buf, 2)[0], 4
        elif n == 127:
            need(10)
            n, at = struct.unpack_from(">Q", self.buf, 2)[0], 10
        need(at + n)
        payload, self.buf = self.buf[at:at + n], self.buf[at + n:]
        return opcode, payload

    def _send_text(self, payload: bytes) -> None:
        mask = b"\x01\x02\x03\x04"
        n = len(payload)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def drain(self) -> int:
        """Reads what the server still sends until it closes; returns the data messages."""
        count = 0
        self.sock.settimeout(10)
        try:
            while True:
                opcode, payload = self._frame()
                if opcode == 2 and payload[:1] == b"\x01":
                    count += 1
                if opcode == 8:
                    break
        except (EOFError, OSError):
            pass
        self.sock.close()
        return count


def test_stalled_client_does_not_disturb_the_loop(tmp_path: Path) -> None:
    binary = _binary_or_skip()
    p99_alone: list[float] = []
    p99_stalled: list[float] = []
    # Alternating runs of 3 s each: the machine's load moves both sides alike.
    for k in range(2):
        out, err = Run(binary, tmp_path / f"alone{k}.mcap", live=True).wait()
        p99_alone.append(_p99_us(out))
        assert _log_dropped(err) == 0, err

        run = Run(binary, tmp_path / f"stalled{k}.mcap", live=True)
        client = StalledClient(run.port)
        out, err = run.wait()
        got = client.drain()
        p99_stalled.append(_p99_us(out))
        assert _log_dropped(err) == 0, err
        # 3000 samples and 3000 timing records, 150 scenes...: handed to the server, which
        # delivers no more than that.
        published = _live_published(err)
        assert published > 6000, err
        assert got <= published, (got, published)
    # Unchanged within noise: the stalled side's median no worse than the worst run alone
    # plus the spread of the runs alone (at least 0.5 ms: one scheduler tick on a loaded
    # machine). A loop that waited for the server would show it on every cycle.
    spread = max(p99_alone) - min(p99_alone)
    print(f"wake latency p99 alone {p99_alone} µs, with a stalled client {p99_stalled} µs")
    assert statistics.median(p99_stalled) <= max(p99_alone) + max(spread, 500.0), (p99_alone, p99_stalled)


def test_server_drops_for_a_stalled_client_not_the_log(tmp_path: Path) -> None:
    """15 s of the stream (about 5 MB) outgrow what the sockets and the client's backlog hold:
    the server drops messages for the client that does not read, the log keeps all."""
    binary = _binary_or_skip()
    log = tmp_path / "stalled.mcap"
    run = Run(binary, log, live=True, iterations=5)
    client = StalledClient(run.port)
    out, err = run.wait()
    got = client.drain()
    published = _live_published(err)
    assert _log_dropped(err) == 0, err
    assert "cycles: 15000 " in out, out
    assert published > 30000, err
    print(f"stalled client: {got} of {published} messages delivered")
    assert got < published, (got, published)
