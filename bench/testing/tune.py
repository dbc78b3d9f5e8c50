"""`bench tune` run as a user runs it, for the tests: a process in a folder of its own."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

QUICK = ("--scenarios", "stand", "--seeds", "1,2", "--duration", "2")   # a trial: two 2 s rides on the stand
TIMEOUT_S = 240.0


def tune_argv(firmware: Path, *args: str) -> list[str]:
    """The command line of `bench tune --firmware FIRMWARE ARGS...` in this Python."""
    return [sys.executable, "-m", "bench.cli", "tune", "--firmware", str(firmware), *args]


def run_tune(cwd: Path, firmware: Path, *args: str, timeout_s: float = TIMEOUT_S) -> subprocess.CompletedProcess:
    """bench tune in cwd, to its end."""
    return subprocess.run(tune_argv(firmware, *args), cwd=cwd, capture_output=True, text=True, timeout=timeout_s)


def start_tune(cwd: Path, firmware: Path, *args: str) -> subprocess.Popen:
    """bench tune in cwd, running (stdout and stderr piped)."""
    cwd.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen(tune_argv(firmware, *args), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
