"""bench.cli.progress: one bar for long work, on a terminal only; and the commands that draw it,
run with their stderr on a real pty."""
from __future__ import annotations

import io
import json
import os
import select
import subprocess
import sys
import time

import pytest

from bench.cli.progress import ProgressBar, progress_bar

BENCH = [sys.executable, "-m", "bench.cli"]


class Terminal:
    """A pty whose slave end is a terminal stream (isatty) and whose master end is read back."""

    def __init__(self):
        self.master, slave = os.openpty()
        self.stream = os.fdopen(slave, "w")

    def text(self) -> str:
        self.stream.flush()
        chunks = []
        while select.select([self.master], [], [], 0.2)[0]:
            chunks.append(os.read(self.master, 65536))
        return b"".join(chunks).decode(errors="replace")

    def close(self) -> None:
        self.stream.close()
        os.close(self.master)


@pytest.fixture
def terminal():
    term = Terminal()
    yield term
    term.close()


def test_a_bar_on_a_terminal_says_how_far_and_ends_its_line(terminal):
    bar = progress_bar("steps", stream=terminal.stream)
    assert isinstance(bar, ProgressBar), "no bar on a terminal"
    bar(250, 1000, "note")
    bar(1000, 1000)
    bar.close()
    text = terminal.text()
    assert "[" in text and " 25 % 250/1000 steps, note" in text, f"the bar drew {text!r}"
    assert "100 % 1000/1000 steps" in text and text.endswith("\r\n"), f"the bar's end: {text!r}"


def test_no_bar_on_a_pipe_or_a_file_or_when_disabled(terminal):
    assert progress_bar("steps", stream=io.StringIO()) is None, "a bar on a stream that is no terminal"
    assert progress_bar("steps", enabled=False, stream=terminal.stream) is None, "a bar with --json"


def test_redraws_are_limited_but_the_end_is_always_drawn(terminal):
    bar = ProgressBar("steps", stream=terminal.stream)
    for done in range(1, 1001):
        bar(done, 1000)
    bar.close()
    text = terminal.text()
    assert text.count("\r[") < 100, f"{text.count(chr(13) + '[')} redraws for 1000 quick updates"
    assert "1000/1000 steps" in text, "the last update was not drawn"


def run_on_terminal(argv: list[str], cwd, timeout_s: float = 240.0) -> tuple[int, str, str]:
    """argv in cwd with stderr on a pty: exit status, stdout, and what the terminal showed."""
    master, slave = os.openpty()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=slave, stdin=subprocess.DEVNULL, cwd=cwd)
    os.close(slave)
    shown, deadline = [], time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if select.select([master], [], [], 0.2)[0]:
            try:
                shown.append(os.read(master, 65536))
            except OSError:         # EIO: every slave end closed, the command is gone
                break
        elif proc.poll() is not None:
            break
    out = proc.communicate(timeout=30)[0].decode()
    os.close(master)
    return proc.returncode, out, b"".join(shown).decode(errors="replace")


def test_ride_replay_into_and_tune_draw_the_bar_on_a_terminal(sim_firmware, tmp_path):
    tlog = tmp_path / "ride.tlog"
    rc, _, shown = run_on_terminal([*BENCH, "ride", "--firmware", str(sim_firmware), "--duration", "1",
                                    "--record", str(tlog)], tmp_path)
    assert rc == 0 and "100 % 100/100 steps" in shown, f"bench ride on a terminal (exit {rc}): {shown[-500:]!r}"
    rc, _, shown = run_on_terminal([*BENCH, "replay", str(tlog), "--into", "sim", "--firmware", str(sim_firmware)],
                                   tmp_path)
    assert rc == 0 and "100 %" in shown and "samples" in shown, f"bench replay --into (exit {rc}): {shown[-500:]!r}"
    rc, _, shown = run_on_terminal([*BENCH, "tune", "--firmware", str(sim_firmware), "--scenarios", "stand",
                                    "--seeds", "1", "--duration", "1", "--trials", "2", "--workers", "1",
                                    "--no-plots"], tmp_path, timeout_s=240)
    assert rc == 0 and "2/2 trials, best" in shown, f"bench tune on a terminal (exit {rc}): {shown[-500:]!r}"


def test_json_output_draws_no_bar_even_on_a_terminal(sim_firmware, tmp_path):
    rc, out, shown = run_on_terminal([*BENCH, "ride", "--firmware", str(sim_firmware), "--duration", "1",
                                      "--record", str(tmp_path / "ride.tlog"), "--json"], tmp_path)
    assert rc == 0 and json.loads(out)["steps"] == 100, f"exit {rc}: {out!r}"
    assert "\r[" not in shown, f"a bar with --json: {shown!r}"
