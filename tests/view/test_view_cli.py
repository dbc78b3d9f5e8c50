"""bench view on the simavr target, and the web viewer of bench replay --serve."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest
from pymavlink import mavutil
from rrd_rows import temporal_columns

from bench.mavlink.tlog import TlogReader

BENCH = [sys.executable, "-m", "bench.cli"]
VIEW_DURATION_S = 2.0
SERVE_WAIT_S = 20.0


@pytest.mark.sim
def test_bench_view_records_a_tlog_that_pymavlink_decodes(firmware, tmp_path, monkeypatch, pymavlink_dialect):
    record, rrd = tmp_path / "view.tlog", tmp_path / "view.rrd"
    done = subprocess.run([*BENCH, "view", "--target", "sim", "--firmware", str(firmware), "--record", str(record),
                           "--rrd", str(rrd), "--duration", str(VIEW_DURATION_S)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, f"bench view failed: {done.stderr}"
    monkeypatch.setenv("MAVLINK20", "1")
    log = mavutil.mavlink_connection(str(record), dialect=pymavlink_dialect)
    kinds = []
    while (msg := log.recv_match()) is not None:
        kinds.append(msg.get_type())
    assert "BAD_DATA" not in kinds, f"pymavlink could not decode every frame: {kinds}"
    assert kinds.count("HEARTBEAT") >= 2 and kinds.count("PARAM_VALUE") >= 17, f"frames recorded: {kinds}"
    assert len(kinds) == len(list(TlogReader(record))), "pymavlink and the bench read different frame counts"
    texts = [row[0] for row in temporal_columns(rrd)["/log"]["TextLog:text"]]
    assert len(texts) == kinds.count("STATUSTEXT") > 0, f"STATUSTEXT not all in rerun's text log: {texts}"


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _wait_for_line(process: subprocess.Popen, text: str, timeout_s: float) -> str:
    deadline = time.monotonic() + timeout_s
    seen = ""
    while time.monotonic() < deadline and process.poll() is None:
        line = process.stderr.readline()
        seen += line
        if text in line:
            return seen
    raise AssertionError(f"no {text!r} within {timeout_s} s: {seen!r}")


def test_the_web_viewer_answers_on_localhost(ride_recording):
    tlog, _ = ride_recording
    web_port, grpc_port = _free_port(), _free_port()
    process = subprocess.Popen([*BENCH, "replay", str(tlog), "--serve", "--speed", "0", "--web-port", str(web_port),
                                "--grpc-port", str(grpc_port)], stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                               text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        _wait_for_line(process, "serving the web viewer", SERVE_WAIT_S)
        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=5) as page:
            body = page.read().decode(errors="replace")
        assert page.status == 200 and "rerun" in body.lower(), f"the web viewer's page: {page.status} {body[:200]!r}"
    finally:
        process.send_signal(signal.SIGINT)
        returncode = process.wait(timeout=20)
    assert returncode == 0, f"bench replay --serve did not stop cleanly on Ctrl-C: exit {returncode}"
