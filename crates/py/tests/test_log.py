"""fourbar.read_log on logs written by the `fourbar simulate` binary (FOURBAR_BIN, set by
scripts/test-python), cross-checked against a direct fourbar.simulate run of the same
configuration and against the pure-Python `mcap` reader."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import fourbar

CONFIG = """
[ilc]
law = "pd"
kp = 0.2
kd = 0.2
derivative = "per_sample_difference"

[simulation]
iterations = 4

[log]
per_sample = true
sample_every_iterations = 2
"""


def _binary() -> str:
    found = os.environ.get("FOURBAR_BIN") or shutil.which("fourbar")
    if not found:
        pytest.skip("set FOURBAR_BIN to the `fourbar` binary (scripts/test-python does)")
    return found


@pytest.fixture(scope="module")
def log_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("log")
    cfg = d / "exp.toml"
    cfg.write_text(CONFIG + f'directory = "{d / "runs"}"\n')
    subprocess.run([_binary(), "simulate", "--config", str(cfg), "--quiet"], check=True, capture_output=True)
    logs = sorted((d / "runs").glob("*.mcap"))
    assert len(logs) == 1
    return logs[0]


def test_log_metrics_match_a_direct_run(log_path: Path) -> None:
    log = fourbar.read_log(log_path)
    direct = fourbar.simulate(
        ilc={"law": "pd", "kp": 0.2, "kd": 0.2, "derivative": "per_sample_difference"},
        iterations=4,
        keep_series=True,
    )
    assert log.source == str(log_path)
    assert log.completed_iterations == 4 and not log.cancelled
    np.testing.assert_array_equal(log.iteration, [1, 2, 3, 4])
    np.testing.assert_allclose(log.rms_rad, direct.rms_rad, rtol=1e-12)
    np.testing.assert_allclose(log.max_abs_rad, direct.max_abs_rad, rtol=1e-12)
    assert log.config["ilc"]["law"] == "pd" and log.config["simulation"]["iterations"] == 4
    assert "[ilc]" in log.config_toml


def test_log_series_rows_are_the_sampled_iterations(log_path: Path) -> None:
    log = fourbar.read_log(log_path)
    direct = fourbar.simulate(
        ilc={"law": "pd", "kp": 0.2, "kd": 0.2, "derivative": "per_sample_difference"},
        iterations=4,
        keep_series=True,
    )
    # First, last and every 2nd iteration are logged per sample.
    assert log.series_iteration is not None
    np.testing.assert_array_equal(log.series_iteration, [1, 2, 4])
    e = log.error_rad
    assert e.shape == (3, 3000)
    for row, it in enumerate(log.series_iteration):
        np.testing.assert_allclose(e[row], direct.error_rad[it - 1], atol=1e-15)
    assert log.row(4) == 2 and log.row(-1) == 2
    with pytest.raises(ValueError, match=r"iteration 3 was not kept; kept: 1, 2, 4"):
        log.row(3)
    assert log.series is not None
    np.testing.assert_allclose(log.series["tau_motor_nm"], log.series["tau_link_nm"] / 4, rtol=1e-12)
    assert log.desired_rad is not None
    np.testing.assert_allclose(log.desired_rad, fourbar.IlcCycle().sample(log.t_s).pos_rad, atol=1e-12)


def test_metrics_only_read(log_path: Path) -> None:
    log = fourbar.read_log(log_path, samples=False)
    assert log.series is None and log.rms_rad.shape == (4,)


def test_python_mcap_reader_agrees(log_path: Path) -> None:
    from mcap.reader import make_reader

    rms = []
    with open(log_path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(topics=["/fourbar/iteration"]):
            rms.append(json.loads(message.data)["rms_rad"])
    np.testing.assert_allclose(fourbar.read_log(log_path).rms_rad, rms, rtol=1e-15)


def test_read_log_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nope.mcap"):
        fourbar.read_log(tmp_path / "nope.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match=r"junk.mcap"):
        fourbar.read_log(junk)


def _foreign_log(path: Path, compression: str, log_format: str) -> None:
    """A log in fourbar's layout written by the Python `mcap` library, not by fourbar."""
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType[compression])
        w.start(profile="", library="python mcap")
        w.add_metadata("fourbar.run", {"log_format": log_format, "command": "simulate"})
        schema = w.register_schema(name="fourbar.IterationRecord", encoding="jsonschema", data=b"{}")
        channel = w.register_channel(topic="/fourbar/iteration", message_encoding="json", schema_id=schema)
        for n in (1, 2, 3):
            record = {
                "t_s": float(n),
                "iteration": n,
                "rms_rad": 0.5 / n,
                "max_abs_rad": 1.0 / n,
                "rms_ratio": 1.0 / n,
                "max_ratio": 1.0 / n,
                "watchdog_event": "none",
            }
            w.add_message(channel, log_time=n * 10**9, data=json.dumps(record).encode(), publish_time=n * 10**9)
        w.finish()  # type: ignore[no-untyped-call]  # untyped in the mcap package


def test_read_log_of_an_lz4_log_written_by_python_mcap(tmp_path: Path) -> None:
    pytest.importorskip("lz4.frame", reason="the Python mcap writer needs `lz4` for LZ4 chunks")
    path = tmp_path / "lz4.mcap"
    _foreign_log(path, "LZ4", "1")
    assert b"lz4" in path.read_bytes()
    log = fourbar.read_log(path)
    np.testing.assert_array_equal(log.iteration, [1, 2, 3])
    np.testing.assert_array_equal(log.rms_rad, [0.5, 0.25, 0.5 / 3])


def test_read_log_refuses_an_unknown_log_format(tmp_path: Path) -> None:
    path = tmp_path / "future.mcap"
    _foreign_log(path, "NONE", "999")
    with pytest.raises(ValueError, match=r'log format "999" is not one this fourbar reads'):
        fourbar.read_log(path)
